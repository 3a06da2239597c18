//! Toy-text environments with Gymnasium 1.4 semantics: FrozenLake, Taxi, CliffWalking, as
//! finite MDPs given by their full transition model.
//!
//! Invariant: the transition model `P` is built exactly as Gymnasium builds it (checked
//! entry for entry against `shared/fixtures/toytext_gymnasium.json`); sampling draws from
//! the env's own seeded generator, so the same seed gives the same episode.

use super::np_random::NpRandom;
use super::options::{EnvError, EnvOption, EnvOptions};
use super::spec::{EnvSpec, limited};
use super::{Action, Env, EnvInfo, Space, Step, reseed};
use crate::rng::Rng;

/// One possible outcome of taking an action in a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Probability of this outcome.
    pub prob: f64,
    /// Next state.
    pub next: usize,
    /// Reward.
    pub reward: f64,
    /// The next state ends the episode.
    pub terminated: bool,
}

/// Errors building a toy-text environment.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ToyTextError {
    /// A FrozenLake map that is not a rectangle of `S`, `F`, `H`, `G` with one `S`.
    #[error(
        "FrozenLake map {0:?}: rows of equal length made of S, F, H, G, with exactly one S and at least one G"
    )]
    BadMap(Vec<String>),
}

/// A finite MDP: states `0..n`, actions `0..m`, a transition model and an initial-state
/// distribution. Observations are the state index as one f32.
#[derive(Debug, Clone)]
pub struct ToyText {
    n_actions: usize,
    p: Vec<Vec<Vec<Outcome>>>,
    isd: Vec<f64>,
    rng: Rng,
    s: usize,
    obs: [f32; 1],
    picture: Picture,
    /// Gymnasium's draws, when asked for: NumPy's PCG64 reseeded by each reset seed, one
    /// `random()` per reset and per step (deterministic steps included).
    np: Option<NpRandom>,
    /// The probability of the last transition (Gymnasium's `info["prob"]`).
    last_prob: f64,
}

/// How a toy-text world is drawn.
#[derive(Debug, Clone)]
enum Picture {
    /// A FrozenLake map.
    Lake(Vec<Vec<u8>>),
    /// Taxi's 5 × 5 world.
    Taxi,
    /// CliffWalking's 4 × 12 grid.
    Cliff,
}

/// Taxi's world: `:` between cells lets the taxi pass, `|` does not (Gymnasium's MAP).
pub(super) const TAXI_MAP: [&[u8]; 7] = [
    b"+---------+",
    b"|R: | : :G|",
    b"| : | : : |",
    b"| : : : : |",
    b"| | : | : |",
    b"|Y| : |B: |",
    b"+---------+",
];

/// Taxi's stands R, G, Y, B as (row, column).
pub(super) const TAXI_STANDS: [(usize, usize); 4] = [(0, 0), (0, 4), (4, 0), (4, 3)];

/// The standard FrozenLake maps.
pub const FROZEN_LAKE_4X4: [&str; 4] = ["SFFF", "FHFH", "FFFH", "HFFG"];
/// The 8×8 FrozenLake map.
pub const FROZEN_LAKE_8X8: [&str; 8] = [
    "SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG",
];

impl ToyText {
    fn new(p: Vec<Vec<Vec<Outcome>>>, isd: Vec<f64>, n_actions: usize, seed: u64) -> Self {
        ToyText {
            n_actions,
            p,
            isd,
            rng: Rng::new(seed),
            s: 0,
            obs: [0.0],
            picture: Picture::Cliff,
            np: None,
            last_prob: 1.0,
        }
    }

    /// FrozenLake on `map` (rows of `S` start, `F` frozen, `H` hole, `G` goal); with
    /// `slippery` the intended move succeeds with probability 1/3 and each perpendicular
    /// one happens with probability 1/3, as Gymnasium's default `success_rate`.
    pub fn frozen_lake<S: AsRef<str>>(
        map: &[S],
        slippery: bool,
        seed: u64,
    ) -> Result<Self, ToyTextError> {
        let rows: Vec<&[u8]> = map.iter().map(|r| r.as_ref().as_bytes()).collect();
        let bad = || ToyTextError::BadMap(map.iter().map(|r| r.as_ref().to_string()).collect());
        let (nrow, ncol) = (rows.len(), rows.first().map_or(0, |r| r.len()));
        let cells: Vec<u8> = rows.concat();
        let count = |c: u8| cells.iter().filter(|x| **x == c).count();
        if nrow == 0
            || ncol == 0
            || rows.iter().any(|r| r.len() != ncol)
            || cells.iter().any(|c| !b"SFHG".contains(c))
            || count(b'S') != 1
            || count(b'G') == 0
        {
            return Err(bad());
        }
        let to_s = |r: usize, c: usize| r * ncol + c;
        let moved = |r: usize, c: usize, a: usize| match a {
            0 => (r, c.saturating_sub(1)),
            1 => ((r + 1).min(nrow - 1), c),
            2 => (r, (c + 1).min(ncol - 1)),
            _ => (r.saturating_sub(1), c),
        };
        let outcome = |prob: f64, r: usize, c: usize, a: usize| {
            let (nr, nc) = moved(r, c, a);
            let letter = rows[nr][nc];
            Outcome {
                prob,
                next: to_s(nr, nc),
                reward: f64::from(u8::from(letter == b'G')),
                terminated: letter == b'G' || letter == b'H',
            }
        };
        let success = 1.0 / 3.0;
        let fail = (1.0 - success) / 2.0;
        let mut p = Vec::with_capacity(nrow * ncol);
        for (r, row) in rows.iter().enumerate() {
            for (c, &letter) in row.iter().enumerate() {
                let s = to_s(r, c);
                let per_action = (0..4)
                    .map(|a| match letter {
                        b'G' | b'H' => vec![Outcome {
                            prob: 1.0,
                            next: s,
                            reward: 0.0,
                            terminated: true,
                        }],
                        _ if slippery => [(a + 3) % 4, a, (a + 1) % 4]
                            .iter()
                            .map(|&b| outcome(if b == a { success } else { fail }, r, c, b))
                            .collect(),
                        _ => vec![outcome(1.0, r, c, a)],
                    })
                    .collect();
                p.push(per_action);
            }
        }
        let isd = cells
            .iter()
            .map(|c| f64::from(u8::from(*c == b'S')))
            .collect();
        let lake = rows.iter().map(|r| r.to_vec()).collect();
        Ok(ToyText {
            picture: Picture::Lake(lake),
            ..ToyText::new(p, isd, 4, seed)
        })
    }

    /// Taxi-v4 (deterministic): 500 states (taxi row, column, passenger location or in the
    /// taxi, destination), 6 actions (south, north, east, west, pickup, dropoff).
    // Passenger index 4 means "in the taxi", so the loops run past LOCS and index it only
    // when below 4, as Gymnasium's code does.
    #[allow(clippy::needless_range_loop)]
    pub fn taxi(seed: u64) -> Self {
        const MAP: [&[u8]; 7] = TAXI_MAP;
        const LOCS: [(usize, usize); 4] = TAXI_STANDS;
        let encode =
            |r: usize, c: usize, pass: usize, dest: usize| ((r * 5 + c) * 5 + pass) * 4 + dest;
        let mut p = vec![Vec::new(); 500];
        let mut isd = vec![0.0; 500];
        for r in 0..5 {
            for c in 0..5 {
                for pass in 0..5 {
                    for dest in 0..4 {
                        let s = encode(r, c, pass, dest);
                        if pass < 4 && pass != dest {
                            isd[s] += 1.0;
                        }
                        p[s] = (0..6)
                            .map(|a| {
                                let (mut nr, mut nc, mut np) = (r, c, pass);
                                let (mut reward, mut terminated) = (-1.0, false);
                                let here = (r, c);
                                match a {
                                    0 => nr = (r + 1).min(4),
                                    1 => nr = r.saturating_sub(1),
                                    2 if MAP[1 + r][2 * c + 2] == b':' => nc = (c + 1).min(4),
                                    3 if MAP[1 + r][2 * c] == b':' => nc = c.saturating_sub(1),
                                    4 => {
                                        if pass < 4 && here == LOCS[pass] {
                                            np = 4;
                                        } else {
                                            reward = -10.0;
                                        }
                                    }
                                    5 => {
                                        if here == LOCS[dest] && pass == 4 {
                                            np = dest;
                                            terminated = true;
                                            reward = 20.0;
                                        } else if let Some(i) = LOCS
                                            .iter()
                                            .position(|l| *l == here)
                                            .filter(|_| pass == 4)
                                        {
                                            np = i;
                                        } else {
                                            reward = -10.0;
                                        }
                                    }
                                    _ => {}
                                }
                                vec![Outcome {
                                    prob: 1.0,
                                    next: encode(nr, nc, np, dest),
                                    reward,
                                    terminated,
                                }]
                            })
                            .collect();
                    }
                }
            }
        }
        let total: f64 = isd.iter().sum();
        isd.iter_mut().for_each(|x| *x /= total);
        ToyText {
            picture: Picture::Taxi,
            ..ToyText::new(p, isd, 6, seed)
        }
    }

    /// CliffWalking-v1 (deterministic): a 4×12 grid, start at the bottom left (36), goal at
    /// the bottom right (47); −1 a step, −100 and back to the start for the cliff between.
    pub fn cliff_walking(seed: u64) -> Self {
        Self::cliff(false, seed)
    }

    /// CliffWalkingSlippery-v1: as CliffWalking, but each move goes in the intended
    /// direction or either perpendicular one with probability 1/3 each.
    pub fn cliff_walking_slippery(seed: u64) -> Self {
        Self::cliff(true, seed)
    }

    fn cliff(slippery: bool, seed: u64) -> Self {
        let (rows, cols) = (4usize, 12usize);
        let start = 3 * cols;
        let cliff = |r: usize, c: usize| r == 3 && (1..cols - 1).contains(&c);
        let mut p = Vec::with_capacity(rows * cols);
        for s in 0..rows * cols {
            let (r, c) = (s / cols, s % cols);
            // UP, RIGHT, DOWN, LEFT, clamped to the grid.
            let moves = [
                (r.saturating_sub(1), c),
                (r, (c + 1).min(cols - 1)),
                ((r + 1).min(rows - 1), c),
                (r, c.saturating_sub(1)),
            ];
            let outcome = |(nr, nc): (usize, usize), prob: f64| {
                if cliff(nr, nc) {
                    Outcome {
                        prob,
                        next: start,
                        reward: -100.0,
                        terminated: false,
                    }
                } else {
                    Outcome {
                        prob,
                        next: nr * cols + nc,
                        reward: -1.0,
                        terminated: (nr, nc) == (rows - 1, cols - 1),
                    }
                }
            };
            p.push(
                (0..4)
                    .map(|a| match slippery {
                        true => [(a + 3) % 4, a, (a + 1) % 4]
                            .iter()
                            .map(|&b| outcome(moves[b], 1.0 / 3.0))
                            .collect(),
                        false => vec![outcome(moves[a], 1.0)],
                    })
                    .collect::<Vec<Vec<Outcome>>>(),
            );
        }
        let mut isd = vec![0.0; rows * cols];
        isd[start] = 1.0;
        ToyText::new(p, isd, 4, seed)
    }

    /// The transition model: `model()[s][a]` lists the outcomes of action `a` in state `s`.
    pub fn model(&self) -> &[Vec<Vec<Outcome>>] {
        &self.p
    }
    /// The initial-state distribution.
    pub fn initial_distribution(&self) -> &[f64] {
        &self.isd
    }
    /// The current state.
    pub fn state(&self) -> usize {
        self.s
    }
    /// Puts the env in state `s` (e.g. to replay a recorded episode); `s` must be a state.
    pub fn set_state(&mut self, s: usize) {
        self.s = s.min(self.p.len().saturating_sub(1));
        self.obs = [self.s as f32];
    }

    /// Q* by value iteration with discount `gamma` (< 1), to a sup-norm change below `tol`;
    /// `[state][action]` flattened. Terminal outcomes are not bootstrapped.
    pub fn optimal_q(&self, gamma: f64, tol: f64) -> Vec<f64> {
        let na = self.n_actions;
        let mut v = vec![0.0; self.p.len()];
        let mut q = vec![0.0; self.p.len() * na];
        loop {
            let mut change: f64 = 0.0;
            for (s, actions) in self.p.iter().enumerate() {
                for (a, outcomes) in actions.iter().enumerate() {
                    q[s * na + a] = self.backup(outcomes, &v, gamma);
                }
                let best = q[s * na..(s + 1) * na]
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                change = change.max((best - v[s]).abs());
                v[s] = best;
            }
            if change < tol {
                return q;
            }
        }
    }

    /// V^π of the deterministic policy `policy` (one action per state) by iterative policy
    /// evaluation with discount `gamma` (< 1), to a sup-norm change below `tol`.
    pub fn evaluate_policy(&self, policy: &[usize], gamma: f64, tol: f64) -> Vec<f64> {
        let mut v = vec![0.0; self.p.len()];
        loop {
            let mut change: f64 = 0.0;
            for (s, actions) in self.p.iter().enumerate() {
                let a = policy.get(s).copied().unwrap_or(0).min(self.n_actions - 1);
                let new = self.backup(&actions[a], &v, gamma);
                change = change.max((new - v[s]).abs());
                v[s] = new;
            }
            if change < tol {
                return v;
            }
        }
    }

    /// E[r + γ·v(s′)] over `outcomes`, with v(s′) = 0 after a terminal outcome.
    fn backup(&self, outcomes: &[Outcome], v: &[f64], gamma: f64) -> f64 {
        outcomes
            .iter()
            .map(|o| o.prob * (o.reward + if o.terminated { 0.0 } else { gamma * v[o.next] }))
            .sum()
    }

    /// Draws resets and slips as Gymnasium does: from NumPy's generator seeded with the
    /// reset seeds (`seed` until the first seeded reset), so a trajectory equals Gymnasium's
    /// for the same seeds and actions.
    pub fn with_gymnasium_draws(mut self, seed: u64) -> Self {
        self.np = Some(NpRandom::new(seed));
        self
    }

    /// Gymnasium's `categorical_sample`: `argmax(cumsum(probs) > u)`, index 0 when no
    /// cumulative probability exceeds `u`.
    fn numpy_pick(u: f64, probs: impl Iterator<Item = f64>) -> usize {
        let mut acc = 0.0;
        for (i, p) in probs.enumerate() {
            acc += p;
            if acc > u {
                return i;
            }
        }
        0
    }

    /// Draws an index from `probs` as Gymnasium's `categorical_sample`: the first index
    /// whose cumulative probability exceeds a uniform draw.
    fn sample(rng: &mut Rng, probs: impl Iterator<Item = f64>) -> usize {
        let u = rng.uniform();
        let mut acc = 0.0;
        let mut last = 0;
        for (i, p) in probs.enumerate() {
            acc += p;
            last = i;
            if acc > u {
                return i;
            }
        }
        last
    }
}

impl Env for ToyText {
    fn picture(&self) -> Option<crate::image::Image> {
        Some(match &self.picture {
            Picture::Lake(rows) => super::draw::lake(rows, self.s),
            Picture::Taxi => super::draw::taxi(self.s, (&TAXI_MAP, &TAXI_STANDS)),
            Picture::Cliff => super::draw::cliff(self.s),
        })
    }
    crate::state::fields_state!("a toy-text env"; rng, s, obs, np);

    fn observation_space(&self) -> Space {
        Space::Discrete(self.p.len())
    }
    fn action_space(&self) -> Space {
        Space::Discrete(self.n_actions)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        let s = match (&mut self.np, seed) {
            (Some(np), seed) => {
                if let Some(seed) = seed {
                    *np = NpRandom::new(seed);
                }
                Self::numpy_pick(np.uniform(0.0, 1.0), self.isd.iter().copied())
            }
            (None, seed) => {
                reseed(&mut self.rng, seed);
                Self::sample(&mut self.rng, self.isd.iter().copied())
            }
        };
        self.set_state(s);
        self.last_prob = 1.0;
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let outcomes = &self.p[self.s][action.index().min(self.n_actions - 1)];
        let k = match &mut self.np {
            Some(np) => Self::numpy_pick(np.uniform(0.0, 1.0), outcomes.iter().map(|o| o.prob)),
            None if outcomes.len() == 1 => 0,
            None => Self::sample(&mut self.rng, outcomes.iter().map(|o| o.prob)),
        };
        let o = outcomes[k];
        self.last_prob = o.prob;
        self.set_state(o.next);
        Step {
            obs: &self.obs,
            reward: o.reward,
            terminated: o.terminated,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
    fn info(&self) -> EnvInfo {
        // Taxi's mask: the actions whose (deterministic) move leaves the state, which is
        // Gymnasium's `action_mask` rule on every one of Taxi-v4's 500 states.
        let action_mask = matches!(self.picture, Picture::Taxi).then(|| {
            self.p[self.s]
                .iter()
                .map(|outs| u8::from(outs.iter().any(|o| o.next != self.s)))
                .collect()
        });
        EnvInfo {
            prob: Some(self.last_prob),
            action_mask,
        }
    }
}

impl From<ToyTextError> for EnvError {
    fn from(e: ToyTextError) -> Self {
        EnvError::Map(e.to_string())
    }
}

/// FrozenLake on the options' map (or `default`), slippery unless told otherwise.
fn frozen_lake_with(
    o: &EnvOptions,
    default: &[&str],
    limit: Option<usize>,
    seed: u64,
) -> Result<Box<dyn Env>, EnvError> {
    let slippery = o.is_slippery.unwrap_or(true);
    let env = match &o.map {
        Some(m) => ToyText::frozen_lake(m, slippery, seed)?,
        None => ToyText::frozen_lake(default, slippery, seed)?,
    };
    Ok(limited(numpy_if(env, o, seed), limit))
}

/// `env` drawing as Gymnasium's when the options ask for Gymnasium's seeding.
fn numpy_if(env: ToyText, o: &EnvOptions, seed: u64) -> ToyText {
    if o.gymnasium_seeding {
        env.with_gymnasium_draws(seed)
    } else {
        env
    }
}

/// The number of states of a FrozenLake map (the options' or `default`).
fn frozen_lake_states(o: &EnvOptions, default: &[&str]) -> Space {
    Space::Discrete(match &o.map {
        Some(m) => m.iter().map(|r| r.len()).sum(),
        None => default.iter().map(|r| r.len()).sum(),
    })
}

/// `FrozenLake-v1`: 4×4 (or the map given), 100 steps.
pub const FROZEN_LAKE_V1: EnvSpec = EnvSpec {
    id: "FrozenLake-v1",
    gymnasium: Some("FrozenLake-v1"),
    max_steps: Some(100),
    own_limit: false,
    options: &[EnvOption::IsSlippery, EnvOption::Map],
    observation_space: |o| frozen_lake_states(o, &FROZEN_LAKE_4X4),
    action_space: || Space::Discrete(4),
    make: |o, l, s| frozen_lake_with(o, &FROZEN_LAKE_4X4, l, s),
    unwrapped: None,
    initial_state: None,
};

/// `FrozenLake8x8-v1`: 8×8 (or the map given), 200 steps.
pub const FROZEN_LAKE_8X8_V1: EnvSpec = EnvSpec {
    id: "FrozenLake8x8-v1",
    gymnasium: Some("FrozenLake8x8-v1"),
    max_steps: Some(200),
    observation_space: |o| frozen_lake_states(o, &FROZEN_LAKE_8X8),
    make: |o, l, s| frozen_lake_with(o, &FROZEN_LAKE_8X8, l, s),
    ..FROZEN_LAKE_V1
};

/// `Taxi-v4`: 500 states, 6 actions, 200 steps.
pub const TAXI_V4: EnvSpec = EnvSpec {
    id: "Taxi-v4",
    // Gymnasium 1.4 names the same MDP `Taxi-v3` (the fixtures were drawn from it).
    gymnasium: Some("Taxi-v3"),
    max_steps: Some(200),
    own_limit: false,
    options: &[],
    observation_space: |_| Space::Discrete(500),
    action_space: || Space::Discrete(6),
    make: |o, l, s| Ok(limited(numpy_if(ToyText::taxi(s), o, s), l)),
    unwrapped: None,
    initial_state: None,
};

/// `CliffWalking-v1`: 4×12, no time limit.
pub const CLIFF_WALKING_V1: EnvSpec = EnvSpec {
    id: "CliffWalking-v1",
    gymnasium: Some("CliffWalking-v1"),
    max_steps: None,
    own_limit: false,
    options: &[],
    observation_space: |_| Space::Discrete(48),
    action_space: || Space::Discrete(4),
    make: |o, l, s| Ok(limited(numpy_if(ToyText::cliff_walking(s), o, s), l)),
    unwrapped: None,
    initial_state: None,
};

/// `CliffWalkingSlippery-v1`: CliffWalking with slippery moves (Gymnasium's
/// `CliffWalking-v1` with `is_slippery=True`), no time limit.
pub const CLIFF_WALKING_SLIPPERY_V1: EnvSpec = EnvSpec {
    id: "CliffWalkingSlippery-v1",
    make: |o, l, s| {
        Ok(limited(
            numpy_if(ToyText::cliff_walking_slippery(s), o, s),
            l,
        ))
    },
    ..CLIFF_WALKING_V1
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_maps_are_refused() {
        assert!(ToyText::frozen_lake(&["SFX", "FFG"], true, 0).is_err());
        assert!(ToyText::frozen_lake(&["SF", "FFG"], true, 0).is_err());
        assert!(ToyText::frozen_lake(&["FF", "FG"], true, 0).is_err());
        assert!(ToyText::frozen_lake(&["SF", "FG"], true, 0).is_ok());
    }

    #[test]
    fn same_seed_same_slippery_episode() {
        let run = |seed| {
            let mut e = ToyText::frozen_lake(&FROZEN_LAKE_8X8, true, seed).expect("map");
            e.reset(Some(seed));
            (0..50)
                .map(|i| e.step(Action::Discrete(i % 4)).obs[0])
                .collect::<Vec<f32>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}
