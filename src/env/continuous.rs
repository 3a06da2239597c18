//! Continuous-action classic control: Pendulum (`Pendulum-v1`) and MountainCarContinuous
//! (`MountainCarContinuous-v0`), with Gymnasium 1.4's dynamics.
//!
//! Invariant: every operation is done in the precision NumPy 2 does it in (NEP 50: a
//! Python float meeting a float32 scalar is cast to float32), so trajectories match
//! Gymnasium's bit for bit (checked against `shared/fixtures/continuous_gymnasium.json`).
//! Pendulum's torque term and MountainCarContinuous's state after its first step are
//! float32; everything else is f64.

use super::np_random::{NpRandom, uniform_state};
use super::spec::{EnvSpec, Unwrapped, classic};
use super::{Action, Env, Space, StateEnv, Step, numpy_square, reseed};
use crate::rng::Rng;
use std::f64::consts::PI;

const MAX_TORQUE: f32 = 2.0;
const MAX_SPEED: f64 = 8.0;
const DT: f64 = 0.05;
/// 3g / 2l with g = 10, l = 1.
const GRAVITY_TERM: f64 = 3.0 * 10.0 / 2.0;

/// The first value of a continuous action (0 for an empty or discrete one).
fn first(action: Action<'_>) -> f32 {
    match action {
        Action::Continuous(v) => v.first().copied().unwrap_or(0.0),
        Action::Discrete(a) => a as f32,
    }
}

/// Python's float `%` (the result takes the divisor's sign), as NumPy's `remainder`.
fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 && ((b < 0.0) != (m < 0.0)) {
        m + b
    } else {
        m
    }
}

/// An angle in [−π, π), as Gymnasium's `angle_normalize`.
pub fn angle_normalize(x: f64) -> f64 {
    py_mod(x + PI, 2.0 * PI) - PI
}

/// The inverted pendulum swing-up: torque in [−2, 2], observation (cos θ, sin θ, θ̇).
#[derive(Debug, Clone)]
pub struct Pendulum {
    state: [f64; 2],
    obs: [f32; 3],
    rng: Rng,
}

impl Pendulum {
    /// A pendulum whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Pendulum {
            state: [0.0; 2],
            obs: [0.0; 3],
            rng: Rng::new(seed),
        }
    }
    fn update_obs(&mut self) {
        let [th, thdot] = self.state;
        self.obs = [th.cos() as f32, th.sin() as f32, thdot as f32];
    }
}

impl Env for Pendulum {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(super::draw::pendulum(self.state[0]))
    }
    crate::state::fields_state!("Pendulum"; state, obs, rng);

    fn observation_space(&self) -> Space {
        Space::vector(vec![-1.0, -1.0, -8.0], vec![1.0, 1.0, 8.0])
    }
    fn action_space(&self) -> Space {
        Space::vector(vec![-MAX_TORQUE], vec![MAX_TORQUE])
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        self.state = [
            self.rng.uniform_range(-PI, PI),
            self.rng.uniform_range(-1.0, 1.0),
        ];
        self.update_obs();
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let [th, thdot] = self.state;
        // float32 throughout, as `np.clip(u, -2, 2)[0]` and `0.001 * u**2`, `3.0 * u`.
        let u = first(action).clamp(-MAX_TORQUE, MAX_TORQUE);
        // `u**2` of a NumPy float32 scalar is libm's `powf(u, 2)`, which is not always
        // `u * u` (glibc's powf errs by up to 0.82 ulp); the opaque exponent keeps the
        // compiler from rewriting the call as a multiplication.
        let torque_cost = 0.001f32 * u.powf(std::hint::black_box(2.0));
        let costs =
            numpy_square(angle_normalize(th)) + 0.1 * numpy_square(thdot) + f64::from(torque_cost);
        let accel = GRAVITY_TERM * th.sin() + f64::from(3.0f32 * u);
        let newthdot = (thdot + accel * DT).clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];
        self.update_obs();
        Step {
            obs: &self.obs,
            reward: -costs,
            terminated: false,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

impl StateEnv for Pendulum {
    fn state(&self) -> &[f64] {
        &self.state
    }
    fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
        self.update_obs();
    }
}

const MC_MIN_POSITION: f64 = -1.2;
const MC_MAX_POSITION: f64 = 0.6;
const MC_MAX_SPEED: f64 = 0.07;
const MC_GOAL_POSITION: f64 = 0.45;
const MC_POWER: f64 = 0.0015;

/// The car in a valley pushed by a force in [−1, 1]: −0.1·a² per step, +100 at the goal.
#[derive(Debug, Clone)]
pub struct MountainCarContinuous {
    state: [f64; 2],
    /// After its first step Gymnasium keeps the state as float32, and computes in it.
    single: bool,
    obs: [f32; 2],
    rng: Rng,
}

impl MountainCarContinuous {
    /// A car whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        MountainCarContinuous {
            state: [0.0; 2],
            single: false,
            obs: [0.0; 2],
            rng: Rng::new(seed),
        }
    }

    /// One step in f64 (the first of an episode, whose state is a float64 array).
    fn step_double(&self, a: f32) -> (f64, f64) {
        let [mut position, mut velocity] = self.state;
        let slope = 0.0025 * (3.0 * position).cos();
        velocity += if a < -1.0 {
            -MC_POWER - slope
        } else if a > 1.0 {
            MC_POWER - slope
        } else {
            // np.float32 force: `force * power - slope` is float32.
            f64::from(a * MC_POWER as f32 - slope as f32)
        };
        velocity = velocity.clamp(-MC_MAX_SPEED, MC_MAX_SPEED);
        position = (position + velocity).clamp(MC_MIN_POSITION, MC_MAX_POSITION);
        if position == MC_MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }
        (position, velocity)
    }

    /// One step in f32 (every later step: the state is a float32 array).
    fn step_single(&self, a: f32) -> (f32, f32) {
        let (mut position, mut velocity) = (self.state[0] as f32, self.state[1] as f32);
        let slope = 0.0025 * f64::from(3.0f32 * position).cos();
        let dv = if a < -1.0 {
            (-MC_POWER - slope) as f32
        } else if a > 1.0 {
            (MC_POWER - slope) as f32
        } else {
            a * MC_POWER as f32 - slope as f32
        };
        let (min_p, max_p, max_v) = (
            MC_MIN_POSITION as f32,
            MC_MAX_POSITION as f32,
            MC_MAX_SPEED as f32,
        );
        velocity = (velocity + dv).clamp(-max_v, max_v);
        position = (position + velocity).clamp(min_p, max_p);
        if position == min_p && velocity < 0.0 {
            velocity = 0.0;
        }
        (position, velocity)
    }
}

impl Env for MountainCarContinuous {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(super::draw::mountain_car(self.state[0], MC_GOAL_POSITION))
    }
    crate::state::fields_state!("MountainCarContinuous"; state, obs, rng);

    fn observation_space(&self) -> Space {
        Space::vector(
            vec![MC_MIN_POSITION as f32, -MC_MAX_SPEED as f32],
            vec![MC_MAX_POSITION as f32, MC_MAX_SPEED as f32],
        )
    }
    fn action_space(&self) -> Space {
        Space::vector(vec![-1.0], vec![1.0])
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        self.state = [self.rng.uniform_range(-0.6, -0.4), 0.0];
        self.single = false;
        self.obs = [self.state[0] as f32, self.state[1] as f32];
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let a = first(action);
        let (position, velocity) = if self.single {
            let (p, v) = self.step_single(a);
            (f64::from(p), f64::from(v))
        } else {
            self.step_double(a)
        };
        // Compared as Gymnasium does: in float32 once the state is float32.
        let terminated = if self.single {
            position as f32 >= MC_GOAL_POSITION as f32 && velocity >= 0.0
        } else {
            position >= MC_GOAL_POSITION && velocity >= 0.0
        };
        let mut reward = if terminated { 100.0 } else { 0.0 };
        reward -= f64::from(a) * f64::from(a) * 0.1;
        // `np.array([position, velocity], dtype=np.float32)`.
        self.obs = [position as f32, velocity as f32];
        self.state = [f64::from(self.obs[0]), f64::from(self.obs[1])];
        self.single = true;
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

impl StateEnv for MountainCarContinuous {
    fn state(&self) -> &[f64] {
        &self.state
    }
    /// Sets a float64 state, as after a reset (the next step computes in f64).
    fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
        self.single = false;
        self.obs = [state[0] as f32, state[1] as f32];
    }
}

/// Gymnasium's Pendulum initial state: angle uniform in ±π, velocity in ±1.
fn pendulum_initial_state(rng: &mut NpRandom) -> Vec<f64> {
    uniform_state(rng, &[-PI, -1.0], &[PI, 1.0])
}

/// `Pendulum-v1`: 200 steps.
pub const PENDULUM_V1: EnvSpec = EnvSpec {
    id: "Pendulum-v1",
    gymnasium: Some("Pendulum-v1"),
    max_steps: Some(200),
    own_limit: false,
    options: &[],
    observation_space: |_| Pendulum::new(0).observation_space(),
    action_space: || Pendulum::new(0).action_space(),
    make: |o, l, s| Ok(classic(Pendulum::new(s), &PENDULUM_V1, o, l, s)),
    unwrapped: Some(|s| Unwrapped::State(Box::new(Pendulum::new(s)))),
    initial_state: Some(pendulum_initial_state),
};

/// `MountainCarContinuous-v0`: 999 steps.
pub const MOUNTAIN_CAR_CONTINUOUS_V0: EnvSpec = EnvSpec {
    id: "MountainCarContinuous-v0",
    gymnasium: Some("MountainCarContinuous-v0"),
    max_steps: Some(999),
    own_limit: false,
    options: &[],
    observation_space: |_| MountainCarContinuous::new(0).observation_space(),
    action_space: || MountainCarContinuous::new(0).action_space(),
    make: |o, l, s| {
        let e = MountainCarContinuous::new(s);
        Ok(classic(e, &MOUNTAIN_CAR_CONTINUOUS_V0, o, l, s))
    },
    unwrapped: Some(|s| Unwrapped::State(Box::new(MountainCarContinuous::new(s)))),
    initial_state: Some(super::mountaincar::initial_state),
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_wraps_like_python() {
        assert_eq!(angle_normalize(0.0), 0.0);
        assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(py_mod(-1.0, 3.0), 2.0);
    }

    #[test]
    fn pendulum_clips_torque_and_rewards_nonpositive() {
        let mut a = Pendulum::new(1);
        let mut b = Pendulum::new(1);
        a.reset(Some(1));
        b.reset(Some(1));
        let ra = a.step(Action::Continuous(&[50.0])).reward;
        let rb = b.step(Action::Continuous(&[2.0])).reward;
        assert_eq!(ra, rb, "a torque beyond 2 is clipped to 2");
        assert!(ra <= 0.0);
        assert_eq!(a.state(), b.state());
    }

    #[test]
    fn mountain_car_reaches_goal_with_bang_bang() {
        let mut env = MountainCarContinuous::new(3);
        let mut obs = env.reset(Some(3)).to_vec();
        for _ in 0..999 {
            let a = if obs[1] >= 0.0 { 1.0 } else { -1.0 };
            let s = env.step(Action::Continuous(&[a]));
            obs = s.obs.to_vec();
            if s.terminated {
                assert!(s.reward > 99.0);
                return;
            }
        }
        panic!("bang-bang control reaches the goal well within 999 steps");
    }
}
