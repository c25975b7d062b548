//! The representation of sections IV-A and IV-B: network shapes, the factorisation of eq. (3),
//! the stop-gradients of eq. (5), the values of eq. (7) and (9), and the episode samplers.

use burn::tensor::{Tensor, TensorData};
use csr_agent::device::Backend;
use csr_agent::episodes::{ContrastiveBatch, Episode, EpisodeStore, StateRef};
use csr_agent::loss;
use csr_agent::representation::{
    CausalEncoder, Decoder, LatentDynamics, NonCausalEncoder, ReprLosses, Representation,
};
use csr_agent::state::Persisted;
use csr_config::RepresentationConfig;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const OBS: usize = 31;
const ACT: usize = 8;
const H: usize = 5;

fn t2(rows: usize, cols: usize, data: Vec<f32>, device: &burn::tensor::Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [rows, cols]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().unwrap()
}

fn random(n: usize, rng: &mut StdRng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// A store of `episodes` random-walk episodes of `steps` steps.
fn store(episodes: usize, steps: usize, seed: u64) -> EpisodeStore {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut store = EpisodeStore::new(OBS, ACT, 100);
    for _ in 0..episodes {
        let mut obs = random(OBS, &mut rng);
        let mut observations = obs.clone();
        let mut actions = Vec::new();
        for _ in 0..steps {
            let a = random(ACT, &mut rng);
            for (i, o) in obs.iter_mut().enumerate() {
                *o += 0.1 * a[i % ACT];
            }
            observations.extend_from_slice(&obs);
            actions.extend_from_slice(&a);
        }
        store.push(Episode {
            observations,
            actions,
        });
    }
    store
}

/// The state of `store` that `row` is, by exact match (random observations are unique).
fn locate(store: &EpisodeStore, row: &[f32]) -> StateRef {
    for (e, episode) in store.episodes().enumerate() {
        for (step, candidate) in episode.observations.chunks(OBS).enumerate() {
            if candidate == row {
                return StateRef {
                    episode: e as u64,
                    step,
                };
            }
        }
    }
    panic!("row not in the store");
}

fn only(rec: f32, dyn_: f32, nce: f32, stb: f32) -> RepresentationConfig {
    RepresentationConfig {
        rec_coef: rec,
        dyn_coef: dyn_,
        nce_coef: nce,
        stb_coef: stb,
        batch_size: 16,
        nce_positives: 2,
        nce_negatives: 4,
        // a large step, so that "changed" is unmistakable
        encoder_lr: 1e-2,
        dynamics_lr: 1e-2,
        ..RepresentationConfig::default()
    }
}

#[test]
fn every_network_output_has_its_shape() {
    let device = Backend::Flex.device();
    let cfg = RepresentationConfig::default();
    let b = 5;
    let mut rng = StdRng::seed_from_u64(0);
    let obs = t2(b, OBS, random(b * OBS, &mut rng), &device);
    let phi_c = CausalEncoder::new(&cfg, OBS, &device);
    let phi_nc = NonCausalEncoder::new(&cfg, OBS, &device);
    let z_c = phi_c.forward(obs.clone());
    let z_nc = phi_nc.forward(obs.clone());
    assert_eq!(z_c.dims(), [b, 2]);
    assert_eq!(z_nc.dims(), [b, 10]);
    let decoded = Decoder::new(&cfg, OBS, &device).forward(z_c.clone(), z_nc.clone());
    assert_eq!(decoded.dims(), [b, OBS]);
    let dynamics = LatentDynamics::new(&cfg, ACT, &device);
    assert_eq!(dynamics.tokens(), 2 + 10 + ACT);
    let action = t2(b, ACT, random(b * ACT, &mut rng), &device);
    let pred = dynamics.forward(z_c.clone(), z_nc, action);
    assert_eq!(pred.mu.dims(), [b, 12]);
    assert_eq!(pred.log_sigma.dims(), [b, 12]);
    assert_eq!(dynamics.mask(&device).unwrap().dims(), [20, 20]);
    assert_eq!(phi_c.encode_rows(&vec![0.0; 3 * OBS]).unwrap().len(), 3 * 2);
    assert!(phi_c.encode_rows(&[0.0; OBS + 1]).is_err());

    // the undivided ablation: one encoder of 12 outputs, the subgoal space is its first 2
    let undivided = RepresentationConfig {
        causal: false,
        ..cfg.clone()
    };
    let repr = Representation::new(&undivided, H, OBS, ACT, Backend::Flex, 0);
    assert!(repr.encoders().non_causal.is_none());
    let latent = repr.encoders().encode(obs.autodiff());
    assert_eq!(latent.z_c.dims(), [b, 2]);
    assert_eq!(latent.z_nc.dims(), [b, 10]);
    assert!(repr.dynamics().mask(&device).is_none());

    // loss helpers
    let anchors = t2(b, 2, random(b * 2, &mut rng), &device);
    let candidates = t2(b * 3, 2, random(b * 6, &mut rng), &device).reshape([b, 3, 2]);
    assert_eq!(loss::similarity(anchors, candidates).dims(), [b, 3]);
}

/// Gradients of `sum(mu + log_sigma)` over the dimensions `dims` of the prediction with respect
/// to the inputs `(z_c, z_nc, a)`, as max-abs values.
fn input_gradients(causal: bool, dims: std::ops::Range<usize>) -> (f32, f32, f32) {
    let device = Backend::Flex.autodiff_device();
    device.seed(1);
    let cfg = RepresentationConfig {
        causal,
        ..RepresentationConfig::default()
    };
    let dynamics = LatentDynamics::new(&cfg, ACT, &device);
    let mut rng = StdRng::seed_from_u64(2);
    let b = 4;
    let z_c = t2(b, 2, random(b * 2, &mut rng), &device).require_grad();
    let z_nc = t2(b, 10, random(b * 10, &mut rng), &device).require_grad();
    let a = t2(b, ACT, random(b * ACT, &mut rng), &device).require_grad();
    let pred = dynamics.forward(z_c.clone(), z_nc.clone(), a.clone());
    let (start, len) = (dims.start, dims.len());
    let out = pred.mu.narrow(1, start, len).sum() + pred.log_sigma.narrow(1, start, len).sum();
    let grads = out.backward();
    let max_abs = |g: Option<Tensor<2>>| {
        g.map(|g| values(g).iter().fold(0.0f32, |m, x| m.max(x.abs())))
            .unwrap_or(0.0)
    };
    (
        max_abs(z_c.grad(&grads)),
        max_abs(z_nc.grad(&grads)),
        max_abs(a.grad(&grads)),
    )
}

#[test]
fn predicted_z_nc_depends_on_z_nc_and_a_but_exactly_not_on_z_c() {
    // z_nc' (dims 2..12): exactly zero gradient to z_c, non-zero to z_nc and a
    let (gc, gnc, ga) = input_gradients(true, 2..12);
    assert_eq!(gc, 0.0, "z_nc' must not depend on z_c");
    assert!(
        gnc > 0.0 && ga > 0.0,
        "z_nc' must depend on z_nc ({gnc}) and a ({ga})"
    );
    // z_c' (dims 0..2) sees all three parents
    let (gc, gnc, ga) = input_gradients(true, 0..2);
    assert!(gc > 0.0 && gnc > 0.0 && ga > 0.0, "{gc} {gnc} {ga}");
    // without the mask (causal = false) the same outputs do depend on z_c
    let (gc, _, _) = input_gradients(false, 2..12);
    assert!(gc > 0.0, "without the mask z_nc' sees z_c");
}

/// Weights before one update step: encoders + decoder, dynamics, phi_c alone.
struct Before {
    encoders: Vec<u8>,
    dynamics: Vec<u8>,
    causal: Vec<u8>,
}

fn step(cfg: &RepresentationConfig) -> (Representation, ReprLosses, Before) {
    let store = store(4, 30, 3);
    let mut rng = StdRng::seed_from_u64(4);
    let mut repr = Representation::new(cfg, H, OBS, ACT, Backend::Flex, 5);
    repr.begin_round(&store, &mut rng).unwrap();
    let (encoders, dynamics) = repr.to_bytes().unwrap();
    let causal = repr.causal_encoder_bytes().unwrap();
    let batch = repr.sample_batch(&store, &mut rng).unwrap();
    let losses = repr.update(&batch).unwrap();
    let before = Before {
        encoders,
        dynamics,
        causal,
    };
    (repr, losses, before)
}

#[test]
fn a_step_on_l_dyn_alone_leaves_the_encoders_unchanged() {
    let (repr, losses, before) = step(&only(0.0, 1.0, 0.0, 0.0));
    assert!(losses.dynamics.unwrap().is_finite());
    assert_eq!(losses.reconstruction, None);
    let (encoders, dynamics) = repr.to_bytes().unwrap();
    assert_eq!(
        before.encoders, encoders,
        "L_dyn moved the encoders: a stop-gradient is missing"
    );
    assert_ne!(
        before.dynamics, dynamics,
        "L_dyn must train the dynamics model"
    );
}

#[test]
fn l_dyn_through_its_inputs_moves_phi_c_and_dyn_coef_scales_it() {
    use csr_config::DynamicsGradient;
    let through = |dyn_coef: f32| RepresentationConfig {
        dyn_gradient: DynamicsGradient::ThroughInputs,
        ..only(0.0, dyn_coef, 0.0, 0.0)
    };
    let (repr, losses, before) = step(&through(1.0));
    assert!(losses.dynamics.unwrap().is_finite());
    assert_ne!(
        before.causal,
        repr.causal_encoder_bytes().unwrap(),
        "L_dyn through its inputs must move phi_c"
    );
    assert_ne!(before.dynamics, repr.to_bytes().unwrap().1);
    // Adam normalises the gradient's scale away, so dyn_coef shows in the loss it reports
    // scaled into L_repr: the total is dyn_coef * L_dyn.
    let (_, scaled, _) = step(&through(3.0));
    assert!((scaled.total - 3.0 * scaled.dynamics.unwrap()).abs() < 1e-3 * scaled.total.abs());
}

#[test]
fn a_step_on_l_rec_alone_changes_the_encoders() {
    let (repr, losses, before) = step(&only(1.0, 0.0, 0.0, 0.0));
    assert!(losses.reconstruction.unwrap() > 0.0);
    let (encoders, dynamics) = repr.to_bytes().unwrap();
    assert_ne!(before.encoders, encoders);
    assert_ne!(
        before.causal,
        repr.causal_encoder_bytes().unwrap(),
        "phi_c itself must move"
    );
    assert_eq!(
        before.dynamics, dynamics,
        "L_rec does not touch the dynamics"
    );
}

/// Eq. (7) by hand, in f64.
fn nce_by_hand(
    anchor: [f64; 2],
    positives: &[[f64; 2]],
    negatives: &[[f64; 2]],
    tau: f64,
    eps: f64,
) -> f64 {
    let sim = |x: &[f64; 2]| -((x[0] - anchor[0]).powi(2) + (x[1] - anchor[1]).powi(2));
    let pos: f64 = positives.iter().map(|p| (sim(p) / tau).exp()).sum();
    let neg: f64 = negatives.iter().map(|n| ((sim(n) + eps) / tau).exp()).sum();
    -(pos / (pos + neg)).ln()
}

#[test]
fn l_nce_equals_the_hand_computed_value_with_its_offset() {
    let device = Backend::Flex.device();
    let anchors = [[0.0, 0.0], [1.0, -1.0]];
    let positives = [[[0.5, 0.0], [0.0, -1.0]], [[1.0, -0.5], [2.0, -1.0]]];
    let negatives = [
        [[0.0, 2.0], [1.5, 0.0], [-1.0, 1.0]],
        [[1.0, 0.0], [3.0, -1.0], [1.2, -1.1]],
    ];
    let flat = |rows: &[[f64; 2]]| rows.iter().flatten().map(|&x| x as f32).collect::<Vec<_>>();
    let a = t2(2, 2, flat(&anchors), &device);
    let p = t2(4, 2, flat(&positives.concat()), &device).reshape([2, 2, 2]);
    let n = t2(6, 2, flat(&negatives.concat()), &device).reshape([2, 3, 2]);
    for (tau, eps) in [(0.5, 0.1), (1.0, 0.0), (0.2, 0.7)] {
        let per_anchor = values(loss::nce_loss_per_anchor(
            a.clone(),
            p.clone(),
            n.clone(),
            tau as f32,
            eps as f32,
        ));
        let expected: Vec<f64> = (0..2)
            .map(|i| nce_by_hand(anchors[i], &positives[i], &negatives[i], tau, eps))
            .collect();
        for (got, want) in per_anchor.iter().zip(&expected) {
            assert!(
                (*got as f64 - want).abs() < 1e-5,
                "tau {tau} eps {eps}: {got} vs {want}"
            );
        }
        let mean = values(loss::nce_loss(
            a.clone(),
            p.clone(),
            n.clone(),
            tau as f32,
            eps as f32,
        ));
        let want = (expected[0] + expected[1]) / 2.0;
        assert!(
            (mean[0] as f64 - want).abs() < 1e-5,
            "{} vs {want}",
            mean[0]
        );
    }
    // the offset raises the loss: the negatives count for more
    let with = values(loss::nce_loss(a.clone(), p.clone(), n.clone(), 0.5, 0.1))[0];
    let without = values(loss::nce_loss(a, p, n, 0.5, 0.0))[0];
    assert!(with > without);
}

#[test]
fn l_stb_is_zero_while_phi_is_unchanged_and_positive_after_a_change() {
    // the loss itself
    let device = Backend::Flex.device();
    let z = t2(3, 2, vec![0.5, -1.0, 2.0, 0.0, 1.0, 1.0], &device);
    assert_eq!(values(loss::stability_loss(z.clone(), z.clone()))[0], 0.0);
    let moved = z.clone().add_scalar(0.5);
    // each row moved by (0.5, 0.5): squared norm 0.5
    let moved_loss = values(loss::stability_loss(moved, z))[0];
    assert!((moved_loss - 0.5).abs() < 1e-6, "{moved_loss}");

    // through a round: zero at its first step, positive once phi_c has moved
    let cfg = only(1.0, 0.0, 0.0, 1.0);
    let store = store(4, 30, 6);
    let mut rng = StdRng::seed_from_u64(7);
    let mut repr = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 8);
    repr.begin_round(&store, &mut rng).unwrap();
    let batch = repr.sample_batch(&store, &mut rng).unwrap();
    assert!(!batch.stability_states.is_empty());
    let first = repr.update(&batch).unwrap();
    assert_eq!(
        first.stability,
        Some(0.0),
        "phi_c == phi_c,old at the start of a round"
    );
    let second = repr.update(&batch).unwrap();
    assert!(
        second.stability.unwrap() > 0.0,
        "phi_c moved, L_stb must see it"
    );
    // a new round re-anchors
    repr.begin_round(&store, &mut rng).unwrap();
    assert_eq!(repr.update(&batch).unwrap().stability, Some(0.0));
}

#[test]
fn every_term_is_reported_and_disabled_terms_are_none() {
    let (_, all, _) = step(&only(2.0, 1.0, 5.0, 0.1));
    for term in [all.reconstruction, all.dynamics, all.nce, all.stability] {
        assert!(term.unwrap().is_finite());
    }
    assert!(all.total.is_finite());
    let (_, none, _) = step(&only(0.0, 0.0, 0.0, 0.0));
    assert_eq!(
        (none.reconstruction, none.dynamics, none.nce, none.stability),
        (None, None, None, None)
    );
    let cfg = RepresentationConfig {
        causal: false,
        ..only(2.0, 1.0, 5.0, 0.1)
    };
    let (_, undivided, _) = step(&cfg);
    assert!(undivided.total.is_finite());
}

#[test]
fn causal_encoder_bytes_round_trip_to_an_actor_encoder() {
    let cfg = RepresentationConfig::default();
    let repr = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 9);
    let bytes = repr.causal_encoder_bytes().unwrap();
    let actor = CausalEncoder::from_bytes(&cfg, OBS, &bytes, Backend::Flex).unwrap();
    let mut rng = StdRng::seed_from_u64(10);
    let obs = random(7 * OBS, &mut rng);
    assert_eq!(
        actor.encode_rows(&obs).unwrap(),
        repr.encode_causal(&obs).unwrap()
    );
    let other = RepresentationConfig {
        hidden: 64,
        ..cfg.clone()
    };
    assert!(CausalEncoder::from_bytes(&other, OBS, &bytes, Backend::Flex).is_err());
}

#[test]
fn contrastive_samples_respect_adjacency() {
    let store = store(3, 40, 11);
    let mut rng = StdRng::seed_from_u64(12);
    let batch = store.sample_contrastive(200, 3, 6, 0, H, &mut rng).unwrap();
    let locate = |row: &[f32]| locate(&store, row);
    let mut same_episode_negatives = 0;
    for (i, anchor) in batch.anchor_refs.iter().enumerate() {
        assert_eq!(locate(&batch.anchors[i * OBS..(i + 1) * OBS]), *anchor);
        for row in batch.positives[i * 3 * OBS..(i + 1) * 3 * OBS].chunks(OBS) {
            let p = locate(row);
            assert_eq!(p.episode, anchor.episode);
            assert!(
                p.step != anchor.step && p.step.abs_diff(anchor.step) < H,
                "{p:?} {anchor:?}"
            );
        }
        for &row in &batch.negative_rows[i * 6..(i + 1) * 6] {
            let n = locate(&batch.negatives[row as usize * OBS..(row as usize + 1) * OBS]);
            if n.episode == anchor.episode {
                same_episode_negatives += 1;
                assert!(n.step.abs_diff(anchor.step) >= H, "{n:?} {anchor:?}");
            }
        }
    }
    assert!(
        same_episode_negatives > 0,
        "far states of the same episode are negatives too"
    );
    assert!(
        EpisodeStore::new(OBS, ACT, 5)
            .sample_contrastive(1, 1, 1, 0, H, &mut rng)
            .is_none()
    );
}

/// Each anchor's negatives as rows of the store.
fn negatives_of(store: &EpisodeStore, batch: &ContrastiveBatch, anchor: usize) -> Vec<StateRef> {
    let k = batch.num_negatives;
    batch.negative_rows[anchor * k..(anchor + 1) * k]
        .iter()
        .map(|&row| {
            let row = row as usize;
            locate(store, &batch.negatives[row * OBS..(row + 1) * OBS])
        })
        .collect()
}

#[test]
fn pooled_negatives_are_shared_and_never_adjacent() {
    let store = store(3, 40, 11);
    let mut rng = StdRng::seed_from_u64(14);
    let (anchors, k, pool) = (200, 6, 24);
    let batch = store
        .sample_contrastive(anchors, 3, k, pool, H, &mut rng)
        .unwrap();
    let drawn = batch.negatives.len() / OBS;
    assert!(drawn >= pool && drawn < pool + 10, "{drawn} rows drawn");
    assert_eq!(batch.negative_rows.len(), anchors * k);
    let mut used = std::collections::HashSet::new();
    for (i, anchor) in batch.anchor_refs.iter().enumerate() {
        for n in negatives_of(&store, &batch, i) {
            assert!(
                n.episode != anchor.episode || n.step.abs_diff(anchor.step) >= H,
                "{n:?} is adjacent to {anchor:?}"
            );
            used.insert(n);
        }
    }
    assert!(used.len() > pool / 2, "anchors draw across the pool");
}

#[test]
fn an_anchor_whose_pool_is_all_adjacent_draws_from_the_store() {
    // Episodes shorter than H: every state of an anchor's episode is adjacent to it, so a
    // pool of one state serves only the other episode's anchors.
    let store = store(2, H - 2, 15);
    let mut rng = StdRng::seed_from_u64(16);
    let batch = store.sample_contrastive(40, 2, 3, 1, H, &mut rng).unwrap();
    let pool_state = locate(&store, &batch.negatives[..OBS]);
    let mut served_by_the_pool = 0;
    for (i, anchor) in batch.anchor_refs.iter().enumerate() {
        for n in negatives_of(&store, &batch, i) {
            assert_ne!(n.episode, anchor.episode, "{n:?} is adjacent to {anchor:?}");
            served_by_the_pool += usize::from(n == pool_state);
        }
    }
    assert!(served_by_the_pool > 0);
    assert!(
        batch.negatives.len() / OBS > 1,
        "the other episode's anchors drew their own"
    );
}

#[test]
fn a_pooled_batch_trains_as_its_negatives_written_out_per_anchor() {
    let cfg = RepresentationConfig {
        nce_negatives: 6,
        nce_negative_pool: 16,
        batch_size: 32,
        ..only(2.0, 1.0, 5.0, 0.0)
    };
    let store = store(4, 30, 17);
    let mut pooled = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 18);
    // a copy through the checkpoint: the seed alone leaves the weights that are initialised
    // lazily, at first use, to whatever draws come before it
    let mut written_out = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 0);
    written_out
        .load_state_bytes(&pooled.state_bytes().unwrap())
        .unwrap();
    let mut rng = StdRng::seed_from_u64(19);
    let probe = store.sample_transitions(64, &mut rng).observations;
    let before = pooled.encode_causal(&probe).unwrap();
    for _ in 0..3 {
        let batch = pooled.sample_batch(&store, &mut rng).unwrap();
        let contrastive = batch.contrastive.clone().unwrap();
        assert!(
            contrastive.negatives.len() / OBS < 32 * 6,
            "a pool, not one row per draw"
        );
        let mut expanded = batch.clone();
        let c = expanded.contrastive.as_mut().unwrap();
        c.negatives = contrastive
            .negative_rows
            .iter()
            .flat_map(|&row| {
                let row = row as usize;
                contrastive.negatives[row * OBS..(row + 1) * OBS].to_vec()
            })
            .collect();
        c.negative_rows = (0..contrastive.negative_rows.len() as u32).collect();
        let (a, b) = (
            pooled.update(&batch).unwrap(),
            written_out.update(&expanded).unwrap(),
        );
        let (a_nce, b_nce) = (a.nce.unwrap(), b.nce.unwrap());
        assert!(
            (a_nce - b_nce).abs() < 1e-5 * b_nce.abs().max(1.0),
            "{a_nce} {b_nce}"
        );
        assert!(
            (a.total - b.total).abs() < 1e-5 * b.total.abs().max(1.0),
            "{a:?} {b:?}"
        );
    }
    let (za, zb) = (
        pooled.encode_causal(&probe).unwrap(),
        written_out.encode_causal(&probe).unwrap(),
    );
    let gap = za
        .iter()
        .zip(&zb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max);
    assert!(gap < 1e-5, "phi_c after three updates differs by {gap}");
    assert_ne!(za, before, "the updates moved phi_c");
}

#[test]
fn a_batch_naming_a_negative_row_it_lacks_is_refused() {
    let cfg = RepresentationConfig {
        nce_negatives: 4,
        nce_negative_pool: 8,
        batch_size: 8,
        ..only(0.0, 0.0, 5.0, 0.0)
    };
    let store = store(3, 30, 20);
    let mut repr = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 21);
    let mut rng = StdRng::seed_from_u64(22);
    let mut batch = repr.sample_batch(&store, &mut rng).unwrap();
    let c = batch.contrastive.as_mut().unwrap();
    let rows = (c.negatives.len() / OBS) as u32;
    c.negative_rows[5] = rows;
    let err = repr.update(&batch).unwrap_err().to_string();
    assert!(err.contains("negative rows"), "{err}");
}

#[test]
fn the_store_is_fifo_and_its_start_set_is_the_first_h_states() {
    let mut s = store(3, 10, 13);
    assert_eq!(s.num_transitions(), 30);
    let starts = s.start_states(H);
    assert_eq!(starts.len(), 3 * H);
    assert!(starts.iter().all(|r| r.step < H));
    let mut small = EpisodeStore::new(OBS, ACT, 2);
    for e in s.episodes() {
        small.push(e.clone());
    }
    assert_eq!(small.len(), 2);
    assert!(
        small
            .state(StateRef {
                episode: 0,
                step: 0
            })
            .is_none(),
        "oldest evicted"
    );
    assert_eq!(
        small
            .state(StateRef {
                episode: 2,
                step: 3
            })
            .unwrap(),
        &s.episodes().nth(2).unwrap().observations[3 * OBS..4 * OBS]
    );
    let mut rng = StdRng::seed_from_u64(14);
    let t = s.sample_transitions(8, &mut rng);
    assert_eq!(t.observations.len(), 8 * OBS);
    assert_eq!(t.actions.len(), 8 * ACT);
    assert_eq!(t.next_observations.len(), 8 * OBS);
    assert_eq!(s.visited_rows().len(), 30 * OBS);
    s.push(Episode {
        observations: vec![0.0; OBS],
        actions: vec![],
    });
    assert_eq!(s.len(), 3, "an episode without a transition is ignored");
}

#[test]
fn the_slowness_objective_equals_the_hand_computed_value_with_its_margin() {
    let device = Backend::Flex.device();
    let z = t2(2, 2, vec![0.0, 0.0, 1.0, 1.0], &device);
    let z_next = t2(2, 2, vec![0.0, 1.0, 1.0, 1.0], &device);
    let z_far = t2(2, 2, vec![1.0, 1.0, 1.0, 1.0], &device);
    // row 0: slow (0 + 1) / 2 = 0.5, far (1 + 1) / 2 = 1, so the hinge max(0, m - 1)
    // row 1: slow 0, far 0, so the hinge is m
    for (margin, expected) in [
        (1.0, (0.5 + 0.0 + 0.0 + 1.0) / 2.0),
        (2.0, (1.5 + 2.0) / 2.0),
    ] {
        let value = values(loss::slowness_loss(
            z.clone(),
            z_next.clone(),
            z_far.clone(),
            margin,
        ))[0];
        assert!((value - expected).abs() < 1e-6, "m = {margin}: {value}");
    }
    // Per triple, as HESS ranks states: row 0 (0.5 + 0), row 1 (0 + 1).
    let per_sample = values(loss::slowness_loss_per_sample(z, z_next, z_far, 1.0));
    assert_eq!(per_sample, vec![0.5, 1.0]);
}

#[test]
fn slowness_triples_are_one_step_and_h_steps_apart_in_one_episode() {
    let mut store = store(3, 40, 21);
    // a short episode: 3 transitions, fewer than H
    let mut rng = StdRng::seed_from_u64(22);
    store.push(Episode {
        observations: random(4 * OBS, &mut rng),
        actions: random(3 * ACT, &mut rng),
    });
    let locate = |row: &[f32]| locate(&store, row);
    let batch = store.sample_slowness(300, H, &mut rng).unwrap();
    let rows = |data: &[f32]| data.chunks(OBS).map(locate).collect::<Vec<_>>();
    let starts: Vec<_> = batch
        .starts
        .iter()
        .map(|&s| store.state(s).unwrap())
        .collect();
    assert_eq!(
        starts,
        batch.states.chunks(OBS).collect::<Vec<_>>(),
        "refs of s_t"
    );
    let (now, next, far) = (
        rows(&batch.states),
        rows(&batch.next_states),
        rows(&batch.far_states),
    );
    assert_eq!((now.len(), next.len(), far.len()), (300, 300, 300));
    let mut short = 0;
    for ((s, n), f) in now.iter().zip(&next).zip(&far) {
        assert_eq!((n.episode, n.step), (s.episode, s.step + 1));
        assert_eq!(f.episode, s.episode);
        if s.episode == 3 {
            // drawn again 16 times before it is kept: the far state is the last one
            short += 1;
            assert_eq!(f.step, 3);
        } else {
            assert_eq!(f.step, s.step + H, "{s:?} {f:?}");
        }
    }
    assert!(short < 3, "starts near an episode's end are drawn again");
    assert!(
        EpisodeStore::new(OBS, ACT, 5)
            .sample_slowness(1, H, &mut rng)
            .is_none()
    );
}

#[test]
fn a_lesson_step_reports_the_slowness_term_alone_and_moves_phi() {
    let cfg = RepresentationConfig {
        slowness_coef: 1.0,
        ..only(0.0, 0.0, 0.0, 0.0)
    };
    let store = store(4, 30, 23);
    let mut rng = StdRng::seed_from_u64(24);
    let mut repr = Representation::new(&cfg, H, OBS, ACT, Backend::Flex, 25);
    repr.begin_round(&store, &mut rng).unwrap();
    let batch = repr.sample_batch(&store, &mut rng).unwrap();
    let triples = batch.slowness.clone().expect("the term is on");
    assert!(batch.contrastive.is_none() && batch.stability_states.is_empty());
    // the value phi gives before the step, by hand
    let z = |rows: &[f32]| repr.encode_causal(rows).unwrap();
    let (z_now, z_next, z_far) = (
        z(&triples.states),
        z(&triples.next_states),
        z(&triples.far_states),
    );
    let mean_sq =
        |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>() / 2.0;
    let n = z_now.len() / 2;
    let expected = (0..n)
        .map(|i| {
            let r = 2 * i..2 * i + 2;
            mean_sq(&z_now[r.clone()], &z_next[r.clone()])
                + (1.0 - mean_sq(&z_now[r.clone()], &z_far[r])).max(0.0)
        })
        .sum::<f32>()
        / n as f32;
    let before = repr.encode_causal(&triples.states).unwrap();
    let losses = repr.update(&batch).unwrap();
    assert_eq!(
        (
            losses.reconstruction,
            losses.dynamics,
            losses.nce,
            losses.stability
        ),
        (None, None, None, None)
    );
    let slowness = losses.slowness.unwrap();
    assert!(
        (slowness - expected).abs() < 1e-4,
        "{slowness} vs {expected}"
    );
    assert!((losses.total - slowness).abs() < 1e-6);
    assert_ne!(
        repr.encode_causal(&triples.states).unwrap(),
        before,
        "phi moved"
    );
    // off by default: CSR's batches carry no triples and report no term
    let (_, csr, _) = step(&only(2.0, 1.0, 5.0, 0.1));
    assert_eq!(csr.slowness, None);
}
