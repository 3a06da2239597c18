//! Tabular temporal-difference control: Q-learning, Sarsa and Expected Sarsa on a Q table
//! stored as one flat array, with ε-greedy behaviour (ties broken at random).
//!
//! Invariant (Sutton & Barto §6.4–6.6): after the step (s, a, r, s′) the learner moves
//! Q(s, a) toward r (when s′ is terminal) or r + γ·v(s′), where v(s′) is max Q(s′, ·)
//! (Q-learning), Q(s′, a′) for the a′ it will really take next from s′ (Sarsa), or the
//! ε-greedy expectation of Q(s′, ·) (Expected Sarsa).

pub(crate) mod config;

pub use super::td_rule::TdRule;
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use super::{AgentError, linear_epsilon};
use crate::env::{Action, Space, Step};
use crate::nn::argmax;
use crate::replay::{Replay, Transition};
use crate::rng::Rng;
use crate::sharing::{OccupancyGrid, SharedBatch, Sharer};
use serde::{Deserialize, Serialize};

/// Importance sampling of off-policy Monte Carlo control (target: the greedy policy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Importance {
    /// On-policy: the ε-greedy behaviour is the policy learned about.
    #[default]
    None,
    /// Off-policy, ordinary importance sampling: Q ← Q + (W·G − Q)/N.
    Ordinary,
    /// Off-policy, weighted importance sampling: C += W, Q ← Q + (W/C)(G − Q) (§5.6).
    Weighted,
}

/// How the step size α is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepSize {
    /// α every time.
    Constant,
    /// 1 / N(s, a), N the visits of (s, a) so far (the sample average).
    InverseCount,
}

/// Everything that defines a tabular TD learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TabularConfig {
    /// The TD target.
    pub rule: TdRule,
    /// Step size (with `StepSize::Constant`).
    pub alpha: f64,
    /// Step-size schedule.
    pub step_size: StepSize,
    /// Discount γ.
    pub gamma: f64,
    /// ε at step 0.
    pub eps_start: f64,
    /// Final ε.
    pub eps_final: f64,
    /// Steps of the linear ε decay.
    pub eps_decay_frames: u64,
    /// Initial value of every Q entry (optimistic when above the returns).
    pub initial_q: f64,
    /// Treat time-limit truncation as terminal (no bootstrap).
    pub timeout_is_terminal: bool,
    /// Steps of the n-step rules (1 for the one-step ones).
    #[serde(default = "one")]
    pub n: usize,
    /// Monte Carlo: update only the first visit of each (state, action) in an episode.
    #[serde(default)]
    pub first_visit: bool,
    /// Monte Carlo: on-policy, or off-policy with ordinary or weighted importance sampling.
    #[serde(default)]
    pub importance: Importance,
    /// Transitions kept for MACES sharing (0: none kept, no sharing).
    #[serde(default)]
    pub buffer_size: usize,
}

/// What a sharing tabular learner keeps: its recent transitions (own and received), the
/// occupancy grid over them, and the provenance stamps of its own.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Shared {
    replay: Replay,
    grid: Option<OccupancyGrid>,
    id: u8,
    seq: u32,
}

impl Shared {
    /// Stores `t`, keeping the grid in step with the ring.
    fn store(&mut self, t: &Transition) {
        if self.replay.ring.is_full()
            && let Some(g) = self.grid.as_mut()
        {
            g.evict(self.replay.ring.next_slot() as u32);
        }
        let slot = self.replay.push(t);
        if let Some(g) = self.grid.as_mut() {
            g.insert(slot as u32, t.s, t.a as usize);
        }
    }
}

fn one() -> usize {
    1
}

/// A tabular TD learner over `Discrete` observations and actions.
#[derive(Debug, Clone)]
pub struct TabularAgent {
    cfg: TabularConfig,
    n_actions: usize,
    q: Vec<f64>,
    visits: Vec<u32>,
    explore: Rng,
    frame: u64,
    updates: u64,
    action: usize,
    /// Sarsa: the action already chosen for the next state.
    pending: Option<usize>,
    /// n-step rules: the last (state, action, reward) not yet updated, oldest first; Monte
    /// Carlo: the whole episode so far.
    window: std::collections::VecDeque<(usize, usize, f64)>,
    /// Monte Carlo: the behaviour probability of each action of the episode.
    behaviour: Vec<f64>,
    /// n-step Q: the behaviour probability of each action in the window.
    window_b: std::collections::VecDeque<f64>,
    /// Weighted importance sampling: the cumulative weights C(s, a).
    weights: Vec<f64>,
    /// The behaviour probability of the last action chosen.
    last_b: f64,
    /// Sharing: the transitions kept to teach from.
    shared: Option<Shared>,
    /// Off-policy Monte Carlo: a fixed target policy to evaluate (else the greedy one).
    target: Option<Vec<usize>>,
    last_td: f64,
}

impl TabularAgent {
    /// A learner for these spaces (both must be `Discrete`), exploring with `seed`.
    pub fn new(
        cfg: TabularConfig,
        observation: &Space,
        actions: &Space,
        seed: u64,
    ) -> Result<Self, AgentError> {
        let (Some(ns), Some(na)) = (observation.n(), actions.n()) else {
            return Err(AgentError::Tabular(format!(
                "tabular learners need Discrete observations and actions, not {observation:?} and {actions:?}"
            )));
        };
        if ns == 0 || na == 0 || ns.saturating_mul(na) > 100_000_000 {
            return Err(AgentError::Tabular(format!(
                "a Q table of {ns} states × {na} actions is out of range (1 to 1e8 entries)"
            )));
        }
        let keep = cfg.buffer_size;
        Ok(TabularAgent {
            q: vec![cfg.initial_q; ns * na],
            visits: vec![0; ns * na],
            cfg,
            n_actions: na,
            explore: Rng::new(seed),
            frame: 0,
            updates: 0,
            action: 0,
            pending: None,
            window: std::collections::VecDeque::new(),
            behaviour: Vec::new(),
            window_b: std::collections::VecDeque::new(),
            weights: Vec::new(),
            last_b: 1.0,
            shared: (keep > 0).then(|| Shared {
                replay: Replay::new(keep, 1, None),
                grid: None,
                id: 0,
                seq: 0,
            }),
            target: None,
            last_td: 0.0,
        })
    }

    /// Off-policy Monte Carlo evaluates this deterministic policy (one action per state)
    /// instead of improving the greedy one: Q estimates q_π (prediction, §5.5–5.6).
    pub fn with_target_policy(mut self, policy: Vec<usize>) -> Self {
        self.target = Some(policy);
        self
    }

    /// The target policy's action in `s`: the fixed one, or the first greedy action.
    fn target_action(&self, s: usize) -> usize {
        match &self.target {
            Some(p) => p.get(s).copied().unwrap_or(0),
            None => self.first_greedy(s),
        }
    }

    /// The Q table, `[state][action]` flattened.
    pub fn q_table(&self) -> &[f64] {
        &self.q
    }
    /// The greedy action of every state (the first of tied maxima).
    pub fn greedy_policy(&self) -> Vec<usize> {
        self.q.chunks(self.n_actions).map(argmax).collect()
    }
    /// ε for the step at global index `t`.
    fn epsilon_at(&self, t: u64) -> f64 {
        let c = &self.cfg;
        linear_epsilon(c.eps_start, c.eps_final, c.eps_decay_frames, t)
    }
    fn row(&self, s: usize) -> &[f64] {
        &self.q[s * self.n_actions..(s + 1) * self.n_actions]
    }
    /// A greedy action in `s`, ties broken uniformly at random.
    fn greedy(&mut self, s: usize) -> usize {
        let row = &self.q[s * self.n_actions..(s + 1) * self.n_actions];
        let m = max_of(row);
        let ties = row.iter().filter(|x| **x == m).count();
        let pick = if ties > 1 {
            self.explore.below(ties as u64) as usize
        } else {
            0
        };
        row.iter()
            .enumerate()
            .filter(|(_, x)| **x == m)
            .nth(pick)
            .map_or(0, |(a, _)| a)
    }
    /// An ε-greedy action in `s` for step `t`.
    fn behave(&mut self, s: usize, t: u64) -> usize {
        if self.explore.uniform() < self.epsilon_at(t) {
            self.explore.below(self.n_actions as u64) as usize
        } else {
            self.greedy(s)
        }
    }
    /// The first greedy action of `s` (the deterministic target policy of tree backup).
    fn first_greedy(&self, s: usize) -> usize {
        argmax(self.row(s))
    }

    /// Moves Q(s, a) toward `target`, with the configured step size.
    fn update(&mut self, s: usize, a: usize, target: f64) {
        let i = s * self.n_actions + a;
        self.visits[i] = self.visits[i].saturating_add(1);
        let alpha = match self.cfg.step_size {
            StepSize::Constant => self.cfg.alpha,
            StepSize::InverseCount => 1.0 / f64::from(self.visits[i]),
        };
        self.last_td = target - self.q[i];
        self.q[i] += alpha * self.last_td;
        self.updates += 1;
    }

    /// The n-step return of the oldest step in the window, bootstrapping on `boot` (the
    /// value at the state after the window's last step, `None` when it is terminal).
    fn window_return(&self, boot: Option<f64>) -> f64 {
        let gamma = self.cfg.gamma;
        match self.cfg.rule {
            TdRule::TreeBackup | TdRule::NStepQ => {
                let last = self.window.len() - 1;
                let mut g = match boot {
                    Some(b) => self.window[last].2 + gamma * b,
                    None => self.window[last].2,
                };
                for j in (1..=last).rev() {
                    let (sk, ak, _) = self.window[j];
                    let rk = self.window[j - 1].2;
                    let row = self.row(sk);
                    let v_bar = max_of(row);
                    let greedy = ak == self.first_greedy(sk);
                    let tail = match (self.cfg.rule, greedy) {
                        // Tree backup toward the greedy π: follow a_k where it is greedy.
                        (TdRule::TreeBackup, true) => g,
                        // Per-decision IS with a control variate: ρ(G − Q(s, a)) + V̄ with
                        // ρ = π/b = 1/b for the greedy action.
                        (TdRule::NStepQ, true) => {
                            (1.0 / self.window_b[j].max(1e-12)) * (g - row[ak]) + v_bar
                        }
                        // ρ = 0: only the expected value under π remains.
                        _ => v_bar,
                    };
                    g = rk + gamma * tail;
                }
                g
            }
            _ => {
                let (mut g, mut power) = (0.0, 1.0);
                for (_, _, r) in &self.window {
                    g += power * r;
                    power *= gamma;
                }
                match boot {
                    Some(b) => g + power * b,
                    None => g,
                }
            }
        }
    }

    /// The ε-greedy policy of state `s` at step `t`, ties of the maximum sharing its mass:
    /// π(a|s) for every action.
    fn egreedy_probs(&self, s: usize, t: u64) -> impl Iterator<Item = f64> + '_ {
        let eps = self.epsilon_at(t);
        let row = self.row(s);
        let m = max_of(row);
        let ties = row.iter().filter(|x| **x == m).count() as f64;
        let n = row.len() as f64;
        row.iter().map(move |q| {
            let greedy = if *q == m { (1.0 - eps) / ties } else { 0.0 };
            eps / n + greedy
        })
    }

    /// b(a|s) of the ε-greedy behaviour at step `t`.
    fn behaviour_prob(&self, s: usize, a: usize, t: u64) -> f64 {
        self.egreedy_probs(s, t).nth(a).unwrap_or(0.0)
    }

    /// Monte Carlo at the end of an episode: returns computed backward, each visited
    /// (state, action) moved toward its return (importance-weighted off-policy).
    fn monte_carlo_episode(&mut self) {
        let steps: Vec<(usize, usize, f64)> = self.window.drain(..).collect();
        let probs = std::mem::take(&mut self.behaviour);
        let first_index = |k: usize| {
            steps
                .iter()
                .position(|(s, a, _)| (*s, *a) == (steps[k].0, steps[k].1))
        };
        let (mut g, mut w) = (0.0, 1.0);
        for k in (0..steps.len()).rev() {
            let (s, a, r) = steps[k];
            g = self.cfg.gamma * g + r;
            match self.cfg.importance {
                Importance::None => {
                    if !self.cfg.first_visit || first_index(k) == Some(k) {
                        self.update(s, a, g);
                    }
                }
                Importance::Ordinary => self.update(s, a, w * g),
                Importance::Weighted => {
                    let i = s * self.n_actions + a;
                    if self.weights.is_empty() {
                        self.weights = vec![0.0; self.q.len()];
                    }
                    self.weights[i] += w;
                    self.last_td = g - self.q[i];
                    self.q[i] += (w / self.weights[i]) * self.last_td;
                    self.updates += 1;
                }
            }
            if self.cfg.importance != Importance::None {
                // The target policy is deterministic: before any other action the weight is
                // 0. Weighted: zero weights change nothing, so stop. Ordinary: the earlier
                // visits still count, each with W·G = 0.
                if a != self.target_action(s) {
                    if self.cfg.importance == Importance::Weighted {
                        break;
                    }
                    w = 0.0;
                } else {
                    w /= probs.get(k).copied().unwrap_or(1.0).max(1e-12);
                }
            }
        }
    }

    /// One step of the n-step rules: update the oldest step once the window is full, and
    /// every step left at the end of an episode.
    fn observe_n_step(&mut self, s: usize, s2: usize, step: &Step<'_>) {
        self.window.push_back((s, self.action, step.reward));
        self.window_b.push_back(self.last_b);
        let terminal = step.terminated || (step.truncated && self.cfg.timeout_is_terminal);
        let boot = (!terminal).then(|| match self.cfg.rule {
            TdRule::TreeBackup | TdRule::NStepQ => max_of(self.row(s2)),
            _ => {
                let a2 = self.behave(s2, self.frame + 1);
                if !step.done() {
                    self.pending = Some(a2);
                }
                self.row(s2)[a2]
            }
        });
        while self.window.len() >= self.cfg.n.max(1) || (step.done() && !self.window.is_empty()) {
            let g = self.window_return(boot);
            self.window_b.pop_front();
            if let Some((s0, a0, _)) = self.window.pop_front() {
                self.update(s0, a0, g);
            }
        }
        self.frame += 1;
    }

    /// v(s′) of the configured rule, choosing Sarsa's next action when it is needed.
    fn next_value(&mut self, s2: usize, episode_goes_on: bool) -> f64 {
        let t = self.frame + 1;
        match self.cfg.rule {
            TdRule::QLearning => max_of(self.row(s2)),
            TdRule::Sarsa => {
                let a2 = self.behave(s2, t);
                if episode_goes_on {
                    self.pending = Some(a2);
                }
                self.row(s2)[a2]
            }
            TdRule::ExpectedSarsa
            | TdRule::NStepSarsa
            | TdRule::TreeBackup
            | TdRule::NStepQ
            | TdRule::MonteCarlo => self
                .egreedy_probs(s2, t)
                .zip(self.row(s2))
                .map(|(p, q)| p * q)
                .sum(),
        }
    }
}

/// The largest value of a row of Q.
fn max_of(row: &[f64]) -> f64 {
    row.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// The state index a discrete observation carries.
fn state_of(obs: &[f32]) -> usize {
    obs.first().map_or(0, |x| *x as usize)
}

impl Learner for TabularAgent {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        let s = state_of(obs);
        self.action = match self.pending.take() {
            Some(a) => a,
            None => self.behave(s, self.frame),
        };
        let weighted = self.cfg.rule == TdRule::NStepQ
            || (self.cfg.rule == TdRule::MonteCarlo && self.cfg.importance != Importance::None);
        if weighted {
            self.last_b = self.behaviour_prob(s, self.action, self.frame);
        }
        Action::Discrete(self.action)
    }
    fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
        let (s, a, s2) = (state_of(obs), self.action, state_of(step.obs));
        if let Some(sh) = self.shared.as_mut() {
            let terminal = step.terminated || (step.truncated && self.cfg.timeout_is_terminal);
            sh.store(&Transition {
                s: obs,
                a: a as u8,
                r: step.reward as f32,
                terminal,
                s2: step.obs,
                origin: sh.id,
                seq: sh.seq,
            });
            sh.seq = sh.seq.wrapping_add(1);
        }
        if matches!(
            self.cfg.rule,
            TdRule::NStepSarsa | TdRule::TreeBackup | TdRule::NStepQ
        ) {
            self.observe_n_step(s, s2, step);
            return;
        }
        if self.cfg.rule == TdRule::MonteCarlo {
            // Monte Carlo learns from whole episodes: a time limit ends one like a terminal.
            self.window.push_back((s, a, step.reward));
            self.behaviour.push(self.last_b);
            if step.done() {
                self.monte_carlo_episode();
            }
            self.frame += 1;
            return;
        }
        let terminal = step.terminated || (step.truncated && self.cfg.timeout_is_terminal);
        let target = if terminal {
            step.reward
        } else {
            step.reward + self.cfg.gamma * self.next_value(s2, !step.done())
        };
        self.update(s, a, target);
        self.frame += 1;
    }
    fn end_episode(&mut self) {
        self.pending = None;
        self.window.clear();
        self.window_b.clear();
        self.behaviour.clear();
    }
    fn sharer(&mut self) -> Option<&mut dyn Sharer> {
        match self.shared {
            Some(_) => Some(self),
            None => None,
        }
    }
    fn set_id(&mut self, id: u8) {
        if let Some(sh) = self.shared.as_mut() {
            sh.id = id;
        }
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
    crate::state::fields_state!("a tabular learner"; q, visits, explore, frame, updates, action,
        pending, window, behaviour, window_b, weights, last_b, shared, target, last_td);
    /// The Q table as `q` `[states, actions]`.
    fn save(&self) -> Option<Tensors> {
        let mut t = Tensors::default();
        t.push_f64("q", self.q_shape(), &self.q);
        Some(t)
    }
    fn load(&mut self, t: &Tensors) -> Result<(), TensorError> {
        t.only(&["q"])?;
        let shape = self.q_shape();
        t.load_f64("q", &shape, &mut self.q)
    }
    fn greedy(&mut self, obs: &[f32]) -> Action<'_> {
        Action::Discrete(argmax(self.row(state_of(obs))))
    }
    fn action_values(&mut self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(self.row(state_of(obs)).to_vec())
    }
}

impl TabularAgent {
    fn q_shape(&self) -> Vec<usize> {
        vec![self.q.len() / self.n_actions, self.n_actions]
    }
}

/// A sharing tabular learner teaches from its kept transitions and learns from received
/// ones by one off-policy update each (Q-learning's target, or Expected Sarsa's; tree
/// backup uses Q-learning's, its one-step case).
impl Sharer for TabularAgent {
    fn grid(&self) -> Option<&OccupancyGrid> {
        self.shared.as_ref().and_then(|s| s.grid.as_ref())
    }
    fn made(&self) -> u32 {
        self.shared.as_ref().map_or(0, |s| s.seq)
    }
    fn teacher_view(&mut self) -> (&mut Replay, Option<&OccupancyGrid>) {
        // `sharer()` offers this face only with a buffer; without one an empty buffer
        // would teach nothing.
        let sh = self.shared.get_or_insert_with(|| Shared {
            replay: Replay::new(1, 1, None),
            grid: None,
            id: 0,
            seq: 0,
        });
        (&mut sh.replay, sh.grid.as_ref())
    }
    fn receive(&mut self, b: &SharedBatch, _teacher_priority: bool, _skip_known: bool) -> u64 {
        let mut stored = 0;
        for k in 0..b.len() {
            let (s, s2) = (
                &b.s[k * b.dim..(k + 1) * b.dim],
                &b.s2[k * b.dim..(k + 1) * b.dim],
            );
            let (si, ai, s2i) = (state_of(s), b.a[k] as usize, state_of(s2));
            if si * self.n_actions + ai >= self.q.len() || s2i * self.n_actions >= self.q.len() {
                continue;
            }
            let r = f64::from(b.r[k]);
            let target = if b.terminal[k] {
                r
            } else {
                let v = match self.cfg.rule {
                    TdRule::ExpectedSarsa => self.next_value(s2i, false),
                    _ => max_of(self.row(s2i)),
                };
                r + self.cfg.gamma * v
            };
            self.update(si, ai, target);
            if let Some(sh) = self.shared.as_mut() {
                sh.store(&Transition {
                    s,
                    a: b.a[k],
                    r: b.r[k],
                    terminal: b.terminal[k],
                    s2,
                    origin: b.origin[k],
                    seq: b.seq[k],
                });
            }
            stored += 1;
        }
        stored
    }
    fn keep_grid(&mut self, grid: OccupancyGrid) {
        if let Some(sh) = self.shared.as_mut() {
            sh.grid = Some(grid);
        }
    }
    fn keep_provenance(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(step_size: StepSize) -> TabularConfig {
        TabularConfig {
            rule: TdRule::QLearning,
            alpha: 0.5,
            step_size,
            gamma: 0.9,
            eps_start: 0.0,
            eps_final: 0.0,
            eps_decay_frames: 1,
            initial_q: 0.0,
            timeout_is_terminal: false,
            n: 1,
            first_visit: false,
            importance: Importance::None,
            buffer_size: 0,
        }
    }

    fn step(obs: &[f32], reward: f64, terminated: bool) -> Step<'_> {
        Step {
            obs,
            reward,
            terminated,
            truncated: false,
        }
    }

    #[test]
    fn inverse_count_step_size_is_the_sample_average() {
        let mut a = TabularAgent::new(
            cfg(StepSize::InverseCount),
            &Space::Discrete(2),
            &Space::Discrete(1),
            0,
        )
        .expect("spaces");
        for r in [1.0, 2.0, 6.0] {
            a.act(&[0.0]);
            a.observe(&[0.0], &step(&[1.0], r, true));
        }
        assert_eq!(a.q_table()[0], 3.0, "(1 + 2 + 6) / 3");
    }

    #[test]
    fn targets_bootstrap_except_at_terminal_states() {
        let mut a = TabularAgent::new(
            cfg(StepSize::Constant),
            &Space::Discrete(3),
            &Space::Discrete(1),
            0,
        )
        .expect("spaces");
        a.q[2] = 10.0;
        a.act(&[0.0]);
        a.observe(&[0.0], &step(&[2.0], 1.0, false));
        assert_eq!(a.q_table()[0], 0.5 * (1.0 + 0.9 * 10.0));
        a.act(&[1.0]);
        a.observe(&[1.0], &step(&[2.0], 1.0, true));
        assert_eq!(a.q_table()[1], 0.5, "a terminal step does not bootstrap");
    }

    #[test]
    fn sarsa_takes_the_next_action_it_bootstrapped_on() {
        let mut c = cfg(StepSize::Constant);
        c.rule = TdRule::Sarsa;
        c.eps_start = 1.0;
        c.eps_final = 1.0;
        let mut a =
            TabularAgent::new(c, &Space::Discrete(2), &Space::Discrete(4), 7).expect("spaces");
        a.q[4..8].copy_from_slice(&[1.0, 2.0, 3.0, 4.0]);
        a.act(&[0.0]);
        a.observe(&[0.0], &step(&[1.0], 0.0, false));
        let bootstrapped = a.pending.expect("a′ chosen");
        let expected = 0.5 * 0.9 * a.q[4 + bootstrapped];
        assert_eq!(a.q_table()[a.action], expected);
        let Action::Discrete(next) = a.act(&[1.0]) else {
            panic!("discrete")
        };
        assert_eq!(
            next, bootstrapped,
            "the action taken is the one bootstrapped on"
        );
        assert_eq!(
            TabularAgent::new(
                cfg(StepSize::Constant),
                &Space::Discrete(2),
                &Space::vector(vec![0.0], vec![1.0]),
                0
            )
            .err()
            .map(|e| e.to_string().contains("Discrete")),
            Some(true)
        );
    }

    #[test]
    fn tree_backup_cuts_the_trace_at_a_non_greedy_action() {
        let mut c = cfg(StepSize::Constant);
        c.rule = TdRule::TreeBackup;
        c.alpha = 1.0;
        c.gamma = 0.5;
        c.n = 2;
        let mut a =
            TabularAgent::new(c, &Space::Discrete(3), &Space::Discrete(2), 0).expect("spaces");
        a.q[2..4].copy_from_slice(&[5.0, 1.0]); // Q(1, ·): action 0 is greedy
        a.q[4..6].copy_from_slice(&[7.0, 7.0]);
        a.action = 0;
        a.observe(&[0.0], &step(&[1.0], 1.0, false));
        a.action = 1; // not the greedy action of state 1
        a.observe(&[1.0], &step(&[2.0], 2.0, false));
        assert_eq!(
            a.q_table()[0],
            1.0 + 0.5 * 5.0,
            "the trace stops at the non-greedy action"
        );
        let mut b = TabularAgent::new(a.cfg.clone(), &Space::Discrete(3), &Space::Discrete(2), 0)
            .expect("spaces");
        b.q[2..4].copy_from_slice(&[5.0, 1.0]);
        b.q[4..6].copy_from_slice(&[7.0, 7.0]);
        b.action = 0;
        b.observe(&[0.0], &step(&[1.0], 1.0, false));
        b.action = 0; // the greedy one: the trace goes on
        b.observe(&[1.0], &step(&[2.0], 2.0, false));
        assert_eq!(b.q_table()[0], 1.0 + 0.5 * (2.0 + 0.5 * 7.0));
    }

    /// Plays `steps` (state, action, reward) through the learner, the last one terminal.
    fn episode(a: &mut TabularAgent, steps: &[(usize, usize, f64)]) {
        for (k, &(s, act, r)) in steps.iter().enumerate() {
            let last = k + 1 == steps.len();
            let next = [if last { 9.0 } else { steps[k + 1].0 as f32 }];
            a.act(&[s as f32]);
            a.action = act;
            a.last_b = a.behaviour_prob(s, act, a.frame);
            a.observe(&[s as f32], &step(&next, r, last));
        }
    }

    fn monte_carlo(first_visit: bool, importance: Importance, step_size: StepSize) -> TabularAgent {
        let mut c = cfg(step_size);
        c.rule = TdRule::MonteCarlo;
        c.gamma = 1.0;
        c.eps_start = 1.0;
        c.eps_final = 1.0;
        c.first_visit = first_visit;
        c.importance = importance;
        TabularAgent::new(c, &Space::Discrete(10), &Space::Discrete(2), 0).expect("spaces")
    }

    #[test]
    fn monte_carlo_first_and_every_visit_returns_by_hand() {
        // 0 →(1) 0 →(2) 1 →(3) end, γ = 1: returns 6 and 5 for (0, 0), 3 for (1, 0).
        let steps = [(0, 0, 1.0), (0, 0, 2.0), (1, 0, 3.0)];
        let mut every = monte_carlo(false, Importance::None, StepSize::InverseCount);
        episode(&mut every, &steps);
        assert_eq!(
            (every.q_table()[0], every.q_table()[2]),
            (5.5, 3.0),
            "mean of 5 and 6"
        );
        let mut first = monte_carlo(true, Importance::None, StepSize::InverseCount);
        episode(&mut first, &steps);
        assert_eq!(
            (first.q_table()[0], first.q_table()[2]),
            (6.0, 3.0),
            "the first visit only"
        );
    }

    #[test]
    fn off_policy_monte_carlo_importance_weights_by_hand() {
        // ε = 1: the behaviour picks each of 2 actions with probability 1/2. Q(1, ·) = (0, 5)
        // makes action 1 greedy in state 1. Episode 0 →a0,(1) 1 →a1,(2) end, γ = 1.
        let steps = [(0, 0, 1.0), (1, 1, 2.0)];
        let mut w = monte_carlo(false, Importance::Weighted, StepSize::Constant);
        w.q[3] = 5.0;
        episode(&mut w, &steps);
        // Backward: C(1,1) = 1, Q(1,1) = 2; a1 greedy so W = 1/0.5 = 2;
        // C(0,0) = 2, Q(0,0) = 0 + (2/2)(3 − 0) = 3.
        assert_eq!((w.q_table()[3], w.q_table()[0]), (2.0, 3.0));
        let mut o = monte_carlo(false, Importance::Ordinary, StepSize::InverseCount);
        o.q[3] = 5.0;
        episode(&mut o, &steps);
        // Ordinary: Q(1,1) = 1·2; then W = 2 and Q(0,0) = W·G = 2·3.
        assert_eq!((o.q_table()[3], o.q_table()[0]), (2.0, 6.0));
        // A non-greedy last action stops the backward pass: nothing before it moves.
        let mut cut = monte_carlo(false, Importance::Weighted, StepSize::Constant);
        cut.q[2] = 5.0; // action 0 greedy in state 1, the episode takes action 1
        episode(&mut cut, &steps);
        assert_eq!((cut.q_table()[3], cut.q_table()[0]), (2.0, 0.0));
    }
}
