//! Hardware in the loop: a car whose firmware runs on an emulated Cortex-M4F
//! (QEMU `mps2-an386`), attached to the simulated world through its UART0.
//!
//! QEMU's UART0 is a TCP chardev client of the bridge's listener on
//! 127.0.0.1 (the bridge binds the port and keeps it); once connected, the
//! bridge reads the firmware's `Hello` (or its refusal), and then drives it
//! in lockstep with the world: each tick it forwards the car's sensor
//! interrupts and received radio frames and collects the firmware's
//! commands, broadcasts and reports until `Idle` (`shared_proto::link`).
//! Ticks in which nothing happens to the car and no timer of the firmware
//! is due are not sent at all.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration as StdDuration, Instant as StdInstant};

use robot_fw::Sensor;
use shared_proto::link::{self, Down, MAX_FRAME, Up};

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

/// The address of the car's flash slot in the image's memory map.
pub const SLOT_ADDRESS: u32 = 0x0010_0000;

/// The QEMU arguments that run `firmware` with `slot` loaded at
/// [`SLOT_ADDRESS`], UART0 on `uart` (a chardev spec, or `None` for no UART).
pub fn qemu_args(firmware: &Path, slot: &Path, uart: Option<&str>) -> Vec<String> {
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
        format!("loader,file={},addr={SLOT_ADDRESS:#010x}", slot.display()),
        "-kernel".into(),
        firmware.display().to_string(),
    ]);
    a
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
        }
    }
}

impl std::error::Error for QemuError {}

/// A car whose firmware runs in QEMU.
#[derive(Debug)]
pub struct QemuCar {
    child: Child,
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    next_ms: Option<u64>,
    done: bool,
    /// Robot index, plan hash and step count from the firmware's hello.
    pub hello: (u8, u64, u16),
    /// Stack peak and size and run-loop passes, reported at shutdown.
    pub memory: Option<(u32, u32, u32)>,
    /// Frames exchanged, both ways.
    pub frames: u64,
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
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl QemuCar {
    /// Boots the firmware with `slot` (identity and table) in its flash.
    ///
    /// # Errors
    /// QEMU cannot be started or reached, or the firmware refuses its table.
    pub fn launch(options: &QemuOptions, slot: &[u8], tag: &str) -> Result<QemuCar, QemuError> {
        if !options.firmware.exists() {
            return Err(QemuError::Launch(format!(
                "no firmware image at {} (build it: see firmware/README.md)",
                options.firmware.display()
            )));
        }
        let path = std::env::temp_dir().join(format!("rule-slot-{}-{tag}.bin", std::process::id()));
        std::fs::write(&path, slot).map_err(|e| QemuError::Launch(e.to_string()))?;
        let slot_file = tempfile_path::TempPath(path.clone());
        // The bridge listens and QEMU connects to it (a client chardev):
        // the port stays ours from the bind to the connection, so two
        // boards started at once never race for one port.
        let launch = |e: std::io::Error| QemuError::Launch(e.to_string());
        let listener = TcpListener::bind("127.0.0.1:0").map_err(launch)?;
        let port = listener.local_addr().map_err(launch)?.port();
        listener.set_nonblocking(true).map_err(launch)?;
        let chardev = format!("socket,id=u0,host=127.0.0.1,port={port},server=off,nodelay=on");
        let mut child = Command::new(&options.qemu)
            .args(qemu_args(&options.firmware, &path, Some(&chardev)))
            .args(&options.extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| QemuError::Launch(format!("{}: {e}", options.qemu.display())))?;
        let deadline = StdInstant::now() + StdDuration::from_secs(20);
        let stream = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Ok(Some(status)) = child.try_wait() {
                        let mut err = String::new();
                        if let Some(mut s) = child.stderr.take() {
                            let _ = s.read_to_string(&mut err);
                        }
                        return Err(QemuError::Launch(format!(
                            "QEMU exited ({status}): {}",
                            err.trim()
                        )));
                    }
                    if StdInstant::now() > deadline {
                        let _ = child.kill();
                        return Err(QemuError::Launch(format!(
                            "QEMU did not connect its UART to 127.0.0.1:{port} within 20 s"
                        )));
                    }
                    std::thread::sleep(StdDuration::from_millis(20));
                }
                Err(e) => {
                    let _ = child.kill();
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
            hello: (0, 0, 0),
            memory: None,
            frames: 0,
            _slot: slot_file,
        };
        let mut buf = Vec::new();
        if let Err(e) = car.read_frame(&mut buf) {
            // A firmware that refuses its table exits at once; QEMU may go
            // before it hands the last UART bytes to the socket (the link
            // then ends or is reset). Its console says why.
            return Err(car.refused_on_console().unwrap_or(e));
        }
        match link::decode::<Up<'_>>(&mut buf) {
            Ok(Up::Hello { robot, mission, steps }) => car.hello = (robot, mission, steps),
            Ok(Up::NoTable) => {
                return Err(car.refused("no strategy table in the flash slot".into()));
            }
            Ok(Up::Refused(e)) => return Err(car.refused(e.to_string())),
            other => return Err(QemuError::Link(format!("expected hello, got {other:?}"))),
        }
        Ok(car)
    }

    /// The refusal the firmware printed on its console, once QEMU has
    /// exited (killed after 10 s if it has not).
    fn refused_on_console(&mut self) -> Option<QemuError> {
        let deadline = StdInstant::now() + StdDuration::from_secs(10);
        while self.child.try_wait().ok().flatten().is_none() {
            if StdInstant::now() > deadline {
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(StdDuration::from_millis(10));
        }
        let _ = self.child.wait();
        let mut console = String::new();
        if let Some(mut out) = self.child.stdout.take() {
            let _ = out.read_to_string(&mut console);
        }
        let reason = console
            .lines()
            .find_map(|l| l.strip_prefix("rule-board: refused: "))?
            .trim()
            .to_owned();
        Some(QemuError::Refused { reason, console })
    }

    fn refused(&mut self, reason: String) -> QemuError {
        let _ = self.child.wait();
        let mut console = String::new();
        if let Some(mut out) = self.child.stdout.take() {
            let _ = out.read_to_string(&mut console);
        }
        QemuError::Refused { reason, console }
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

    fn send(&mut self, msg: &Down<'_>) -> Result<(), QemuError> {
        let mut buf = [0u8; MAX_FRAME];
        let frame = link::encode(msg, &mut buf).map_err(|e| QemuError::Link(e.to_string()))?;
        self.frames += 1;
        self.writer.write_all(frame).map_err(|e| QemuError::Link(e.to_string()))
    }

    /// Starts the strategy.
    ///
    /// # Errors
    /// The link broke.
    pub fn start(&mut self) -> Result<(), QemuError> {
        self.send(&Down::Start)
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
                Up::Idle { done, bad_frames, next_ms } => {
                    self.done = done;
                    self.next_ms = next_ms;
                    return Ok(bad_frames);
                }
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
        self.read_frame(&mut buf)?;
        if let Ok(Up::Memory { stack_peak, stack_size, passes }) = link::decode::<Up<'_>>(&mut buf)
        {
            self.memory = Some((stack_peak, stack_size, passes));
        }
        let deadline = StdInstant::now() + StdDuration::from_secs(10);
        while StdInstant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return Ok(());
            }
            std::thread::sleep(StdDuration::from_millis(10));
        }
        Ok(())
    }
}
