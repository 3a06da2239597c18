//! MountainCar (Gymnasium `MountainCar-v0` dynamics).

use super::np_random::{NpRandom, uniform_state};
use super::spec::{EnvSpec, Unwrapped, classic};
use super::{Action, Env, Space, StateEnv, Step, cast_obs, reseed};
use crate::rng::Rng;

const MIN_POSITION: f64 = -1.2;
const MAX_POSITION: f64 = 0.6;
const MAX_SPEED: f64 = 0.07;
const GOAL_POSITION: f64 = 0.5;
const GOAL_VELOCITY: f64 = 0.0;
const FORCE: f64 = 0.001;
const GRAVITY: f64 = 0.0025;

/// The under-powered car in a valley; actions 0 (left), 1 (none), 2 (right).
#[derive(Debug, Clone)]
pub struct MountainCar {
    state: [f64; 2],
    obs: [f32; 2],
    rng: Rng,
}

impl MountainCar {
    /// A MountainCar whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        MountainCar {
            state: [0.0; 2],
            obs: [0.0; 2],
            rng: Rng::new(seed),
        }
    }
}

impl Env for MountainCar {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(super::draw::mountain_car(self.state[0], GOAL_POSITION))
    }
    crate::state::fields_state!("MountainCar"; state, obs, rng);

    fn observation_space(&self) -> Space {
        Space::Box {
            shape: vec![2],
            low: vec![MIN_POSITION as f32, -MAX_SPEED as f32],
            high: vec![MAX_POSITION as f32, MAX_SPEED as f32],
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(3)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        self.state = [self.rng.uniform_range(-0.6, -0.4), 0.0];
        cast_obs(&self.state, &mut self.obs);
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let action = action.index();
        let [mut position, mut velocity] = self.state;
        velocity += (action as f64 - 1.0) * FORCE + (3.0 * position).cos() * (-GRAVITY);
        velocity = velocity.clamp(-MAX_SPEED, MAX_SPEED);
        position += velocity;
        position = position.clamp(MIN_POSITION, MAX_POSITION);
        if position == MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }
        let terminated = position >= GOAL_POSITION && velocity >= GOAL_VELOCITY;
        self.state = [position, velocity];
        cast_obs(&self.state, &mut self.obs);
        Step {
            obs: &self.obs,
            reward: -1.0,
            terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

impl StateEnv for MountainCar {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
        cast_obs(&self.state, &mut self.obs);
    }
}

/// Gymnasium's initial state: position uniform in [−0.6, −0.4], velocity 0 (both cars).
pub(crate) fn initial_state(rng: &mut NpRandom) -> Vec<f64> {
    vec![uniform_state(rng, &[-0.6], &[-0.4])[0], 0.0]
}

/// `MountainCar-v0`: 200 steps.
pub const MOUNTAIN_CAR_V0: EnvSpec = EnvSpec {
    id: "MountainCar-v0",
    gymnasium: Some("MountainCar-v0"),
    max_steps: Some(200),
    own_limit: false,
    options: &[],
    observation_space: |_| MountainCar::new(0).observation_space(),
    action_space: || MountainCar::new(0).action_space(),
    make: |o, l, s| Ok(classic(MountainCar::new(s), &MOUNTAIN_CAR_V0, o, l, s)),
    unwrapped: Some(|s| Unwrapped::State(Box::new(MountainCar::new(s)))),
    initial_state: Some(initial_state),
};
