//! `rule-station sim`, end to end.

use std::path::Path;

mod common;

use common::rule_station;

fn example(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(p).display().to_string()
}

#[test]
fn sim_json_reports_a_satisfied_run() {
    let o = rule_station(&[
        "sim",
        &example("rule_city/task.re"),
        "--seed",
        "4",
        "--loss",
        "0.3",
        "--dup",
        "0.2",
        "--max-delay",
        "400",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["verdict"], "satisfied");
    assert_eq!(j["accepted"], true);
    assert!(j["makespan_s"].as_f64().unwrap() > 0.0);
    let word: Vec<&str> =
        j["word"].as_array().unwrap().iter().map(|w| w.as_str().unwrap()).collect();
    assert_eq!(word.len(), 6);
    assert_eq!(word[0], "H1");
    let cars = j["cars"].as_array().unwrap();
    assert_eq!(cars[0]["name"], "C1");
    assert_eq!(cars[0]["vertices"][0], "R2l", "the start");
    assert_eq!(cars[0]["vertices"][1], "I2");
    let services = cars[1]["services"].as_array().unwrap();
    let names: Vec<&str> = services.iter().map(|x| x["request"].as_str().unwrap()).collect();
    assert_eq!(names, ["H1", "L2", "H2", "L3"]);
    assert!(services.iter().all(|x| x["t_end"].as_f64() >= x["t_start"].as_f64()));
    assert!(j["messages"]["sent"].as_u64().unwrap() > 0);
    assert!(j["messages"]["lost"].as_u64().unwrap() > 0, "30% loss loses something");
    assert!(j["messages"]["duplicated"].is_u64());
    assert_eq!(j["safety_violations"].as_array().unwrap().len(), 0);
}

#[test]
fn sim_text_and_svg() {
    let svg = std::env::temp_dir().join(format!("rule-sim-{}.svg", std::process::id()));
    let o = rule_station(&["sim", &example("five_cars/task.re"), "--svg", svg.to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("verdict: satisfied (word accepted by the task)"), "{text}");
    assert!(text.contains("C5 ("), "{text}");
    let drawing = std::fs::read_to_string(&svg).unwrap();
    assert!(drawing.starts_with("<svg"));
    assert_eq!(drawing.matches("<polyline").count(), 5, "one trajectory per car");
    assert_eq!(
        drawing.matches("marker-end=\"url(#arrow").count(),
        10,
        "arrows on trajectories and legend"
    );
    assert!(drawing.contains(">P4</text>"));
    assert!(drawing.contains("<title>five-cars: ") && drawing.contains("satisfied, makespan"));
    assert!(
        drawing.contains(r#"<g class="legend">"#) && drawing.contains("C5 (direction of travel)")
    );
    // All five meet at P4 for H1, and three at P2 for H3: one numbered
    // diamond each, naming the team.
    assert!(
        drawing.contains(r#"class="meeting" data-n="1" data-request="H1" data-vertex="P4""#)
            && drawing.contains(r#"data-cars="C1 C2 C3 C4 C5""#),
        "{drawing}"
    );
    assert_eq!(drawing.matches(r#"class="meeting""#).count(), 3, "H1, H2, H3");
}

/// The picture's numbered markers against the run's own report (the same
/// seed, `--json`): one service marker per service of a request of one
/// owner, where and when it happened, in order of time; C1's two services
/// of L1 at P1 are two markers.
#[test]
fn the_picture_marks_every_service_where_and_when_it_happened() {
    let svg = std::env::temp_dir().join(format!("rule-sim-marks-{}.svg", std::process::id()));
    let task = example("rule_city/task.re");
    let o = rule_station(&["sim", &task, "--svg", svg.to_str().unwrap()]);
    assert!(o.status.success());
    let o = rule_station(&["sim", &task, "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let drawing = std::fs::read_to_string(&svg).unwrap();
    let _ = std::fs::remove_file(&svg);
    let mut expected: Vec<(f64, String, String, String)> = Vec::new();
    for car in j["cars"].as_array().unwrap() {
        for s in car["services"].as_array().unwrap() {
            let r = s["request"].as_str().unwrap();
            if r.starts_with('L') {
                expected.push((
                    s["t_start"].as_f64().unwrap(),
                    r.to_owned(),
                    s["vertex"].as_str().unwrap().to_owned(),
                    car["name"].as_str().unwrap().to_owned(),
                ));
            }
        }
    }
    let marks: Vec<&str> =
        drawing.match_indices(r#"<g class="service""#).map(|(i, _)| &drawing[i..]).collect();
    assert_eq!(marks.len(), expected.len(), "{drawing}");
    for (t, r, v, car) in &expected {
        let want =
            format!(r#"data-request="{r}" data-vertex="{v}" data-t="{t:.1}" data-cars="{car}""#);
        assert!(
            marks.iter().any(|m| m.split('>').next().is_some_and(|head| head.contains(&want))),
            "{want}\n{drawing}"
        );
    }
    let at_p1 = drawing.matches(r#"data-request="L1" data-vertex="P1""#).count();
    assert_eq!(at_p1, 2, "C1 serves L1 at P1 twice");
    assert_eq!(drawing.matches(r#"class="meeting""#).count(), 2, "H1 and H2");
    // Numbered in order of time: 1..n over services and meetings.
    let n = drawing.matches(r#"data-n=""#).count();
    for k in 1..=n {
        assert!(drawing.contains(&format!(r#"data-n="{k}""#)));
    }
    // The list beside the map: the first meeting, when its first owner
    // started.
    let h1 = j["cars"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|c| c["services"].as_array().unwrap())
        .filter(|s| s["request"] == "H1")
        .map(|s| s["t_start"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let line = format!("1. {h1:.1} s  H1 at P4, meeting of C1, C2");
    assert!(
        drawing.contains("Services and meetings") && drawing.contains(&line),
        "{line}\n{drawing}"
    );
}

#[test]
fn sim_rejects_bad_arguments() {
    let o = rule_station(&["sim", &example("rule_city/task.re"), "--loss", "1.5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a probability"));
    let o = rule_station(&["sim", "/nonexistent/task.re"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn sim_with_a_deaf_radio_is_a_deadlock() {
    let o = rule_station(&["sim", &example("rule_city/task.re"), "--loss", "1", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["verdict"], "deadlock");
}

#[test]
fn without_a_plan_the_svg_and_the_page_are_the_map() {
    // The paper's mission with a task no team can serve (L2 is C2's, L1
    // C1's: ordering them cannot be distributed).
    let dir = std::env::temp_dir().join(format!("rule-sim-noplan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(example("rule_city/mission.toml"), dir.join("mission.toml")).unwrap();
    std::fs::write(dir.join("task.re"), "L1 L2").unwrap();
    let svg = dir.join("map/run.svg");
    let html = dir.join("map/run.html");
    let o = rule_station(&[
        "sim",
        dir.join("task.re").to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--html",
        html.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no plan") && err.contains("the map"), "{err}");
    let drawing = std::fs::read_to_string(&svg).unwrap();
    assert!(drawing.starts_with("<svg") && drawing.contains(">P4</text>"), "the city");
    assert!(
        drawing.contains(">C1</text>") && drawing.contains(">C2</text>"),
        "cars at their starts"
    );
    // The page is the one `city --html` writes: the city with a row per
    // request.
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("<svg") && page.contains("no plan to run"), "the city's page");
    let rows = page.matches(r#"<tr class="request" data-request="#).count();
    assert_eq!(rows, 7, "a row per request of the paper's mission");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The run a replay page carries (its `<script type="application/json"
/// id="run">`).
fn replay_run(page: &str) -> serde_json::Value {
    let open = r#"<script type="application/json" id="run">"#;
    let start = page.find(open).expect("the run's script element") + open.len();
    let len = page[start..].find("</script>").expect("its end");
    serde_json::from_str(&page[start..start + len]).expect("the run is JSON")
}

/// `sim --html`: one self-contained page under 300 KB for the paper's
/// case, carrying the run the `--json` report of the same seed describes:
/// the word, the verdict, each car's track ending where its path ends and
/// driving only along its path, the meeting at P4 with who waited for whom,
/// and the task's state accepting exactly at the end.
#[test]
fn the_replay_page_carries_the_run_and_fetches_nothing() {
    let dir = std::env::temp_dir().join(format!("rule-sim-html-{}", std::process::id()));
    let html = dir.join("replay.html");
    let task = example("rule_city/task.re");
    let o = rule_station(&["sim", &task, "--seed", "3", "--html", html.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = rule_station(&["sim", &task, "--seed", "3", "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let page = std::fs::read_to_string(&html).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(page.len() < 300_000, "{} bytes", page.len());
    assert!(page.starts_with("<!DOCTYPE html>"));
    for fetch in ["<link", " src=", "@import", "url(http", "fetch(", "XMLHttpRequest"] {
        assert!(!page.contains(fetch), "the page fetches something: {fetch}");
    }
    let run = replay_run(&page);
    assert_eq!(run["verdict"], j["verdict"]);
    assert_eq!(run["accepted"], true);
    let words: Vec<&serde_json::Value> =
        run["word"].as_array().unwrap().iter().map(|w| &w["request"]).collect();
    assert_eq!(words, j["word"].as_array().unwrap().iter().collect::<Vec<_>>());
    // The task's state: accepting after the whole word, not before it.
    let accepting: Vec<bool> =
        run["word"].as_array().unwrap().iter().map(|w| w["accepting"] == true).collect();
    assert_eq!(run["initial"]["accepting"], false);
    assert_eq!(accepting.last(), Some(&true));
    assert!(accepting[..accepting.len() - 1].iter().all(|a| !a), "{accepting:?}");
    let names: Vec<&str> =
        run["vertices"].as_array().unwrap().iter().map(|v| v["name"].as_str().unwrap()).collect();
    for (car, report) in run["cars"].as_array().unwrap().iter().zip(j["cars"].as_array().unwrap()) {
        assert_eq!(car["name"], report["name"]);
        let path: Vec<&str> =
            report["vertices"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let track = car["track"].as_array().unwrap();
        let t = |m: &serde_json::Value| m[0].as_f64().unwrap();
        assert!(track.windows(2).all(|w| t(&w[0]) <= t(&w[1])), "a track in order of time");
        let last = track.last().unwrap();
        assert_eq!(names[last[1].as_u64().unwrap() as usize], *path.last().unwrap());
        assert_eq!(last[5], "done");
        // Every segment driven joins two consecutive vertices of the path.
        for m in track.iter().filter(|m| m[2].as_i64() != Some(-1)) {
            let (a, b) =
                (names[m[1].as_u64().unwrap() as usize], names[m[2].as_u64().unwrap() as usize]);
            assert!(path.windows(2).any(|w| w == [a, b]), "{} drives {a} -> {b}", car["name"]);
        }
        assert!(!car["steps"].as_array().unwrap().is_empty());
    }
    let h1 = run["marks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["request"] == "H1")
        .expect("the meeting for H1");
    assert_eq!((&h1["vertex"], &h1["meeting"]), (&"P4".into(), &true.into()));
    assert!(h1["waits"].as_str().unwrap().contains("arrived last"), "{h1}");
    // The map's layer for the cars, and a marker the script shows at H1.
    assert!(page.contains(r#"<svg id="live" class="overlay""#));
    assert!(page.contains(r#"class="meeting" data-n="1" data-request="H1" data-vertex="P4""#));
}
