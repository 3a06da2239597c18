//! Frame storage for image observations: each distinct frame is stored once as `u8`, with
//! a reference count, and stacks are rebuilt from frame ids.
//!
//! Invariant: a frame's bytes never change while its count is positive; identical frames
//! (by content) share one slot, so consecutive stacked observations, which share all but
//! one frame, cost about one frame per transition. Frames must be multiples of 1/255 (as
//! `FindTheGoal` renders them) for storage to be lossless; others are rounded.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};

/// Id of the all-zero frame (stacks are zero-filled at reset); never stored.
const ZERO: u32 = u32::MAX;

/// Reference-counted, content-deduplicated `u8` frames.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FrameStore {
    frame_len: usize,
    slab: Vec<u8>,
    refs: Vec<u32>,
    hashes: Vec<u64>,
    free: Vec<u32>,
    index: HashMap<u64, Vec<u32>>,
    scratch: Vec<u8>,
}

fn content_hash(bytes: &[u8]) -> u64 {
    // SipHash with fixed keys: deterministic across runs and machines.
    let mut h = std::hash::DefaultHasher::new();
    bytes.hash(&mut h);
    h.finish()
}

impl FrameStore {
    /// An empty store of frames of `frame_len` values.
    pub fn new(frame_len: usize) -> Self {
        FrameStore {
            frame_len,
            slab: Vec::new(),
            refs: Vec::new(),
            hashes: Vec::new(),
            free: Vec::new(),
            index: HashMap::new(),
            scratch: vec![0; frame_len],
        }
    }
    /// Values per frame.
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }
    /// Frames currently stored (distinct, referenced).
    pub fn live_frames(&self) -> usize {
        self.refs.iter().filter(|r| **r > 0).count()
    }

    /// Stores `frame` (or finds an identical stored one) and returns its id.
    pub(crate) fn intern(&mut self, frame: &[f32]) -> u32 {
        if frame.iter().all(|v| *v == 0.0) {
            return ZERO;
        }
        for (b, v) in self.scratch.iter_mut().zip(frame) {
            *b = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        }
        let h = content_hash(&self.scratch);
        let n = self.frame_len;
        if let Some(ids) = self.index.get(&h) {
            for &id in ids {
                let at = id as usize * n;
                if self.slab[at..at + n] == self.scratch[..] {
                    self.refs[id as usize] += 1;
                    return id;
                }
            }
        }
        let id = match self.free.pop() {
            Some(id) => id,
            None => {
                self.slab.resize(self.slab.len() + n, 0);
                self.refs.push(0);
                self.hashes.push(0);
                (self.refs.len() - 1) as u32
            }
        };
        let at = id as usize * n;
        self.slab[at..at + n].copy_from_slice(&self.scratch);
        self.refs[id as usize] = 1;
        self.hashes[id as usize] = h;
        self.index.entry(h).or_default().push(id);
        id
    }

    /// Drops one reference to frame `id`.
    pub fn release(&mut self, id: u32) {
        if id == ZERO {
            return;
        }
        let i = id as usize;
        self.refs[i] -= 1;
        if self.refs[i] == 0 {
            let h = self.hashes[i];
            if let Some(ids) = self.index.get_mut(&h) {
                ids.retain(|x| *x != id);
                if ids.is_empty() {
                    self.index.remove(&h);
                }
            }
            self.free.push(id);
        }
    }

    /// Writes frame `id` as luminance in [0, 1] into `out`.
    pub fn read(&self, id: u32, out: &mut [f32]) {
        if id == ZERO {
            out.fill(0.0);
            return;
        }
        let at = id as usize * self.frame_len;
        for (o, b) in out.iter_mut().zip(&self.slab[at..at + self.frame_len]) {
            *o = f32::from(*b) / 255.0;
        }
    }

    /// Bytes of heap memory held (frames, counts and index).
    pub fn memory_bytes(&self) -> usize {
        self.slab.capacity()
            + (self.refs.capacity() + self.free.capacity()) * 4
            + self.hashes.capacity() * 8
            + self.index.len() * 48
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_frames_share_a_slot_and_are_freed() {
        let mut st = FrameStore::new(4);
        let f = [0.2f32, 0.4, 1.0, 0.0];
        let a = st.intern(&f);
        let b = st.intern(&f);
        assert_eq!(a, b);
        assert_eq!(st.live_frames(), 1);
        let c = st.intern(&[0.0; 4]);
        assert_eq!(c, ZERO);
        let mut out = [9.0f32; 4];
        st.read(a, &mut out);
        assert_eq!(out, [51.0 / 255.0, 102.0 / 255.0, 1.0, 0.0]);
        st.release(a);
        assert_eq!(st.live_frames(), 1);
        st.release(b);
        assert_eq!(st.live_frames(), 0);
        let d = st.intern(&[0.6, 0.6, 0.6, 0.6]);
        assert_eq!(d, a, "the freed slot is reused");
    }
}
