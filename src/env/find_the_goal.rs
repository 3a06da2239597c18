//! "Find the Goal": a stand-in for the thesis's Marlo task. A room walled on every side,
//! seen first-person through an 84 × 84 grayscale ray-cast view; the agent must walk into a
//! goal block. Two layouts:
//! - [`Layout::Random`] (ours, harder): a 7 × 7 floor, the goal on any cell, the agent on
//!   any other, facing any of four directions.
//! - [`Layout::Classroom`] (the original mission: marLo's FindTheGoal, built by Malmö's
//!   `ClassroomDecoratorImplementation` with a 7 × 7 × 7 building: one room whose 7 × 7
//!   interior has its walls drawn outside it): the goal block stands on the second row from
//!   the far wall (`z0 + length − 2`: our y = 6) at one of the 3 middle columns
//!   (`x0 + 2 + rand(width − 4)`: our x = 3, 4 or 5); the agent starts on the near row
//!   (`z0 + 0.5`: our y = 1) at `x0 + rand(width − 2)` (our x = 1…5, so never right of the
//!   goal's columns by more than the original allows), facing the far wall (+y, the mission's
//!   yaw 0).
//!
//! Invariant: frames are a pure function of (position, heading, goal), quantised to
//! multiples of 1/255, so the same seed gives the same frames byte for byte and a frame can
//! be stored as `u8` without loss.

use super::options::EnvOption;
pub use super::options::Layout;
use super::spec::{EnvSpec, Framed, Unwrapped};
use super::{Action, Env, Space, Step, reseed};
use crate::rng::Rng;
use std::f64::consts::PI;

/// Frame side in pixels.
pub const SIDE: usize = 84;
/// Floor cells per side (both layouts: the original building's 7 × 7 interior).
pub const ROOM: usize = 7;
const GRID: usize = ROOM + 2;

/// Luminance of the ceiling, floor, walls and goal (before distance shading).
pub const CEILING: f32 = 0.12;
/// Floor luminance.
pub const FLOOR: f32 = 0.25;
const WALL_X: f64 = 0.62;
const WALL_Y: f64 = 0.46;
/// Goal block luminance (both faces, before shading).
pub const GOAL: f64 = 0.97;

/// Actions: turn left, turn right, move forward, move backward.
pub const ACTIONS: usize = 4;

/// Settings of the room.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FindTheGoalConfig {
    /// Start, heading and goal rules.
    pub layout: Layout,
    /// Turn per turn action, degrees.
    pub turn_degrees: f64,
    /// Step length per move, in cells.
    pub step: f64,
    /// Actions before the episode is cut (with a −0.1 penalty).
    pub max_steps: usize,
    /// Horizontal field of view, degrees.
    pub fov_degrees: f64,
}

impl Default for FindTheGoalConfig {
    fn default() -> Self {
        FindTheGoalConfig {
            layout: Layout::Random,
            turn_degrees: 90.0,
            step: 1.0,
            max_steps: 1000,
            fov_degrees: 66.0,
        }
    }
}

/// The room, the agent and its view.
#[derive(Debug, Clone)]
pub struct FindTheGoal {
    cfg: FindTheGoalConfig,
    rng: Rng,
    /// Agent position in cells (the room's floor spans 1..8 on both axes).
    x: f64,
    y: f64,
    heading: f64,
    goal: (usize, usize),
    steps: usize,
    frame: Vec<f32>,
}

impl FindTheGoal {
    /// A room whose resets draw from a generator seeded with `seed`.
    pub fn new(seed: u64, cfg: FindTheGoalConfig) -> Self {
        let mut e = FindTheGoal {
            cfg,
            rng: Rng::new(seed),
            x: 1.5,
            y: 1.5,
            heading: 0.0,
            goal: (7, 7),
            steps: 0,
            frame: vec![0.0; SIDE * SIDE],
        };
        e.render();
        e
    }

    /// Cell type: wall, goal or floor.
    fn solid(&self, cx: i64, cy: i64) -> Option<bool> {
        if cx <= 0 || cy <= 0 || cx >= (GRID - 1) as i64 || cy >= (GRID - 1) as i64 {
            Some(false) // wall
        } else if (cx as usize, cy as usize) == self.goal {
            Some(true) // goal block
        } else {
            None
        }
    }

    /// The agent's cell.
    pub fn cell(&self) -> (usize, usize) {
        (self.x.floor() as usize, self.y.floor() as usize)
    }
    /// The goal's cell.
    pub fn goal(&self) -> (usize, usize) {
        self.goal
    }
    /// Heading in radians (0 = +x, counter-clockwise).
    pub fn heading(&self) -> f64 {
        self.heading
    }
    /// Places the agent and goal directly (tests, rendering tools).
    pub fn set_state(&mut self, cell: (usize, usize), heading: f64, goal: (usize, usize)) {
        self.x = cell.0 as f64 + 0.5;
        self.y = cell.1 as f64 + 0.5;
        self.heading = heading;
        self.goal = goal;
        self.steps = 0;
        self.render();
    }

    /// The current frame, `[row][col]`, luminance in [0, 1].
    pub fn frame(&self) -> &[f32] {
        &self.frame
    }

    /// Whether the current frame shows part of the goal block.
    pub fn goal_in_view(&self) -> bool {
        goal_visible(&self.frame)
    }

    /// Ray-casts the view into the frame buffer (DDA per column).
    pub fn render(&mut self) {
        let half = (self.cfg.fov_degrees.to_radians() / 2.0).tan();
        let (dx, dy) = (self.heading.cos(), self.heading.sin());
        // Camera plane perpendicular to the heading (screen left to right).
        let (px, py) = (dy * half, -dx * half);
        let h = SIDE as f64;
        for col in 0..SIDE {
            let cam = 2.0 * (col as f64 + 0.5) / h - 1.0;
            let (rx, ry) = (dx + px * cam, dy + py * cam);
            let (mut mx, mut my) = (self.x.floor() as i64, self.y.floor() as i64);
            let ddx = if rx == 0.0 {
                f64::INFINITY
            } else {
                (1.0 / rx).abs()
            };
            let ddy = if ry == 0.0 {
                f64::INFINITY
            } else {
                (1.0 / ry).abs()
            };
            let (sx, mut side_x) = if rx < 0.0 {
                (-1, (self.x - mx as f64) * ddx)
            } else {
                (1, (mx as f64 + 1.0 - self.x) * ddx)
            };
            let (sy, mut side_y) = if ry < 0.0 {
                (-1, (self.y - my as f64) * ddy)
            } else {
                (1, (my as f64 + 1.0 - self.y) * ddy)
            };
            let mut x_side;
            let goal = loop {
                if side_x < side_y {
                    side_x += ddx;
                    mx += sx;
                    x_side = true;
                } else {
                    side_y += ddy;
                    my += sy;
                    x_side = false;
                }
                if let Some(g) = self.solid(mx, my) {
                    break g;
                }
            };
            let dist = if x_side { side_x - ddx } else { side_y - ddy }.max(1e-6);
            let base = if goal {
                GOAL
            } else if x_side {
                WALL_X
            } else {
                WALL_Y
            };
            let lum = quantise((base / (1.0 + 0.05 * dist)) as f32);
            let line = h / dist;
            let top = ((h - line) / 2.0).max(0.0);
            let bottom = ((h + line) / 2.0).min(h);
            for row in 0..SIDE {
                let r = row as f64 + 0.5;
                let v = if r < top {
                    quantise(CEILING)
                } else if r >= bottom {
                    // Floor brightens toward the viewer: it is seen nearer at the bottom.
                    quantise(FLOOR * (0.7 + 0.3 * (r - h / 2.0) / (h / 2.0)) as f32)
                } else {
                    lum
                };
                self.frame[row * SIDE + col] = v;
            }
        }
    }

    fn try_move(&mut self, sign: f64) -> bool {
        let nx = self.x + sign * self.cfg.step * self.heading.cos();
        let ny = self.y + sign * self.cfg.step * self.heading.sin();
        match self.solid(nx.floor() as i64, ny.floor() as i64) {
            Some(true) => {
                self.x = nx;
                self.y = ny;
                true
            }
            Some(false) => false, // into a wall: stay
            None => {
                self.x = nx;
                self.y = ny;
                false
            }
        }
    }

    /// The shortest number of actions to the goal from the current state (grid-aligned
    /// default settings), by breadth-first search over (cell, heading).
    pub fn oracle_distance(&self) -> Option<usize> {
        self.oracle_plan().map(|p| p.len())
    }

    /// Shortest action sequence to the goal (default settings: 90° turns, unit steps).
    pub fn oracle_plan(&self) -> Option<Vec<usize>> {
        let dir = |h: f64| (((h / (PI / 2.0)).round() as i64).rem_euclid(4)) as usize;
        let start = (self.cell(), dir(self.heading));
        let moves = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)];
        let mut prev = std::collections::HashMap::new();
        let mut queue = std::collections::VecDeque::from([start]);
        prev.insert(start, None);
        while let Some(s @ ((cx, cy), d)) = queue.pop_front() {
            for a in 0..ACTIONS {
                let next = match a {
                    0 => Some(((cx, cy), (d + 1) % 4)),
                    1 => Some(((cx, cy), (d + 3) % 4)),
                    _ => {
                        let sign = if a == 2 { 1 } else { -1 };
                        let (mx, my) = moves[d];
                        let n = (
                            (cx as i64 + sign * mx) as usize,
                            (cy as i64 + sign * my) as usize,
                        );
                        if n == self.goal {
                            let mut plan = vec![a];
                            let mut cur = s;
                            while let Some(Some((p, pa))) = prev.get(&cur) {
                                plan.push(*pa);
                                cur = *p;
                            }
                            plan.reverse();
                            return Some(plan);
                        }
                        (self.solid(n.0 as i64, n.1 as i64).is_none()).then_some((n, d))
                    }
                };
                if let Some(n) = next
                    && !prev.contains_key(&n)
                {
                    prev.insert(n, Some((s, a)));
                    queue.push_back(n);
                }
            }
        }
        None
    }
}

fn quantise(v: f32) -> f32 {
    (v.clamp(0.0, 1.0) * 255.0).round() / 255.0
}

impl Env for FindTheGoal {
    /// The agent's view, scaled ×4.
    fn picture(&self) -> Option<crate::image::Image> {
        Some(crate::image::Image::from_gray(SIDE, SIDE, &self.frame, 4))
    }
    crate::state::fields_state!("FindTheGoal"; rng, x, y, heading, goal, steps, frame);

    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![0.0; SIDE * SIDE],
            high: vec![1.0; SIDE * SIDE],
            shape: vec![SIDE, SIDE],
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(ACTIONS)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        reseed(&mut self.rng, seed);
        match self.cfg.layout {
            Layout::Classroom => {
                // Malmö's offsets from the interior's corner (our cell (1, 1)); width =
                // length = 7.
                let w = ROOM as u64;
                self.goal = (1 + 2 + self.rng.below(w - 4) as usize, 1 + ROOM - 2);
                self.x = (1 + self.rng.below(w - 2)) as f64 + 0.5;
                self.y = 1.5;
                self.heading = PI / 2.0;
            }
            Layout::Random => {
                let n = (ROOM * ROOM) as u64;
                let g = self.rng.below(n) as usize;
                let mut s = self.rng.below(n - 1) as usize;
                if s >= g {
                    s += 1;
                }
                self.goal = (1 + g % ROOM, 1 + g / ROOM);
                self.x = (1 + s % ROOM) as f64 + 0.5;
                self.y = (1 + s / ROOM) as f64 + 0.5;
                self.heading = self.rng.below(4) as f64 * PI / 2.0;
            }
        }
        self.steps = 0;
        self.render();
        &self.frame
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let action = action.index();
        self.steps += 1;
        let mut reward = -0.01;
        let mut terminated = false;
        match action {
            0 => self.heading += self.cfg.turn_degrees.to_radians(),
            1 => self.heading -= self.cfg.turn_degrees.to_radians(),
            2 => terminated = self.try_move(1.0),
            _ => terminated = self.try_move(-1.0),
        }
        self.heading = self.heading.rem_euclid(2.0 * PI);
        if terminated {
            reward += 0.5;
        }
        let truncated = !terminated && self.steps >= self.cfg.max_steps;
        if truncated {
            reward -= 0.1;
        }
        self.render();
        Step {
            obs: &self.frame,
            reward,
            terminated,
            truncated,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.frame
    }
}

/// Whether a frame shows part of the goal block: pixels brighter than any wall can be
/// (walls are at most 0.62, the goal at least 0.97 / (1 + 0.05 × 10) = 0.65 in the room).
pub fn goal_visible(frame: &[f32]) -> bool {
    frame.iter().any(|&v| v > 0.63)
}

/// Stacks the last `k` frames of an env, newest last, zero-filled at reset.
#[derive(Debug, Clone)]
pub struct FrameStack<E> {
    inner: E,
    k: usize,
    frame: usize,
    stack: Vec<f32>,
}

impl<E: Env> FrameStack<E> {
    /// Wraps `inner`, whose observation is one frame.
    pub fn new(inner: E, k: usize) -> Self {
        let frame = inner.observation_space().flat_dim();
        FrameStack {
            inner,
            k,
            frame,
            stack: vec![0.0; k * frame],
        }
    }
    /// The space of a stack of `k` frames of `h × w` values in [0, 1]: shape `[k, h, w]`.
    pub fn space_of(h: usize, w: usize, k: usize) -> Space {
        Space::Box {
            low: vec![0.0; k * h * w],
            high: vec![1.0; k * h * w],
            shape: vec![k, h, w],
        }
    }
    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.inner
    }
    fn push(&mut self) {
        let f = self.frame;
        self.stack.copy_within(f.., 0);
        let n = self.stack.len();
        self.stack[n - f..].copy_from_slice(self.inner.obs());
    }
}

impl<E: Env> Env for FrameStack<E> {
    fn picture(&self) -> Option<crate::image::Image> {
        self.inner.picture()
    }
    fn info(&self) -> crate::env::EnvInfo {
        self.inner.info()
    }
    crate::state::wrapper_state!("FrameStack"; stack);

    fn observation_space(&self) -> Space {
        match self.inner.observation_space() {
            Space::Box { low, high, shape } => Space::Box {
                low: low.repeat(self.k),
                high: high.repeat(self.k),
                shape: match *shape.as_slice() {
                    [h, w] => vec![self.k, h, w],
                    _ => vec![self.k * self.frame],
                },
            },
            d @ Space::Discrete(_) => d,
        }
    }
    fn action_space(&self) -> Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.inner.reset(seed);
        self.stack.fill(0.0);
        self.push();
        &self.stack
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let s = self.inner.step(action);
        let (reward, terminated, truncated) = (s.reward, s.terminated, s.truncated);
        self.push();
        Step {
            obs: &self.stack,
            reward,
            terminated,
            truncated,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.stack
    }
}

/// `FindTheGoal`: four stacked frames; the room cuts its own episodes (1000 actions).
pub const FIND_THE_GOAL: EnvSpec = EnvSpec {
    id: "FindTheGoal",
    gymnasium: None,
    max_steps: Some(1000),
    own_limit: true,
    options: &[EnvOption::Layout],
    observation_space: |_| FrameStack::<FindTheGoal>::space_of(SIDE, SIDE, 4),
    action_space: || Space::Discrete(ACTIONS),
    make: |o, limit, seed| {
        // The room ends its own episodes at the limit, with Marlo's −0.1 penalty.
        let defaults = FindTheGoalConfig::default();
        let cfg = FindTheGoalConfig {
            max_steps: limit.unwrap_or(defaults.max_steps),
            layout: o.layout,
            ..defaults
        };
        Ok(Box::new(FrameStack::new(FindTheGoal::new(seed, cfg), 4)))
    },
    unwrapped: Some(|seed| {
        let room = FindTheGoal::new(seed, FindTheGoalConfig::default());
        Unwrapped::Frames(Box::new(FrameStack::new(room, 4)))
    }),
    initial_state: None,
};

impl Framed for FrameStack<FindTheGoal> {
    fn frame(&self) -> &[f32] {
        self.inner().frame()
    }
    fn side(&self) -> usize {
        SIDE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oracle_needs_at_most_ten_actions_on_average() {
        let mut total = 0;
        for seed in 0..100 {
            let mut e = FindTheGoal::new(seed, FindTheGoalConfig::default());
            e.reset(Some(seed));
            let plan = e.oracle_plan().expect("the goal is reachable");
            // Executing the plan really reaches the goal.
            let mut ret = 0.0;
            for (k, a) in plan.iter().enumerate() {
                let s = e.step(Action::Discrete(*a));
                ret += s.reward;
                assert_eq!(s.terminated, k + 1 == plan.len(), "seed {seed}");
            }
            assert!(
                (ret - (0.5 - 0.01 * plan.len() as f64)).abs() < 1e-9,
                "seed {seed}: return {ret}"
            );
            total += plan.len();
        }
        let mean = total as f64 / 100.0;
        eprintln!("oracle: {mean:.2} actions on average over 100 seeds");
        assert!(mean <= 10.0, "oracle mean {mean}");
    }

    #[test]
    fn random_policy_is_far_below_the_bound() {
        let mut rng = Rng::new(5);
        let mut e = FindTheGoal::new(1, FindTheGoalConfig::default());
        let mut total = 0.0;
        for ep in 0..100 {
            e.reset(Some(ep));
            loop {
                let s = e.step(Action::Discrete(rng.below(4) as usize));
                total += s.reward;
                if s.done() {
                    break;
                }
            }
        }
        let mean = total / 100.0;
        eprintln!("random policy: mean return {mean:.3} over 100 episodes");
        assert!(mean < 0.0, "random mean return {mean} (bound 0.40)");
    }

    #[test]
    fn rendering_is_deterministic_and_quantised() {
        let mut a = FindTheGoal::new(3, FindTheGoalConfig::default());
        let mut b = FindTheGoal::new(3, FindTheGoalConfig::default());
        a.reset(Some(3));
        b.reset(Some(3));
        for act in [2, 0, 2, 3, 1, 2] {
            a.step(Action::Discrete(act));
            b.step(Action::Discrete(act));
            assert_eq!(a.frame(), b.frame());
        }
        assert!(a.frame().iter().all(|v| (v * 255.0).round() / 255.0 == *v));
    }

    #[test]
    fn the_classroom_starts_on_the_near_row_facing_the_goal() {
        let cfg = FindTheGoalConfig {
            layout: Layout::Classroom,
            ..FindTheGoalConfig::default()
        };
        let mut e = FindTheGoal::new(1, cfg);
        let mut seen = std::collections::BTreeSet::new();
        let mut total = 0;
        for seed in 0..300 {
            e.reset(Some(seed));
            let ((x, y), (gx, gy)) = (e.cell(), e.goal());
            assert_eq!(y, 1, "near row");
            assert!((1..=5).contains(&x), "start x {x}");
            assert_eq!(gy, 6, "second row from the far wall");
            assert!((3..=5).contains(&gx), "goal x {gx}");
            assert!((e.heading() - PI / 2.0).abs() < 1e-12, "facing +y");
            assert!(e.goal_in_view(), "seed {seed}");
            let plan = e.oracle_plan().expect("reachable");
            total += plan.len();
            seen.insert((x, gx));
        }
        assert_eq!(seen.len(), 15, "every start column with every goal column");
        let mean = total as f64 / 300.0;
        assert!((5.0..=9.0).contains(&mean), "oracle path mean {mean}");
    }

    #[test]
    fn goal_is_brighter_than_walls_than_floor_than_ceiling() {
        let mut e = FindTheGoal::new(0, FindTheGoalConfig::default());
        // Facing +x from (2, 4) with the goal at (4, 4): it fills the middle columns.
        e.set_state((2, 4), 0.0, (4, 4));
        let f = e.frame();
        let mid = f[42 * SIDE + 42];
        // Facing +y from (4, 2), goal elsewhere: a wall in the middle.
        e.set_state((4, 2), PI / 2.0, (1, 1));
        let f2 = e.frame().to_vec();
        let wall = f2[42 * SIDE + 42];
        let floor = f2[83 * SIDE + 42];
        let ceiling = f2[0];
        assert!(
            mid > wall && wall > floor && floor > ceiling,
            "{mid} {wall} {floor} {ceiling}"
        );
    }

    #[test]
    fn close_to_a_wall_the_wall_fills_the_view() {
        let mut e = FindTheGoal::new(0, FindTheGoalConfig::default());
        e.set_state((7, 4), 0.0, (1, 1)); // facing the east wall, half a cell away
        let f = e.frame();
        let col: Vec<f32> = (0..SIDE).map(|r| f[r * SIDE + 42]).collect();
        assert!(
            col.windows(2).all(|w| w[0] == w[1]),
            "one colour top to bottom"
        );
    }

    #[test]
    fn frame_stack_is_newest_last_and_zero_filled() {
        let mut e = FrameStack::new(FindTheGoal::new(2, FindTheGoalConfig::default()), 4);
        let n = SIDE * SIDE;
        let o = e.reset(Some(2)).to_vec();
        assert!(o[..3 * n].iter().all(|v| *v == 0.0));
        let first = o[3 * n..].to_vec();
        let o2 = e.step(Action::Discrete(0)).obs.to_vec();
        assert_eq!(&o2[2 * n..3 * n], &first[..]);
        assert_eq!(o2.len(), 4 * n);
    }

    #[test]
    fn walking_into_a_wall_stays_put_and_time_runs_out() {
        let cfg = FindTheGoalConfig {
            max_steps: 3,
            ..Default::default()
        };
        let mut e = FindTheGoal::new(0, cfg);
        e.set_state((7, 4), 0.0, (1, 1));
        let s = e.step(Action::Discrete(2));
        assert!(!s.done());
        assert_eq!(e.cell(), (7, 4));
        e.step(Action::Discrete(0));
        let s = e.step(Action::Discrete(0));
        assert!(s.truncated && !s.terminated);
        assert!((s.reward - (-0.11)).abs() < 1e-12);
    }
}
