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
//!
//! Between runs the host flashes the board over the same link, one frame
//! answered by one frame (stop and wait; `docs/wire-format.md`):
//!
//! ```text
//! host  -> board: Who                 FlashBegin{..}   FlashChunk{offset, data}*   FlashEnd
//! board -> host:  Identity{..}        FlashAck{next}   FlashAck{next}*             Flashed | FlashRefused
//! ```
//!
//! The board writes the table into its inactive slot as the chunks come,
//! checks the whole of it at `FlashEnd` exactly as it checks a slot at boot,
//! and only then commits it (the slot's magic is written last). A transfer
//! that stops halfway, or is refused, leaves the active slot as it was.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::table::{CRC, Primitive, TableError};

/// The version of this link protocol; a board that speaks another
/// is not flashed.
pub const LINK_VERSION: u16 = 2;

/// The most table bytes in one [`Down::FlashChunk`]: a chunk frame fits
/// [`MAX_FRAME`]. Chunks start at multiples of [`CHUNK_ALIGN`]; all but the
/// last are multiples of it long.
pub const MAX_CHUNK: usize = 96;

/// The alignment of chunk offsets (a flash word).
pub const CHUNK_ALIGN: usize = 4;

/// Host to board. Variants are append-only: postcard encodes the index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Down<'a> {
    /// Start executing the strategy from its first step.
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
    /// Who are you? Answered by [`Up::Identity`].
    Who,
    /// A table follows in chunks; answered by [`Up::FlashAck`] (`next` 0)
    /// or [`Up::FlashRefused`].
    FlashBegin(FlashHeader),
    /// Table bytes at `offset`; answered by [`Up::FlashAck`] with the next
    /// offset the board expects, or [`Up::FlashRefused`] (the transfer is
    /// then over).
    FlashChunk {
        /// Where `data` goes in the table.
        offset: u32,
        /// At most [`MAX_CHUNK`] bytes.
        data: &'a [u8],
    },
    /// Every chunk is sent: check and commit. Answered by [`Up::Flashed`]
    /// or [`Up::FlashRefused`].
    FlashEnd,
    /// The executor's timings for the next runs (simulated milliseconds).
    Configure(Timings),
    /// Resume the strategy at `step` (the car at its vertex if `arrived`,
    /// else at the previous step's), as a re-flashed car does.
    Resume {
        /// The step.
        step: u16,
        /// Whether the car already stands at the step's vertex.
        arrived: bool,
    },
    /// The robots lost for good (bit mask): meetings no longer wait for them.
    Absent(u64),
    /// Stop the running strategy and wait (for a flash, a start).
    Halt,
    /// Reset the board (as its reset pin would): it boots again from its
    /// flash slots.
    Reset,
}

/// What a host declares before it sends a table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlashHeader {
    /// The robot the table is for: the board's owner.
    pub robot: u8,
    /// The hash of the mission file the table was compiled from.
    pub mission: u64,
    /// The table's plan hash.
    pub plan: u64,
    /// The table's length in bytes.
    pub len: u32,
    /// The CRC-32 of the whole table, as sent ([`CRC`]).
    pub crc: u32,
}

/// The executor's timings, in simulated milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timings {
    /// How long a service takes.
    pub service_ms: u32,
    /// The period of wait-and-leave broadcasts.
    pub rebroadcast_ms: u32,
    /// How long to linger for peers after a shared service.
    pub linger_ms: u32,
    /// How long a motion step may take.
    pub step_timeout_ms: u32,
}

/// What a board holds in its flash, as [`Up::Identity`] says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SlotState {
    /// No valid table: erased, never flashed.
    Empty,
    /// A table that does not pass the boot checks (the newest slot's).
    Refused(TableError),
    /// A valid table, in force.
    Valid {
        /// Its plan hash.
        plan: u64,
        /// Its number of steps.
        steps: u16,
        /// Its slot's sequence number (the newest valid slot is in force).
        seq: u16,
    },
}

/// Who a board is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Identity {
    /// [`LINK_VERSION`] of the board's firmware.
    pub link: u16,
    /// The firmware's version (major, minor, patch).
    pub firmware: (u8, u8, u8),
    /// The robot it was provisioned as (`None`: not provisioned).
    pub robot: Option<u8>,
    /// The hash of the mission file it was provisioned for.
    pub mission: u64,
    /// The table in force.
    pub slot: SlotState,
    /// The largest table a slot holds, in bytes.
    pub capacity: u32,
}

/// Why a board refused a flash.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum FlashError {
    /// The board has no identity: it does not know whose table to take.
    NotProvisioned,
    /// The table is for another robot.
    ForeignRobot {
        /// The board's robot.
        mine: u8,
        /// The robot the flash names.
        sent: u8,
    },
    /// The table is compiled from another mission file.
    ForeignMission {
        /// The board's mission-file hash.
        mine: u64,
        /// The flash's.
        sent: u64,
    },
    /// The table does not fit a slot.
    TooLarge {
        /// Its length.
        len: u32,
        /// A slot's capacity.
        capacity: u32,
    },
    /// A chunk or an end without a begun transfer (or after a refusal).
    NotBegun,
    /// A chunk at another offset than the next one expected (lost or
    /// reordered frames): the transfer is over.
    OutOfOrder {
        /// The offset expected.
        expected: u32,
        /// The chunk's.
        got: u32,
    },
    /// A chunk longer than [`MAX_CHUNK`], past the declared length, or not
    /// aligned.
    BadChunk,
    /// The end came before every byte.
    Incomplete {
        /// Bytes received.
        received: u32,
        /// Bytes declared.
        len: u32,
    },
    /// The bytes written differ from what was declared.
    TransferCrc {
        /// The declared CRC.
        declared: u32,
        /// The CRC of what is in the slot.
        found: u32,
    },
    /// The table's plan hash is not the declared one.
    ForeignPlan {
        /// Declared.
        declared: u64,
        /// In the table.
        found: u64,
    },
    /// The table fails the boot checks.
    Table(TableError),
    /// The board runs a strategy: halt it first.
    Busy,
    /// The flash itself failed (erase or write).
    Storage,
}

impl fmt::Display for FlashError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FlashError::NotProvisioned => f.write_str("the board is not provisioned (no identity)"),
            FlashError::ForeignRobot { mine, sent } => {
                write!(f, "the table is for robot {sent}, the board is robot {mine}")
            }
            FlashError::ForeignMission { mine, sent } => {
                write!(f, "the table is of mission file {sent:016x}, the board's is {mine:016x}")
            }
            FlashError::TooLarge { len, capacity } => {
                write!(f, "a table of {len} bytes does not fit a slot of {capacity}")
            }
            FlashError::NotBegun => f.write_str("no flash transfer begun"),
            FlashError::OutOfOrder { expected, got } => {
                write!(f, "a chunk at offset {got} where {expected} was expected")
            }
            FlashError::BadChunk => f.write_str("a chunk too long, past the end or unaligned"),
            FlashError::Incomplete { received, len } => {
                write!(f, "the transfer ended after {received} of {len} bytes")
            }
            FlashError::TransferCrc { declared, found } => write!(
                f,
                "the bytes received have CRC {found:08x}, the host declared {declared:08x}"
            ),
            FlashError::ForeignPlan { declared, found } => {
                write!(f, "the table's plan is {found:016x}, the host declared {declared:016x}")
            }
            FlashError::Table(e) => write!(f, "{e}"),
            FlashError::Busy => f.write_str("the board is running a strategy"),
            FlashError::Storage => f.write_str("the flash could not be erased or written"),
        }
    }
}

impl core::error::Error for FlashError {}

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
    /// The board's memory use, reported at shutdown (and asked for with
    /// [`Down::Shutdown`]).
    Memory {
        /// The deepest the stack went, in bytes.
        stack_peak: u32,
        /// The stack's size, in bytes.
        stack_size: u32,
        /// Run-loop passes (ticks with something to do).
        passes: u32,
    },
    /// The answer to [`Down::Who`].
    Identity(Identity),
    /// A flash frame taken: the next table offset the board expects.
    FlashAck {
        /// The next offset.
        next: u32,
    },
    /// The table is checked and committed: it is in force.
    Flashed {
        /// Its plan hash.
        plan: u64,
        /// Its number of steps.
        steps: u16,
        /// Its slot's sequence number.
        seq: u16,
    },
    /// The flash was refused; the table in force is unchanged.
    FlashRefused(FlashError),
    /// Where the strategy is, after each [`Down::EndOfTick`] (before
    /// [`Up::Idle`]): its step (`u16::MAX` once done), its phase and
    /// whether it waits at a meeting.
    At {
        /// The step.
        step: u16,
        /// The phase.
        phase: crate::deploy::Phase,
        /// Waiting at a meeting for peers.
        waiting: bool,
    },
    /// The strategy is halted ([`Down::Halt`]), or cannot start (no table).
    Halted,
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

/// The size of a slot's header: magic, robot, sequence number (u16 LE), a
/// reserved byte, plan hash, table length.
pub const SLOT_HEADER: usize = 4 + 1 + 3 + 8 + 4;

/// A car's identity and table, as read from its flash slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot<'a> {
    /// The robot index the car was provisioned as.
    pub robot: u8,
    /// The plan hash it was provisioned for.
    pub mission: u64,
    /// The sequence number: of two valid slots, the newer is in force
    /// (compared with wrap-around, [`Slot::newer_than`]).
    pub seq: u16,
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
        let seq = u16::from_le_bytes([header[5], header[6]]);
        Some(Slot { robot: header[4], mission: u64::from_le_bytes(hash), seq, table })
    }

    /// Whether a slot of sequence number `a` is newer than one of `b`
    /// (serial-number arithmetic: newer by less than half the range).
    pub fn newer_than(a: u16, b: u16) -> bool {
        a != b && a.wrapping_sub(b) < 0x8000
    }

    /// The header's bytes.
    pub fn header(&self) -> Option<[u8; SLOT_HEADER]> {
        let mut out = [0u8; SLOT_HEADER];
        out[..4].copy_from_slice(&SLOT_MAGIC);
        out[4] = self.robot;
        out[5..7].copy_from_slice(&self.seq.to_le_bytes());
        out[8..16].copy_from_slice(&self.mission.to_le_bytes());
        out[16..20].copy_from_slice(&u32::try_from(self.table.len()).ok()?.to_le_bytes());
        Some(out)
    }

    /// Writes a slot into `buf` and returns the bytes written.
    pub fn write<'b>(&self, buf: &'b mut [u8]) -> Option<&'b [u8]> {
        let n = SLOT_HEADER + self.table.len();
        let header = self.header()?;
        let out = buf.get_mut(..n)?;
        out[..SLOT_HEADER].copy_from_slice(&header);
        out[SLOT_HEADER..].copy_from_slice(self.table);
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
        let slot = Slot { robot: 2, mission: 77, seq: 3, table: &table };
        let mut buf = [0u8; 64];
        let bytes = slot.write(&mut buf).unwrap().to_vec();
        assert_eq!(Slot::parse(&bytes), Some(slot));
        assert_eq!(Slot::parse(&bytes[..bytes.len() - 1]), None, "truncated");
        assert_eq!(Slot::parse(&[0xff; 64]), None, "erased flash");
        assert!(slot.write(&mut [0u8; 10]).is_none());
        assert!(Slot::newer_than(4, 3) && !Slot::newer_than(3, 4) && !Slot::newer_than(3, 3));
        assert!(Slot::newer_than(0, u16::MAX), "wraps around");
    }

    #[test]
    fn flash_frames_fit_the_board_s_buffer() {
        let data = [0u8; MAX_CHUNK];
        let worst = [
            Down::FlashChunk { offset: u32::MAX, data: &data },
            Down::FlashBegin(FlashHeader {
                robot: 255,
                mission: u64::MAX,
                plan: u64::MAX,
                len: u32::MAX,
                crc: u32::MAX,
            }),
        ];
        for m in worst {
            let mut buf = [0u8; MAX_FRAME];
            let frame = encode(&m, &mut buf).expect("fits MAX_FRAME").to_vec();
            let mut copy = frame.clone();
            assert_eq!(decode::<Down<'_>>(&mut copy), Ok(m));
        }
        let id = Up::Identity(Identity {
            link: LINK_VERSION,
            firmware: (255, 255, 255),
            robot: Some(255),
            mission: u64::MAX,
            slot: SlotState::Valid { plan: u64::MAX, steps: u16::MAX, seq: u16::MAX },
            capacity: u32::MAX,
        });
        let mut buf = [0u8; MAX_FRAME];
        assert!(encode(&id, &mut buf).is_ok());
    }
}
