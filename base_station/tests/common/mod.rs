//! What the integration tests of `rule-station` share: running the binary,
//! scratch copies of the bundled examples, free loopback ports, and
//! directories and child processes that are cleaned up when a test ends,
//! however it ends. Each test file uses what it needs.
#![allow(dead_code)]

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};

/// The workspace root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_owned()
}

/// `rule-station ARGS`, run to its end.
pub fn rule_station(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rule-station")).args(args).output().unwrap()
}

/// A process's standard error, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A path as an argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A fresh scratch directory for test file `file` and `tag`, unique to
/// this process and thread (tests of one file run in parallel).
pub fn scratch_dir(file: &str, tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "rule-{file}-{tag}-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `examples/<name>`'s task and mission copied into [`scratch_dir`].
pub fn scratch_example(file: &str, name: &str, tag: &str) -> PathBuf {
    let dir = scratch_dir(file, tag);
    for f in ["task.re", "task.ltl", "mission.toml"] {
        let from = repo().join("examples").join(name).join(f);
        if from.is_file() {
            std::fs::copy(from, dir.join(f)).unwrap();
        }
    }
    dir
}

/// A loopback port nobody listens on now, for a process the test starts
/// to listen on. It is taken below the kernel's ephemeral range
/// (`ip_local_port_range`): a port the kernel hands out for a port-0 bind
/// or an outgoing connection (every car's connection to its station) could
/// otherwise be taken by one between now and the process's own bind. Ports
/// go in turn from a start that depends on the process, each checked free.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let ephemeral = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u32>().ok())
        .unwrap_or(32_768);
    let (low, high) = (10_000u32, ephemeral.clamp(10_001, 65_535));
    let span = high - low;
    let start = std::process::id().wrapping_mul(7919) % span;
    for _ in 0..span {
        let port = low + (start + NEXT.fetch_add(1, Ordering::SeqCst)) % span;
        let port = u16::try_from(port).expect("a port");
        if TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
    panic!("no free loopback port below {high}")
}

/// A directory removed when dropped.
pub struct Dir(pub PathBuf);

impl Dir {
    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child process whose standard error is read as it is written, by a
/// thread of its own. A pipe that nobody reads holds 64 KiB; a child that
/// logs more blocks in its next write (a car at `-v` does within seconds)
/// and would stand still until the test read its pipe at the end. Killed
/// when dropped.
pub struct Proc {
    child: Child,
    log: std::sync::Arc<std::sync::Mutex<String>>,
    err: Option<std::thread::JoinHandle<()>>,
}

impl Proc {
    /// Spawns `cmd` with its standard error piped to the reading thread.
    pub fn spawn(cmd: &mut Command) -> Proc {
        let mut child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
        let pipe = child.stderr.take().unwrap();
        let log = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let into = log.clone();
        let err = std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(pipe).lines().map_while(Result::ok) {
                let mut l = into.lock().unwrap();
                l.push_str(&line);
                l.push('\n');
            }
        });
        Proc { child, log, err: Some(err) }
    }

    /// The process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// What it wrote to standard error so far.
    pub fn log(&self) -> String {
        self.log.lock().unwrap().clone()
    }

    /// Whether it writes `needle` to standard error within `deadline`
    /// (polled).
    pub fn says_within(&self, needle: &str, deadline: std::time::Duration) -> bool {
        let until = std::time::Instant::now() + deadline;
        while !self.log().contains(needle) {
            if std::time::Instant::now() > until {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        true
    }

    /// Kills the process and waits for it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Waits for the process to end by itself: its exit status and all
    /// it wrote to standard error.
    pub fn output(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().unwrap();
        if let Some(t) = self.err.take() {
            let _ = t.join();
        }
        (status, self.log())
    }

    /// Kills the process: all it wrote to standard error.
    pub fn kill_for_log(mut self) -> String {
        self.kill();
        if let Some(t) = self.err.take() {
            let _ = t.join();
        }
        self.log()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.err.is_some() {
            self.kill();
        }
    }
}

/// Child processes killed when the test ends, however it ends.
#[derive(Default)]
pub struct Procs(pub Vec<Proc>);

/// The seed of the robots' identity keys in the sans-IO tests.
pub const IDENTITY_SEED: u8 = 0x1d;

/// The credentials of a sans-IO test's station: its key of `station`, and
/// the robots of `mission` enrolled with keys of [`IDENTITY_SEED`].
#[allow(dead_code)]
pub fn credentials(
    mission: &rule_station::mission::Mission,
    station: [u8; 32],
) -> rule_station::keys::Credentials {
    let (mut c, _) = rule_station::keys::Credentials::from_seed(mission, IDENTITY_SEED);
    c.station = shared_proto::auth::StationKey::from_secret(station);
    c
}

/// Robot `robot`'s identity key in the sans-IO tests.
#[allow(dead_code)]
pub fn identity(
    mission: &rule_station::mission::Mission,
    robot: usize,
) -> shared_proto::auth::CarKey {
    rule_station::keys::Credentials::from_seed(mission, IDENTITY_SEED).1[robot].clone()
}

/// A car process's setup for robot `robot` of `d`, as `rule-car` makes it
/// (with the paper's timings and no limits, and its identity key of
/// [`identity`]): the sans-IO tests' cars.
#[allow(dead_code)]
pub fn car_config(
    d: &rule_station::deployment::Deployment,
    robot: usize,
) -> sim_hal::node::CarConfig {
    d.car_config(robot, identity(&d.mission, robot))
}
