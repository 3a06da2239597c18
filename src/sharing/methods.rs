//! The teacher's side of the four sharing methods: which of its experiences it sends.
//!
//! `select_focused_into` (about 100 lines) is the Focused ES selection kept whole: its
//! merge of the teacher's cells with the learner's explored list is the hot loop of a
//! 64-agent trial.

use super::board::SharedBatch;
use super::grid::{OccupancyGrid, Snapshot};
use crate::replay::{Replay, SumTree};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How agents share experiences.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShareMethod {
    /// No sharing.
    None,
    /// Naive ES: a uniform batch of min(κ, |D|), broadcast to every peer.
    Naive,
    /// Focused ES: each request answered from the requester's unexplored cells.
    Focused,
    /// Prioritized ES: a batch drawn by the teacher's priorities, broadcast.
    Prioritized,
    /// Prioritized Focused ES: focused candidates drawn by the teacher's priorities.
    PrioritizedFocused,
    /// SUPER's relay: each round's new experiences with high TD errors, broadcast
    /// (`sharing.super_mode`, `sharing.bandwidth`; DQN only).
    Super,
    /// SEAC: every actor-critic learns from its peers' rollouts too, importance-weighted
    /// (`sharing.seac_coef`; actor-critic and A2C in a game only; no board).
    Seac,
}

impl ShareMethod {
    /// Sends experiences over the board each round (every method but none and SEAC).
    pub fn uses_board(self) -> bool {
        !matches!(self, ShareMethod::None | ShareMethod::Seac)
    }
    /// Uses the occupancy grid.
    pub fn is_focused(self) -> bool {
        matches!(self, ShareMethod::Focused | ShareMethod::PrioritizedFocused)
    }
    /// Draws by priority.
    pub(crate) fn is_prioritized(self) -> bool {
        matches!(
            self,
            ShareMethod::Prioritized | ShareMethod::PrioritizedFocused
        )
    }
    /// One batch per teacher per round, sent to everyone.
    pub(crate) fn is_broadcast(self) -> bool {
        matches!(self, ShareMethod::Naive | ShareMethod::Prioritized)
    }
}

/// Teacher-side draw settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawRules<'a> {
    /// κ.
    pub kappa: usize,
    /// fasterRL draws: prioritized draws with replacement, and Prioritized Focused ES
    /// draws exactly κ whatever the number of candidates (spec §3).
    pub fasterrl_draws: bool,
    /// List each experience once even when several tilings mark it unexplored.
    pub dedup_tiles: bool,
    /// Focused ES: spread κ over the unexplored cells (one experience per cell, cells in
    /// random order, pass after pass) instead of drawing uniformly over their experiences.
    pub per_cell: bool,
    /// Draw only from experiences younger than this (experience ageing).
    pub max_age: Option<usize>,
    /// What the ages of `max_age` count.
    pub ages: Ages<'a>,
}

/// How a teacher reads an experience's age for `max_age`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Ages<'a> {
    /// Experiences pushed into its buffer after it (0: the newest).
    #[default]
    Slots,
    /// Experiences its maker made after it: each maker's count now, by agent index
    /// (`None`: unknown, and then the experience counts as new).
    Steps(&'a [Option<u32>]),
}

/// How many pushes ago slot `s` of `replay` was written (0: the newest).
fn slot_age(replay: &Replay, s: usize) -> usize {
    let cap = replay.ring.capacity();
    (replay.ring.next_slot() + cap - 1 - s) % cap
}

/// The age of slot `s` as `ages` counts it.
fn age(replay: &Replay, s: usize, ages: Ages<'_>) -> usize {
    match ages {
        Ages::Slots => slot_age(replay, s),
        Ages::Steps(now) => {
            let m = replay.ring.meta(s);
            match now.get(usize::from(m.origin)).copied().flatten() {
                Some(n) => n.wrapping_sub(m.seq).wrapping_sub(1) as usize,
                None => 0,
            }
        }
    }
}

/// Slots of a broadcast batch (Naive or Prioritized ES).
pub fn select_broadcast(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &mut Replay,
    rng: &mut Rng,
) -> Vec<usize> {
    let len = replay.len();
    let mut out = Vec::new();
    if let Some(n) = rules.max_age {
        let cand: Vec<usize> = match rules.ages {
            // The newest min(n, len) slots, newest first.
            Ages::Slots => {
                let cap = replay.ring.capacity();
                let newest = replay.ring.next_slot() + cap - 1;
                (0..n.min(len)).map(|j| (newest - j) % cap).collect()
            }
            Ages::Steps(_) => (0..len)
                .filter(|&s| age(replay, s, rules.ages) < n)
                .collect(),
        };
        draw_from(method, rules, replay, &cand, rng, &mut out);
        return out;
    }
    let k = rules.kappa.min(len);
    match (method, replay.prio.as_mut()) {
        (ShareMethod::Prioritized, Some(pr)) => {
            if rules.fasterrl_draws {
                pr.sample(rng, len, k, &mut out);
            } else {
                pr.sample_distinct(rng, len, k, &mut out);
            }
        }
        _ => {
            out.resize(k, 0);
            rng.distinct_below(len, &mut out);
        }
    }
    out
}

/// Slots answering a focused request: experiences in cells the requester has explored at
/// most ζ times. `explored` is the request's sorted list of cells with count > ζ;
/// `exclude_origin` drops experiences that came from that agent.
///
/// Uniform Focused ES without exclusions costs O(non-empty teacher cells + κ log cells);
/// the prioritized and filtered forms list the candidates explicitly (O(|L|)).
pub fn select_focused(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &Replay,
    grid: &OccupancyGrid,
    explored: &[u64],
    exclude_origin: Option<u8>,
    rng: &mut Rng,
) -> Vec<usize> {
    select_focused_in(
        method,
        rules,
        replay,
        &grid.snapshot(),
        explored,
        exclude_origin,
        rng,
    )
}

/// [`select_focused`] over a snapshot of the teacher's grid (taken once per round and
/// reused for every request).
pub fn select_focused_in(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &Replay,
    grid: &Snapshot<'_>,
    explored: &[u64],
    exclude_origin: Option<u8>,
    rng: &mut Rng,
) -> Vec<usize> {
    let req = FocusedRequest {
        explored,
        exclude_origin,
    };
    let mut scratch = FocusScratch::default();
    select_focused_into(method, rules, replay, grid, req, rng, &mut scratch);
    scratch.out
}

/// One focused request as a teacher reads it: the requester's explored cells and the
/// origin whose experiences it does not want.
#[derive(Debug, Clone, Copy)]
pub struct FocusedRequest<'a> {
    /// Sorted cells the requester has explored more than ζ times.
    pub explored: &'a [u64],
    /// Drop experiences that came from this agent.
    pub exclude_origin: Option<u8>,
}

/// Working lists of [`select_focused_into`], kept between the requests a teacher answers.
#[derive(Debug, Default)]
pub struct FocusScratch {
    /// Indices into the snapshot's cells of the cells the requester has not explored.
    cells: Vec<u32>,
    /// Running experience counts over those cells.
    ends: Vec<usize>,
    /// Drawn positions.
    picks: Vec<usize>,
    /// Where each drawn position lies: (index into `cells`, place in that cell's list).
    at: Vec<(u32, usize)>,
    /// The selected slots.
    out: Vec<usize>,
}

/// [`select_focused_in`] with its working lists and its answer in `scratch`: the same draws
/// and the same slots in the same order.
pub fn select_focused_into<'s>(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &Replay,
    grid: &Snapshot<'_>,
    req: FocusedRequest<'_>,
    rng: &mut Rng,
    scratch: &'s mut FocusScratch,
) -> &'s [usize] {
    let out = &mut scratch.out;
    out.clear();
    let (explored, exclude_origin) = (req.explored, req.exclude_origin);
    // Merge-join the teacher's non-empty cells (in cell order) with the sorted explored list.
    let cells = &mut scratch.cells;
    cells.clear();
    let mut e = 0;
    for (ci, c) in grid.cells.iter().enumerate() {
        while e < explored.len() && explored[e] < c.cell {
            e += 1;
        }
        if e < explored.len() && explored[e] == c.cell {
            continue;
        }
        cells.push(ci as u32);
    }
    let cell = |i: u32| &grid.cells[i as usize];
    let explicit = method == ShareMethod::PrioritizedFocused
        || exclude_origin.is_some()
        || rules.dedup_tiles
        || rules.max_age.is_some();
    if !explicit && rules.per_cell {
        let lists: Vec<&VecDeque<u32>> = cells.iter().map(|&c| grid.slots(cell(c))).collect();
        *out = per_cell_draw(&lists, rules.kappa, rng);
        return out;
    }
    if !explicit {
        let ends = &mut scratch.ends;
        ends.clear();
        let mut total = 0usize;
        for &c in cells.iter() {
            total += cell(c).count as usize;
            ends.push(total);
        }
        let k = rules.kappa.min(total);
        let picks = &mut scratch.picks;
        picks.clear();
        picks.resize(k, 0);
        rng.distinct_below(total, picks);
        // First where every draw lies, asking for its list entry's cache line, then the
        // entries: the lists are scattered over the heap, and reading each entry at once
        // waited on one cache miss after another (`perf`: most of this function's time).
        let at = &mut scratch.at;
        at.clear();
        at.extend(picks.iter().map(|&p| {
            let ci = ends.partition_point(|&end| end <= p);
            let start = if ci == 0 { 0 } else { ends[ci - 1] };
            if let Some(s) = grid.slots(cell(cells[ci])).get(p - start) {
                crate::replay::prefetch_ref(s);
            }
            (cells[ci], p - start)
        }));
        out.extend(at.iter().map(|&(c, k)| grid.slots(cell(c))[k] as usize));
        return out;
    }
    let mut cand: Vec<usize> = cells
        .iter()
        .flat_map(|&c| grid.slots(cell(c)).iter().map(|s| *s as usize))
        .collect();
    if let Some(o) = exclude_origin {
        cand.retain(|&s| replay.ring.meta(s).origin != o);
    }
    if rules.dedup_tiles {
        cand.sort_unstable();
        cand.dedup();
    }
    if let Some(n) = rules.max_age {
        cand.retain(|&s| age(replay, s, rules.ages) < n);
    }
    draw_from(method, rules, replay, &cand, rng, out);
    out
}

/// Up to κ distinct slots of `cand` (by priority for the prioritized methods) into `out`.
fn draw_from(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &Replay,
    cand: &[usize],
    rng: &mut Rng,
    out: &mut Vec<usize>,
) {
    if cand.is_empty() {
        return;
    }
    match (method, replay.prio.as_ref()) {
        (ShareMethod::Prioritized | ShareMethod::PrioritizedFocused, Some(pr)) => {
            let w: Vec<f64> = cand.iter().map(|&s| pr.weight(s)).collect();
            let mut tree = SumTree::from_values(&w);
            let mut idx = Vec::new();
            if rules.fasterrl_draws {
                // The original's bug: exactly κ draws with replacement, whatever |L|.
                let total = tree.total();
                for _ in 0..rules.kappa {
                    idx.push(tree.find(rng.uniform() * total, cand.len()));
                }
            } else {
                tree.draw_distinct(rng, cand.len(), rules.kappa.min(cand.len()), &mut idx);
            }
            out.extend(idx.into_iter().map(|i| cand[i]));
        }
        _ => {
            let k = rules.kappa.min(cand.len());
            let mut picks = vec![0; k];
            rng.distinct_below(cand.len(), &mut picks);
            out.extend(picks.into_iter().map(|p| cand[p]));
        }
    }
}

/// κ slots spread over `cells`: in a random order of the cells, one more experience from
/// each cell that has one left, pass after pass; the experiences within a cell are distinct
/// and uniform. O(κ + cells).
fn per_cell_draw(
    cells: &[&std::collections::VecDeque<u32>],
    kappa: usize,
    rng: &mut Rng,
) -> Vec<usize> {
    let total: usize = cells.iter().map(|c| c.len()).sum();
    let k = kappa.min(total);
    let mut order: Vec<usize> = (0..cells.len()).collect();
    for i in (1..order.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        order.swap(i, j);
    }
    let mut counts = vec![0usize; cells.len()];
    let mut picked = 0;
    let mut live = order;
    while picked < k {
        live.retain(|&c| counts[c] < cells[c].len());
        for &c in &live {
            if picked == k {
                break;
            }
            counts[c] += 1;
            picked += 1;
        }
    }
    let mut out = Vec::with_capacity(k);
    let mut picks = Vec::new();
    for (c, &m) in counts.iter().enumerate() {
        if m == 0 {
            continue;
        }
        picks.clear();
        picks.resize(m, 0);
        rng.distinct_below(cells[c].len(), &mut picks);
        out.extend(picks.iter().map(|&p| cells[c][p] as usize));
    }
    out
}

/// Copies the slots into a batch from `from` to `to`, with the teacher's priorities when
/// `with_priority`.
pub fn batch_from_slots(
    replay: &Replay,
    slots: &[usize],
    from: u8,
    to: u8,
    round: u64,
    with_priority: bool,
) -> SharedBatch {
    let mut b = SharedBatch::default();
    batch_from_slots_into(&mut b, replay, slots, (from, to, round), with_priority);
    b
}

/// [`batch_from_slots`] into `b`, whose columns are cleared and refilled (a spent batch's
/// buffers are reused: a 64-agent round moves 4 032 batches of 8 columns each).
pub(crate) fn batch_from_slots_into(
    b: &mut SharedBatch,
    replay: &Replay,
    slots: &[usize],
    (from, to, round): (u8, u8, u64),
    with_priority: bool,
) {
    let dim = replay.ring.dim();
    (b.from, b.to, b.round, b.dim) = (from, to, round, dim);
    let n = slots.len();
    for col in [&mut b.s, &mut b.s2] {
        // Every element is written below: a recycled batch of at least this size keeps its
        // contents instead of being cleared (the fill was 2.5 % of a 64-agent trial).
        col.truncate(n * dim);
        col.resize(n * dim, 0.0);
    }
    let ring = &replay.ring;
    ring.prefetch_all(slots);
    for (k, &i) in slots.iter().enumerate() {
        ring.states_into(
            i,
            &mut b.s[k * dim..(k + 1) * dim],
            &mut b.s2[k * dim..(k + 1) * dim],
        );
    }
    // Column by column from the records (now cached): each a tight loop of known length.
    let meta = |i: &usize| ring.meta(*i);
    b.a.clear();
    b.a.extend(slots.iter().map(|i| meta(i).a));
    b.r.clear();
    b.r.extend(slots.iter().map(|i| meta(i).r));
    b.terminal.clear();
    b.terminal.extend(slots.iter().map(|i| meta(i).terminal));
    b.origin.clear();
    b.origin.extend(slots.iter().map(|i| meta(i).origin));
    b.seq.clear();
    b.seq.extend(slots.iter().map(|i| meta(i).seq));
    b.priority.clear();
    if with_priority && let Some(pr) = replay.prio.as_ref() {
        b.priority.extend(slots.iter().map(|&i| pr.get(i)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretize::Discretizer;
    use crate::replay::{PerConfig, PriorityRule, Transition, WeightNorm};
    use std::collections::VecDeque;

    /// Pushes an experience in cell `k % 10` made by `origin` as its `seq`-th, evicting the
    /// oldest from the grid when the ring is full.
    fn push_in_cell(r: &mut Replay, g: &mut OccupancyGrid, k: u32, (origin, seq): (u8, u32)) {
        if r.ring.is_full() {
            g.evict(r.ring.next_slot() as u32);
        }
        let x = [(k % 10) as f32 / 10.0 + 0.05];
        let slot = r.push(&Transition {
            s: &x,
            a: 0,
            r: 0.0,
            terminal: false,
            s2: &x,
            origin,
            seq,
        });
        g.insert(slot as u32, &x, 0);
    }

    fn filled(n: usize, per: bool) -> (Replay, OccupancyGrid) {
        let cfg = PerConfig {
            alpha: 1.0,
            beta_start: 0.4,
            beta_frames: 100,
            eps: 1e-6,
            priority: PriorityRule::AbsTd,
            beta_cap: true,
            weight_norm: WeightNorm::BatchMax,
        };
        let mut r = Replay::new(n, 1, per.then_some(cfg));
        let mut g = OccupancyGrid::new(Discretizer::new(&[(0.0, 1.0)], &[10], &[0.0]).unwrap(), 1);
        for k in 0..n as u32 {
            // Cell k % 10 gets the experiences; cell 9 only one of every 10.
            push_in_cell(&mut r, &mut g, k, ((k % 2) as u8, k));
        }
        (r, g)
    }

    fn rules(kappa: usize, fasterrl: bool) -> DrawRules<'static> {
        DrawRules {
            kappa,
            fasterrl_draws: fasterrl,
            dedup_tiles: false,
            per_cell: false,
            max_age: None,
            ages: Ages::Slots,
        }
    }

    #[test]
    fn per_cell_draws_spread_over_the_cells() {
        let big: VecDeque<u32> = (10..15).collect();
        let one: VecDeque<u32> = [20].into_iter().collect();
        let two: VecDeque<u32> = [30, 31].into_iter().collect();
        let cells = [&big, &one, &two];
        let mut rng = Rng::new(4);
        for (kappa, want_big) in [(3, 1), (5, 2), (8, 5), (100, 5)] {
            let mut got = per_cell_draw(&cells, kappa, &mut rng);
            assert_eq!(got.len(), kappa.min(8));
            let n_big = got.iter().filter(|s| (10..15).contains(*s)).count();
            assert_eq!(n_big, want_big, "κ = {kappa}: {got:?}");
            if kappa >= 3 {
                assert!(got.contains(&20), "every cell gets one before any gets two");
            }
            got.sort_unstable();
            got.dedup();
            assert_eq!(got.len(), kappa.min(8), "distinct experiences");
        }
    }

    #[test]
    fn ageing_draws_only_the_newest_experiences() {
        let mut r = Replay::new(100, 1, None);
        let mut g = OccupancyGrid::new(Discretizer::new(&[(0.0, 1.0)], &[10], &[0.0]).unwrap(), 1);
        // 150 pushes into 100 slots: the ring has wrapped; seq k is the k-th push.
        for k in 0..150u32 {
            push_in_cell(&mut r, &mut g, k, (0, k));
        }
        let aged = DrawRules {
            max_age: Some(30),
            ..rules(1000, false)
        };
        let seqs = |slots: &[usize]| -> Vec<u32> {
            let mut v: Vec<u32> = slots.iter().map(|&s| r.ring.meta(s).seq).collect();
            v.sort_unstable();
            v
        };
        let mut rng = Rng::new(3);
        let naive = select_broadcast(ShareMethod::Naive, &aged, &mut r.clone(), &mut rng);
        assert_eq!(
            seqs(&naive),
            (120..150).collect::<Vec<_>>(),
            "the 30 newest, each once"
        );
        let explored: Vec<u64> = (0..8).collect();
        // The 31 newest: the oldest of them, seq 119, lies in an unexplored cell.
        let aged = DrawRules {
            max_age: Some(31),
            ..aged
        };
        let focused = select_focused(
            ShareMethod::Focused,
            &aged,
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        let want: Vec<u32> = (119..150).filter(|k| k % 10 >= 8).collect();
        assert_eq!(seqs(&focused), want, "the newest of the unexplored cells");
        let all = select_broadcast(
            ShareMethod::Naive,
            &rules(1000, false),
            &mut r.clone(),
            &mut rng,
        );
        assert_eq!(
            seqs(&all),
            (50..150).collect::<Vec<_>>(),
            "without ageing, all"
        );
    }

    #[test]
    fn step_ageing_counts_each_makers_steps_since_it_made_the_experience() {
        // A teacher's buffer holding its own experiences (origin 0, seq 0..60) and a peer's
        // (origin 1, seq 1000..1060), interleaved.
        let mut r = Replay::new(200, 1, None);
        let mut g = OccupancyGrid::new(Discretizer::new(&[(0.0, 1.0)], &[10], &[0.0]).unwrap(), 1);
        for k in 0..60u32 {
            for maker in [(0u8, k), (1u8, 1000 + k)] {
                push_in_cell(&mut r, &mut g, k, maker);
            }
        }
        // The teacher has made 60 experiences, the peer 1100 (40 since its last one here).
        let now = [Some(60u32), Some(1100)];
        let aged = DrawRules {
            max_age: Some(50),
            ages: Ages::Steps(&now),
            ..rules(1000, false)
        };
        let made = |slots: &[usize]| -> Vec<(u8, u32)> {
            let mut v: Vec<(u8, u32)> = slots
                .iter()
                .map(|&s| (r.ring.meta(s).origin, r.ring.meta(s).seq))
                .collect();
            v.sort_unstable();
            v
        };
        let mut want: Vec<(u8, u32)> = (10..60).map(|k| (0, k)).collect();
        // The peer's: age 1100 − seq − 1 < 50, so seq ≥ 1050.
        want.extend((1050..1060).map(|k| (1, k)));
        let mut rng = Rng::new(5);
        let naive = select_broadcast(ShareMethod::Naive, &aged, &mut r.clone(), &mut rng);
        assert_eq!(made(&naive), want, "the young of both makers, each once");
        let explored: Vec<u64> = (0..8).collect();
        let focused = select_focused(
            ShareMethod::Focused,
            &aged,
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        let young_unexplored: Vec<(u8, u32)> =
            want.iter().copied().filter(|(_, k)| k % 10 >= 8).collect();
        assert_eq!(made(&focused), young_unexplored);
        // A maker whose count is unknown: its experiences count as new.
        let unknown = [Some(60u32), None];
        let aged = DrawRules {
            ages: Ages::Steps(&unknown),
            ..aged
        };
        let naive = select_broadcast(ShareMethod::Naive, &aged, &mut r.clone(), &mut rng);
        assert_eq!(made(&naive).iter().filter(|m| m.0 == 1).count(), 60);
    }

    #[test]
    fn focused_sends_only_unexplored_cells() {
        let (r, g) = filled(100, false);
        // The requester has explored cells 0..=7: only cells 8 and 9 may be sent.
        let explored: Vec<u64> = (0..8).collect();
        let mut rng = Rng::new(1);
        let slots = select_focused(
            ShareMethod::Focused,
            &rules(128, false),
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        assert_eq!(slots.len(), 20, "min(κ, |L|) = 20");
        let mut s = slots.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), 20, "without replacement");
        assert!(slots.iter().all(|&i| i % 10 >= 8));
        let few = select_focused(
            ShareMethod::Focused,
            &rules(5, false),
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        assert_eq!(few.len(), 5);
        let none = select_focused(
            ShareMethod::Focused,
            &rules(5, false),
            &r,
            &g,
            &(0..10).collect::<Vec<_>>(),
            None,
            &mut rng,
        );
        assert!(none.is_empty());
    }

    #[test]
    fn focused_exclusion_skips_the_requesters_own_experiences() {
        let (r, g) = filled(100, false);
        let mut rng = Rng::new(2);
        let slots = select_focused(
            ShareMethod::Focused,
            &rules(128, false),
            &r,
            &g,
            &[],
            Some(1),
            &mut rng,
        );
        assert_eq!(slots.len(), 50);
        assert!(slots.iter().all(|&i| r.ring.meta(i).origin == 0));
    }

    #[test]
    fn prioritized_focused_fasterrl_bug_sends_kappa_copies() {
        let (r, g) = filled(100, true);
        let explored: Vec<u64> = (0..9).collect(); // only cell 9: 10 candidates
        let mut rng = Rng::new(3);
        let bug = select_focused(
            ShareMethod::PrioritizedFocused,
            &rules(128, true),
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        assert_eq!(bug.len(), 128);
        assert!(bug.iter().all(|&i| i % 10 == 9));
        let fixed = select_focused(
            ShareMethod::PrioritizedFocused,
            &rules(128, false),
            &r,
            &g,
            &explored,
            None,
            &mut rng,
        );
        assert_eq!(fixed.len(), 10);
    }

    #[test]
    fn broadcast_sizes() {
        let (mut r, _) = filled(50, true);
        let mut rng = Rng::new(4);
        assert_eq!(
            select_broadcast(ShareMethod::Naive, &rules(128, false), &mut r, &mut rng).len(),
            50
        );
        let p = select_broadcast(
            ShareMethod::Prioritized,
            &rules(40, false),
            &mut r,
            &mut rng,
        );
        let mut s = p.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), 40);
        let b = batch_from_slots(&r, &p, 0, 1, 0, true);
        assert_eq!((b.len(), b.priority.len(), b.s.len()), (40, 40, 40));
        assert_eq!(b.payload_bytes(), 40 * (8 + 15));
    }

    #[test]
    fn a_reused_batch_equals_a_fresh_one() {
        let (r, _) = filled(50, true);
        let big: Vec<usize> = (0..40).collect();
        let small = [7usize, 3, 49, 0, 3];
        let mut b = batch_from_slots(&r, &big, 2, 5, 9, true);
        batch_from_slots_into(&mut b, &r, &small, (1, 4, 11), false);
        assert_eq!(b, batch_from_slots(&r, &small, 1, 4, 11, false));
        batch_from_slots_into(&mut b, &r, &big, (0, 3, 12), true);
        assert_eq!(b, batch_from_slots(&r, &big, 0, 3, 12, true));
        assert_eq!(b.priority.len(), 40);
    }

    #[test]
    fn focused_draws_with_kept_scratch_equal_fresh_ones() {
        let (r, g) = filled(200, false);
        let snap = g.snapshot();
        let explored: Vec<u64> = snap.cells.iter().step_by(3).map(|c| c.cell).collect();
        let (mut rng_a, mut rng_b) = (Rng::new(8), Rng::new(8));
        let mut scratch = FocusScratch {
            out: vec![99; 3],
            ..Default::default()
        };
        for (kappa, ex) in [(16, &explored[..]), (300, &[][..]), (5, &explored[1..])] {
            let fresh = select_focused_in(
                ShareMethod::Focused,
                &rules(kappa, false),
                &r,
                &snap,
                ex,
                None,
                &mut rng_a,
            );
            let req = FocusedRequest {
                explored: ex,
                exclude_origin: None,
            };
            let kept = select_focused_into(
                ShareMethod::Focused,
                &rules(kappa, false),
                &r,
                &snap,
                req,
                &mut rng_b,
                &mut scratch,
            );
            assert_eq!(kept, &fresh[..]);
        }
    }
}
