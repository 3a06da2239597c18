//! `maces render`: one episode as PNG frames, an animated GIF and a contact sheet: the Find
//! the Goal room (random, oracle), any environment with random actions, or a saved agent.

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use maces::env::{
    Action, Env, EnvId, FindTheGoal, FindTheGoalConfig, Layout, find_the_goal_consts::SIDE,
};
use maces::experiment::evaluate::LoadedAgent;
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
            _ => rng.below(4) as usize,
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
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Policy {
    /// Uniform random actions.
    Random,
    /// The shortest path to the goal (Find the Goal only).
    Oracle,
    /// A saved agent, played greedily.
    Agent(PathBuf),
}

impl std::str::FromStr for Policy {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Ok(match s {
            "random" => Policy::Random,
            "oracle" => Policy::Oracle,
            path if path.ends_with(".safetensors") || Path::new(path).exists() => {
                Policy::Agent(PathBuf::from(path))
            }
            other => {
                return Err(format!(
                    "`{other}` is neither random, oracle nor a saved agent (a .safetensors file)"
                ));
            }
        })
    }
}

/// `--env`: `find-the-goal` or any maces environment id.
fn parse_env(s: &str) -> std::result::Result<EnvId, String> {
    match s {
        "find-the-goal" => Ok(EnvId::FindTheGoal),
        other => other.parse(),
    }
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Environment: find-the-goal (the default) or any maces id (CartPole-v1, Acrobot-v1,
    /// MountainCar-v0, MountainCarContinuous-v0, Pendulum-v1, FrozenLake-v1, Taxi-v4, …);
    /// with a saved agent, its own environment unless given.
    #[arg(long, value_parser = parse_env)]
    pub env: Option<EnvId>,
    /// Reset seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Who acts: random, oracle (Find the Goal) or a saved agent's .safetensors file.
    #[arg(long, default_value = "random")]
    pub policy: Policy,
    /// The room's layout (Find the Goal).
    #[arg(long, value_enum, default_value_t = RoomLayout::Random)]
    pub layout: RoomLayout,
    /// Output folder (not needed with --stats).
    #[arg(long, required_unless_present = "stats")]
    pub out: Option<PathBuf>,
    /// Pixel scale of Find the Goal's frame files with random/oracle (1 to 16).
    #[arg(long, default_value_t = 4)]
    pub scale: usize,
    /// Instead of frames: over N resets of the Find the Goal room, the random policy's
    /// success rate and episode length (1000-action episodes), how often the goal is in
    /// view at the start, and the oracle's mean shortest path.
    #[arg(long, value_name = "N")]
    pub stats: Option<u64>,
}

/// `maces render`: frames of one episode, or a layout's statistics with `--stats`.
pub fn render_command(args: RenderArgs) -> Result<()> {
    let RenderArgs {
        env,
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
        (None, Some(out)) => match (policy, env) {
            (Policy::Agent(path), env) => render_agent(&path, env, seed, &out),
            (p, None) => render(seed, p, layout.layout(), &out, scale),
            (p, Some(id)) if id == EnvId::FindTheGoal => {
                render(seed, p, layout.layout(), &out, scale)
            }
            (Policy::Oracle, Some(id)) => bail!("--policy oracle is for find-the-goal, not {id}"),
            (Policy::Random, Some(id)) => render_random(id, seed, &out),
        },
        (None, None) => anyhow::bail!("give --out DIR (or --stats N)"),
    }
}

/// Steps after which a rendered episode is cut (an environment without a limit may never
/// end: CliffWalking under a poor policy).
const MAX_RENDER_STEPS: usize = 2000;

/// Frames shown on a picture sheet at most.
const PICTURE_SHEET: usize = 24;

/// One episode of `env` from reset seed `seed`, acting with `act`, as pictures: every
/// frame's PNG, an animated GIF and a contact sheet whose title names the return.
fn render_episode(
    env: &mut dyn Env,
    act: &mut dyn FnMut(&[f32]) -> Vec<f32>,
    seed: u64,
    out: &Path,
    who: &str,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let discrete = env.action_space().n().is_some();
    let mut obs = env.reset(Some(seed)).to_vec();
    let picture = |env: &dyn Env| {
        env.picture()
            .ok_or_else(|| anyhow::anyhow!("this environment has no picture to draw"))
    };
    let mut frames = vec![picture(env)?];
    let mut captions = vec!["0: start".to_string()];
    let (mut ret, mut steps) = (0.0, 0usize);
    let env_done = loop {
        let a = act(&obs);
        let step = if discrete {
            env.step(Action::Discrete(a.first().copied().unwrap_or(0.0) as usize))
        } else {
            env.step(Action::Continuous(&a))
        };
        ret += step.reward;
        steps += 1;
        let ended = step.done();
        obs.copy_from_slice(step.obs);
        captions.push(format!("{steps}: return {ret:.1}"));
        frames.push(picture(env)?);
        if ended || steps >= MAX_RENDER_STEPS {
            break ended;
        }
    };
    for (i, f) in frames.iter().enumerate() {
        f.write_png(&out.join(format!("frame_{i:03}.png")))?;
    }
    let delay = if env.observation_space().n().is_some() {
        25
    } else {
        4
    };
    maces::image::write_gif(&out.join("episode.gif"), &frames, delay)?;
    let shrink = if frames[0].w >= 400 { 4 } else { 2 };
    let every = frames.len().div_ceil(PICTURE_SHEET).max(1);
    let (tiles, caps): (Vec<_>, Vec<_>) = frames
        .iter()
        .zip(&captions)
        .step_by(every)
        .map(|(f, c)| (f.shrunk(shrink), c.clone()))
        .unzip();
    let cut = if steps >= MAX_RENDER_STEPS && !env_done {
        format!(" (cut at {MAX_RENDER_STEPS})")
    } else {
        String::new()
    };
    let title = format!("{who}, reset seed {seed}: return {ret:.2} in {steps} steps{cut}");
    maces::image::write_sheet(&out.join("sheet.png"), &tiles, 6, &caps, &title)?;
    println!(
        "{title}; {} frames, episode.gif and sheet.png written to {}",
        frames.len(),
        out.display()
    );
    Ok(())
}

/// A saved agent plays one greedy episode.
fn render_agent(path: &Path, env: Option<EnvId>, seed: u64, out: &Path) -> Result<()> {
    let mut agent = LoadedAgent::open(path, env)?;
    let learner = &mut agent.learner;
    let mut act = |obs: &[f32]| match learner.greedy(obs) {
        Action::Discrete(a) => vec![a as f32],
        Action::Continuous(v) => v.to_vec(),
    };
    let who = format!("{} on {}", path.display(), agent.variant.env.id);
    render_episode(&mut *agent.env, &mut act, seed, out, &who)
}

/// Uniform random actions in `id` at its default limit.
fn render_random(id: EnvId, seed: u64, out: &Path) -> Result<()> {
    let Some(mut env) = id.make(id.default_max_steps(), seed) else {
        bail!("{id} cannot be built here");
    };
    let space = env.action_space();
    let mut rng = maces::rng::Rng::new(seed ^ 0x5EED);
    let mut act = |_: &[f32]| match &space {
        maces::env::Space::Discrete(n) => vec![rng.below(*n as u64) as f32],
        maces::env::Space::Box { low, high, .. } => low
            .iter()
            .zip(high)
            .map(|(l, h)| (f64::from(*l) + rng.uniform() * f64::from(h - l)) as f32)
            .collect(),
    };
    render_episode(
        &mut *env,
        &mut act,
        seed,
        out,
        &format!("random actions on {id}"),
    )
}
