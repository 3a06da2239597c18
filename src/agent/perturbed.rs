//! A learner with a handicap (a heterogeneous team's odd member): it is paid its rewards
//! scaled, and one of its sensors reads with Gaussian noise.
//!
//! Invariant: the environment and the trial's episode rewards are untouched; only what
//! the inner learner is shown changes, so what it stores and shares is what it saw. One
//! noisy reading per observation: the next state it learns from is the state it acts on.

use super::own_rows::forward_to_inner;
use super::tensors::{TensorError, Tensors};
use super::traits::{Counters, Learner, Scalars};
use crate::env::{Action, Step};
use crate::rng::Rng;
use crate::sharing::Sharer;

/// `inner` shown `reward × scale`, and observation variable `noise.0` plus N(0, noise.1²).
pub struct Perturbed<L> {
    inner: L,
    scale: f64,
    noise: Option<(usize, f64)>,
    rng: Rng,
    /// The reading the inner learner acted on.
    seen: Vec<f32>,
    /// The last step's true next observation, and its reading.
    raw_next: Vec<f32>,
    next: Vec<f32>,
}

impl<L: Learner> Perturbed<L> {
    /// Wraps `inner`; the noise draws come from `seed`.
    pub fn new(inner: L, scale: f64, noise: Option<(usize, f64)>, seed: u64) -> Self {
        Perturbed {
            inner,
            scale,
            noise,
            rng: Rng::new(seed),
            seen: Vec::new(),
            raw_next: Vec::new(),
            next: Vec::new(),
        }
    }

    /// The sensor's reading of `obs` into `out`.
    fn read(noise: Option<(usize, f64)>, rng: &mut Rng, obs: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(obs);
        if let Some((i, std)) = noise
            && let Some(x) = out.get_mut(i)
        {
            *x += (rng.normal() * std) as f32;
        }
    }
}

impl<L: Learner> Learner for Perturbed<L> {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        if !self.raw_next.is_empty() && self.raw_next == obs {
            std::mem::swap(&mut self.seen, &mut self.next);
        } else {
            Self::read(self.noise, &mut self.rng, obs, &mut self.seen);
        }
        self.raw_next.clear();
        self.inner.act(&self.seen)
    }
    fn observe(&mut self, _obs: &[f32], step: &Step<'_>) {
        Self::read(self.noise, &mut self.rng, step.obs, &mut self.next);
        self.raw_next.clear();
        self.raw_next.extend_from_slice(step.obs);
        let seen = Step {
            obs: &self.next,
            reward: step.reward * self.scale,
            terminated: step.terminated,
            truncated: step.truncated,
        };
        self.inner.observe(&self.seen, &seen);
    }
    fn end_episode(&mut self) {
        self.raw_next.clear();
        self.inner.end_episode()
    }
    forward_to_inner!(
        counters,
        scalars,
        sharer,
        set_id,
        save,
        load,
        greedy,
        action_values
    );
    crate::state::wrapper_state!("a perturbed learner"; rng, seen, raw_next, next);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records what it is shown.
    #[derive(Default)]
    struct Recorder {
        acted: Vec<Vec<f32>>,
        learned: Vec<(Vec<f32>, Vec<f32>, f64)>,
    }

    impl Learner for Recorder {
        fn act(&mut self, obs: &[f32]) -> Action<'_> {
            self.acted.push(obs.to_vec());
            Action::Discrete(0)
        }
        fn observe(&mut self, obs: &[f32], step: &Step<'_>) {
            self.learned
                .push((obs.to_vec(), step.obs.to_vec(), step.reward));
        }
        fn counters(&self) -> Counters {
            Counters::default()
        }
    }

    #[test]
    fn one_reading_per_observation_and_scaled_rewards() {
        let mut p = Perturbed::new(Recorder::default(), 0.5, Some((1, 0.3)), 9);
        let obs = [[0.0f32, 1.0], [2.0, 3.0], [4.0, 5.0]];
        let _ = p.act(&obs[0]);
        for t in 0..2 {
            let step = Step {
                obs: &obs[t + 1],
                reward: 2.0,
                terminated: false,
                truncated: false,
            };
            p.observe(&obs[t], &step);
            let _ = p.act(&obs[t + 1]);
        }
        let r = &p.inner;
        for (t, (s, s2, reward)) in r.learned.iter().enumerate() {
            assert_eq!(*reward, 1.0, "paid half");
            assert_eq!(s, &r.acted[t], "learns on the state it acted on");
            assert_eq!(
                s2,
                &r.acted[t + 1],
                "the next state is the next one acted on"
            );
            assert_eq!(s[0], obs[t][0], "variable 0 reads true");
            assert_ne!(s[1], obs[t][1], "variable 1 is noisy");
            assert!((s[1] - obs[t][1]).abs() < 2.0, "noise of std 0.3");
        }
    }
}
