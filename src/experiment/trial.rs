//! One trial: N agents, each with its own environment and learner, play in synchronous
//! rounds "until win", sharing through a board between episodes.
//!
//! Invariant: a round is (every unfinished agent plays one episode, in parallel) → (when
//! sharing: every agent posts, every teacher answers in index order, every agent receives
//! in teacher order); so results depend only on the seeds, never on thread scheduling.

use super::checkpoint::{CheckpointPlan, MemberState, TrialState};
use super::config::{InitWeights, Variant};
use super::error::RunError;
use super::factory::{EnvFactory, GameFactory, LearnerContext, LearnerFactory};
use super::observe::{EpisodeEvent, Event, Observer};
use super::results::TrialResult;
use super::saving::{SavePlan, Snapshot};
use crate::agent::on_policy::SharedRollout;
use crate::agent::{
    AgentSeeds, Aggregated, Learner, Perturbed, StepTrace, TeachOnly, play_episode,
};
use crate::discretize::{Discretizer, default_bounds};
use crate::env::game::Game;
use crate::env::{Action, Env, Space};
use crate::rng::{Purpose, SEED_SCHEME, derive_seed};
use crate::sharing::occupancy::{CellMap, Pairwise, SimHash};
use crate::sharing::{
    Board, InProcessBoard, Occupancy, OccupancyGrid, PeerState, ShareMethod, Sharer, SharingConfig,
    answer_requests, grid::Pooling, post_request, receive_inbox, share_round,
};
use rayon::prelude::*;
use std::time::Instant;

/// Seeds of one agent of one trial.
pub fn agent_seeds(exp_seed: u64, v: &Variant, trial: usize, agent: usize) -> AgentSeeds {
    let d = |p| derive_seed(exp_seed, v.index as u64, trial as u64, agent as u64, p);
    AgentSeeds {
        network_init: match v.init_weights {
            InitWeights::Independent => d(Purpose::NetworkInit),
            InitWeights::SameInTrial => derive_seed(
                exp_seed,
                v.index as u64,
                trial as u64,
                0,
                Purpose::NetworkInit,
            ),
            InitWeights::SameEverywhere => derive_seed(exp_seed, 0, 0, 0, Purpose::NetworkInit),
        },
        environment: d(Purpose::Environment),
        exploration: d(Purpose::Exploration),
        replay_sampling: d(Purpose::ReplaySampling),
    }
}

/// True when the mean of the last `window` rewards is ≥ `bound`.
pub fn goal_reached(rewards: &[f64], window: usize, bound: f64) -> bool {
    rewards.len() >= window
        && rewards[rewards.len() - window..].iter().sum::<f64>() / window as f64 >= bound
}

/// The occupancy grid a focused variant keeps for observations of `space`: the state
/// aggregation of its bins, bounds and tilings; image stacks pooled into 4×28×28 block means.
pub fn sharing_grid(
    sh: &SharingConfig,
    space: &Space,
    n_actions: usize,
) -> Result<OccupancyGrid, String> {
    if let Some(n) = space.n() {
        // A discrete observation is its state index: one cell per state.
        let disc =
            Discretizer::new(&[(-0.5, n as f32 - 0.5)], &[n], &[0.0]).map_err(|e| e.to_string())?;
        return Ok(OccupancyGrid::new(disc, n_actions));
    }
    let shape = space.shape();
    let pooling = match *shape.as_slice() {
        [c, h, w] => Some(Pooling {
            shape: (c, h, w),
            block: (c, h / 3, w / 3),
        }),
        _ => None,
    };
    let bounds = sh.bounds.clone().unwrap_or_else(|| match pooling {
        Some(_) => vec![(0.0, 1.0); 9],
        None => default_bounds(space),
    });
    // A custom env's variables are known only now: one bins count stands for all of them.
    let bins = match sh.bins.as_slice() {
        [b] if bounds.len() > 1 => vec![*b; bounds.len()],
        other => other.to_vec(),
    };
    let map = match sh.occupancy {
        Occupancy::Grid => CellMap::Grid(
            Discretizer::new(&bounds, &bins, &sh.tile_offsets).map_err(|e| e.to_string())?,
        ),
        Occupancy::Simhash => {
            CellMap::SimHash(SimHash::new(&bounds, sh.hash_bits, sh.hash_tables)?)
        }
        Occupancy::Pairwise => {
            let b = bins.iter().copied().max().unwrap_or(10);
            CellMap::Pairwise(Pairwise::new(&bounds, b)?)
        }
    };
    let grid = OccupancyGrid::with_map(map, n_actions);
    Ok(match pooling {
        Some(p) => grid.with_pooling(p),
        None => grid,
    })
}

/// One agent of a trial with its bookkeeping.
struct Member {
    /// A team member's own variant ([`Variant::for_agent`]); `None` when agents are alike.
    own: Option<Box<Variant>>,
    /// Its own environment; `None` for a player of the trial's Markov game.
    env: Option<Box<dyn Env>>,
    learner: Box<dyn Learner>,
    peer: PeerState,
    seeds: AgentSeeds,
    /// The environment seed, taken by the first reset.
    env_seed: Option<u64>,
    rewards: Vec<f64>,
    /// Env steps when each episode ended.
    ends: Vec<u64>,
    steps: u64,
    trace: Option<Vec<StepTrace>>,
    /// Observation and action space as the learner sees them.
    spaces: (Space, Space),
    /// The highest goal-window mean so far (for the `best` save).
    best: f64,
}

impl Member {
    /// The variant this member was built as: its own in a team, else the trial's.
    fn kind<'a>(&'a self, v: &'a Variant) -> &'a Variant {
        self.own.as_deref().unwrap_or(v)
    }

    fn finished(&self, v: &Variant) -> bool {
        goal_reached(&self.rewards, v.goal.window, v.goal.bound)
            || self.rewards.len() >= v.goal.max_episodes
            || v.goal.max_steps.is_some_and(|m| self.total_steps() >= m)
    }

    /// Env steps so far; A2C and PPO also step environments of their own, which their
    /// learner counts.
    fn total_steps(&self) -> u64 {
        self.steps.max(self.learner.counters().steps)
    }

    fn play(&mut self) {
        if self.peer.done {
            return;
        }
        let Some(env) = self.env.as_mut() else {
            return;
        };
        if let Some(t) = self.trace.as_mut() {
            t.clear();
        }
        let trace = self.trace.as_mut();
        let ep = play_episode(env, &mut self.learner, self.env_seed.take(), trace);
        self.rewards.push(ep.reward);
        self.steps += ep.steps;
        self.ends.push(self.total_steps());
    }

    fn snapshot(&self, trial: usize, agent: usize) -> Snapshot<'_> {
        Snapshot {
            learner: &*self.learner,
            spaces: &self.spaces,
            seeds: self.seeds,
            rewards: &self.rewards,
            steps: self.steps,
            trial,
            agent,
        }
    }

    fn result(self, v: &Variant, exp_seed: u64, trial: usize, agent: usize) -> TrialResult {
        let solved = goal_reached(&self.rewards, v.goal.window, v.goal.bound);
        let c = self.learner.counters();
        TrialResult {
            variant: v.name.clone(),
            member: v.member_name(agent).map(str::to_string),
            trial,
            agent,
            experiment_seed: exp_seed,
            seed_scheme: SEED_SCHEME.to_string(),
            seeds: self.seeds,
            solved,
            etc: if solved {
                self.rewards.len()
            } else {
                v.goal.max_episodes
            },
            episodes: self.rewards.len(),
            // A2C also steps environments of its own: the learner's count is the total.
            steps: self.total_steps(),
            updates: c.updates,
            episode_rewards: self.rewards,
            episode_steps: self.ends,
            experiences_sent: self.peer.sent,
            experiences_received: self.peer.received,
            bytes_sent: self.peer.bytes_sent,
            bytes_received: self.peer.bytes_received,
            wall_s: 0.0,
            sharing_wall_s: 0.0,
            lost_agents: Vec::new(),
        }
    }
}

/// What a trial needs from its runner.
pub(crate) struct TrialSetup<'a> {
    pub exp_seed: u64,
    pub envs: &'a EnvFactory,
    pub games: &'a GameFactory,
    pub learners: &'a LearnerFactory,
    pub observers: &'a [&'a dyn Observer],
    /// Which trained agents to save, and where.
    pub save: Option<&'a SavePlan>,
    /// Where trials' mid-trial checkpoints are read and written.
    pub checkpoints: Option<&'a CheckpointPlan>,
}

impl TrialSetup<'_> {
    /// Agent `i` of the trial; `seat`: the spaces of its player in the trial's game.
    fn member(
        &self,
        team: &Variant,
        trial: usize,
        i: usize,
        seat: Option<(Space, Space)>,
    ) -> Result<Member, RunError> {
        // A team's agent is built as the agent of a variant of its kind.
        let view = team.for_agent(i);
        let v: &Variant = &view;
        let seeds = agent_seeds(self.exp_seed, v, trial, i);
        // In a team whose members aggregate states differently, one on aggregated states
        // plays the raw environment and aggregates in its learner (shares raw rows); so
        // does every player of a game on aggregated states (the game gives raw ones).
        let aggregate = match (&v.env.state_bins, &v.env.state_bounds) {
            (Some(bins), Some(bounds)) if team.shares_raw_states() || v.env.game.is_some() => {
                Some((bins, bounds))
            }
            _ => None,
        };
        // A player of a game sees its seat's spaces.
        let (env, (raw_observation, actions)) = match seat {
            Some(spaces) => (None, spaces),
            None => {
                let env = match aggregate {
                    None => (self.envs)(v, seeds.environment)?,
                    Some(_) => {
                        let raw = Variant {
                            env: v.env.raw(),
                            ..v.clone()
                        };
                        (self.envs)(&raw, seeds.environment)?
                    }
                };
                let spaces = (env.observation_space(), env.action_space());
                (Some(env), spaces)
            }
        };
        let observation = match aggregate {
            None => raw_observation.clone(),
            Some((bins, _)) => Space::Discrete(bins.iter().product()),
        };
        let ctx = LearnerContext {
            variant: v,
            observation: &observation,
            actions: &actions,
            seeds,
            agent: i,
            envs: self.envs,
        };
        let mut learner = (self.learners)(&ctx)?;
        if team.is_team() || aggregate.is_some() {
            let at = (self.exp_seed, trial, i);
            learner = dress(
                team,
                v,
                at,
                learner,
                aggregate,
                (&raw_observation, &actions),
            )?;
        }
        learner.set_id(i as u8);
        if let Some(plan) = self.save {
            plan.check(v, &*learner)?;
        }
        if self.checkpoints.is_some_and(|p| p.every.is_some()) {
            let unfit = |e: crate::state::StateError| RunError::Unfit {
                variant: v.name.clone(),
                message: format!("--checkpoint-every: {e}"),
            };
            learner.save_state().map_err(unfit)?;
            if let Some(env) = &env {
                env.save_state().map_err(unfit)?;
            }
        }
        let sh = &v.sharing;
        if sh.method == ShareMethod::Seac
            && !learner.rollout_sharer().is_some_and(|r| r.hold_updates())
        {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: "sharing.method = \"seac\" needs an actor-critic or A2C learner of its \
                          own (not one under a team member's handicap or state bins)"
                    .into(),
            });
        }
        if sh.method.uses_board() {
            let unfit = |message: String| RunError::Unfit {
                variant: v.name.clone(),
                message,
            };
            let sharer = learner.sharer().ok_or_else(|| {
                unfit(format!(
                    "sharing.method = {:?} needs a learner with a replay buffer",
                    sh.method
                ))
            })?;
            if sh.method.is_focused() {
                // Continuous actions are part of the stored row: one action cell.
                let n = actions.n().unwrap_or(1);
                let rows = sharer.row_space(&raw_observation);
                sharer.keep_grid(sharing_grid(sh, &rows, n).map_err(unfit)?);
            }
            if sh.skip_known {
                sharer.keep_provenance();
            }
            if sh.method == ShareMethod::Super && sharer.td_errors(&[]).is_none() {
                return Err(unfit(
                    "sharing.method = \"super\" relays by a DQN's TD errors; this learner has \
                     none"
                        .into(),
                ));
            }
            if let Some(d) = sh.age_decay
                && !sharer.decay_received(d)
            {
                return Err(unfit(
                    "sharing.age_decay weighs received experiences in a DQN's loss; this \
                     learner's loss takes no per-experience weights"
                        .into(),
                ));
            }
        }
        let share_seed = derive_seed(
            self.exp_seed,
            v.index as u64,
            trial as u64,
            i as u64,
            Purpose::Sharing,
        );
        let wants_steps = self.observers.iter().any(|o| o.wants_steps());
        let own = team.is_team().then(|| Box::new(view.into_owned()));
        Ok(Member {
            own,
            env,
            learner,
            peer: PeerState::new(i as u8, share_seed),
            seeds,
            env_seed: Some(seeds.environment),
            rewards: Vec::new(),
            ends: Vec::new(),
            steps: 0,
            trace: wants_steps.then(Vec::new),
            spaces: (observation, actions),
            best: f64::NEG_INFINITY,
        })
    }

    fn emit(&self, e: &Event<'_>) -> Result<(), RunError> {
        for o in self.observers {
            o.on_event(e).map_err(RunError::Observer)?;
        }
        Ok(())
    }

    fn episode_events(
        &self,
        v: &Variant,
        trial: usize,
        members: &[Member],
    ) -> Result<(), RunError> {
        if self.observers.is_empty() {
            return Ok(());
        }
        for (i, m) in members.iter().enumerate() {
            let Some(&reward) = m.rewards.last() else {
                continue;
            };
            if m.peer.done {
                continue;
            }
            self.emit(&Event::Episode(&EpisodeEvent {
                variant: &v.name,
                trial,
                agent: i,
                episode: m.rewards.len(),
                reward,
                steps: m.steps,
                scalars: m.learner.scalars(),
                received: m.peer.received,
                trace: m.trace.as_deref().unwrap_or(&[]),
            }))?;
        }
        Ok(())
    }

    /// Saves what the plan asks after the round's episodes (members that played one).
    fn save_round(
        &self,
        v: &Variant,
        trial: usize,
        members: &mut [Member],
        first: usize,
    ) -> Result<(), RunError> {
        let Some(plan) = self.save else {
            return Ok(());
        };
        for (i, m) in members.iter_mut().enumerate() {
            if m.peer.done || m.rewards.is_empty() {
                continue;
            }
            let mut best = m.best;
            plan.after_episode(m.kind(v), &m.snapshot(trial, first + i), &mut best)?;
            m.best = best;
        }
        Ok(())
    }

    /// Saves every member's `final` when the plan asks.
    fn save_final(
        &self,
        v: &Variant,
        trial: usize,
        members: &[Member],
        first: usize,
    ) -> Result<(), RunError> {
        match self.save {
            Some(plan) if plan.spec.at_end => members.iter().enumerate().try_for_each(|(i, m)| {
                plan.write(m.kind(v), &m.snapshot(trial, first + i), "final")
            }),
            _ => Ok(()),
        }
    }

    /// The trial's state after `round` rounds.
    ///
    /// A game's state is kept as the first member's environment (its players have none).
    fn capture(
        &self,
        v: &Variant,
        trial: usize,
        (members, game): (&[Member], Option<&dyn Game>),
        (round, sharing_s): (u64, f64),
    ) -> Result<TrialState, RunError> {
        let at = |i: usize, e: crate::state::StateError| RunError::Unfit {
            variant: v.name.clone(),
            message: format!("trial {trial} agent {i}: {e}"),
        };
        let mut members = members
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let env = match &m.env {
                    Some(e) => e.save_state().map_err(|e| at(i, e))?,
                    None => Vec::new(),
                };
                Ok(MemberState {
                    env,
                    learner: m.learner.save_state().map_err(|e| at(i, e))?,
                    peer: m.peer.clone(),
                    env_seed: m.env_seed,
                    rewards: m.rewards.clone(),
                    ends: m.ends.clone(),
                    steps: m.steps,
                    best: m.best,
                })
            })
            .collect::<Result<Vec<_>, RunError>>()?;
        if let (Some(g), Some(first)) = (game, members.first_mut()) {
            first.env = g.save_state().map_err(|e| at(0, e))?;
        }
        Ok(TrialState {
            round,
            sharing_s,
            members,
        })
    }

    /// Restores a checkpoint into freshly built members; returns (rounds played, seconds
    /// spent sharing).
    fn restore(
        &self,
        v: &Variant,
        trial: usize,
        (members, mut game): (&mut [Member], Option<&mut dyn Game>),
        state: TrialState,
    ) -> Result<(u64, f64), RunError> {
        let path = self
            .checkpoints
            .map(|p| p.path(&v.name, trial))
            .unwrap_or_default();
        let bad = |what: String| RunError::Checkpoint {
            path: path.clone(),
            what,
        };
        if state.members.len() != members.len() {
            return Err(bad(format!(
                "{} agents saved, the trial has {}",
                state.members.len(),
                members.len()
            )));
        }
        for (i, (m, s)) in members.iter_mut().zip(state.members).enumerate() {
            let env = match (&mut m.env, i, game.as_deref_mut()) {
                (Some(e), _, _) => e.load_state(&s.env),
                (None, 0, Some(g)) => g.load_state(&s.env),
                (None, _, _) => Ok(()),
            };
            env.and_then(|()| m.learner.load_state(&s.learner))
                .map_err(|e| bad(format!("agent {i}: {e}")))?;
            m.peer = s.peer;
            m.env_seed = s.env_seed;
            m.rewards = s.rewards;
            m.ends = s.ends;
            m.steps = s.steps;
            m.best = s.best;
        }
        Ok((state.round, state.sharing_s))
    }

    /// Writes the trial's checkpoint when one is due after `round` rounds.
    fn checkpoint(
        &self,
        v: &Variant,
        trial: usize,
        players: (&[Member], Option<&dyn Game>),
        at: (u64, f64),
    ) -> Result<(), RunError> {
        match self.checkpoints {
            Some(plan) if plan.due(at.0) => {
                plan.write(v, trial, self.capture(v, trial, players, at)?)
            }
            _ => Ok(()),
        }
    }

    /// Runs trial `trial` of `v` on `board`; returns one result per agent, in agent order.
    pub fn run<B: Board>(
        &self,
        v: &Variant,
        trial: usize,
        board: &mut B,
    ) -> Result<Vec<TrialResult>, RunError> {
        let start = Instant::now();
        // A Markov game all agents play, seeded with the first agent's environment seed.
        let mut game = match &v.env.game {
            None => None,
            Some(id) => {
                let seed = agent_seeds(self.exp_seed, v, trial, 0).environment;
                let g = (self.games)(v, seed)?;
                if g.agents() != v.agents {
                    return Err(RunError::Unfit {
                        variant: v.name.clone(),
                        message: format!(
                            "{} has {} agents; the variant has agents = {}",
                            id.name(),
                            g.agents(),
                            v.agents
                        ),
                    });
                }
                Some(g)
            }
        };
        let mut members = (0..v.agents)
            .map(|i| {
                let seat = game
                    .as_ref()
                    .map(|g| (g.observation_space(i), g.action_space(i)));
                self.member(v, trial, i, seat)
            })
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(g) = &game
            && self.checkpoints.is_some_and(|p| p.every.is_some())
        {
            g.save_state().map_err(|e| RunError::Unfit {
                variant: v.name.clone(),
                message: format!("--checkpoint-every: {e}"),
            })?;
        }
        let sharing = v.sharing.method.uses_board() && v.agents > 1;
        // A team's members, or a game's seats, may keep rows of different forms.
        if sharing && (v.is_team() || game.is_some()) {
            rows_fit(v, &mut members)?;
        }
        let mut round = 0u64;
        let mut sharing_s = 0.0;
        if let Some(state) = self
            .checkpoints
            .map(|p| p.read(v, trial))
            .transpose()?
            .flatten()
        {
            let g = game.as_deref_mut().map(|g| g as &mut dyn Game);
            (round, sharing_s) = self.restore(v, trial, (&mut members, g), state)?;
            self.emit(&Event::Resumed {
                variant: v,
                trial,
                round,
            })?;
        }
        loop {
            // As fasterRL: the goal is checked before each episode (the top of a round).
            for m in members.iter_mut() {
                m.peer.done |= m.finished(v);
            }
            if game.is_some() {
                // A game's players play on together until every one is finished.
                let all = members.iter().all(|m| m.peer.done);
                members.iter_mut().for_each(|m| m.peer.done = all);
            }
            if members.iter().all(|m| m.peer.done) {
                break;
            }
            match game.as_deref_mut() {
                Some(g) => play_game(g, &mut members, v.sharing.seac_coef),
                None if members.len() == 1 => members.iter_mut().for_each(Member::play),
                None => members.par_iter_mut().for_each(Member::play),
            }
            self.episode_events(v, trial, &members)?;
            self.save_round(v, trial, &mut members, 0)?;
            if sharing {
                for m in members.iter_mut() {
                    m.peer.finished = m.finished(v);
                    if !v.sharing.completion_lag && game.is_none() {
                        m.peer.done |= m.peer.finished;
                    }
                }
                let t = Instant::now();
                share(v, &mut members, board, round)?;
                sharing_s += t.elapsed().as_secs_f64();
            }
            round += 1;
            let g = game.as_deref().map(|g| g as &dyn Game);
            self.checkpoint(v, trial, (&members, g), (round, sharing_s))?;
        }
        self.save_final(v, trial, &members, 0)?;
        let wall_s = start.elapsed().as_secs_f64();
        Ok(members
            .into_iter()
            .enumerate()
            .map(|(i, m)| TrialResult {
                wall_s,
                sharing_wall_s: sharing_s,
                ..m.result(v, self.exp_seed, trial, i)
            })
            .collect())
    }
}

impl TrialSetup<'_> {
    /// Runs agent `agent` of trial `trial` of `v` alone in this process, sharing through
    /// `board` with peers that run the same method elsewhere; returns its result.
    ///
    /// The same rounds as [`TrialSetup::run`], from one agent's side: it plays its episode,
    /// posts its request, answers the round's requests, takes its inbox; the trial ends on
    /// the round where every request says `last`. With the same board contents this gives
    /// the in-process result bit for bit.
    pub fn run_agent<B: Board>(
        &self,
        v: &Variant,
        trial: usize,
        agent: usize,
        board: &mut B,
    ) -> Result<TrialResult, RunError> {
        let start = Instant::now();
        if let Some(g) = &v.env.game {
            return Err(RunError::Unfit {
                variant: v.name.clone(),
                message: format!(
                    "the agents of {} play one game together, so one of them cannot run in a \
                     process of its own: run the trial whole (maces run, or a queue worker)",
                    g.name()
                ),
            });
        }
        let mut m = self.member(v, trial, agent, None)?;
        let sharing = v.sharing.method.uses_board() && v.agents > 1;
        let board_err = |e: B::Error| RunError::Board(Box::new(e));
        let actions = m.spaces.1.n().unwrap_or(1);
        if let Some(s) = m.learner.sharer() {
            // Image stacks `[k, h, w]` are made of frames of h·w values.
            let raw = m.env.as_ref().map(|e| e.observation_space());
            let frame = match *s
                .row_space(raw.as_ref().unwrap_or(&m.spaces.0))
                .shape()
                .as_slice()
            {
                [_, h, w] => Some(h * w),
                _ => None,
            };
            board.expect_rows(s.teacher_view().0.ring.dim(), frame, actions);
        }
        let mut round = 0u64;
        let mut sharing_s = 0.0;
        loop {
            m.peer.done |= m.finished(v);
            if m.peer.done && (!sharing || round == 0) {
                // Alone, or at round 0 where every agent of the variant is equally done.
                break;
            }
            m.play();
            self.episode_events(v, trial, std::slice::from_ref(&m))?;
            self.save_round(v, trial, std::slice::from_mut(&mut m), agent)?;
            if !sharing {
                continue;
            }
            m.peer.finished = m.finished(v);
            if !v.sharing.completion_lag {
                m.peer.done |= m.peer.finished;
            }
            let t = Instant::now();
            let learner = m.learner.sharer().ok_or_else(|| stopped_sharing(v))?;
            let sh = &v.sharing;
            post_request(sh, &m.peer, &*learner, round, board).map_err(board_err)?;
            let requests = board.requests(round, v.agents).map_err(board_err)?;
            answer_requests(sh, &mut m.peer, learner, &requests, round, board)
                .map_err(board_err)?;
            receive_inbox(sh, &mut m.peer, learner, round, v.agents, board).map_err(board_err)?;
            board.end_round(round).map_err(board_err)?;
            sharing_s += t.elapsed().as_secs_f64();
            round += 1;
            if requests.iter().all(|r| r.last) {
                break;
            }
        }
        self.save_final(v, trial, std::slice::from_ref(&m), agent)?;
        Ok(TrialResult {
            wall_s: start.elapsed().as_secs_f64(),
            sharing_wall_s: sharing_s,
            lost_agents: board.lost().into_iter().map(usize::from).collect(),
            ..m.result(v, self.exp_seed, trial, agent)
        })
    }
}

/// An action a learner chose, kept past the learner's borrow.
enum Chosen {
    Discrete(usize),
    Continuous(Vec<f32>),
}

impl Chosen {
    fn of(a: Action<'_>) -> Self {
        match a {
            Action::Discrete(k) => Chosen::Discrete(k),
            Action::Continuous(v) => Chosen::Continuous(v.to_vec()),
        }
    }
    fn action(&self) -> Action<'_> {
        match self {
            Chosen::Discrete(k) => Action::Discrete(*k),
            Chosen::Continuous(v) => Action::Continuous(v),
        }
    }
}

/// One episode of the trial's game: every player acts on its own observation, the game
/// steps once with all the actions, every player learns from its side of the step (with
/// `seac = Some(λ)`, the players' full rollouts are then exchanged: see [`seac_exchange`]);
/// the episode ends for all when the game ends it for any (the games built here end for
/// all at once). The first episode resets with the first player's environment seed.
fn play_game(game: &mut dyn Game, members: &mut [Member], seac: Option<f64>) {
    let seed = members
        .iter_mut()
        .fold(None, |s, m| s.or(m.env_seed.take()));
    game.reset(seed);
    let mut obs: Vec<Vec<f32>> = (0..members.len())
        .map(|i| game.last(i).obs.to_vec())
        .collect();
    let mut reward = vec![0.0; members.len()];
    let mut steps = 0u64;
    loop {
        let chosen: Vec<Chosen> = members
            .par_iter_mut()
            .zip(obs.par_iter())
            .map(|(m, o)| Chosen::of(m.learner.act(o)))
            .collect();
        let actions: Vec<Action<'_>> = chosen.iter().map(Chosen::action).collect();
        game.step(&actions);
        let g = &*game;
        let done = members
            .par_iter_mut()
            .zip(obs.par_iter_mut())
            .zip(reward.par_iter_mut())
            .enumerate()
            .map(|(i, ((m, o), r))| {
                let step = g.last(i);
                m.learner.observe(o, &step);
                *r += step.reward;
                o.copy_from_slice(step.obs);
                step.done()
            })
            .reduce(|| false, |a, b| a || b);
        if let Some(coef) = seac {
            seac_exchange(members, coef);
        }
        steps += 1;
        if done {
            break;
        }
    }
    for (m, r) in members.iter_mut().zip(reward) {
        m.learner.end_episode();
        m.rewards.push(r);
        m.steps += steps;
        m.ends.push(m.total_steps());
    }
}

/// SEAC's exchange, once every player's rollout is full (they fill in lock-step): each
/// hands out its rollout under its current networks, then each learns from its own and
/// every other one's, so no player learns from a peer that has already updated.
fn seac_exchange(members: &mut [Member], coef: f64) {
    let ready = members.iter_mut().all(|m| {
        m.learner
            .rollout_sharer()
            .is_some_and(|r| r.rollout_ready())
    });
    if !ready {
        return;
    }
    let shared: Vec<SharedRollout> = members
        .par_iter_mut()
        .filter_map(|m| m.learner.rollout_sharer().map(|r| r.shared_rollout()))
        .collect();
    members.par_iter_mut().enumerate().for_each(|(i, m)| {
        let peers: Vec<&SharedRollout> = shared
            .iter()
            .enumerate()
            .filter_map(|(k, r)| (k != i).then_some(r))
            .collect();
        if let Some(r) = m.learner.rollout_sharer() {
            r.learn_with_peers(&shared[i], &peers, coef);
        }
    });
}

/// A member's state aggregation: bins and bounds per raw variable.
type Aggregation<'a> = (&'a Vec<usize>, &'a Vec<(f32, f32)>);

/// A team member's learner dressed for its place in the team, innermost first: states
/// aggregated in the learner where the team shares raw rows, a teaching buffer where it
/// cannot take experiences, its handicap outermost (so what it keeps is what it saw).
fn dress(
    team: &Variant,
    v: &Variant,
    (exp_seed, trial, i): (u64, usize, usize),
    mut learner: Box<dyn Learner>,
    aggregate: Option<Aggregation<'_>>,
    (observation, actions): (&Space, &Space),
) -> Result<Box<dyn Learner>, RunError> {
    let who = team.member_name(i).unwrap_or_default();
    let unfit = |message: String| RunError::Unfit {
        variant: v.name.clone(),
        message: format!("agents `{who}`: {message}"),
    };
    if let Some((bins, bounds)) = aggregate {
        let wrapped = Aggregated::new(learner, bounds, bins, crate::agent::TEACH_BUFFER)
            .map_err(|e| unfit(e.to_string()))?;
        learner = Box::new(wrapped);
    }
    if team.teaches_only(i) && team.sharing.method != ShareMethod::None {
        if actions.n().is_none() {
            return Err(unfit(
                "its learner cannot take experiences and teaches only, which needs discrete actions"
                    .into(),
            ));
        }
        learner = Box::new(TeachOnly::new(learner, observation.flat_dim()));
    }
    let handicap = team.perturbation(i);
    if !handicap.is_none() {
        let noise = handicap.obs_noise;
        if let Some((index, _)) = noise
            && index >= observation.flat_dim()
        {
            return Err(unfit(format!(
                "obs_noise.index = {index} is not a variable of its {}-variable observations",
                observation.flat_dim()
            )));
        }
        let seed = derive_seed(
            exp_seed,
            v.index as u64,
            trial as u64,
            i as u64,
            Purpose::Perturbation,
        );
        learner = Box::new(Perturbed::new(learner, handicap.reward_scale, noise, seed));
    }
    Ok(learner)
}

/// A sharing team's buffers store rows of one width and actions of one space, or the
/// error names two members that differ.
fn rows_fit(v: &Variant, members: &mut [Member]) -> Result<(), RunError> {
    let mut first: Option<(usize, usize, usize)> = None;
    for (i, m) in members.iter_mut().enumerate() {
        let actions = m.spaces.1.n().unwrap_or(1);
        let s = m.learner.sharer().ok_or_else(|| stopped_sharing(v))?;
        let dim = s.teacher_view().0.ring.dim();
        match first {
            None => first = Some((i, dim, actions)),
            Some((j, d, a)) if (d, a) != (dim, actions) => {
                let who = |k: usize| {
                    v.member_name(k)
                        .map_or_else(|| format!("agent {k}"), str::to_string)
                };
                return Err(RunError::Unfit {
                    variant: v.name.clone(),
                    message: format!(
                        "agents `{}` (rows of {d} values, {a} action(s)) and `{}` (rows of {dim}                          values, {actions} action(s)) store experiences of different forms and                          cannot share them: give them the same observation and action view, or                          set sharing.method = \"none\"",
                        who(j),
                        who(i)
                    ),
                });
            }
            Some(_) => {}
        }
    }
    Ok(())
}

/// The error of a sharing member whose learner no longer offers its buffer.
fn stopped_sharing(v: &Variant) -> RunError {
    RunError::Unfit {
        variant: v.name.clone(),
        message: "a learner stopped offering its replay buffer for sharing".into(),
    }
}

/// The sharing stage of one round for the members of a trial.
fn share<B: Board>(
    v: &Variant,
    members: &mut [Member],
    board: &mut B,
    round: u64,
) -> Result<(), RunError> {
    let mut peers: Vec<(&mut PeerState, &mut dyn Sharer)> = Vec::with_capacity(members.len());
    for m in members.iter_mut() {
        // Every member of a sharing variant was checked to have a sharer when it was made.
        let s = m.learner.sharer().ok_or_else(|| stopped_sharing(v))?;
        peers.push((&mut m.peer, s));
    }
    share_round(&v.sharing, &mut peers, board, round).map_err(|e| RunError::Board(Box::new(e)))
}

/// Runs one trial of `v` with the built-in environments and learners, in memory.
///
/// A round: every unfinished agent plays one episode (in parallel; nothing is exchanged
/// inside an episode), then, when sharing, every agent posts a request, every teacher
/// answers, and each requester adds its inbox to its buffer in teacher-index order.
pub fn run_trial(exp_seed: u64, v: &Variant, trial: usize) -> Result<Vec<TrialResult>, RunError> {
    let envs = super::factory::builtin_envs();
    let games = super::factory::builtin_games();
    let learners = super::factory::builtin_learners();
    TrialSetup {
        exp_seed,
        envs: &envs,
        games: &games,
        learners: &learners,
        observers: &[],
        save: None,
        checkpoints: None,
    }
    .run(v, trial, &mut InProcessBoard::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_window_semantics() {
        assert!(!goal_reached(&[200.0; 9], 10, 199.0));
        assert!(goal_reached(&[200.0; 10], 10, 199.0));
        let mut r = vec![200.0; 9];
        r.push(190.0);
        assert!(
            goal_reached(&r, 10, 199.0),
            "nine 200s and one 190 make 1990"
        );
        r[9] = 189.0;
        assert!(!goal_reached(&r, 10, 199.0));
    }
}
