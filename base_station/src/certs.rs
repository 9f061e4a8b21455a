//! The team's TLS certificates for zenoh's mutual TLS (`rule-station
//! certs`): a certificate authority of the team, and one certificate per
//! node signed by it, whose common name is the node's identity in the
//! access rules (`sim_hal::net::AccessRules`): `station`, `router`, and
//! each robot's name. Every certificate names the hosts the nodes are
//! reached at (zenoh checks the name on connect) and serves both to listen
//! and to connect (TLS server and client). Made with `rcgen`.

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use sim_hal::net::{ROUTER_NAME, STATION_NAME};

use crate::diagnostic::InputError;
use crate::keys::write_new;
use crate::mission::Mission;

/// The hosts put in every certificate unless told otherwise.
pub const DEFAULT_HOSTS: [&str; 2] = ["localhost", "127.0.0.1"];

/// What [`generate`] wrote.
#[derive(Clone, Debug)]
pub struct Written {
    /// The certificate authority's certificate (give it to every node).
    pub ca: PathBuf,
    /// A zenohd configuration for a router between the station and the
    /// cars, with the router's certificate and the access rules.
    pub router: PathBuf,
    /// Each node's name and its certificate and key files.
    pub nodes: Vec<(String, PathBuf, PathBuf)>,
}

/// The certificate of node `name` in `dir`.
pub fn cert_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.pem"))
}

/// The private key of node `name` in `dir`.
pub fn key_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.key"))
}

/// Makes the team's certificates for `mission` in `dir`, valid for `days`
/// days from now, naming `hosts`. Files there are kept unless `force`.
/// The authority's key is written only to `ca_key` when given (outside
/// `dir`, whose files go to the nodes): without it, it is forgotten once
/// the certificates are signed, so no node's copy of `dir` can make more.
///
/// # Errors
/// A robot named as the station or the router, a host that cannot be in
/// a certificate, files already there (without `force`), `ca_key` inside
/// `dir`, an unwritable directory.
pub fn generate(
    mission: &Mission,
    dir: &Path,
    hosts: &[String],
    days: u32,
    force: bool,
    ca_key: Option<&Path>,
) -> Result<Written, InputError> {
    if let Some(k) = ca_key {
        let parent = k.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => a == b,
        };
        if same(parent, dir) {
            return Err(InputError::flag(
                "--ca-key",
                format!(
                    "{} is in {}, whose files go to every node: keep the authority's key elsewhere",
                    k.display(),
                    dir.display()
                ),
            ));
        }
    }
    for r in &mission.robots {
        if r.name == STATION_NAME || r.name == ROUTER_NAME || r.name == "ca" {
            return Err(InputError::file(
                &mission.path,
                format!(
                    "robot `{}` has the name of a certificate of its own (station, router, ca): rename the robot",
                    r.name
                ),
            ));
        }
    }
    let mut names = vec![STATION_NAME.to_owned(), ROUTER_NAME.to_owned()];
    names.extend(mission.robots.iter().map(|r| r.name.clone()));
    let ca_path = cert_path(dir, "ca");
    let mut all = vec![ca_path.clone(), dir.join("zenohd.json5")];
    all.extend(ca_key.map(Path::to_path_buf));
    for n in &names {
        all.extend([cert_path(dir, n), key_path(dir, n)]);
    }
    if !force {
        if let Some(p) = all.iter().find(|p| p.exists()) {
            return Err(InputError::file(p, "a certificate is already here; it is kept")
                .with_help("use the ones there, or make new ones with `rule-station certs --force` (every node then needs its new files)"));
        }
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| InputError::file(dir, format!("cannot create: {e}")))?;
    let bad = |what: String| InputError::file(dir, what);
    let now = time::OffsetDateTime::now_utc();
    let validity = |p: &mut CertificateParams| {
        p.not_before = now - time::Duration::hours(1);
        p.not_after = now + time::Duration::days(i64::from(days));
    };

    let ca_pair = KeyPair::generate().map_err(|e| bad(format!("cannot make a key: {e}")))?;
    let mut ca = CertificateParams::new(Vec::<String>::new())
        .map_err(|e| bad(format!("certificate authority: {e}")))?;
    ca.distinguished_name.push(DnType::CommonName, format!("rule-station CA of {}", mission.name));
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut ca);
    let ca_cert =
        ca.self_signed(&ca_pair).map_err(|e| bad(format!("certificate authority: {e}")))?;
    write_new(&ca_path, ca_cert.pem(), false)?;
    // An authority's key of an earlier run of `certs` in the nodes' folder
    // goes: the new certificates are not of it, and it must not travel.
    let _ = std::fs::remove_file(key_path(dir, "ca"));
    if let Some(k) = ca_key {
        if let Some(p) = k.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(p)
                .map_err(|e| InputError::file(p, format!("cannot create: {e}")))?;
        }
        write_new(k, ca_pair.serialize_pem(), true)?;
    }
    let issuer = Issuer::new(ca, ca_pair);

    let mut nodes = Vec::new();
    for name in names {
        let key = KeyPair::generate().map_err(|e| bad(format!("cannot make a key: {e}")))?;
        let mut p = CertificateParams::new(hosts.to_vec())
            .map_err(|e| bad(format!("--host: {e} (a DNS name or an IP address)")))?;
        p.distinguished_name.push(DnType::CommonName, name.clone());
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::KeyEncipherment];
        p.extended_key_usages =
            vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        validity(&mut p);
        let cert =
            p.signed_by(&key, &issuer).map_err(|e| bad(format!("certificate of {name}: {e}")))?;
        let (c, k) = (cert_path(dir, &name), key_path(dir, &name));
        write_new(&c, cert.pem(), false)?;
        write_new(&k, key.serialize_pem(), true)?;
        nodes.push((name, c, k));
    }
    let keys = sim_hal::net::Keys::new(&mission.name)
        .map_err(|e| InputError::file(&mission.path, e.to_string()))?;
    let rules =
        sim_hal::net::AccessRules::new(&keys, mission.robots.iter().map(|r| r.name.clone()));
    let tls = sim_hal::net::Tls {
        ca: ca_path.clone(),
        cert: cert_path(dir, ROUTER_NAME),
        key: key_path(dir, ROUTER_NAME),
    };
    let router = dir.join("zenohd.json5");
    let listen = format!(
        "tls/{}:7447",
        hosts
            .iter()
            .find(|h| h.parse::<std::net::IpAddr>().is_ok())
            .map_or("127.0.0.1", String::as_str)
    );
    write_new(&router, sim_hal::net::router_config(&tls, &rules, &listen), false)?;
    Ok(Written { ca: ca_path, router, nodes })
}
