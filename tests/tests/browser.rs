//! The replay page (`sim --html`) in a real browser: headless Chromium,
//! driven over WebDriver by chromedriver on loopback, loads the page from
//! `file://` and the tests read its DOM against the simulator's own report:
//! the cars drawn at their starts, the meeting of the paper's case at P4
//! with both cars there while they serve H1, the word after the replay ends
//! equal to the report's, a deadlocked run's faults shown on the map, and a
//! 64-car run played through, its frames per second measured and printed.
//! Screenshots are kept in `target/tmp/browser/`.
//!
//! Needs the `browser` feature and Debian's `chromium` and `chromedriver`
//! (`.ci/run` installs both).
#![cfg(feature = "browser")]

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fantoccini::{Client, ClientBuilder};
use rule_station::mission::Mission;
use rule_station::simulation::{Judgement, replay_page, world_spec};
use rule_station::synthesis::{Config, Status, Synthesis, synthesize};
use rule_station::task::Task;
use rule_tests::load_example;
use serde_json::{Value, json};
use sim_hal::{SimConfig, SimReport, simulate};

/// Where the pages and screenshots go.
fn out_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// chromedriver on a free loopback port and a WebDriver session of a
/// headless Chromium with its own profile; both end when this is dropped.
struct Browser {
    driver: Child,
    profile: PathBuf,
    client: Option<Client>,
}

impl Browser {
    async fn start(name: &str) -> Browser {
        let mut driver = Command::new("/usr/bin/chromedriver")
            .arg("--port=0")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver (Debian's chromium-driver): run .ci/run");
        // It says which port it took once it listens.
        let stdout = driver.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("started successfully on port ").nth(1) {
                    let _ = tx.send(rest.trim_end_matches('.').trim().to_owned());
                }
            }
        });
        let port = rx.recv_timeout(Duration::from_secs(30)).expect("chromedriver started");
        let profile = out_dir().join(format!("profile-{name}-{}", std::process::id()));
        let mut caps = serde_json::Map::new();
        caps.insert(
            "goog:chromeOptions".into(),
            json!({
                "binary": "/usr/bin/chromium",
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    "--window-size=1600,1000",
                    format!("--user-data-dir={}", profile.display()),
                ],
            }),
        );
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        let client = ClientBuilder::new(connector)
            .capabilities(caps)
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
            .expect("a WebDriver session of headless Chromium");
        Browser { driver, profile, client: Some(client) }
    }

    fn client(&self) -> &Client {
        self.client.as_ref().unwrap()
    }

    /// Opens `page` (written to `name`.html) from `file://`, `hash` after
    /// it.
    async fn open(&self, name: &str, page: &str, hash: &str) -> PathBuf {
        let path = out_dir().join(format!("{name}.html"));
        std::fs::write(&path, page).unwrap();
        let url = format!("file://{}#{hash}", path.display());
        self.client().goto(&url).await.unwrap();
        path
    }

    async fn js(&self, script: &str, args: Vec<Value>) -> Value {
        self.client().execute(script, args).await.unwrap()
    }

    /// Moves the replay to `t` seconds and reads what the page shows.
    async fn at(&self, t: f64) -> Value {
        self.js("window.replay.seek(arguments[0]);", vec![json!(t)]).await;
        self.shown().await
    }

    /// What the page shows now.
    async fn shown(&self) -> Value {
        self.js(
            r#"
            const q = (s) => [...document.querySelectorAll(s)];
            return {
              t: Number(document.getElementById('clock').dataset.t),
              cars: q('.map g.car').map((g) => ({
                car: g.dataset.car, vertex: g.dataset.vertex, phase: g.dataset.phase })),
              word: document.getElementById('word').dataset.word,
              accepting: document.getElementById('state').dataset.accepting,
              verdict: document.getElementById('verdict').dataset.verdict || null,
              ended: document.body.dataset.ended,
              meetings: q('.map g.meeting:not(.future)').map((g) => g.dataset.request + '@' + g.dataset.vertex),
              services: q('.map g.service:not(.future)').length,
              listed: q('#marks li:not(.future)').length,
              faults: q('.map g.fault:not(.future)').map((g) => g.dataset.kind + ':' + g.dataset.car),
              faultRows: q('#faults li[data-kind]:not(.future)').length,
              lost: q('.map g.loss:not(.future)').reduce((n, g) => n + Number(g.dataset.lost), 0),
              lossTicks: q('#timeline path.loss').length,
              rows: q('#cars tbody tr').length,
            };"#,
            vec![],
        )
        .await
    }

    /// Plays the replay at `speed` to its end (within `limit`) and returns
    /// the frames drawn and the frames per second.
    async fn play_through(&self, speed: f64, limit: Duration) -> (u64, f64, f64) {
        self.js(
            "window.replay.seek(0); document.getElementById('speed').value = arguments[0]; \
             if (document.getElementById('speed').value !== arguments[0]) { \
               const o = document.createElement('option'); o.value = arguments[0]; \
               document.getElementById('speed').appendChild(o); \
               document.getElementById('speed').value = arguments[0]; } \
             window.replay.play();",
            vec![json!(format!("{speed}"))],
        )
        .await;
        self.client()
            .wait()
            .at_most(limit)
            .for_element(fantoccini::Locator::Css("body[data-ended='true']"))
            .await
            .expect("the replay reached its end");
        let s = self.js("return window.replay.stats;", vec![]).await;
        let frames = s["frames"].as_u64().unwrap();
        let script = s["script_ms"].as_f64().unwrap() / frames.max(1) as f64;
        (frames, s["fps"].as_f64().unwrap(), script)
    }

    async fn screenshot(&self, name: &str) -> PathBuf {
        let png = self.client().screenshot().await.unwrap();
        assert!(png.starts_with(b"\x89PNG"), "a PNG");
        let path = out_dir().join(format!("{name}.png"));
        std::fs::write(&path, png).unwrap();
        path
    }

    async fn close(mut self) {
        if let Some(c) = self.client.take() {
            let _ = c.close().await;
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // A test that failed before `close`: end its Chromium (found by its
        // own profile directory) and the driver.
        let _ = Command::new("pkill").arg("-f").arg(self.profile.as_os_str()).status();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// Every browser test in one bounded runtime.
fn run(test: impl std::future::Future<Output = ()>) {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(300), test).await.expect("within 5 minutes");
    });
}

fn plan(mission: &Mission, task: &Task) -> Synthesis {
    let s = synthesize(mission, task, &Config::default()).unwrap();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    s
}

/// The requests of a run's word (judged `j`) served by time `t`, by name.
fn word_by(mission: &Mission, j: &Judgement, t: f64) -> String {
    let names = mission.alphabet.names();
    let served: Vec<&str> = j
        .word
        .iter()
        .filter(|&&(at, _)| at <= t)
        .map(|&(_, r)| names[usize::from(r)].as_str())
        .collect();
    served.join(" ")
}

/// The paper's case, planned and simulated with `config`, and judged.
fn paper_run(config: &SimConfig) -> (Mission, sim_hal::WorldSpec, SimReport, Judgement) {
    let (mission, task) = load_example("rule_city");
    let s = plan(&mission, &task);
    let spec = world_spec(&mission, &s);
    let report = simulate(&spec, config).unwrap();
    let j = rule_tests::judged(&mission, &task, &s, &report);
    (mission, spec, report, j)
}

#[test]
fn the_paper_case_replays_in_a_browser_as_it_ran() {
    run(async {
        let (mission, spec, report, j) = paper_run(&SimConfig { seed: 1, ..SimConfig::default() });
        let page = replay_page(&mission, &spec, &report, &j, "rule-city: the paper's case");
        let b = Browser::start("paper").await;
        b.open("rule_city", &page, "").await;
        let name = |v: u16| mission.city.vertices().nth(usize::from(v)).unwrap();
        let at0 = b.at(0.0).await;
        let cars = at0["cars"].as_array().unwrap();
        assert_eq!(cars.len(), mission.robots.len(), "{at0}");
        for (car, robot) in cars.iter().zip(&mission.robots) {
            assert_eq!(car["car"], robot.name.as_str());
            assert_eq!(car["vertex"], mission.city.name(robot.start), "{at0}");
        }
        assert_eq!(at0["word"], "");
        assert_eq!(at0["meetings"], json!([]), "no meeting has happened yet");
        assert_eq!(at0["verdict"], Value::Null);
        assert_eq!(at0["rows"], 2);
        // While both serve H1 they are at P4, and its meeting marker shows.
        let h1 = mission.alphabet.lookup("H1").unwrap();
        let served: Vec<&sim_hal::world::ServiceRecord> = report
            .cars
            .iter()
            .flat_map(|c| c.services.iter().filter(|x| usize::from(x.request) == h1.index()))
            .collect();
        assert_eq!(served.len(), 2, "both cars serve H1");
        let begin = served.iter().map(|x| x.t_start).fold(0.0, f64::max);
        let end = served.iter().map(|x| x.t_end).fold(f64::MAX, f64::min);
        let mid = (begin + end) / 2.0;
        let during = b.at(mid).await;
        for car in during["cars"].as_array().unwrap() {
            assert_eq!(car["vertex"], "P4", "{during}");
            assert_eq!(car["phase"], "servicing-shared", "{during}");
        }
        assert_eq!(mission.city.name(name(served[0].vertex)), "P4", "the report's meeting place");
        assert!(during["meetings"].as_array().unwrap().contains(&json!("H1@P4")), "{during}");
        assert_eq!(during["word"], word_by(&mission, &j, mid), "{during}");
        // The README's picture (docs/img/replay.png is a copy).
        b.screenshot("replay-rule_city-meeting").await;
        // Played through: the word is the report's, the task accepts it.
        let (frames, fps, _) =
            b.play_through(report.makespan / 4.0, Duration::from_secs(120)).await;
        let done = b.shown().await;
        assert_eq!(done["ended"], "true");
        assert_eq!(done["word"], word_by(&mission, &j, f64::MAX), "{done}");
        assert_eq!(done["verdict"], "satisfied");
        assert_eq!(done["accepting"], "true");
        assert_eq!(done["faults"], json!([]));
        // A marker per service of one owner, one per occurrence of a shared
        // request.
        let mut shared = std::collections::BTreeSet::new();
        let marks = report
            .cars
            .iter()
            .flat_map(|c| &c.services)
            .filter(|x| x.occurrence.is_none_or(|k| shared.insert((x.request, k))))
            .count();
        assert_eq!(done["listed"], marks, "every service and meeting listed: {done}");
        for (car, c) in done["cars"].as_array().unwrap().iter().zip(&report.cars) {
            let last = c.vertices.last().unwrap().0;
            assert_eq!(car["vertex"], mission.city.name(name(last)), "{done}");
            assert_eq!(car["phase"], "done");
        }
        assert!(frames > 10, "{frames} frames");
        let shot = b.screenshot("replay-rule_city").await;
        println!("the paper's case: {frames} frames at {fps:.1} fps; {}", shot.display());
        b.close().await;
    });
}

#[test]
fn a_deadlocked_run_shows_its_faults_on_the_map() {
    run(async {
        // A deaf radio: nobody ever hears the others at a meeting.
        let (mission, spec, report, j) =
            paper_run(&SimConfig { seed: 1, loss: 1.0, ..SimConfig::default() });
        assert_eq!(report.outcome, sim_hal::Outcome::Deadlock);
        let page = replay_page(&mission, &spec, &report, &j, "rule-city with a deaf radio");
        let b = Browser::start("deadlock").await;
        b.open("rule_city-deadlock", &page, "").await;
        assert_eq!(b.at(0.0).await["lost"], 0);
        let before = b.at(report.makespan - 1.0).await;
        assert_eq!(before["faults"], json!([]), "{before}");
        let end = b.at(report.makespan).await;
        let mut faults: Vec<String> = end["faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap().to_owned())
            .collect();
        faults.sort();
        let mut stuck: Vec<String> = report
            .cars
            .iter()
            .filter(|c| c.done_at.is_none())
            .map(|c| format!("deadlock:{}", c.name))
            .collect();
        stuck.sort();
        assert!(!stuck.is_empty());
        assert_eq!(faults, stuck, "{end}");
        assert_eq!(end["faultRows"], stuck.len());
        assert_eq!(end["verdict"], "deadlock");
        assert_eq!(end["accepting"], "false");
        // Every copy the radio lost is counted where it was lost.
        assert!(report.messages.lost > 0);
        assert_eq!(end["lost"], report.messages.lost, "{end}");
        assert!(end["lossTicks"].as_u64().unwrap() > 0);
        b.screenshot("replay-deadlock").await;
        b.close().await;
    });
}

/// A generated 64-car team (`joined`, two rounds of meetings of all) played
/// through in the browser; the frames per second are printed (the docs
/// report them: `docs/performance.md`), not asserted, since the machine is
/// shared.
#[test]
fn a_64_car_run_plays_through() {
    run(async {
        let g = rule_station::generate::mission(
            rule_station::generate::Family::Joined,
            64,
            2,
            rule_station::generate::grid_for(301),
            1,
        );
        let path = Path::new("generated/mission.toml");
        let mission = Mission::parse(path, g.mission).unwrap();
        let task = Task::for_mission(Path::new("generated/task.re"), g.task, &mission).unwrap();
        let s = plan(&mission, &task);
        let spec = world_spec(&mission, &s);
        let report = simulate(&spec, &SimConfig { seed: 1, ..SimConfig::default() }).unwrap();
        let j = rule_tests::judged(&mission, &task, &s, &report);
        let page = replay_page(&mission, &spec, &report, &j, "64 cars");
        let b = Browser::start("64").await;
        b.open("joined-64", &page, "").await;
        let seconds = 8.0;
        let (frames, fps, script) =
            b.play_through(report.makespan / seconds, Duration::from_secs(120)).await;
        let done = b.shown().await;
        assert_eq!(done["cars"].as_array().unwrap().len(), 64);
        assert_eq!(done["word"], word_by(&mission, &j, f64::MAX));
        assert_eq!(done["verdict"], "satisfied");
        assert!(frames > 10, "{frames} frames");
        let shot = b.screenshot("replay-joined-64").await;
        println!(
            "64 cars, {} KB page: {frames} frames in about {seconds} s, {fps:.1} frames per second, {script:.2} ms of script a frame; {}",
            page.len() / 1024,
            shot.display()
        );
        b.close().await;
    });
}

/// The events a station's live view tells ([`rule_station::deployment::view`]'s
/// schema) of `report`'s run, `down` a car's down time: every car's start,
/// steps reached, services and end, the word with the task's state after
/// each letter, the car down and back, its re-flash, and the verdict; in
/// order of time.
fn told(
    mission: &Mission,
    j: &Judgement,
    report: &SimReport,
    down: (&str, f64, f64),
) -> Vec<Value> {
    let names = mission.alphabet.names();
    let vname = |v: u16| mission.city.name(mission.city.vertices().nth(usize::from(v)).unwrap());
    let mut out: Vec<Value> = Vec::new();
    for c in &report.cars {
        out.push(json!({"kind": "started", "car": c.name, "t": 0.0, "step": 0}));
        for (k, &(v, t)) in c.vertices.iter().enumerate() {
            out.push(
                json!({"kind": "reached", "car": c.name, "t": t, "step": k, "vertex": vname(v)}),
            );
        }
        for x in &c.services {
            let request = names[usize::from(x.request)].as_str();
            out.push(json!({"kind": "service_start", "car": c.name, "t": x.t_start,
                "request": request, "occurrence": x.occurrence, "vertex": vname(x.vertex)}));
            out.push(
                json!({"kind": "service_end", "car": c.name, "t": x.t_end, "request": request}),
            );
        }
        out.push(json!({"kind": "done", "car": c.name, "t": c.done_at.unwrap()}));
    }
    let states = &j.states;
    for (k, &(t, r)) in j.word.iter().enumerate() {
        out.push(json!({"kind": "word", "t": t, "request": names[usize::from(r)],
            "state": states[k + 1].0, "accepting": states[k + 1].1}));
    }
    let (car, from, to) = down;
    out.push(json!({"kind": "down", "car": car, "t": from, "vertex": "P4"}));
    out.push(json!({"kind": "up", "car": car, "t": to, "vertex": "P4"}));
    out.push(
        json!({"kind": "reflash", "car": car, "t": to, "step": 3, "vertex": "P4", "arrived": true}),
    );
    out.sort_by(|a, b| a["t"].as_f64().unwrap().total_cmp(&b["t"].as_f64().unwrap()));
    out.push(json!({"kind": "end", "t": report.makespan, "verdict": "satisfied", "accepted": true,
        "reason": "", "word": []}));
    out
}

/// The live view over loopback: the server `monitor --web` runs
/// (`rule_station::web::WebView`) serves the live page of the paper's
/// team, and is told, batch by batch, the events of a simulated run in
/// which C2 is down from 50 to 70 s. Chromium, on `http://127.0.0.1:PORT/`,
/// follows it: the cars at their starts before anything is told, C2 shown
/// down (and the fault listed) while it is, the word so far, then the
/// whole word, the verdict, C2 up again, each car where its path ends and
/// the meeting for H1 at P4 marked.
#[test]
fn the_live_view_follows_a_run_over_loopback() {
    run(async {
        let (mission, spec, report, j) = paper_run(&SimConfig { seed: 1, ..SimConfig::default() });
        let notes = rule_station::simulation::notes(&mission);
        let live = sim_hal::replay::Judgement {
            title: "rule-city, live",
            verdict: "",
            accepted: false,
            word: &[],
            states: &j.states[..1],
            violations: &[],
            notes: &notes,
        };
        let page = sim_hal::replay::live_page(&spec, &spec.edges, &live);
        let server =
            rule_station::web::WebView::serve("127.0.0.1:0".parse().unwrap(), page).unwrap();
        let b = Browser::start("live").await;
        b.client().goto(&format!("http://{}/", server.addr())).await.unwrap();
        b.client()
            .wait()
            .at_most(Duration::from_secs(30))
            .for_element(fantoccini::Locator::Css("body[data-ended]"))
            .await
            .unwrap();
        let at0 = b.shown().await;
        for (car, robot) in at0["cars"].as_array().unwrap().iter().zip(&mission.robots) {
            assert_eq!(car["vertex"], mission.city.name(robot.start), "{at0}");
        }
        let events = told(&mission, &j, &report, ("C2", 50.0, 70.0));
        let batch = |from: f64, to: f64| -> Vec<Value> {
            events
                .iter()
                .filter(|e| {
                    let t = e["t"].as_f64().unwrap();
                    t >= from && t < to && e["kind"] != "end"
                })
                .cloned()
                .collect()
        };
        // Told up to 60 s, 5 s a batch.
        for k in 0..12 {
            server.send(&batch(f64::from(k) * 5.0, f64::from(k + 1) * 5.0));
        }
        let down = "g.car[data-car='C2'][data-down='true']";
        b.client()
            .wait()
            .at_most(Duration::from_secs(30))
            .for_element(fantoccini::Locator::Css(down))
            .await
            .expect("C2 shown down");
        let during = b.shown().await;
        assert!(during["faultRows"].as_u64().unwrap() >= 1, "{during}");
        assert_eq!(during["word"], word_by(&mission, &j, 60.0), "{during}");
        assert_eq!(during["verdict"], Value::Null);
        b.screenshot("live-rule_city-down").await;
        // The rest, and the end.
        server.send(&batch(60.0, f64::MAX));
        server.send(&events[events.len() - 1..]);
        b.client()
            .wait()
            .at_most(Duration::from_secs(30))
            .for_element(fantoccini::Locator::Css("body[data-live='ended']"))
            .await
            .expect("the run's end");
        let done = b.shown().await;
        assert_eq!(done["word"], word_by(&mission, &j, f64::MAX), "{done}");
        assert_eq!(done["verdict"], "satisfied");
        assert_eq!(done["accepting"], "true");
        assert!(done["meetings"].as_array().unwrap().contains(&json!("H1@P4")), "{done}");
        let up = b
            .js("return document.querySelector(\"g.car[data-car='C2']\").dataset.down;", vec![])
            .await;
        assert_eq!(up, "false");
        for (car, c) in done["cars"].as_array().unwrap().iter().zip(&report.cars) {
            let last = c.vertices.last().unwrap().0;
            let name = mission.city.name(mission.city.vertices().nth(usize::from(last)).unwrap());
            assert_eq!(car["vertex"], name, "{done}");
        }
        b.screenshot("live-rule_city").await;
        server.close(Duration::from_secs(5));
        b.close().await;
    });
}
