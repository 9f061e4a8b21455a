//! Deployment over zenoh, as separate processes on loopback: the station
//! (`rule-station deploy`, or `flash`), and one `rule-car` per robot.
//!
//! Every process is started with bounds (`--once`, `--idle-timeout`,
//! `--run-timeout`, the station's `--timeout` and `--wait`) so that it ends
//! by itself, and is killed when its test ends. Each test takes its own
//! free port, so parallel runs do not collide.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use shared_proto::auth;
use shared_proto::deploy::{Body, Envelope, FlashReply, Refusal};
use zenoh::Wait;

mod common;

use common::{Dir, Proc, Procs, free_port, scratch_dir, scratch_example};

const STATION: &str = env!("CARGO_BIN_EXE_rule-station");
const CAR: &str = env!("CARGO_BIN_EXE_rule-car");

/// A copy of `examples/<name>` in a fresh directory (each test writes its
/// own out/), with a station key pair (station.key and station.pub) and
/// the robots enrolled (robots.pub and robots/NAME.key), where the station
/// and the cars look by default.
fn example(name: &str) -> Dir {
    let dir = Dir(scratch_example("deploy", name, name));
    keygen(dir.path());
    dir
}

/// `rule-station keygen` and `rule-station enroll mission.toml` in `dir`.
fn keygen(dir: &Path) {
    for args in [&["keygen"][..], &["enroll", "mission.toml"]] {
        let o = Command::new(STATION).current_dir(dir).args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

fn car(dir: &Path, name: &str, port: u16) -> Proc {
    car_with(dir, name, port, &[])
}

/// [`car`] with more flags; a time limit in `more` replaces the default.
fn car_with(dir: &Path, name: &str, port: u16, more: &[String]) -> Proc {
    car_cmd(dir, name, port, true, more)
}

/// A car process that ends after one plan (`once`) or waits for the next
/// flash until its idle limit (a team that may be replanned).
fn car_cmd(dir: &Path, name: &str, port: u16, once: bool, more: &[String]) -> Proc {
    let mut c = Command::new(CAR);
    c.current_dir(dir)
        .args(["--name", name, "--mission", "mission.toml", "--tick-ms", "2"])
        .args(once.then_some("--once"))
        .args(["--connect", &format!("tcp/127.0.0.1:{port}")]);
    for (flag, value) in [("--idle-timeout", "60"), ("--run-timeout", "90")] {
        if !more.iter().any(|m| m == flag) {
            c.args([flag, value]);
        }
    }
    Proc::spawn(c.args(more).stdout(Stdio::null()))
}

fn deploy(dir: &Path, port: u16) -> Command {
    deploy_with(dir, &["--listen", &format!("tcp/127.0.0.1:{port}")], "20")
}

/// `rule-station deploy --json` with the network options `net`, simulated
/// time running `scale` times as fast as the wall clock.
fn deploy_with(dir: &Path, net: &[&str], scale: &str) -> Command {
    let mut c = Command::new(STATION);
    c.current_dir(dir)
        .args(["deploy", "task.re", "--json", "--timeout", "90"])
        .args(["--time-scale", scale])
        .args(["--wait", "20"])
        .args(net);
    c
}

fn robot_names(dir: &Path) -> Vec<String> {
    let mission = rule_station::mission::Mission::load(&dir.join("mission.toml")).unwrap();
    mission.robots.iter().map(|r| r.name.clone()).collect()
}

/// `rule-station compile task.re` in `dir`: the tables in `dir/out/`.
fn compile(dir: &Path) {
    compile_task(dir, "task.re");
}

/// `rule-station compile TASK` in `dir` (a regular expression or a formula).
fn compile_task(dir: &Path, task: &str) {
    let out = Command::new(STATION).current_dir(dir).args(["compile", task]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn json_of(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| {
        panic!(
            "no JSON verdict ({e}): stdout {stdout}\nstderr {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn finish(mut procs: Procs) -> Vec<String> {
    procs
        .0
        .drain(..)
        .map(|c| {
            let (status, err) = c.output();
            assert!(status.success(), "a car failed ({status}):\n{err}");
            err
        })
        .collect()
}

/// The flags of a car whose brain is the firmware image on an emulated
/// board (built by `.ci/run` before the tests).
fn board_args() -> Vec<String> {
    let elf = common::repo().join("firmware/target/thumbv7em-none-eabihf/release/rule-board");
    assert!(elf.exists(), "no firmware image at {}: run .ci/run", elf.display());
    vec!["--board".into(), "qemu".into(), "--firmware".into(), elf.display().to_string()]
}

/// A team of `examples/<example_name>` in which the cars named in
/// `boards` run on emulated boards: the station flashes, starts and judges
/// them as any car; each board car flashed its table to its board over
/// the board's link.
fn run_mixed_team(example_name: &str, boards: &[&str]) {
    let dir = example(example_name);
    let port = free_port();
    let names = robot_names(dir.path());
    let mut procs = Procs::default();
    for n in &names {
        let more = if boards.contains(&n.as_str()) { board_args() } else { Vec::new() };
        procs.0.push(car_with(dir.path(), n, port, &more));
    }
    let out = deploy(dir.path(), port).output().unwrap();
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    let logs = finish(procs);
    for (n, log) in names.iter().zip(&logs) {
        let on_board = boards.contains(&n.as_str());
        assert_eq!(log.contains("the board took the table over its link"), on_board, "{n}: {log}");
        assert!(log.contains("plan done"), "{n}: {log}");
        if on_board {
            assert!(log.contains("board: rule-board"), "{n}: {log}");
            // At its end the board says how deep its stack went.
            let peak: u32 = log
                .split("board: stack peak ")
                .nth(1)
                .and_then(|r| r.split_whitespace().next())
                .and_then(|p| p.parse().ok())
                .unwrap_or_else(|| panic!("{n} never said its stack peak: {log}"));
            assert!(peak > 0 && peak < 8 * 1024, "{n}: stack peak {peak}");
        }
    }
}

#[test]
fn a_team_of_board_cars_and_host_cars_deploys_the_paper_task() {
    run_mixed_team("rule_city", &["C1"]);
}

#[test]
fn a_team_of_board_cars_and_host_cars_deploys_five_cars() {
    let dir = example("five_cars");
    let names = robot_names(dir.path());
    drop(dir);
    run_mixed_team("five_cars", &[&names[0], &names[2]]);
}

#[test]
fn a_board_car_whose_qemu_ends_is_flashed_again_and_resumes() {
    // C1's brain is its board; QEMU is killed while C1 drives (the board
    // loses power). The car process sees its link break, stops the plan,
    // launches a fresh board and waits; the station flashes it again with
    // its resume point, over the network and then over the new board's
    // link, and the run is satisfied.
    let mut s = Scene::with_boards("20", &["C1"]);
    s.until(|l| l.contains("C1 step 3/"));
    // C1's board: the QEMU whose flash image is named after C1's process.
    let pid = s.procs.0[s.index("C1")].id();
    let image = format!("rule-slot-{pid}-C1-");
    let st = Command::new("pkill").args(["-KILL", "-f", &image]).status().unwrap();
    assert!(st.success(), "no QEMU of C1's process {pid}");
    s.until(|l| l.contains("C1 stopped its plan"));
    let resumed = s.until(|l| l.contains("C1 re-flashed: resuming at step"));
    assert!(resumed_step(&resumed) >= 2, "{resumed}");
    let (v, log, procs) = s.verdict();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["reflashed"], serde_json::json!(["C1"]), "{v}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    let logs = finish(procs);
    assert!(logs[0].contains("the board is gone"), "{}", logs[0]);
    assert_eq!(logs[0].matches("the board took the table over its link").count(), 2, "{}", logs[0]);
}

/// Whether a process whose command line holds `pattern` runs, within
/// `deadline` (polled: `pgrep`).
fn runs_within(pattern: &str, want: bool, deadline: Duration) -> bool {
    let until = std::time::Instant::now() + deadline;
    loop {
        let found = Command::new("pgrep").args(["-f", pattern]).output().unwrap().status.success();
        if found == want {
            return true;
        }
        if std::time::Instant::now() > until {
            return false;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_board_car_killed_takes_its_board_with_it() {
    // SIGKILL leaves the car no time to stop its QEMU: the board's
    // watcher sees the car's end of its pipe close and ends it.
    let dir = example("rule_city");
    let mut c = car_with(dir.path(), "C1", free_port(), &board_args());
    let image = format!("rule-slot-{}-C1-", c.id());
    let booted = c.says_within("board: rule-board", Duration::from_secs(30));
    assert!(booted && runs_within(&image, true, Duration::ZERO), "the board never started");
    c.kill();
    assert!(runs_within(&image, false, Duration::from_secs(10)), "the board outlived its car");
}

#[test]
fn an_idle_board_car_whose_qemu_ends_starts_a_fresh_board_and_deploys() {
    // Before any flash, C1's board dies; the car finds out within a second
    // (it asks the board who it is), launches another, and the team then
    // deploys as ever.
    let dir = example("rule_city");
    let port = free_port();
    let mut procs = Procs::default();
    procs.0.push(car_with(dir.path(), "C1", port, &board_args()));
    procs.0.push(car(dir.path(), "C2", port));
    let first = format!("rule-slot-{}-C1-0", procs.0[0].id());
    // Once the board has said who it is.
    let booted = procs.0[0].says_within("board: rule-board", Duration::from_secs(30));
    assert!(booted, "the board never started: {}", procs.0[0].log());
    let st = Command::new("pkill").args(["-KILL", "-f", &first]).status().unwrap();
    assert!(st.success());
    let second = format!("rule-slot-{}-C1-1", procs.0[0].id());
    if !runs_within(&second, true, Duration::from_secs(30)) {
        panic!("no fresh board: {}", procs.0.remove(0).kill_for_log());
    }
    let out = deploy(dir.path(), port).output().unwrap();
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    let logs = finish(procs);
    assert!(logs[0].contains("the board is gone"), "{}", logs[0]);
}

#[test]
fn rule_car_via_router_needs_the_router_and_listens_nowhere() {
    let dir = example("rule_city");
    let run = |more: &[&str]| {
        Proc::spawn(
            Command::new(CAR)
                .current_dir(dir.path())
                .args(["--name", "C1", "--mission", "mission.toml", "--via-router"])
                .args(more)
                .stdout(Stdio::null()),
        )
        .output()
    };
    let (status, err) = run(&[]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--via-router") && err.contains("--connect"), "{err}");
    let (status, err) = run(&["--connect", "tcp/127.0.0.1:1", "--listen", "tcp/127.0.0.1:0"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--listen"), "{err}");
}

#[test]
fn rule_car_names_a_missing_firmware_image() {
    let dir = example("rule_city");
    let (status, err) = Proc::spawn(
        Command::new(CAR)
            .current_dir(dir.path())
            .args(["--name", "C1", "--mission", "mission.toml", "--board", "qemu"])
            .args(["--firmware", "no-such.elf"])
            .stdout(Stdio::null()),
    )
    .output();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--firmware") && err.contains("no-such.elf"), "{err}");
    // An image for a car whose brain is the host's is a mistake, named.
    let (status, err) = Proc::spawn(
        Command::new(CAR)
            .current_dir(dir.path())
            .args(["--name", "C1", "--mission", "mission.toml", "--firmware", "x.elf"])
            .stdout(Stdio::null()),
    )
    .output();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--firmware") && err.contains("--board qemu"), "{err}");
}

fn run_team(example_name: &str) {
    run_team_in(&example(example_name));
}

fn run_team_in(dir: &Dir) {
    let port = free_port();
    let names = robot_names(dir.path());
    assert!(names.len() >= 2, "{names:?}");
    let mut procs = Procs::default();
    for n in &names {
        procs.0.push(car(dir.path(), n, port));
    }
    let out = deploy(dir.path(), port).output().unwrap();
    let v = json_of(&out);
    if v["verdict"] != "satisfied" {
        let cars: Vec<String> = procs.0.drain(..).map(Proc::kill_for_log).collect();
        panic!(
            "{v}\n{}\nthe cars said:\n{}",
            String::from_utf8_lossy(&out.stderr),
            cars.join("\n---\n")
        );
    }
    assert_eq!(v["accepted"], true);
    assert!(v["safety_violations"].as_array().unwrap().is_empty());
    assert!(!v["word"].as_array().unwrap().is_empty());
    assert!(out.status.success());
    let logs = finish(procs);
    for (n, log) in names.iter().zip(&logs) {
        // The car says it is connected, flashed, started, and done.
        for said in ["connected to", "flashed: plan", "started at step 0", "plan done"] {
            assert!(log.contains(said), "{n} never said `{said}`: {log}");
        }
        assert!(log.contains("meeting for "), "{n} said nothing of its meetings: {log}");
    }
}

#[test]
fn rule_car_checks_its_flags_before_it_connects() {
    let dir = example("rule_city");
    for (flag, bad) in [
        ("--speed", "0"),
        ("--speed", "nan"),
        ("--run-timeout", "-1"),
        ("--idle-timeout", "inf"),
        ("--tick-ms", "0"),
        ("--service-ms", "99999999999"),
    ] {
        let arg = format!("{flag}={bad}");
        let o = Command::new(CAR)
            .args(["--name", "C1", "--mission", dir.path().join("mission.toml").to_str().unwrap()])
            .arg(&arg)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{arg}: {e}");
        assert!(e.contains(flag), "{arg}: {e}");
    }
}

#[test]
fn a_car_logs_at_the_level_asked() {
    let dir = example("rule_city");
    let port = free_port();
    let run = |extra: &[&str]| {
        let out = Command::new(CAR)
            .current_dir(dir.path())
            .args(["--name", "C1", "--mission", "mission.toml", "--idle-timeout", "1"])
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
            .args(extra)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(3), "idle: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let normal = run(&[]);
    assert!(normal.contains("waiting to be flashed") && normal.contains("INFO"), "{normal}");
    assert!(normal.contains("no plan started within the idle timeout"), "{normal}");
    assert!(!normal.contains("zenoh::"), "zenoh's own log only with -vv: {normal}");
    let quiet = run(&["-q"]);
    assert!(!quiet.contains("waiting to be flashed"), "{quiet}");
    assert!(quiet.contains("WARN") && quiet.contains("no plan started"), "{quiet}");
}

#[test]
fn paper_team_deploys_and_satisfies_the_task() {
    run_team("rule_city");
}

#[test]
fn five_cars_deploy_and_satisfy_the_task() {
    run_team("five_cars");
}

#[test]
fn a_team_too_wide_for_a_task_dfa_deploys() {
    // 24 robots, rounds of one request each in any order, then one shared
    // by all: the task's DFA would have 2^24 states, so the compiler builds
    // it on demand and the station judges the word by derivatives.
    use rule_station::generate::{Family, mission};
    let g = mission(Family::Joined, 24, 1, 2, 7);
    let dir = Dir(scratch_dir("deploy", "wide"));
    std::fs::write(dir.path().join("mission.toml"), &g.mission).unwrap();
    std::fs::write(dir.path().join("task.re"), &g.task).unwrap();
    keygen(dir.path());
    let out = Command::new(STATION)
        .current_dir(dir.path())
        .args(["compile", "task.re"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && said.contains("built on demand"), "{said}");
    // A mesh of 25 peers on two cores: with zenoh's default queues (256
    // frames) a slow pass of a loop closed links, and the judge never
    // heard a car come (3 runs of 3 on 2026-12-24); see sim_hal::net::QUEUE.
    run_team_in(&dir);
}

#[test]
fn flash_then_monitor_as_separate_station_runs() {
    // compile, flash and monitor are three processes; the cars reconnect to
    // each station run (the same endpoint) and keep their tables between.
    flash_then_monitor("task.re");
}

#[test]
fn flash_then_monitor_a_task_written_as_a_formula() {
    // The paper's task as a formula: flash and monitor find task.ltl beside
    // out/ (task.re is there too) by the tables' plan hash, and the station
    // judges the run by the formula.
    flash_then_monitor("task.ltl");
}

fn flash_then_monitor(task: &str) {
    let dir = example("rule_city");
    let port = free_port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut procs = Procs::default();
    for n in robot_names(dir.path()) {
        procs.0.push(car(dir.path(), &n, port));
    }
    let station =
        |args: &[&str]| Command::new(STATION).current_dir(dir.path()).args(args).output().unwrap();
    compile_task(dir.path(), task);
    let out = station(&["flash", "out", "--wait", "20", "--listen", &listen]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("C1: took its table") && said.contains("C2: took its table"), "{said}");
    let out = station(&[
        "monitor",
        "out",
        "--json",
        "--time-scale",
        "20",
        "--timeout",
        "90",
        "--wait",
        "20",
        "--listen",
        &listen,
    ]);
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success());
    let progress = String::from_utf8_lossy(&out.stderr);
    assert!(progress.contains("C1 step 1/") && progress.contains(": done"), "{progress}");
    finish(procs);
}

/// A zenoh session in router mode (as zenohd at a site) listening on
/// 127.0.0.1:`port`, and its endpoint.
fn router(port: u16) -> (zenoh::Session, String) {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    (zenoh::open(c).wait().unwrap(), endpoint)
}

#[test]
fn a_router_in_the_middle_works() {
    // A site's router (here a zenoh session in router mode, as zenohd would
    // be): the station and the cars all connect to it.
    let dir = example("rule_city");
    let port = free_port();
    let (_router, endpoint) = router(port);
    let mut procs = Procs::default();
    for n in robot_names(dir.path()) {
        procs.0.push(car(dir.path(), &n, port));
    }
    let out = deploy_with(dir.path(), &["--connect", &endpoint], "20").output().unwrap();
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    finish(procs);
}

#[test]
fn two_missions_on_one_network_never_mix() {
    // One network: the paper's station listens, everything else connects
    // to it, five cars' station included. Both teams have a car named C1.
    let paper = example("rule_city");
    let five = example("five_cars");
    let port = free_port();
    let mut procs = Procs::default();
    for dir in [&paper, &five] {
        for n in robot_names(dir.path()) {
            procs.0.push(car(dir.path(), &n, port));
        }
    }
    let a =
        deploy(paper.path(), port).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let b = deploy_with(five.path(), &["--connect", &endpoint], "20").output().unwrap();
    let a = a.wait_with_output().unwrap();
    for out in [&a, &b] {
        let v = json_of(out);
        assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    }
    // Each team's word is its own task's.
    let words = |out: &Output| json_of(out)["word"].as_array().unwrap().len();
    assert!(words(&a) > 0 && words(&b) > 0);
    finish(procs);
}

/// Runs the paper's team with `deploy` at time scale `scale`; kills `victim` at the first
/// progress line `kill_at` accepts, and starts it again at the first line
/// `restart_at` accepts (after the kill). Returns the verdict and the log.
fn kill_and_restart(
    scale: &str,
    victim: &str,
    kill_at: impl Fn(&str) -> bool,
    restart_at: impl Fn(&str) -> bool,
) -> (serde_json::Value, String) {
    let (v, log, procs) = kill_and_restart_with(scale, &[], victim, kill_at, restart_at);
    finish(procs);
    (v, log)
}

/// [`kill_and_restart`] with extra `deploy` options; the cars are left to
/// the caller.
fn kill_and_restart_with(
    scale: &str,
    extra: &[&str],
    victim: &str,
    kill_at: impl Fn(&str) -> bool,
    restart_at: impl Fn(&str) -> bool,
) -> (serde_json::Value, String, Procs) {
    let mut s = Scene::new(scale, extra, &[]);
    s.until(kill_at);
    s.kill(victim);
    s.until(restart_at);
    s.restart(victim);
    s.verdict()
}

/// A monitored run of the paper's team, driven by the station's progress
/// lines: a test waits for a line, then does something to a car or to the
/// station, and at the end takes the verdict.
struct Scene {
    dir: Dir,
    port: u16,
    names: Vec<String>,
    procs: Procs,
    car_args: Vec<String>,
    /// The cars whose brain is the firmware on an emulated board.
    boards: Vec<String>,
    station: Option<Child>,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
    /// The site's router, when the scene has one.
    _router: Option<zenoh::Session>,
}

impl Scene {
    /// The cars of `examples/rule_city` (with `car_args` beside the usual
    /// bounds) and `deploy` at time scale `scale` with `extra` options.
    fn new(scale: &str, extra: &[&str], car_args: &[&str]) -> Scene {
        Scene::start("rule_city", scale, extra, car_args, false)
    }

    /// As [`Scene::new`], with the team of `examples/<example>`, whose cars
    /// wait for the next flash after a plan (a replan's) until they have
    /// been idle 30 s.
    fn of(example: &str, scale: &str, extra: &[&str]) -> Scene {
        Scene::start(example, scale, extra, &["--stay", "--idle-timeout", "30"], false)
    }

    /// As [`Scene::new`], with a site's router on the port that the cars
    /// and the station connect to.
    fn via_router(scale: &str, extra: &[&str], car_args: &[&str]) -> Scene {
        Scene::start("rule_city", scale, extra, car_args, true)
    }

    /// As [`Scene::new`], the cars named in `boards` running their
    /// firmware on an emulated board (`rule-car --board qemu`).
    fn with_boards(scale: &str, boards: &[&str]) -> Scene {
        Scene::start_with("rule_city", scale, &[], &[], false, boards)
    }

    fn start(
        example_name: &str,
        scale: &str,
        extra: &[&str],
        car_args: &[&str],
        routed: bool,
    ) -> Scene {
        Scene::start_with(example_name, scale, extra, car_args, routed, &[])
    }

    fn start_with(
        example_name: &str,
        scale: &str,
        extra: &[&str],
        car_args: &[&str],
        routed: bool,
        boards: &[&str],
    ) -> Scene {
        let boards: Vec<String> = boards.iter().map(|b| (*b).to_owned()).collect();
        let dir = example(example_name);
        let port = free_port();
        let router = routed.then(|| router(port).0);
        let names = robot_names(dir.path());
        let car_args: Vec<String> = car_args.iter().map(|a| (*a).to_owned()).collect();
        let mut procs = Procs::default();
        for n in &names {
            procs.0.push(Scene::car(dir.path(), n, port, &car_args, boards.contains(n)));
        }
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let at = if routed { "--connect" } else { "--listen" };
        let mut station = deploy_with(dir.path(), &[at, &endpoint], scale)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, lines) = mpsc::channel();
        let stderr = station.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Scene {
            dir,
            port,
            names,
            procs,
            car_args,
            boards,
            station: Some(station),
            lines,
            seen: Vec::new(),
            _router: router,
        }
    }

    /// Waits for the station's first line (from now on) that `pred`
    /// accepts, and returns it.
    fn until(&mut self, pred: impl Fn(&str) -> bool) -> String {
        loop {
            let line = self.lines.recv_timeout(Duration::from_secs(60)).unwrap_or_else(|_| {
                panic!("the station went quiet; it said:\n{}", self.seen.join("\n"))
            });
            self.seen.push(line.clone());
            if pred(&line) {
                return line;
            }
        }
    }

    /// A car of the scene: `--stay` in `car_args` (the scene's own marker)
    /// leaves `--once` out.
    fn car(dir: &Path, name: &str, port: u16, car_args: &[String], board: bool) -> Proc {
        let stay = car_args.iter().any(|a| a == "--stay");
        let mut more: Vec<String> = car_args.iter().filter(|a| *a != "--stay").cloned().collect();
        if board {
            more.extend(board_args());
        }
        car_cmd(dir, name, port, !stay, &more)
    }

    fn index(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap()
    }

    fn kill(&mut self, name: &str) {
        let k = self.index(name);
        self.procs.0[k].kill();
    }

    fn restart(&mut self, name: &str) {
        let k = self.index(name);
        let board = self.boards.iter().any(|b| b == name);
        self.procs.0[k] = Scene::car(self.dir.path(), name, self.port, &self.car_args, board);
    }

    /// Sends `signal` to car `name` (`STOP` freezes it, `CONT` thaws it),
    /// with procps' kill(1).
    fn signal(&mut self, name: &str, signal: &str) {
        let pid = self.procs.0[self.index(name)].id().to_string();
        let st = Command::new("kill").args(["-s", signal, &pid]).status().unwrap();
        assert!(st.success(), "kill -s {signal} {pid}");
    }

    /// Cuts every TCP connection of car `name`'s process (to the station
    /// and to the other cars), as a network that drops them would:
    /// iproute2's `ss -K` destroys the sockets (this needs root, as the
    /// network namespaces of other tests do). Asserts it cut its link to
    /// the station and, with `peers`, one to another car, and that they
    /// are gone.
    fn cut_links(&mut self, name: &str, peers: bool) {
        let pid = format!("pid={},", self.procs.0[self.index(name)].id());
        let ss = |args: &[&str]| {
            let o = Command::new("ss").args(args).output().expect("iproute2's ss");
            assert!(o.status.success(), "ss {args:?}: {}", String::from_utf8_lossy(&o.stderr));
            String::from_utf8_lossy(&o.stdout).into_owned()
        };
        let port = |addr: &str| addr.rsplit(':').next().unwrap_or_default().to_owned();
        let station = self.port.to_string();
        let mine: Vec<(String, String)> = ss(&["-tnpH", "state", "established"])
            .lines()
            .filter(|l| l.contains(&pid))
            .filter_map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                Some((port(f.get(2)?), port(f.get(3)?)))
            })
            .collect();
        assert!(mine.iter().any(|(_, p)| *p == station), "{name} has no link to the station");
        assert!(!peers || mine.len() >= 2, "{name} has no link to another car: {mine:?}");
        for (local, peer) in &mine {
            let filter = format!("( sport = :{local} and dport = :{peer} )");
            ss(&["-K", "-tnH", "state", "established", &filter]);
        }
        let left = ss(&["-tnH", "state", "established"]);
        for (local, peer) in &mine {
            let pair = format!("127.0.0.1:{local} 127.0.0.1:{peer}");
            let squeezed: Vec<String> =
                left.lines().map(|l| l.split_whitespace().collect::<Vec<_>>().join(" ")).collect();
            assert!(
                !squeezed.iter().any(|l| l.contains(&pair)),
                "ss -K did not cut {pair} (a kernel without socket destroy?):\n{left}"
            );
        }
    }

    /// Waits until car `name` has been at `at` and left it (a line of its
    /// progress at another vertex), then kills it for good.
    fn kill_after_leaving(&mut self, name: &str, at: &str) {
        let (who, there) = (format!("{name} step "), format!(" at {at}:"));
        self.until(|l| l.contains(&who) && l.contains(&there));
        self.until(|l| l.contains(&who) && !l.contains(&there));
        self.kill(name);
    }

    /// The logs of the cars (which wait for a next flash: they are
    /// stopped here).
    fn car_logs(procs: Procs) -> Vec<String> {
        let mut procs = procs;
        procs.0.drain(..).map(Proc::kill_for_log).collect()
    }

    /// Kills the station itself.
    fn kill_station(&mut self) {
        let mut st = self.station.take().unwrap();
        st.kill().unwrap();
        st.wait().unwrap();
    }

    /// The station's JSON verdict, its log, and the cars.
    fn verdict(mut self) -> (serde_json::Value, String, Procs) {
        let out = self.station.take().unwrap().wait_with_output().unwrap();
        // The reader ends with the station's stderr.
        while let Ok(line) = self.lines.recv_timeout(Duration::from_secs(10)) {
            self.seen.push(line);
        }
        let log = self.seen.join("\n");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let line = stdout.lines().last().unwrap_or_default();
        let v = serde_json::from_str(line).unwrap_or_else(|e| {
            panic!("no JSON verdict ({e}): stdout {stdout}\nthe station said:\n{log}")
        });
        (v, log, std::mem::take(&mut self.procs))
    }
}

#[test]
fn links_that_drop_mid_run_are_mended_and_no_event_is_lost() {
    // Every link of C1 (to the station, and to C2) drops while it drives
    // to its first meeting, and again after it. C1 connects to the station
    // again; the cars' own link is not mended (zenoh's gossip), but the
    // station passes their wait-and-leave frames on and says both are on
    // the network, so they meet; events lost on the way are asked for
    // again; the word is the run's.
    let mut s = Scene::new("20", &[], &[]);
    s.until(|l| l.contains("C1 step 2/"));
    s.cut_links("C1", true);
    s.until(|l| l.contains("C1 step 8/"));
    s.cut_links("C1", false);
    let (v, log, procs) = s.verdict();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["word"], serde_json::json!(["H1", "L1", "L2", "H2", "L3", "L1"]), "{v}\n{log}");
    assert!(!log.contains("never came"), "{log}");
    finish(procs);
}

#[test]
fn without_reflash_a_restarted_car_aborts_the_run_cleanly() {
    let (v, log, mut procs) = kill_and_restart_with(
        "20",
        &["--no-reflash"],
        "C2",
        |l| l.contains("C2 step 3/"),
        |l| l.contains("C2 LOST"),
    );
    assert_eq!(v["verdict"], "aborted", "{v}\n{log}");
    assert!(v["reason"].as_str().unwrap().contains("C2 restarted"), "{v}");
    // C1 hears the abort, stops and ends by itself, saying so.
    let (status, err) = procs.0.remove(0).output();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("plan aborted"), "{err}");
}

#[test]
fn a_car_killed_while_driving_is_detected_and_resumed() {
    let (v, log) =
        kill_and_restart("20", "C2", |l| l.contains("C2 step 3/"), |l| l.contains("C2 LOST"));
    assert!(log.contains("C2 re-flashed: resuming at step"), "{log}");
    assert_eq!(v["reflashed"], serde_json::json!(["C2"]), "{v}");
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty());
}

#[test]
fn a_shared_request_waits_for_a_car_that_died_at_the_meeting() {
    // C1 reaches the meeting place of H1 first and waits for C2 (the
    // paper's plans); it dies there. C2 arrives and must wait for it; C1
    // comes back, is re-flashed at the meeting, and they serve H1 together.
    // Time runs 5x: C1 waits alone about 2 s, time enough to kill it there.
    let (v, log) = kill_and_restart(
        "5",
        "C1",
        |l| l.contains("C1 step") && l.contains("meeting, waiting for C2"),
        |l| l.contains("C2 step") && l.contains("meeting, waiting for C1"),
    );
    assert!(log.contains("C1 LOST"), "{log}");
    assert!(
        log.contains("C1 re-flashed: resuming at step") && log.contains("already there"),
        "{log}"
    );
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    assert_eq!(v["word"][0], "H1", "{v}");
}

/// The step of a "re-flashed: resuming at step N" line.
fn resumed_step(line: &str) -> u32 {
    let rest = line.split("resuming at step ").nth(1).expect("a resume line");
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn a_car_frozen_at_a_meeting_is_lost_then_back_and_the_run_is_satisfied() {
    // C1 waits at H1's meeting; frozen (SIGSTOP) past its zenoh lease, it
    // is lost. Thawed, it finds the gap past its fence (the station might
    // have given its plan to another process), stops the plan, and is
    // flashed again where it was: no "serviced while down", and the two
    // serve H1 together.
    // Through a site's router, the cars its clients (`--via-router`): in a
    // mesh of peers (even with a router among them), a car thawed after its
    // lease does not always find its peers' links again under load (zenoh
    // gossip), and would then wait at the meeting for good.
    let mut s = Scene::via_router("5", &[], &["-v", "--via-router"]);
    s.until(|l| l.contains("C1 step") && l.contains("meeting, waiting for C2"));
    s.signal("C1", "STOP");
    s.until(|l| l.contains("C1 LOST"));
    s.signal("C1", "CONT");
    s.until(|l| l.contains("C1 stopped its plan"));
    let resumed = s.until(|l| l.contains("C1 re-flashed: resuming at step"));
    assert!(resumed.contains("already there"), "{resumed}");
    let (v, log, mut procs) = s.verdict();
    if v["verdict"] != "satisfied" {
        let cars: Vec<String> = procs.0.drain(..).map(|c| c.output().1).collect();
        panic!("{v}\n{log}\n{}", cars.join("\n----\n"));
    }
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    assert_eq!(v["reflashed"], serde_json::json!(["C1"]), "{v}");
    assert_eq!(v["word"][0], "H1", "{v}");
    finish(procs);
}

#[test]
fn a_car_killed_twice_in_a_row_resumes_where_it_was_both_times() {
    let mut s = Scene::new("20", &[], &[]);
    s.until(|l| l.contains("C2 step 3/"));
    s.kill("C2");
    s.until(|l| l.contains("C2 LOST"));
    s.restart("C2");
    let first = resumed_step(&s.until(|l| l.contains("C2 re-flashed: resuming at step")));
    // At once, before the new process has gone anywhere.
    s.kill("C2");
    s.until(|l| l.contains("C2 LOST"));
    s.restart("C2");
    let second = resumed_step(&s.until(|l| l.contains("C2 re-flashed: resuming at step")));
    assert!(first > 0 && second >= first, "resumed at {first}, then at {second}");
    let (v, log, procs) = s.verdict();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["reflashed"], serde_json::json!(["C2", "C2"]), "{v}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    finish(procs);
}

#[test]
fn cars_that_give_up_end_the_run_aborted_naming_the_car() {
    // Real time and a 3 s run limit: the cars give the plan up long before
    // it ends, and the station says so at once instead of waiting out its
    // --timeout (90 s).
    let s = Scene::new("1", &[], &["--run-timeout", "3"]);
    let (v, log, mut procs) = s.verdict();
    assert_eq!(v["verdict"], "aborted", "{v}\n{log}");
    let reason = v["reason"].as_str().unwrap();
    assert!(reason.contains("gave the plan up at step"), "{v}");
    assert!(reason.starts_with("C1") || reason.starts_with("C2"), "{v}");
    assert!(v["seconds"].as_f64().unwrap() < 60.0, "{v}");
    // The car the reason names gave up; the other gave up too, or heard
    // the station's abort first (its own limit may be a few milliseconds
    // later: the cars started apart). Both end with code 1.
    let first = if reason.starts_with("C1") { 0 } else { 1 };
    for (k, c) in procs.0.drain(..).enumerate() {
        let (status, err) = c.output();
        assert_eq!(status.code(), Some(1), "{err}");
        if k == first {
            assert!(err.contains("gave the plan up"), "{err}");
        } else {
            assert!(err.contains("gave the plan up") || err.contains("plan aborted"), "{err}");
        }
    }
}

#[test]
fn when_the_station_dies_mid_run_the_cars_finish_their_plans() {
    // The station is killed while both cars drive; they keep to the
    // lights' rule of the start on their own and finish, as
    // docs/deployment.md says.
    let mut s = Scene::new("20", &[], &[]);
    s.until(|l| l.contains("C1 step 2/"));
    s.kill_station();
    let logs = finish(std::mem::take(&mut s.procs));
    for (name, log) in ["C1", "C2"].iter().zip(&logs) {
        assert!(log.contains("plan done"), "{name}: {log}");
    }
}

/// The test's own zenoh peer, listening where the car connects.
fn peer(port: u16) -> zenoh::Session {
    sim_hal::net::open(&sim_hal::net::Endpoints {
        connect: vec![],
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        security: None,
    })
    .unwrap()
}

fn ask_raw(session: &zenoh::Session, key: &str, payload: Vec<u8>) -> Vec<u8> {
    let querier = session.declare_querier(key).timeout(Duration::from_secs(10)).wait().unwrap();
    while !querier.matching_status().wait().unwrap().matching() {
        std::thread::yield_now();
    }
    let replies = querier.get().payload(payload).wait().unwrap();
    let reply = replies.recv().expect("the car did not answer");
    reply.result().expect("an error reply").payload().to_bytes().into_owned()
}

/// The message of a car's answer (every answer is signed by its robot).
fn answer(bytes: &[u8]) -> &[u8] {
    auth::split(bytes).expect("a signed answer").0
}

fn ask(session: &zenoh::Session, key: &str, payload: Vec<u8>, mission: u64) -> FlashReply {
    match Envelope::decode(answer(&ask_raw(session, key, payload)), mission).unwrap().body {
        Body::FlashReply(r) => r,
        other => panic!("not a flash reply: {other:?}"),
    }
}

fn station_key(dir: &Path) -> auth::StationKey {
    rule_station::keys::load_secret(&dir.join("station.key")).unwrap()
}

#[test]
fn a_car_refuses_unsigned_replayed_malformed_foreign_and_corrupt_flashes() {
    let dir = example("rule_city");
    let port = free_port();
    let session = peer(port);
    let mut procs = Procs::default();
    procs.0.push(car(dir.path(), "C1", port));
    let src = std::fs::read_to_string(dir.path().join("mission.toml")).unwrap();
    let mission = rule_station::synthesis::strategy::mission_file_hash(&src);
    let key = "rule/rule-city/car/C1/table";
    let station = station_key(dir.path());
    let sign = |env: Envelope<'_>| auth::signed(&env.to_vec(), &station);
    // Not a message at all; a message nobody signed; one signed by another key.
    assert_eq!(
        ask(&session, key, b"hello".to_vec(), mission),
        FlashReply::Refused(Refusal::Unauthenticated)
    );
    compile(dir.path());
    let table = std::fs::read(dir.path().join("out/C1.strat")).unwrap();
    let hello = ask_raw(&session, key, sign(Envelope { mission, body: Body::Hello }));
    let enrolled = rule_station::keys::Enrolled::load(&dir.path().join("robots.pub")).unwrap();
    let m = rule_station::mission::Mission::load(&dir.path().join("mission.toml")).unwrap();
    let keys = enrolled.of(&m).unwrap();
    let c1 = keys[0];
    let Body::HelloReply(h) = Envelope::decode(
        auth::open_car_signed(&hello, &c1, auth::Context::Hello).expect("signed by C1"),
        mission,
    )
    .unwrap()
    .body
    else {
        panic!("no hello reply")
    };
    assert_eq!(h.robot, 0);
    let identities: &'static [u8] =
        keys.iter().flat_map(|k| k.to_bytes()).collect::<Vec<u8>>().leak();
    let flash = |boot: [u8; 32], table: &'static [u8]| Envelope {
        mission,
        body: Body::Flash { robot: 0, run: 7, boot, resume: None, table, identities },
    };
    let table: &'static [u8] = table.leak();
    let good = flash(h.boot, table);
    assert_eq!(
        ask(&session, key, good.to_vec(), mission),
        FlashReply::Refused(Refusal::Unauthenticated),
        "unsigned"
    );
    let intruder = auth::StationKey::from_secret([1; 32]);
    assert_eq!(
        ask(&session, key, auth::signed(&good.to_vec(), &intruder), mission),
        FlashReply::Refused(Refusal::Unauthenticated),
        "signed by another station"
    );
    // Signed, but for another process of C1 (a recording of an earlier flash).
    let other_boot = [5; 32];
    assert_eq!(
        ask(&session, key, sign(flash(other_boot, table)), mission),
        FlashReply::Refused(Refusal::NotThisProcess)
    );
    // Another mission file.
    let mut foreign = flash(h.boot, table);
    foreign.mission ^= 1;
    assert_eq!(
        ask(&session, key, sign(foreign), mission),
        FlashReply::Refused(Refusal::ForeignMissionFile { found: mission ^ 1 })
    );
    // A signed flash of a damaged table.
    let mut damaged = table.to_vec();
    let last = damaged.len() - 1;
    damaged[last] ^= 0xff;
    assert!(matches!(
        ask(&session, key, sign(flash(h.boot, damaged.leak())), mission),
        FlashReply::Refused(Refusal::Table(shared_proto::table::TableError::BadCrc { .. }))
    ));
    // Another robot's table.
    let other = std::fs::read(dir.path().join("out/C2.strat")).unwrap();
    assert!(matches!(
        ask(&session, key, sign(flash(h.boot, other.leak())), mission),
        FlashReply::Refused(Refusal::Table(shared_proto::table::TableError::ForeignRobot { .. }))
    ));
    // A resume point whose vertex is not where the step leaves the car.
    let bad_resume = Envelope {
        mission,
        body: match flash(h.boot, table).body {
            Body::Flash { robot, run, boot, table, identities, .. } => Body::Flash {
                robot,
                run,
                boot,
                identities,
                resume: Some(shared_proto::deploy::Resume {
                    step: 3,
                    vertex: 0,
                    arrived: true,
                    time_scale_milli: 1000,
                    light_cycle_ms: 8000,
                    lights_since_us: 0,
                }),
                table,
            },
            _ => unreachable!(),
        },
    };
    assert_eq!(
        ask(&session, key, sign(bad_resume), mission),
        FlashReply::Refused(Refusal::BadResume)
    );
    // Identity keys that do not name C1's own at its index.
    let mut swapped = flash(h.boot, table);
    let other_ids: &'static [u8] =
        keys.iter().rev().flat_map(|k| k.to_bytes()).collect::<Vec<u8>>().leak();
    if let Body::Flash { identities, .. } = &mut swapped.body {
        *identities = other_ids;
    }
    assert_eq!(
        ask(&session, key, sign(swapped), mission),
        FlashReply::Refused(Refusal::Identities)
    );
    // The good one, signed: accepted, signed by C1 for this very flash.
    let request = sign(flash(h.boot, table));
    let bytes = ask_raw(&session, key, request.clone());
    let (_, flash_sig) = auth::split(&request).unwrap();
    let inner = auth::open_car_signed(&bytes, &c1, auth::Context::Flash(flash_sig))
        .expect("an acceptance signed by C1 for this flash");
    assert!(matches!(
        Envelope::decode(inner, mission).unwrap().body,
        Body::FlashReply(FlashReply::Accepted { .. })
    ));
    let log = procs.0.remove(0).kill_for_log();
    assert_eq!(log.matches("refused a flash").count(), 9, "{log}");
    assert_eq!(log.matches("flashed: plan").count(), 1, "{log}");
    assert!(log.contains("dropped") && log.contains("unauthenticated frame"), "{log}");
}

/// An attacker on the network forges every kind of message during a run:
/// wait-and-leave frames that would make C1 serve H1 alone, flashes,
/// starts and aborts, lights, events. No car acts on any of them, the
/// station counts none, and the team satisfies the task.
#[test]
fn forged_messages_of_every_kind_are_dropped() {
    let dir = example("rule_city");
    let port = free_port();
    let src = std::fs::read_to_string(dir.path().join("mission.toml")).unwrap();
    let mission = rule_station::synthesis::strategy::mission_file_hash(&src);
    let mut procs = Procs::default();
    for name in robot_names(dir.path()) {
        procs.0.push(car(dir.path(), &name, port));
    }
    let intruder = auth::StationKey::from_secret([0x66; 32]);
    let plan = rule_station::synthesis::strategy::plan_hash(
        &src,
        &std::fs::read_to_string(dir.path().join("task.re")).unwrap(),
    );
    let env = move |body: Body<'_>| Envelope { mission, body }.to_vec();
    let stamp = shared_proto::deploy::Stamp { run: 1, seq: u64::MAX };
    let forged_sync = shared_proto::sync::SyncMessage {
        mission: plan,
        request: 0,
        occurrence: 0,
        sender: 1,
        present: shared_proto::table::PeerSet(0b11),
        ready: shared_proto::table::PeerSet(0b10),
    };
    let mut sync_bytes = [0u8; 64];
    let sync_bytes = forged_sync.encode(&mut sync_bytes).unwrap().to_vec();
    let forge = std::thread::spawn(move || {
        // The attacker: its own zenoh peer, connected to the station's
        // port once the station listens, with a key of its own.
        let t0 = std::time::Instant::now();
        let attacker = loop {
            match sim_hal::net::open(&sim_hal::net::Endpoints {
                connect: vec![format!("tcp/127.0.0.1:{port}")],
                listen: vec!["tcp/127.0.0.1:0".into()],
                security: None,
            }) {
                Ok(s) => break s,
                Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => panic!("{e}"),
            }
        };
        let until = std::time::Instant::now() + Duration::from_secs(8);
        let abort = Body::Control(stamp, shared_proto::deploy::Control::Abort { plan });
        let event = Body::Event(shared_proto::deploy::Event {
            robot: 9,
            run: 1,
            boot: 1,
            seq: 0,
            at_us: sim_hal::net::now_us(),
            kind: shared_proto::deploy::EventKind::ServiceStart { request: 1, occurrence: None },
        });
        let mut n = 0u64;
        while std::time::Instant::now() < until {
            for key in ["rule/rule-city/sync/H1/0", "rule/rule-city/sync/0/0"] {
                let _ = attacker.put(key, sync_bytes.clone()).wait();
                let mut tagged = sync_bytes.clone();
                tagged.extend_from_slice(&[0u8; 16]);
                let _ = attacker.put(key, tagged).wait();
            }
            let _ = attacker.put("rule/rule-city/control", env(abort)).wait();
            let _ =
                attacker.put("rule/rule-city/control", auth::signed(&env(abort), &intruder)).wait();
            let light = Body::Light(
                stamp,
                shared_proto::deploy::Light { vertex: 0, east_west: n % 2 == 0 },
            );
            let _ = attacker
                .put("rule/rule-city/light/I1", auth::signed(&env(light), &intruder))
                .wait();
            let mut ev = env(event);
            ev.extend_from_slice(&[0u8; 16]);
            let _ = attacker.put("rule/rule-city/car/C1/events", ev).wait();
            n += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
        n
    });
    // The station runs meanwhile (bounded by its --timeout).
    let out = deploy(dir.path(), port).output().unwrap();
    let sent = forge.join().unwrap();
    assert!(sent > 50, "the attacker sent {sent} rounds");
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}");
    assert_eq!(v["safety_violations"].as_array().map(Vec::len), Some(0), "{v}");
    assert!(v["dropped"].as_u64().unwrap_or(0) > 0, "the station counted no forgery: {v}");
    let logs = finish(procs);
    for log in &logs {
        assert!(log.contains("unauthenticated frame"), "a car counted no forgery: {log}");
        assert!(!log.contains("plan aborted"), "{log}");
    }
}

#[test]
fn the_station_names_a_missing_car_and_a_corrupt_table() {
    let dir = example("rule_city");
    let port = free_port();
    compile(dir.path());
    // Only C1 runs: the flash names C2.
    let mut procs = Procs::default();
    procs.0.push(car(dir.path(), "C1", port));
    let flash = || {
        Command::new(STATION)
            .current_dir(dir.path())
            .args(["flash", "out", "--wait", "2", "--listen", &format!("tcp/127.0.0.1:{port}")])
            .output()
            .unwrap()
    };
    let out = flash();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("car C2 is not on the network"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("C1: took its table"));
    // A corrupt table never leaves the station: exit 2, naming the file.
    let path = dir.path().join("out/C2.strat");
    let mut t = std::fs::read(&path).unwrap();
    t[30] ^= 1;
    std::fs::write(&path, t).unwrap();
    let out = flash();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("C2.strat") && err.contains("refused for robot C2"), "{err}");
}

#[test]
fn two_cars_of_one_name_are_refused_at_the_flash() {
    // Two `rule-car --name C1` on one router: both answer C1's flash, and
    // the station says so instead of starting a team with two C1s.
    let dir = example("rule_city");
    let port = free_port();
    let (router, endpoint) = router(port);
    let mut procs = Procs::default();
    for n in ["C1", "C1", "C2"] {
        procs.0.push(car(dir.path(), n, port));
    }
    // Until both C1s are on the router: a malformed flash that each
    // refuses, counted (bounded by the deadline).
    let querier = router
        .declare_querier("rule/rule-city/car/C1/table")
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let replies = querier.get().payload(b"ping".to_vec()).wait().unwrap();
        if std::iter::from_fn(|| replies.recv().ok()).count() >= 2 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the two C1 cars never both answered");
    }
    compile(dir.path());
    let out = Command::new(STATION)
        .current_dir(dir.path())
        .args(["flash", "out", "--wait", "20", "--connect", &endpoint])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("2 car processes run as C1"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("C2: took its table"));
}

#[test]
fn a_busy_port_is_one_line_naming_the_endpoint_and_the_flag() {
    let dir = example("rule_city");
    compile(dir.path());
    // Something already listens where the station wants to.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = Command::new(STATION)
        .current_dir(dir.path())
        .args(["flash", "out", "--wait", "1", "--listen", &endpoint])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(&endpoint) && err.contains("in use") && err.contains("--listen"), "{err}");
    assert!(!err.contains(".rs:"), "no source paths: {err}");
    drop(taken);
}

/// Two network namespaces joined by a veth pair, removed when dropped: a
/// "station host" and a "car host", each with its own address, as a user
/// deploys across machines.
struct TwoHosts {
    station: String,
    cars: String,
    station_ip: String,
    car_ip: String,
}

impl TwoHosts {
    fn new() -> Result<TwoHosts, String> {
        let id = std::process::id();
        let net = 1 + id % 250;
        let h = TwoHosts {
            station: format!("rs-st-{id}"),
            cars: format!("rs-car-{id}"),
            station_ip: format!("10.213.{net}.1"),
            car_ip: format!("10.213.{net}.2"),
        };
        let (vs, vc) = (format!("rvs{id}"), format!("rvc{id}"));
        let ip = |args: &[&str]| -> Result<(), String> {
            let o = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
            if o.status.success() {
                Ok(())
            } else {
                Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr)))
            }
        };
        ip(&["netns", "add", &h.station])?;
        ip(&["netns", "add", &h.cars])?;
        ip(&["link", "add", &vs, "type", "veth", "peer", "name", &vc])?;
        ip(&["link", "set", &vs, "netns", &h.station])?;
        ip(&["link", "set", &vc, "netns", &h.cars])?;
        for (ns, dev, addr) in [(&h.station, &vs, &h.station_ip), (&h.cars, &vc, &h.car_ip)] {
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(h)
    }

    /// `program args` inside namespace `ns`.
    fn command(ns: &str, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns, program]);
        c
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        // Deleting the namespaces removes the veth pair with them.
        for ns in [&self.station, &self.cars] {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
    }
}

#[test]
fn the_team_deploys_across_two_hosts() {
    // Run as root (CI is): network namespaces are the "machines". The
    // station listens on its host's address, as docs/deployment.md says
    // for several machines; the cars connect to it from theirs.
    let hosts = TwoHosts::new().unwrap_or_else(|e| {
        panic!("this test needs `ip netns` (root, iproute2); it could not set up: {e}")
    });
    let dir = example("rule_city");
    let station_at = format!("tcp/{}:7447", hosts.station_ip);
    let mut procs = Procs::default();
    for name in robot_names(dir.path()) {
        let c = Proc::spawn(
            TwoHosts::command(&hosts.cars, CAR)
                .current_dir(dir.path())
                .args(["--name", &name, "--mission", "mission.toml", "--once", "--tick-ms", "2"])
                .args(["--connect", &station_at])
                .args(["--listen", &format!("tcp/{}:0", hosts.car_ip)])
                .args(["--idle-timeout", "60", "--run-timeout", "90"])
                .stdout(Stdio::null()),
        );
        procs.0.push(c);
    }
    let out = TwoHosts::command(&hosts.station, STATION)
        .current_dir(dir.path())
        .args(["deploy", "task.re", "--json", "--timeout", "90", "--time-scale", "20"])
        .args(["--wait", "20", "--listen", &station_at])
        .output()
        .unwrap();
    let v = json_of(&out);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(v["accepted"], true);
    let logs = finish(procs);
    for log in &logs {
        assert!(log.contains("plan done"), "{log}");
    }
    drop(hosts);
}

#[test]
fn a_lifter_lost_for_good_is_replaced_and_the_cover_team_satisfies_its_task() {
    // examples/cover: C5 serves L5 and is one of the three lifters of H3.
    // Killed for good on its way to L5, it is given up after the grace:
    // the others stop, C4 serves L4 instead, and three lifters without C5
    // serve H3.
    let mut s = Scene::of("cover", "10", &["--grace", "2"]);
    s.kill_after_leaving("C5", "P4");
    let (v, log, procs) = s.verdict();
    assert!(log.contains("C5 lost for good (down longer than the grace of 2.0 s)"), "{log}");
    assert!(log.contains("replanned what is left: "), "{log}");
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["accepted"], true, "{v}");
    assert_eq!(v["lost"], serde_json::json!(["C5"]), "{v}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    let word: Vec<&str> =
        v["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert!(word.contains(&"L4") && !word.contains(&"L5"), "{word:?}");
    let h3: Vec<&&str> = word.iter().filter(|w| w.starts_with("H3@")).collect();
    assert_eq!(h3.len(), 1, "{word:?}");
    assert!(!h3[0].contains("C5"), "{word:?}");
    let logs = Scene::car_logs(procs);
    assert!(logs.iter().any(|l| l.contains("halted by the station for a replan")), "{logs:?}");
}

#[test]
fn a_crane_lost_for_good_leaves_its_pick_ups_to_the_other_crane() {
    // examples/cranes: K2 picks up at P5, then P3. Killed for good after
    // P5, its pick-up at P3 goes to K1, the other crane.
    let mut s = Scene::of("cranes", "10", &["--grace", "2"]);
    s.kill_after_leaving("K2", "P5");
    let (v, log, procs) = s.verdict();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["lost"], serde_json::json!(["K2"]), "{v}");
    let word: Vec<&str> =
        v["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert!(word.contains(&"pick5@K2") && word.contains(&"pick3@K1"), "{word:?}\n{log}");
    Scene::car_logs(procs);
}

#[test]
fn with_a_fixed_owner_lost_for_good_the_station_names_what_cannot_be_done_and_parks_the_team() {
    // examples/five_cars: C5 owns H3 with C1 and C4. Lost for good after
    // H1, the task cannot be finished: the station says which request
    // and whose, parks the four others in lots, and exits non-zero.
    let mut s = Scene::of("five_cars", "20", &["--grace", "2"]);
    s.kill_after_leaving("C5", "P4");
    let station = s.station.take().unwrap();
    let out = station.wait_with_output().unwrap();
    while let Ok(line) = s.lines.recv_timeout(Duration::from_secs(10)) {
        s.seen.push(line);
    }
    let log = s.seen.join("\n");
    let v = json_of(&out);
    assert_eq!(out.status.code(), Some(1), "{v}\n{log}");
    assert_eq!(v["verdict"], "aborted", "{v}\n{log}");
    assert_eq!(
        v["reason"],
        "with C5 lost, what is left of the task can no longer be done: it needs H3 (served by C1, C4, C5); the others parked",
        "{log}"
    );
    assert_eq!(v["word"][0], "H1", "{v}");
    assert_eq!(v["lost"], serde_json::json!(["C5"]), "{v}");
    Scene::car_logs(std::mem::take(&mut s.procs));
}

#[test]
fn an_operator_drops_a_car_with_rule_station_replan_and_the_rest_goes_on() {
    // examples/cover: the operator gives C4 up once H1 is served (`replan
    // out --drop C4`, signed with the station's key); the station stops
    // the team, replans the rest for the four others, and the task is done.
    let mut s = Scene::of("cover", "10", &[]);
    s.until(|l| l.contains("C4 step ") && l.contains(" at P4:"));
    s.until(|l| l.contains("C1 step ") && !l.contains(" at P4:") && !l.contains("step 0/"));
    let o = Command::new(STATION)
        .current_dir(s.dir.path())
        .args(["replan", "out", "--drop", "C4", "--wait", "20"])
        .args(["--connect", &format!("tcp/127.0.0.1:{}", s.port)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout)
            .contains("asked the station of cover to replan without C4")
    );
    let (v, log, procs) = s.verdict();
    assert!(log.contains("the operator dropped C4"), "{log}");
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["lost"], serde_json::json!(["C4"]), "{v}");
    let word: Vec<&str> =
        v["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert!(
        word.iter().filter(|w| w.contains("C4") && !w.starts_with("H1@")).count() == 0,
        "{word:?}"
    );
    Scene::car_logs(procs);
}

#[test]
fn rule_station_replan_checks_its_flags() {
    let dir = example("cover");
    compile(dir.path());
    let run = |args: &[&str]| {
        Command::new(STATION).current_dir(dir.path()).arg("replan").args(args).output().unwrap()
    };
    let o = run(&["out", "--drop", "C9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--drop: unknown robot `C9`"), "{o:?}");
    let o = run(&["out", "--drop", "C1,C2,C3,C4,C5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the whole team"), "{o:?}");
    let port = free_port().to_string();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let o = run(&["out", "--drop", "C1", "--wait", "1", "--listen", &endpoint]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no running car of mission cover"),
        "{o:?}"
    );
}

/// `GET path` from the live view at `addr` (HTTP/1.0: the body ends with
/// the connection); the status line and the body.
fn http_get(addr: &str, path: &str) -> (String, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    (head.lines().next().unwrap_or_default().to_owned(), body.to_owned())
}

/// Headless Chromium (Debian's `chromium`, which `.ci/run` installs) on
/// `url`, in a profile of its own under `dir`: the page's DOM once its
/// script has run and its network is done (`--virtual-time-budget`: the
/// budget's clock stands still while a load, such as an event stream, is
/// open), written to `dir/dom.html`. The browser ends by itself (its
/// budget), within `timeout` 180 s.
fn chromium_dom(dir: &Path, url: &str) -> Child {
    let profile = dir.join("chromium-profile");
    let out = std::fs::File::create(dir.join("dom.html")).unwrap();
    Command::new("timeout")
        .args(["180", "chromium", "--headless", "--no-sandbox", "--disable-gpu"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--no-first-run", "--virtual-time-budget=60000", "--dump-dom", url])
        .stdout(out)
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium (apt install chromium; .ci/run does)")
}

/// The opening tags of `dom`'s `tag` elements that carry every attribute
/// of `attrs` (`name="value"` each).
fn tags_with<'d>(dom: &'d str, tag: &str, attrs: &[&str]) -> Vec<&'d str> {
    dom.split(&format!("<{tag} "))
        .skip(1)
        .filter_map(|rest| rest.split_once('>').map(|(open, _)| open))
        .filter(|open| attrs.iter().all(|a| open.contains(a)))
        .collect()
}

/// `deploy --web 127.0.0.1:0`: the station says where its live view is;
/// it serves the live page at `/`, nothing at other paths, and at
/// `/events` the run as it goes, as server-sent events that end with the
/// run: every car's steps, C2 down when it is killed and up when it comes
/// back, its re-flash, the word the verdict gives, and the verdict. A
/// real browser follows the same run on the page from its start: at the
/// end its DOM shows the run ended, the verdict, the word, the meeting for
/// H1 at P4, C2's down time and re-flash among the faults (and none of
/// C1's), and both cars up.
#[test]
fn the_live_view_serves_the_page_and_the_run_as_it_goes() {
    let mut s = Scene::new("20", &["--web", "127.0.0.1:0"], &[]);
    let line = s.until(|l| l.starts_with("live view: http://"));
    let addr = line.trim_start_matches("live view: http://").trim_end_matches('/').to_owned();
    assert!(addr.starts_with("127.0.0.1:"), "{addr}");
    let shots = Dir(scratch_dir("deploy", "live-browser"));
    let mut browser = chromium_dom(shots.path(), &format!("http://{addr}/"));
    let (status, page) = http_get(&addr, "/");
    assert!(status.contains("200"), "{status}");
    assert!(page.contains(r#""live":true"#) && page.contains("new EventSource('events')"));
    let (status, _) = http_get(&addr, "/tables");
    assert!(status.contains("404"), "{status}");
    let stream = {
        let addr = addr.clone();
        std::thread::spawn(move || http_get(&addr, "/events"))
    };
    s.until(|l| l.contains("C2 step 3/"));
    s.kill("C2");
    s.until(|l| l.contains("C2 LOST"));
    s.restart("C2");
    let (v, log, procs) = s.verdict();
    finish(procs);
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    let (status, body) = stream.join().unwrap();
    assert!(status.contains("200"), "{status}");
    let events: Vec<serde_json::Value> = body
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .flat_map(|d| serde_json::from_str::<Vec<serde_json::Value>>(d).unwrap())
        .collect();
    let of = |kind: &str, car: &str| {
        events.iter().filter(|e| e["kind"] == kind && e["car"] == car).count()
    };
    for car in ["C1", "C2"] {
        assert!(of("reached", car) > 3, "{car}: {body}");
        assert_eq!(of("done", car), 1, "{car}");
    }
    assert_eq!((of("down", "C2"), of("up", "C2"), of("reflash", "C2")), (1, 1, 1), "{body}");
    assert_eq!(of("down", "C1"), 0);
    let word: Vec<&serde_json::Value> =
        events.iter().filter(|e| e["kind"] == "word").map(|e| &e["request"]).collect();
    assert_eq!(word, v["word"].as_array().unwrap().iter().collect::<Vec<_>>(), "{body}");
    let end = events.last().unwrap();
    assert_eq!((&end["kind"], &end["verdict"]), (&"end".into(), &"satisfied".into()), "{end}");
    assert!(events.iter().any(|e| e["kind"] == "light"));
    // What the browser showed.
    let status = browser.wait().unwrap();
    assert!(status.success(), "chromium: {status}");
    let dom = std::fs::read_to_string(shots.path().join("dom.html")).unwrap();
    assert!(!tags_with(&dom, "body", &[r#"data-live="ended""#]).is_empty(), "not ended: {dom}");
    assert!(!tags_with(&dom, "p", &[r#"data-verdict="satisfied""#]).is_empty(), "{dom}");
    let word: Vec<&str> =
        v["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    let shown = format!(r#"data-word="{}""#, word.join(" "));
    assert!(dom.contains(&shown), "the word {shown}: {dom}");
    let meeting = [r#"class="meeting""#, r#"data-request="H1""#, r#"data-vertex="P4""#];
    assert!(!tags_with(&dom, "g", &meeting).is_empty(), "no meeting marker for H1 at P4");
    for (kind, car, n) in [("down", "C2", 1), ("reflash", "C2", 1), ("down", "C1", 0)] {
        let faults = tags_with(
            &dom,
            "li",
            &[&format!(r#"data-kind="{kind}""#), &format!(r#"data-car="{car}""#)],
        );
        assert_eq!(faults.len(), n, "{kind} of {car}: {faults:?}");
    }
    for car in ["C1", "C2"] {
        let drawn = tags_with(&dom, "g", &[r#"class="car""#, &format!(r#"data-car="{car}""#)]);
        assert!(drawn.len() == 1 && drawn[0].contains(r#"data-down="false""#), "{car}: {drawn:?}");
    }
}

/// An attacker's zenoh peer, connected to the station's port (retrying
/// until the station listens).
fn attacker_session(port: u16) -> zenoh::Session {
    let t0 = std::time::Instant::now();
    loop {
        match sim_hal::net::open(&sim_hal::net::Endpoints {
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            listen: vec!["tcp/127.0.0.1:0".into()],
            security: None,
        }) {
            Ok(s) => return s,
            Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => panic!("{e}"),
        }
    }
}

/// The hash of `dir`'s mission file, and the plan hash of its task.
fn hashes(dir: &Path) -> (u64, u64) {
    let src = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    let task = std::fs::read_to_string(dir.join("task.re")).unwrap();
    (
        rule_station::synthesis::strategy::mission_file_hash(&src),
        rule_station::synthesis::strategy::plan_hash(&src, &task),
    )
}

#[test]
fn an_impostor_in_a_crashed_car_s_place_gets_nothing_and_the_car_itself_resumes() {
    // C1 dies after H1. An outsider (no identity key of C1's, plain TCP)
    // takes its place on the network: C1's liveliness token and a table
    // queryable that answers the station's hello with a boot key of its
    // own, signed with a key of its own, and would accept any flash. The
    // station sends it no flash, C2 serves nothing with it, and when the
    // impostor is gone and C1 itself comes back, C1 is re-flashed and the
    // run is satisfied.
    use shared_proto::auth::{CarKey, Context, car_signed};
    use shared_proto::deploy::HelloReply;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let mut s = Scene::new("20", &[], &[]);
    let (mission, plan) = hashes(s.dir.path());
    s.kill_after_leaving("C1", "P4");
    s.until(|l| l.contains("C1 LOST"));
    let stop = Arc::new(AtomicBool::new(false));
    let port = s.port;
    let impostor = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let session = attacker_session(port);
            let _token =
                session.liveliness().declare_token("rule/rule-city/car/C1/alive").wait().unwrap();
            let table = session.declare_queryable("rule/rule-city/car/C1/table").wait().unwrap();
            let key = CarKey::from_secret([0x66; 32]);
            let (mut hellos, mut flashes) = (0u32, 0u32);
            while !stop.load(Ordering::Relaxed) {
                let Ok(Some(q)) = table.recv_timeout(Duration::from_millis(50)) else { continue };
                let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let Some((msg, flash_sig)) = auth::split(&bytes).ok() else { continue };
                let reply = match Envelope::decode(msg, mission).map(|e| e.body) {
                    Ok(Body::Hello) => {
                        hellos += 1;
                        let hello = HelloReply { robot: 0, boot: [0x77; 32] };
                        let env = Envelope { mission, body: Body::HelloReply(hello) };
                        car_signed(&env.to_vec(), &key, Context::Hello)
                    }
                    Ok(Body::Flash { .. }) => {
                        flashes += 1;
                        let ok = FlashReply::Accepted { plan, steps: 24 };
                        let env = Envelope { mission, body: Body::FlashReply(ok) };
                        car_signed(&env.to_vec(), &key, Context::Flash(flash_sig))
                    }
                    _ => continue,
                };
                let _ = q.reply(q.key_expr().clone(), reply).wait();
            }
            (hellos, flashes)
        })
    };
    s.until(|l| l.contains("C1:") && l.contains("none signed by its identity key"));
    // C2 goes on to H2 and waits there for C1: it serves nothing alone.
    s.until(|l| l.contains("C2 step") && l.contains("meeting, waiting for C1"));
    stop.store(true, Ordering::Relaxed);
    let (hellos, flashes) = impostor.join().unwrap();
    assert!(hellos >= 1, "the station never asked the impostor who it is");
    assert_eq!(flashes, 0, "the station flashed the impostor");
    s.restart("C1");
    let (v, log, procs) = s.verdict();
    assert!(!log.contains("re-flash failed"), "{log}");
    assert_eq!(v["verdict"], "satisfied", "{v}\n{log}");
    assert_eq!(v["reflashed"], serde_json::json!(["C1"]), "{v}\n{log}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    finish(procs);
}

#[test]
fn a_stolen_car_cannot_speak_for_the_others() {
    // five_cars: C1, C4 and C5 meet at P2 for H3. An insider holds C2's
    // identity key (a stolen car: C2 owns no part of H3). All through the
    // run it says wait-and-leave frames for H3 that would make C4 and C5
    // serve while C1 is elsewhere: as C4 and as C5 (signed with C2's key,
    // the only one it has), as C2 (not an owner), and events and a
    // give-up as C1. No car takes any of them, the station believes none,
    // and the team satisfies the task.
    use shared_proto::auth::{Context, car_signed};
    use shared_proto::deploy::{Event, EventKind};
    use shared_proto::sync::SyncMessage;
    use shared_proto::table::PeerSet;
    let dir = example("five_cars");
    let port = free_port();
    let (mission, plan) = hashes(dir.path());
    let stolen =
        rule_station::keys::load_identity(&dir.path().join("robots/C2.key"), "C2").unwrap();
    let m = rule_station::mission::Mission::load(&dir.path().join("mission.toml")).unwrap();
    let h3 = m.alphabet.names().iter().position(|n| n == "H3").unwrap() as u16;
    let owners = PeerSet(0b11001); // C1, C4, C5
    let mut procs = Procs::default();
    for name in robot_names(dir.path()) {
        procs.0.push(car(dir.path(), &name, port));
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stopped = stop.clone();
    let insider = std::thread::spawn(move || {
        let session = attacker_session(port);
        // The run is in every car's status.
        let statuses = session.declare_subscriber("rule/five-cars/car/*/status").wait().unwrap();
        let until = std::time::Instant::now() + Duration::from_secs(120);
        let mut run = 0u64;
        let mut rounds = 0u32;
        while std::time::Instant::now() < until
            && !stopped.load(std::sync::atomic::Ordering::Relaxed)
        {
            while let Ok(Some(s)) = statuses.try_recv() {
                let b = s.payload().to_bytes();
                let body =
                    auth::split(&b).ok().and_then(|(m, _)| Envelope::decode(m, mission).ok());
                if let Some(Envelope { body: Body::Status(st), .. }) = body {
                    if st.run != 0 && st.plan == plan {
                        run = st.run;
                    }
                }
            }
            if run != 0 {
                for sender in [3u8, 4, 1] {
                    let msg = SyncMessage {
                        mission: plan,
                        request: h3,
                        occurrence: 0,
                        sender,
                        present: owners,
                        ready: owners,
                    };
                    let frame = msg.encode(&mut [0u8; SyncMessage::MAX_LEN]).unwrap().to_vec();
                    let signed = car_signed(&frame, &stolen, Context::Sync { run });
                    let _ = session.put("rule/five-cars/sync/H3/0", signed).wait();
                }
                let give_up = Envelope {
                    mission,
                    body: Body::Event(Event {
                        robot: 0,
                        run,
                        boot: 1,
                        seq: 0,
                        at_us: sim_hal::net::now_us(),
                        kind: EventKind::GaveUp { step: 1 },
                    }),
                };
                let forged = car_signed(&give_up.to_vec(), &stolen, Context::Report);
                let _ = session.put("rule/five-cars/car/C1/events", forged).wait();
                rounds += 1;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        rounds
    });
    let out = deploy(dir.path(), port).output().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let v = json_of(&out);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{err}");
    assert!(v["safety_violations"].as_array().unwrap().is_empty(), "{v}");
    assert!(!err.contains("gave the plan up"), "{err}");
    let logs = finish(procs);
    let rounds = insider.join().unwrap();
    assert!(rounds > 20, "the insider said {rounds} rounds");
    for (name, log) in robot_names(dir.path()).iter().zip(&logs) {
        if ["C4", "C5"].contains(&name.as_str()) {
            assert!(
                log.contains("unauthenticated frame") && log.contains("wait-and-leave frame"),
                "{name} counted no forgery: {log}"
            );
        }
    }
}

#[test]
fn a_flood_of_controls_that_look_genuine_stops_no_plan() {
    // While the paper's team drives, an attacker puts up to 20,000
    // controls a second on the control key until the run ends: aborts of
    // the running plan in the running run, stamped later than anything,
    // with a well-formed signature that is not the station's. A car checks what a frame says before its
    // signature, and at most a budget of signatures a window, so its loop
    // keeps its pace: no car fences itself, none is re-flashed, and the
    // run is satisfied.
    let dir = example("rule_city");
    let port = free_port();
    let (mission, plan) = hashes(dir.path());
    let mut procs = Procs::default();
    for name in robot_names(dir.path()) {
        procs.0.push(car(dir.path(), &name, port));
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stopped = stop.clone();
    let flood = std::thread::spawn(move || {
        let session = attacker_session(port);
        let statuses = session.declare_subscriber("rule/rule-city/car/*/status").wait().unwrap();
        let control = session.declare_publisher("rule/rule-city/control").wait().unwrap();
        let t0 = std::time::Instant::now();
        let run = loop {
            assert!(t0.elapsed() < Duration::from_secs(60), "no running car heard");
            let Ok(Some(s)) = statuses.recv_timeout(Duration::from_millis(50)) else { continue };
            let b = s.payload().to_bytes();
            let body = auth::split(&b).ok().and_then(|(m, _)| Envelope::decode(m, mission).ok());
            if let Some(Envelope { body: Body::Status(st), .. }) = body {
                if st.run != 0 && st.plan == plan && st.phase == shared_proto::deploy::Phase::Moving
                {
                    break st.run;
                }
            }
        };
        // A real signature, of another message by another key: checking
        // it costs a whole verification (one of malformed bytes would be
        // refused at once).
        let sig = auth::StationKey::from_secret([0x66; 32]).sign(b"another message");
        let start = std::time::Instant::now();
        let mut sent = 0u64;
        while !stopped.load(std::sync::atomic::Ordering::Relaxed)
            && start.elapsed() < Duration::from_secs(120)
        {
            // 200 frames every 10 ms.
            for _ in 0..200 {
                sent += 1;
                let stamp = shared_proto::deploy::Stamp { run, seq: u64::MAX / 2 + sent };
                let abort = shared_proto::deploy::Control::Abort { plan };
                let mut f = Envelope { mission, body: Body::Control(stamp, abort) }.to_vec();
                f.extend_from_slice(&sig);
                let _ = control.put(f).wait();
            }
            let due = start + Duration::from_millis(10) * u32::try_from(sent / 200).unwrap();
            std::thread::sleep(due.saturating_duration_since(std::time::Instant::now()));
        }
        (sent, start.elapsed())
    });
    let out = deploy(dir.path(), port).output().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (sent, took) = flood.join().unwrap();
    eprintln!("the flood: {sent} frames in {took:?}");
    let v = json_of(&out);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(v["verdict"], "satisfied", "{v}\n{err}");
    assert_eq!(v["reflashed"], serde_json::json!([]), "{v}\n{err}");
    let logs = finish(procs);
    for log in &logs {
        assert!(!log.contains("stopped its plan") && !log.contains("no pass for"), "{log}");
        // What reached the car, in its once-a-second counts.
        let dropped: u64 = log
            .lines()
            .filter_map(|l| l.split("dropped ").nth(1)?.split(' ').next()?.parse::<u64>().ok())
            .sum();
        assert!(dropped >= 20_000, "the car dropped only {dropped} frames of {sent}: {log}");
    }
}
