//! `rule-car`: one car of a deployment, as a process. It loads the mission
//! file (the city, and which robot it is), runs the robot firmware's
//! executor on a simulated body, takes its strategy table over zenoh from
//! `rule-station flash`, runs it when the station says start, and speaks
//! wait-and-leave with the other cars over the network. With `--board
//! qemu` the executor is the firmware image on an emulated Cortex-M4F
//! instead: the process is its body and its radio, and flashes each table
//! it accepts to the board over the board's UART link.
//!
//! Exit codes: 0 the plan was done, 1 a failure (network, aborted plan),
//! 2 bad input, 3 no plan started within `--idle-timeout`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use rule_station::cli::{CliError, args, report};
use rule_station::diagnostic::InputError;
use rule_station::mission::Mission;
use rule_station::simulation::city_spec;
use rule_station::synthesis::strategy::mission_file_hash;
use sim_hal::net::{CarConfig, CarExit, Endpoints, Keys, Level, peak_memory_kib, run_car};
use zenoh::Wait;

/// Run one car of a deployment: a simulated body driven by the robot firmware, over zenoh.
#[derive(Debug, Parser)]
#[command(name = "rule-car", version)]
struct Args {
    /// The car's robot name in the mission.
    #[arg(long)]
    name: String,
    /// The mission file (the same as the station's).
    #[arg(long, value_name = "M.toml")]
    mission: PathBuf,
    /// The station's public key: the car acts only on what that station
    /// signed (`rule-station keygen` makes station.pub).
    #[arg(long, value_name = "FILE", default_value = rule_station::keys::PUBLIC_FILE)]
    station_key: PathBuf,
    /// The robot's identity key, which signs everything the car says
    /// (`rule-station enroll` makes robots/NAME.key; default that file).
    #[arg(long, value_name = "FILE")]
    identity: Option<PathBuf>,
    /// A zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447,
    /// also with --listen).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A zenoh endpoint to listen on (repeatable; default an ephemeral port on 127.0.0.1).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// zenoh's transport security (the car's certificate names it).
    #[command(flatten)]
    tls: args::TlsArgs,
    /// The car's speed, in m/s.
    #[arg(long, default_value_t = 0.25, value_parser = args::speed)]
    speed: f64,
    /// How long a service takes, in simulated milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 2000,
          value_parser = clap::value_parser!(u64).range(0..=3_600_000))]
    service_ms: u64,
    /// Exit after one plan ends instead of waiting for the next flash.
    #[arg(long)]
    once: bool,
    /// Exit (code 3) if no plan starts within this many seconds.
    #[arg(long, value_name = "S", value_parser = args::run_seconds)]
    idle_timeout: Option<f64>,
    /// Give a plan up after this many seconds of wall time.
    #[arg(long, value_name = "S", value_parser = args::run_seconds)]
    run_timeout: Option<f64>,
    /// The loop period, in wall milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 5,
          value_parser = clap::value_parser!(u64).range(1..=1000))]
    tick_ms: u64,
    /// Log more: every wait-and-leave message (-v), and zenoh's own log (-vv).
    #[arg(short, long, action = clap::ArgAction::Count, conflicts_with = "quiet")]
    verbose: u8,
    /// Log only warnings (refusals, faults, lost connection).
    #[arg(short, long)]
    quiet: bool,
    /// Talk through the site's router given with --connect only (as a
    /// zenoh client: no listening, no direct links to other cars), so that
    /// a car frozen or cut off past its lease finds the team again through
    /// the router.
    #[arg(long, conflicts_with = "listen")]
    via_router: bool,
    /// Where the car's brain runs: `host` (the executor in this process)
    /// or `qemu` (the firmware image on an emulated Cortex-M4F, flashed
    /// over its UART link).
    #[arg(long, value_enum, default_value_t = BoardKind::Host)]
    board: BoardKind,
    /// The firmware ELF for --board qemu (default: $RULE_FIRMWARE, or the
    /// one built in firmware/).
    #[arg(long, value_name = "ELF")]
    firmware: Option<PathBuf>,
}

/// Where a car's brain runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum BoardKind {
    /// The executor, compiled for this machine, in this process.
    Host,
    /// The firmware image on QEMU's mps2-an386.
    Qemu,
}

/// Logs go to standard error through `tracing`: warnings always;
/// connection, flash, start, every step, meetings and the end by default;
/// every wait-and-leave message with `-v`; zenoh's own with `-vv`.
fn init_logging(args: &Args) {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    let ours = match (args.quiet, args.verbose) {
        (true, _) => LevelFilter::WARN,
        (false, 0) => LevelFilter::INFO,
        (false, _) => LevelFilter::DEBUG,
    };
    // zenoh logs through tracing too: silent (the car says what matters in
    // its own words), unless -vv.
    let theirs = if args.verbose >= 2 { LevelFilter::DEBUG } else { LevelFilter::OFF };
    rule_station::cli::init_tracing(
        Targets::new().with_default(theirs).with_target("rule_car", ours),
        false,
    );
}

fn run(args: &Args) -> Result<ExitCode, CliError> {
    use rule_station::cli::cmd::net::{open_checked, seconds, security};
    let mission = Mission::load(&args.mission)?;
    let robot = mission.robot(&args.name).ok_or_else(|| {
        let names: Vec<&str> = mission.robots.iter().map(|r| r.name.as_str()).collect();
        InputError::file(
            &args.mission,
            format!("no robot `{}` in this mission (robots: {})", args.name, names.join(", ")),
        )
    })?;
    let station = rule_station::keys::load_public(&args.station_key)?;
    let identity_path =
        args.identity.clone().unwrap_or_else(|| rule_station::keys::identity_file(&args.name));
    let identity = rule_station::keys::load_identity(&identity_path, &args.name)?;
    let keys =
        Keys::new(&mission.name).map_err(|e| InputError::file(&args.mission, e.to_string()))?;
    sim_hal::net::check_chunk("robot name", &args.name)
        .map_err(|e| InputError::file(&args.mission, e.to_string()))?;
    let executor = robot_fw::Config::new(
        robot_fw::time::Duration::from_millis(args.service_ms),
        robot_fw::time::Duration::from_millis(200),
        robot_fw::time::Duration::from_secs(8),
    );
    let cfg = CarConfig {
        name: args.name.clone(),
        robot: robot as u8,
        mission: mission_file_hash(&mission.source),
        station,
        identity,
        keys,
        world: city_spec(&mission),
        speed: args.speed,
        park: robot_fw::time::Duration::from_millis(800),
        executor,
        tick: Duration::from_millis(args.tick_ms.max(1)),
        status_every: Duration::from_millis(500),
        once: args.once,
        idle_limit: args.idle_timeout.map(|s| seconds("idle-timeout", s)).transpose()?,
        run_limit: args.run_timeout.map(|s| seconds("run-timeout", s)).transpose()?,
        linger: Duration::from_millis(500),
        lights_silence: Duration::from_secs(3),
        // Half of zenoh's default liveliness lease (10 s).
        fence: Duration::from_secs(5),
    };
    let mut board = match args.board {
        BoardKind::Host if args.firmware.is_some() => {
            return Err(InputError::flag(
                "--firmware",
                "a firmware image is for --board qemu; this car's brain is the host's",
            )
            .into());
        }
        BoardKind::Host => None,
        BoardKind::Qemu => {
            let firmware = rule_station::cli::cmd::flash::firmware_path(args.firmware.as_deref());
            if !firmware.exists() {
                return Err(InputError::flag(
                    "--firmware",
                    format!(
                        "no firmware image at {} (build it: see firmware/README.md)",
                        firmware.display()
                    ),
                )
                .into());
            }
            let owner = sim_hal::qemu::owner(&cfg.world, cfg.robot, cfg.mission);
            let options = sim_hal::qemu::QemuOptions {
                firmware,
                qemu: "qemu-system-arm".into(),
                extra: Vec::new(),
            };
            Some(sim_hal::qemu::Board::new(options, owner, &args.name))
        }
    };
    let security = security(&args.tls, &cfg.keys, &mission);
    let (endpoints, session) = if args.via_router {
        if args.connect.is_empty() {
            return Err(InputError::flag("--via-router", "give the router with --connect").into());
        }
        let endpoints = Endpoints::client(args.connect.clone(), security);
        let c = sim_hal::net::client_config(&endpoints)
            .map_err(|e| CliError::Input(InputError::flag("--connect", e.0)))?;
        let session =
            sim_hal::net::open_with(c, &endpoints).map_err(|e| CliError::Failed(e.to_string()))?;
        (endpoints, session)
    } else {
        let endpoints = Endpoints::car(args.connect.clone(), args.listen.clone(), security);
        let session = open_checked(&endpoints)?;
        (endpoints, session)
    };
    let name = args.name.clone();
    let mut log = |level: Level, line: &str| match level {
        Level::Warn => tracing::warn!(target: "rule_car", "rule-car {name}: {line}"),
        Level::Info => tracing::info!(target: "rule_car", "rule-car {name}: {line}"),
        Level::Debug => tracing::debug!(target: "rule_car", "rule-car {name}: {line}"),
    };
    log(
        Level::Info,
        &format!(
            "robot {robot} of mission {} (listen {:?}, connect {:?}); waiting to be flashed",
            mission.name, endpoints.listen, endpoints.connect
        ),
    );
    let exit = run_car(&cfg, &session, board.as_mut(), &mut log)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let _ = session.close().wait();
    if let Some(car) = board.as_mut().and_then(sim_hal::qemu::Board::running) {
        if car.shutdown().is_ok() {
            if let Some((peak, size, passes)) = car.memory {
                log(
                    Level::Info,
                    &format!("board: stack peak {peak} of {size} bytes, {passes} run-loop passes"),
                );
            }
        }
    }
    if let Some(kib) = peak_memory_kib() {
        log(Level::Info, &format!("peak memory {:.1} MiB", kib as f64 / 1024.0));
    }
    Ok(match exit {
        CarExit::Done => {
            log(Level::Info, "plan done");
            ExitCode::SUCCESS
        }
        CarExit::Aborted | CarExit::Fenced | CarExit::Halted | CarExit::BoardLost => {
            log(Level::Warn, "plan aborted");
            ExitCode::from(1)
        }
        CarExit::GaveUp => {
            log(Level::Warn, "gave the plan up (--run-timeout)");
            ExitCode::from(1)
        }
        CarExit::Idle => {
            log(Level::Warn, "no plan started within the idle timeout");
            ExitCode::from(3)
        }
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_logging(&args);
    match run(&args) {
        Ok(code) => code,
        Err(e) => report(&e),
    }
}
