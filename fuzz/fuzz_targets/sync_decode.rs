//! Wait-and-leave message decoding must never panic, and round-trips.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shared_proto::sync::SyncMessage;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = SyncMessage::decode(data) {
        let mut buf = [0u8; SyncMessage::MAX_LEN];
        let again = m.encode(&mut buf).expect("MAX_LEN suffices");
        assert_eq!(SyncMessage::decode(again), Ok(m));
    }
});
