//! The numbers one short seeded run of representation updates computes, pinned. A file of its
//! own: burn seeds its initialisation per device, so models built by tests on other threads of
//! the same process would draw from the same generator.

use csr_agent::bench::random_store;
use csr_agent::device::Backend;
use csr_agent::representation::Representation;
use csr_config::RepresentationConfig;
use rand::SeedableRng;
use rand::rngs::StdRng;

/// The losses of the first five `L_repr` steps of a seeded model on a seeded store of 29-wide
/// ant-sized states, `causal` on and off, as the code computed them before the passes were
/// stacked and the attention's heads were given an axis of their own (2026-12-15): any change
/// to what an update computes moves them.
#[test]
fn seeded_updates_compute_the_pinned_losses() {
    let (obs, act) = (29, 8);
    let mut rng = StdRng::seed_from_u64(2);
    let store = random_store(obs, act, &mut rng);
    // (reconstruction, dynamics, nce, stability, total) per update
    let pinned: [[[f32; 5]; 5]; 2] = [
        [
            [59.412037, 11.561135, 2.2865467, 0.0, 141.81795],
            [59.388885, 11.310698, 2.2857113, 4.567534e-5, 141.51703],
            [58.140938, 11.056439, 2.2865734, 0.000136242, 138.7712],
            [57.614025, 10.821567, 2.2854123, 0.0002554322, 137.4767],
            [57.766384, 10.558614, 2.2863739, 0.00039252354, 137.5233],
        ],
        [
            [58.195686, 11.451998, 2.2885177, 0.0, 139.28595],
            [57.499756, 11.208329, 2.288432, 3.1085153e-6, 137.65],
            [58.281708, 10.957308, 2.2886498, 8.648262e-6, 138.96397],
            [58.784985, 10.716102, 2.28694, 1.5097624e-5, 139.72076],
            [59.43286, 10.482358, 2.2873256, 3.2929267e-5, 140.78471],
        ],
    ];
    for (causal, pinned) in [true, false].into_iter().zip(pinned) {
        let config = RepresentationConfig {
            causal,
            ..RepresentationConfig::default()
        };
        let mut repr = Representation::new(&config, 20, obs, act, Backend::Flex, 3);
        repr.begin_round(&store, &mut rng).unwrap();
        for (step, expected) in pinned.into_iter().enumerate() {
            let batch = repr.sample_batch(&store, &mut rng).unwrap();
            let l = repr.update(&batch).unwrap();
            let got = [
                l.reconstruction.unwrap(),
                l.dynamics.unwrap(),
                l.nce.unwrap(),
                l.stability.unwrap(),
                l.total,
            ];
            for (term, (g, e)) in got.into_iter().zip(expected).enumerate() {
                // L_stb is a small difference of two phi_c passes: its last digits move
                let tolerance = if term == 3 { 1e-8 + 1e-3 * e } else { 1e-4 * e };
                assert!(
                    (g - e).abs() <= tolerance,
                    "causal {causal}, update {step}, term {term}: {g} against pinned {e}"
                );
            }
        }
    }
}
