//! Level-Based Foraging, exactly as the `lbforaging` 2.0 package plays it: agents with levels
//! walk a grid and load foods whose level is at most the sum of the levels of the agents
//! loading them together; each is paid its share, normalised by all food spawned.
//!
//! Invariant: every draw is the package's, from NumPy's generator in the package's order
//! (player permutation, positions and levels, food permutation, positions and levels), so a
//! seeded episode replays the package's bit for bit (checked against
//! `tests/fixtures/lbf_trajectories.json`). Kept quirks of the package: a time-out ends the
//! episode as *terminated*; players keep their last positions while the next reset places
//! them (a new player may not land on an old position); two players may end on one cell
//! when one moves into the cell of another whose own move collided.
//!
//! Vector observations only: the package's grid observations cannot be built under
//! Gymnasium 1.x, so there is nothing to check them against.

use super::Game;
use crate::env::np_random::NpGenerator;
use crate::env::{Action, Space, Step};
use crate::state::StateError;
use serde::{Deserialize, Serialize};

/// NONE, NORTH, SOUTH, WEST, EAST, LOAD.
const ACTIONS: usize = 6;
const LOAD: usize = 5;

/// The rules of one Level-Based Foraging game (the package's `ForagingEnv` arguments).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForagingConfig {
    /// Grid rows and columns.
    pub field: (usize, usize),
    /// Number of players.
    pub players: usize,
    /// Foods spawned per episode (at most).
    pub foods: usize,
    /// How far a player sees (the field size: everything).
    pub sight: usize,
    /// Players' levels are drawn from `min_player_level..=max_player_level`.
    pub min_player_level: i64,
    /// Highest player level.
    pub max_player_level: i64,
    /// Lowest food level.
    pub min_food_level: i64,
    /// Highest food level; `None`: the sum of the three lowest player levels.
    pub max_food_level: Option<i64>,
    /// Every food needs all its loaders' levels (its level is the highest possible).
    pub force_coop: bool,
    /// Paid (negatively) by each player of a failed load.
    pub penalty: f64,
    /// The episode ends (terminated) after this many steps.
    pub max_episode_steps: usize,
}

impl ForagingConfig {
    /// The registered ids' settings: levels 1–2, food level from the players', 50 steps.
    pub fn registered(size: usize, players: usize, foods: usize) -> Self {
        ForagingConfig {
            field: (size, size),
            players,
            foods,
            sight: size,
            min_player_level: 1,
            max_player_level: 2,
            min_food_level: 1,
            max_food_level: None,
            force_coop: false,
            penalty: 0.0,
            max_episode_steps: 50,
        }
    }
}

/// One player: where it stands (none before its first placement) and its level.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Player {
    pos: Option<(usize, usize)>,
    level: i64,
    reward: f64,
}

/// The game's mutable state.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct State {
    rng: NpGenerator,
    field: Vec<i64>,
    players: Vec<Player>,
    food_spawned: i64,
    step: usize,
    over: bool,
}

/// Level-Based Foraging with the package's vector observations: per food `(row, col,
/// level)` then per player (itself first) `(row, col, level)`, in view coordinates, `-1, -1,
/// 0` for what it cannot see.
///
/// ```
/// use maces::env::Action;
/// use maces::env::game::{Foraging, ForagingConfig, Game};
/// let mut g = Foraging::new(ForagingConfig::registered(8, 2, 2), 3);
/// g.reset(Some(3));
/// assert_eq!(g.last(0).obs.len(), 3 * 2 + 3 * 2);
/// g.step(&[Action::Discrete(0), Action::Discrete(1)]);
/// assert!(!g.last(1).done());
/// ```
pub struct Foraging {
    cfg: ForagingConfig,
    s: State,
    obs: Vec<Vec<f32>>,
    /// Valid actions per player, after the last reset or step.
    valid: Vec<[bool; ACTIONS]>,
}

impl Foraging {
    /// A game with these rules whose generator starts from `seed` (a seeded first reset
    /// replaces it); nobody stands on the field until the first reset.
    pub fn new(cfg: ForagingConfig, seed: u64) -> Self {
        let (rows, cols) = cfg.field;
        let dim = 3 * (cfg.foods + cfg.players);
        let players = vec![
            Player {
                pos: None,
                level: 0,
                reward: 0.0,
            };
            cfg.players
        ];
        Foraging {
            s: State {
                rng: NpGenerator::new(seed),
                field: vec![0; rows * cols],
                players,
                food_spawned: 0,
                step: 0,
                over: false,
            },
            obs: vec![vec![0.0; dim]; cfg.players],
            valid: vec![[true; ACTIONS]; cfg.players],
            cfg,
        }
    }

    /// The rules.
    pub fn config(&self) -> &ForagingConfig {
        &self.cfg
    }

    fn rows(&self) -> usize {
        self.cfg.field.0
    }
    fn cols(&self) -> usize {
        self.cfg.field.1
    }
    fn at(&self, r: usize, c: usize) -> i64 {
        self.s.field[r * self.cols() + c]
    }

    /// The highest food level an observation can show.
    fn max_food_level(&self) -> i64 {
        self.cfg
            .max_food_level
            .unwrap_or_else(|| self.cfg.max_player_level * 3.min(self.cfg.players) as i64)
    }

    /// Sum of the field over rows `r0..r1` and columns `c0..c1`, clipped to the grid.
    fn sum(&self, (r0, r1): (isize, isize), (c0, c1): (isize, isize)) -> i64 {
        let (r0, c0) = (r0.max(0) as usize, c0.max(0) as usize);
        let r1 = (r1.max(0) as usize).min(self.rows());
        let c1 = (c1.max(0) as usize).min(self.cols());
        let mut s = 0;
        for r in r0..r1 {
            for c in c0..c1 {
                s += self.at(r, c);
            }
        }
        s
    }

    fn is_empty(&self, r: usize, c: usize) -> bool {
        self.at(r, c) == 0 && !self.s.players.iter().any(|p| p.pos == Some((r, c)))
    }

    /// `adjacent_food`: the four neighbours' food, each index clipped to the grid.
    fn adjacent_food(&self, r: usize, c: usize) -> i64 {
        self.at(r.saturating_sub(1), c)
            + self.at((r + 1).min(self.rows() - 1), c)
            + self.at(r, c.saturating_sub(1))
            + self.at(r, (c + 1).min(self.cols() - 1))
    }

    /// `adjacent_food_location`, with the package's `row > 1` and `col > 1` tests.
    fn adjacent_food_location(&self, r: usize, c: usize) -> Option<(usize, usize)> {
        if r > 1 && self.at(r - 1, c) > 0 {
            Some((r - 1, c))
        } else if r < self.rows() - 1 && self.at(r + 1, c) > 0 {
            Some((r + 1, c))
        } else if c > 1 && self.at(r, c - 1) > 0 {
            Some((r, c - 1))
        } else if c < self.cols() - 1 && self.at(r, c + 1) > 0 {
            Some((r, c + 1))
        } else {
            None
        }
    }

    fn spawn_players(&mut self) {
        let n = self.cfg.players;
        // The package permutes per-player level bounds; equal bounds make it a draw only.
        self.s.rng.permutation(n);
        let (rows, cols) = (self.rows() as i64, self.cols() as i64);
        for i in 0..n {
            self.s.players[i].reward = 0.0;
            for _ in 0..1000 {
                let r = self.s.rng.integers(0, rows) as usize;
                let c = self.s.rng.integers(0, cols) as usize;
                if self.is_empty(r, c) {
                    let (lo, hi) = (self.cfg.min_player_level, self.cfg.max_player_level);
                    let level = self.s.rng.integers(lo, hi + 1);
                    self.s.players[i].pos = Some((r, c));
                    self.s.players[i].level = level;
                    break;
                }
            }
        }
    }

    fn spawn_food(&mut self, min_level: i64, max_level: i64) {
        let min_level = if self.cfg.force_coop {
            max_level
        } else {
            min_level
        };
        self.s.rng.permutation(self.cfg.foods);
        let (rows, cols) = (self.rows() as i64, self.cols() as i64);
        let mut count = 0;
        let mut attempts = 0;
        while count < self.cfg.foods && attempts < 1000 {
            attempts += 1;
            let r = self.s.rng.integers(1, rows - 1) as usize;
            let c = self.s.rng.integers(1, cols - 1) as usize;
            let (ri, ci) = (r as isize, c as isize);
            let near = self.sum((ri - 1, ri + 2), (ci - 1, ci + 2));
            let cross =
                self.sum((ri - 2, ri + 3), (ci, ci + 1)) + self.sum((ri, ri + 1), (ci - 2, ci + 3));
            if near > 0 || cross > 0 || !self.is_empty(r, c) {
                continue;
            }
            let level = if min_level == max_level {
                min_level
            } else {
                self.s.rng.integers(min_level, max_level + 1)
            };
            let cols = self.cols();
            self.s.field[r * cols + c] = level;
            count += 1;
        }
        self.s.food_spawned = self.s.field.iter().sum();
    }

    fn gen_valid_moves(&mut self) {
        for i in 0..self.cfg.players {
            let Some((r, c)) = self.s.players[i].pos else {
                self.valid[i] = [true, false, false, false, false, false];
                continue;
            };
            self.valid[i] = [
                true,
                r > 0 && self.at(r - 1, c) == 0,
                r < self.rows() - 1 && self.at(r + 1, c) == 0,
                c > 0 && self.at(r, c - 1) == 0,
                c < self.cols() - 1 && self.at(r, c + 1) == 0,
                self.adjacent_food(r, c) > 0,
            ];
        }
    }

    fn make_obs(&mut self) {
        let sight = self.cfg.sight as isize;
        let foods = self.cfg.foods;
        for i in 0..self.cfg.players {
            let Some((r, c)) = self.s.players[i].pos else {
                continue;
            };
            let (r, c) = (r as isize, c as isize);
            let (r0, c0) = ((r - sight).max(0), (c - sight).max(0));
            let r1 = (r + sight + 1).min(self.rows() as isize);
            let c1 = (c + sight + 1).min(self.cols() as isize);
            let mut o = std::mem::take(&mut self.obs[i]);
            for k in 0..foods {
                o[3 * k..3 * k + 3].copy_from_slice(&[-1.0, -1.0, 0.0]);
            }
            let mut k = 0;
            for y in r0..r1 {
                for x in c0..c1 {
                    let f = self.at(y as usize, x as usize);
                    if f != 0 && k < foods {
                        o[3 * k..3 * k + 3].copy_from_slice(&[
                            (y - r0) as f32,
                            (x - c0) as f32,
                            f as f32,
                        ]);
                        k += 1;
                    }
                }
            }
            let base = 3 * foods;
            for j in 0..self.cfg.players {
                o[base + 3 * j..base + 3 * j + 3].copy_from_slice(&[-1.0, -1.0, 0.0]);
            }
            // Itself first, then the others it sees, in player order.
            let order = std::iter::once(i).chain((0..self.cfg.players).filter(|&j| j != i));
            let mut seen = 0;
            for j in order {
                let p = self.s.players[j];
                let Some((pr, pc)) = p.pos else { continue };
                let (ty, tx) = (pr as isize - r0, pc as isize - c0);
                if ty.min(tx) >= 0 && ty.max(tx) <= 2 * sight {
                    o[base + 3 * seen..base + 3 * seen + 3].copy_from_slice(&[
                        ty as f32,
                        tx as f32,
                        p.level as f32,
                    ]);
                    seen += 1;
                }
            }
            self.obs[i] = o;
        }
    }

    /// Players loading food at `(fr, fc)` this step: adjacent to it and in `loading`.
    fn loaders_of(&self, (fr, fc): (usize, usize), loading: &[bool]) -> Vec<usize> {
        (0..self.cfg.players)
            .filter(|&j| {
                loading[j]
                    && self.s.players[j].pos.is_some_and(|(r, c)| {
                        (r.abs_diff(fr) == 1 && c == fc) || (c.abs_diff(fc) == 1 && r == fr)
                    })
            })
            .collect()
    }
}

impl Game for Foraging {
    fn agents(&self) -> usize {
        self.cfg.players
    }

    fn observation_space(&self, _agent: usize) -> Space {
        let (rows, cols) = (self.rows() as f32, self.cols() as f32);
        let food_high = [cols - 1.0, rows - 1.0, self.max_food_level() as f32];
        let player_high = [cols - 1.0, rows - 1.0, self.cfg.max_player_level as f32];
        let mut low = Vec::new();
        let mut high = Vec::new();
        for k in 0..self.cfg.foods + self.cfg.players {
            low.extend_from_slice(&[-1.0, -1.0, 0.0]);
            high.extend_from_slice(if k < self.cfg.foods {
                &food_high
            } else {
                &player_high
            });
        }
        Space::vector(low, high)
    }

    fn action_space(&self, _agent: usize) -> Space {
        Space::Discrete(ACTIONS)
    }

    fn reset(&mut self, seed: Option<u64>) {
        if let Some(s) = seed {
            self.s.rng = NpGenerator::new(s);
        }
        self.s.field.iter_mut().for_each(|f| *f = 0);
        self.spawn_players();
        let mut levels: Vec<i64> = self.s.players.iter().map(|p| p.level).collect();
        levels.sort_unstable();
        let max_food = self
            .cfg
            .max_food_level
            .unwrap_or_else(|| levels.iter().take(3).sum());
        self.spawn_food(self.cfg.min_food_level, max_food);
        self.s.step = 0;
        self.s.over = false;
        self.gen_valid_moves();
        self.make_obs();
    }

    fn step(&mut self, actions: &[Action<'_>]) {
        let n = self.cfg.players;
        assert_eq!(
            actions.len(),
            n,
            "Level-Based Foraging takes one action per player"
        );
        self.s.step += 1;
        for p in &mut self.s.players {
            p.reward = 0.0;
        }
        let acts: Vec<usize> = actions
            .iter()
            .zip(&self.valid)
            .map(|(a, valid)| {
                let a = a.index();
                assert!(a < ACTIONS, "Level-Based Foraging has no action {a}");
                if valid[a] { a } else { 0 }
            })
            .collect();
        // Each player's target cell; a cell two or more players aim at stops all of them.
        let targets: Vec<Option<(usize, usize)>> = self
            .s
            .players
            .iter()
            .zip(&acts)
            .map(|(p, &a)| {
                p.pos.map(|(r, c)| match a {
                    1 => (r - 1, c),
                    2 => (r + 1, c),
                    3 => (r, c - 1),
                    4 => (r, c + 1),
                    _ => (r, c),
                })
            })
            .collect();
        for i in 0..n {
            if targets[i].is_some() && targets.iter().filter(|t| **t == targets[i]).count() == 1 {
                self.s.players[i].pos = targets[i];
            }
        }
        let mut loading: Vec<bool> = acts.iter().map(|&a| a == LOAD).collect();
        // Each food has one group of loaders whatever order they are taken in: no cell
        // touches two foods (foods spawn two cells apart).
        while let Some(i) = loading.iter().position(|&l| l) {
            let Some((r, c)) = self.s.players[i].pos else {
                loading[i] = false;
                continue;
            };
            let Some(food_at) = self.adjacent_food_location(r, c) else {
                loading[i] = false;
                continue;
            };
            let food = self.at(food_at.0, food_at.1);
            let group = self.loaders_of(food_at, &loading);
            let level: i64 = group.iter().map(|&j| self.s.players[j].level).sum();
            for &j in &group {
                loading[j] = false;
            }
            if level < food {
                for &j in &group {
                    self.s.players[j].reward -= self.cfg.penalty;
                }
                continue;
            }
            for &j in &group {
                let p = &mut self.s.players[j];
                p.reward = (p.level * food) as f64 / (level * self.s.food_spawned) as f64;
            }
            let cols = self.cols();
            self.s.field[food_at.0 * cols + food_at.1] = 0;
        }
        self.s.over =
            self.s.field.iter().sum::<i64>() == 0 || self.cfg.max_episode_steps <= self.s.step;
        self.gen_valid_moves();
        self.make_obs();
    }

    fn last(&self, agent: usize) -> Step<'_> {
        Step {
            obs: &self.obs[agent],
            reward: self.s.players[agent].reward,
            terminated: self.s.over,
            truncated: false,
        }
    }

    fn save_state(&self) -> Result<Vec<u8>, StateError> {
        Ok(crate::state::encode(&(&self.s, &self.obs, &self.valid)))
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let (s, obs, valid): (State, Vec<Vec<f32>>, Vec<[bool; ACTIONS]>) =
            crate::state::decode(bytes, "Level-Based Foraging")?;
        if s.players.len() != self.cfg.players || s.field.len() != self.s.field.len() {
            return Err(StateError::Decode {
                what: "Level-Based Foraging",
                message: "the state is of a game of another size".into(),
            });
        }
        (self.s, self.obs, self.valid) = (s, obs, valid);
        Ok(())
    }
}
