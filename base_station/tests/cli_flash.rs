//! `rule-station flash OUTDIR --image DIR`: per-robot firmware images.

use std::path::PathBuf;
use std::process::Command;

use shared_proto::link::Slot;
use shared_proto::table::StrategyTable;

mod common;

use common::{rule_station, stderr};

/// The paper's example compiled in a scratch directory, and a stand-in
/// firmware file (the images copy it; QEMU runs are in tests/tests/qemu.rs).
fn compiled(tag: &str) -> (PathBuf, PathBuf) {
    let dir = common::scratch_example("flash", "rule_city", tag);
    let o = rule_station(&["compile", dir.join("task.re").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fw = dir.join("firmware.elf");
    std::fs::write(&fw, b"\x7fELF stand-in").unwrap();
    (dir, fw)
}

#[test]
fn writes_one_image_per_robot() {
    let (dir, fw) = compiled("images");
    let images = dir.join("images");
    let o = rule_station(&[
        "flash",
        dir.join("out").to_str().unwrap(),
        "--image",
        images.to_str().unwrap(),
        "--firmware",
        fw.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("C1: ") && text.contains("at 0x00100000"), "{text}");
    // What a flash over the link would take, and where it leads.
    assert!(text.contains("over the link") && text.contains("at 115,200 baud"), "{text}");
    assert!(
        text.contains("rule-car --name C1 --mission") && text.contains("--board qemu"),
        "{text}"
    );
    for (i, robot) in ["C1", "C2"].iter().enumerate() {
        let d = images.join(robot);
        assert_eq!(std::fs::read(d.join("rule-board.elf")).unwrap(), b"\x7fELF stand-in");
        let slot_bytes = std::fs::read(d.join("slot.bin")).unwrap();
        let slot = Slot::parse(&slot_bytes).expect("a slot");
        assert_eq!(usize::from(slot.robot), i);
        let table = std::fs::read(dir.join("out").join(format!("{robot}.strat"))).unwrap();
        assert_eq!(slot.table, &table[..]);
        let t = StrategyTable::from_bytes(slot.table).unwrap();
        t.check_owner(slot.mission, slot.robot).unwrap();
        let run = std::fs::read_to_string(d.join("run.sh")).unwrap();
        assert!(run.contains("qemu-system-arm -cpu cortex-m4 -machine mps2-an386"), "{run}");
        assert!(
            run.contains("-device loader,file=slot.bin,addr=0x00100000 -kernel rule-board.elf"),
            "{run}"
        );
        assert!(run.contains("host=127.0.0.1"), "loopback only: {run}");
        assert!(run.contains(&format!("rule-car --name '{robot}'")), "{run}");
    }
}

#[test]
fn refuses_foreign_or_missing_tables() {
    let (dir, fw) = compiled("foreign");
    let out = dir.join("out");
    // C2's table in C1's place.
    std::fs::copy(out.join("C2.strat"), out.join("C1.strat")).unwrap();
    let args = |image: &str| {
        vec![
            "flash".to_owned(),
            out.display().to_string(),
            "--image".into(),
            dir.join(image).display().to_string(),
            "--firmware".into(),
            fw.display().to_string(),
        ]
    };
    let run = |a: Vec<String>| {
        Command::new(env!("CARGO_BIN_EXE_rule-station")).args(&a).output().unwrap()
    };
    let o = run(args("i1"));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("refused for robot C1: table of robot 1, expected robot 0"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("i1/C1").exists(), "nothing written for a refused table");
    std::fs::remove_file(out.join("C1.strat")).unwrap();
    let o = run(args("i2"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("C1.strat: cannot read the file"), "{}", stderr(&o));
    // A table from another compilation (another task) is foreign to this mission.
    let (other, _) = compiled("other");
    std::fs::write(other.join("task.re"), "H1 (L1 & L2) H2 (L1 & L3)").unwrap();
    let o = rule_station(&["compile", other.join("task.re").to_str().unwrap()]);
    assert!(o.status.success());
    std::fs::copy(other.join("out/C1.strat"), out.join("C1.strat")).unwrap();
    let o = run(args("i3"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("refused for robot C1: table of mission"), "{}", stderr(&o));
}

#[test]
fn needs_a_target_and_a_firmware() {
    let (dir, _) = compiled("args");
    let out = dir.join("out");
    if cfg!(feature = "zenoh") {
        // Over the network, with no car running: the cars are named.
        let k = rule_station(&["keygen", "--out", dir.to_str().unwrap()]);
        assert!(k.status.success(), "{}", stderr(&k));
        let mission = dir.join("mission.toml");
        let e =
            rule_station(&["enroll", mission.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
        assert!(e.status.success(), "{}", stderr(&e));
        let (key, robots) = (dir.join("station.key"), dir.join("robots.pub"));
        let o = rule_station(&[
            "flash",
            out.to_str().unwrap(),
            "--key",
            key.to_str().unwrap(),
            "--robots",
            robots.to_str().unwrap(),
            "--wait",
            "0.3",
            "--listen",
            "tcp/127.0.0.1:0",
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("car C1 is not on the network"), "{}", stderr(&o));
    } else {
        // A build without the network: say how to get it, or to write images.
        let o = rule_station(&["flash", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1));
        assert!(stderr(&o).contains("--features zenoh"), "{}", stderr(&o));
        assert!(stderr(&o).contains("give --image DIR"), "{}", stderr(&o));
    }
    let o = rule_station(&[
        "flash",
        out.to_str().unwrap(),
        "--image",
        dir.join("img").to_str().unwrap(),
        "--firmware",
        "/nonexistent/rule-board",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no firmware image here"), "{}", stderr(&o));
}

/// `rule-station flash DIR/out --image DIR/images` with a stand-in
/// firmware in `dir`, and `more` flags.
fn flash_images(dir: &std::path::Path, more: &[&str]) -> std::process::Output {
    let fw = dir.join("firmware.elf");
    std::fs::write(&fw, b"\x7fELF stand-in").unwrap();
    let (out, images) = (dir.join("out"), dir.join("images"));
    let mut args = vec![
        "flash",
        out.to_str().unwrap(),
        "--image",
        images.to_str().unwrap(),
        "--firmware",
        fw.to_str().unwrap(),
    ];
    args.extend_from_slice(more);
    rule_station(&args)
}

#[test]
fn the_task_beside_the_tables_is_the_one_they_were_compiled_from() {
    // examples/rule_city holds task.re and task.ltl: tables compiled from
    // the formula are flashed with the formula, found by their plan hash
    // (with task.re they would be refused as another compilation's).
    let dir = common::scratch_example("flash", "rule_city", "formula");
    let o = rule_station(&["compile", dir.join("task.ltl").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = flash_images(&dir, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Compiled from task.re instead: that one is found.
    let o = rule_station(&["compile", dir.join("task.re").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(flash_images(&dir, &[]).status.success());
    // Only the other task beside them: refused, naming the compilation.
    std::fs::remove_file(dir.join("task.re")).unwrap();
    let o = flash_images(&dir, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn the_task_is_told_by_the_mission_given_with_mission() {
    // The mission elsewhere (`--mission`): the plan hash that picks the task
    // beside the tables is taken with that mission, not with a
    // mission.toml that is not there.
    let dir = common::scratch_example("flash", "rule_city", "elsewhere");
    let elsewhere = dir.join("missions");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let mission = elsewhere.join("city.toml");
    std::fs::rename(dir.join("mission.toml"), &mission).unwrap();
    let m = mission.to_str().unwrap();
    let o = rule_station(&["compile", dir.join("task.ltl").to_str().unwrap(), "--mission", m]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = flash_images(&dir, &["--mission", m]);
    assert!(o.status.success(), "{}", stderr(&o));
}
