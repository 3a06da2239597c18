//! Experience replay: a ring buffer of transitions, with uniform sampling without
//! replacement, or prioritized sampling on a sum tree.
//!
//! A slot's fields sit together (its state and next state in one row, its scalars in one
//! record), so a random read of a slot (a mini-batch draw, a teacher's shared experience)
//! touches two cache lines, not one per field: with 64 agents' buffers far beyond the
//! cache, the seven separate arrays of the first layout cost a miss each.
//!
//! Invariant: pushing a transition never allocates; the slot written is `pos`, and when
//! the buffer is full it evicts the oldest transition (FIFO), as the original deque did.

mod frames;
mod sum_tree;

pub use frames::FrameStore;
pub use sum_tree::{ExtremumTree, SumTree};

use crate::nn::padded;
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

/// One transition, borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// State before the action.
    pub s: &'a [f32],
    /// Action taken (maces supports at most 256 actions).
    pub a: u8,
    /// Reward received.
    pub r: f32,
    /// The next state is terminal for bootstrapping (no γ·Q(s′) term).
    pub terminal: bool,
    /// State after the action.
    pub s2: &'a [f32],
    /// Index of the agent that produced this experience.
    pub origin: u8,
    /// Sequence number of this experience among its origin's experiences.
    pub seq: u32,
}

/// How the states of a ring are stored.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[expect(
    clippy::large_enum_variant,
    reason = "one per buffer: a box would only add a pointer hop to every frame read"
)]
enum States {
    /// One f32 array, `[slot][s | s2]` (2·dim per slot).
    Dense { rows: Vec<f32> },
    /// Stacks of `k` frames by id into a deduplicated `u8` frame store.
    Frames {
        store: FrameStore,
        k: usize,
        s_ids: Vec<u32>,
        s2_ids: Vec<u32>,
    },
}

/// The scalar fields of a stored transition (12 bytes, kept together per slot).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Meta {
    /// Action.
    pub a: u8,
    /// Reward.
    pub r: f32,
    /// The next state is terminal for bootstrapping.
    pub terminal: bool,
    /// Origin agent.
    pub origin: u8,
    /// Sequence number at the origin.
    pub seq: u32,
}

/// FIFO ring of transitions: per slot one state row and one scalar record.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RingBuffer {
    dim: usize,
    capacity: usize,
    len: usize,
    pos: usize,
    states: States,
    meta: Vec<Meta>,
}

/// The record of a slot never written.
const BLANK: Meta = Meta {
    a: 0,
    r: 0.0,
    terminal: false,
    origin: 0,
    seq: 0,
};

impl RingBuffer {
    fn with_states(capacity: usize, dim: usize, states: States) -> Self {
        RingBuffer {
            dim,
            capacity,
            len: 0,
            pos: 0,
            states,
            meta: vec![BLANK; capacity],
        }
    }
    /// An empty buffer of `capacity` transitions with states of `dim` floats.
    pub fn new(capacity: usize, dim: usize) -> Self {
        Self::with_states(
            capacity,
            dim,
            States::Dense {
                rows: vec![0.0; capacity * 2 * dim],
            },
        )
    }
    /// An empty buffer whose states are stacks of `k` frames of `frame_len` values each,
    /// stored once per distinct frame as `u8`.
    pub fn with_frames(capacity: usize, frame_len: usize, k: usize) -> Self {
        let states = States::Frames {
            store: FrameStore::new(frame_len),
            k,
            s_ids: vec![0; capacity * k],
            s2_ids: vec![0; capacity * k],
        };
        Self::with_states(capacity, frame_len * k, states)
    }
    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Maximum number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// State width.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// The slot the next push writes.
    pub fn next_slot(&self) -> usize {
        self.pos
    }
    /// True when the next push evicts the transition in `next_slot()`.
    pub(crate) fn is_full(&self) -> bool {
        self.len == self.capacity
    }
    /// Appends `t`, evicting the oldest when full; returns the slot written.
    #[inline]
    pub fn push(&mut self, t: &Transition) -> usize {
        let p = self.pos;
        let d = self.dim;
        let evicting = self.len == self.capacity;
        match &mut self.states {
            States::Dense { rows } => {
                let row = &mut rows[2 * p * d..2 * (p + 1) * d];
                let (s, s2) = row.split_at_mut(d);
                copy_row(s, t.s);
                copy_row(s2, t.s2);
            }
            States::Frames {
                store,
                k,
                s_ids,
                s2_ids,
            } => {
                let k = *k;
                let f = store.frame_len();
                // Intern the new frames before releasing the old ones, so that frames the
                // two share keep their slot.
                for j in 0..k {
                    let a = store.intern(&t.s[j * f..(j + 1) * f]);
                    let b = store.intern(&t.s2[j * f..(j + 1) * f]);
                    if evicting {
                        store.release(s_ids[p * k + j]);
                        store.release(s2_ids[p * k + j]);
                    }
                    s_ids[p * k + j] = a;
                    s2_ids[p * k + j] = b;
                }
            }
        }
        self.meta[p] = Meta {
            a: t.a,
            r: t.r,
            terminal: t.terminal,
            origin: t.origin,
            seq: t.seq,
        };
        // A compare, not `%`: the division was 14 % of a push in a 64-agent profile.
        self.pos = if p + 1 == self.capacity { 0 } else { p + 1 };
        self.len = (self.len + 1).min(self.capacity);
        p
    }
    /// Asks the CPU to start loading slot `i`'s state row and record (a hint: no effect on
    /// results). Reading many random slots, call this for all of them first, so their
    /// cache misses overlap instead of queueing one after another.
    #[inline]
    pub fn prefetch(&self, i: usize) {
        if let States::Dense { rows } = &self.states {
            prefetch_read(&rows[2 * i * self.dim..]);
        }
        prefetch_read(&self.meta[i..]);
    }
    /// [`RingBuffer::prefetch`] of every slot in `slots`.
    #[inline]
    pub(crate) fn prefetch_all(&self, slots: &[usize]) {
        for &i in slots {
            self.prefetch(i);
        }
    }
    /// The scalar fields of slot `i`.
    pub fn meta(&self, i: usize) -> Meta {
        self.meta[i]
    }
    /// Writes the state and next state of slot `i` into `s` and `s2` (each `dim` long).
    pub(crate) fn states_into(&self, i: usize, s: &mut [f32], s2: &mut [f32]) {
        let d = self.dim;
        match &self.states {
            States::Dense { rows } => {
                let (r, r2) = rows[2 * i * d..2 * (i + 1) * d].split_at(d);
                copy_row(s, r);
                copy_row(s2, r2);
            }
            States::Frames {
                store,
                k,
                s_ids,
                s2_ids,
            } => {
                let f = store.frame_len();
                for j in 0..*k {
                    store.read(s_ids[i * k + j], &mut s[j * f..(j + 1) * f]);
                    store.read(s2_ids[i * k + j], &mut s2[j * f..(j + 1) * f]);
                }
            }
        }
    }
    /// Copies the slots `batch.idx` into the batch: states feature-major (`[dim][stride]`)
    /// when `feature_major`, else sample-major (`[sample][dim]`).
    pub fn gather(&self, batch: &mut Batch, feature_major: bool) {
        let n = batch.idx.len();
        let stride = padded(n);
        let d = self.dim;
        batch.n = n;
        batch.stride = stride;
        if feature_major {
            // Padding lanes must be zero: clear everything.
            batch.s.clear();
            batch.s2.clear();
        } else {
            // Sample-major rows 0..n are overwritten below; only the padding rows are zeroed
            // (clearing all of a 32 × 4 × 84 × 84 image batch cost 5 % of a CNN trial).
            batch.s.truncate(n * d);
            batch.s2.truncate(n * d);
        }
        batch.s.resize(d * stride, 0.0);
        batch.s2.resize(d * stride, 0.0);
        batch.a.clear();
        batch.r.clear();
        batch.terminal.clear();
        self.prefetch_all(&batch.idx);
        match (&self.states, feature_major) {
            (States::Dense { rows }, true) => {
                // Feature by feature, so each write run is contiguous (a slot's row stays
                // in cache after its first feature).
                for k in 0..d {
                    let row = &mut batch.s[k * stride..k * stride + n];
                    let row2 = &mut batch.s2[k * stride..k * stride + n];
                    for ((v, v2), &i) in row.iter_mut().zip(row2.iter_mut()).zip(&batch.idx) {
                        *v = rows[2 * i * d + k];
                        *v2 = rows[2 * i * d + d + k];
                    }
                }
            }
            (States::Frames { .. }, true) => {
                let mut tmp = (vec![0.0; d], vec![0.0; d]);
                for (b, &i) in batch.idx.iter().enumerate() {
                    self.states_into(i, &mut tmp.0, &mut tmp.1);
                    for k in 0..d {
                        batch.s[k * stride + b] = tmp.0[k];
                        batch.s2[k * stride + b] = tmp.1[k];
                    }
                }
            }
            (_, false) => {
                // Straight into the batch rows: no scratch (an image state is 113 KB).
                for (b, &i) in batch.idx.iter().enumerate() {
                    let (sb, s2b) = (
                        &mut batch.s[b * d..(b + 1) * d],
                        &mut batch.s2[b * d..(b + 1) * d],
                    );
                    self.states_into(i, sb, s2b);
                }
            }
        }
        for &i in &batch.idx {
            let m = &self.meta[i];
            batch.a.push(m.a as usize);
            batch.r.push(m.r);
            batch.terminal.push(f32::from(m.terminal));
        }
    }
    /// Bytes of heap memory held.
    pub fn memory_bytes(&self) -> usize {
        let states = match &self.states {
            States::Dense { rows } => rows.len() * 4,
            States::Frames {
                store,
                s_ids,
                s2_ids,
                ..
            } => store.memory_bytes() + (s_ids.len() + s2_ids.len()) * 4,
        };
        states + self.meta.len() * std::mem::size_of::<Meta>()
    }
}

/// Starts loading the cache line of `v[0]` (x86-64: a `prefetcht0` hint; elsewhere nothing).
#[inline(always)]
fn prefetch_read<T>(v: &[T]) {
    if let Some(first) = v.first() {
        prefetch_ref(first);
    }
}

/// Starts loading the cache line of `x` (x86-64: a `prefetcht0` hint; elsewhere nothing).
#[inline(always)]
pub(crate) fn prefetch_ref<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: SSE is part of the x86-64 baseline, and a prefetch is a hint that neither
        // faults nor changes memory; the address is that of a live value besides.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(x).cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// A sampled mini-batch, feature-major (`s[k * stride + b]`), padded to `stride` lanes.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Number of samples.
    pub n: usize,
    /// Padded lane count.
    pub stride: usize,
    /// Buffer slots sampled.
    pub idx: Vec<usize>,
    /// States, `[dim][stride]`.
    pub s: Vec<f32>,
    /// Actions.
    pub a: Vec<usize>,
    /// Rewards.
    pub r: Vec<f32>,
    /// 1.0 where the next state is terminal.
    pub terminal: Vec<f32>,
    /// Next states, `[dim][stride]`.
    pub s2: Vec<f32>,
    /// Importance-sampling weights (prioritized replay only; empty otherwise).
    pub w: Vec<f32>,
}

/// How a prioritized buffer turns TD errors into priorities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorityRule {
    /// Standard PER: |δ| + ε.
    AbsTd,
    /// fasterRL: w·δ² + 1e-5 (importance-weighted squared TD error).
    WeightedSquaredTd,
}

/// How importance weights are normalised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightNorm {
    /// Divide by the largest weight in the batch (fasterRL, Lapan).
    BatchMax,
    /// Divide by the largest possible weight, (N·min P)^−β (OpenAI baselines).
    GlobalMin,
}

/// Settings of prioritized experience replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerConfig {
    /// Priority exponent α.
    pub alpha: f64,
    /// Initial importance exponent β₀.
    pub beta_start: f64,
    /// Env steps over which β grows by 1 − β₀.
    pub beta_frames: u64,
    /// ε added to |δ| under `AbsTd`.
    pub eps: f64,
    /// Priority rule.
    pub priority: PriorityRule,
    /// Cap β at 1 (standard); fasterRL lets it grow without bound.
    pub beta_cap: bool,
    /// Weight normalisation.
    pub weight_norm: WeightNorm,
}

impl PerConfig {
    /// Standard PER with the thesis's α 0.6, β₀ 0.4 over 10 000 frames: |δ| + 1e-6, β capped
    /// at 1, weights normalised by (N·min P)^−β.
    pub fn standard() -> Self {
        PerConfig {
            alpha: 0.6,
            beta_start: 0.4,
            beta_frames: 10_000,
            eps: 1e-6,
            priority: PriorityRule::AbsTd,
            beta_cap: true,
            weight_norm: WeightNorm::GlobalMin,
        }
    }

    /// β after `frames` env steps.
    pub(crate) fn beta_at(&self, frames: u64) -> f64 {
        let b = self.beta_start + frames as f64 * (1.0 - self.beta_start) / self.beta_frames as f64;
        if self.beta_cap { b.min(1.0) } else { b }
    }
}

/// Priorities of the slots of a ring buffer.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Priorities {
    cfg: PerConfig,
    /// p_i^α for sampling.
    sum: SumTree,
    min: ExtremumTree,
    /// Raw priorities p_i at the leaves, their maximum at the root.
    max: ExtremumTree,
}

impl Priorities {
    /// Zero priorities for `capacity` slots.
    pub fn new(capacity: usize, cfg: PerConfig) -> Self {
        Priorities {
            cfg,
            sum: SumTree::new(capacity),
            min: ExtremumTree::new(capacity, false),
            max: ExtremumTree::new(capacity, true),
        }
    }
    /// The config.
    pub fn config(&self) -> &PerConfig {
        &self.cfg
    }
    /// Raw priority of slot `i`.
    pub fn get(&self, i: usize) -> f32 {
        self.max.get(i)
    }
    /// Sets the raw priority of slot `i`.
    pub fn set(&mut self, i: usize, p: f32) {
        let pa = (p as f64).powf(self.cfg.alpha);
        self.sum.set(i, pa);
        self.min.set(i, pa as f32);
        self.max.set(i, p);
    }
    /// Priority for a new transition: the largest stored priority, or 1 when empty.
    pub(crate) fn insert_priority(&self) -> f32 {
        let m = self.max.root();
        if m > 0.0 { m } else { 1.0 }
    }
    /// Probability mass p_i^α of slot `i` over the total.
    pub fn probability(&self, i: usize) -> f64 {
        self.sum.get(i) / self.sum.total()
    }
    /// Draws `n` slots with replacement, P(i) ∝ p_i^α, among the first `len` slots.
    pub fn sample(&self, rng: &mut Rng, len: usize, n: usize, out: &mut Vec<usize>) {
        let total = self.sum.total();
        let mut masses: Vec<f64> = (0..n).map(|_| rng.uniform() * total).collect();
        self.sum.find_all(&mut masses, len, out);
    }
    /// Draws up to `n` distinct slots, P ∝ p^α among those not yet drawn.
    pub(crate) fn sample_distinct(
        &mut self,
        rng: &mut Rng,
        len: usize,
        n: usize,
        out: &mut Vec<usize>,
    ) {
        self.sum.draw_distinct(rng, len, n, out);
    }
    /// p_i^α of slot `i` (its sampling weight).
    pub fn weight(&self, i: usize) -> f64 {
        self.sum.get(i)
    }
    /// Normalised importance weights (n·P(i))^−β for the slots in `idx`.
    pub fn weights(&self, idx: &[usize], len: usize, beta: f64, out: &mut Vec<f32>) {
        out.clear();
        let total = self.sum.total();
        let n = len as f64;
        for &i in idx {
            out.push((n * self.sum.get(i) / total).powf(-beta) as f32);
        }
        let norm = match self.cfg.weight_norm {
            WeightNorm::BatchMax => out.iter().copied().fold(0.0f32, f32::max),
            WeightNorm::GlobalMin => (n * self.min.root() as f64 / total).powf(-beta) as f32,
        };
        if norm > 0.0 && norm.is_finite() {
            for w in out.iter_mut() {
                *w /= norm;
            }
        }
    }
    /// Writes new priorities from TD errors `td` (and weights `w`) for the slots `idx`, in order.
    pub fn update(&mut self, idx: &[usize], td: &[f32], w: &[f32]) {
        for (k, &i) in idx.iter().enumerate() {
            let p = match self.cfg.priority {
                PriorityRule::AbsTd => td[k].abs() + self.cfg.eps as f32,
                PriorityRule::WeightedSquaredTd => w[k] * td[k] * td[k] + 1e-5,
            };
            self.set(i, p);
        }
    }
    /// Bytes of heap memory held.
    pub fn memory_bytes(&self) -> usize {
        self.sum.memory_bytes() + self.min.memory_bytes() + self.max.memory_bytes()
    }
}

/// A replay buffer: the ring, with priorities when prioritized replay is on.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Replay {
    /// The transitions.
    pub ring: RingBuffer,
    /// Priorities, for prioritized replay.
    pub prio: Option<Priorities>,
}

impl Replay {
    /// A uniform buffer, or a prioritized one when `per` is given.
    pub fn new(capacity: usize, dim: usize, per: Option<PerConfig>) -> Self {
        Replay {
            ring: RingBuffer::new(capacity, dim),
            prio: per.map(|c| Priorities::new(capacity, c)),
        }
    }
    /// A buffer of stacked `u8` frames (see [`RingBuffer::with_frames`]).
    pub fn with_frames(
        capacity: usize,
        frame_len: usize,
        k: usize,
        per: Option<PerConfig>,
    ) -> Self {
        Replay {
            ring: RingBuffer::with_frames(capacity, frame_len, k),
            prio: per.map(|c| Priorities::new(capacity, c)),
        }
    }
    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.ring.len()
    }
    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.ring.is_empty()
    }
    /// Stores `t` (at the current maximum priority when prioritized); returns its slot.
    #[inline]
    pub fn push(&mut self, t: &Transition) -> usize {
        self.push_with_priority(t, None)
    }
    /// Stores `t` at priority `p` (the current maximum when `None`); returns its slot.
    #[inline]
    pub(crate) fn push_with_priority(&mut self, t: &Transition, priority: Option<f32>) -> usize {
        let p = self
            .prio
            .as_ref()
            .map(|pr| priority.unwrap_or_else(|| pr.insert_priority()));
        let slot = self.ring.push(t);
        if let (Some(pr), Some(p)) = (self.prio.as_mut(), p) {
            pr.set(slot, p);
        }
        slot
    }
    /// Samples `n` transitions into `batch`: distinct uniform slots, or prioritized draws
    /// with replacement plus importance weights for exponent `beta`.
    pub fn sample(
        &self,
        rng: &mut Rng,
        n: usize,
        beta: f64,
        batch: &mut Batch,
        feature_major: bool,
    ) {
        let len = self.ring.len();
        match &self.prio {
            None => {
                batch.idx.clear();
                batch.idx.resize(n, 0);
                rng.distinct_below(len, &mut batch.idx);
                batch.w.clear();
            }
            Some(pr) => {
                pr.sample(rng, len, n, &mut batch.idx);
                pr.weights(&batch.idx, len, beta, &mut batch.w);
            }
        }
        self.ring.gather(batch, feature_major);
    }
    /// Bytes of heap memory held.
    pub fn memory_bytes(&self) -> usize {
        self.ring.memory_bytes() + self.prio.as_ref().map_or(0, |p| p.memory_bytes())
    }
    /// Bytes a full buffer of `capacity` transitions with observations of `shape` will
    /// hold (`[k, h, w]`: deduplicated frames), without allocating it: what
    /// [`Replay::memory_bytes`] reports once it is full, or a little more.
    pub(crate) fn estimate_bytes(capacity: usize, shape: &[usize], prioritized: bool) -> usize {
        let per_slot = std::mem::size_of::<Meta>(); // reward, sequence, action, terminal, origin
        let states = match *shape {
            [k, h, w] => 2 * capacity * k * 4 + (capacity + 2 * k) * (h * w + 60),
            _ => 2 * capacity * shape.iter().product::<usize>() * 4,
        };
        let leaves = capacity.max(1).next_power_of_two();
        let prio = if prioritized {
            2 * leaves * (8 + 4 + 4)
        } else {
            0
        };
        capacity * per_slot + states + prio
    }
}

/// Copies one state row. Rows of the classic-control widths are copied as fixed-size
/// arrays (register moves): `copy_from_slice` calls `memcpy`, which for 16 bytes cost more
/// than the copy (8 % of a 64-agent Focused ES trial in `perf`, two calls per shared
/// experience).
#[inline]
fn copy_row(dst: &mut [f32], src: &[f32]) {
    #[inline(always)]
    fn fixed<const N: usize>(dst: &mut [f32], src: &[f32]) -> bool {
        match (<&mut [f32; N]>::try_from(dst), <&[f32; N]>::try_from(src)) {
            (Ok(d), Ok(s)) => {
                *d = *s;
                true
            }
            _ => false,
        }
    }
    let done = match src.len() {
        1 => fixed::<1>(dst, src),
        2 => fixed::<2>(dst, src),
        3 => fixed::<3>(dst, src),
        4 => fixed::<4>(dst, src),
        6 => fixed::<6>(dst, src),
        8 => fixed::<8>(dst, src),
        _ => false,
    };
    if !done {
        dst.copy_from_slice(src);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(x: f32) -> ([f32; 2], [f32; 2]) {
        ([x, -x], [x + 1.0, x])
    }

    #[test]
    fn ring_evicts_oldest() {
        let mut r = RingBuffer::new(3, 2);
        for k in 0..5 {
            let (s, s2) = t(k as f32);
            r.push(&Transition {
                s: &s,
                a: k as u8,
                r: k as f32,
                terminal: k % 2 == 0,
                s2: &s2,
                origin: 0,
                seq: 0,
            });
        }
        assert_eq!(r.len(), 3);
        let rewards: Vec<f32> = (0..3).map(|i| r.meta(i).r).collect();
        assert_eq!(rewards, vec![3.0, 4.0, 2.0]);
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        r.states_into(1, &mut a, &mut b);
        assert_eq!(a, [4.0, -4.0]);
        assert!(r.meta(1).terminal);
    }

    #[test]
    fn gather_is_feature_major_and_padded() {
        let mut r = RingBuffer::new(10, 2);
        for k in 0..10 {
            let (s, s2) = t(k as f32);
            r.push(&Transition {
                s: &s,
                a: (k % 2) as u8,
                r: 1.0,
                terminal: false,
                s2: &s2,
                origin: 0,
                seq: 0,
            });
        }
        let mut b = Batch {
            idx: vec![7, 2, 9],
            ..Default::default()
        };
        r.gather(&mut b, true);
        assert_eq!(b.stride, 8);
        assert_eq!(b.s[0..3], [7.0, 2.0, 9.0]);
        assert_eq!(b.s[8..11], [-7.0, -2.0, -9.0]);
        assert_eq!(b.s2[0..3], [8.0, 3.0, 10.0]);
        assert_eq!(b.a, vec![1, 0, 1]);
    }

    #[test]
    fn cartpole_buffer_fits_in_two_megabytes() {
        let per = PerConfig::standard();
        let uniform = Replay::new(20_000, 4, None);
        let prioritized = Replay::new(20_000, 4, Some(per));
        assert!(
            uniform.memory_bytes() <= 2_000_000,
            "{}",
            uniform.memory_bytes()
        );
        assert!(
            prioritized.memory_bytes() <= 2_000_000,
            "{}",
            prioritized.memory_bytes()
        );
    }

    #[test]
    fn frame_buffer_dedups_stacks_and_fits_ten_thousand_image_transitions() {
        use crate::env::{Env, FindTheGoal, FindTheGoalConfig, FrameStack};
        let mut env = FrameStack::new(FindTheGoal::new(1, FindTheGoalConfig::default()), 4);
        let frame = 84 * 84;
        let mut r = RingBuffer::with_frames(10_000, frame, 4);
        let mut rng = Rng::new(8);
        let mut s = env.reset(Some(1)).to_vec();
        let mut kept: Vec<(Vec<f32>, Vec<f32>)> = Vec::new();
        for k in 0..12_000u32 {
            let a = rng.below(4) as usize;
            let st = env.step(crate::env::Action::Discrete(a));
            let (s2, done) = (st.obs.to_vec(), st.done());
            r.push(&Transition {
                s: &s,
                a: a as u8,
                r: 0.0,
                terminal: done,
                s2: &s2,
                origin: 0,
                seq: k,
            });
            if k >= 11_990 {
                kept.push((s.clone(), s2.clone()));
            }
            s = if done { env.reset(None).to_vec() } else { s2 };
        }
        eprintln!("10 000 image transitions: {} bytes", r.memory_bytes());
        assert!(r.memory_bytes() <= 80_000_000, "{} bytes", r.memory_bytes());
        // The last ten transitions come back exactly (frames are multiples of 1/255).
        let (mut a, mut b) = (vec![0.0; 4 * frame], vec![0.0; 4 * frame]);
        for (j, (s, s2)) in kept.iter().enumerate() {
            r.states_into((11_990 + j) % 10_000, &mut a, &mut b);
            assert!(&a == s && &b == s2, "transition {j} changed in storage");
        }
    }

    #[test]
    fn beta_schedule_caps_only_when_asked() {
        let mut c = PerConfig {
            alpha: 0.6,
            beta_start: 0.4,
            beta_frames: 10_000,
            eps: 1e-6,
            priority: PriorityRule::WeightedSquaredTd,
            beta_cap: false,
            weight_norm: WeightNorm::BatchMax,
        };
        assert!((c.beta_at(30_000) - 2.2).abs() < 1e-12);
        c.beta_cap = true;
        assert_eq!(c.beta_at(30_000), 1.0);
        assert!((c.beta_at(5_000) - 0.7).abs() < 1e-12);
    }

    #[test]
    fn prioritized_insert_and_update() {
        let cfg = PerConfig {
            alpha: 1.0,
            beta_start: 1.0,
            beta_frames: 1,
            eps: 0.0,
            priority: PriorityRule::AbsTd,
            beta_cap: true,
            weight_norm: WeightNorm::BatchMax,
        };
        let mut r = Replay::new(4, 2, Some(cfg));
        let (s, s2) = t(0.0);
        for _ in 0..4 {
            r.push(&Transition {
                s: &s,
                a: 0,
                r: 0.0,
                terminal: false,
                s2: &s2,
                origin: 0,
                seq: 0,
            });
        }
        let pr = r.prio.as_mut().unwrap();
        assert_eq!(pr.get(3), 1.0);
        pr.update(&[0, 1, 0], &[2.0, -3.0, 0.5], &[1.0, 1.0, 1.0]);
        assert_eq!((pr.get(0), pr.get(1)), (0.5, 3.0), "last write wins");
        assert_eq!(pr.insert_priority(), 3.0);
        let mut w = Vec::new();
        pr.weights(&[1, 2], 4, 1.0, &mut w);
        // P = [0.5, 3, 1, 1] / 5.5; weights (4P)^-1, normalised by the batch max.
        let w1 = 1.0 / (4.0 * 3.0 / 5.5);
        let w2 = 1.0 / (4.0 * 1.0 / 5.5);
        assert!((w[0] - (w1 / w2) as f32).abs() < 1e-6 && (w[1] - 1.0).abs() < 1e-6);
    }
}
