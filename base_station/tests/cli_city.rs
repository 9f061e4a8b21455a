//! `rule-station city M.toml --svg FILE`: the mission drawn before any
//! plan, its marks read back against the mission file.

mod common;

use common::{rule_station, scratch_dir, stderr};

fn example(p: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(p)
        .display()
        .to_string()
}

/// The SVG of `mission`, and what the command printed.
fn draw(mission: &str, tag: &str) -> (String, String) {
    let dir = scratch_dir("city", tag);
    let svg = dir.join("map/city.svg");
    let o = rule_station(&["city", mission, "--svg", svg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let drawing = std::fs::read_to_string(&svg).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (drawing, String::from_utf8(o.stdout).unwrap())
}

#[test]
fn the_paper_s_city_shows_its_requests_robots_and_meeting_places() {
    let (svg, out) = draw(&example("rule_city/mission.toml"), "paper");
    assert_eq!(
        out.trim(),
        "rule-city: 23 vertices (4 intersections, 14 lanes, 5 lots, 0 regions), 38 edges, 7 requests, 2 robots"
    );
    assert!(svg.starts_with("<svg") && svg.contains("<title>rule-city: "));
    // Every request of the mission file, where it occurs, with its owners.
    let toml: toml::Table =
        std::fs::read_to_string(example("rule_city/mission.toml")).unwrap().parse().unwrap();
    let robots = toml["robot"].as_array().unwrap();
    for (name, at) in toml["requests"].as_table().unwrap() {
        let owners: Vec<&str> = robots
            .iter()
            .filter(|r| r["serves"].as_array().unwrap().iter().any(|s| s.as_str() == Some(name)))
            .map(|r| r["name"].as_str().unwrap())
            .collect();
        let label = format!(r#"class="request" data-vertex="{}" "#, at.as_str().unwrap());
        let text = format!(">{name}: {}</text>", owners.join(", "));
        assert!(
            svg.lines().any(|l| l.contains(&label) && l.contains(&text)),
            "{name} at {at}: {text}\n{svg}"
        );
    }
    // The meeting places of [comm], ringed; nothing else.
    let comm: Vec<&str> =
        toml["comm"]["at"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(svg.matches(r#"class="comm""#).count(), comm.len());
    for v in comm {
        assert!(svg.contains(&format!(r#"class="comm" data-vertex="{v}""#)), "{v}");
    }
    // Each robot at its start.
    for r in robots {
        let mark = format!(
            r#"class="start" data-car="{}" data-vertex="{}""#,
            r["name"].as_str().unwrap(),
            r["start"].as_str().unwrap()
        );
        assert!(svg.contains(&mark), "{mark}");
    }
    assert!(svg.contains(r#"<g class="legend">"#) && svg.contains("robots here can talk"));
}

#[test]
fn avoid_sets_and_capabilities_are_drawn() {
    let dir = scratch_dir("city", "avoid");
    let src = std::fs::read_to_string(example("cranes/mission.toml")).unwrap();
    let src = src.replacen(
        "\n[[robot]]\nname = \"K1\"",
        "\n[[robot]]\nname = \"K1\"\navoid = [\"I3\", \"P4\"]",
        1,
    );
    assert!(src.contains("avoid = [\"I3\", \"P4\"]"), "{src}");
    let m = dir.join("mission.toml");
    std::fs::write(&m, src).unwrap();
    let (svg, _) = draw(m.to_str().unwrap(), "avoid-draw");
    for v in ["I3", "P4"] {
        assert!(svg.contains(&format!(r#"class="avoid" data-car="K1" data-vertex="{v}""#)), "{v}");
    }
    assert_eq!(svg.matches(r#"class="avoid""#).count(), 2);
    // A request any crane serves says so.
    assert!(svg.contains(">pick2: 1 crane</text>"), "{svg}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_mission_is_located_and_nothing_is_drawn() {
    let dir = scratch_dir("city", "bad");
    let m = dir.join("mission.toml");
    let src = std::fs::read_to_string(example("rule_city/mission.toml")).unwrap();
    std::fs::write(&m, src.replacen("start = \"R2l\"", "start = \"R9x\"", 1)).unwrap();
    let svg = dir.join("city.svg");
    let o = rule_station(&["city", m.to_str().unwrap(), "--svg", svg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("R9x") && stderr(&o).contains("mission.toml:"), "{}", stderr(&o));
    assert!(!svg.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A mission error about places of the city: the error located in the
/// file (exit 2) and, on the picture of the city alone, the places ringed
/// in red with the error beside them; for a wrong road, the declared
/// vertices alone.
#[test]
fn a_mission_error_points_at_its_place_on_the_map() {
    let src = std::fs::read_to_string(example("rule_city/mission.toml")).unwrap();
    let cases = [
        (
            src.replacen("start = \"R2l\"\n", "start = \"R2l\"\navoid = [\"R2l\"]\n", 1),
            "R2l",
            "robot `C1` starts at `R2l`, which its avoid list forbids",
        ),
        (
            src.replacen(
                "at = [\"P1\", \"P2\", \"P3\", \"P4\", \"P5\"]",
                "at = [\"P1\", \"P2\", \"P3\", \"P5\"]",
                1,
            ),
            "P4",
            "request `H1` is shared, but it occurs at `P4`, where robots cannot communicate",
        ),
        (
            src.replacen("from = \"I3\"\nto = \"I2\"", "from = \"P3\"\nto = \"I2\"", 1),
            "P3",
            "road `R4` ends at `P3`, a lot, not an intersection",
        ),
    ];
    for (k, (text, place, message)) in cases.iter().enumerate() {
        let dir = scratch_dir("city", &format!("place{k}"));
        let m = dir.join("mission.toml");
        std::fs::write(&m, text).unwrap();
        let (svg, html) = (dir.join("city.svg"), dir.join("city.html"));
        let o = rule_station(&[
            "city",
            m.to_str().unwrap(),
            "--svg",
            svg.to_str().unwrap(),
            "--html",
            html.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(message) && err.contains("mission.toml:"), "{err}");
        let drawing = std::fs::read_to_string(&svg).expect("the map of the city");
        let rings: Vec<&str> =
            drawing.lines().filter(|l| l.starts_with(r#"<circle class="error""#)).collect();
        assert_eq!(rings.len(), 1, "{drawing}");
        assert!(rings[0].contains(&format!(r#"data-vertex="{place}""#)), "{}", rings[0]);
        assert!(drawing.contains(message), "the error beside its place");
        // The title is the located error, line and column as on stderr.
        let path = m.to_str().unwrap();
        let located = err.lines().find(|l| l.contains(message)).unwrap();
        let at = located.split(path).nth(1).and_then(|r| r.split(": ").next()).unwrap();
        assert!(at.starts_with(':') && at[1..].contains(':'), "line and column: {located}");
        let title = format!("<title>{}{at}: {}", sim_hal_escape(path), sim_hal_escape(message));
        assert!(drawing.contains(&title), "{title}\n{drawing}");
        let page = std::fs::read_to_string(&html).unwrap();
        assert!(page.contains(rings[0]));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `t` as the pictures escape it.
fn sim_hal_escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

#[test]
fn the_html_page_holds_the_picture_and_lists_what_it_marks() {
    let dir = scratch_dir("city", "html");
    let (svg_path, html_path) = (dir.join("city.svg"), dir.join("page/city.html"));
    let mission = example("five_cars/mission.toml");
    let o = rule_station(&[
        "city",
        &mission,
        "--svg",
        svg_path.to_str().unwrap(),
        "--html",
        html_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let html = std::fs::read_to_string(&html_path).unwrap();
    // Self-contained: the same picture inline, nothing fetched.
    assert!(html.starts_with("<!DOCTYPE html>") && html.contains(svg.trim()), "the SVG is inline");
    for fetch in ["<link", "src=", "@import", "url(http"] {
        assert!(!html.contains(fetch), "{fetch} in the page");
    }
    // A row per request and per robot of the mission file, whose vertices
    // are marks of the picture.
    let toml: toml::Table = std::fs::read_to_string(&mission).unwrap().parse().unwrap();
    let rows = |class: &str| html.matches(&format!(r#"<tr class="{class}""#)).count();
    assert_eq!(rows("request"), toml["requests"].as_table().unwrap().len());
    assert_eq!(rows("robot"), toml["robot"].as_array().unwrap().len());
    for (name, _) in toml["requests"].as_table().unwrap() {
        let key = format!(r#"data-request="{name}" data-vertices=""#);
        let at = html.find(&key).unwrap_or_else(|| panic!("no row for {name}")) + key.len();
        let vertices = &html[at..at + html[at..].find('"').unwrap()];
        assert!(!vertices.is_empty(), "{name} occurs somewhere");
        for v in vertices.split(' ') {
            assert!(
                svg.contains(&format!(r#"class="request" data-vertex="{v}""#)),
                "{name} at {v}"
            );
        }
    }
    // Without a picture to write, nothing to do: exit 2 naming the flags.
    let o = rule_station(&["city", &mission]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--svg") && stderr(&o).contains("--html"), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
