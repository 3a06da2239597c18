//! The rendering figure: Find the Goal frames per second.

use maces::env::Action;
use maces::stats::quantile;
use std::time::Instant;

/// Find the Goal frames rendered per second, one thread (median of blocks).
pub fn bench_render(frames: usize, blocks: usize) -> f64 {
    use maces::env::{Env, FindTheGoal, FindTheGoalConfig};
    let mut env = FindTheGoal::new(1, FindTheGoalConfig::default());
    env.reset(Some(1));
    let mut rng = maces::rng::Rng::new(2);
    let mut rates = Vec::new();
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..frames {
            if env.step(Action::Discrete(rng.below(4) as usize)).done() {
                env.reset(None);
            }
        }
        rates.push(frames as f64 / t.elapsed().as_secs_f64());
    }
    quantile(&rates, 0.5)
}
