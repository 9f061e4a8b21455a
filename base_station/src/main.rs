//! The `rule-station` binary; everything happens in [`rule_station::cli`].

use std::process::ExitCode;

fn main() -> ExitCode {
    match rule_station::cli::run() {
        Ok(code) => code,
        Err(e) => rule_station::cli::report(&e),
    }
}
