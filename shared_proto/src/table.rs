//! Strategy tables: one robot's control-and-communication strategy, as the
//! firmware executes it. The byte layout is specified in
//! `docs/wire-format.md`; this module is its reference implementation.
//!
//! ```text
//! +-------+---------+--------------+-------+------+----------+----------+-------+ ... +-------+
//! | magic | version | plan hash | robot | team | requests | vertices | steps | steps | CRC32 |
//! |  4 B  |  u16 LE |    u64 LE    |  u8   |  u8  |  u16 LE  |  u16 LE  | u16LE | postcard | u32 LE |
//! +-------+---------+--------------+-------+------+----------+----------+-------+ ... +-------+
//! ```
//!
//! Decoding ([`StrategyTable::from_bytes`]) borrows the bytes, allocates
//! nothing, never panics, and checks everything before a table can be used:
//! magic, version, length, CRC, every step's fields and ids. A decoded table
//! hands out its steps in order through [`StrategyTable::steps`].

use core::fmt;

use serde::{Deserialize, Serialize};

/// The first four bytes of every strategy table.
pub const MAGIC: [u8; 4] = *b"RSTB";

/// The format version this crate reads and writes.
pub const FORMAT_VERSION: u16 = 1;

/// The size of the fixed header, magic included.
pub const HEADER_LEN: usize = 22;

/// The size of the trailing CRC.
pub const CRC_LEN: usize = 4;

/// The most robots a team may have (peer sets are 64-bit masks).
pub const MAX_TEAM: usize = 64;

/// CRC-32/ISO-HDLC (the CRC of zlib, PNG and Ethernet).
pub const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// A motion primitive: the feedback controller run while entering a vertex.
///
/// Variants are append-only: postcard encodes the variant index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Primitive {
    /// Stay at the current vertex (the reflexive move of T_i).
    Hold,
    /// Drive along the current road, in its lane.
    FollowRoad,
    /// Turn left at the intersection into the next road.
    TurnLeft,
    /// Turn right at the intersection into the next road.
    TurnRight,
    /// Cross the intersection straight into the next road.
    GoStraight,
    /// Turn back at the intersection into the opposite lane.
    UTurn,
    /// Pull off the lane into the parking lot and park in a free space.
    EnterLot,
    /// Leave the parking space and merge into the lane.
    LeaveLot,
    /// Go to the next region (graphs that are not cities).
    MoveTo,
}

impl Primitive {
    /// The canonical name, as in the CLI's output.
    pub const fn name(self) -> &'static str {
        match self {
            Primitive::Hold => "hold",
            Primitive::FollowRoad => "follow_road",
            Primitive::TurnLeft => "turn_left",
            Primitive::TurnRight => "turn_right",
            Primitive::GoStraight => "go_straight",
            Primitive::UTurn => "u_turn",
            Primitive::EnterLot => "enter_lot",
            Primitive::LeaveLot => "leave_lot",
            Primitive::MoveTo => "move_to",
        }
    }
}

impl fmt::Display for Primitive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A conjunction of sensor interrupts: the motion primitive of a step ends
/// once every interrupt of the set has been raised since the step began.
/// The empty set ends at once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Interrupts(u8);

impl Interrupts {
    /// No interrupt: the step ends at once.
    pub const NONE: Interrupts = Interrupts(0);
    /// The car reached the end of its road at an intersection.
    pub const AT_INTERSECTION: Interrupts = Interrupts(1 << 0);
    /// The traffic light ahead is green.
    pub const GREEN_LIGHT: Interrupts = Interrupts(1 << 1);
    /// The car is on a road, in its lane.
    pub const ON_ROAD: Interrupts = Interrupts(1 << 2);
    /// The car is passing in front of the parking lot.
    pub const AT_LOT: Interrupts = Interrupts(1 << 3);
    /// The car is parked in a parking space.
    pub const PARKED: Interrupts = Interrupts(1 << 4);
    /// The car reached the next region (graphs that are not cities).
    pub const ARRIVED: Interrupts = Interrupts(1 << 5);
    /// Every defined interrupt.
    pub const ALL: Interrupts = Interrupts(0b11_1111);

    const NAMES: [(Interrupts, &'static str); 6] = [
        (Interrupts::AT_INTERSECTION, "at_intersection"),
        (Interrupts::GREEN_LIGHT, "green_light"),
        (Interrupts::ON_ROAD, "on_road"),
        (Interrupts::AT_LOT, "at_lot"),
        (Interrupts::PARKED, "parked"),
        (Interrupts::ARRIVED, "arrived"),
    ];

    /// The raw bits.
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// The set of `bits`, or `None` if a bit is not a defined interrupt.
    pub const fn from_bits(bits: u8) -> Option<Self> {
        if bits & !Self::ALL.0 == 0 { Some(Interrupts(bits)) } else { None }
    }

    /// The union of two sets.
    #[must_use]
    pub const fn and(self, other: Interrupts) -> Interrupts {
        Interrupts(self.0 | other.0)
    }

    /// `true` when every interrupt of `other` is in `self`.
    pub const fn contains(self, other: Interrupts) -> bool {
        self.0 & other.0 == other.0
    }

    /// `true` for the empty set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The names of the interrupts in the set, in bit order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES.into_iter().filter(move |(i, _)| self.contains(*i)).map(|(_, n)| n)
    }
}

impl fmt::Display for Interrupts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("immediately");
        }
        for (k, name) in self.names().enumerate() {
            if k > 0 {
                f.write_str(" AND ")?;
            }
            f.write_str(name)?;
        }
        Ok(())
    }
}

/// A set of robots of the team, by index (bit i is robot i).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PeerSet(pub u64);

impl PeerSet {
    /// `true` when robot `i` is in the set.
    pub const fn contains(self, i: usize) -> bool {
        i < MAX_TEAM && self.0 & (1 << i) != 0
    }

    /// The set with robot `i` added (indices past [`MAX_TEAM`] are ignored).
    #[must_use]
    pub const fn with(self, i: usize) -> Self {
        if i < MAX_TEAM { PeerSet(self.0 | (1 << i)) } else { self }
    }

    /// The number of robots in the set.
    pub const fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// `true` for the empty set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The robot indices in the set, ascending.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..MAX_TEAM).filter(move |&i| self.contains(i))
    }
}

/// What the robot does once it is at the step's vertex.
///
/// Variants are append-only: postcard encodes the variant index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Nothing: go on to the next step.
    None,
    /// Service a request that this robot owns alone.
    Serve {
        /// The request, by index in the mission's alphabet.
        request: u16,
    },
    /// Service a shared request with the wait-and-leave protocol: broadcast,
    /// wait until every peer has been heard, service, leave.
    WaitAndLeave {
        /// The request, by index in the mission's alphabet.
        request: u16,
        /// Which occurrence of the request in the team's word (0-based), so
        /// that the k-th and (k+1)-th services are not confused.
        occurrence: u16,
        /// The other owners of the request.
        peers: PeerSet,
    },
}

/// One step of a strategy: enter `vertex` by running `primitive` until
/// `until` holds, then perform `action` there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Step {
    /// The vertex being entered, by index in the mission's city.
    pub vertex: u16,
    /// The motion primitive that takes the robot there.
    pub primitive: Primitive,
    /// The interrupts that end the primitive.
    pub until: Interrupts,
    /// What to do at the vertex.
    pub action: Action,
}

/// The fixed header of a table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Header {
    /// Identifies the mission and task the table was compiled from.
    pub plan_hash: u64,
    /// The robot's index in its team.
    pub robot: u8,
    /// The number of robots in the team.
    pub team: u8,
    /// The size of the mission's alphabet.
    pub requests: u16,
    /// The number of vertices of the mission's city.
    pub vertices: u16,
    /// The number of steps.
    pub steps: u16,
}

/// Why a table was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum TableError {
    /// Fewer bytes than a header and a CRC, or fewer than the steps need.
    Truncated,
    /// The first bytes are not [`MAGIC`].
    BadMagic,
    /// A format version this firmware does not read.
    UnsupportedVersion(u16),
    /// The CRC does not match the content.
    BadCrc {
        /// The CRC stored in the table.
        stored: u32,
        /// The CRC of the content.
        computed: u32,
    },
    /// The header is inconsistent (robot not in team, team too large).
    BadHeader,
    /// Step `index` does not decode or names an id out of range.
    BadStep {
        /// The step's index.
        index: u16,
    },
    /// Bytes remain after the last step.
    TrailingBytes,
    /// The table belongs to another mission.
    ForeignMission {
        /// The hash the caller expected.
        expected: u64,
        /// The hash in the table.
        found: u64,
    },
    /// The table belongs to another robot.
    ForeignRobot {
        /// The robot index the caller expected.
        expected: u8,
        /// The robot index in the table.
        found: u8,
    },
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TableError::Truncated => f.write_str("truncated strategy table"),
            TableError::BadMagic => f.write_str("not a strategy table (bad magic)"),
            TableError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "unsupported strategy table version {v} (this build reads {FORMAT_VERSION})"
                )
            }
            TableError::BadCrc { stored, computed } => {
                write!(
                    f,
                    "corrupt strategy table: CRC {stored:08x} stored, {computed:08x} computed"
                )
            }
            TableError::BadHeader => f.write_str("inconsistent strategy table header"),
            TableError::BadStep { index } => write!(f, "invalid step {index} in strategy table"),
            TableError::TrailingBytes => f.write_str("trailing bytes after the last step"),
            TableError::ForeignMission { expected, found } => {
                write!(f, "table of mission {found:016x}, expected {expected:016x}")
            }
            TableError::ForeignRobot { expected, found } => {
                write!(f, "table of robot {found}, expected robot {expected}")
            }
        }
    }
}

impl core::error::Error for TableError {}

/// A validated strategy table, borrowing its bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StrategyTable<'a> {
    header: Header,
    steps: &'a [u8],
}

fn le16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

impl<'a> StrategyTable<'a> {
    /// Decodes and validates a table.
    ///
    /// # Errors
    /// Any [`TableError`] but the `Foreign*` ones, which
    /// [`StrategyTable::check_owner`] reports.
    ///
    /// # Panics
    /// Never, on any input.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, TableError> {
        if bytes.len() < 4 {
            return Err(TableError::Truncated);
        }
        if bytes[..4] != MAGIC {
            return Err(TableError::BadMagic);
        }
        if bytes.len() < 6 {
            return Err(TableError::Truncated);
        }
        let version = le16(bytes, 4);
        if version != FORMAT_VERSION {
            return Err(TableError::UnsupportedVersion(version));
        }
        if bytes.len() < HEADER_LEN + CRC_LEN {
            return Err(TableError::Truncated);
        }
        let (content, crc) = bytes.split_at(bytes.len() - CRC_LEN);
        let stored = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        let computed = CRC.checksum(content);
        if stored != computed {
            return Err(TableError::BadCrc { stored, computed });
        }
        let mut hash = [0u8; 8];
        hash.copy_from_slice(&content[6..14]);
        let header = Header {
            plan_hash: u64::from_le_bytes(hash),
            robot: content[14],
            team: content[15],
            requests: le16(content, 16),
            vertices: le16(content, 18),
            steps: le16(content, 20),
        };
        if header.team == 0 || usize::from(header.team) > MAX_TEAM || header.robot >= header.team {
            return Err(TableError::BadHeader);
        }
        let table = StrategyTable { header, steps: &content[HEADER_LEN..] };
        let mut rest = table.steps;
        for index in 0..header.steps {
            if rest.is_empty() {
                return Err(TableError::Truncated);
            }
            let (step, tail) = postcard::take_from_bytes::<Step>(rest)
                .map_err(|_| TableError::BadStep { index })?;
            if !table.step_is_valid(&step) {
                return Err(TableError::BadStep { index });
            }
            rest = tail;
        }
        if !rest.is_empty() {
            return Err(TableError::TrailingBytes);
        }
        Ok(table)
    }

    fn step_is_valid(&self, step: &Step) -> bool {
        let h = &self.header;
        let request_ok = |r: u16| r < h.requests;
        let action_ok = match step.action {
            Action::None => true,
            Action::Serve { request } => request_ok(request),
            Action::WaitAndLeave { request, peers, .. } => {
                let team_mask =
                    if usize::from(h.team) == MAX_TEAM { u64::MAX } else { (1u64 << h.team) - 1 };
                request_ok(request)
                    && !peers.is_empty()
                    && peers.0 & !team_mask == 0
                    && !peers.contains(usize::from(h.robot))
            }
        };
        step.vertex < h.vertices && Interrupts::from_bits(step.until.bits()).is_some() && action_ok
    }

    /// Checks that the table was compiled for `plan_hash` and `robot`.
    ///
    /// # Errors
    /// [`TableError::ForeignMission`] or [`TableError::ForeignRobot`].
    pub fn check_owner(&self, plan_hash: u64, robot: u8) -> Result<(), TableError> {
        if self.header.plan_hash != plan_hash {
            return Err(TableError::ForeignMission {
                expected: plan_hash,
                found: self.header.plan_hash,
            });
        }
        if self.header.robot != robot {
            return Err(TableError::ForeignRobot { expected: robot, found: self.header.robot });
        }
        Ok(())
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The steps, in order (each is decoded on the fly; all were validated).
    pub fn steps(&self) -> Steps<'a> {
        Steps { rest: self.steps, left: self.header.steps }
    }
}

/// The steps of a [`StrategyTable`], decoded one at a time.
#[derive(Clone, Debug)]
pub struct Steps<'a> {
    rest: &'a [u8],
    left: u16,
}

impl Iterator for Steps<'_> {
    type Item = Step;

    fn next(&mut self) -> Option<Step> {
        if self.left == 0 {
            return None;
        }
        let (step, rest) = postcard::take_from_bytes::<Step>(self.rest).ok()?;
        self.rest = rest;
        self.left -= 1;
        Some(step)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (0, Some(usize::from(self.left)))
    }
}

/// Why a table could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is too small.
    BufferFull,
    /// The header is inconsistent or the steps do not match it.
    Invalid,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::BufferFull => f.write_str("buffer too small for the strategy table"),
            EncodeError::Invalid => f.write_str("strategy does not fit the table format"),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Encodes a table into `buf` and returns the bytes written.
///
/// # Errors
/// The buffer is too small, or `steps` does not match `header` (count, ids).
pub fn encode<'b>(
    header: &Header,
    steps: &[Step],
    buf: &'b mut [u8],
) -> Result<&'b [u8], EncodeError> {
    if usize::from(header.steps) != steps.len() {
        return Err(EncodeError::Invalid);
    }
    if buf.len() < HEADER_LEN + CRC_LEN {
        return Err(EncodeError::BufferFull);
    }
    buf[..4].copy_from_slice(&MAGIC);
    buf[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    buf[6..14].copy_from_slice(&header.plan_hash.to_le_bytes());
    buf[14] = header.robot;
    buf[15] = header.team;
    buf[16..18].copy_from_slice(&header.requests.to_le_bytes());
    buf[18..20].copy_from_slice(&header.vertices.to_le_bytes());
    buf[20..22].copy_from_slice(&header.steps.to_le_bytes());
    let mut at = HEADER_LEN;
    for step in steps {
        let room = buf.len().saturating_sub(CRC_LEN);
        let written = postcard::to_slice(step, &mut buf[at..room])
            .map_err(|_| EncodeError::BufferFull)?
            .len();
        at += written;
    }
    if buf.len() < at + CRC_LEN {
        return Err(EncodeError::BufferFull);
    }
    let crc = CRC.checksum(&buf[..at]);
    buf[at..at + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let out = &buf[..at + CRC_LEN];
    // Refuse to emit what the firmware would refuse to load.
    StrategyTable::from_bytes(out).map_err(|_| EncodeError::Invalid)?;
    Ok(out)
}

/// The largest encoding of one step, in bytes.
pub const MAX_STEP_LEN: usize = 3 + 1 + 1 + 1 + 3 + 3 + 10;

/// Encodes a table into a new vector.
///
/// # Errors
/// As for [`encode`].
#[cfg(feature = "alloc")]
pub fn to_vec(header: &Header, steps: &[Step]) -> Result<alloc::vec::Vec<u8>, EncodeError> {
    let mut buf = alloc::vec![0u8; HEADER_LEN + CRC_LEN + steps.len() * MAX_STEP_LEN];
    let len = encode(header, steps, &mut buf)?.len();
    buf.truncate(len);
    Ok(buf)
}

#[cfg(test)]
mod test {
    use super::*;

    fn header(steps: u16) -> Header {
        Header {
            plan_hash: 0x0123_4567_89ab_cdef,
            robot: 0,
            team: 2,
            requests: 7,
            vertices: 25,
            steps,
        }
    }

    fn steps() -> [Step; 3] {
        [
            Step {
                vertex: 5,
                primitive: Primitive::Hold,
                until: Interrupts::NONE,
                action: Action::None,
            },
            Step {
                vertex: 9,
                primitive: Primitive::FollowRoad,
                until: Interrupts::AT_INTERSECTION.and(Interrupts::GREEN_LIGHT),
                action: Action::None,
            },
            Step {
                vertex: 20,
                primitive: Primitive::EnterLot,
                until: Interrupts::AT_LOT.and(Interrupts::PARKED),
                action: Action::WaitAndLeave { request: 5, occurrence: 0, peers: PeerSet(0b10) },
            },
        ]
    }

    fn enc(h: &Header, s: &[Step]) -> Result<std::vec::Vec<u8>, EncodeError> {
        let mut buf = [0u8; 256];
        encode(h, s, &mut buf).map(<[u8]>::to_vec)
    }

    fn encoded() -> std::vec::Vec<u8> {
        enc(&header(3), &steps()).unwrap()
    }

    /// Golden bytes: a change here is a format change and needs a new
    /// FORMAT_VERSION (and docs/wire-format.md).
    #[test]
    fn golden_bytes() {
        let bytes = encoded();
        let expected: &[u8] = &[
            b'R', b'S', b'T', b'B', 1, 0, // magic, version 1
            0xef, 0xcd, 0xab, 0x89, 0x67, 0x45, 0x23, 0x01, // plan hash
            0, 2, 7, 0, 25, 0, 3, 0, // robot, team, requests, vertices, steps
            5, 0, 0, 0, // vertex 5, Hold, no interrupt, None
            9, 1, 0b11, 0, // vertex 9, FollowRoad, at_intersection AND green_light, None
            20, 6, 0b11000, 2, 5, 0,
            2, // vertex 20, EnterLot, at_lot AND parked, WaitAndLeave(5, 0, {1})
        ];
        assert_eq!(&bytes[..bytes.len() - 4], expected);
        let crc = CRC.checksum(expected).to_le_bytes();
        assert_eq!(&bytes[bytes.len() - 4..], &crc);
    }

    #[test]
    fn round_trip() {
        let bytes = encoded();
        let t = StrategyTable::from_bytes(&bytes).unwrap();
        assert_eq!(t.header(), &header(3));
        assert!(t.steps().eq(steps()));
        assert_eq!(t.check_owner(0x0123_4567_89ab_cdef, 0), Ok(()));
    }

    #[test]
    fn refuses_bad_tables() {
        let good = encoded();
        assert_eq!(StrategyTable::from_bytes(&[]), Err(TableError::Truncated));
        assert_eq!(StrategyTable::from_bytes(&good[..10]), Err(TableError::Truncated));
        let mut b = good.clone();
        b[0] = b'X';
        assert_eq!(StrategyTable::from_bytes(&b), Err(TableError::BadMagic));
        let mut b = good.clone();
        b[4] = 2;
        assert_eq!(StrategyTable::from_bytes(&b), Err(TableError::UnsupportedVersion(2)));
        let mut b = good.clone();
        b[HEADER_LEN] ^= 1;
        assert!(matches!(StrategyTable::from_bytes(&b), Err(TableError::BadCrc { .. })));
        // Every truncation is refused, never a panic.
        for n in 0..good.len() {
            assert!(StrategyTable::from_bytes(&good[..n]).is_err(), "length {n}");
        }
        let t = StrategyTable::from_bytes(&good).unwrap();
        assert!(matches!(t.check_owner(1, 0), Err(TableError::ForeignMission { .. })));
        assert_eq!(
            t.check_owner(0x0123_4567_89ab_cdef, 1),
            Err(TableError::ForeignRobot { expected: 1, found: 0 })
        );
    }

    /// Re-seals `content` with a valid CRC.
    fn seal(mut content: std::vec::Vec<u8>) -> std::vec::Vec<u8> {
        let crc = CRC.checksum(&content);
        content.extend_from_slice(&crc.to_le_bytes());
        content
    }

    #[test]
    fn refuses_bad_content_with_a_valid_crc() {
        let good = encoded();
        let content = good[..good.len() - 4].to_vec();
        // A vertex out of range.
        let mut c = content.clone();
        c[HEADER_LEN] = 30;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::BadStep { index: 0 }));
        // An unknown primitive.
        let mut c = content.clone();
        c[HEADER_LEN + 1] = 99;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::BadStep { index: 0 }));
        // An undefined interrupt bit.
        let mut c = content.clone();
        c[HEADER_LEN + 2] = 0x80;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::BadStep { index: 0 }));
        // A peer set naming the robot itself.
        let mut c = content.clone();
        let last = c.len() - 1;
        c[last] = 0b01;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::BadStep { index: 2 }));
        // More steps announced than present, or fewer.
        let mut c = content.clone();
        c[20] = 4;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::Truncated));
        let mut c = content.clone();
        c[20] = 2;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::TrailingBytes));
        // A robot outside its team.
        let mut c = content;
        c[14] = 2;
        assert_eq!(StrategyTable::from_bytes(&seal(c)), Err(TableError::BadHeader));
    }

    #[test]
    fn encode_refuses_what_decode_would() {
        let mut s = steps();
        s[0].vertex = 99;
        assert_eq!(enc(&header(3), &s), Err(EncodeError::Invalid));
        assert_eq!(enc(&header(2), &steps()), Err(EncodeError::Invalid));
        let mut small = [0u8; 30];
        assert_eq!(encode(&header(3), &steps(), &mut small), Err(EncodeError::BufferFull));
    }
}
