//! n-step returns for DQN (fasterRL's "N-steps for off-policy methods"): each stored
//! transition carries the discounted sum of up to n rewards and the state n steps on, and
//! its target bootstraps with γ^k for the k rewards it holds.
//!
//! Invariant: every own step ends up in exactly one stored transition as its first step;
//! a transition holds k = n rewards, or fewer only at an episode's end (then it bootstraps
//! with γ^k from the last state when the episode was cut by a time limit, and not at all
//! when it terminated).

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The discounted sum r_0 + γ r_1 + … of the rewards a transition holds.
pub fn n_step_return(gamma: f64, rewards: &[f64]) -> f64 {
    rewards
        .iter()
        .fold((0.0, 1.0), |(sum, g), r| (sum + g * r, g * gamma))
        .0
}

/// The terminal column of a transition holding `k` rewards: 1 when `terminal`, else the
/// share 1 − γ^(k−1) of the bootstrap removed, so that the one-step target
/// r + γ·(1 − column)·Q(s′) is the n-step target r + γ^k·Q(s′).
pub fn bootstrap_share(gamma: f64, k: usize, terminal: bool) -> f64 {
    if terminal {
        1.0
    } else {
        1.0 - gamma.powi(k.saturating_sub(1) as i32)
    }
}

/// One transition ready to store: first state, its action, the discounted reward sum and
/// how many rewards it holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Ready {
    pub s: Vec<f32>,
    pub a: u8,
    pub r: f64,
    pub k: usize,
}

/// The window of the last n own steps and the reward count of every stored transition.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct NStep {
    n: usize,
    gamma: f64,
    window: VecDeque<(Vec<f32>, u8, f64)>,
    /// Rewards held by the transition in each buffer slot.
    ks: Vec<u8>,
    /// Transitions completed by the last step (a workspace).
    #[serde(skip)]
    pub ready: Vec<Ready>,
}

impl NStep {
    /// A window of `n` steps at discount `gamma` over a buffer of `capacity` slots.
    pub fn new(n: usize, gamma: f64, capacity: usize) -> Self {
        NStep {
            n,
            gamma,
            window: VecDeque::with_capacity(n),
            ks: vec![1; capacity],
            ready: Vec::new(),
        }
    }

    /// Adds own step (s, a, r); fills [`NStep::ready`] with the transitions it completes,
    /// whose next state is this step's (all that are left when the episode is `done`).
    pub fn push(&mut self, s: &[f32], a: u8, r: f64, done: bool) {
        self.ready.clear();
        self.window.push_back((s.to_vec(), a, r));
        while self.window.len() == self.n || (done && !self.window.is_empty()) {
            let rewards: Vec<f64> = self.window.iter().map(|(_, _, r)| *r).collect();
            let r = n_step_return(self.gamma, &rewards);
            let k = self.window.len();
            if let Some((s, a, _)) = self.window.pop_front() {
                self.ready.push(Ready { s, a, r, k });
            }
        }
    }

    /// Notes that the transition in buffer `slot` holds `k` rewards.
    pub fn stored(&mut self, slot: usize, k: usize) {
        if let Some(x) = self.ks.get_mut(slot) {
            *x = k as u8;
        }
    }

    /// Turns a sampled batch's terminal column into each sample's [`bootstrap_share`].
    pub fn discount_column(&self, idx: &[usize], terminal: &mut [f32]) {
        for (t, &slot) in terminal.iter_mut().zip(idx) {
            let k = self.ks.get(slot).copied().unwrap_or(1);
            *t = bootstrap_share(self.gamma, usize::from(k), *t != 0.0) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rs(n: &NStep) -> Vec<(f32, f64, usize)> {
        n.ready.iter().map(|x| (x.s[0], x.r, x.k)).collect()
    }

    #[test]
    fn full_windows_then_the_tail_at_the_end() {
        let mut n = NStep::new(3, 0.5, 8);
        n.push(&[0.0], 0, 1.0, false);
        n.push(&[1.0], 0, 2.0, false);
        assert!(n.ready.is_empty(), "fewer than n steps: nothing yet");
        n.push(&[2.0], 0, 4.0, false);
        // 1 + 0.5·2 + 0.25·4 = 3, from state 0.
        assert_eq!(rs(&n), vec![(0.0, 3.0, 3)]);
        n.push(&[3.0], 0, 8.0, true);
        // The episode ends: 2 + 0.5·4 + 0.25·8 = 6 (k 3), then 4 + 0.5·8 = 8 (k 2), then 8 (k 1).
        assert_eq!(rs(&n), vec![(1.0, 6.0, 3), (2.0, 8.0, 2), (3.0, 8.0, 1)]);
        n.push(&[9.0], 0, 1.0, true);
        assert_eq!(rs(&n), vec![(9.0, 1.0, 1)], "a one-step episode");
    }

    #[test]
    fn the_terminal_column_carries_the_discount() {
        let mut n = NStep::new(3, 0.9, 4);
        n.stored(0, 3);
        n.stored(1, 1);
        n.stored(2, 2);
        let mut t = [0.0f32, 0.0, 1.0, 0.0];
        n.discount_column(&[0, 1, 2, 2], &mut t);
        // γ·(1 − t) = γ^k: k 3 → 1 − 0.81, k 1 → 0, terminal stays 1, k 2 → 1 − 0.9.
        let want = [1.0 - 0.81, 0.0, 1.0, 1.0 - 0.9];
        for (g, w) in t.iter().zip(want) {
            assert!((f64::from(*g) - w).abs() < 1e-6, "{t:?}");
        }
    }
}
