//! The hardware link between a car's microcontroller and the host that
//! simulates its body (hardware in the loop over an emulated UART), and the
//! flash slot that holds a car's identity and strategy table.
//!
//! Frames are `COBS(postcard((message, crc)))` terminated by a zero byte,
//! where `crc` is the CRC-32 of the postcard bytes of `message`; a frame that
//! does not decode or whose CRC differs is refused. The host drives the
//! board in lockstep, one simulated tick at a time:
//!
//! ```text
//! host  -> board: Tick{now} [Sensor | Radio]* EndOfTick
//! board -> host:  [Drive | Stop | Broadcast | ServiceStart | ... ]* Idle{done}
//! ```

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::table::{CRC, Primitive, TableError};

/// Host to board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Down<'a> {
    /// Start executing the strategy.
    Start,
    /// The current simulated time; sensors and radio frames follow.
    Tick {
        /// Milliseconds since the start.
        now_ms: u64,
    },
    /// A sensor interrupt, by its code (`robot_fw::Sensor::code`).
    Sensor(u8),
    /// A radio frame received by the car (the bytes on the air).
    Radio(&'a [u8]),
    /// No more input for this tick: run the timers and report.
    EndOfTick,
    /// The run is over: report and stop.
    Shutdown,
}

/// Board to host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Up<'a> {
    /// The board booted with a valid table.
    Hello {
        /// Its robot index.
        robot: u8,
        /// Its plan hash.
        mission: u64,
        /// The number of steps of its table.
        steps: u16,
    },
    /// The flash slot holds no identity and table.
    NoTable,
    /// The table was refused.
    Refused(TableError),
    /// Run a motion primitive towards a vertex.
    Drive {
        /// The primitive.
        primitive: Primitive,
        /// The vertex.
        vertex: u16,
    },
    /// Stop.
    Stop,
    /// Broadcast these bytes on the radio.
    Broadcast(&'a [u8]),
    /// Service started.
    ServiceStart {
        /// The request.
        request: u16,
        /// Its occurrence, for a shared request.
        occurrence: Option<u16>,
    },
    /// Service ended.
    ServiceEnd {
        /// The request.
        request: u16,
    },
    /// A step reached its vertex.
    Progress {
        /// The step.
        step: u16,
        /// The vertex.
        vertex: u16,
    },
    /// Waiting at a meeting.
    Waiting {
        /// The request.
        request: u16,
        /// Its occurrence.
        occurrence: u16,
        /// Owners not yet known to be there (bit mask).
        missing: u64,
    },
    /// A motion step is overdue.
    StepTimeout {
        /// The step.
        step: u16,
        /// Its vertex.
        vertex: u16,
    },
    /// The tick is processed.
    Idle {
        /// The strategy is complete.
        done: bool,
        /// Radio frames refused so far.
        bad_frames: u32,
        /// When the firmware next needs a tick without any input (ms).
        next_ms: Option<u64>,
    },
    /// The board's memory use, reported at shutdown.
    Memory {
        /// The deepest the stack went, in bytes.
        stack_peak: u32,
        /// The stack's size, in bytes.
        stack_size: u32,
        /// Run-loop passes (ticks with something to do).
        passes: u32,
    },
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// The buffer is too small.
    BufferFull,
    /// Not COBS, not postcard, or trailing bytes.
    Malformed,
    /// The CRC does not match.
    BadCrc,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FrameError::BufferFull => "frame buffer too small",
            FrameError::Malformed => "malformed link frame",
            FrameError::BadCrc => "link frame with a bad CRC",
        })
    }
}

impl core::error::Error for FrameError {}

/// The largest frame, COBS overhead and terminator included.
pub const MAX_FRAME: usize = 128;

/// Encodes `msg` as one frame into `buf` (terminating zero included).
///
/// # Errors
/// `buf` is too small.
pub fn encode<'b, T: Serialize>(msg: &T, buf: &'b mut [u8]) -> Result<&'b [u8], FrameError> {
    let mut body = [0u8; MAX_FRAME];
    let n = postcard::to_slice(msg, &mut body).map_err(|_| FrameError::BufferFull)?.len();
    let crc = CRC.checksum(&body[..n]);
    postcard::to_slice_cobs(&(Raw(&body[..n]), crc), buf)
        .map(|b| &*b)
        .map_err(|_| FrameError::BufferFull)
}

/// The postcard bytes of a message, embedded as is (no length prefix).
struct Raw<'a>(&'a [u8]);

impl Serialize for Raw<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// Decodes one frame (the bytes up to and including its zero, or without
/// it), in place, into a message borrowing `frame`.
///
/// # Errors
/// Not a frame, trailing bytes, or a bad CRC.
///
/// # Panics
/// Never, on any input.
pub fn decode<'f, T: Deserialize<'f>>(frame: &'f mut [u8]) -> Result<T, FrameError> {
    let n = cobs_decode_in_place(frame)?;
    let body: &'f [u8] = &frame[..n];
    // postcard(message) followed by postcard(crc of those bytes).
    let (msg, rest): (T, &[u8]) =
        postcard::take_from_bytes(body).map_err(|_| FrameError::Malformed)?;
    let used = body.len() - rest.len();
    let (stored, tail): (u32, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|_| FrameError::Malformed)?;
    if !tail.is_empty() {
        return Err(FrameError::Malformed);
    }
    if CRC.checksum(&body[..used]) != stored {
        return Err(FrameError::BadCrc);
    }
    Ok(msg)
}

/// COBS-decodes `buf` (up to its first zero) in place; returns the decoded
/// length.
fn cobs_decode_in_place(buf: &mut [u8]) -> Result<usize, FrameError> {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    cobs::decode_in_place(&mut buf[..end]).map_err(|_| FrameError::Malformed)
}

/// The magic of a flash slot.
pub const SLOT_MAGIC: [u8; 4] = *b"RSLT";

/// The size of a slot's header: magic, robot, 3 reserved bytes, mission
/// hash, table length.
pub const SLOT_HEADER: usize = 4 + 1 + 3 + 8 + 4;

/// A car's identity and table, as read from its flash slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot<'a> {
    /// The robot index the car was provisioned as.
    pub robot: u8,
    /// The plan hash it was provisioned for.
    pub mission: u64,
    /// The strategy table bytes (not yet validated).
    pub table: &'a [u8],
}

impl<'a> Slot<'a> {
    /// Parses a slot; `None` when `bytes` does not start with a slot.
    pub fn parse(bytes: &'a [u8]) -> Option<Slot<'a>> {
        let header = bytes.get(..SLOT_HEADER)?;
        if header[..4] != SLOT_MAGIC {
            return None;
        }
        let mut hash = [0u8; 8];
        hash.copy_from_slice(&header[8..16]);
        let len = u32::from_le_bytes([header[16], header[17], header[18], header[19]]) as usize;
        let table = bytes.get(SLOT_HEADER..SLOT_HEADER.checked_add(len)?)?;
        Some(Slot { robot: header[4], mission: u64::from_le_bytes(hash), table })
    }

    /// Writes a slot into `buf` and returns the bytes written.
    pub fn write<'b>(&self, buf: &'b mut [u8]) -> Option<&'b [u8]> {
        let n = SLOT_HEADER + self.table.len();
        let out = buf.get_mut(..n)?;
        out[..4].copy_from_slice(&SLOT_MAGIC);
        out[4] = self.robot;
        out[5..8].fill(0);
        out[8..16].copy_from_slice(&self.mission.to_le_bytes());
        out[16..20].copy_from_slice(&u32::try_from(self.table.len()).ok()?.to_le_bytes());
        out[20..].copy_from_slice(self.table);
        Some(out)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn frames_round_trip() {
        let radio = [1u8, 0, 2, 0, 0, 3];
        let msgs = [
            Down::Start,
            Down::Tick { now_ms: 123_456 },
            Down::Sensor(3),
            Down::Radio(&radio),
            Down::EndOfTick,
            Down::Shutdown,
        ];
        for m in msgs {
            let mut buf = [0u8; MAX_FRAME];
            let frame = encode(&m, &mut buf).unwrap().to_vec();
            assert_eq!(frame.last(), Some(&0), "terminated");
            assert!(!frame[..frame.len() - 1].contains(&0), "COBS leaves no zero inside");
            let mut copy = frame.clone();
            assert_eq!(decode::<Down<'_>>(&mut copy), Ok(m));
        }
        let up = Up::Refused(TableError::ForeignRobot { expected: 0, found: 1 });
        let mut buf = [0u8; MAX_FRAME];
        let frame = encode(&up, &mut buf).unwrap().to_vec();
        let mut copy = frame.clone();
        assert_eq!(decode::<Up<'_>>(&mut copy), Ok(up));
    }

    #[test]
    fn damaged_frames_are_refused() {
        let mut buf = [0u8; MAX_FRAME];
        let frame = encode(&Down::Tick { now_ms: 99 }, &mut buf).unwrap().to_vec();
        for i in 0..frame.len() - 1 {
            let mut f = frame.clone();
            f[i] ^= 0x20;
            if f[i] == 0 {
                continue;
            }
            assert!(decode::<Down<'_>>(&mut f).is_err() || f == frame, "byte {i}");
        }
        assert!(decode::<Down<'_>>(&mut []).is_err());
    }

    #[test]
    fn slots_round_trip_and_refuse() {
        let table = [9u8; 30];
        let slot = Slot { robot: 2, mission: 77, table: &table };
        let mut buf = [0u8; 64];
        let bytes = slot.write(&mut buf).unwrap().to_vec();
        assert_eq!(Slot::parse(&bytes), Some(slot));
        assert_eq!(Slot::parse(&bytes[..bytes.len() - 1]), None, "truncated");
        assert_eq!(Slot::parse(&[0xff; 64]), None, "erased flash");
        assert!(slot.write(&mut [0u8; 10]).is_none());
    }
}
