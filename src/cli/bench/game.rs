//! The Markov-game figure: Level-Based Foraging steps, against the `lbforaging` package.

use maces::env::Action;
use maces::env::game::GameId;
use std::hint::black_box;

/// Env steps per second (every player moves once a step) of Foraging-8x8-2p-2f-v3 with
/// random actions from an LCG, reset when an episode ends, one thread (median of blocks).
pub fn bench_lbf(steps: u64, blocks: usize) -> f64 {
    let Ok(id) = GameId::parse("Foraging-8x8-2p-2f-v3") else {
        unreachable!("a registered Level-Based Foraging id");
    };
    let Some(mut game) = id.make(None, 1) else {
        unreachable!("maces builds Level-Based Foraging itself");
    };
    game.reset(Some(1));
    let mut x = 7u64;
    let run = |n: u64| {
        for _ in 0..n {
            let mut acts = [Action::Discrete(0); 2];
            for a in &mut acts {
                x = x
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                *a = Action::Discrete((x >> 33) as usize % 6);
            }
            game.step(&acts);
            if black_box(game.last(0).done()) {
                game.reset(None);
            }
        }
    };
    super::median_rate(run, steps, blocks)
}

/// Runs `scripts/peer_lbf_speed.py`: the package's steps per second on the same game.
pub fn bench_peer_lbf(steps: u64) -> Result<f64, String> {
    let script =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_lbf_speed.py");
    super::run_peer(&script, &["--steps", &steps.to_string()], "steps_per_s")
}
