//! Hardware in the loop: car C1 of the paper's case study runs its firmware
//! on the emulated Cortex-M4F (QEMU mps2-an386), C2 on the host, sharing H1
//! and H2 through wait-and-leave; and the firmware refuses bad flash slots.
//! Needs the `qemu` feature, qemu-system-arm and the firmware image
//! (`.ci/run` builds and installs both).
#![cfg(feature = "qemu")]

use std::path::PathBuf;

use rule_station::simulation::{Verdict, judge, world_spec};
use rule_station::synthesis::{Config, synthesize};
use rule_tests::load_example;
use shared_proto::link::{SLOT_HEADER, Slot};
use sim_hal::qemu::{Boot, QemuCar, QemuError, QemuOptions};
use sim_hal::{Hil, Outcome, SimConfig, simulate_hil};

fn options() -> QemuOptions {
    let firmware = std::env::var_os("RULE_FIRMWARE").map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../firmware/target/thumbv7em-none-eabihf/release/rule-board")
    });
    assert!(firmware.exists(), "no firmware image at {}: run .ci/run", firmware.display());
    QemuOptions { firmware, qemu: "qemu-system-arm".into(), extra: Vec::new() }
}

#[test]
fn paper_case_study_with_c1_on_the_emulated_board() {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let spec = world_spec(&mission, &s);
    let config = SimConfig { seed: 3, loss: 0.2, dup: 0.1, ..SimConfig::default() };
    let report = simulate_hil(&spec, &config, Some(&Hil { car: 0, options: options() })).unwrap();
    assert_eq!(report.outcome, Outcome::Completed);
    assert!(report.safety_violations.is_empty(), "{:?}", report.safety_violations);
    let (verdict, accepted) = judge(&report, &s);
    assert!(accepted);
    assert_eq!(verdict, Verdict::Satisfied);
    let served: Vec<usize> =
        report.cars[0].services.iter().map(|x| usize::from(x.request)).collect();
    let planned: Vec<usize> = s.robots[0].service_plan.iter().map(|x| x.index()).collect();
    assert_eq!(served, planned, "C1 (emulated) served its plan");
    let q = report.qemu.expect("C1 ran in QEMU");
    assert_eq!(q.car, 0);
    assert!(q.frames > 100);
    assert!(q.stack_peak > 0 && q.stack_peak < 8 * 1024, "stack peak {} bytes", q.stack_peak);
    // The same run on the host gives the same services: the firmware is the same code.
    let host = sim_hal::simulate(&spec, &config).unwrap();
    assert_eq!(host.word, report.word);
}

fn slot(robot: u8, mission: u64, table: &[u8]) -> Vec<u8> {
    let mut buf = vec![0u8; SLOT_HEADER + table.len()];
    Slot { robot, mission, seq: 0, table }.write(&mut buf).unwrap().to_vec()
}

fn refusal(slot_bytes: &[u8], tag: &str) -> (String, String) {
    match QemuCar::launch(&options(), Boot::Slot(slot_bytes), tag) {
        Err(QemuError::Refused { reason, console }) => (reason, console),
        Err(e) => panic!("{tag}: expected a refusal, got {e}"),
        Ok(_) => panic!("{tag}: the firmware accepted a bad slot"),
    }
}

#[test]
fn the_firmware_refuses_bad_tables() {
    let (mission, task) = load_example("rule_city");
    let s = synthesize(&mission, &task, &Config::default()).unwrap();
    let (c1, c2) = (&s.robots[0].table, &s.robots[1].table);

    let mut corrupt = c1.clone();
    corrupt[30] ^= 0x55;
    let (reason, console) = refusal(&slot(0, s.plan_hash, &corrupt), "corrupt");
    assert!(reason.starts_with("corrupt strategy table: CRC"), "{reason}");
    assert!(console.contains("rule-board: refused: corrupt strategy table"), "{console}");

    let (reason, _) = refusal(&slot(0, s.plan_hash, c2), "foreign-robot");
    assert_eq!(reason, "table of robot 1, expected robot 0");

    let (reason, _) = refusal(&slot(0, s.plan_hash ^ 1, c1), "foreign-mission");
    assert!(reason.starts_with("table of mission"), "{reason}");

    let (reason, console) = refusal(&[0xff; 64], "missing");
    assert_eq!(reason, "no strategy table in the flash slot");
    assert!(console.contains("no strategy table"), "{console}");

    // And a good slot boots.
    let car = QemuCar::launch(&options(), Boot::Slot(&slot(0, s.plan_hash, c1)), "good").unwrap();
    assert_eq!(car.hello, (0, s.plan_hash, s.robots[0].steps.len() as u16));
}
