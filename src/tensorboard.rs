//! TensorBoard event files: length-prefixed records with masked CRC32C checksums, each an
//! `Event` protocol buffer holding scalar summaries, encoded by hand.
//!
//! Written here rather than taken from a crate: the available TensorBoard crates pull in
//! old dependency trees, and the format is small (this file). Invariant: every record is
//! `u64 len | masked_crc(len) | data | masked_crc(data)`, little-endian, as TensorFlow's
//! `RecordWriter`, and is flushed when written so a crash loses at most the record in flight.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0x82F6_3B78 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CRC_TABLE: [u32; 256] = crc_table();

/// CRC-32C (Castagnoli), as used by TFRecord.
pub(crate) fn crc32c(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for b in data {
        c = CRC_TABLE[((c ^ u32::from(*b)) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// TFRecord's masked CRC.
pub fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(field: u32, wire: u8, out: &mut Vec<u8>) {
    varint(u64::from(field) << 3 | u64::from(wire), out);
}

fn bytes_field(field: u32, data: &[u8], out: &mut Vec<u8>) {
    key(field, 2, out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// Encodes an `Event` with `wall_time`, `step` and either a file version or scalars.
pub(crate) fn encode_event(
    wall_time: f64,
    step: i64,
    file_version: Option<&str>,
    scalars: &[(&str, f32)],
) -> Vec<u8> {
    let mut ev = Vec::new();
    key(1, 1, &mut ev);
    ev.extend_from_slice(&wall_time.to_le_bytes());
    key(2, 0, &mut ev);
    varint(step as u64, &mut ev);
    if let Some(v) = file_version {
        bytes_field(3, v.as_bytes(), &mut ev);
    }
    if !scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut val = Vec::new();
            bytes_field(1, tag.as_bytes(), &mut val);
            key(2, 5, &mut val);
            val.extend_from_slice(&value.to_le_bytes());
            bytes_field(1, &val, &mut summary);
        }
        bytes_field(5, &summary, &mut ev);
    }
    ev
}

/// Frames `data` as one TFRecord.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

/// Splits a TFRecord stream into records, checking both CRCs; `None` if anything is off.
pub fn read_records(mut bytes: &[u8]) -> Option<Vec<Vec<u8>>> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        if bytes.len() < 12 {
            return None;
        }
        let len_bytes = &bytes[..8];
        let len = u64::from_le_bytes(len_bytes.try_into().ok()?) as usize;
        let crc_len = u32::from_le_bytes(bytes[8..12].try_into().ok()?);
        if crc_len != masked_crc(len_bytes) || bytes.len() < 16 + len {
            return None;
        }
        let data = &bytes[12..12 + len];
        let crc = u32::from_le_bytes(bytes[12 + len..16 + len].try_into().ok()?);
        if crc != masked_crc(data) {
            return None;
        }
        out.push(data.to_vec());
        bytes = &bytes[16 + len..];
    }
    Some(out)
}

/// Writes one run's event file.
#[derive(Debug)]
pub struct EventWriter {
    file: BufWriter<File>,
    path: PathBuf,
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<seconds>.maces` with the version header event.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let t = now();
        let path = dir.join(format!("events.out.tfevents.{}.maces", t as u64));
        let mut w = EventWriter {
            file: BufWriter::new(File::create(&path)?),
            path,
        };
        w.write(&encode_event(t, 0, Some("brain.Event:2"), &[]))?;
        Ok(w)
    }
    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
    fn write(&mut self, event: &[u8]) -> std::io::Result<()> {
        self.file.write_all(&record(event))
    }
    /// Writes scalars at `step`.
    pub fn scalars(&mut self, step: i64, values: &[(&str, f32)]) -> std::io::Result<()> {
        self.write(&encode_event(now(), step, None, values))
    }
    /// Flushes buffered records to the file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_known_values() {
        // RFC 3720 test vector: 32 zero bytes; and the classic "123456789".
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn records_round_trip_and_detect_corruption() {
        let a = encode_event(1.5, 3, None, &[("reward/episode", 17.0)]);
        let b = encode_event(2.5, 4, Some("brain.Event:2"), &[]);
        let mut stream = record(&a);
        stream.extend(record(&b));
        assert_eq!(read_records(&stream), Some(vec![a.clone(), b]));
        let mut bad = stream.clone();
        bad[14] ^= 1;
        assert_eq!(read_records(&bad), None);
        // The scalar's tag and value are in the encoded event.
        assert!(a.windows(14).any(|w| w == b"reward/episode"));
        assert!(a.windows(4).any(|w| w == 17.0f32.to_le_bytes()));
    }
}
