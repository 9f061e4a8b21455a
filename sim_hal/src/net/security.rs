//! zenoh's own transport security, beside the deployment's signatures and
//! tags: mutual TLS (every node shows a certificate of the team's
//! certificate authority, whose common name is its identity: `station`, or
//! the robot's name), and access rules derived from the mission that let
//! each identity say only its own part of the conversation.
//!
//! The signatures and tags (`shared_proto::auth`) already keep a car from
//! acting on anything the station did not say; TLS adds secrecy (nobody
//! off the team reads the plans, the positions or the lights) and keeps
//! strangers off the network altogether; the access rules keep a car whose
//! certificate is stolen from publishing as another car or as the station
//! (`docs/deployment.md`, "Transport security").

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::NetError;

/// The common name of the station's certificate.
pub const STATION_NAME: &str = "station";

/// The common name of a router's certificate: a router forwards every
/// node's messages, so the nodes trust what it forwards as the team's; it
/// runs the same access rules on what it receives.
pub const ROUTER_NAME: &str = "router";

/// Mutual TLS: the team's certificate authority and this node's own
/// certificate and key, PEM files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tls {
    /// The certificate authority that signed every node's certificate.
    pub ca: PathBuf,
    /// This node's certificate (its common name is its identity).
    pub cert: PathBuf,
    /// This node's private key.
    pub key: PathBuf,
}

/// Who may say what, by certificate common name: the station and a router
/// anything of the mission; each car only its own status, events,
/// liveliness and table answers, and wait-and-leave frames; every
/// identity may subscribe to the mission's keys. Everything else, and
/// every other identity, is denied.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AccessRules {
    /// The mission's root key (`Keys::root`).
    pub root: String,
    /// The robots' names.
    pub robots: Vec<String>,
}

/// A node's transport security.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Security {
    /// The TLS files.
    pub tls: Tls,
    /// The access rules, or `None` to run TLS without them.
    pub rules: Option<AccessRules>,
}

impl AccessRules {
    /// The rules of a mission of keys `keys` and robots `robots`.
    pub fn new(keys: &super::Keys, robots: impl IntoIterator<Item = String>) -> AccessRules {
        AccessRules { root: keys.root().to_owned(), robots: robots.into_iter().collect() }
    }

    /// The rules as zenoh's `access_control` configuration.
    pub fn to_value(&self) -> Value {
        let root = &self.root;
        let all = [
            "put",
            "delete",
            "declare_subscriber",
            "query",
            "declare_queryable",
            "reply",
            "liveliness_token",
            "declare_liveliness_subscriber",
            "liveliness_query",
        ];
        let rule = |id: &str, flows: &[&str], messages: &[&str], keys: &[&str]| json!({ "id": id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys });
        let mission = format!("{root}/**");
        let mut rules = vec![rule("trusted", &["ingress", "egress"], &all, &[&mission])];
        let mut subjects =
            vec![json!({ "id": "trusted", "cert_common_names": [STATION_NAME, ROUTER_NAME] })];
        let mut policies = vec![json!({ "rules": ["trusted"], "subjects": ["trusted"] })];
        for (i, name) in self.robots.iter().enumerate() {
            let own = format!("{root}/car/{name}/**");
            let sync = format!("{root}/sync/**");
            let ids = [
                format!("car{i}-says"),
                format!("car{i}-own"),
                format!("car{i}-hears"),
                format!("car{i}-hears-from-us"),
            ];
            rules.push(rule(&ids[0], &["ingress"], &["put", "delete"], &[&own, &sync]));
            rules.push(rule(
                &ids[1],
                &["ingress"],
                &["liveliness_token", "declare_queryable", "query", "reply"],
                &[&own],
            ));
            // Declaring interest reveals nothing it may not hear, and the
            // node's own egress rules decide what it is sent.
            rules.push(rule(
                &ids[2],
                &["ingress"],
                &["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
                &[&mission],
            ));
            rules.push(rule(&ids[3], &["egress"], &all, &[&mission]));
            let subject = format!("car{i}");
            subjects.push(json!({ "id": subject, "cert_common_names": [name] }));
            policies.push(json!({ "rules": ids, "subjects": [subject] }));
        }
        json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        })
    }
}

/// A path as a JSON string.
fn path(p: &Path) -> String {
    Value::from(p.display().to_string()).to_string()
}

/// A configuration file for a site's zenoh router (`zenohd -c FILE`)
/// between the station and the cars: router mode, multicast scouting off,
/// listening on `listen`, mutual TLS with `tls` (the router's
/// certificate) and the mission's access `rules`.
pub fn router_config(tls: &Tls, rules: &AccessRules, listen: &str) -> String {
    format!(
        "// zenohd configuration for a router between the station and the cars of\n\
         // mission {root}: run it as `zenohd -c THIS_FILE`. Listen where the\n\
         // cars reach it (tls/HOST:PORT); the paths are as `rule-station certs` wrote them.\n\
         {{\n  mode: \"router\",\n  scouting: {{ multicast: {{ enabled: false }} }},\n  \
         listen: {{ endpoints: [{listen}] }},\n  transport: {{ link: {{ tls: {{\n    \
         root_ca_certificate: {ca},\n    listen_certificate: {cert},\n    listen_private_key: {key},\n    \
         connect_certificate: {cert},\n    connect_private_key: {key},\n    \
         enable_mtls: true,\n    verify_name_on_connect: true,\n  }} }} }},\n  \
         access_control: {acl},\n}}\n",
        root = Value::from(rules.root.as_str()),
        listen = Value::from(listen),
        ca = path(&tls.ca),
        cert = path(&tls.cert),
        key = path(&tls.key),
        acl = rules.to_value(),
    )
}

/// Sets `security` in zenoh configuration `c`, after checking that every
/// endpoint is a TLS one (and, without security, that none is).
///
/// # Errors
/// A TCP endpoint with TLS on, a TLS endpoint with it off, a certificate
/// file that is missing, a configuration zenoh refuses.
pub fn apply(
    c: &mut zenoh::Config,
    security: Option<&Security>,
    endpoints: &[&String],
) -> Result<(), NetError> {
    let Some(s) = security else {
        if let Some(e) = endpoints.iter().find(|e| e.starts_with("tls/")) {
            return Err(NetError(format!(
                "endpoint {e} is TLS: give the team's certificates with --tls-ca, --tls-cert and --tls-key (`rule-station certs`)"
            )));
        }
        return Ok(());
    };
    if let Some(e) = endpoints.iter().find(|e| !e.starts_with("tls/")) {
        return Err(NetError(format!(
            "endpoint {e} is not TLS, but --tls-ca is given: use tls/HOST:PORT for every --connect and --listen"
        )));
    }
    for (flag, path) in
        [("--tls-ca", &s.tls.ca), ("--tls-cert", &s.tls.cert), ("--tls-key", &s.tls.key)]
    {
        if !path.is_file() {
            return Err(NetError(format!(
                "{flag} {}: no such file (make the team's certificates with `rule-station certs`)",
                path.display()
            )));
        }
    }
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value).map_err(|e| NetError(format!("zenoh configuration {key}: {e}")))
    };
    let tls = "transport/link/tls";
    set(c, &format!("{tls}/root_ca_certificate"), path(&s.tls.ca))?;
    for side in ["listen", "connect"] {
        set(c, &format!("{tls}/{side}_certificate"), path(&s.tls.cert))?;
        set(c, &format!("{tls}/{side}_private_key"), path(&s.tls.key))?;
    }
    set(c, &format!("{tls}/enable_mtls"), "true".into())?;
    set(c, &format!("{tls}/verify_name_on_connect"), "true".into())?;
    if let Some(rules) = &s.rules {
        set(c, "access_control", rules.to_value().to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules() -> AccessRules {
        AccessRules { root: "rule/m".into(), robots: vec!["C1".into(), "C2".into()] }
    }

    #[test]
    fn the_access_rules_are_a_configuration_zenoh_accepts() {
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &rules().to_value().to_string()).unwrap();
        let json = rules().to_value().to_string();
        assert!(json.contains(r#""cert_common_names":["C2"]"#), "{json}");
        assert!(json.contains(r#""key_exprs":["rule/m/car/C1/**","rule/m/sync/**"]"#), "{json}");
    }

    #[test]
    fn tls_and_tcp_endpoints_do_not_mix() {
        let tls = Tls { ca: "/nonexistent/ca.pem".into(), cert: "c".into(), key: "k".into() };
        let s = Security { tls, rules: None };
        let mut c = zenoh::Config::default();
        let tcp = "tcp/127.0.0.1:1".to_owned();
        let tls_e = "tls/127.0.0.1:1".to_owned();
        let e = apply(&mut c, Some(&s), &[&tcp]).unwrap_err().0;
        assert!(e.contains("tcp/127.0.0.1:1 is not TLS"), "{e}");
        let e = apply(&mut c, None, &[&tls_e]).unwrap_err().0;
        assert!(e.contains("--tls-ca"), "{e}");
        let e = apply(&mut c, Some(&s), &[&tls_e]).unwrap_err().0;
        assert!(e.contains("--tls-ca /nonexistent/ca.pem: no such file"), "{e}");
        assert!(apply(&mut c, None, &[&tcp]).is_ok());
    }
}
