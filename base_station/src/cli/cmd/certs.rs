//! `rule-station certs`: the team's TLS certificates for zenoh's mutual TLS.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::CertsArgs;

/// Runs the command.
///
/// # Errors
/// A bad mission, certificates already there without `--force`, a bad
/// `--host`, an unwritable directory (exit 2).
pub fn run(args: &CertsArgs) -> Result<ExitCode, CliError> {
    #[cfg(feature = "zenoh")]
    {
        let mission = crate::mission::Mission::load(&args.mission)?;
        let hosts: Vec<String> = if args.host.is_empty() {
            crate::certs::DEFAULT_HOSTS.iter().map(|h| (*h).to_owned()).collect()
        } else {
            args.host.clone()
        };
        let w = crate::certs::generate(
            &mission,
            &args.out,
            &hosts,
            args.days,
            args.force,
            args.ca_key.as_deref(),
        )?;
        println!(
            "wrote the certificate authority {} (give it to every node: --tls-ca)",
            w.ca.display()
        );
        match &args.ca_key {
            Some(k) => println!(
                "wrote its key to {} (keep it there, private: it goes to no node)",
                k.display()
            ),
            None => println!(
                "its key is not kept (no node needs it; --ca-key FILE keeps it outside {})",
                args.out.display()
            ),
        }
        for (name, cert, key) in &w.nodes {
            println!(
                "{name}: --tls-cert {} --tls-key {} (with ca.pem, to {name}'s machine only)",
                cert.display(),
                key.display()
            );
        }
        println!(
            "router (zenohd -c {}): its certificate, the access rules, listening on the first IP address of --host",
            w.router.display()
        );
        println!(
            "valid {} days for {}; run the station and every car with these and tls/ endpoints",
            args.days,
            hosts.join(", ")
        );
        Ok(ExitCode::SUCCESS)
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = args;
        Err(CliError::Failed(super::net::NO_ZENOH.into()))
    }
}
