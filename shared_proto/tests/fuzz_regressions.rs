//! Every input of `fuzz/testdata/` (seed tables and inputs the fuzzer found
//! interesting) goes through the decoders: no panic, and the seeds decode.

use std::path::Path;

use shared_proto::sync::SyncMessage;
use shared_proto::table::{CRC, StrategyTable};

#[test]
fn fuzz_inputs_never_panic() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/testdata/table_decode");
    let mut seeds = 0;
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        files += 1;
        let decoded = StrategyTable::from_bytes(&bytes);
        if path.extension().is_some_and(|e| e == "strat") {
            let table = decoded.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(table.steps().count(), usize::from(table.header().steps));
            seeds += 1;
        }
        let mut sealed = bytes.clone();
        sealed.extend_from_slice(&CRC.checksum(&bytes).to_le_bytes());
        let _ = StrategyTable::from_bytes(&sealed);
        let _ = SyncMessage::decode(&bytes);
    }
    assert!(seeds >= 2 && files > seeds, "{seeds} seeds, {files} files");
}
