//! `maces render`: one episode of the Find the Goal room as PNG frames and a contact sheet.

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use maces::env::{Action, Env, FindTheGoal, FindTheGoalConfig, Layout, find_the_goal_consts::SIDE};
use std::path::{Path, PathBuf};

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

/// Environments `maces render` can draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RenderEnv {
    /// The Find the Goal room.
    FindTheGoal,
}

/// The Find the Goal layouts `maces render` can draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RoomLayout {
    /// 7 × 7 floor, start, heading and goal at random (ours).
    Random,
    /// The original mission: 7 × 7 floor, start on the near row facing the far wall, the
    /// goal on the second row from the far wall, in one of its 3 middle cells.
    Classroom,
}

impl RoomLayout {
    pub fn layout(self) -> maces::env::Layout {
        match self {
            RoomLayout::Random => maces::env::Layout::Random,
            RoomLayout::Classroom => maces::env::Layout::Classroom,
        }
    }
}

/// Who acts in `maces render`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Policy {
    /// Uniform random actions.
    Random,
    /// The shortest path to the goal.
    Oracle,
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Environment (only find-the-goal has pictures).
    #[arg(long, value_enum, default_value_t = RenderEnv::FindTheGoal)]
    pub env: RenderEnv,
    /// Reset seed (start, heading and goal).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Who acts.
    #[arg(long, value_enum, default_value_t = Policy::Random)]
    pub policy: Policy,
    /// The room's layout.
    #[arg(long, value_enum, default_value_t = RoomLayout::Random)]
    pub layout: RoomLayout,
    /// Output folder (not needed with --stats).
    #[arg(long, required_unless_present = "stats")]
    pub out: Option<PathBuf>,
    /// Pixel scale of the frame files (1 to 16).
    #[arg(long, default_value_t = 4)]
    pub scale: usize,
    /// Instead of frames: over N resets, the random policy's success rate and episode
    /// length (1000-action episodes), how often the goal is in view at the start, and
    /// the oracle's mean shortest path.
    #[arg(long, value_name = "N")]
    pub stats: Option<u64>,
}

/// `maces render`: frames of one episode, or a layout's statistics with `--stats`.
pub fn render_command(args: RenderArgs) -> Result<()> {
    let RenderArgs {
        env: RenderEnv::FindTheGoal,
        seed,
        policy,
        layout,
        out,
        scale,
        stats,
    } = args;
    match (stats, out) {
        (Some(n), _) => {
            if n == 0 || n > 1_000_000 {
                anyhow::bail!("--stats {n} is not allowed: 1 to 1000000 resets");
            }
            let quota = maces::env::FindTheGoalConfig::default().max_steps;
            let s = room_stats(layout.layout(), n, quota);
            println!(
                "{layout:?} room, {n} resets: random policy reaches the goal in {:.1} % of \
             {quota}-action episodes, mean length {:.1}; goal in view at the start \
             {:.1} %; oracle path mean {:.2}, longest {}",
                100.0 * s.random_success,
                s.random_length,
                100.0 * s.goal_in_view,
                s.oracle_mean,
                s.oracle_max
            );
            Ok(())
        }
        (None, Some(out)) => render(seed, policy, layout.layout(), &out, scale),
        (None, None) => anyhow::bail!("give --out DIR (or --stats N)"),
    }
}
