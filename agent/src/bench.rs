//! Timing loops behind `csr bench learner`: the same work as
//! `../shared/bench/td3_update_torch.py`, so the numbers compare one to one.

use std::time::Instant;

use burn::tensor::{Tensor, TensorData};
use csr_config::{Config, RepresentationConfig, Td3Config};
use csr_protocol::Shapes;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::device::Backend;
use crate::episodes::{Episode, EpisodeStore};
use crate::representation::Representation;
use crate::td3::{ActionBounds, Batch, PolicyNet, Td3};

/// Sizes of the benchmarked TD3 update (the defaults of the PyTorch script).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Td3BenchShape {
    /// Observation size (29 ant numbers + 2-d subgoal).
    pub obs: usize,
    /// Action size.
    pub act: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Hidden width.
    pub hidden: usize,
}

impl Default for Td3BenchShape {
    fn default() -> Self {
        Self {
            obs: 31,
            act: 8,
            batch: 128,
            hidden: 300,
        }
    }
}

/// A fixed replay of random transitions, sampled uniformly like a buffer.
struct RandomReplay {
    shape: Td3BenchShape,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    rng: StdRng,
    // the sampled batch, reused
    b_obs: Vec<f32>,
    b_action: Vec<f32>,
    b_reward: Vec<f32>,
    b_next_obs: Vec<f32>,
    b_done: Vec<f32>,
}

impl RandomReplay {
    const SIZE: usize = 20_000;

    fn new(shape: Td3BenchShape, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let (obs, reward, next_obs) = (
            standard_normal(&mut rng, Self::SIZE * shape.obs),
            standard_normal(&mut rng, Self::SIZE),
            standard_normal(&mut rng, Self::SIZE * shape.obs),
        );
        let action = (0..Self::SIZE * shape.act)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        Self {
            shape,
            obs,
            action,
            reward,
            next_obs,
            rng,
            b_obs: Vec::new(),
            b_action: Vec::new(),
            b_reward: Vec::new(),
            b_next_obs: Vec::new(),
            b_done: vec![0.0; shape.batch],
        }
    }

    fn sample(&mut self) -> Batch<'_> {
        let (o, a) = (self.shape.obs, self.shape.act);
        self.b_obs.clear();
        self.b_action.clear();
        self.b_reward.clear();
        self.b_next_obs.clear();
        for _ in 0..self.shape.batch {
            let i = self.rng.random_range(0..Self::SIZE);
            self.b_obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            self.b_action
                .extend_from_slice(&self.action[i * a..(i + 1) * a]);
            self.b_reward.push(self.reward[i]);
            self.b_next_obs
                .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
        }
        Batch {
            obs: &self.b_obs,
            action: &self.b_action,
            reward: &self.b_reward,
            next_obs: &self.b_next_obs,
            done: &self.b_done,
        }
    }
}

/// TD3 updates per second on `backend` (20 warm-up updates, then `n` timed ones).
pub fn td3_updates_per_sec(backend: Backend, shape: Td3BenchShape, n: usize) -> f64 {
    let config = Td3Config {
        batch_size: shape.batch,
        hidden: shape.hidden,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(
        shape.obs,
        ActionBounds::symmetric(shape.act, 1.0),
        &config,
        backend,
        0,
    );
    let mut replay = RandomReplay::new(shape, 1);
    for _ in 0..20 {
        td3.update(&replay.sample()).expect("bench batch fits");
    }
    let start = Instant::now();
    for _ in 0..n {
        td3.update(&replay.sample()).expect("bench batch fits");
    }
    n as f64 / start.elapsed().as_secs_f64()
}

/// TD3 updates per second in the first and the last of `windows` windows of 500 updates on one
/// fixed batch with small negative rewards, on a thread of its own with denormal flushing `flush`
/// ([`crate::device::flush_denormals`]). Such steady, sparse-gradient training drives Adam's
/// moments of dead units into the subnormal range, which the random batches of
/// [`td3_updates_per_sec`] do not.
pub fn td3_sustained_updates_per_sec(backend: Backend, flush: bool, windows: usize) -> (f64, f64) {
    const WINDOW: usize = 500;
    std::thread::spawn(move || {
        crate::device::flush_denormals(flush);
        let shape = Td3BenchShape::default();
        let config = Td3Config {
            batch_size: shape.batch,
            hidden: shape.hidden,
            ..Td3Config::default()
        };
        let bounds = ActionBounds::symmetric(shape.act, 1.0);
        let mut td3 = Td3::new(shape.obs, bounds, &config, backend, 0);
        let (n, o, a) = (shape.batch, shape.obs, shape.act);
        let obs: Vec<f32> = (0..n * o)
            .map(|i| ((i * 7919) % 100) as f32 / 10.0)
            .collect();
        let next_obs: Vec<f32> = obs.iter().map(|x| x + 0.01).collect();
        let action: Vec<f32> = (0..n * a)
            .map(|i| ((i * 31) % 200) as f32 / 100.0 - 1.0)
            .collect();
        let reward: Vec<f32> = (0..n).map(|i| -((i % 10) as f32) / 10.0).collect();
        let done = vec![0.0; n];
        let batch = Batch {
            obs: &obs,
            action: &action,
            reward: &reward,
            next_obs: &next_obs,
            done: &done,
        };
        let mut rates = Vec::with_capacity(windows);
        for _ in 0..windows.max(1) {
            let start = Instant::now();
            for _ in 0..WINDOW {
                td3.update(&batch).expect("bench batch fits");
            }
            rates.push(WINDOW as f64 / start.elapsed().as_secs_f64());
        }
        (rates[0], rates[rates.len() - 1])
    })
    .join()
    .expect("the bench thread does not panic")
}

/// Microseconds per single-observation [`PolicyNet::act`] call on `backend`.
pub fn policy_act_micros(backend: Backend, shape: Td3BenchShape, n: usize) -> f64 {
    let config = Td3Config {
        hidden: shape.hidden,
        ..Td3Config::default()
    };
    let td3 = Td3::new(
        shape.obs,
        ActionBounds::symmetric(shape.act, 1.0),
        &config,
        backend,
        0,
    );
    let bytes = td3.actor_bytes().expect("actor bytes");
    let policy = PolicyNet::from_bytes(td3.spec().clone(), &bytes, backend).expect("same shape");
    let obs = vec![0.1; shape.obs];
    let mut sink = 0.0;
    for _ in 0..100 {
        sink += policy.act(&obs).expect("one row")[0];
    }
    let start = Instant::now();
    for _ in 0..n {
        sink += policy.act(&obs).expect("one row")[0];
    }
    let micros = start.elapsed().as_secs_f64() * 1e6 / n as f64;
    std::hint::black_box(sink);
    micros
}

/// A store of 20 episodes of 500 steps whose states and actions, `obs` and `act` numbers
/// wide, are standard normal draws from `rng`: the representation benchmark's data (also a
/// fixture for tests).
pub fn random_store(obs: usize, act: usize, rng: &mut StdRng) -> EpisodeStore {
    let mut store = EpisodeStore::new(obs, act, 20);
    for _ in 0..20 {
        store.push(Episode {
            observations: standard_normal(rng, 501 * obs),
            actions: standard_normal(rng, 500 * act),
        });
    }
    store
}

/// CSR representation updates per second on `backend`: one Adam step on `L_repr` (eq. 10, all
/// terms on, Table II/III sizes and batch, `representation.nce_negative_pool` =
/// `negative_pool`) over a store of 20 random 500-step episodes of `obs` observation and `act`
/// action numbers; sampling the batch is included, as in the learner. 3 warm-up steps, then
/// `n` timed ones.
pub fn representation_updates_per_sec(
    backend: Backend,
    obs: usize,
    act: usize,
    negative_pool: usize,
    n: usize,
) -> f64 {
    const WINDOW: usize = 20;
    let mut rng = StdRng::seed_from_u64(2);
    let store = random_store(obs, act, &mut rng);
    let config = RepresentationConfig {
        nce_negative_pool: negative_pool,
        ..RepresentationConfig::default()
    };
    let mut representation = Representation::new(&config, WINDOW, obs, act, backend, 3);
    representation
        .begin_round(&store, &mut rng)
        .expect("bench rows fit");
    let mut step = |rng: &mut StdRng| {
        let batch = representation
            .sample_batch(&store, rng)
            .expect("a filled store");
        representation.update(&batch).expect("bench batch fits");
    };
    for _ in 0..3 {
        step(&mut rng);
    }
    let start = Instant::now();
    for _ in 0..n {
        step(&mut rng);
    }
    n as f64 / start.elapsed().as_secs_f64()
}

/// Billions of multiply-adds per second of one `[size, size] x [size, size]` f32 product on
/// `backend`'s plain device (on the calling thread for flex; on the GPU for cuda): the ceiling
/// that the updates above, most of whose time is matrix products, run against (1 warm-up
/// product, then `n` timed ones).
pub fn matmul_gmacs_per_sec(backend: Backend, size: usize, n: usize) -> f64 {
    let device = backend.device();
    let mut rng = StdRng::seed_from_u64(4);
    let mut matrix = || {
        let data = standard_normal(&mut rng, size * size);
        Tensor::<2>::from_data(TensorData::new(data, [size, size]), &device)
    };
    let (a, b) = (matrix(), matrix());
    // reading one number back waits for the product on a backend that runs asynchronously
    let product = || {
        a.clone()
            .matmul(b.clone())
            .slice([0..1, 0..1])
            .into_scalar::<f32>()
    };
    let mut sink = product();
    let start = Instant::now();
    for _ in 0..n {
        sink += product();
    }
    let seconds = start.elapsed().as_secs_f64();
    std::hint::black_box(sink);
    (size * size * size * n) as f64 / seconds / 1e9
}

/// `n` standard normal draws from `rng`: the benchmarks' random data.
fn standard_normal(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| rng.sample::<f32, _>(StandardNormal))
        .collect()
}

/// A two-level trainer's run small enough for tests and quick checks: the default config with
/// no warm-up, 16-wide networks, batches of 16 and `H` = 20, on a 4-d point with 2-d goals and
/// subgoals.
pub fn small_run() -> (Config, Shapes) {
    let mut config = Config::from_toml_str("version = 1", "small_run.toml")
        .expect("the default config is valid");
    config.td3.warmup_steps = 0;
    config.td3.batch_size = 16;
    config.td3.hidden = 16;
    config.hierarchy.subgoal_interval = 20;
    let shapes = Shapes {
        task: "test".into(),
        obs_dim: 4,
        action_dim: 2,
        goal_dim: 2,
        subgoal_dim: 2,
    };
    (config, shapes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cargo test -p csr-agent --lib bench -- --ignored --nocapture` prints the numbers without
    /// building the `csr` binary.
    #[test]
    #[ignore = "timing, not a check"]
    fn print_numbers() {
        for &backend in Backend::ALL {
            let shape = Td3BenchShape::default();
            let u = td3_updates_per_sec(backend, shape, 200);
            let a = policy_act_micros(backend, shape, 2000);
            let r = representation_updates_per_sec(backend, 29, 8, 0, 10);
            println!(
                "{backend}: {u:.1} TD3 updates/s, {a:.1} µs per policy act, \
                 {r:.1} representation updates/s"
            );
        }
    }
}
