//! TensorBoard scalars without TensorFlow: event files in TensorFlow's record format
//! (`events.out.tfevents.<time>.<host>.<pid>` under `<run>/tb/`), each record
//! `len: u64 LE, masked crc32c(len), data, masked crc32c(data)`, each data an `Event`
//! protocol buffer (wall_time = 1, step = 2, file_version = 3, summary = 5 with
//! `Summary.value = 1 { tag = 1, simple_value = 2 }`, session_log = 7 with `status = 1`)
//! encoded by hand: scalars and a restart marker are all we write, and no maintained crate
//! writes them with fewer dependencies. Every scalar's step is the run's env steps.

use std::io::Write;
use std::path::Path;

/// An open event file.
pub struct EventWriter {
    file: std::io::BufWriter<std::fs::File>,
}

impl EventWriter {
    /// A new event file in `dir` (made if missing), started with its version record.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let now = wall_time();
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "localhost".into());
        let name = format!(
            "events.out.tfevents.{}.{host}.{}",
            now as u64,
            std::process::id()
        );
        let mut w = Self {
            file: std::io::BufWriter::new(std::fs::File::create(dir.join(name))?),
        };
        let mut event = Vec::new();
        double_field(&mut event, 1, now);
        bytes_field(&mut event, 3, b"brain.Event:2");
        w.record(&event)?;
        Ok(w)
    }

    /// One scalar `value` of series `tag` at `step`.
    pub fn scalar(&mut self, tag: &str, step: u64, value: f64) -> std::io::Result<()> {
        let mut v = Vec::new();
        bytes_field(&mut v, 1, tag.as_bytes());
        v.push(2 << 3 | 5); // simple_value: float, fixed32
        v.extend_from_slice(&(value as f32).to_le_bytes());
        let mut summary = Vec::new();
        bytes_field(&mut summary, 1, &v);
        let mut event = Vec::new();
        double_field(&mut event, 1, wall_time());
        event.push(2 << 3); // step: int64, varint
        varint(&mut event, step);
        bytes_field(&mut event, 5, &summary);
        self.record(&event)
    }

    /// A restart marker (TensorFlow's `SessionLog` START) at `step`: TensorBoard drops the
    /// events of earlier files at `step` and after, which a stopped run had logged past its
    /// checkpoint and its resumed process logs again.
    pub fn restart(&mut self, step: u64) -> std::io::Result<()> {
        let mut event = Vec::new();
        double_field(&mut event, 1, wall_time());
        event.push(2 << 3); // step: int64, varint
        varint(&mut event, step);
        bytes_field(&mut event, 7, &[1 << 3, 1]); // session_log { status: START }
        self.record(&event)
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }

    fn record(&mut self, data: &[u8]) -> std::io::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        self.file.write_all(&len)?;
        self.file.write_all(&masked_crc(&len).to_le_bytes())?;
        self.file.write_all(data)?;
        self.file.write_all(&masked_crc(data).to_le_bytes())
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn double_field(out: &mut Vec<u8>, field: u8, v: f64) {
    out.push(field << 3 | 1); // fixed64
    out.extend_from_slice(&v.to_le_bytes());
}

fn bytes_field(out: &mut Vec<u8>, field: u8, bytes: &[u8]) {
    out.push(field << 3 | 2); // length-delimited
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// TFRecord's masked CRC-32C (Castagnoli) of `data`.
fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// CRC-32C, reflected polynomial 0x82f63b78, one table lookup per byte.
fn crc32c(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0x82f6_3b78 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    !data.iter().fold(!0u32, |c, &b| {
        table[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8)
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn crc32c_of_the_standard_check_string() {
        // RFC 3720's check value of CRC-32C over "123456789".
        assert_eq!(super::crc32c(b"123456789"), 0xe306_9283);
    }
}
