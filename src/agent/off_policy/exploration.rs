//! Exploration noise of the continuous-action learners (DDPG, TD3): Gaussian or
//! Ornstein–Uhlenbeck, added to the actor's action in its [−1, 1] scale and clipped there.
//!
//! Invariant: one standard normal per action dimension per step, in dimension order, for
//! either kind (so the exploration generator's stream does not depend on the kind).

use crate::rng::Rng;
use crate::state::StateError;
use serde::{Deserialize, Serialize};

/// Exploration noise added to the actor's action (in its [−1, 1] scale).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// Independent N(0, σ²) per step.
    #[default]
    Gaussian,
    /// Ornstein–Uhlenbeck: x ← x + θ(0 − x)dt + σ√dt·N(0, 1), dt = 0.01, reset per episode
    /// (Stable-Baselines3's `OrnsteinUhlenbeckActionNoise`).
    OrnsteinUhlenbeck,
}

/// The Ornstein–Uhlenbeck time step (Stable-Baselines3's `dt`).
const DT: f64 = 0.01;

/// A noise process and its state (the OU process's x per action dimension).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionNoise {
    kind: Noise,
    std: f64,
    theta: f64,
    x: Vec<f64>,
}

impl ActionNoise {
    /// A process of `kind` with σ = `std` and (OU only) θ = `theta` over `dims` actions.
    pub fn new(kind: Noise, std: f64, theta: f64, dims: usize) -> Self {
        ActionNoise {
            kind,
            std,
            theta,
            x: vec![0.0; dims],
        }
    }

    /// Adds one draw to each action of `unit` and clips it to [−1, 1].
    pub fn perturb(&mut self, unit: &mut [f32], rng: &mut Rng) {
        for (u, x) in unit.iter_mut().zip(&mut self.x) {
            let eps = match self.kind {
                Noise::Gaussian => self.std * rng.normal(),
                Noise::OrnsteinUhlenbeck => {
                    *x += self.theta * (0.0 - *x) * DT + self.std * DT.sqrt() * rng.normal();
                    *x
                }
            };
            *u = (*u + eps as f32).clamp(-1.0, 1.0);
        }
    }

    /// Back to x = 0 (at each episode's end).
    pub fn reset(&mut self) {
        self.x.fill(0.0);
    }

    /// The process's state, for checkpoints.
    pub fn state(&self) -> &Vec<f64> {
        &self.x
    }

    /// Restores a state from [`ActionNoise::state`] of the learner `what`.
    pub fn restore(&mut self, x: Vec<f64>, what: &'static str) -> Result<(), StateError> {
        if x.len() != self.x.len() {
            return Err(StateError::Decode {
                what,
                message: format!(
                    "the saved noise has {} action dimensions, not {}",
                    x.len(),
                    self.x.len()
                ),
            });
        }
        self.x = x;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ou_follows_its_recursion_and_resets() {
        let mut n = ActionNoise::new(Noise::OrnsteinUhlenbeck, 0.5, 0.15, 1);
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        let mut x = 0.0f64;
        for _ in 0..50 {
            let mut u = [0.0f32];
            n.perturb(&mut u, &mut a);
            x += 0.15 * (0.0 - x) * 0.01 + 0.5 * 0.01f64.sqrt() * b.normal();
            assert_eq!(u[0], (x as f32).clamp(-1.0, 1.0));
        }
        assert_eq!(n.state(), &vec![x]);
        n.reset();
        assert_eq!(n.state(), &vec![0.0]);
        assert!(n.restore(vec![1.0, 2.0], "a test").is_err());
        n.restore(vec![0.25], "a test").expect("fits");
        assert_eq!(n.state(), &vec![0.25]);
    }

    #[test]
    fn gaussian_adds_sigma_times_a_normal_and_clips() {
        let mut n = ActionNoise::new(Noise::Gaussian, 0.3, 0.15, 2);
        let (mut a, mut b) = (Rng::new(3), Rng::new(3));
        let mut u = [0.1f32, 0.99];
        n.perturb(&mut u, &mut a);
        let want = [
            (0.1f32 + (0.3 * b.normal()) as f32).clamp(-1.0, 1.0),
            (0.99f32 + (0.3 * b.normal()) as f32).clamp(-1.0, 1.0),
        ];
        assert_eq!(u, want);
    }
}
