#![warn(missing_docs)]
//! maces: multi-agent deep reinforcement learning with cooperative experience sharing (MACES).
//!
//! Layers, lowest first: [`rng`], [`env`], [`nn`], [`replay`] know nothing of agents;
//! [`agent`] builds a Double DQN learner on them; [`experiment`] runs seeded trials of
//! agents from a config file and reports to observers.

pub mod agent;
pub mod discretize;
pub mod env;
pub mod experiment;
mod font;
pub mod frames;
pub mod nn;
pub mod replay;
pub mod report;
pub mod rng;
pub mod sharing;
pub mod stats;
pub mod tensorboard;
