//! HRAC's adjacency constraint (Zhang et al., "Generating Adjacency-Constrained Subgoals in
//! Hierarchical Reinforcement Learning", NeurIPS 2020; `method = "hrac"`).
//!
//! The subgoal space is cut into grid cells of `adjacency.cell_size`. [`AdjacencyGraph`]
//! records which cells the robot went between in fewer than k steps of one episode (HRAC's
//! k-step adjacency, k = its subgoal interval). An adjacency network `psi` embeds subgoal-space
//! points so that adjacent cells lie within `margin_pos` of each other and the others beyond
//! `margin_neg` ([`crate::loss::adjacency_loss`]), trained on pairs of explored cells
//! ([`Adjacency::update`]). The high level's actor loss then carries
//! `loss_coef * max(0, ||psi(z) - psi(z + sg)|| - m)` ([`crate::loss::adjacency_penalty`],
//! [`Adjacency::penalty`]): a subgoal that `psi` puts more than k steps away costs. The
//! penalty starts after `psi`'s first round ([`Adjacency::trained`]).
//!
//! Only the learner has any of this: actors act as any two-level agent does.

use std::collections::{BTreeSet, HashMap, HashSet};

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use csr_config::AdjacencyConfig;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::adam::FusedAdam;
use crate::device::Backend;
use crate::nn::{Mlp, MlpConfig};
use crate::representation::{row_count, tensor};
use crate::state::Persisted;
use crate::{AgentError, loss, state, weights};

/// The explored cells of the subgoal space and which of them are k-step adjacent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdjacencyGraph {
    dim: usize,
    cell_size: f32,
    k: usize,
    /// Every explored cell (integer coordinates), in the order first seen.
    cells: Vec<Vec<i32>>,
    /// Index into `cells` of each cell.
    #[serde(skip)]
    index: HashMap<Vec<i32>, u32>,
    /// Adjacent pairs of distinct cells, the smaller index first.
    edges: BTreeSet<(u32, u32)>,
}

impl AdjacencyGraph {
    /// An empty graph of `dim`-dimensional cells of side `cell_size`; cells are adjacent when an
    /// episode went between them in fewer than `k` steps.
    pub fn new(dim: usize, cell_size: f32, k: usize) -> Self {
        Self {
            dim,
            cell_size,
            k,
            cells: Vec::new(),
            index: HashMap::new(),
            edges: BTreeSet::new(),
        }
    }

    /// Explored cells.
    pub fn cells(&self) -> usize {
        self.cells.len()
    }

    /// Adjacent pairs of distinct cells.
    pub fn edges(&self) -> usize {
        self.edges.len()
    }

    /// Adds one episode's subgoal-space coordinates (row-major `[steps + 1, dim]`): every two
    /// states fewer than k steps apart make their cells adjacent (HRAC rounds to the nearest
    /// cell, as here).
    pub fn add_episode(&mut self, z: &[f32]) -> Result<(), AgentError> {
        let rows = row_count(z, self.dim, "subgoal-space coordinates")?;
        let cells: Vec<u32> = z.chunks_exact(self.dim).map(|row| self.cell(row)).collect();
        for i in 0..rows {
            for j in i + 1..rows.min(i + self.k) {
                let (a, b) = (cells[i].min(cells[j]), cells[i].max(cells[j]));
                if a != b {
                    self.edges.insert((a, b));
                }
            }
        }
        Ok(())
    }

    /// Whether cells `a` and `b` (indices) are adjacent; a cell is adjacent to itself.
    pub fn adjacent(&self, a: u32, b: u32) -> bool {
        a == b || self.edges.contains(&(a.min(b), a.max(b)))
    }

    /// The centre of cell `i` in subgoal-space units.
    fn centre(&self, i: u32) -> impl Iterator<Item = f32> + '_ {
        self.cells[i as usize]
            .iter()
            .map(|&c| c as f32 * self.cell_size)
    }

    /// `n` pairs of distinct explored cells (HRAC's pairs `i < j`) drawn uniformly with
    /// replacement, as `(centres of the first, centres of the second, 1 where adjacent)`,
    /// row-major; `None` while fewer than two cells have been explored.
    pub fn sample_pairs(
        &self,
        n: usize,
        rng: &mut impl Rng,
    ) -> Option<(Vec<f32>, Vec<f32>, Vec<f32>)> {
        let count = self.cells.len() as u32;
        if count < 2 {
            return None;
        }
        let (mut x, mut y, mut label) = (Vec::new(), Vec::new(), Vec::with_capacity(n));
        for _ in 0..n {
            let a = rng.random_range(0..count);
            // uniform over the other cells
            let b = (a + rng.random_range(1..count)) % count;
            x.extend(self.centre(a));
            y.extend(self.centre(b));
            label.push(if self.adjacent(a, b) { 1.0 } else { 0.0 });
        }
        Some((x, y, label))
    }

    /// The index of the cell of `row`, added if new.
    fn cell(&mut self, row: &[f32]) -> u32 {
        let key: Vec<i32> = row
            .iter()
            .map(|v| (v / self.cell_size).round() as i32)
            .collect();
        if let Some(&i) = self.index.get(&key) {
            return i;
        }
        let i = self.cells.len() as u32;
        self.cells.push(key.clone());
        self.index.insert(key, i);
        i
    }

    /// The index from cells, after decoding (it is not stored).
    fn reindex(&mut self) {
        self.index = (0..)
            .zip(&self.cells)
            .map(|(i, cell)| (cell.clone(), i))
            .collect();
    }
}

/// What one [`Adjacency::update`] round measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdjacencyRound {
    /// Mean [`loss::adjacency_loss`] over the round's steps.
    pub loss: f32,
    /// Share of adjacent pairs among those the round drew.
    pub adjacent_fraction: f32,
}

/// The adjacency network `psi`, its optimiser and the graph it learns from.
pub struct Adjacency {
    config: AdjacencyConfig,
    graph: AdjacencyGraph,
    /// `psi`, trained, on the autodiff device.
    net: Mlp,
    optim: ModuleOptimizer,
    /// Rounds of [`Adjacency::update`] that trained.
    rounds: u64,
    device: Device,
}

impl Adjacency {
    /// A fresh network over a `dim`-dimensional subgoal space with subgoal interval
    /// `subgoal_interval` (k where `config.k` is 0), on `backend`, seeded by `seed`.
    pub fn new(
        config: &AdjacencyConfig,
        dim: usize,
        subgoal_interval: usize,
        backend: Backend,
        seed: u64,
    ) -> Self {
        let device = backend.autodiff_device();
        device.seed(seed);
        let net = MlpConfig::new(dim, vec![config.hidden; 2], config.embedding_dim).init(&device);
        Self {
            graph: AdjacencyGraph::new(dim, config.cell_size, config.k_steps(subgoal_interval)),
            config: config.clone(),
            net,
            optim: FusedAdam::default().init(),
            rounds: 0,
            device,
        }
    }

    /// Whether `psi` has been trained at least once. Until then its distances are those of
    /// random weights, and the learner adds no penalty (HRAC's code adds it from the start).
    pub fn trained(&self) -> bool {
        self.rounds > 0
    }

    /// The graph of explored cells.
    pub fn graph(&self) -> &AdjacencyGraph {
        &self.graph
    }

    /// Adds one episode's subgoal-space coordinates to the graph
    /// ([`AdjacencyGraph::add_episode`]).
    pub fn add_episode(&mut self, z: &[f32]) -> Result<(), AgentError> {
        self.graph.add_episode(z)
    }

    /// `adjacency.updates_per_round` Adam steps of `psi` on [`loss::adjacency_loss`], each on
    /// `adjacency.batch_size` pairs of explored cells; `None` while fewer than two are.
    pub fn update(&mut self, rng: &mut impl Rng) -> Result<Option<AdjacencyRound>, AgentError> {
        let (steps, batch) = (self.config.updates_per_round, self.config.batch_size);
        let (mut loss_sum, mut adjacent) = (0.0f64, 0.0f64);
        for _ in 0..steps {
            let Some((x, y, label)) = self.graph.sample_pairs(batch, rng) else {
                return Ok(None);
            };
            adjacent += label.iter().map(|&l| f64::from(l)).sum::<f64>();
            let x = tensor(&x, batch, self.graph.dim, &self.device);
            let y = tensor(&y, batch, self.graph.dim, &self.device);
            let label = Tensor::from_data(TensorData::new(label, [batch]), &self.device);
            let loss = loss::adjacency_loss(
                self.net.forward(x),
                self.net.forward(y),
                label,
                self.config.margin_pos,
                self.config.margin_neg,
            );
            let grads = GradientsParams::from_grads(loss.backward(), &self.net);
            self.net = self.optim.step(self.config.lr, self.net.clone(), grads);
            loss_sum += f64::from(loss.into_scalar::<f32>());
        }
        self.rounds += 1;
        Ok(Some(AdjacencyRound {
            loss: (loss_sum / steps as f64) as f32,
            adjacent_fraction: (adjacent / (steps * batch) as f64) as f32,
        }))
    }

    /// `adjacency.loss_coef` times [`loss::adjacency_penalty`] of the subgoals `subgoal`
    /// (`[batch, dim]`, subgoal-space units, on the autodiff device: the high-level actor's
    /// output) set from the states at `z` (row-major, the same rows), with `psi` frozen: the
    /// term the high level's actor loss adds.
    pub fn penalty(&self, z: &[f32], subgoal: Tensor<2>) -> Result<Tensor<1>, AgentError> {
        let rows = row_count(z, self.graph.dim, "subgoal-space coordinates")?;
        let [batch, dim] = subgoal.dims();
        if (batch, dim) != (rows, self.graph.dim) {
            return Err(AgentError::Shape(format!(
                "adjacency penalty of {batch} subgoals of {dim} numbers from {rows} states of \
                 {} numbers",
                self.graph.dim
            )));
        }
        let frozen = self.net.valid(); // constants here: no gradient into psi
        let z = tensor(z, rows, self.graph.dim, &self.device);
        let margin = (self.config.margin_pos + self.config.margin_neg) / 2.0;
        let psi_state = frozen.forward(z.clone().inner()).autodiff();
        let psi_target = frozen.forward(z + subgoal);
        Ok(
            loss::adjacency_penalty(psi_state, psi_target, margin)
                .mul_scalar(self.config.loss_coef),
        )
    }

    /// The embeddings `psi(z)` of row-major subgoal-space points (diagnostics and tests).
    pub fn embed(&self, z: &[f32]) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(z, self.graph.dim, "subgoal-space coordinates")?;
        let z = tensor(z, rows, self.graph.dim, &self.device).inner();
        Ok(self
            .net
            .valid()
            .forward(z)
            .into_data()
            .try_into_vec::<f32>()
            .expect("f32 embeddings"))
    }

    /// `psi`'s weights (checkpoints).
    pub fn network_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.net.valid())
    }
}

impl Persisted for Adjacency {
    /// Everything [`Adjacency::load_state_bytes`] needs to go on as this one would: `psi`,
    /// its optimiser state and the graph.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        state::encode(&AdjacencyState {
            net: self.network_bytes()?,
            optim: state::optimizer_bytes(&self.optim)?,
            rounds: self.rounds,
            graph: self.graph.clone(),
        })
    }

    /// Loads what [`Adjacency::state_bytes`] wrote, from an `Adjacency` of the same config.
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        let saved: AdjacencyState = state::decode(bytes, "adjacency state")?;
        let g = &saved.graph;
        if (g.dim, g.cell_size, g.k) != (self.graph.dim, self.graph.cell_size, self.graph.k)
            || g.cells.iter().any(|cell| cell.len() != g.dim)
            || g.cells.iter().collect::<HashSet<_>>().len() != g.cells.len()
            || g.edges
                .iter()
                .any(|&(a, b)| a >= b || b as usize >= g.cells.len())
        {
            return Err(AgentError::CorruptState(format!(
                "an adjacency graph of {}-d cells of {} with k = {}, expected {}-d cells of {} \
                 with k = {}, or repeated cells, or edges between cells it lacks",
                g.dim, g.cell_size, g.k, self.graph.dim, self.graph.cell_size, self.graph.k
            )));
        }
        let mut net = self.net.valid();
        weights::load_bytes(&mut net, &saved.net)?;
        self.net = net.to_device(&self.device).train();
        self.optim = state::load_optimizer(FusedAdam::default().init(), &saved.optim)?;
        self.rounds = saved.rounds;
        self.graph = saved.graph;
        self.graph.reindex();
        Ok(())
    }
}

/// What [`Adjacency::state_bytes`] saves.
#[derive(Serialize, Deserialize)]
struct AdjacencyState {
    net: Vec<u8>,
    optim: Vec<u8>,
    rounds: u64,
    graph: AdjacencyGraph,
}
