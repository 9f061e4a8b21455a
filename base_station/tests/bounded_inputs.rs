//! Every input bounded: numeric flags range-checked before anything is
//! done, coordinates finite, names that reach files restricted, image
//! output replaced in one step, input files capped, long tasks linear.
//! The findings of "Trust nothing" as regression tests.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

use common::{rule_station, s, stderr};

fn scratch(tag: &str) -> PathBuf {
    common::scratch_example("bounded", "rule_city", tag)
}

/// Exit 2, naming `what` on standard error, and no panic.
fn refused(o: &Output, what: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(what), "expected {what:?} in: {e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn numeric_flags_are_range_checked_before_anything_runs() {
    let dir = scratch("flags");
    let task = dir.join("task.re");
    let t = s(&task);
    // The finding: this panicked with a remainder by zero.
    refused(&rule_station(&["sim", t, "--max-delay", "18446744073709551615"]), "--max-delay");
    refused(&rule_station(&["sim", t, "--time-limit", "0"]), "--time-limit");
    refused(&rule_station(&["sim", t, "--loss", "NaN"]), "--loss");
    for (flag, bad) in [
        ("--time-scale", "NaN"),
        ("--time-scale", "0"),
        ("--time-scale", "-1e-9"),
        ("--time-scale", "1e300"),
        ("--light-cycle", "0"),
        ("--light-cycle", "inf"),
        ("--timeout", "-0"),
        ("--timeout", "nan"),
        ("--wait", "0"),
        ("--flash-timeout", "1e9"),
    ] {
        // deploy refuses before it compiles or opens a session: no out/.
        // (FLAG=VALUE, so that a negative number is a value, not a flag.)
        let arg = format!("{flag}={bad}");
        let o = rule_station(&["deploy", t, &arg]);
        refused(&o, flag);
        assert!(!dir.join("out").exists(), "{flag} {bad}: deploy wrote tables first");
        refused(&rule_station(&["monitor", s(&dir.join("out")), &arg]), flag);
    }
    for (flag, bad) in [
        ("--max-states", "0"),
        ("--search-depth", "0"),
        ("--search-depth", "100000"),
        ("--candidates", "0"),
    ] {
        refused(&rule_station(&["compile", t, flag, bad]), flag);
    }
    // In range, the same flags work.
    let o = rule_station(&["sim", t, "--max-delay", "3600000", "--time-limit", "1"]);
    assert_ne!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn coordinates_must_be_finite_and_near() {
    let dir = scratch("coords");
    let m = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    for bad in ["inf", "nan", "-inf", "1e13", "-2e6"] {
        let text = m.replace(
            "P1 = { kind = \"lot\", at = [1.3, 0.7] }",
            &format!("P1 = {{ kind = \"lot\", at = [{bad}, 0.7] }}"),
        );
        assert_ne!(text, m);
        std::fs::write(dir.join("mission.toml"), text).unwrap();
        let o = rule_station(&["compile", s(&dir.join("task.re"))]);
        refused(&o, "vertex `P1` is at");
        assert!(stderr(&o).contains("mission.toml:"), "{}", stderr(&o));
    }
}

#[test]
fn robot_names_cannot_escape_the_output_directory_or_a_script() {
    let dir = scratch("names");
    let m = std::fs::read_to_string(dir.join("mission.toml")).unwrap();
    for bad in ["../../x", "/abs/path", "C1\\nrm -rf ~", ".hidden", "-flag", "a b", "é"] {
        let text = m.replace("name = \"C1\"", &format!("name = \"{bad}\""));
        assert_ne!(text, m);
        std::fs::write(dir.join("mission.toml"), text).unwrap();
        std::fs::write(dir.join("task.re"), "L1").unwrap();
        let o = rule_station(&["compile", s(&dir.join("task.re"))]);
        refused(&o, "is not allowed");
        assert!(!dir.join("out").exists(), "{bad}: wrote tables");
        assert!(!dir.parent().unwrap().join("x.strat").exists());
    }
}

#[test]
fn input_files_are_capped() {
    let dir = scratch("cap");
    // A sparse 17 MiB file: over the 16 MiB cap, and refused without
    // being read whole.
    let f = std::fs::File::create(dir.join("huge.re")).unwrap();
    f.set_len(17 << 20).unwrap();
    let o = rule_station(&[
        "compile",
        s(&dir.join("huge.re")),
        "--mission",
        s(&dir.join("mission.toml")),
    ]);
    refused(&o, "larger than 16 MiB");
    let o = rule_station(&["inspect", s(&dir.join("huge.re"))]);
    refused(&o, "larger than 16 MiB");
}

#[test]
fn a_long_task_compiles() {
    // 20,000 requests in a row: the trace check kept a word per state of
    // the task's DFA (quadratic memory); it now keeps a tree.
    let dir = scratch("long");
    let task = vec!["L1"; 20_000].join(" ");
    std::fs::write(dir.join("task.re"), task).unwrap();
    let o = rule_station(&["compile", s(&dir.join("task.re")), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "ok", "{v}");
}

#[test]
fn a_task_longer_than_the_bound_stops_at_the_bound_in_every_construction() {
    // 300,000 requests in a row under --max-states 10000: each construction
    // stops as its automaton passes the bound (Thompson's construction
    // checked it only at the end; the on-demand path built each robot's
    // local automata with the default bound), naming what grew.
    let dir = scratch("longer");
    let task = vec!["L1"; 300_000].join(" ");
    std::fs::write(dir.join("task.re"), task).unwrap();
    for (construction, said) in
        [("explicit", "the task's NFA"), ("on-demand", "robot C1's local automaton")]
    {
        let path = dir.join("task.re");
        let args = ["compile", s(&path), "--construction", construction, "--max-states", "10000"];
        let o = rule_station(&args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{construction}: {e}");
        assert!(e.contains(said) && e.contains("more than 10000 states"), "{construction}: {e}");
    }
}

#[test]
fn a_refused_flash_leaves_the_previous_images() {
    let dir = scratch("images");
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fw = dir.join("firmware.elf");
    std::fs::write(&fw, b"\x7fELF first").unwrap();
    let images = dir.join("images");
    let flash = |fw: &Path| {
        rule_station(&["flash", s(&dir.join("out")), "--image", s(&images), "--firmware", s(fw)])
    };
    let o = flash(&fw);
    assert!(o.status.success(), "{}", stderr(&o));
    // C2's table refused (damaged), with a new firmware: nothing changes,
    // C1's image included.
    let c2 = dir.join("out/C2.strat");
    let mut bytes = std::fs::read(&c2).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&c2, bytes).unwrap();
    std::fs::write(&fw, b"\x7fELF second").unwrap();
    let o = flash(&fw);
    refused(&o, "refused for robot C2");
    for robot in ["C1", "C2"] {
        let elf = std::fs::read(images.join(robot).join("rule-board.elf")).unwrap();
        assert_eq!(elf, b"\x7fELF first", "{robot}'s image changed");
    }
    // Whole again: both images are replaced, and no scratch directory is left.
    let o = rule_station(&["compile", s(&dir.join("task.re"))]);
    assert!(o.status.success());
    let o = flash(&fw);
    assert!(o.status.success(), "{}", stderr(&o));
    for robot in ["C1", "C2"] {
        let elf = std::fs::read(images.join(robot).join("rule-board.elf")).unwrap();
        assert_eq!(elf, b"\x7fELF second");
    }
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".images"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
