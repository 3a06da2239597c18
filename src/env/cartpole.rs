//! CartPole (Gymnasium `CartPole-v1` dynamics, Euler integrator).

use super::np_random::{NpRandom, uniform_state};
use super::spec::{EnvSpec, Unwrapped, classic};
use super::{Action, Env, Space, StateEnv, Step, cast_obs, reseed};
use crate::rng::Rng;

const GRAVITY: f64 = 9.8;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = 1.0 + MASSPOLE;
const LENGTH: f64 = 0.5;
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const X_THRESHOLD: f64 = 2.4;

/// 12 degrees in radians, computed as Gymnasium does (`12 * 2 * pi / 360`).
fn theta_threshold() -> f64 {
    12.0 * 2.0 * std::f64::consts::PI / 360.0
}

/// The cart-pole balancing task; no time limit of its own (wrap in `TimeLimit`).
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    obs: [f32; 4],
    rng: Rng,
    theta_threshold: f64,
    steps_beyond_terminated: Option<u32>,
}

impl CartPole {
    /// A CartPole whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        CartPole {
            state: [0.0; 4],
            obs: [0.0; 4],
            rng: Rng::new(seed),
            theta_threshold: theta_threshold(),
            steps_beyond_terminated: None,
        }
    }

    /// One dynamics step without the `Env` bookkeeping; returns `terminated`.
    #[inline]
    #[allow(clippy::manual_range_contains)] // Gymnasium's exact comparisons (NaN included)
    pub fn step_state(&mut self, action: usize) -> bool {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        let x = x + TAU * x_dot;
        let x_dot = x_dot + TAU * xacc;
        let theta = theta + TAU * theta_dot;
        let theta_dot = theta_dot + TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];
        x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -self.theta_threshold
            || theta > self.theta_threshold
    }
}

impl Env for CartPole {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(super::draw::cartpole(
            self.state[0],
            self.state[2],
            X_THRESHOLD,
            LENGTH,
        ))
    }
    crate::state::fields_state!("CartPole"; state, obs, rng, steps_beyond_terminated);

    fn observation_space(&self) -> Space {
        let t = self.theta_threshold;
        Space::Box {
            shape: vec![4],
            // Gymnasium 1.x: the velocities are unbounded (±inf).
            low: vec![
                -(X_THRESHOLD * 2.0) as f32,
                f32::NEG_INFINITY,
                -(t * 2.0) as f32,
                f32::NEG_INFINITY,
            ],
            high: vec![
                (X_THRESHOLD * 2.0) as f32,
                f32::INFINITY,
                (t * 2.0) as f32,
                f32::INFINITY,
            ],
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        for s in &mut self.state {
            *s = self.rng.uniform_range(-0.05, 0.05);
        }
        self.steps_beyond_terminated = None;
        cast_obs(&self.state, &mut self.obs);
        &self.obs
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let action = action.index();
        let terminated = self.step_state(action);
        cast_obs(&self.state, &mut self.obs);
        // Gymnasium gives 1.0 on every step up to and including the terminating one,
        // and 0.0 for steps after termination (which it warns about).
        let reward = if !terminated {
            1.0
        } else {
            match self.steps_beyond_terminated {
                None => {
                    self.steps_beyond_terminated = Some(0);
                    1.0
                }
                Some(n) => {
                    self.steps_beyond_terminated = Some(n + 1);
                    0.0
                }
            }
        };
        Step {
            obs: &self.obs,
            reward,
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

impl StateEnv for CartPole {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
        self.steps_beyond_terminated = None;
        cast_obs(&self.state, &mut self.obs);
    }
}

/// Gymnasium's initial state: four values uniform in ±0.05.
fn initial_state(rng: &mut NpRandom) -> Vec<f64> {
    uniform_state(rng, &[-0.05; 4], &[0.05; 4])
}

fn spaces_of() -> (Space, Space) {
    let e = CartPole::new(0);
    (e.observation_space(), e.action_space())
}

/// `CartPole-v0`: 200 steps.
pub const CARTPOLE_V0: EnvSpec = EnvSpec {
    id: "CartPole-v0",
    gymnasium: Some("CartPole-v0"),
    max_steps: Some(200),
    own_limit: false,
    options: &[],
    observation_space: |_| spaces_of().0,
    action_space: || spaces_of().1,
    make: |o, l, s| Ok(classic(CartPole::new(s), &CARTPOLE_V0, o, l, s)),
    unwrapped: Some(|s| Unwrapped::State(Box::new(CartPole::new(s)))),
    initial_state: Some(initial_state),
};

/// `CartPole-v1`: 500 steps.
pub const CARTPOLE_V1: EnvSpec = EnvSpec {
    id: "CartPole-v1",
    gymnasium: Some("CartPole-v1"),
    max_steps: Some(500),
    make: |o, l, s| Ok(classic(CartPole::new(s), &CARTPOLE_V1, o, l, s)),
    ..CARTPOLE_V0
};
