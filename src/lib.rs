#![warn(missing_docs)]
//! maces: multi-agent deep reinforcement learning with cooperative experience sharing (MACES).
//!
//! Layers, lowest first: [`rng`], [`env`], [`nn`], [`replay`], [`discretize`] know nothing
//! of agents; [`sharing`] moves experiences between replay buffers; [`agent`] holds the
//! learner families (DQN, tabular, tile-coded linear, policy gradient, DDPG) and their
//! [registry](agent::registry); [`experiment`] reads config files and runs seeded trials of
//! agents, reporting to observers; [`stats`] and [`report`] turn results into tables and
//! plots. `docs/architecture.md` walks one environment step through them.

pub mod agent;
pub mod discretize;
pub mod env;
pub mod experiment;
mod font;
pub mod frames;
pub mod image;
pub mod nn;
pub mod queue;
pub mod replay;
pub mod report;
pub mod rng;
pub mod sharing;
pub mod state;
pub mod stats;
pub mod tensorboard;
