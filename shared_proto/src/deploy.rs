//! Deployment messages: what the base station and the car processes say to
//! each other over the network (zenoh) when a team is flashed, started and
//! watched. The key expressions they travel on, and the whole conversation,
//! are in `docs/deployment.md`.
//!
//! Every message is an [`Envelope`]: the hash of the mission file both sides
//! loaded (so two deployments on one network never mix, and a car of another
//! city refuses a table at once), and a [`Body`]. On the wire it is the
//! postcard encoding of the envelope followed by the CRC-32 (ISO-HDLC) of
//! those bytes, little-endian, like a wait-and-leave message, and then its
//! authentication (`crate::auth`): the station's signature on what the
//! station says, the car's identity signature on everything a car says. Decoding is allocation-free and borrows the strategy table
//! of a [`Body::Flash`] from the received bytes. Wait-and-leave messages
//! themselves are not wrapped: they travel as [`crate::sync::SyncMessage`]
//! bytes, which carry the plan's plan hash already, signed by their
//! sender's identity key for the run.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::table::{PeerSet, TableError};

/// One deployment message, with the mission file it belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Envelope<'a> {
    /// The hash of the mission file (see `mission_file_hash` in the base
    /// station): the car and the station must have loaded the same one.
    pub mission: u64,
    /// The message.
    #[serde(borrow)]
    pub body: Body<'a>,
}

/// What a message says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Body<'a> {
    /// Station to car, as the payload of a query on the car's `table` key:
    /// who are you? The car answers with [`Body::HelloReply`].
    Hello,
    /// Car to station: its robot index and its boot key.
    HelloReply(HelloReply),
    /// Station to car, as the payload of a query on the car's `table` key:
    /// run this table. The car answers with [`Body::FlashReply`].
    Flash {
        /// The robot index the station believes the car has.
        robot: u8,
        /// The run: a random number of the station's, fresh for each
        /// deployment, that every later control and light names.
        run: u64,
        /// The boot key of the car process this flash is for (from its
        /// [`HelloReply`]): another process, or a later one, refuses it.
        boot: [u8; 32],
        /// Where to pick the plan up, for a car that restarted mid-run;
        /// `None` for a fresh start (the car then waits for
        /// [`Control::Start`]).
        resume: Option<Resume>,
        /// The strategy table, as `compile` wrote it.
        table: &'a [u8],
        /// The team's public identity keys (`crate::auth::CarPublic`), 32
        /// bytes each, in robot order (length-prefixed): the car believes
        /// a peer's wait-and-leave frames only under that peer's key.
        identities: &'a [u8],
    },
    /// Car to station: the answer to a [`Body::Flash`].
    FlashReply(FlashReply),
    /// Station to every car.
    Control(Stamp, Control),
    /// Station to every car: the state of one intersection's lights.
    Light(Stamp, Light),
    /// Car to anyone: its current state (on change and periodically).
    Status(CarStatus),
    /// Car to anyone: something that happened, in order.
    Event(Event),
    /// Operator to station, on the station's key: give up on these robots
    /// and replan the rest of the task for the others
    /// (`rule-station replan OUTDIR --drop C3`). Signed with the station's
    /// key, like everything the station acts on; the stamp names the run
    /// and is later than the last one the station took.
    Replan(Stamp, ReplanRequest),
}

/// What an operator asks of the running station ([`Body::Replan`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ReplanRequest {
    /// The plan being run (a request for another plan is stale).
    pub plan: u64,
    /// The robots lost for good, as a mask of robot indices.
    pub drop: PeerSet,
}

/// A car's answer to [`Body::Hello`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HelloReply {
    /// Its robot index in its mission file.
    pub robot: u8,
    /// Its boot key: 32 random bytes drawn anew by each car process.
    pub boot: [u8; 32],
}

/// What makes a signed control or light fresh: its run, and its place in
/// the station's sequence (a car takes each key's messages in increasing
/// order only, so a recorded message replayed is dropped).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Stamp {
    /// The run of the flash.
    pub run: u64,
    /// Increasing over everything the station sends in the run.
    pub seq: u64,
}

/// Where a restarted car picks its plan up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Resume {
    /// The step to execute.
    pub step: u16,
    /// The vertex the car is at.
    pub vertex: u16,
    /// The car is already at the step's vertex: skip the motion, do the
    /// step's action (a service or a meeting).
    pub arrived: bool,
    /// The run's time scale (see [`Control::Start`]).
    pub time_scale_milli: u32,
    /// The run's traffic-light cycle and its start (see [`Control::Start`]):
    /// a resumed car follows the lights' rule on its own too when the
    /// station falls silent.
    pub light_cycle_ms: u32,
    /// When the lights' cycle began, Unix microseconds.
    pub lights_since_us: u64,
}

/// A car's answer to a flash.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FlashReply {
    /// The table is loaded.
    Accepted {
        /// The table's plan hash (mission and task): the plan's identity.
        plan: u64,
        /// Its number of steps.
        steps: u16,
    },
    /// The table is refused and will not run.
    Refused(Refusal),
}

/// Why a car refused a flash.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Refusal {
    /// The table itself is bad, or is another robot's.
    Table(TableError),
    /// The flash names another robot index than the car's.
    WrongRobot {
        /// The car's index in its mission file.
        mine: u8,
        /// The index in the flash.
        sent: u8,
    },
    /// The car is running another plan and cannot take a table now.
    Busy {
        /// The plan it runs.
        plan: u64,
        /// Its current step.
        step: u16,
    },
    /// A resume point outside the table or the city.
    BadResume,
    /// The flash is not a well-formed message (bad CRC, malformed, not a
    /// flash).
    Malformed,
    /// The flash belongs to another mission file.
    ForeignMissionFile {
        /// Its mission-file hash.
        found: u64,
    },
    /// Another car process of the same name is on the network (each would
    /// take the table): neither takes it.
    DuplicateName,
    /// The message is not signed by the car's station.
    Unauthenticated,
    /// The flash is for another process of this car (an earlier one, or a
    /// recording): the station must ask this one first.
    NotThisProcess,
    /// The car's board (its firmware on a microcontroller) refused the
    /// table over its link, or did not answer (`Storage`).
    Board(crate::link::FlashError),
    /// The flash's identity keys are not one key per robot of the team,
    /// or the one at this car's index is not this car's own (the station
    /// enrolled another key for it).
    Identities,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::Table(e) => write!(f, "{e}"),
            Refusal::WrongRobot { mine, sent } => {
                write!(f, "the flash is for robot {sent}, this car is robot {mine}")
            }
            Refusal::Busy { plan, step } => {
                write!(f, "busy running plan {plan:016x} at step {step}")
            }
            Refusal::BadResume => f.write_str("the resume point is outside the table or the city"),
            Refusal::Malformed => f.write_str("the flash is malformed or damaged"),
            Refusal::ForeignMissionFile { found } => write!(
                f,
                "the flash is for another mission file ({found:016x}); start the car with the station's mission.toml"
            ),
            Refusal::DuplicateName => {
                f.write_str("another car process of this name is on the network")
            }
            Refusal::Unauthenticated => f.write_str(
                "the flash is not signed by this car's station (start the car with the station's public key)",
            ),
            Refusal::NotThisProcess => {
                f.write_str("the flash is for another process of this car (a replay?)")
            }
            Refusal::Board(e) => write!(f, "the car's board refused the table: {e}"),
            Refusal::Identities => f.write_str(
                "the flash's identity keys do not name this car's own key (enroll it again: rule-station enroll)",
            ),
        }
    }
}

/// A command to the whole team.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Control {
    /// Start the plan (cars with another plan, or none, ignore it).
    Start {
        /// The plan to start.
        plan: u64,
        /// Simulated time runs this many thousandths as fast as the wall
        /// clock (1000: real time); cars refuse values outside
        /// [`TIME_SCALE_MILLI`].
        time_scale_milli: u32,
        /// The traffic-light cycle, in simulated milliseconds
        /// ([`light_east_west`]).
        light_cycle_ms: u32,
        /// When the lights' cycle began: wall-clock microseconds since the
        /// Unix epoch. With the cycle, this lets a car follow the lights on
        /// its own when the station falls silent.
        lights_since_us: u64,
    },
    /// Stop driving and give the plan up.
    Abort {
        /// The plan to abort.
        plan: u64,
    },
    /// Stop driving at once and wait for a new table: robots are lost for
    /// good and the station replans what is left of the task for the
    /// others (a car stopped so stands by, however it was started).
    Halt {
        /// The plan to stop.
        plan: u64,
    },
    /// Say your events of this run again from number `from`: the station
    /// heard later ones, or a status naming later ones, but not these (a
    /// link dropped while they were on it). Other cars ignore it.
    Resend {
        /// The plan the car runs.
        plan: u64,
        /// The car, by robot index.
        robot: u8,
        /// The first event number missing.
        from: u32,
    },
    /// The car processes whose liveliness the station sees (bit `i`:
    /// robot `i`), said on each change and every second while the plan
    /// runs. A car whose own link to a peer dropped takes the peer as
    /// still there when a later `Present` says so (the station reaches
    /// it), and hears the peer's wait-and-leave frames as the station
    /// passes them on.
    Present {
        /// The plan the team runs.
        plan: u64,
        /// The robots whose car process is on the network.
        alive: crate::table::PeerSet,
    },
    /// The station holds every event of the car up to its final one: a
    /// car whose plan ended says its status until it hears this (or its
    /// linger's bound passes), so that events lost on the way are asked
    /// for again while it is still there to say them. Other cars ignore it.
    Heard {
        /// The plan the car ran.
        plan: u64,
        /// The car, by robot index.
        robot: u8,
        /// The number of the first event the station has not taken.
        next: u32,
    },
}

/// The time scales a car accepts, in thousandths: 0.001 to 1000 times the
/// wall clock.
pub const TIME_SCALE_MILLI: core::ops::RangeInclusive<u32> = 1..=1_000_000;

/// The traffic-light cycles a car accepts, in simulated milliseconds.
pub const LIGHT_CYCLE_MS: core::ops::RangeInclusive<u32> = 100..=3_600_000;

/// The lights' rule, the station's and (when it falls silent) every car's:
/// at `sim_ms` simulated milliseconds into the cycle, whether the
/// intersection `vertex` is green along its east-west axis. Each
/// intersection has its own phase; each axis is green half of the cycle.
pub fn light_east_west(vertex: u16, sim_ms: u64, cycle_ms: u64) -> bool {
    let cycle = cycle_ms.max(2);
    (sim_ms.wrapping_add(light_phase(vertex, cycle))) % cycle < cycle / 2
}

/// How many simulated milliseconds after `sim_ms` the light of `vertex`
/// next changes ([`light_east_west`]), at least 1.
pub fn light_changes_in(vertex: u16, sim_ms: u64, cycle_ms: u64) -> u64 {
    let cycle = cycle_ms.max(2);
    let (half, x) = (cycle / 2, sim_ms.wrapping_add(light_phase(vertex, cycle)) % cycle);
    if x < half { half - x } else { cycle - x }
}

/// Where in its cycle the light of `vertex` starts.
fn light_phase(vertex: u16, cycle: u64) -> u64 {
    (u64::from(vertex).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 20) % cycle
}

/// The lights of one intersection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Light {
    /// The intersection, by vertex index.
    pub vertex: u16,
    /// Green for approaches along the east-west axis (else north-south).
    pub east_west: bool,
}

/// What a car is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// No table yet.
    Unflashed,
    /// A table is loaded; waiting for [`Control::Start`].
    Armed,
    /// Driving to the vertex of the step.
    Moving,
    /// Servicing a request alone.
    Serving,
    /// At a meeting of a shared request (waiting, servicing or leaving).
    Meeting,
    /// Every step is done.
    Done,
    /// The plan was aborted.
    Aborted,
    /// The car stopped its plan by itself: a pass came later than its
    /// fence (it was frozen or starved). It waits to be flashed again.
    Fenced,
    /// The station stopped the plan for a replan ([`Control::Halt`]); the
    /// car waits for its new table.
    Halted,
}

impl Phase {
    /// The phase's name, as every report spells it.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Unflashed => "unflashed",
            Phase::Armed => "armed",
            Phase::Moving => "moving",
            Phase::Serving => "serving",
            Phase::Meeting => "meeting",
            Phase::Done => "done",
            Phase::Aborted => "aborted",
            Phase::Fenced => "fenced",
            Phase::Halted => "halted",
        }
    }
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A car's state (the deployment's; `rule_station::synthesis::Status` is
/// a synthesis outcome).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CarStatus {
    /// Its robot index.
    pub robot: u8,
    /// The run of its flash (0 before a flash).
    pub run: u64,
    /// Its boot key's id (`crate::auth::boot_id`).
    pub boot: u64,
    /// The plan it runs (0 before a flash).
    pub plan: u64,
    /// What it does.
    pub phase: Phase,
    /// Its current step.
    pub step: u16,
    /// Steps in its table.
    pub steps: u16,
    /// The last vertex it reached.
    pub vertex: u16,
    /// At a meeting: the robots it has not heard from yet.
    pub waiting_on: PeerSet,
    /// The `seq` its process's next [`Event`] will carry: a status says
    /// what the car was after its events numbered below this, so a watcher
    /// that has seen an event numbered this or later holds a status older
    /// than what it knows (statuses and events travel apart).
    pub next_event: u32,
    /// The peers this car's own links no longer reach (their liveliness
    /// went from its view) while the station still sees them: their
    /// wait-and-leave frames reach it only through the station, which
    /// passes them on while it waits on them at a meeting.
    pub cut_off: PeerSet,
}

/// Something a car did. A car process numbers the events of each run from
/// 0 (a re-flash in the same run goes on with the numbers), so a watcher
/// of the run sees a gap when an event is lost, and asks for it again
/// ([`Control::Resend`]); the time lets a watcher order the events of
/// several cars of one machine (or of machines with synchronised clocks).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Event {
    /// Its robot index.
    pub robot: u8,
    /// The run of its flash.
    pub run: u64,
    /// Its boot key's id (`crate::auth::boot_id`).
    pub boot: u64,
    /// The event's number in this run of the car.
    pub seq: u32,
    /// Wall-clock time, microseconds since the Unix epoch.
    pub at_us: u64,
    /// What happened.
    pub kind: EventKind,
}

/// What happened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EventKind {
    /// The car started (or resumed) the plan at this step.
    Started {
        /// The step.
        step: u16,
    },
    /// The car reached the vertex of a step.
    Reached {
        /// The step.
        step: u16,
        /// The vertex.
        vertex: u16,
    },
    /// A service began.
    ServiceStart {
        /// The request.
        request: u16,
        /// Its occurrence, for a shared request.
        occurrence: Option<u16>,
    },
    /// A service ended.
    ServiceEnd {
        /// The request.
        request: u16,
    },
    /// A step overran the firmware's step timeout.
    StepTimeout {
        /// The step.
        step: u16,
        /// Its vertex.
        vertex: u16,
    },
    /// Every step is done.
    Done,
    /// The plan was aborted by the station.
    Aborted,
    /// The car gave the plan up on its own (its run limit passed).
    GaveUp {
        /// The step it was at.
        step: u16,
    },
}

/// Why received bytes were refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DecodeError {
    /// Fewer bytes than a message needs.
    Truncated,
    /// The CRC does not match.
    BadCrc,
    /// The bytes do not decode as a message, or leave bytes over.
    Malformed,
    /// A message of another mission file.
    ForeignMission {
        /// The receiver's plan hash.
        expected: u64,
        /// The message's.
        found: u64,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::Truncated => f.write_str("truncated message"),
            DecodeError::BadCrc => f.write_str("message with a bad CRC"),
            DecodeError::Malformed => f.write_str("malformed message"),
            DecodeError::ForeignMission { expected, found } => write!(
                f,
                "message of another mission file ({found:016x}, expected {expected:016x})"
            ),
        }
    }
}

impl core::error::Error for DecodeError {}

impl<'a> Envelope<'a> {
    /// Decodes a message and checks that it belongs to mission file `mission`.
    ///
    /// # Errors
    /// Too short, a bad CRC, bytes that are not exactly one message, or a
    /// message of another mission file.
    ///
    /// # Panics
    /// Never, on any input.
    pub fn decode(bytes: &'a [u8], mission: u64) -> Result<Envelope<'a>, DecodeError> {
        let env: Envelope<'a> = crate::sealed::unseal(bytes).map_err(DecodeError::from)?;
        if env.mission != mission {
            return Err(DecodeError::ForeignMission { expected: mission, found: env.mission });
        }
        Ok(env)
    }

    /// Encodes the message into `buf` and returns the bytes written.
    ///
    /// # Errors
    /// `buf` is too short.
    pub fn encode<'b>(&self, buf: &'b mut [u8]) -> Result<&'b [u8], DecodeError> {
        crate::sealed::seal(self, buf).map_err(DecodeError::from)
    }

    /// Encodes the message into a new vector.
    #[cfg(feature = "alloc")]
    pub fn to_vec(&self) -> alloc::vec::Vec<u8> {
        crate::sealed::seal_vec(self)
    }
}

impl From<crate::sealed::Unsealed> for DecodeError {
    fn from(e: crate::sealed::Unsealed) -> Self {
        match e {
            crate::sealed::Unsealed::Truncated => DecodeError::Truncated,
            crate::sealed::Unsealed::BadCrc => DecodeError::BadCrc,
            crate::sealed::Unsealed::Malformed => DecodeError::Malformed,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::table::CRC;

    /// The next change of a light, against stepping its colour one
    /// simulated millisecond at a time.
    #[test]
    fn a_light_changes_when_light_changes_in_says() {
        for (v, cycle) in [(0u16, 2u64), (3, 60_000), (17, 7), (250, 1000), (9, 3)] {
            for t in (0..3 * cycle).step_by((cycle / 50).max(1) as usize) {
                let k = light_changes_in(v, t, cycle);
                let now = light_east_west(v, t, cycle);
                assert!(k >= 1);
                assert!((1..k).all(|d| light_east_west(v, t + d, cycle) == now), "{v} {t} {cycle}");
                assert_ne!(light_east_west(v, t + k, cycle), now, "{v} {t} {cycle}: {k}");
            }
        }
    }

    fn flash(table: &[u8]) -> Envelope<'_> {
        Envelope {
            mission: 0xfeed_f00d,
            body: Body::Flash {
                robot: 1,
                run: 2,
                boot: [3; 32],
                resume: Some(Resume {
                    step: 3,
                    vertex: 7,
                    arrived: true,
                    time_scale_milli: 1000,
                    light_cycle_ms: 8000,
                    lights_since_us: 5,
                }),
                table,
                identities: &[4; 32],
            },
        }
    }

    #[test]
    fn round_trip_and_golden_bytes() {
        let table = [0x52, 0x53, 0x54, 0x42];
        let bytes = flash(&table).to_vec();
        assert_eq!(
            &bytes[..bytes.len() - 4],
            &[
                0x8d, 0xe0, 0xb7, 0xf7, 0x0f, // mission varint
                2,    // Body::Flash
                1,    // robot
                2,    // run
                3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, // boot key
                3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, //
                1, 3, 7, 1, 0xe8, 0x07, // Some(Resume { 3, 7, true, 1000,
                0xc0, 0x3e, 5, //                       8000, 5 })
                4, 0x52, 0x53, 0x54, 0x42, // table, length-prefixed
                32,   // the team's identity keys, length-prefixed
                4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, //
                4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, //
            ]
        );
        assert_eq!(Envelope::decode(&bytes, 0xfeed_f00d), Ok(flash(&table)));
        let mut buf = [0u8; 160];
        assert_eq!(flash(&table).encode(&mut buf).unwrap(), &bytes[..]);
    }

    #[test]
    fn refuses_damage_and_foreign_missions() {
        let table = [1, 2, 3];
        let bytes = flash(&table).to_vec();
        for n in 0..bytes.len() {
            assert!(Envelope::decode(&bytes[..n], 0xfeed_f00d).is_err());
        }
        let mut b = bytes.clone();
        b[6] ^= 1;
        assert_eq!(Envelope::decode(&b, 0xfeed_f00d), Err(DecodeError::BadCrc));
        assert_eq!(
            Envelope::decode(&bytes, 1),
            Err(DecodeError::ForeignMission { expected: 1, found: 0xfeed_f00d })
        );
        let mut b = bytes[..bytes.len() - 4].to_vec();
        b.push(0);
        let crc = CRC.checksum(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(Envelope::decode(&b, 0xfeed_f00d), Err(DecodeError::Malformed));
        assert!(flash(&table).encode(&mut [0u8; 6]).is_err());
    }

    #[test]
    fn every_body_round_trips() {
        let bodies = [
            Body::FlashReply(FlashReply::Accepted { plan: 9, steps: 12 }),
            Body::FlashReply(FlashReply::Refused(Refusal::Table(TableError::BadMagic))),
            Body::FlashReply(FlashReply::Refused(Refusal::Busy { plan: 3, step: 4 })),
            Body::FlashReply(FlashReply::Refused(Refusal::DuplicateName)),
            Body::Hello,
            Body::HelloReply(HelloReply { robot: 3, boot: [9; 32] }),
            Body::Control(
                Stamp { run: 1, seq: 2 },
                Control::Start {
                    plan: 5,
                    time_scale_milli: 20_000,
                    light_cycle_ms: 8000,
                    lights_since_us: 1_765_000_000_000_000,
                },
            ),
            Body::Control(Stamp { run: 1, seq: 3 }, Control::Abort { plan: 5 }),
            Body::Control(Stamp { run: 1, seq: 5 }, Control::Resend { plan: 5, robot: 1, from: 7 }),
            Body::Control(
                Stamp { run: 1, seq: 6 },
                Control::Present { plan: 5, alive: crate::table::PeerSet(0b101) },
            ),
            Body::Light(Stamp { run: 1, seq: 4 }, Light { vertex: 3, east_west: true }),
            Body::Status(CarStatus {
                robot: 2,
                run: 1,
                boot: 99,
                plan: 5,
                phase: Phase::Meeting,
                step: 4,
                steps: 9,
                vertex: 11,
                next_event: 6,
                cut_off: PeerSet(0b100),
                waiting_on: PeerSet(0b10),
            }),
            Body::Event(Event {
                robot: 0,
                run: 1,
                boot: 99,
                seq: 17,
                at_us: 1_765_000_000_000_000,
                kind: EventKind::ServiceStart { request: 2, occurrence: Some(1) },
            }),
        ];
        for body in bodies {
            let env = Envelope { mission: 42, body };
            assert_eq!(Envelope::decode(&env.to_vec(), 42), Ok(env));
        }
    }
}
