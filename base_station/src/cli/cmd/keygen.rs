//! `rule-station keygen`: the station's key pair.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::KeygenArgs;

/// Runs the command.
///
/// # Errors
/// A key pair already there without `--force`, an unwritable directory (exit 2).
pub fn run(args: &KeygenArgs) -> Result<ExitCode, CliError> {
    let (secret, public, key) = crate::keys::generate(&args.out, args.force)?;
    println!(
        "wrote {} (secret: keep it here) and {} (give it to every car: rule-car --station-key); fingerprint {}",
        secret.display(),
        public.display(),
        crate::keys::fingerprint(&key)
    );
    Ok(ExitCode::SUCCESS)
}
