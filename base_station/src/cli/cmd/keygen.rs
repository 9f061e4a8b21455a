//! `rule-station keygen`: the station's key pair; `rule-station enroll`:
//! the robots' identity keys.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::{EnrollArgs, KeygenArgs};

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
        crate::keys::fingerprint(&key.to_bytes())
    );
    Ok(ExitCode::SUCCESS)
}

/// Runs `enroll`.
///
/// # Errors
/// A bad mission, an unknown robot, an identity already there without
/// `--force`, an unwritable directory (exit 2).
pub fn enroll(args: &EnrollArgs) -> Result<ExitCode, CliError> {
    let mission = crate::mission::Mission::load(&args.mission)?;
    let e = crate::keys::enroll(&mission, &args.out, &args.robot, args.force)?;
    for (name, path, key) in &e.made {
        println!(
            "wrote {} (robot {name}'s identity: copy it to that car alone, rule-car --identity); fingerprint {}",
            path.display(),
            crate::keys::fingerprint(&key.to_bytes())
        );
    }
    println!(
        "wrote {} (the enrolled robots' public keys: the station's, --robots)",
        e.robots.display()
    );
    Ok(ExitCode::SUCCESS)
}
