//! `maces render`: one episode of the Find the Goal room as PNG frames and a contact sheet.

use crate::Policy;
use anyhow::{Context, Result, bail};
use maces::env::{Action, Env, FindTheGoal, FindTheGoalConfig, find_the_goal_consts::SIDE};
use std::path::Path;

/// Frames shown on the contact sheet at most.
const SHEET_FRAMES: usize = 48;

/// Short names of the room's actions, in index order (turns add or subtract the turn angle).
const ACTION_NAMES: [&str; 4] = ["turn+", "turn-", "fwd", "back"];

/// Plays one episode from reset seed `seed` and writes its frames (scaled ×`scale`) and
/// a contact sheet of the first 48 into `out`.
pub fn render(seed: u64, policy: Policy, out: &Path, scale: usize) -> Result<()> {
    if scale == 0 || scale > 16 {
        bail!("--scale {scale} is not allowed: 1 to 16");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut env = FindTheGoal::new(seed, FindTheGoalConfig::default());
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
