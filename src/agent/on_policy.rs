//! The on-policy core the policy learners sit on (CEM, REINFORCE, actor-critic and A2C
//! today; PPO next): one [`Rollout`] per environment of the steps since the last update,
//! and the returns computed from it (Monte-Carlo per episode, or n-step bootstrapped from
//! V where an episode was cut or the rollout stops mid-episode).
//!
//! Invariant: a rollout holds the steps of one policy only (the learner clears it at each
//! update), and every return is computed backwards in step order in f32, so a seed gives
//! the same returns whichever learner asks.

use crate::env::Step;

/// One agent's rollout as its peers learn from it under SEAC: the steps in update-batch
/// form (feature-major, `stride` lanes), the sender's own returns, and the log-probability
/// its policy gave each action it took.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SharedRollout {
    /// Observations `[dim][stride]`.
    pub obs: Vec<f32>,
    /// Padded lane count.
    pub stride: usize,
    /// Steps.
    pub n: usize,
    /// Discrete actions, one per step (categorical policies).
    pub discrete: Vec<usize>,
    /// Continuous actions `[dim][stride]` (Gaussian policies).
    pub continuous: Vec<f32>,
    /// The sender's returns (n-step or GAE, from its own V).
    pub returns: Vec<f32>,
    /// log π_sender(a|s) of each step, under the policy that acted.
    pub log_probs: Vec<f32>,
}

/// The face an on-policy learner shows the trial for SEAC (Christianos et al., 2020): it
/// holds each full rollout, hands it out, and learns from its own and its peers' at once.
pub trait RolloutSharer {
    /// From now on a full rollout waits for [`RolloutSharer::learn_with_peers`] instead
    /// of updating at once; false where the learner cannot (not actor-critic or A2C).
    fn hold_updates(&mut self) -> bool;
    /// A full rollout is waiting.
    fn rollout_ready(&self) -> bool;
    /// The waiting rollout, with returns and log-probabilities under the current networks.
    fn shared_rollout(&mut self) -> SharedRollout;
    /// One update on `own` (its [`RolloutSharer::shared_rollout`]) plus each peer's rollout
    /// weighted by `coef`·π_self(a|s)/(π_peer(a|s) + 10⁻⁷) in the policy and value terms
    /// (no entropy bonus on a peer's steps); then the rollout is dropped.
    fn learn_with_peers(&mut self, own: &SharedRollout, peers: &[&SharedRollout], coef: f64);
}

/// The action a step took: an index (categorical policy) or its unclipped values
/// (Gaussian policy).
#[derive(Debug, Clone, Copy)]
pub enum Taken<'a> {
    /// A discrete action.
    Index(usize),
    /// A continuous action before clipping to the box.
    Values(&'a [f32]),
}

/// Steps of one environment since the last update, sample-major.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Rollout {
    /// Observations, `[step][dim]`.
    pub(crate) obs: Vec<f32>,
    /// Discrete actions, one per step (categorical policies).
    pub(crate) discrete: Vec<usize>,
    /// Continuous actions, `[step][dim]` (Gaussian policies).
    pub(crate) continuous: Vec<f32>,
    /// Rewards, one per step.
    pub(crate) rewards: Vec<f32>,
    /// True where the episode ended after this step and nothing is bootstrapped.
    pub(crate) ends: Vec<bool>,
    /// Steps cut by the time limit, with the observation to bootstrap from.
    pub(crate) truncated: Vec<(usize, Vec<f32>)>,
    /// Observation after the last step.
    pub(crate) last_obs: Vec<f32>,
    /// Episode boundaries (CEM, REINFORCE): (first step, total reward).
    pub(crate) episodes: Vec<(usize, f64)>,
    episode_start: usize,
    episode_reward: f64,
}

impl Rollout {
    /// Appends the step that followed `obs` and the action taken there; a time-limit cut
    /// is kept to bootstrap from unless `timeout_is_terminal`.
    pub fn push(
        &mut self,
        obs: &[f32],
        taken: Taken<'_>,
        step: &Step<'_>,
        timeout_is_terminal: bool,
    ) {
        let cut = step.truncated && !step.terminated && !timeout_is_terminal;
        self.obs.extend_from_slice(obs);
        match taken {
            Taken::Index(i) => self.discrete.push(i),
            Taken::Values(v) => self.continuous.extend_from_slice(v),
        }
        self.rewards.push(step.reward as f32);
        self.ends.push(step.done());
        if cut {
            self.truncated
                .push((self.rewards.len() - 1, step.obs.to_vec()));
        }
        self.episode_reward += step.reward;
        if step.done() {
            self.episodes
                .push((self.episode_start, self.episode_reward));
            self.episode_start = self.rewards.len();
            self.episode_reward = 0.0;
        }
        self.last_obs.clear();
        self.last_obs.extend_from_slice(step.obs);
    }

    /// Steps held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when no step is held.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Forgets the steps (keeping the last observation).
    pub fn clear(&mut self) {
        let last = std::mem::take(&mut self.last_obs);
        *self = Rollout {
            last_obs: last,
            ..Rollout::default()
        };
    }

    /// Monte-Carlo returns of the finished episodes: the discounted reward to go from each
    /// step, or with `!reward_to_go` each episode's total reward at every step.
    pub fn episode_returns(&self, gamma: f32, reward_to_go: bool) -> Vec<f32> {
        let mut returns = vec![0.0f32; self.len()];
        for (i, &(start, total)) in self.episodes.iter().enumerate() {
            let end = self.episodes.get(i + 1).map_or(self.len(), |e| e.0);
            let mut acc = 0.0f32;
            for t in (start..end).rev() {
                acc = self.rewards[t] + gamma * acc;
                returns[t] = if reward_to_go { acc } else { total as f32 };
            }
        }
        returns
    }

    /// The observations [`Rollout::n_step_returns`] needs V of: each time-limit cut's,
    /// then the last observation when the rollout stops mid-episode.
    pub fn bootstrap_observations(&self) -> Vec<Vec<f32>> {
        let mut obs: Vec<Vec<f32>> = self.truncated.iter().map(|(_, o)| o.clone()).collect();
        if !self.ends_done() {
            obs.push(self.last_obs.clone());
        }
        obs
    }

    /// n-step returns over the whole rollout, bootstrapped with `values` (V of
    /// [`Rollout::bootstrap_observations`], in that order) and reset at episode ends.
    pub fn n_step_returns(&self, gamma: f32, values: &[f32]) -> Vec<f32> {
        // GAE with λ = 1 and V = 0 is the n-step return, bit for bit: every step's sum is
        // r + γ·(the next sum), the open end's starts from its bootstrap value.
        self.gae(gamma, 1.0, &vec![0.0; self.len()], values).1
    }

    /// GAE(λ) advantages and their returns (advantage + V) over the whole rollout, as
    /// Stable-Baselines3's `compute_returns_and_advantage`: `values` is V of every step's
    /// observation, `boot` V of [`Rollout::bootstrap_observations`] (a time-limit cut adds
    /// γ·V(its last observation) to its reward; an episode's end stops the sums).
    pub fn gae(
        &self,
        gamma: f32,
        lambda: f32,
        values: &[f32],
        boot: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let mut rewards = self.rewards.clone();
        for (k, (t, _)) in self.truncated.iter().enumerate() {
            rewards[*t] += gamma * boot[k];
        }
        let n = self.len();
        let last_v = if self.ends_done() {
            0.0
        } else {
            boot[self.truncated.len()]
        };
        let (mut adv, mut ret) = (vec![0.0; n], vec![0.0; n]);
        let mut acc = 0.0f32;
        for t in (0..n).rev() {
            let (next_v, keep) = match (self.ends[t], t + 1 < n) {
                (true, _) => (0.0, 0.0),
                (false, true) => (values[t + 1], 1.0),
                (false, false) => (last_v, 1.0),
            };
            let delta = rewards[t] + gamma * next_v * keep - values[t];
            acc = delta + gamma * lambda * keep * acc;
            adv[t] = acc;
            ret[t] = acc + values[t];
        }
        (adv, ret)
    }

    /// True when the last step ended its episode (or there is none).
    fn ends_done(&self) -> bool {
        self.ends.last().copied().unwrap_or(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(obs: &[f32], reward: f64, terminated: bool, truncated: bool) -> Step<'_> {
        Step {
            obs,
            reward,
            terminated,
            truncated,
        }
    }

    #[test]
    fn episode_returns_discount_backwards_per_episode() {
        let mut r = Rollout::default();
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[1.0], 1.0, false, false),
            false,
        );
        r.push(
            &[1.0],
            Taken::Index(1),
            &step(&[2.0], 2.0, true, false),
            false,
        );
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[1.0], 4.0, true, false),
            false,
        );
        // Episode 1: 1 + 0.5·2 = 2, then 2; episode 2: 4.
        assert_eq!(r.episode_returns(0.5, true), vec![2.0, 2.0, 4.0]);
        assert_eq!(r.episode_returns(0.5, false), vec![3.0, 3.0, 4.0]);
    }

    #[test]
    fn gae_with_lambda_one_is_the_n_step_return_and_zero_is_td() {
        let mut r = Rollout::default();
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[9.0], 1.0, false, true),
            false,
        );
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[1.0], 2.0, false, false),
            false,
        );
        r.push(
            &[1.0],
            Taken::Index(0),
            &step(&[2.0], 3.0, true, false),
            false,
        );
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[3.0], 4.0, false, false),
            false,
        );
        let values = [0.5, 0.25, 1.5, 2.0];
        let boot = [10.0, 4.0];
        let (adv, ret) = r.gae(0.5, 1.0, &values, &boot);
        // λ = 1: returns are the discounted sums to each episode's end, the cut one
        // bootstrapped from V(its last observation) = 10, the open one from V(last) = 4.
        let want = [1.0 + 0.5 * 10.0, 2.0 + 0.5 * 3.0, 3.0, 4.0 + 0.5 * 4.0];
        assert_eq!(ret, want);
        for t in 0..4 {
            assert_eq!(adv[t], ret[t] - values[t]);
        }
        // λ = 0: one-step TD errors, the cut bootstrapping from its own last observation.
        let (adv0, _) = r.gae(0.5, 0.0, &values, &boot);
        let want = [
            1.0 + 0.5 * 10.0 - 0.5,
            2.0 + 0.5 * 1.5 - 0.25,
            3.0 - 1.5,
            4.0 + 0.5 * 4.0 - 2.0,
        ];
        assert_eq!(adv0, want);
    }

    #[test]
    fn n_step_returns_bootstrap_cuts_and_the_open_end() {
        let mut r = Rollout::default();
        // A time-limit cut at step 0, then two steps of an open episode.
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[9.0], 1.0, false, true),
            false,
        );
        r.push(
            &[0.0],
            Taken::Index(0),
            &step(&[1.0], 1.0, false, false),
            false,
        );
        r.push(
            &[1.0],
            Taken::Index(0),
            &step(&[2.0], 1.0, false, false),
            false,
        );
        assert_eq!(r.bootstrap_observations(), vec![vec![9.0], vec![2.0]]);
        // V(cut obs) = 10, V(last) = 4, γ = 0.5.
        let ret = r.n_step_returns(0.5, &[10.0, 4.0]);
        assert_eq!(
            ret,
            vec![1.0 + 0.5 * 10.0, 1.0 + 0.5 * 3.0, 1.0 + 0.5 * 4.0]
        );
        // With timeout_is_terminal the cut bootstraps nothing.
        let mut t = Rollout::default();
        t.push(
            &[0.0],
            Taken::Index(0),
            &step(&[9.0], 1.0, false, true),
            true,
        );
        assert!(t.bootstrap_observations().is_empty());
        assert_eq!(t.n_step_returns(0.5, &[]), vec![1.0]);
    }
}
