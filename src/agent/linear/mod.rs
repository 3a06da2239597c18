//! Linear semi-gradient control over tile-coded features (Sutton & Barto §10.1): Sarsa or
//! Q-learning with q(s, a) = Σ over tilings of one weight per (tile, action).
//!
//! Invariant: each update moves every active weight of (s, a) by α·δ, with δ the TD error
//! of the one-step Sarsa or Q-learning target, so with one tiling and one bin per state it
//! is the tabular learner.

pub(crate) mod config;

use super::AgentError;
use super::td_rule::TdRule;
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use crate::discretize::Discretizer;
use crate::env::{Action, Space, Step};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// Everything that defines a tile-coded linear learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearConfig {
    /// `Sarsa` or `QLearning`.
    pub rule: TdRule,
    /// Step size per active weight (S&B use 0.5 / tilings).
    pub alpha: f64,
    /// Discount γ.
    pub gamma: f64,
    /// ε at step 0.
    pub eps_start: f64,
    /// Final ε.
    pub eps_final: f64,
    /// Steps of the linear ε decay.
    pub eps_decay_frames: u64,
    /// Number of tilings, each offset by 1/tilings of a tile.
    pub tilings: usize,
    /// Tiles per observation variable.
    pub bins: Vec<usize>,
    /// Range per observation variable (`None`: the observation space's).
    pub bounds: Option<Vec<(f32, f32)>>,
    /// Initial weight (q starts at tilings × this).
    pub initial_w: f64,
}

/// Semi-gradient Sarsa or Q-learning on tile-coded features.
#[derive(Debug, Clone)]
pub struct LinearAgent {
    cfg: LinearConfig,
    disc: Discretizer,
    cells: usize,
    n_actions: usize,
    w: Vec<f64>,
    explore: Rng,
    frame: u64,
    updates: u64,
    action: usize,
    pending: Option<usize>,
    last_td: f64,
}

impl LinearAgent {
    /// A learner for a `Box` observation space and `Discrete` actions.
    pub fn new(
        cfg: LinearConfig,
        observation: &Space,
        actions: &Space,
        seed: u64,
    ) -> Result<Self, AgentError> {
        let bad = |m: String| AgentError::Tabular(m);
        let na = actions.n().ok_or_else(|| {
            bad(format!(
                "tile-coded learners need Discrete actions, not {actions:?}"
            ))
        })?;
        if !matches!(cfg.rule, TdRule::Sarsa | TdRule::QLearning) {
            return Err(bad(format!(
                "tile-coded learners are Sarsa or Q-learning, not {:?}",
                cfg.rule
            )));
        }
        let bounds = match &cfg.bounds {
            Some(b) => b.clone(),
            None => observation.bounds(),
        };
        let t = cfg.tilings.max(1);
        // Tiling k is shifted by k/t of a tile: a fraction k/(t·bins) of the range.
        let offsets: Vec<f64> = (0..t)
            .map(|k| k as f64 / (t * cfg.bins.first().copied().unwrap_or(1)) as f64)
            .collect();
        let disc =
            Discretizer::new(&bounds, &cfg.bins, &offsets).map_err(|e| bad(e.to_string()))?;
        let cells = disc.cells_per_tiling() as usize;
        if cells.saturating_mul(t).saturating_mul(na) > 100_000_000 {
            return Err(bad("more than 1e8 weights".into()));
        }
        Ok(LinearAgent {
            w: vec![cfg.initial_w; cells * t * na],
            cfg,
            disc,
            cells,
            n_actions: na,
            explore: Rng::new(seed),
            frame: 0,
            updates: 0,
            action: 0,
            pending: None,
            last_td: 0.0,
        })
    }

    /// The weight index of tiling `t`'s active tile for `obs` (action 0).
    fn tile(&self, t: usize, obs: &[f32]) -> usize {
        (t * self.cells + self.disc.state_index(t, obs) as usize) * self.n_actions
    }
    /// q(obs, a).
    pub fn q(&self, obs: &[f32], a: usize) -> f64 {
        (0..self.disc.tilings())
            .map(|t| self.w[self.tile(t, obs) + a])
            .sum()
    }
    fn values(&self, obs: &[f32]) -> Vec<f64> {
        (0..self.n_actions).map(|a| self.q(obs, a)).collect()
    }
    fn epsilon_at(&self, t: u64) -> f64 {
        crate::agent::linear_epsilon(
            self.cfg.eps_start,
            self.cfg.eps_final,
            self.cfg.eps_decay_frames,
            t,
        )
    }
    /// ε-greedy at step `t`, greedy ties broken at random.
    fn behave(&mut self, obs: &[f32], t: u64) -> usize {
        if self.explore.uniform() < self.epsilon_at(t) {
            return self.explore.below(self.n_actions as u64) as usize;
        }
        let v = self.values(obs);
        let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let ties: Vec<usize> = (0..v.len()).filter(|&a| v[a] == m).collect();
        match ties.len() {
            1 => ties[0],
            n => ties[self.explore.below(n as u64) as usize],
        }
    }
}

impl Learner for LinearAgent {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        self.action = match self.pending.take() {
            Some(a) => a,
            None => self.behave(obs, self.frame),
        };
        Action::Discrete(self.action)
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        let a = self.action;
        let target = if step.terminated {
            step.reward
        } else {
            let v = match self.cfg.rule {
                TdRule::Sarsa => {
                    let a2 = self.behave(step.obs, self.frame + 1);
                    if !step.done() {
                        self.pending = Some(a2);
                    }
                    self.q(step.obs, a2)
                }
                _ => self
                    .values(step.obs)
                    .into_iter()
                    .fold(f64::NEG_INFINITY, f64::max),
            };
            step.reward + self.cfg.gamma * v
        };
        self.last_td = target - self.q(obs, a);
        for t in 0..self.disc.tilings() {
            let i = self.tile(t, obs) + a;
            self.w[i] += self.cfg.alpha * self.last_td;
        }
        self.updates += 1;
        self.frame += 1;
    }
    fn end_episode(&mut self) {
        self.pending = None;
    }
    fn counters(&self) -> Counters {
        Counters {
            steps: self.frame,
            updates: self.updates,
        }
    }
    fn scalars(&self) -> Scalars {
        Scalars {
            epsilon: Some(self.epsilon_at(self.frame)),
            loss: Some((self.last_td * self.last_td) as f32),
            value: None,
        }
    }
    crate::state::fields_state!("a tile-coding learner"; w, explore, frame, updates, action,
        pending, last_td);
    /// The tile weights as `w` `[tilings, tiles per tiling, actions]`.
    fn save(&self) -> Option<Tensors> {
        let mut t = Tensors::default();
        t.push_f64("w", self.w_shape(), &self.w);
        Some(t)
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        t.only(&["w"])?;
        let shape = self.w_shape();
        t.load_f64("w", &shape, &mut self.w)
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        Action::Discrete(crate::nn::argmax(&self.values(obs)))
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(self.values(obs))
    }
}

impl LinearAgent {
    fn w_shape(&self) -> Vec<usize> {
        vec![self.disc.tilings(), self.cells, self.n_actions]
    }
}
