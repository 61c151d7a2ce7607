//! A minimal TensorBoard event-file writer (`events.out.tfevents.*`), enough for
//! `tensorboard --logdir` to show scalars.
//!
//! Record format (TensorFlow's `TFRecord`): `u64` length (LE), masked CRC32C of the length,
//! the bytes, masked CRC32C of the bytes. Each record is an `Event` protobuf: `wall_time`
//! (field 1, double), `step` (2, int64), `file_version` (3, string) or `summary` (5), whose
//! `Summary.value` (1) entries carry `tag` (1, string) and `simple_value` (2, float).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::RlError;

const CRC32C_POLY: u32 = 0x82F6_3B78;

/// CRC-32C (Castagnoli), bitwise-reflected.
pub fn crc32c(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { (c >> 1) ^ CRC32C_POLY } else { c >> 1 };
            }
            *e = c;
        }
        t
    });
    let mut crc = !0u32;
    for &b in data {
        crc = table[((crc ^ b as u32) & 0xff) as usize] ^ (crc >> 8);
    }
    !crc
}

fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xa282_ead8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(field: u32, wire: u32, out: &mut Vec<u8>) {
    varint(((field << 3) | wire) as u64, out);
}

fn bytes_field(field: u32, b: &[u8], out: &mut Vec<u8>) {
    key(field, 2, out);
    varint(b.len() as u64, out);
    out.extend_from_slice(b);
}

/// Writes scalar summaries to one event file.
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<secs>.racer` and writes the file-version record.
    pub fn create(dir: &Path) -> Result<Self, RlError> {
        std::fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        // TensorBoard's own naming (`<secs>.<host>.<pid>`): a run resumed within the same
        // second must not truncate the previous process's file.
        let path = dir.join(format!("events.out.tfevents.{secs}.racer.{}", std::process::id()));
        let f = File::create(&path).map_err(|e| RlError::io(&path, e))?;
        let mut w = EventWriter {
            path,
            out: BufWriter::new(f),
        };
        let mut ev = Vec::new();
        key(1, 1, &mut ev);
        ev.extend_from_slice(&now().to_le_bytes());
        bytes_field(3, b"brain.Event:2", &mut ev);
        w.record(&ev)?;
        Ok(w)
    }

    /// The event file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn record(&mut self, data: &[u8]) -> Result<(), RlError> {
        let len = (data.len() as u64).to_le_bytes();
        let mut buf = Vec::with_capacity(data.len() + 16);
        buf.extend_from_slice(&len);
        buf.extend_from_slice(&masked_crc(&len).to_le_bytes());
        buf.extend_from_slice(data);
        buf.extend_from_slice(&masked_crc(data).to_le_bytes());
        self.out.write_all(&buf).map_err(|e| RlError::io(&self.path, e))
    }

    /// One event at `step` holding every `(tag, value)` as a scalar.
    pub fn add_scalars(&mut self, step: i64, scalars: &[(String, f64)]) -> Result<(), RlError> {
        let mut summary = Vec::new();
        for (tag, v) in scalars {
            let mut val = Vec::new();
            bytes_field(1, tag.as_bytes(), &mut val);
            key(2, 5, &mut val);
            val.extend_from_slice(&(*v as f32).to_le_bytes());
            bytes_field(1, &val, &mut summary);
        }
        let mut ev = Vec::new();
        key(1, 1, &mut ev);
        ev.extend_from_slice(&now().to_le_bytes());
        key(2, 0, &mut ev);
        varint(step as u64, &mut ev);
        bytes_field(5, &summary, &mut ev);
        self.record(&ev)
    }

    /// Flushes buffered records to disk.
    pub fn flush(&mut self) -> Result<(), RlError> {
        self.out.flush().map_err(|e| RlError::io(&self.path, e))
    }
}

/// The `step` of an encoded `Event` (field 2), or `None` for events without one (the
/// file-version record). Knows the wire types this writer emits and skips the others.
fn event_step(ev: &[u8]) -> Option<i64> {
    fn read_varint(b: &[u8], i: &mut usize) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *b.get(*i)?;
            *i += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }
    let mut i = 0;
    while i < ev.len() {
        let k = read_varint(ev, &mut i)?;
        match (k >> 3, k & 7) {
            (2, 0) => return read_varint(ev, &mut i).map(|v| v as i64),
            (_, 0) => {
                read_varint(ev, &mut i)?;
            }
            (_, 1) => i += 8,
            (_, 5) => i += 4,
            (_, 2) => {
                let n = read_varint(ev, &mut i)? as usize;
                i += n;
            }
            _ => return None,
        }
    }
    None
}

/// Drops every event with `step > max_step` from the event files in `dir` (a resumed run
/// logs those steps again), and deletes files left with no scalars. A torn last record (a
/// kill mid-write) is dropped too.
pub fn truncate_events(dir: &Path, max_step: i64) -> Result<(), RlError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(RlError::io(dir, e)),
    };
    for entry in rd.flatten() {
        let path = entry.path();
        let is_events = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("events.out.tfevents."));
        if !is_events {
            continue;
        }
        let bytes = std::fs::read(&path).map_err(|e| RlError::io(&path, e))?;
        let mut kept = Vec::with_capacity(bytes.len());
        let mut scalars = 0;
        let mut off = 0;
        while off + 12 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[off..off + 8].try_into().unwrap_or([0; 8])) as usize;
            let Some(end) = off.checked_add(16).and_then(|x| x.checked_add(len)) else {
                break;
            };
            if end > bytes.len() {
                break;
            }
            let step = event_step(&bytes[off + 12..off + 12 + len]);
            if step.is_none_or(|s| s <= max_step) {
                scalars += step.is_some() as usize;
                kept.extend_from_slice(&bytes[off..end]);
            }
            off = end;
        }
        if scalars == 0 {
            std::fs::remove_file(&path).map_err(|e| RlError::io(&path, e))?;
        } else if kept.len() != bytes.len() {
            crate::files::write_atomic(&path, &kept)?;
        }
    }
    Ok(())
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_value() {
        // The standard check value of CRC-32C.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn writes_framed_records() {
        let dir = std::env::temp_dir().join(format!("racer-tb-{}", std::process::id()));
        let mut w = EventWriter::create(&dir).unwrap();
        w.add_scalars(3, &[("train/loss".into(), 0.5)]).unwrap();
        w.flush().unwrap();
        let bytes = std::fs::read(w.path()).unwrap();
        let mut off = 0;
        let mut n = 0;
        while off < bytes.len() {
            let len = u64::from_le_bytes(bytes[off..off + 8].try_into().unwrap()) as usize;
            let lcrc = u32::from_le_bytes(bytes[off + 8..off + 12].try_into().unwrap());
            assert_eq!(lcrc, masked_crc(&bytes[off..off + 8]));
            let data = &bytes[off + 12..off + 12 + len];
            let dcrc = u32::from_le_bytes(bytes[off + 12 + len..off + 16 + len].try_into().unwrap());
            assert_eq!(dcrc, masked_crc(data));
            off += 16 + len;
            n += 1;
        }
        assert_eq!(n, 2);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn truncate_drops_later_steps_and_empty_files() {
        let dir = std::env::temp_dir().join(format!("racer-tb-trunc-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = EventWriter::create(&dir).unwrap();
        for step in [64, 128, 192, 300] {
            w.add_scalars(step, &[("train/loss".into(), 0.5)]).unwrap();
        }
        w.flush().unwrap();
        let path = w.path().to_path_buf();
        drop(w);
        let steps = |p: &Path| -> Vec<Option<i64>> {
            let b = std::fs::read(p).unwrap();
            let mut off = 0;
            let mut out = Vec::new();
            while off < b.len() {
                let len = u64::from_le_bytes(b[off..off + 8].try_into().unwrap()) as usize;
                out.push(event_step(&b[off + 12..off + 12 + len]));
                off += 16 + len;
            }
            out
        };
        assert_eq!(steps(&path), vec![None, Some(64), Some(128), Some(192), Some(300)]);
        // A torn record at the end (a kill mid-write) is dropped as well.
        let mut b = std::fs::read(&path).unwrap();
        b.extend_from_slice(&[7, 0, 0]);
        std::fs::write(&path, b).unwrap();
        truncate_events(&dir, 128).unwrap();
        assert_eq!(steps(&path), vec![None, Some(64), Some(128)]);
        truncate_events(&dir, 0).unwrap();
        assert!(!path.exists(), "a file with no scalars left is removed");
        let _ = std::fs::remove_dir_all(dir);
    }
}
