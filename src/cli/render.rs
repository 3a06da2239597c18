//! `maces render`: one episode of the Find the Goal room as PNG frames and a contact sheet.

use crate::Policy;
use anyhow::{Context, Result, bail};
use maces::env::{Action, Env, FindTheGoal, FindTheGoalConfig, Layout, find_the_goal_consts::SIDE};
use std::path::Path;

/// Frames shown on the contact sheet at most.
const SHEET_FRAMES: usize = 48;

/// Short names of the room's actions, in index order (turns add or subtract the turn angle).
const ACTION_NAMES: [&str; 4] = ["turn+", "turn-", "fwd", "back"];

/// Plays one episode from reset seed `seed` and writes its frames (scaled ×`scale`) and
/// a contact sheet of the first 48 into `out`.
pub fn render(seed: u64, policy: Policy, layout: Layout, out: &Path, scale: usize) -> Result<()> {
    if scale == 0 || scale > 16 {
        bail!("--scale {scale} is not allowed: 1 to 16");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let cfg = FindTheGoalConfig {
        layout,
        ..FindTheGoalConfig::default()
    };
    let mut env = FindTheGoal::new(seed, cfg);
    env.reset(Some(seed));
    let mut rng = maces::rng::Rng::new(seed ^ 0x5EED);
    let mut frames = vec![env.frame().to_vec()];
    let mut captions = vec!["0: start".to_string()];
    let (mut ret, mut done) = (0.0, false);
    while !done {
        let a = match policy {
            Policy::Oracle => env
                .oracle_plan()
                .and_then(|p| p.first().copied())
                .unwrap_or(0),
            Policy::Random => rng.below(4) as usize,
        };
        let s = env.step(Action::Discrete(a));
        ret += s.reward;
        done = s.done();
        captions.push(format!(
            "{}: {} r {:+.2}",
            frames.len(),
            ACTION_NAMES[a],
            s.reward
        ));
        frames.push(env.frame().to_vec());
    }
    for (i, f) in frames.iter().enumerate() {
        maces::frames::write_gray_png(
            &out.join(format!("frame_{i:03}.png")),
            SIDE,
            SIDE,
            f,
            scale,
        )?;
    }
    let shown: Vec<Vec<f32>> = frames.iter().take(SHEET_FRAMES).cloned().collect();
    let note = (frames.len() > SHEET_FRAMES).then(|| {
        format!(
            "frames {}–{} of {} are left out of this sheet (all are in frame_*.png)",
            SHEET_FRAMES,
            frames.len() - 1,
            frames.len()
        )
    });
    maces::frames::write_captioned_sheet(
        &out.join("sheet.png"),
        &shown,
        SIDE,
        8,
        &captions,
        note.as_deref(),
    )?;
    println!(
        "{} frames ({} actions, return {ret:.2}) written to {}; contact sheet {}",
        frames.len(),
        frames.len() - 1,
        out.display(),
        out.join("sheet.png").display()
    );
    Ok(())
}

/// What `maces render --stats N` measures over N resets of a layout.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomStats {
    /// Episodes the uniform random policy ends at the goal (within `max_steps`).
    pub random_success: f64,
    /// Mean length of the random policy's episodes.
    pub random_length: f64,
    /// Resets whose first frame shows part of the goal block.
    pub goal_in_view: f64,
    /// Mean shortest path (actions) from the start to the goal.
    pub oracle_mean: f64,
    /// Longest shortest path.
    pub oracle_max: usize,
}

/// Plays `episodes` resets (seeds 0..episodes) of `layout` with a uniform random policy
/// (episodes cut at `max_steps`) and asks the oracle for the shortest path of each.
pub fn room_stats(layout: Layout, episodes: u64, max_steps: usize) -> RoomStats {
    let cfg = FindTheGoalConfig {
        layout,
        max_steps,
        ..FindTheGoalConfig::default()
    };
    let mut env = FindTheGoal::new(0, cfg);
    let mut rng = maces::rng::Rng::new(0x5EED);
    let (mut wins, mut length, mut seen, mut oracle, mut longest) = (0u64, 0u64, 0u64, 0usize, 0);
    for seed in 0..episodes {
        env.reset(Some(seed));
        seen += u64::from(env.goal_in_view());
        let d = env.oracle_distance().unwrap_or(0);
        oracle += d;
        longest = longest.max(d);
        loop {
            let s = env.step(Action::Discrete(rng.below(4) as usize));
            length += 1;
            if s.terminated {
                wins += 1;
            }
            if s.done() {
                break;
            }
        }
    }
    let n = episodes.max(1) as f64;
    RoomStats {
        random_success: wins as f64 / n,
        random_length: length as f64 / n,
        goal_in_view: seen as f64 / n,
        oracle_mean: oracle as f64 / n,
        oracle_max: longest,
    }
}
