//! Strategy-table decoding must never panic, and what it accepts must run.
#![no_main]

use libfuzzer_sys::fuzz_target;
use robot_fw::{Config, Executor, Input, Sensor};
use robot_fw::time::Instant;
use shared_proto::table::StrategyTable;

fuzz_target!(|data: &[u8]| {
    check(data);
    // Most inputs die at the CRC; seal them too, to reach the step checks.
    let mut sealed = data.to_vec();
    sealed.extend_from_slice(&shared_proto::table::CRC.checksum(data).to_le_bytes());
    check(&sealed);
});

fn check(data: &[u8]) {
    let Ok(table) = StrategyTable::from_bytes(data) else { return };
    assert_eq!(table.steps().count(), usize::from(table.header().steps));
    let h = *table.header();
    let mut e = Executor::new(data, h.plan_hash, h.robot, Config::default()).expect("validated above");
    let mut now = 0;
    let _ = e.handle(Input::Start, Instant::from_millis(now));
    for s in [Sensor::AtIntersection, Sensor::GreenLight, Sensor::OnRoad, Sensor::AtLot, Sensor::Parked, Sensor::Arrived]
        .iter()
        .cycle()
        .take(64)
    {
        now += 500;
        let _ = e.handle(Input::Sensor(*s), Instant::from_millis(now));
        let _ = e.handle(Input::Tick, Instant::from_millis(now));
    }
}
