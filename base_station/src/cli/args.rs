//! Command-line arguments (clap derive).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Deploy a team of robot cars from one global task.
#[derive(Debug, Parser)]
#[command(name = "rule-station", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Show the network's own log (zenoh's: -v information, -vv debug);
    /// for flash, monitor and deploy.
    #[arg(short, long, global = true, action = clap::ArgAction::Count, conflicts_with = "quiet")]
    pub verbose: u8,
    /// Show no notes (files written, cars awaited) and no progress.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// The language of the task file: a regular expression or a formula of
    /// LTL over finite runs [default: by the file's extension, `.ltl` and
    /// `.ltlf` are formulas].
    #[arg(long, global = true, value_enum, value_name = "LANGUAGE")]
    pub logic: Option<crate::task::Logic>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Measure the synthesis on generated missions, top-down and centralized.
    Bench(BenchArgs),
    /// Draw a mission's city, requests, robots and avoid sets, to check it before writing a task.
    City(CityArgs),
    /// Synthesize per-robot plans and strategy tables (the main job).
    Compile(CompileArgs),
    /// Print the minimal DFA of a task.
    Dfa(DfaArgs),
    /// Write a generated mission (a RULE grid city, robots, a task) to try.
    Generate(GenerateArgs),
    /// Compile, flash the running cars over zenoh and monitor the run.
    Deploy(DeployArgs),
    /// Send each running car its table over zenoh, or write firmware images (--image).
    Flash(FlashArgs),
    /// Decode a strategy table and print its steps.
    Inspect(InspectArgs),
    /// Make the station's key pair: station.key signs, station.pub goes to every car.
    Keygen(KeygenArgs),
    /// Give each robot an identity key: robots/NAME.key goes to its car, robots.pub to the station.
    Enroll(EnrollArgs),
    /// Make the team's TLS certificates for zenoh's mutual TLS (--tls-ca ...).
    Certs(CertsArgs),
    /// Start the flashed team, watch it over zenoh and give the verdict.
    Monitor(MonitorArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(CompletionsArgs),
    /// Write the man pages of rule-station and its commands into DIR.
    Man(ManArgs),
    /// Compile, then run the team in the simulated city.
    Sim(SimArgs),
    /// Ask the running station to give robots up and replan the rest of the task for the others.
    Replan(ReplanArgs),
}

/// `rule-station replan OUTDIR --drop C3 [--connect E]`.
#[derive(Debug, Args)]
pub struct ReplanArgs {
    /// The directory `compile` (or `deploy`) wrote the tables into.
    pub outdir: PathBuf,
    /// A robot lost for good (repeatable, or comma-separated).
    #[arg(long, value_name = "ROBOT", value_delimiter = ',', required = true)]
    pub drop: Vec<String>,
    /// The mission (default: mission.toml in OUTDIR's parent).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// The task (default: task.re in OUTDIR's parent).
    #[arg(long, value_name = "T.re")]
    pub task: Option<PathBuf>,
    /// The network (default: connect to the station at tcp/127.0.0.1:7447).
    #[command(flatten)]
    pub net: NetArgs,
}

/// `rule-station dfa TASK.re [--mission M.toml] [--json | --dot]`.
#[derive(Debug, Args)]
pub struct DfaArgs {
    /// The task: a regular expression over the mission's requests.
    pub task: PathBuf,
    /// The mission that declares the requests (default: mission.toml beside the task).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Print the automaton as JSON.
    #[arg(long, conflicts_with = "dot")]
    pub json: bool,
    /// Print the automaton as Graphviz DOT.
    #[arg(long)]
    pub dot: bool,
}

/// `rule-station compile TASK.re [--mission M.toml] [--out DIR] [--json] [--dot DIR]`.
#[derive(Debug, Args)]
pub struct CompileArgs {
    /// The task: a regular expression over the mission's requests.
    pub task: PathBuf,
    /// The mission (default: mission.toml beside the task).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Where to write `<robot>.strat` (default: out/ beside the task).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Write every automaton of the pipeline as Graphviz DOT into DIR.
    #[arg(long, value_name = "DIR")]
    pub dot: Option<PathBuf>,
    /// Plan what is left after a run's progress instead: the services
    /// done, where the robots stand and which are lost (JSON:
    /// `{"served": [..], "at": {"C1": "P2"}, "lost": ["C5"]}`).
    #[arg(long, value_name = "P.json")]
    pub progress: Option<PathBuf>,
    /// The longest word the exact search examines when A_G is empty.
    #[arg(long, value_name = "N", default_value_t = 16, value_parser = count(1, 1000))]
    pub search_depth: usize,
    /// The most words the exact search examines.
    #[arg(long, value_name = "N", default_value_t = 100_000, value_parser = count(1, 100_000_000))]
    pub search_words: usize,
    /// What the chosen plans minimize (every choice is correct).
    #[arg(long, value_enum, default_value_t = crate::synthesis::Objective::Makespan)]
    pub objective: crate::synthesis::Objective,
    /// How many distinct sets of service plans the objective compares.
    #[arg(long, value_name = "N", default_value_t = 64, value_parser = count(1, 4096))]
    pub candidates: usize,
    /// The most states the on-demand search builds before it gives up
    /// (memory: about 32 table cells per state, fewer states for wide
    /// alphabets and large teams).
    #[arg(long, value_name = "N", default_value_t = 4_000_000, value_parser = count(1, 100_000_000))]
    pub max_states: usize,
    /// How the automata are built: explicit minimal DFAs where they are
    /// small and on demand where they are not (`auto`), or always one way.
    #[arg(long, value_enum, default_value_t = crate::synthesis::Construction::Auto)]
    pub construction: crate::synthesis::Construction,
    /// `top-down`: Algorithm 1; `centralized`: the bottom-up baseline (one
    /// search of the product of every robot's motion with the task).
    #[arg(long, value_enum, default_value_t = SynthesisMethod::TopDown)]
    pub method: SynthesisMethod,
}

/// Which synthesis `compile` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SynthesisMethod {
    /// Algorithm 1 of the paper, with the exact search.
    TopDown,
    /// The bottom-up baseline.
    Centralized,
}

/// `rule-station city M.toml --svg FILE`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("picture").required(true).multiple(true).args(["svg", "html"])))]
pub struct CityArgs {
    /// The mission file.
    pub mission: PathBuf,
    /// Where to write the picture (SVG).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// Where to write one self-contained HTML page: the picture, and beside
    /// it the requests, robots and communication vertices, each lit on the
    /// map when pointed at.
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
}

/// `rule-station inspect FILE.strat [--mission M.toml]`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A strategy table written by `compile`.
    pub table: PathBuf,
    /// The mission, to print names instead of ids.
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Print one JSON object instead of the listing.
    #[arg(long)]
    pub json: bool,
}

/// A year, in seconds: the longest run or simulation any flag allows.
pub const YEAR_S: u64 = 365 * 86_400;

/// A count flag's parser: an integer from `lo` to `hi`.
fn count(lo: u64, hi: u64) -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::<usize>::new().range(lo..=hi)
}

/// A finite number from `lo` to `hi` (inclusive), in `unit`.
fn number_in(s: &str, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(x)
    } else {
        Err(format!("{s} is outside {lo} to {hi}{unit}"))
    }
}

/// A flag's parser (see its range in the body).
pub fn wait_seconds(s: &str) -> Result<f64, String> {
    number_in(s, 0.001, 86_400.0, " seconds")
}

/// A flag's parser (see its range in the body).
pub fn flash_seconds(s: &str) -> Result<f64, String> {
    number_in(s, 0.001, 600.0, " seconds")
}

/// A flag's parser (see its range in the body).
pub fn run_seconds(s: &str) -> Result<f64, String> {
    number_in(s, 0.001, YEAR_S as f64, " seconds")
}

/// A flag's parser (see its range in the body).
pub fn light_seconds(s: &str) -> Result<f64, String> {
    number_in(s, 0.1, 3600.0, " simulated seconds")
}

/// A flag's parser (see its range in the body).
pub fn time_scale(s: &str) -> Result<f64, String> {
    number_in(s, 0.001, 1000.0, " (times the wall clock)")
}

/// A car's speed: 0.001 to 100 m/s.
pub fn speed(s: &str) -> Result<f64, String> {
    number_in(s, 0.001, 100.0, " m/s")
}

fn probability(s: &str) -> Result<f64, String> {
    let p: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if (0.0..=1.0).contains(&p) { Ok(p) } else { Err(format!("{p} is not a probability (0 to 1)")) }
}

/// `rule-station sim TASK.re [--mission M.toml] [--seed N] [--loss P] [--dup P] [--max-delay MS] [--json] [--svg FILE] [--html FILE]`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The task: a regular expression over the mission's requests.
    pub task: PathBuf,
    /// The mission (default: mission.toml beside the task).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Seeds car speeds, light phases and radio faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Probability that a radio frame is lost, per receiver.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub loss: f64,
    /// Probability that a delivered frame arrives twice.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = probability)]
    pub dup: f64,
    /// Frames are delayed by up to this many milliseconds (and so reordered).
    #[arg(long, value_name = "MS", default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=3_600_000))]
    pub max_delay: u64,
    /// Give up after this many simulated seconds.
    #[arg(long, value_name = "S", default_value_t = 3600,
          value_parser = clap::value_parser!(u64).range(1..=YEAR_S))]
    pub time_limit: u64,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Draw the city and each car's trajectory into FILE.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// Write a replay of the run into FILE: one self-contained HTML page
    /// (the cars moving on the map, play, pause, speed and a time slider).
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
    /// Run this robot's firmware on the emulated Cortex-M4F (QEMU), the
    /// others on the host.
    #[arg(long, value_name = "ROBOT")]
    pub qemu: Option<String>,
    /// The firmware ELF for --qemu (default: $RULE_FIRMWARE, or the one built in firmware/).
    #[arg(long, value_name = "ELF")]
    pub firmware: Option<PathBuf>,
    /// An extra argument for QEMU (repeatable), e.g. tracing options.
    #[arg(long, value_name = "ARG", allow_hyphen_values = true)]
    pub qemu_arg: Vec<String>,
}

/// `rule-station flash OUTDIR --image DIR [--mission M.toml] [--task T.re] [--firmware ELF]`.
#[derive(Debug, Args)]
pub struct FlashArgs {
    /// The directory `compile` wrote the `<robot>.strat` tables into.
    pub outdir: PathBuf,
    /// Write, per robot, a flashable image into `DIR/<robot>/`: the firmware
    /// ELF, the flash slot (identity and table) and the QEMU command line.
    #[arg(long, value_name = "DIR")]
    pub image: Option<PathBuf>,
    /// The mission (default: mission.toml in OUTDIR's parent).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// The task the tables were compiled from (default: task.re in OUTDIR's parent).
    #[arg(long, value_name = "T.re")]
    pub task: Option<PathBuf>,
    /// The firmware ELF (default: $RULE_FIRMWARE, or the one built in firmware/).
    #[arg(long, value_name = "ELF")]
    pub firmware: Option<PathBuf>,
    /// The network.
    #[command(flatten)]
    pub net: NetArgs,
}

/// Where the station's zenoh session listens and connects, and its patience.
#[derive(Debug, Args, Clone)]
pub struct NetArgs {
    /// A zenoh endpoint to connect to, e.g. a zenohd router (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A zenoh endpoint to listen on (repeatable; default tcp/127.0.0.1:7447
    /// unless --connect is given).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// How long to wait for the cars to be on the network, in seconds.
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = wait_seconds)]
    pub wait: f64,
    /// How long a car may take to answer a flash, in seconds.
    #[arg(long, value_name = "S", default_value_t = 5.0, value_parser = flash_seconds)]
    pub flash_timeout: f64,
    /// The station's secret key, which signs every flash, control and light
    /// (make it with `rule-station keygen`).
    #[arg(long, value_name = "FILE", default_value = crate::keys::SECRET_FILE)]
    pub key: PathBuf,
    /// The enrolled robots' public identity keys: the station believes a
    /// car only under its robot's key (make them with `rule-station enroll`).
    #[arg(long, value_name = "FILE", default_value = crate::keys::ROBOTS_FILE)]
    pub robots: PathBuf,
    /// zenoh's transport security.
    #[command(flatten)]
    pub tls: TlsArgs,
}

/// zenoh's own transport security, for the station and the cars: mutual
/// TLS with the team's certificates (`rule-station certs`), and the
/// mission's access rules by certificate name.
#[derive(Debug, Args, Clone, Default)]
pub struct TlsArgs {
    /// The team's certificate authority (PEM). With it zenoh runs over
    /// mutual TLS: every endpoint is tls/HOST:PORT (the defaults become
    /// tls/127.0.0.1:...) and every node must show a certificate it signed.
    #[arg(long, value_name = "CA.pem", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This node's certificate (PEM): its common name, `station` or the
    /// car's name, is its identity in the access rules.
    #[arg(long, value_name = "CERT.pem", requires = "tls_ca")]
    pub tls_cert: Option<PathBuf>,
    /// This node's private key (PEM).
    #[arg(long, value_name = "KEY.pem", requires = "tls_ca")]
    pub tls_key: Option<PathBuf>,
    /// With TLS, do not apply the mission's access rules (each car may then
    /// publish on any key of the mission; signatures and tags still hold).
    #[arg(long, requires = "tls_ca")]
    pub no_access_rules: bool,
}

/// `rule-station certs M.toml [--out DIR] [--host H]... [--days N] [--force]`.
#[derive(Debug, Args)]
pub struct CertsArgs {
    /// The mission: one certificate per robot, named as the robot.
    pub mission: PathBuf,
    /// Where to write ca.pem, station.pem, station.key, router.pem,
    /// router.key and ROBOT.pem, ROBOT.key for each robot.
    #[arg(long, value_name = "DIR", default_value = "tls")]
    pub out: PathBuf,
    /// A host name or IP address the nodes are reached at, put in every
    /// certificate (repeatable; default localhost and 127.0.0.1).
    #[arg(long, value_name = "HOST")]
    pub host: Vec<String>,
    /// How many days the certificates are valid.
    #[arg(long, value_name = "N", default_value_t = 365,
          value_parser = clap::value_parser!(u32).range(1..=3650))]
    pub days: u32,
    /// Replace certificates already there.
    #[arg(long)]
    pub force: bool,
    /// Keep the certificate authority's key in FILE (outside --out, whose
    /// files go to the nodes); without it the key is not kept.
    #[arg(long, value_name = "FILE")]
    pub ca_key: Option<PathBuf>,
}

/// `rule-station enroll M.toml [--out DIR] [--robot NAME]... [--force]`.
#[derive(Debug, Args)]
pub struct EnrollArgs {
    /// The mission whose robots are enrolled.
    pub mission: PathBuf,
    /// Where to write robots.pub (the station's) and robots/NAME.key (each
    /// car's own secret, mode 0600).
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub out: PathBuf,
    /// Enroll only this robot (repeatable): a new car, or a new key for a
    /// car whose key was lost or stolen (with --force); the others' keys
    /// are kept.
    #[arg(long, value_name = "NAME")]
    pub robot: Vec<String>,
    /// Replace identity keys already there (their cars then need the new ones).
    #[arg(long)]
    pub force: bool,
}

/// `rule-station keygen [--out DIR] [--force]`.
#[derive(Debug, Args)]
pub struct KeygenArgs {
    /// Where to write station.key (the secret, mode 0600) and station.pub.
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub out: PathBuf,
    /// Replace a key pair already there (every car then needs the new station.pub).
    #[arg(long)]
    pub force: bool,
}

/// How `monitor` and `deploy` run the team.
#[derive(Debug, Args, Clone)]
pub struct RunArgs {
    /// Simulated time runs this many times as fast as the wall clock (the
    /// cars' bodies, their timings and the lights).
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = time_scale)]
    pub time_scale: f64,
    /// Give the run up (and abort the cars) after this many seconds.
    #[arg(long, value_name = "S", default_value_t = 3600.0, value_parser = run_seconds)]
    pub timeout: f64,
    /// Abort, instead of re-flashing, when a car restarts mid-run.
    #[arg(long)]
    pub no_reflash: bool,
    /// A car down longer than this many seconds is lost for good: the
    /// others stop, the rest of the task is replanned for them (its
    /// requests go to other capable robots where the mission allows) and
    /// they go on; when nothing left can be done, they park and the run
    /// ends non-zero. Without it the station waits for the car to return.
    #[arg(long, value_name = "S", value_parser = run_seconds)]
    pub grace: Option<f64>,
    /// The traffic-light cycle in simulated seconds (half of it green for
    /// east-west approaches, half for north-south ones).
    #[arg(long, value_name = "S", default_value_t = 8.0, value_parser = light_seconds)]
    pub light_cycle: f64,
    /// Print one JSON object at the end instead of the verdict line.
    #[arg(long)]
    pub json: bool,
    /// Serve the live view of the run on ADDR (default 127.0.0.1:8080, on
    /// loopback; port 0 takes a free one): the page at `/`, the run's
    /// events at `/events`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8080")]
    pub web: Option<std::net::SocketAddr>,
}

/// `rule-station monitor OUTDIR [--mission M.toml] [--task T.re] [--connect E] [--time-scale X]`.
#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// The directory `compile` wrote the tables into (they tell the steps).
    pub outdir: PathBuf,
    /// The mission (default: mission.toml in OUTDIR's parent).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// The task (default: task.re in OUTDIR's parent).
    #[arg(long, value_name = "T.re")]
    pub task: Option<PathBuf>,
    /// The network.
    #[command(flatten)]
    pub net: NetArgs,
    /// The run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// `rule-station deploy TASK.re [--mission M.toml] [--out DIR] [--connect E] [--time-scale X]`.
#[derive(Debug, Args)]
pub struct DeployArgs {
    /// The task: a regular expression over the mission's requests.
    pub task: PathBuf,
    /// The mission (default: mission.toml beside the task).
    #[arg(long, value_name = "M.toml")]
    pub mission: Option<PathBuf>,
    /// Where to write `<robot>.strat` (default: out/ beside the task).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// The network.
    #[command(flatten)]
    pub net: NetArgs,
    /// The run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// `rule-station bench [--quick] [--json]`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The small suite (seconds), for CI.
    #[arg(long)]
    pub quick: bool,
    /// Print one JSON object per case instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Give up on a case after this many seconds (it is reported as a timeout).
    #[arg(long, value_name = "S", value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub timeout: Option<u64>,
    /// Run one case in this process (used by the suite, which runs each case
    /// in a child process to measure its peak memory): FAMILY:ROBOTS:GRID:METHOD.
    #[arg(long, hide = true)]
    pub case: Option<String>,
}

/// `rule-station generate --family F --robots N [--vertices V] [--len L] [--seed S] --out DIR`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The shape of the task.
    #[arg(long, value_enum, default_value_t = crate::generate::Family::Joined)]
    pub family: crate::generate::Family,
    /// How many robots (1 to 256).
    #[arg(long, value_name = "N", default_value_t = 4,
          value_parser = clap::value_parser!(u16).range(1..=256))]
    pub robots: u16,
    /// The city's size: the smallest RULE grid with at least this many
    /// vertices (intersections, lanes and lots; 16 to 100,000).
    #[arg(long, value_name = "V", default_value_t = 100,
          value_parser = clap::value_parser!(u32).range(16..=100_000))]
    pub vertices: u32,
    /// Requests of its own per robot, for the families that take it (1 to 64).
    #[arg(long, value_name = "L", default_value_t = 2,
          value_parser = clap::value_parser!(u16).range(1..=64))]
    pub len: u16,
    /// The seed: the same seed gives the same mission on every machine.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Where to write `mission.toml` and `task.re`.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `rule-station completions SHELL`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// `rule-station man --out DIR`.
#[derive(Debug, Args)]
pub struct ManArgs {
    /// Where to write `rule-station.1` and `rule-station-<command>.1`.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[cfg(test)]
mod test {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// Whatever the text, a number flag either refuses it or gives a
        /// finite number inside its range.
        #[test]
        fn number_flags_are_finite_and_in_range(
            x in prop_oneof![
                any::<f64>(),
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(-0.0),
                -10.0f64..2000.0,
            ],
        ) {
            let text = x.to_string();
            for (parse, lo, hi) in [
                (wait_seconds as fn(&str) -> Result<f64, String>, 0.001, 86_400.0),
                (flash_seconds, 0.001, 600.0),
                (run_seconds, 0.001, YEAR_S as f64),
                (light_seconds, 0.1, 3600.0),
                (time_scale, 0.001, 1000.0),
                (speed, 0.001, 100.0),
            ] {
                match parse(&text) {
                    Ok(v) => prop_assert!(v.is_finite() && lo <= v && v <= hi, "{text} -> {v}"),
                    Err(e) => prop_assert!(
                        !(x.is_finite() && lo <= x && x <= hi),
                        "{text} refused: {e}"
                    ),
                }
            }
        }
    }
}
