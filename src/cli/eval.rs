//! `maces eval`: a saved agent played greedily, its returns summarised.

use anyhow::Result;
use maces::env::EnvId;
use maces::experiment::evaluate::{EvalOptions, LoadedAgent, evaluate};
use std::path::PathBuf;

/// Arguments of `maces eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// A saved agent (`…/agents/<variant>/trial<k>-agent<i>/<tag>.safetensors`).
    pub path: PathBuf,
    /// Play in this environment instead of the one the agent was trained in (its spaces
    /// must fit the agent's).
    #[arg(long, value_name = "ID")]
    pub env: Option<EnvId>,
    /// Episodes to play.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Episode k resets the environment with seed S + k.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Take a uniformly random action with this probability (discrete actions only).
    #[arg(long, value_name = "E", default_value_t = 0.0)]
    pub epsilon: f64,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `maces eval`.
pub(crate) fn eval_command(args: EvalArgs) -> Result<()> {
    let mut agent = LoadedAgent::open(&args.path, args.env)?;
    let opts = EvalOptions {
        episodes: args.episodes,
        seed: args.seed,
        epsilon: args.epsilon,
    };
    let r = evaluate(&mut agent, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    let min = r.returns.iter().copied().fold(f64::INFINITY, f64::min);
    let max = r.returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean_len = r.lengths.iter().sum::<u64>() as f64 / r.episodes as f64;
    println!(
        "{}: {} episode(s) on {} (seeds {}…{}, ε = {})",
        args.path.display(),
        r.episodes,
        r.env,
        args.seed,
        args.seed + r.episodes as u64 - 1,
        args.epsilon
    );
    println!(
        "return {:.2} ± {:.2} (min {min}, max {max}); length {mean_len:.1} steps; success {:.1} % (return ≥ {})",
        r.mean_return,
        r.std_return,
        100.0 * r.success_rate,
        r.goal_bound
    );
    Ok(())
}
