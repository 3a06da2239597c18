//! Where a layer's activations land in the next layer's input: the runs of a map the next
//! layer reads, as spans of up to 16 values or as single elements, and cache-line aligned
//! buffers.

use super::Conv;

/// A run of elements of one activation channel that the next layer reads: `len` elements
/// from `src` in steps of `step` in the map, to `to..to + len` in the next layer's input.
#[derive(Debug, Clone, Copy)]
pub(super) struct Run {
    pub(super) ch: usize,
    pub(super) src: usize,
    pub(super) step: usize,
    pub(super) to: usize,
    pub(super) len: usize,
}

/// [`Pairs::scatter`] of the input for an input whose sides are multiples of the stride `S`: each
/// row of `S·wb` values is split into its `S` phases, `plane` apart in the space-to-depth
/// input (the same values at the same places; measured on `maces bench --only cnn-small`).
pub(super) fn deinterleave_rows<T: Copy, const S: usize>(
    xs: &[T],
    x0: &mut [T],
    (chans, h): (usize, usize),
    wb: usize,
    plane: usize,
) {
    let w = wb * S;
    for (r, row) in xs.chunks_exact(w).take(chans * h).enumerate() {
        let (ch, y) = (r / h, r % h);
        let base = (ch * S + y % S) * S * plane + (y / S) * wb;
        let dst = &mut x0[base..base + (S - 1) * plane + wb];
        for (i, chunk) in row.chunks_exact(S).enumerate() {
            for (dx, v) in chunk.iter().enumerate() {
                dst[dx * plane + i] = *v;
            }
        }
    }
}

/// The runs of a `(chans, h, w)` activation map that the next layer reads, as they land in
/// its per-sample input (the space-to-depth input of a conv, or the C-major flatten): listed
/// once per net, so a pass spends no divisions on them.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct Runs {
    /// The next layer's stride (1 for the flatten): the step between a run's elements.
    pub(super) s: usize,
    /// Per run: channel, row, first column, place in the next input, length.
    pub(super) at: Vec<[u32; 5]>,
}

impl Runs {
    pub(super) fn new(next: Option<&Conv>, (chans, h, w): (usize, usize, usize)) -> Runs {
        let mut at = Vec::new();
        let mut push = |v: [usize; 5]| at.push(v.map(|x| x as u32));
        match next {
            None => {
                for ch in 0..chans {
                    for y in 0..h {
                        push([ch, y, 0, (ch * h + y) * w, w]);
                    }
                }
                Runs { s: 1, at }
            }
            Some(c) => {
                let (s, plane) = (c.s, c.plane());
                let (hmax, wmax) = (h.min(c.hb * s), w.min(c.wb * s));
                for ch in 0..chans {
                    for y in 0..hmax {
                        let (by, dy) = (y / s, y % s);
                        for dx in 0..s.min(wmax) {
                            let to = ((ch * s + dy) * s + dx) * plane + by * c.wb;
                            push([ch, y, dx, to, (wmax - dx).div_ceil(s)]);
                        }
                    }
                }
                Runs { s, at }
            }
        }
    }

    /// The runs as read from a map with pitch `pitch`, cut into spans of at most 16.
    pub(super) fn spans(&self, pitch: (usize, usize, usize)) -> Spans {
        let mut at = Vec::new();
        self.each(pitch, |r| {
            for i in (0..r.len).step_by(16) {
                let len = (r.len - i).min(16);
                at.push([r.ch, r.src + i * r.step, r.to + i, len].map(|x| x as u32));
            }
        });
        // Every run steps `s` columns of the map: see `each`.
        Spans {
            step: self.s * pitch.2,
            at,
        }
    }

    /// Every element of the runs as read from a map with pitch `pitch`, by channel.
    pub(super) fn pairs(&self, pitch: (usize, usize, usize), chans: usize) -> Pairs {
        let mut starts = vec![0u32; chans + 1];
        let mut at = Vec::new();
        self.each(pitch, |r| {
            at.extend((0..r.len).map(|i| [(r.to + i) as u32, (r.src + i * r.step) as u32]));
            starts[r.ch + 1] = at.len() as u32;
        });
        for c in 1..=chans {
            starts[c] = starts[c].max(starts[c - 1]);
        }
        Pairs { starts, at }
    }

    /// Each run, read from a map with channel, row and column pitch `pitch`.
    pub(super) fn each(&self, (cp, rp, xp): (usize, usize, usize), mut f: impl FnMut(Run)) {
        for &[ch, y, dx, to, len] in &self.at {
            let ch = ch as usize;
            f(Run {
                ch,
                src: ch * cp + y as usize * rp + dx as usize * xp,
                step: self.s * xp,
                to: to as usize,
                len: len as usize,
            });
        }
    }
}

/// The runs of [`Runs`] for one pitch of the map in spans of at most 16 elements, each
/// `[channel, first source, first destination, length]`, read `step` apart.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct Spans {
    pub(super) step: usize,
    pub(super) at: Vec<[u32; 4]>,
}

/// The runs of [`Runs`] as single elements for one pitch of the map: a loop over them has no
/// per-run set-up, which for runs of 7–10 elements cost more than the copying (`perf`: the
/// scatter and gathers took 12 % of a Nature update as runs).
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct Pairs {
    /// Where each channel's pairs start in `at` (one more entry: the end).
    pub(super) starts: Vec<u32>,
    /// Per element: its place in the next layer's input, its place in the map.
    pub(super) at: Vec<[u32; 2]>,
}

impl Pairs {
    /// `next[to] = f(channel, map[src])` for every element.
    pub(super) fn scatter<T: Copy>(&self, map: &[T], next: &mut [T], f: impl Fn(usize, T) -> T) {
        for (ch, w) in self.starts.windows(2).enumerate() {
            for &[to, src] in &self.at[w[0] as usize..w[1] as usize] {
                next[to as usize] = f(ch, map[src as usize]);
            }
        }
    }
    /// The adjoint without `f`: `map[src] = next[to]` for every element.
    pub(super) fn gather_back<T: Copy>(&self, next: &[T], map: &mut [T]) {
        for &[to, src] in &self.at {
            map[src as usize] = next[to as usize];
        }
    }
}

/// Bytes of a cache line.
pub(super) const LINE: usize = 64;

/// The first index of `v` on a cache line (0 when `v` is empty).
pub(super) fn line_start<T>(v: &[T]) -> usize {
    if v.is_empty() {
        return 0;
    }
    let a = v.as_ptr() as usize;
    (LINE - a % LINE) % LINE / std::mem::size_of::<T>()
}

/// Refills `v` with zeros, `len` of them from a cache line on (one line's worth more than
/// `len` in all); returns where they start.
pub(super) fn zeroed_on_line<T: Clone + Default>(v: &mut Vec<T>, len: usize) -> usize {
    v.clear();
    v.resize(len + LINE / std::mem::size_of::<T>(), T::default());
    line_start(v)
}

/// The part of `v` from its first cache line on (where [`zeroed_on_line`] put its values).
pub(super) fn on_line<T>(v: &[T]) -> &[T] {
    &v[line_start(v)..]
}
