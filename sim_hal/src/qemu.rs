//! Hardware in the loop: a car whose firmware runs on an emulated Cortex-M4F
//! (QEMU `mps2-an386`), attached to the simulated world through its UART0.
//!
//! QEMU's UART0 is a TCP chardev client of the bridge's listener on
//! 127.0.0.1 (the bridge binds the port and keeps it); once connected, the
//! bridge reads the firmware's boot report (`Hello`, `NoTable` or
//! `Refused`). It can then ask the board who it is and flash it over the
//! link ([`QemuCar::flash`]), and it drives it in lockstep with the world:
//! each tick it forwards the car's sensor interrupts and received radio
//! frames and collects the firmware's commands, broadcasts and reports
//! until `Idle` (`shared_proto::link`). Ticks in which nothing happens to
//! the car and no timer of the firmware is due are not sent at all.
//!
//! QEMU's loader puts either a whole slot in the board's flash at boot
//! ([`Boot::Slot`], a board flashed in the factory) or only its identity
//! ([`Boot::Identity`], a board that takes its tables over the link). A
//! reset of the board (`Down::Reset`) keeps what was flashed over the link.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration as StdDuration, Instant as StdInstant};

use robot_fw::Sensor;
use robot_fw::flash::Owner;
use shared_proto::deploy::Phase;
use shared_proto::link::{
    self, CHUNK_ALIGN, Down, FlashError, FlashHeader, Identity, MAX_CHUNK, MAX_FRAME, Timings, Up,
};
use shared_proto::table::CRC;

use crate::car::{CarIo, DriveCommand, Report};

/// Where the firmware image is and how to run QEMU.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct QemuOptions {
    /// The firmware ELF (`firmware/target/thumbv7em-none-eabihf/release/rule-board`).
    pub firmware: PathBuf,
    /// The QEMU binary.
    pub qemu: PathBuf,
    /// Extra QEMU arguments (tracing, for instance).
    pub extra: Vec<String>,
}

/// The address of the car's first flash slot in the image's memory map
/// (the second follows at `SLOT_ADDRESS + SLOT_SIZE`).
pub const SLOT_ADDRESS: u32 = 0x0010_0000;

/// The size of one slot.
pub const SLOT_SIZE: u32 = 32 * 1024;

/// The address of the board's identity block.
pub const IDENTITY_ADDRESS: u32 = 0x0011_0000;

/// The identity of robot `robot`'s board in the world `spec`, for the
/// mission file of hash `mission`.
pub fn owner(spec: &crate::spec::WorldSpec, robot: u8, mission: u64) -> Owner {
    Owner {
        robot,
        team: u8::try_from(spec.cars.len()).unwrap_or(u8::MAX),
        requests: u16::try_from(spec.requests.len()).unwrap_or(u16::MAX),
        vertices: u16::try_from(spec.vertices.len()).unwrap_or(u16::MAX),
        mission,
    }
}

/// What QEMU's loader puts in the board's flash at boot.
#[derive(Clone, Copy, Debug)]
pub enum Boot<'a> {
    /// A whole slot (identity by its robot, and table), at [`SLOT_ADDRESS`].
    Slot(&'a [u8]),
    /// An identity block only: the board takes its tables over the link.
    Identity(Owner),
}

/// The QEMU arguments that run `firmware` with `image` loaded at `address`
/// ([`SLOT_ADDRESS`] for a slot, [`IDENTITY_ADDRESS`] for an identity), UART0
/// on `uart` (a chardev spec, or `None` for no UART).
pub fn qemu_args(firmware: &Path, image: &Path, address: u32, uart: Option<&str>) -> Vec<String> {
    let mut a: Vec<String> = [
        "-cpu",
        "cortex-m4",
        "-machine",
        "mps2-an386",
        "-nographic",
        "-monitor",
        "none",
        "-semihosting-config",
        "enable=on,target=native",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    match uart {
        Some(chardev) => {
            a.extend(["-chardev".into(), chardev.into(), "-serial".into(), "chardev:u0".into()]);
        }
        None => a.extend(["-serial".into(), "null".into()]),
    }
    a.extend([
        "-device".into(),
        format!("loader,file={},addr={address:#010x}", image.display()),
        "-kernel".into(),
        firmware.display().to_string(),
    ]);
    a
}

/// The link's form of an executor's timings.
pub fn timings(c: &robot_fw::Config) -> Timings {
    let ms = |d: robot_fw::time::Duration| u32::try_from(d.total_millis()).unwrap_or(u32::MAX);
    Timings {
        service_ms: ms(c.service),
        rebroadcast_ms: ms(c.rebroadcast),
        linger_ms: ms(c.linger),
        step_timeout_ms: ms(c.step_timeout),
    }
}

/// A failure of the emulated car.
#[derive(Debug)]
pub enum QemuError {
    /// QEMU could not be started or reached.
    Launch(String),
    /// The firmware refused its table; `console` is what it printed.
    Refused {
        /// What the firmware said over the UART.
        reason: String,
        /// Its semihosting console.
        console: String,
    },
    /// The link broke or the firmware stopped answering.
    Link(String),
    /// The board refused a flash; the table in force is unchanged.
    Flash(FlashError),
}

impl std::fmt::Display for QemuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            QemuError::Launch(m) => write!(f, "cannot run the emulated car: {m}"),
            QemuError::Refused { reason, console } => {
                write!(
                    f,
                    "the emulated car refused its table: {reason}; console: {}",
                    console.trim()
                )
            }
            QemuError::Link(m) => write!(f, "link to the emulated car: {m}"),
            QemuError::Flash(e) => write!(f, "the board refused the flash: {e}"),
        }
    }
}

impl std::error::Error for QemuError {}

/// What the board said when it booted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Booted {
    /// A valid table is in force: robot, plan hash, steps.
    Table(u8, u64, u16),
    /// No table.
    NoTable,
    /// The table in its flash was refused.
    Refused(shared_proto::table::TableError),
}

/// Where the board's strategy is, as it said after its last pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardAt {
    /// The step (`u16::MAX` once done).
    pub step: u16,
    /// The phase.
    pub phase: Phase,
    /// Waiting at a meeting.
    pub waiting: bool,
}

/// The board's answer to one frame of the flash protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlashAnswer {
    /// Taken: the next offset expected.
    Ack(u32),
    /// Checked and committed.
    Flashed {
        /// The plan hash.
        plan: u64,
        /// Its steps.
        steps: u16,
        /// The slot's sequence number.
        seq: u16,
    },
    /// Refused; the transfer is over.
    Refused(FlashError),
}

/// What one flash over the link cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlashStats {
    /// Frames sent and received.
    pub frames: u32,
    /// Bytes on the wire, both ways (frames with their terminators).
    pub bytes: u64,
    /// Wall time, in microseconds (QEMU's UART is not paced).
    pub wall_us: u64,
}

impl FlashStats {
    /// The time the bytes take on a UART at `baud` (8N1: 10 bits a byte),
    /// in seconds. With one frame answered before the next is sent, the
    /// link's latency adds per frame; at these speeds the bits dominate.
    pub fn seconds_at(&self, baud: u32) -> f64 {
        self.bytes as f64 * 10.0 / f64::from(baud)
    }
}

/// The chunk size a flash uses unless told otherwise.
pub const DEFAULT_CHUNK: usize = MAX_CHUNK;

/// What a first flash of `table` over the link takes in chunks of `chunk`
/// bytes: the frames and bytes both ways, the board's answers included,
/// computed from the frames' encodings (what [`QemuCar::flash`] measures;
/// `wall_us` 0).
pub fn flash_cost(robot: u8, mission: u64, table: &[u8], chunk: usize) -> FlashStats {
    let t = Transfer::new(robot, mission, table, chunk);
    let steps = t.steps;
    let answer = |m: &Down<'_>| match *m {
        Down::FlashBegin(_) => frame_len(&Up::FlashAck { next: 0 }),
        Down::FlashChunk { offset, data } => {
            frame_len(&Up::FlashAck { next: offset + data.len() as u32 })
        }
        _ => frame_len(&Up::Flashed { plan: t.header.plan, steps, seq: 0 }),
    };
    let mut stats = FlashStats { frames: 0, bytes: 0, wall_us: 0 };
    for m in t.frames() {
        stats.frames += 2;
        stats.bytes += frame_len(&m) + answer(&m);
    }
    stats
}

/// The length of `msg`'s frame, terminator included.
fn frame_len<T: serde::Serialize>(msg: &T) -> u64 {
    let mut buf = [0u8; MAX_FRAME];
    link::encode(msg, &mut buf).map_or(0, |f| f.len() as u64)
}

/// One flash of a table: what the host declares, and the frames it sends
/// (`FlashBegin`, the chunks in order, `FlashEnd`), for
/// [`QemuCar::flash`] to send and [`flash_cost`] to count.
struct Transfer<'t> {
    header: FlashHeader,
    /// The table's steps, as its header says (0 for no table).
    steps: u16,
    table: &'t [u8],
    /// At most [`MAX_CHUNK`], a multiple of [`CHUNK_ALIGN`].
    chunk: usize,
}

impl<'t> Transfer<'t> {
    fn new(robot: u8, mission: u64, table: &'t [u8], chunk: usize) -> Transfer<'t> {
        let (plan, steps) = shared_proto::table::StrategyTable::from_bytes(table)
            .map_or((0, 0), |t| (t.header().plan_hash, t.header().steps));
        // A length past u32 is past any slot: the board refuses it at once.
        let len = u32::try_from(table.len()).unwrap_or(u32::MAX);
        Transfer {
            header: FlashHeader { robot, mission, plan, len, crc: CRC.checksum(table) },
            steps,
            table,
            chunk: (chunk.min(MAX_CHUNK) / CHUNK_ALIGN).max(1) * CHUNK_ALIGN,
        }
    }

    fn frames(&self) -> impl Iterator<Item = Down<'t>> + '_ {
        let chunks = self
            .table
            .chunks(self.chunk)
            .enumerate()
            .map(|(k, data)| Down::FlashChunk { offset: (k * self.chunk) as u32, data });
        std::iter::once(Down::FlashBegin(self.header)).chain(chunks).chain([Down::FlashEnd])
    }
}

/// A car whose firmware runs in QEMU.
#[derive(Debug)]
pub struct QemuCar {
    child: Child,
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    next_ms: Option<u64>,
    done: bool,
    /// What the board said at its last boot, or the table its last flash
    /// (by [`QemuCar::flash`]) put in force.
    pub booted: Booted,
    /// Where its strategy is, after the last tick.
    pub at: Option<BoardAt>,
    /// The console (semihosting) output so far.
    console: Arc<Mutex<String>>,
    /// The threads that read it.
    drains: Vec<std::thread::JoinHandle<()>>,
    /// Stack peak and size and run-loop passes, reported at shutdown.
    pub memory: Option<(u32, u32, u32)>,
    /// Frames exchanged, both ways.
    pub frames: u64,
    /// What its last flash by [`QemuCar::flash`] cost.
    pub flash_stats: Option<FlashStats>,
    _slot: tempfile_path::TempPath,
}

mod tempfile_path {
    //! A file removed on drop.
    use std::path::PathBuf;

    #[derive(Debug)]
    pub struct TempPath(pub PathBuf);

    impl Drop for TempPath {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

impl Drop for QemuCar {
    fn drop(&mut self) {
        self.kill();
    }
}

/// QEMU, under a watcher shell that kills it when its standard input
/// closes: when this process drops the pipe, or dies however it dies (even
/// SIGKILL), the board goes with it instead of running on, orphaned. The
/// shell ends with QEMU, with its status, so a QEMU that exits by itself is
/// seen at once. The child is the shell; QEMU and the pipe's reader are
/// its children.
fn spawn_watched(qemu: &Path, args: &[String]) -> std::io::Result<Child> {
    const WATCH: &str = r#"exec 3<&0
"$0" "$@" 3<&- </dev/null & q=$!
{ read -r _ <&3; kill -KILL "$q" 2>/dev/null; } & w=$!
wait "$q"; s=$?; kill "$w" 2>/dev/null; exit "$s""#;
    Command::new("sh")
        .arg("-c")
        .arg(WATCH)
        .arg(qemu)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
}

/// Ends a watched QEMU ([`spawn_watched`]): its watcher's pipe closes, the
/// watcher kills QEMU and exits.
fn end_watched(child: &mut Child) {
    drop(child.stdin.take());
    let _ = child.wait();
}

/// Reads `pipe` to its end into `into`, on a thread of its own: a pipe
/// nobody reads holds 64 KiB, after which QEMU would block on its console.
/// The thread ends when QEMU and its watcher have both ended.
fn drain(
    mut pipe: impl Read + Send + 'static,
    into: Arc<Mutex<String>>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = pipe.read(&mut buf) {
            if n == 0 {
                break;
            }
            if let Ok(mut c) = into.lock() {
                c.push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        }
    })
}

impl QemuCar {
    /// Boots the firmware with `boot` in its flash and reads its boot
    /// report. With [`Boot::Slot`] the slot's table must be valid.
    ///
    /// # Errors
    /// QEMU cannot be started or reached, or (with a slot) the firmware
    /// refuses its table.
    pub fn launch(options: &QemuOptions, boot: Boot<'_>, tag: &str) -> Result<QemuCar, QemuError> {
        if !options.firmware.exists() {
            return Err(QemuError::Launch(format!(
                "no firmware image at {} (build it: see firmware/README.md)",
                options.firmware.display()
            )));
        }
        let (bytes, address) = match boot {
            Boot::Slot(b) => (b.to_vec(), SLOT_ADDRESS),
            Boot::Identity(o) => (o.to_bytes().to_vec(), IDENTITY_ADDRESS),
        };
        let path = std::env::temp_dir().join(format!("rule-slot-{}-{tag}.bin", std::process::id()));
        std::fs::write(&path, bytes).map_err(|e| QemuError::Launch(e.to_string()))?;
        let slot_file = tempfile_path::TempPath(path.clone());
        // The bridge listens and QEMU connects to it (a client chardev):
        // the port stays ours from the bind to the connection, so two
        // boards started at once never race for one port.
        let launch = |e: std::io::Error| QemuError::Launch(e.to_string());
        let listener = TcpListener::bind("127.0.0.1:0").map_err(launch)?;
        let port = listener.local_addr().map_err(launch)?.port();
        listener.set_nonblocking(true).map_err(launch)?;
        let chardev = format!("socket,id=u0,host=127.0.0.1,port={port},server=off,nodelay=on");
        let mut args = qemu_args(&options.firmware, &path, address, Some(&chardev));
        args.extend(options.extra.iter().cloned());
        let mut child = spawn_watched(&options.qemu, &args)
            .map_err(|e| QemuError::Launch(format!("{}: {e}", options.qemu.display())))?;
        let console = Arc::new(Mutex::new(String::new()));
        let drains: Vec<_> = [
            child.stdout.take().map(|p| drain(p, console.clone())),
            child.stderr.take().map(|p| drain(p, console.clone())),
        ]
        .into_iter()
        .flatten()
        .collect();
        let deadline = StdInstant::now() + StdDuration::from_secs(20);
        let stream = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Ok(Some(status)) = child.try_wait() {
                        // QEMU has ended with its watcher: all it said is read.
                        drains.into_iter().for_each(|d| drop(d.join()));
                        let err = console.lock().map(|c| c.clone()).unwrap_or_default();
                        return Err(QemuError::Launch(format!(
                            "QEMU exited ({status}): {}",
                            err.trim()
                        )));
                    }
                    if StdInstant::now() > deadline {
                        end_watched(&mut child);
                        return Err(QemuError::Launch(format!(
                            "QEMU did not connect its UART to 127.0.0.1:{port} within 20 s"
                        )));
                    }
                    std::thread::sleep(StdDuration::from_millis(20));
                }
                Err(e) => {
                    end_watched(&mut child);
                    return Err(launch(e));
                }
            }
        };
        stream.set_nonblocking(false).map_err(|e| QemuError::Link(e.to_string()))?;
        let timeout = Some(StdDuration::from_secs(20));
        stream.set_read_timeout(timeout).map_err(|e| QemuError::Link(e.to_string()))?;
        stream.set_nodelay(true).map_err(|e| QemuError::Link(e.to_string()))?;
        let writer = stream.try_clone().map_err(|e| QemuError::Link(e.to_string()))?;
        let mut car = QemuCar {
            child,
            reader: BufReader::new(stream),
            writer,
            next_ms: Some(0),
            done: false,
            booted: Booted::NoTable,
            at: None,
            console,
            drains,
            memory: None,
            frames: 0,
            flash_stats: None,
            _slot: slot_file,
        };
        car.read_boot()?;
        if matches!(boot, Boot::Slot(_)) {
            match car.booted {
                Booted::Table(..) => {}
                Booted::NoTable => {
                    return Err(car.refused("no strategy table in the flash slot".into()));
                }
                Booted::Refused(e) => return Err(car.refused(e.to_string())),
            }
        }
        Ok(car)
    }

    /// Reads the board's boot report.
    fn read_boot(&mut self) -> Result<(), QemuError> {
        let mut buf = Vec::new();
        self.read_frame(&mut buf)?;
        self.booted = match link::decode::<Up<'_>>(&mut buf) {
            Ok(Up::Hello { robot, mission, steps }) => Booted::Table(robot, mission, steps),
            Ok(Up::NoTable) => Booted::NoTable,
            Ok(Up::Refused(e)) => Booted::Refused(e),
            other => return Err(QemuError::Link(format!("expected a boot report, got {other:?}"))),
        };
        self.next_ms = Some(0);
        self.done = false;
        self.at = None;
        Ok(())
    }

    /// What the board printed on its console so far.
    pub fn console(&self) -> String {
        self.console.lock().map(|c| c.clone()).unwrap_or_default()
    }

    /// A refusal at boot, with the console: QEMU is stopped.
    fn refused(&mut self, reason: String) -> QemuError {
        self.kill();
        QemuError::Refused { reason, console: self.console() }
    }

    fn read_frame(&mut self, buf: &mut Vec<u8>) -> Result<(), QemuError> {
        buf.clear();
        self.reader.read_until(0, buf).map_err(|e| QemuError::Link(e.to_string()))?;
        if buf.last() != Some(&0) {
            return Err(QemuError::Link("the firmware closed its UART".into()));
        }
        self.frames += 1;
        Ok(())
    }

    fn send(&mut self, msg: &Down<'_>) -> Result<u64, QemuError> {
        let mut buf = [0u8; MAX_FRAME];
        let frame = link::encode(msg, &mut buf).map_err(|e| QemuError::Link(e.to_string()))?;
        self.frames += 1;
        self.writer.write_all(frame).map_err(|e| QemuError::Link(e.to_string()))?;
        Ok(frame.len() as u64)
    }

    /// Writes raw bytes on the board's UART (to test what it does with
    /// frames that are not a host's).
    ///
    /// # Errors
    /// The link broke.
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(), QemuError> {
        self.writer.write_all(bytes).map_err(|e| QemuError::Link(e.to_string()))
    }

    /// Sends one message and reads the one frame that answers it: its
    /// message, and the bytes both ways.
    fn ask(&mut self, msg: &Down<'_>, buf: &mut Vec<u8>) -> Result<u64, QemuError> {
        let sent = self.send(msg)?;
        self.read_frame(buf)?;
        Ok(sent + buf.len() as u64)
    }

    /// Asks the board who it is.
    ///
    /// # Errors
    /// The link broke, or the answer is not an identity.
    pub fn who(&mut self) -> Result<Identity, QemuError> {
        let mut buf = Vec::new();
        self.ask(&Down::Who, &mut buf)?;
        match link::decode::<Up<'_>>(&mut buf) {
            Ok(Up::Identity(id)) => Ok(id),
            other => Err(QemuError::Link(format!("expected an identity, got {other:?}"))),
        }
    }

    /// Flashes `table` over the link in chunks of `chunk` bytes (at most
    /// [`MAX_CHUNK`], rounded down to [`CHUNK_ALIGN`]), for robot `robot`
    /// of the mission file `mission`: the board checks it whole and commits
    /// it, or refuses it and keeps its table.
    ///
    /// # Errors
    /// [`QemuError::Flash`] with the board's reason, or a broken link.
    pub fn flash(
        &mut self,
        robot: u8,
        mission: u64,
        table: &[u8],
        chunk: usize,
    ) -> Result<FlashStats, QemuError> {
        let started = StdInstant::now();
        let mut stats = FlashStats { frames: 0, bytes: 0, wall_us: 0 };
        let mut flashed = None;
        for msg in Transfer::new(robot, mission, table, chunk).frames() {
            let (answer, bytes) = self.flash_frame(&msg)?;
            stats.bytes += bytes;
            stats.frames += 2;
            match answer {
                FlashAnswer::Ack(_) => {}
                FlashAnswer::Flashed { plan, steps, .. } => flashed = Some((plan, steps)),
                FlashAnswer::Refused(e) => return Err(QemuError::Flash(e)),
            }
        }
        let (plan, steps) =
            flashed.ok_or_else(|| QemuError::Link("no answer to the end of the flash".into()))?;
        self.booted = Booted::Table(robot, plan, steps);
        stats.wall_us = started.elapsed().as_micros() as u64;
        self.flash_stats = Some(stats);
        Ok(stats)
    }

    /// Sends one frame of the flash protocol and reads the board's answer
    /// (and the bytes both ways): the pieces of [`QemuCar::flash`], for
    /// tests that send them out of order.
    ///
    /// # Errors
    /// The link broke, or the answer is not the flash protocol's.
    pub fn flash_frame(&mut self, msg: &Down<'_>) -> Result<(FlashAnswer, u64), QemuError> {
        let mut buf = Vec::new();
        let bytes = self.ask(msg, &mut buf)?;
        let answer = match link::decode::<Up<'_>>(&mut buf) {
            Ok(Up::FlashAck { next }) => FlashAnswer::Ack(next),
            Ok(Up::Flashed { plan, steps, seq }) => FlashAnswer::Flashed { plan, steps, seq },
            Ok(Up::FlashRefused(e)) => FlashAnswer::Refused(e),
            other => {
                return Err(QemuError::Link(format!("expected a flash answer, got {other:?}")));
            }
        };
        Ok((answer, bytes))
    }

    /// Sets the executor's timings for the next start.
    ///
    /// # Errors
    /// The link broke.
    pub fn configure(&mut self, t: Timings) -> Result<(), QemuError> {
        self.send(&Down::Configure(t)).map(drop)
    }

    /// Starts the strategy.
    ///
    /// # Errors
    /// The link broke.
    pub fn start(&mut self) -> Result<(), QemuError> {
        self.done = false;
        self.next_ms = Some(0);
        self.at = None;
        // The strategy's time starts at 0, whatever the last run's was.
        self.send(&Down::Tick { now_ms: 0 })?;
        self.send(&Down::Start).map(drop)
    }

    /// Resumes the strategy at `step` (`arrived`: the car already at its
    /// vertex).
    ///
    /// # Errors
    /// The link broke.
    pub fn resume(&mut self, step: u16, arrived: bool) -> Result<(), QemuError> {
        self.done = false;
        self.next_ms = Some(0);
        self.at = None;
        self.send(&Down::Tick { now_ms: 0 })?;
        self.send(&Down::Resume { step, arrived }).map(drop)
    }

    /// Tells the board which robots are lost for good.
    ///
    /// # Errors
    /// The link broke.
    pub fn set_absent(&mut self, mask: u64) -> Result<(), QemuError> {
        self.send(&Down::Absent(mask)).map(drop)
    }

    /// Halts the strategy (outputs of a start not yet read are dropped).
    ///
    /// # Errors
    /// The link broke.
    pub fn halt(&mut self) -> Result<(), QemuError> {
        self.send(&Down::Halt)?;
        let mut buf = Vec::new();
        loop {
            self.read_frame(&mut buf)?;
            if let Ok(Up::Halted) = link::decode::<Up<'_>>(&mut buf) {
                self.at = None;
                return Ok(());
            }
        }
    }

    /// Resets the board, as its reset pin would, and reads its boot report.
    ///
    /// # Errors
    /// The link broke.
    pub fn reset(&mut self) -> Result<Booted, QemuError> {
        self.send(&Down::Reset)?;
        self.read_boot()?;
        Ok(self.booted)
    }

    /// Ends QEMU at once, as a board that loses power (the link breaks),
    /// and reads the rest of its console.
    pub fn kill(&mut self) {
        end_watched(&mut self.child);
        self.drains.drain(..).for_each(|d| drop(d.join()));
    }

    /// `true` once the firmware reported its strategy done.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// One tick at `io.now`: forwards the car's inputs, collects its outputs
    /// into `io`; returns the radio frames the firmware refused so far.
    ///
    /// # Errors
    /// The link broke or the firmware stopped answering.
    pub fn tick(&mut self, io: &mut CarIo) -> Result<u32, QemuError> {
        let now = io.now.total_millis();
        let due = self.next_ms.is_some_and(|t| t <= now);
        if io.sensors.is_empty() && io.inbox.is_empty() && !due {
            return Ok(0);
        }
        let sensors: Vec<u8> = io.sensors.drain(..).map(Sensor::code).collect();
        let frames: Vec<Vec<u8>> = io.inbox.drain(..).collect();
        self.send(&Down::Tick { now_ms: now })?;
        for s in sensors {
            self.send(&Down::Sensor(s))?;
        }
        for f in &frames {
            self.send(&Down::Radio(f))?;
        }
        self.send(&Down::EndOfTick)?;
        let mut buf = Vec::new();
        loop {
            self.read_frame(&mut buf)?;
            let msg =
                link::decode::<Up<'_>>(&mut buf).map_err(|e| QemuError::Link(e.to_string()))?;
            match msg {
                Up::Drive { primitive, vertex } => {
                    io.commands.push(DriveCommand::Run(primitive, vertex))
                }
                Up::Stop => io.commands.push(DriveCommand::Stop),
                Up::Broadcast(b) => io.outbox.push(b.to_vec()),
                Up::ServiceStart { request, occurrence } => {
                    io.reports.push(Report::Begin(request, occurrence))
                }
                Up::ServiceEnd { request } => io.reports.push(Report::End(request)),
                Up::Progress { step, vertex } => io.reports.push(Report::Progress(step, vertex)),
                Up::Waiting { request, occurrence, missing } => {
                    io.reports.push(Report::Waiting(request, occurrence, missing));
                }
                Up::StepTimeout { step, vertex } => {
                    io.reports.push(Report::Fault(robot_fw::Fault::StepTimeout { step, vertex }));
                }
                Up::At { step, phase, waiting } => self.at = Some(BoardAt { step, phase, waiting }),
                Up::Idle { done, bad_frames, next_ms } => {
                    self.done = done;
                    self.next_ms = next_ms;
                    return Ok(bad_frames);
                }
                Up::Halted => return Err(QemuError::Link("the board has no table to run".into())),
                other => return Err(QemuError::Link(format!("unexpected frame {other:?}"))),
            }
        }
    }

    /// Ends the run: the firmware reports its memory use and exits.
    ///
    /// # Errors
    /// The link broke.
    pub fn shutdown(&mut self) -> Result<(), QemuError> {
        self.send(&Down::Shutdown)?;
        let mut buf = Vec::new();
        loop {
            self.read_frame(&mut buf)?;
            if let Ok(Up::Memory { stack_peak, stack_size, passes }) =
                link::decode::<Up<'_>>(&mut buf)
            {
                self.memory = Some((stack_peak, stack_size, passes));
                break;
            }
        }
        // The firmware exits: its UART closes (or the read times out).
        while self.read_frame(&mut buf).is_ok() {}
        self.kill();
        Ok(())
    }
}

/// A car's board as its car process keeps it: launched with the car's
/// identity, and launched again, fresh, when it is lost.
#[derive(Debug)]
pub struct Board {
    options: QemuOptions,
    owner: Owner,
    tag: String,
    car: Option<QemuCar>,
    /// How many times the board was launched.
    pub launches: u32,
    /// Who the board said it was, at its last launch.
    pub identity: Option<Identity>,
}

impl Board {
    /// A board for `owner`, not launched yet.
    pub fn new(options: QemuOptions, owner: Owner, tag: &str) -> Board {
        Board { options, owner, tag: tag.to_owned(), car: None, launches: 0, identity: None }
    }

    /// The running board, launched (and asked who it is) if there is none.
    ///
    /// # Errors
    /// QEMU cannot be started, or the board does not say who it is.
    pub fn car(&mut self) -> Result<&mut QemuCar, QemuError> {
        if self.car.is_none() {
            let tag = format!("{}-{}", self.tag, self.launches);
            let mut car = QemuCar::launch(&self.options, Boot::Identity(self.owner), &tag)?;
            let id = car.who()?;
            if id.link != shared_proto::link::LINK_VERSION {
                return Err(QemuError::Link(format!(
                    "the board speaks link version {}, this car {}",
                    id.link,
                    shared_proto::link::LINK_VERSION
                )));
            }
            self.launches += 1;
            self.identity = Some(id);
            self.car = Some(car);
        }
        self.car.as_mut().ok_or_else(|| QemuError::Link("no board".into()))
    }

    /// The running board, if it is launched.
    pub fn running(&mut self) -> Option<&mut QemuCar> {
        self.car.as_mut()
    }

    /// The board was lost: QEMU is ended, and the next [`Board::car`]
    /// launches a fresh one.
    pub fn lost(&mut self) {
        if let Some(mut c) = self.car.take() {
            c.kill();
        }
    }
}
