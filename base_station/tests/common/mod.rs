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

/// A loopback port nobody listens on now.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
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

/// Child processes killed when the test ends, however it ends.
#[derive(Default)]
pub struct Procs(pub Vec<Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A car process's setup for robot `robot` of `d`, as `rule-car` makes it
/// (with the paper's timings and no limits): the sans-IO tests' cars.
pub fn car_config(
    d: &rule_station::deployment::Deployment,
    robot: usize,
) -> sim_hal::node::CarConfig {
    let name = d.mission.robots[robot].name.clone();
    sim_hal::node::CarConfig {
        name,
        robot: robot as u8,
        mission: d.mission_file,
        station: d.station.public(),
        keys: sim_hal::node::Keys::new(&d.mission.name).unwrap(),
        world: rule_station::simulation::city_spec(&d.mission),
        speed: 0.25,
        park: robot_fw::time::Duration::from_millis(800),
        executor: robot_fw::Config::new(
            robot_fw::time::Duration::from_millis(2000),
            robot_fw::time::Duration::from_millis(200),
            robot_fw::time::Duration::from_secs(8),
        ),
        tick: std::time::Duration::from_millis(2),
        status_every: std::time::Duration::from_millis(500),
        once: true,
        idle_limit: None,
        run_limit: None,
        linger: std::time::Duration::from_millis(500),
        lights_silence: std::time::Duration::from_secs(3),
        fence: std::time::Duration::from_secs(5),
    }
}
