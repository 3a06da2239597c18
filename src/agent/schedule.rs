//! Schedules of hyperparameters over training (PPO's and DQN's learning rates, PPO's clip).

use serde::{Deserialize, Serialize};

/// How a hyperparameter moves over training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// Fixed.
    #[default]
    Constant,
    /// From its value down to 0 at `schedule_steps` env steps (SB3's `linear_schedule`:
    /// value × (1 − steps / total)).
    Linear,
}

impl Schedule {
    /// The value after `steps` of `total` env steps.
    pub fn at(self, initial: f64, steps: u64, total: u64) -> f64 {
        match self {
            Schedule::Constant => initial,
            Schedule::Linear => {
                let left = 1.0 - steps as f64 / total.max(1) as f64;
                initial * left.max(0.0)
            }
        }
    }
}
