//! The bodies of the fuzz targets, one function per input the product
//! takes from outside: each takes arbitrary bytes and asserts what must
//! hold for every input (no panic; what decodes encodes back to itself;
//! an error names a place inside the input).
//!
//! `fuzz_targets/*.rs` run them under libFuzzer (`cargo +nightly fuzz run
//! NAME`, by hand, see README.md); `tests/tests/fuzz_bounded.rs` runs them
//! in every `.ci/run`, on stable, over the seed inputs of `testdata/` and a
//! bounded number of seeded mutations of them.
#![allow(clippy::missing_panics_doc)]

use robot_fw::time::Instant;
use robot_fw::{Config, Executor, Input, Sensor};
use rule_station::automata::Alphabet;
use shared_proto::deploy::{DecodeError, Envelope};
use shared_proto::link::{self, Down, Slot, Up};
use shared_proto::sync::SyncMessage;
use shared_proto::table::{CRC, StrategyTable};

/// The mission file hash the network frames are decoded against.
pub const MISSION: u64 = 0x6d15_5105_0f11_e5ed;

/// `data`, and `data` sealed with its CRC-32 (most random inputs die at
/// the CRC; sealed, they reach the decoder behind it).
fn with_sealed(data: &[u8], mut f: impl FnMut(&[u8])) {
    f(data);
    let mut sealed = data.to_vec();
    sealed.extend_from_slice(&CRC.checksum(data).to_le_bytes());
    f(&sealed);
}

/// A strategy table: decoding never panics, and what it accepts runs
/// through the executor under every sensor. `true` when some form of
/// `data` decoded.
pub fn table_decode(data: &[u8]) -> bool {
    let mut decoded = false;
    with_sealed(data, |bytes| {
        let Ok(table) = StrategyTable::from_bytes(bytes) else { return };
        decoded = true;
        assert_eq!(table.steps().count(), usize::from(table.header().steps));
        let h = *table.header();
        let mut e =
            Executor::new(bytes, h.plan_hash, h.robot, Config::default()).expect("validated above");
        let mut now = 0;
        let _ = e.handle(Input::Start, Instant::from_millis(now));
        for s in Sensor::ALL.iter().cycle().take(64) {
            now += 500;
            let _ = e.handle(Input::Sensor(*s), Instant::from_millis(now));
            let _ = e.handle(Input::Tick, Instant::from_millis(now));
        }
    });
    decoded
}

/// A wait-and-leave frame: decoding never panics, and round-trips.
/// `true` when it decoded.
pub fn sync_decode(data: &[u8]) -> bool {
    let Ok(m) = SyncMessage::decode(data) else { return false };
    let mut buf = [0u8; SyncMessage::MAX_LEN];
    let again = m.encode(&mut buf).expect("MAX_LEN suffices");
    assert_eq!(SyncMessage::decode(again), Ok(m));
    true
}

/// A deployment message off the network (`Envelope`), bare or inside a
/// signed frame: decoding never panics, and what decodes round-trips
/// (under [`MISSION`], or the mission file it names). `true` when some
/// form of `data` decoded.
pub fn envelope_decode(data: &[u8]) -> bool {
    let mut decoded = false;
    with_sealed(data, |bytes| {
        let inner = shared_proto::auth::split(bytes).map(|(m, _)| m).ok();
        for b in [Some(bytes), inner].into_iter().flatten() {
            let env = match Envelope::decode(b, MISSION) {
                Err(DecodeError::ForeignMission { found, .. }) => Envelope::decode(b, found),
                other => other,
            };
            if let Ok(env) = env {
                let again = env.to_vec();
                assert_eq!(Envelope::decode(&again, env.mission), Ok(env));
                decoded = true;
            }
        }
    });
    decoded
}

/// A board's link frame, either way, and a flash slot: decoding never
/// panics, and what decodes round-trips. `true` when a frame decoded.
pub fn link_decode(data: &[u8]) -> bool {
    let _ = Slot::parse(data);
    let mut decoded = false;
    let mut buf = data.to_vec();
    if let Ok(m) = link::decode::<Down<'_>>(&mut buf) {
        let mut out = [0u8; link::MAX_FRAME];
        let mut frame = link::encode(&m, &mut out).expect("a decoded frame fits").to_vec();
        assert_eq!(link::decode::<Down<'_>>(&mut frame), Ok(m));
        decoded = true;
    }
    let mut buf = data.to_vec();
    if let Ok(m) = link::decode::<Up<'_>>(&mut buf) {
        let mut out = [0u8; link::MAX_FRAME];
        let mut frame = link::encode(&m, &mut out).expect("a decoded frame fits").to_vec();
        assert_eq!(link::decode::<Up<'_>>(&mut frame), Ok(m));
        decoded = true;
    }
    decoded
}

/// A task's text, as a regular expression and as a formula of LTLf:
/// parsing never panics; an error's span lies inside the text, on
/// character boundaries; what parses prints as text that parses again.
/// `true` when it parsed either way.
pub fn task_parse(data: &[u8]) -> bool {
    let Ok(src) = std::str::from_utf8(data) else { return false };
    let alphabet = Alphabet::new(["a", "b", "c", "L1", "H1"]).expect("names");
    let inside = |span: std::ops::Range<usize>| {
        span.start <= span.end
            && span.end <= src.len()
            && src.is_char_boundary(span.start)
            && src.is_char_boundary(span.end)
    };
    let regex = match rule_station::automata::regex::parse(src, &alphabet) {
        Ok(ast) => {
            let text = ast.to_text(&alphabet);
            assert!(
                rule_station::automata::regex::parse(&text, &alphabet).is_ok(),
                "{src:?} prints as {text:?}, which does not parse"
            );
            true
        }
        Err(e) => {
            assert!(inside(e.span()), "{src:?}: {e} at {:?}", e.span());
            false
        }
    };
    let formula = match rule_station::automata::ltlf::parse(src, &alphabet) {
        Ok(_) => true,
        Err(e) => {
            assert!(inside(e.span.clone()), "{src:?}: {} at {:?}", e.message, e.span);
            false
        }
    };
    regex || formula
}
