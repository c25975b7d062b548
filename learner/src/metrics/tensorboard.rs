//! TensorBoard event files written by hand: TFRecord framing around a hand-encoded protobuf
//! `Event`.
//!
//! Each record is `u64 length (LE) | masked crc32c(length) | data | masked crc32c(data)`. The
//! data is an `Event` with the fields TensorBoard reads for scalars:
//!
//! ```text
//! Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5 }
//! Summary { repeated Value value = 1 }
//! Value   { string tag = 1; float simple_value = 2 }
//! ```
//!
//! The first record of a file carries `file_version = "brain.Event:2"`. A resumed run's file
//! then has `SessionLog session_log = 7` with `status = START (1)` at the step it resumes
//! from: TensorBoard drops the events of earlier files past that step.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// Protobuf wire types used here.
const WIRE_VARINT: u8 = 0;
const WIRE_FIXED64: u8 = 1;
const WIRE_LEN: u8 = 2;
const WIRE_FIXED32: u8 = 5;

/// Appends a base-128 varint.
fn put_varint(buf: &mut Vec<u8>, mut value: u64) {
    while value >= 0x80 {
        buf.push((value as u8) | 0x80);
        value >>= 7;
    }
    buf.push(value as u8);
}

/// Appends a field key (field number and wire type).
fn put_key(buf: &mut Vec<u8>, field: u32, wire: u8) {
    put_varint(buf, (u64::from(field) << 3) | u64::from(wire));
}

/// Appends a length-delimited field.
fn put_bytes(buf: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_key(buf, field, WIRE_LEN);
    put_varint(buf, bytes.len() as u64);
    buf.extend_from_slice(bytes);
}

/// What an event carries besides its time and step.
enum Payload<'a> {
    FileVersion(&'a str),
    Scalar { tag: &'a str, value: f32 },
    SessionStart,
}

/// Encodes an `Event` message.
fn encode_event(wall_time: f64, step: i64, payload: Payload<'_>) -> Vec<u8> {
    let mut event = Vec::with_capacity(64);
    put_key(&mut event, 1, WIRE_FIXED64);
    event.extend_from_slice(&wall_time.to_le_bytes());
    put_key(&mut event, 2, WIRE_VARINT);
    // int64 encodes as the two's complement u64.
    put_varint(&mut event, step as u64);
    match payload {
        Payload::FileVersion(version) => put_bytes(&mut event, 3, version.as_bytes()),
        Payload::Scalar { tag, value } => {
            let mut summary_value = Vec::with_capacity(tag.len() + 8);
            put_bytes(&mut summary_value, 1, tag.as_bytes());
            put_key(&mut summary_value, 2, WIRE_FIXED32);
            summary_value.extend_from_slice(&value.to_le_bytes());
            let mut summary = Vec::with_capacity(summary_value.len() + 2);
            put_bytes(&mut summary, 1, &summary_value);
            put_bytes(&mut event, 5, &summary);
        }
        Payload::SessionStart => {
            // SessionLog { SessionStatus status = 1 } with START = 1.
            let mut session_log = Vec::with_capacity(2);
            put_key(&mut session_log, 1, WIRE_VARINT);
            put_varint(&mut session_log, 1);
            put_bytes(&mut event, 7, &session_log);
        }
    }
    event
}

/// Seconds since the Unix epoch, as TensorBoard's `wall_time`.
fn unix_seconds() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// This machine's host name for the file name, restricted to file-name-safe characters.
fn host_name() -> String {
    let host: String = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap_or_default()
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .collect();
    if host.is_empty() {
        "localhost".to_owned()
    } else {
        host
    }
}

/// Appends scalar events to one `events.out.tfevents.<secs>.<host>` file.
#[derive(Debug)]
pub(super) struct EventWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates a new event file in `dir` (never overwriting one: a `.1`, `.2`… suffix is added
    /// on a name clash) and writes its file-version record.
    pub(super) fn create(dir: &Path) -> io::Result<Self> {
        let now = unix_seconds();
        let base = format!("events.out.tfevents.{}.{}", now as u64, host_name());
        let mut suffix = 0u32;
        let (file, path) = loop {
            let name = match suffix {
                0 => base.clone(),
                n => format!("{base}.{n}"),
            };
            let path = dir.join(name);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(file) => break (file, path),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => suffix += 1,
                Err(e) => return Err(e),
            }
        };
        let mut writer = Self {
            out: BufWriter::new(file),
            path,
        };
        writer.record(&encode_event(now, 0, Payload::FileVersion("brain.Event:2")))?;
        Ok(writer)
    }

    /// Path of the event file.
    pub(super) fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one scalar event (buffered until [`flush`](Self::flush)).
    pub(super) fn scalar(&mut self, tag: &str, step: u64, value: f32) -> io::Result<()> {
        let step = i64::try_from(step).unwrap_or(i64::MAX);
        let event = encode_event(unix_seconds(), step, Payload::Scalar { tag, value });
        self.record(&event)
    }

    /// Appends a `SessionLog START` at `step`: the run goes on from there (a resume).
    pub(super) fn session_start(&mut self, step: u64) -> io::Result<()> {
        let step = i64::try_from(step).unwrap_or(i64::MAX);
        self.record(&encode_event(unix_seconds(), step, Payload::SessionStart))
    }

    /// Writes the buffered records to the file.
    pub(super) fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Frames `data` as one TFRecord.
    fn record(&mut self, data: &[u8]) -> io::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        self.out.write_all(&len)?;
        self.out.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.out.write_all(data)?;
        self.out.write_all(&masked_crc32c(data).to_le_bytes())
    }
}

/// The masked CRC-32C of TFRecord framing: `((crc >> 15) | (crc << 17)) + 0xa282ead8`.
fn masked_crc32c(data: &[u8]) -> u32 {
    crc32c::crc32c(data)
        .rotate_right(15)
        .wrapping_add(0xa282_ead8)
}

/// A minimal reader of the files [`EventWriter`] writes, to prove they decode as TensorBoard
/// expects.
#[cfg(test)]
pub(super) mod reader {
    use super::*;

    /// One decoded event.
    #[derive(Debug, Default, PartialEq)]
    pub struct Event {
        pub wall_time: f64,
        pub step: i64,
        pub file_version: Option<String>,
        /// `(tag, simple_value)` of each summary value.
        pub values: Vec<(String, f32)>,
        /// `SessionLog.status`, when the event is one.
        pub session_status: Option<u64>,
    }

    fn varint(buf: &mut &[u8]) -> u64 {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let (&byte, rest) = buf.split_first().expect("varint truncated");
            *buf = rest;
            value |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return value;
            }
        }
        panic!("varint too long");
    }

    fn take<'a>(buf: &mut &'a [u8], n: usize) -> &'a [u8] {
        let (head, rest) = buf.split_at(n);
        *buf = rest;
        head
    }

    /// Field wire values of one protobuf message.
    enum Field<'a> {
        Varint(u64),
        Fixed64([u8; 8]),
        Bytes(&'a [u8]),
        Fixed32([u8; 4]),
    }

    /// Decodes a protobuf message into `(field number, value)` pairs.
    fn fields(mut buf: &[u8]) -> Vec<(u64, Field<'_>)> {
        let mut out = Vec::new();
        while !buf.is_empty() {
            let key = varint(&mut buf);
            let field = match (key & 7) as u8 {
                WIRE_VARINT => Field::Varint(varint(&mut buf)),
                WIRE_FIXED64 => Field::Fixed64(take(&mut buf, 8).try_into().unwrap()),
                WIRE_LEN => {
                    let n = varint(&mut buf) as usize;
                    Field::Bytes(take(&mut buf, n))
                }
                WIRE_FIXED32 => Field::Fixed32(take(&mut buf, 4).try_into().unwrap()),
                wire => panic!("unexpected wire type {wire}"),
            };
            out.push((key >> 3, field));
        }
        out
    }

    fn decode_event(data: &[u8]) -> Event {
        let mut event = Event::default();
        for (number, field) in fields(data) {
            match (number, field) {
                (1, Field::Fixed64(b)) => event.wall_time = f64::from_le_bytes(b),
                (2, Field::Varint(v)) => event.step = v as i64,
                (3, Field::Bytes(b)) => {
                    event.file_version = Some(String::from_utf8(b.to_vec()).unwrap());
                }
                (5, Field::Bytes(summary)) => {
                    for (number, value) in fields(summary) {
                        let (1, Field::Bytes(value)) = (number, value) else {
                            panic!("unexpected Summary field {number}");
                        };
                        let (mut tag, mut simple) = (String::new(), f32::NAN);
                        for (number, field) in fields(value) {
                            match (number, field) {
                                (1, Field::Bytes(b)) => {
                                    tag = String::from_utf8(b.to_vec()).unwrap()
                                }
                                (2, Field::Fixed32(b)) => simple = f32::from_le_bytes(b),
                                _ => panic!("unexpected Value field {number}"),
                            }
                        }
                        event.values.push((tag, simple));
                    }
                }
                (7, Field::Bytes(log)) => {
                    for (number, field) in fields(log) {
                        let (1, Field::Varint(status)) = (number, field) else {
                            panic!("unexpected SessionLog field {number}");
                        };
                        event.session_status = Some(status);
                    }
                }
                (number, _) => panic!("unexpected Event field {number}"),
            }
        }
        event
    }

    /// Reads every record of `path`, checking both CRCs of each.
    pub fn read_events(path: &Path) -> Vec<Event> {
        let bytes = std::fs::read(path).unwrap();
        let mut buf = bytes.as_slice();
        let mut events = Vec::new();
        while !buf.is_empty() {
            let len = take(&mut buf, 8);
            let len_crc = u32::from_le_bytes(take(&mut buf, 4).try_into().unwrap());
            assert_eq!(len_crc, masked_crc32c(len), "length CRC");
            let n = u64::from_le_bytes(len.try_into().unwrap()) as usize;
            let data = take(&mut buf, n);
            let data_crc = u32::from_le_bytes(take(&mut buf, 4).try_into().unwrap());
            assert_eq!(data_crc, masked_crc32c(data), "data CRC");
            events.push(decode_event(data));
        }
        events
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_mask_matches_its_definition() {
        // CRC-32C("123456789") = 0xe3069283; ((c >> 15) | (c << 17)) + 0xa282ead8 by hand.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(super::masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }

    use super::reader::read_events;
    use super::*;

    #[test]
    fn varints_encode_like_protobuf() {
        let encode = |v| {
            let mut buf = Vec::new();
            put_varint(&mut buf, v);
            buf
        };
        assert_eq!(encode(1), [0x01]);
        assert_eq!(encode(150), [0x96, 0x01]);
        assert_eq!(encode(300), [0xac, 0x02]);
        assert_eq!(encode(u64::MAX).len(), 10);
    }

    #[test]
    fn event_file_parses_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = EventWriter::create(dir.path()).unwrap();
        let name = writer
            .path()
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .to_owned();
        assert!(name.starts_with("events.out.tfevents."), "{name}");
        writer.scalar("charts/SPS", 300, 1234.5).unwrap();
        writer
            .scalar("losses/low_qf1_loss", 1 << 40, -0.25)
            .unwrap();
        writer.session_start(500).unwrap();
        writer.flush().unwrap();

        let events = read_events(writer.path());
        assert_eq!(events.len(), 4);
        assert_eq!(events[0].session_status, None);
        assert_eq!((events[3].step, events[3].session_status), (500, Some(1)));
        assert!(events[3].values.is_empty());
        assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
        assert!(events[0].values.is_empty());
        assert!(events[0].wall_time > 1.6e9);
        assert_eq!(events[1].step, 300);
        assert_eq!(events[1].values, [("charts/SPS".to_owned(), 1234.5)]);
        assert_eq!(events[2].step, 1 << 40);
        assert_eq!(
            events[2].values,
            [("losses/low_qf1_loss".to_owned(), -0.25)]
        );
        assert!(events[2].wall_time >= events[0].wall_time);
    }

    #[test]
    fn a_second_writer_never_overwrites_the_first() {
        let dir = tempfile::tempdir().unwrap();
        let first = EventWriter::create(dir.path()).unwrap();
        let second = EventWriter::create(dir.path()).unwrap();
        assert_ne!(first.path(), second.path());
    }
}
