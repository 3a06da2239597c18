//! Acrobot (Gymnasium `Acrobot-v1`, "book" dynamics, one RK4 step of dt = 0.2).

use super::np_random::{NpRandom, uniform_state};
use super::spec::{EnvSpec, Unwrapped, classic};
use super::{Action, Env, Space, StateEnv, Step, numpy_square, reseed};
use crate::rng::Rng;
use std::f64::consts::PI;

const DT: f64 = 0.2;
const L1: f64 = 1.0;
const M1: f64 = 1.0;
const M2: f64 = 1.0;
const LC1: f64 = 0.5;
const LC2: f64 = 0.5;
const I1: f64 = 1.0;
const I2: f64 = 1.0;
const G: f64 = 9.8;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
const TORQUES: [f64; 3] = [-1.0, 0.0, 1.0];

/// The two-link swing-up task; actions apply torque −1, 0, +1.
#[derive(Debug, Clone)]
pub struct Acrobot {
    state: [f64; 4],
    obs: [f32; 6],
    rng: Rng,
}

type Aug = [f64; 5];

fn dsdt(s: &Aug) -> Aug {
    let a = s[4];
    let (theta1, theta2, dtheta1, dtheta2) = (s[0], s[1], s[2], s[3]);
    let d1 =
        M1 * (LC1 * LC1) + M2 * ((L1 * L1) + (LC2 * LC2) + 2.0 * L1 * LC2 * theta2.cos()) + I1 + I2;
    let d2 = M2 * ((LC2 * LC2) + L1 * LC2 * theta2.cos()) + I2;
    let phi2 = M2 * LC2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -M2 * L1 * LC2 * numpy_square(dtheta2) * theta2.sin()
        - 2.0 * M2 * L1 * LC2 * dtheta2 * dtheta1 * theta2.sin()
        + (M1 * LC1 + M2 * L1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 =
        (a + d2 / d1 * phi1 - M2 * L1 * LC2 * numpy_square(dtheta1) * theta2.sin() - phi2)
            / (M2 * (LC2 * LC2) + I2 - numpy_square(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
}

fn axpy(y: &Aug, h: f64, k: &Aug) -> Aug {
    std::array::from_fn(|i| y[i] + h * k[i])
}

fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

impl Acrobot {
    /// An Acrobot whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Acrobot {
            state: [0.0; 4],
            obs: [0.0; 6],
            rng: Rng::new(seed),
        }
    }

    fn update_obs(&mut self) {
        let s = &self.state;
        self.obs = [
            s[0].cos() as f32,
            s[0].sin() as f32,
            s[1].cos() as f32,
            s[1].sin() as f32,
            s[2] as f32,
            s[3] as f32,
        ];
    }
}

impl Env for Acrobot {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(super::draw::acrobot(self.state[0], self.state[1]))
    }
    crate::state::fields_state!("Acrobot"; state, obs, rng);

    fn observation_space(&self) -> Space {
        let high = vec![1.0, 1.0, 1.0, 1.0, MAX_VEL_1 as f32, MAX_VEL_2 as f32];
        Space::Box {
            shape: vec![6],
            low: high.iter().map(|h| -h).collect(),
            high,
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(3)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        for s in &mut self.state {
            // Gymnasium draws float32 values in [-0.1, 0.1).
            *s = self.rng.uniform_range(-0.1, 0.1) as f32 as f64;
        }
        self.update_obs();
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let action = action.index();
        let s = self.state;
        let y0: Aug = [s[0], s[1], s[2], s[3], TORQUES[action]];
        let dt2 = DT / 2.0;
        let k1 = dsdt(&y0);
        let k2 = dsdt(&axpy(&y0, dt2, &k1));
        let k3 = dsdt(&axpy(&y0, dt2, &k2));
        let k4 = dsdt(&axpy(&y0, DT, &k3));
        let ns: [f64; 4] = std::array::from_fn(|i| {
            y0[i] + DT / 6.0 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i])
        });
        self.state = [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            ns[2].clamp(-MAX_VEL_1, MAX_VEL_1),
            ns[3].clamp(-MAX_VEL_2, MAX_VEL_2),
        ];
        let s = &self.state;
        let terminated = -s[0].cos() - (s[1] + s[0]).cos() > 1.0;
        self.update_obs();
        Step {
            obs: &self.obs,
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

impl StateEnv for Acrobot {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
        self.update_obs();
    }
}

/// Gymnasium's initial state: four values uniform in ±0.1, cast to float32.
fn initial_state(rng: &mut NpRandom) -> Vec<f64> {
    // `.astype(np.float32)`.
    uniform_state(rng, &[-0.1; 4], &[0.1; 4])
        .into_iter()
        .map(|x| f64::from(x as f32))
        .collect()
}

/// `Acrobot-v1`: 500 steps.
pub const ACROBOT_V1: EnvSpec = EnvSpec {
    id: "Acrobot-v1",
    gymnasium: Some("Acrobot-v1"),
    max_steps: Some(500),
    own_limit: false,
    options: &[],
    observation_space: |_| Acrobot::new(0).observation_space(),
    action_space: || Acrobot::new(0).action_space(),
    make: |o, l, s| Ok(classic(Acrobot::new(s), &ACROBOT_V1, o, l, s)),
    unwrapped: Some(|s| Unwrapped::State(Box::new(Acrobot::new(s)))),
    initial_state: Some(initial_state),
};
