//! The teacher's side of the four sharing methods: which of its experiences it sends.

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
}

impl ShareMethod {
    /// Uses the occupancy grid.
    pub fn is_focused(self) -> bool {
        matches!(self, ShareMethod::Focused | ShareMethod::PrioritizedFocused)
    }
    /// Draws by priority.
    pub fn is_prioritized(self) -> bool {
        matches!(
            self,
            ShareMethod::Prioritized | ShareMethod::PrioritizedFocused
        )
    }
    /// One batch per teacher per round, sent to everyone.
    pub fn is_broadcast(self) -> bool {
        matches!(self, ShareMethod::Naive | ShareMethod::Prioritized)
    }
}

/// Teacher-side draw settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawRules {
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
}

/// Slots of a broadcast batch (Naive or Prioritized ES).
pub fn select_broadcast(
    method: ShareMethod,
    rules: &DrawRules,
    replay: &mut Replay,
    rng: &mut Rng,
) -> Vec<usize> {
    let len = replay.len();
    let k = rules.kappa.min(len);
    let mut out = Vec::new();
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
    // Merge-join the teacher's non-empty cells (in cell order) with the sorted explored list.
    let mut cells = Vec::new();
    let mut e = 0;
    for c in &grid.cells {
        while e < explored.len() && explored[e] < c.cell {
            e += 1;
        }
        if e < explored.len() && explored[e] == c.cell {
            continue;
        }
        cells.push(c);
    }
    let explicit =
        method == ShareMethod::PrioritizedFocused || exclude_origin.is_some() || rules.dedup_tiles;
    if !explicit && rules.per_cell {
        let lists: Vec<&VecDeque<u32>> = cells.iter().map(|c| grid.slots(c)).collect();
        return per_cell_draw(&lists, rules.kappa, rng);
    }
    if !explicit {
        let mut ends = Vec::with_capacity(cells.len());
        let mut total = 0usize;
        for c in &cells {
            total += c.count as usize;
            ends.push(total);
        }
        let k = rules.kappa.min(total);
        let mut picks = vec![0; k];
        rng.distinct_below(total, &mut picks);
        return picks
            .into_iter()
            .map(|p| {
                let ci = ends.partition_point(|&end| end <= p);
                let start = if ci == 0 { 0 } else { ends[ci - 1] };
                grid.slots(cells[ci])[p - start] as usize
            })
            .collect();
    }
    let mut cand: Vec<usize> = cells
        .iter()
        .flat_map(|c| grid.slots(c).iter().map(|s| *s as usize))
        .collect();
    if let Some(o) = exclude_origin {
        cand.retain(|&s| replay.ring.meta(s).origin != o);
    }
    if rules.dedup_tiles {
        cand.sort_unstable();
        cand.dedup();
    }
    if cand.is_empty() {
        return cand;
    }
    match (method, replay.prio.as_ref()) {
        (ShareMethod::PrioritizedFocused, Some(pr)) => {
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
            idx.into_iter().map(|i| cand[i]).collect()
        }
        _ => {
            let k = rules.kappa.min(cand.len());
            let mut picks = vec![0; k];
            rng.distinct_below(cand.len(), &mut picks);
            picks.into_iter().map(|p| cand[p]).collect()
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
    let dim = replay.ring.dim();
    let mut b = SharedBatch {
        from,
        to,
        round,
        dim,
        ..Default::default()
    };
    let n = slots.len();
    b.s.resize(n * dim, 0.0);
    b.s2.resize(n * dim, 0.0);
    // One allocation per column (pushing would grow each several times).
    b.a.reserve_exact(n);
    b.r.reserve_exact(n);
    b.terminal.reserve_exact(n);
    b.origin.reserve_exact(n);
    b.seq.reserve_exact(n);
    if with_priority {
        b.priority.reserve_exact(n);
    }
    for (k, &i) in slots.iter().enumerate() {
        replay.ring.states_into(
            i,
            &mut b.s[k * dim..(k + 1) * dim],
            &mut b.s2[k * dim..(k + 1) * dim],
        );
        let t = replay.ring.meta(i);
        b.a.push(t.a);
        b.r.push(t.r);
        b.terminal.push(t.terminal);
        b.origin.push(t.origin);
        b.seq.push(t.seq);
        if with_priority && let Some(pr) = replay.prio.as_ref() {
            b.priority.push(pr.get(i));
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretize::Discretizer;
    use crate::replay::{PerConfig, PriorityRule, Transition, WeightNorm};
    use std::collections::VecDeque;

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
        for k in 0..n {
            // Cell k % 10 gets the experiences; cell 9 only one of every 10.
            let x = [(k % 10) as f32 / 10.0 + 0.05];
            let slot = r.push(&Transition {
                s: &x,
                a: 0,
                r: 0.0,
                terminal: false,
                s2: &x,
                origin: (k % 2) as u8,
                seq: k as u32,
            });
            g.insert(slot as u32, &x, 0);
        }
        (r, g)
    }

    fn rules(kappa: usize, fasterrl: bool) -> DrawRules {
        DrawRules {
            kappa,
            fasterrl_draws: fasterrl,
            dedup_tiles: false,
            per_cell: false,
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
}
