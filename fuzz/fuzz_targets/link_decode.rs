//! `rule_fuzz::link_decode` (see `fuzz/src/lib.rs`) under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rule_fuzz::link_decode(data);
});
