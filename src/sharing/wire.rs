//! The binary wire format of requests and shared batches for boards that cross processes:
//! little-endian, versioned, with a CRC-32 trailer. Image states travel as deduplicated u8
//! frames plus frame ids instead of dense f32 (a κ = 128 batch of 4×84×84 stacks: ~29 MB
//! dense, a few hundred KB as frames).
//!
//! Invariant: decoding validates every size, id and the checksum before it allocates or
//! indexes, so a corrupt or hostile message is an error, never a panic; and
//! `decode(encode(x)) == x` bit for bit (frames are used only when every value survives
//! the u8 round trip exactly).
//!
//! `decode_batch` (about 90 lines) stays whole: it reads the batch's fields in their wire
//! order, each length checked before it is read, and is easier to audit against
//! `encode_batch` as one piece.

use super::board::{Request, SharedBatch};
use std::collections::HashMap;

/// Version of the format; a message of another version is refused.
pub(crate) const WIRE_VERSION: u8 = 1;
const MAGIC: &[u8; 4] = b"MACE";
const KIND_REQUEST: u8 = 1;
const KIND_BATCH: u8 = 2;
/// Largest state width accepted (16 M values).
pub(crate) const MAX_DIM: usize = 1 << 24;
/// Largest number of experiences or explored cells in one message.
pub(crate) const MAX_ITEMS: usize = 1 << 24;
const FLAG_PRIORITY: u8 = 1;
const FLAG_FRAMES: u8 = 2;

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Shorter than its header, or than what its header announces.
    #[error("message truncated: {0}")]
    Truncated(&'static str),
    /// The CRC-32 trailer does not match the bytes.
    #[error("checksum mismatch (corrupt message)")]
    Checksum,
    /// Not a maces message, or another kind than expected.
    #[error("not a maces {expected} message")]
    Kind {
        /// What was expected.
        expected: &'static str,
    },
    /// Another format version.
    #[error("wire version {got}, this maces speaks {WIRE_VERSION}")]
    Version {
        /// The message's version.
        got: u8,
    },
    /// A field out of range (a size, an id, a flag).
    #[error("invalid message: {0}")]
    Invalid(String),
}

struct Writer(Vec<u8>);

impl Writer {
    fn new(kind: u8, capacity: usize) -> Self {
        let mut v = Vec::with_capacity(capacity + 16);
        v.extend_from_slice(MAGIC);
        v.push(WIRE_VERSION);
        v.push(kind);
        Writer(v)
    }
    fn u8(&mut self, x: u8) {
        self.0.push(x);
    }
    fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn varint(&mut self, mut x: u64) {
        while x >= 0x80 {
            self.0.push((x as u8) | 0x80);
            x >>= 7;
        }
        self.0.push(x as u8);
    }
    fn f32s(&mut self, xs: &[f32]) {
        for x in xs {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn finish(mut self) -> Vec<u8> {
        let crc = crc32fast::hash(&self.0);
        self.0.extend_from_slice(&crc.to_le_bytes());
        self.0
    }
}

struct Reader<'a> {
    b: &'a [u8],
}

impl<'a> Reader<'a> {
    /// Checks magic, version, kind and checksum; reads the body after them.
    fn open(bytes: &'a [u8], kind: u8, expected: &'static str) -> Result<Self, WireError> {
        if bytes.len() < 10 {
            return Err(WireError::Truncated("shorter than a header"));
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        if &body[..4] != MAGIC {
            return Err(WireError::Kind { expected });
        }
        if crc32fast::hash(body) != crc {
            return Err(WireError::Checksum);
        }
        if body[4] != WIRE_VERSION {
            return Err(WireError::Version { got: body[4] });
        }
        if body[5] != kind {
            return Err(WireError::Kind { expected });
        }
        Ok(Reader { b: &body[6..] })
    }
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], WireError> {
        if self.b.len() < n {
            return Err(WireError::Truncated(what));
        }
        let (h, t) = self.b.split_at(n);
        self.b = t;
        Ok(h)
    }
    fn u8(&mut self, what: &'static str) -> Result<u8, WireError> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, WireError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, what: &'static str) -> Result<u64, WireError> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    fn bool(&mut self, what: &'static str) -> Result<bool, WireError> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            x => Err(WireError::Invalid(format!("{what}: {x} is not a flag"))),
        }
    }
    fn varint(&mut self, what: &'static str) -> Result<u64, WireError> {
        let mut x = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.u8(what)?;
            x |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(x);
            }
        }
        Err(WireError::Invalid(format!(
            "{what}: varint longer than 64 bits"
        )))
    }
    /// A count that needs at least `min_bytes` bytes per item still to come.
    fn count(&mut self, min_bytes: usize, what: &'static str) -> Result<usize, WireError> {
        let n = self.u32(what)? as usize;
        if n > MAX_ITEMS || n.saturating_mul(min_bytes) > self.b.len() {
            return Err(WireError::Invalid(format!(
                "{what}: {n} items do not fit the message"
            )));
        }
        Ok(n)
    }
    fn f32s(&mut self, n: usize, what: &'static str) -> Result<Vec<f32>, WireError> {
        let b = self.take(n.checked_mul(4).ok_or(WireError::Truncated(what))?, what)?;
        Ok(b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
    fn end(&self) -> Result<(), WireError> {
        if self.b.is_empty() {
            Ok(())
        } else {
            Err(WireError::Invalid(format!(
                "{} bytes after the end",
                self.b.len()
            )))
        }
    }
}

/// Encodes a request; explored cells (sorted) as delta varints.
pub(crate) fn encode_request(r: &Request) -> Vec<u8> {
    let cells = r.explored.as_deref().unwrap_or(&[]);
    let mut w = Writer::new(KIND_REQUEST, 16 + 3 * cells.len());
    w.u8(r.agent);
    w.u64(r.round);
    w.u8(u8::from(r.open));
    w.u8(u8::from(r.last));
    w.u8(u8::from(r.explored.is_some()));
    w.u32(cells.len() as u32);
    let mut prev = 0u64;
    for &c in cells {
        w.varint(c.wrapping_sub(prev));
        prev = c;
    }
    w.u32(r.steps);
    w.finish()
}

/// Decodes and validates a request (cells strictly increasing).
pub(crate) fn decode_request(bytes: &[u8]) -> Result<Request, WireError> {
    let mut rd = Reader::open(bytes, KIND_REQUEST, "request")?;
    let agent = rd.u8("agent")?;
    let round = rd.u64("round")?;
    let open = rd.bool("open")?;
    let last = rd.bool("last")?;
    let focused = rd.bool("explored flag")?;
    let n = rd.count(1, "explored cells")?;
    if !focused && n > 0 {
        return Err(WireError::Invalid("cells in a naive request".into()));
    }
    let mut cells = Vec::with_capacity(n);
    let mut prev = 0u64;
    for k in 0..n {
        let d = rd.varint("explored cell")?;
        let c = prev
            .checked_add(d)
            .filter(|&c| k == 0 || c > prev)
            .ok_or_else(|| WireError::Invalid("explored cells not increasing".into()))?;
        cells.push(c);
        prev = c;
    }
    let steps = rd.u32("steps")?;
    rd.end()?;
    Ok(Request {
        agent,
        round,
        open,
        last,
        explored: focused.then_some(cells),
        steps,
    })
}

/// Whether every value is a multiple of 1/255 in [0, 1] that `q / 255` gives back exactly.
fn quantizes(xs: &[f32]) -> bool {
    xs.iter().all(|&v| {
        let q = (v * 255.0).round();
        (0.0..=255.0).contains(&q) && (q / 255.0).to_bits() == v.to_bits()
    })
}

/// Encodes a batch. With `frame` = Some(len) (image states whose width is a multiple of
/// `len`), states whose values are all u8/255 travel as deduplicated u8 frames.
pub(crate) fn encode_batch(b: &SharedBatch, frame: Option<usize>) -> Vec<u8> {
    let n = b.len();
    let frame = frame.filter(|&f| f > 0 && b.dim.is_multiple_of(f) && n > 0);
    let frames = frame.filter(|_| quantizes(&b.s) && quantizes(&b.s2));
    let has_priority = !b.priority.is_empty();
    let mut w = Writer::new(KIND_BATCH, b.payload_bytes() as usize + 32);
    w.u8(b.from);
    w.u8(b.to);
    w.u64(b.round);
    w.u32(b.dim as u32);
    w.u32(n as u32);
    w.u8(if has_priority { FLAG_PRIORITY } else { 0 }
        | if frames.is_some() { FLAG_FRAMES } else { 0 });
    match frames {
        Some(f) => {
            let pixels: Vec<u8> =
                b.s.iter()
                    .chain(&b.s2)
                    .map(|&v| (v * 255.0).round() as u8)
                    .collect();
            let mut index: HashMap<&[u8], u32> = HashMap::new();
            let mut order: Vec<&[u8]> = Vec::new();
            let mut ids = Vec::with_capacity(pixels.len() / f);
            for chunk in pixels.chunks_exact(f) {
                let id = *index.entry(chunk).or_insert_with(|| {
                    order.push(chunk);
                    (order.len() - 1) as u32
                });
                ids.push(id);
            }
            w.u32(f as u32);
            w.u32(order.len() as u32);
            for chunk in &order {
                w.0.extend_from_slice(chunk);
            }
            for id in ids {
                w.u32(id);
            }
        }
        None => {
            w.f32s(&b.s);
            w.f32s(&b.s2);
        }
    }
    w.0.extend_from_slice(&b.a);
    w.f32s(&b.r);
    w.0.extend(b.terminal.iter().map(|&t| u8::from(t)));
    w.0.extend_from_slice(&b.origin);
    for s in &b.seq {
        w.u32(*s);
    }
    w.f32s(&b.priority);
    w.finish()
}

/// Decodes and validates a batch (sizes, frame ids, flags, checksum).
pub(crate) fn decode_batch(bytes: &[u8]) -> Result<SharedBatch, WireError> {
    let mut rd = Reader::open(bytes, KIND_BATCH, "batch")?;
    let from = rd.u8("from")?;
    let to = rd.u8("to")?;
    let round = rd.u64("round")?;
    let dim = rd.u32("dim")? as usize;
    if dim == 0 || dim > MAX_DIM {
        return Err(WireError::Invalid(format!("state width {dim}")));
    }
    let n = rd.count(11, "experiences")?;
    let flags = rd.u8("flags")?;
    if flags & !(FLAG_PRIORITY | FLAG_FRAMES) != 0 {
        return Err(WireError::Invalid(format!("unknown flags {flags:#x}")));
    }
    let values = n
        .checked_mul(dim)
        .filter(|&v| v <= MAX_ITEMS * 16)
        .ok_or_else(|| WireError::Invalid(format!("{n} × {dim} values")))?;
    let (s, s2) = if flags & FLAG_FRAMES != 0 {
        let f = rd.u32("frame length")? as usize;
        if f == 0 || !dim.is_multiple_of(f) {
            return Err(WireError::Invalid(format!(
                "frame length {f} for width {dim}"
            )));
        }
        let n_frames = rd.count(f, "frames")?;
        let pixels = rd.take(n_frames * f, "frames")?;
        let per_state = dim / f;
        let n_ids = 2 * n * per_state;
        let ids = rd.take(
            n_ids
                .checked_mul(4)
                .ok_or(WireError::Truncated("frame ids"))?,
            "frame ids",
        )?;
        let mut out = vec![0f32; 2 * values];
        for (k, id) in ids.chunks_exact(4).enumerate() {
            let id = u32::from_le_bytes([id[0], id[1], id[2], id[3]]) as usize;
            if id >= n_frames {
                return Err(WireError::Invalid(format!(
                    "frame id {id} of {n_frames} frames"
                )));
            }
            let src = &pixels[id * f..(id + 1) * f];
            for (d, &p) in out[k * f..(k + 1) * f].iter_mut().zip(src) {
                *d = f32::from(p) / 255.0;
            }
        }
        let s2 = out.split_off(values);
        (out, s2)
    } else {
        (rd.f32s(values, "states")?, rd.f32s(values, "next states")?)
    };
    let a = rd.take(n, "actions")?.to_vec();
    let r = rd.f32s(n, "rewards")?;
    let terminal = rd
        .take(n, "terminal flags")?
        .iter()
        .map(|&t| match t {
            0 => Ok(false),
            1 => Ok(true),
            x => Err(WireError::Invalid(format!("terminal flag {x}"))),
        })
        .collect::<Result<Vec<bool>, _>>()?;
    let origin = rd.take(n, "origins")?.to_vec();
    let seq = rd
        .take(n * 4, "sequence numbers")?
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let priority = if flags & FLAG_PRIORITY != 0 {
        rd.f32s(n, "priorities")?
    } else {
        Vec::new()
    };
    rd.end()?;
    Ok(SharedBatch {
        from,
        to,
        round,
        dim,
        s,
        a,
        r,
        terminal,
        s2,
        origin,
        seq,
        priority,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn batch(n: usize, dim: usize, image: bool, priority: bool) -> SharedBatch {
        let mut rng = Rng::new(3);
        let mut val = |k: usize| {
            if image {
                // Stacks that share frames, as consecutive image states do.
                ((k / 7) % 256) as f32 / 255.0
            } else {
                rng.uniform() as f32 * 4.0 - 2.0
            }
        };
        let s: Vec<f32> = (0..n * dim).map(&mut val).collect();
        let s2: Vec<f32> = (0..n * dim).map(|k| val(k + dim)).collect();
        SharedBatch {
            from: 1,
            to: 2,
            round: 77,
            dim,
            s,
            s2,
            a: (0..n).map(|k| (k % 3) as u8).collect(),
            r: (0..n).map(|k| k as f32 * 0.5 - 1.0).collect(),
            terminal: (0..n).map(|k| k % 5 == 0).collect(),
            origin: (0..n).map(|k| (k % 2) as u8).collect(),
            seq: (0..n).map(|k| 1000 + k as u32).collect(),
            priority: if priority {
                (0..n).map(|k| 0.1 + k as f32).collect()
            } else {
                Vec::new()
            },
        }
    }

    #[test]
    fn batches_round_trip_bit_for_bit() {
        for (image, prio, frame) in [
            (false, false, None),
            (false, true, Some(2)),
            (true, true, Some(28)),
        ] {
            let b = batch(9, 56, image, prio);
            let bytes = encode_batch(&b, frame);
            assert_eq!(decode_batch(&bytes).unwrap(), b);
        }
        let empty = SharedBatch {
            from: 0,
            to: 1,
            round: 2,
            dim: 4,
            ..Default::default()
        };
        assert_eq!(decode_batch(&encode_batch(&empty, Some(2))).unwrap(), empty);
    }

    #[test]
    fn image_batches_travel_as_deduplicated_frames() {
        let b = batch(32, 4 * 28 * 28, true, false);
        let framed = encode_batch(&b, Some(28 * 28)).len();
        let dense = encode_batch(&b, None).len();
        assert!(framed * 10 < dense, "framed {framed} B vs dense {dense} B");
    }

    #[test]
    fn requests_round_trip() {
        for explored in [None, Some(vec![]), Some(vec![0, 3, 4, 1 << 40])] {
            let r = Request {
                agent: 3,
                round: 9,
                open: true,
                last: false,
                explored,
                steps: 123_456,
            };
            assert_eq!(decode_request(&encode_request(&r)).unwrap(), r);
        }
    }

    #[test]
    fn corrupt_messages_are_errors_not_panics() {
        let b = encode_batch(&batch(5, 8, false, true), None);
        let r = encode_request(&Request {
            agent: 1,
            round: 2,
            open: true,
            last: true,
            explored: Some(vec![1, 2, 3]),
            steps: 9,
        });
        // Every truncation and every single-byte flip is refused.
        for msg in [&b, &r] {
            for cut in 0..msg.len() {
                assert!(decode_batch(&msg[..cut]).is_err());
                assert!(decode_request(&msg[..cut]).is_err());
            }
            for k in 0..msg.len() {
                let mut m = msg.clone();
                m[k] ^= 0x41;
                assert!(decode_batch(&m).is_err() && decode_request(&m).is_err());
            }
        }
        assert!(matches!(decode_request(&b), Err(WireError::Kind { .. })));
        // A well-checksummed message with lying sizes: refused before any allocation.
        let mut w = Writer::new(KIND_BATCH, 0);
        w.u8(0);
        w.u8(1);
        w.u64(0);
        w.u32(4);
        w.u32(u32::MAX);
        w.u8(0);
        assert!(matches!(
            decode_batch(&w.finish()),
            Err(WireError::Invalid(_))
        ));
        // Frame ids beyond the frames sent.
        let mut w = Writer::new(KIND_BATCH, 0);
        w.u8(0);
        w.u8(1);
        w.u64(0);
        w.u32(2);
        w.u32(1);
        w.u8(FLAG_FRAMES);
        w.u32(2);
        w.u32(1);
        w.0.extend_from_slice(&[1, 2]);
        for id in [0u32, 5] {
            w.u32(id);
        }
        w.0.extend_from_slice(&[0; 11]);
        assert!(matches!(
            decode_batch(&w.finish()),
            Err(WireError::Invalid(m)) if m.contains("frame id")
        ));
    }
}
