//! Keys on disk.
//!
//! - The station's key pair (`rule-station keygen`): `station.key`, the
//!   secret that signs every hello, flash, control and light, and
//!   `station.pub`, its public half, which every car is started with
//!   (`rule-car --station-key`).
//! - The robots' identity keys (`rule-station enroll`): per robot a secret
//!   `robots/<NAME>.key` that goes to that robot's car alone (`rule-car
//!   --identity`) and signs everything it says, and `robots.pub`, every
//!   robot's public key by name, which the station holds (`--robots`).
//!
//! Each file starts with a `#` line that names its kind, which is checked
//! (a public key given where a secret is expected is refused by name), then
//! hexadecimal. A secret must be readable by its owner only (mode 0600, as
//! ssh asks of its keys), else it is refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use shared_proto::auth::{CarKey, CarPublic, KEY_LEN, StationKey, StationPublic};

use crate::diagnostic::{InputError, read_text};
use crate::mission::Mission;

/// The secret key's file name, in the current directory by default.
pub const SECRET_FILE: &str = "station.key";
/// The public key's file name.
pub const PUBLIC_FILE: &str = "station.pub";
/// The enrolled robots' public identity keys, in the current directory by
/// default.
pub const ROBOTS_FILE: &str = "robots.pub";
/// The folder of the robots' identity keys (`robots/<NAME>.key`).
pub const IDENTITY_DIR: &str = "robots";

/// The first words of each kind of key file.
const SECRET_HEADER: &str = "# rule-station secret key";
const PUBLIC_HEADER: &str = "# rule-station public key";
const IDENTITY_HEADER: &str = "# rule-station identity key";
const ROBOTS_HEADER: &str = "# rule-station enrolled robots";

/// The default identity key file of robot `name`.
pub fn identity_file(name: &str) -> PathBuf {
    Path::new(IDENTITY_DIR).join(format!("{name}.key"))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; KEY_LEN]> {
    if s.len() != 2 * KEY_LEN || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let mut k = [0u8; KEY_LEN];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(k)
}

/// What each kind of file is called, and which command makes it.
fn kind_of(header: &str) -> Option<(&'static str, &'static str)> {
    [
        (SECRET_HEADER, "the station's secret key (station.key)", "rule-station keygen"),
        (PUBLIC_HEADER, "the station's public key (station.pub)", "rule-station keygen"),
        (IDENTITY_HEADER, "a robot's identity key (robots/NAME.key)", "rule-station enroll"),
        (ROBOTS_HEADER, "the enrolled robots' keys (robots.pub)", "rule-station enroll"),
    ]
    .into_iter()
    .find(|(h, ..)| header.starts_with(h))
    .map(|(_, what, how)| (what, how))
}

/// The text of a key file whose first line starts with `header`: refused,
/// naming what it is instead, when it is another kind of key file.
fn read_kind(path: &Path, header: &str, flag: &str) -> Result<String, InputError> {
    let text = read_text(path)?;
    let first = text.lines().next().unwrap_or_default().trim();
    if first.starts_with(header) {
        return Ok(text);
    }
    let (want, how) = kind_of(header).unwrap_or(("a key file", "rule-station keygen"));
    let found = kind_of(first).map_or_else(
        || "not a key file of rule-station".to_owned(),
        |(what, _)| format!("this is {what}"),
    );
    Err(InputError::file(path, format!("{flag} expects {want}; {found}"))
        .with_help(format!("make the right file with `{how}`")))
}

/// Refuses a secret that others than its owner may read.
///
/// # Errors
/// A file readable by its group or by others (naming `flag`), or one that
/// cannot be read.
pub(crate) fn check_private(path: &Path, flag: &str) -> Result<(), InputError> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path)
            .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?
            .permissions()
            .mode();
        if mode & 0o077 != 0 {
            return Err(InputError::file(
                path,
                format!(
                    "{flag}: this secret key may be read by others (mode {:04o}); it is not used",
                    mode & 0o7777
                ),
            )
            .with_help(format!("make it private: chmod 600 {}", path.display())));
        }
    }
    #[cfg(not(unix))]
    let _ = (path, flag);
    Ok(())
}

/// The one key line of a single-key file.
fn one_key(path: &Path, text: &str, what: &str, how: &str) -> Result<[u8; KEY_LEN], InputError> {
    let line = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#'));
    line.and_then(unhex).ok_or_else(|| {
        InputError::file(path, format!("not a {what}: expected one line of 64 hexadecimal digits"))
            .with_help(format!("make one with `{how}`"))
    })
}

/// Reads the station's secret key (`flag` names where it was given).
///
/// # Errors
/// A missing, malformed or readable-by-others file, or another kind of key.
pub fn load_secret(path: &Path) -> Result<StationKey, InputError> {
    if !path.exists() {
        return Err(InputError::file(path, "no station key here (deployments are signed)")
            .with_help("make one with `rule-station keygen`, or give its path with --key"));
    }
    let text = read_kind(path, SECRET_HEADER, "--key")?;
    check_private(path, "--key")?;
    Ok(StationKey::from_secret(one_key(path, &text, "station secret key", "rule-station keygen")?))
}

/// Reads the station's public key.
///
/// # Errors
/// A missing or malformed file, another kind of key, or bytes that are not
/// a public key.
pub fn load_public(path: &Path) -> Result<StationPublic, InputError> {
    if !path.exists() {
        return Err(InputError::file(path, "no station public key here (cars act on signed messages only)")
            .with_help("copy the station's station.pub here (`rule-station keygen` makes it), or give its path with --station-key"));
    }
    let text = read_kind(path, PUBLIC_HEADER, "--station-key")?;
    let bytes = one_key(path, &text, "station public key", "rule-station keygen")?;
    StationPublic::from_bytes(&bytes)
        .ok_or_else(|| InputError::file(path, "not a station public key (not a curve point)"))
}

/// Reads a robot's identity key, checking that the file is robot `name`'s.
///
/// # Errors
/// A missing, malformed or readable-by-others file, another kind of key,
/// another robot's key.
pub fn load_identity(path: &Path, name: &str) -> Result<CarKey, InputError> {
    if !path.exists() {
        return Err(InputError::file(
            path,
            format!("no identity key of robot {name} here (every car signs what it says)"),
        )
        .with_help("make the team's with `rule-station enroll mission.toml` and copy robots/NAME.key to its car, or give its path with --identity"));
    }
    let text = read_kind(path, IDENTITY_HEADER, "--identity")?;
    check_private(path, "--identity")?;
    let first = text.lines().next().unwrap_or_default();
    let owner = first
        .strip_prefix(IDENTITY_HEADER)
        .and_then(|r| r.trim_start().strip_prefix("of robot "))
        .and_then(|r| r.split([' ', ':']).next())
        .unwrap_or_default();
    if owner != name {
        return Err(InputError::file(
            path,
            format!("--identity: this is the identity key of robot `{owner}`, not of `{name}`"),
        ));
    }
    Ok(CarKey::from_secret(one_key(path, &text, "robot identity key", "rule-station enroll")?))
}

/// The robots enrolled with the station: each robot's public identity key,
/// by name (`robots.pub`).
#[derive(Clone, Debug, Default)]
pub struct Enrolled {
    path: PathBuf,
    keys: BTreeMap<String, CarPublic>,
}

impl Enrolled {
    /// The robots of `keys`, as if read from `path`.
    pub fn new(path: &Path, keys: impl IntoIterator<Item = (String, CarPublic)>) -> Enrolled {
        Enrolled { path: path.to_owned(), keys: keys.into_iter().collect() }
    }

    /// Reads `robots.pub`: after its header, a line per robot, its name and
    /// its public key in hexadecimal, separated by spaces.
    ///
    /// # Errors
    /// A missing file, another kind of key, a bad line (line and column),
    /// a robot named twice.
    pub fn load(path: &Path) -> Result<Enrolled, InputError> {
        if !path.exists() {
            return Err(InputError::file(path, "no enrolled robots here (every car signs what it says; the station needs their public keys)")
                .with_help("make them with `rule-station enroll mission.toml`, or give the file with --robots"));
        }
        let text = read_kind(path, ROBOTS_HEADER, "--robots")?;
        let mut keys = BTreeMap::new();
        let mut offset = 0;
        for line in text.split_inclusive('\n') {
            let start = offset;
            offset += line.len();
            let body = line.trim_end();
            if body.trim().is_empty() || body.trim_start().starts_with('#') {
                continue;
            }
            let lead = body.len() - body.trim_start().len();
            let mut parts = body.split_whitespace();
            let (name, key) = (parts.next().unwrap_or_default(), parts.next());
            let at = |col: usize, len: usize, msg: String| {
                InputError::at(path, &text, start + col..start + col + len, msg, "here", None)
            };
            let key_col = body.find(key.unwrap_or("\u{0}")).unwrap_or(body.len());
            let key = match key.and_then(unhex).and_then(|k| CarPublic::from_bytes(&k)) {
                Some(k) if parts.next().is_none() => k,
                _ => {
                    return Err(at(
                        key_col,
                        body.len().saturating_sub(key_col).max(1),
                        format!(
                            "robot `{name}`: expected its public key, 64 hexadecimal digits of a curve point, and nothing after it"
                        ),
                    ));
                }
            };
            if keys.insert(name.to_owned(), key).is_some() {
                return Err(at(lead, name.len(), format!("robot `{name}` is enrolled twice")));
            }
        }
        Ok(Enrolled { path: path.to_owned(), keys })
    }

    /// The file the robots were read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The key of each robot of `mission`, in robot order.
    ///
    /// # Errors
    /// A robot that is not enrolled (naming it and the file).
    pub fn of(&self, mission: &Mission) -> Result<Vec<CarPublic>, InputError> {
        let missing: Vec<&str> = mission
            .robots
            .iter()
            .map(|r| r.name.as_str())
            .filter(|n| !self.keys.contains_key(*n))
            .collect();
        if !missing.is_empty() {
            return Err(InputError::file(
                &self.path,
                format!(
                    "robot(s) {} of mission {} are not enrolled",
                    missing.join(", "),
                    mission.name
                ),
            )
            .with_help(format!(
                "enroll them: rule-station enroll {} --robot NAME",
                mission.path.display()
            )));
        }
        Ok(mission.robots.iter().map(|r| self.keys[&r.name]).collect())
    }

    /// The file's text.
    fn text(&self, mission: &str) -> String {
        let mut t = format!(
            "{ROBOTS_HEADER} of mission {mission}: give this file to the station (--robots), not to the cars.\n"
        );
        for (name, key) in &self.keys {
            t.push_str(&format!("{name} {}\n", hex(&key.to_bytes())));
        }
        t
    }
}

/// The station's key and the robots it enrolled: what the station signs
/// with and whom it believes.
#[derive(Clone, Debug)]
pub struct Credentials {
    /// The station's signing key.
    pub station: StationKey,
    /// The enrolled robots.
    pub enrolled: Enrolled,
}

impl Credentials {
    /// Reads the station's secret key and the enrolled robots.
    ///
    /// # Errors
    /// As [`load_secret`] and [`Enrolled::load`].
    pub fn load(key: &Path, robots: &Path) -> Result<Credentials, InputError> {
        Ok(Credentials { station: load_secret(key)?, enrolled: Enrolled::load(robots)? })
    }

    /// Credentials of keys derived from `seed`, with the robots' secrets,
    /// for tests and model checks (a real team's keys come from
    /// [`generate`] and [`enroll`]).
    pub fn from_seed(mission: &Mission, seed: u8) -> (Credentials, Vec<CarKey>) {
        let cars: Vec<CarKey> = (0..mission.robots.len())
            .map(|i| {
                let mut s = [seed; KEY_LEN];
                s[..8].copy_from_slice(&(i as u64 + 1).to_le_bytes());
                CarKey::from_secret(s)
            })
            .collect();
        let enrolled = Enrolled::new(
            Path::new(ROBOTS_FILE),
            mission.robots.iter().zip(&cars).map(|(r, k)| (r.name.clone(), k.public())),
        );
        (Credentials { station: StationKey::from_secret([seed; KEY_LEN]), enrolled }, cars)
    }
}

fn random_secret(path: &Path) -> Result<[u8; KEY_LEN], InputError> {
    let mut secret = [0u8; KEY_LEN];
    getrandom::fill(&mut secret)
        .map_err(|e| InputError::file(path, format!("no randomness to make a key: {e}")))?;
    Ok(secret)
}

/// Makes a key pair in `dir`: the secret (mode 0600) and the public key.
/// Existing files are kept unless `force`.
///
/// # Errors
/// A key already there (without `force`), an unwritable directory, no
/// randomness.
pub fn generate(dir: &Path, force: bool) -> Result<(PathBuf, PathBuf, StationPublic), InputError> {
    let (secret_path, public_path) = (dir.join(SECRET_FILE), dir.join(PUBLIC_FILE));
    for p in [&secret_path, &public_path] {
        if p.exists() && !force {
            return Err(InputError::file(p, "a key is already here; it is kept")
                .with_help("use it, or replace the pair with `rule-station keygen --force` (every car then needs the new station.pub)"));
        }
    }
    let key = StationKey::from_secret(random_secret(&secret_path)?);
    std::fs::create_dir_all(dir)
        .map_err(|e| InputError::file(dir, format!("cannot create: {e}")))?;
    write_new(
        &secret_path,
        format!(
            "{SECRET_HEADER}: it signs every flash, control and light. Keep it private.\n{}\n",
            hex(&key.secret())
        ),
        true,
    )?;
    write_new(
        &public_path,
        format!(
            "{PUBLIC_HEADER}: give it to every car (rule-car --station-key).\n{}\n",
            hex(&key.public().to_bytes())
        ),
        false,
    )?;
    Ok((secret_path, public_path, key.public()))
}

/// What [`enroll`] wrote.
#[derive(Debug)]
pub struct Enrolment {
    /// The public keys' file.
    pub robots: PathBuf,
    /// Per robot made: its name, its secret's file and its key.
    pub made: Vec<(String, PathBuf, CarPublic)>,
}

/// Enrolls robots of `mission`: for each of `only` (every robot when
/// empty) a fresh identity key in `dir/robots/<NAME>.key` (mode 0600), and
/// its public key in `dir/robots.pub` (robots already there and not made
/// again are kept). An existing identity is kept unless `force`.
///
/// # Errors
/// A name that is no robot of the mission, an identity already there
/// (without `force`), an unreadable `robots.pub`, an unwritable place.
pub fn enroll(
    mission: &Mission,
    dir: &Path,
    only: &[String],
    force: bool,
) -> Result<Enrolment, InputError> {
    for n in only {
        if mission.robot(n).is_none() {
            let names: Vec<&str> = mission.robots.iter().map(|r| r.name.as_str()).collect();
            return Err(InputError::flag(
                "--robot",
                format!(
                    "no robot `{n}` in mission {} (robots: {})",
                    mission.name,
                    names.join(", ")
                ),
            ));
        }
    }
    let names: Vec<&str> = mission
        .robots
        .iter()
        .map(|r| r.name.as_str())
        .filter(|n| only.is_empty() || only.iter().any(|o| o == n))
        .collect();
    let robots_path = dir.join(ROBOTS_FILE);
    let mut enrolled = if robots_path.exists() {
        Enrolled::load(&robots_path)?
    } else {
        Enrolled::new(&robots_path, [])
    };
    let ids = dir.join(IDENTITY_DIR);
    for n in &names {
        let p = ids.join(format!("{n}.key"));
        if p.exists() && !force {
            return Err(InputError::file(&p, format!("robot {n} has an identity key already; it is kept"))
                .with_help("use it, or make a new one with `rule-station enroll --force --robot NAME` (the old one is then refused)"));
        }
    }
    std::fs::create_dir_all(&ids)
        .map_err(|e| InputError::file(&ids, format!("cannot create: {e}")))?;
    let mut made = Vec::new();
    for n in names {
        let p = ids.join(format!("{n}.key"));
        let key = CarKey::from_secret(random_secret(&p)?);
        write_new(
            &p,
            format!(
                "{IDENTITY_HEADER} of robot {n} (mission {}): it signs everything this car says. Keep it on this car alone.\n{}\n",
                mission.name,
                hex(&key.secret())
            ),
            true,
        )?;
        enrolled.keys.insert(n.to_owned(), key.public());
        made.push((n.to_owned(), p, key.public()));
    }
    write_new(&robots_path, enrolled.text(&mission.name), false)?;
    Ok(Enrolment { robots: robots_path, made })
}

/// Writes `text` to a new file `p` (replacing one there), readable by its
/// owner only when `private`.
///
/// # Errors
/// An unwritable place (naming the file).
pub(crate) fn write_new(p: &Path, text: String, private: bool) -> Result<(), InputError> {
    let err = |e: std::io::Error| InputError::file(p, format!("cannot write: {e}"));
    let _ = std::fs::remove_file(p);
    let mut opts = std::fs::OpenOptions::new();
    opts.write(true).create_new(true);
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::OpenOptionsExt;
        opts.mode(0o600);
    }
    #[cfg(not(unix))]
    let _ = private;
    use std::io::Write;
    opts.open(p).and_then(|mut f| f.write_all(text.as_bytes())).map_err(err)
}

/// The short form of a public key people compare: its first 8 bytes in hex.
pub fn fingerprint(key: &[u8; KEY_LEN]) -> String {
    hex(&key[..8])
}

#[cfg(test)]
mod test {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("rule-keys-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_generated_pair_loads_and_matches() {
        let dir = scratch("pair");
        let (s, p, public) = generate(&dir, false).unwrap();
        assert_eq!(load_secret(&s).unwrap().public(), public);
        assert_eq!(load_public(&p).unwrap(), public);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(&s).unwrap().permissions().mode() & 0o777, 0o600);
        }
        // Kept unless forced; forced, a new key.
        assert!(generate(&dir, false).is_err());
        let (_, _, again) = generate(&dir, true).unwrap();
        assert_ne!(again, public);
        std::fs::write(&p, format!("{PUBLIC_HEADER}\nzz\n")).unwrap();
        assert!(load_public(&p).unwrap_err().to_string().contains("64 hexadecimal digits"));
        assert!(
            load_secret(&dir.join("none")).unwrap_err().to_string().contains("no station key here")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_key_of_the_wrong_kind_or_open_to_others_is_refused_by_name() {
        let dir = scratch("kind");
        let (s, p, _) = generate(&dir, false).unwrap();
        let e = load_secret(&p).unwrap_err().to_string();
        assert!(
            e.contains("--key expects the station's secret key") && e.contains("station.pub"),
            "{e}"
        );
        let e = load_public(&s).unwrap_err().to_string();
        assert!(e.contains("--station-key expects") && e.contains("secret key"), "{e}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            for mode in [0o644, 0o666, 0o640] {
                std::fs::set_permissions(&s, std::fs::Permissions::from_mode(mode)).unwrap();
                let e = load_secret(&s).unwrap_err().to_string();
                assert!(
                    e.contains("may be read by others") && e.contains("--key"),
                    "{mode:o}: {e}"
                );
            }
        }
        std::fs::write(dir.join("x"), "hello\n").unwrap();
        let e = load_public(&dir.join("x")).unwrap_err().to_string();
        assert!(e.contains("not a key file of rule-station"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn enrolment_writes_each_robot_a_secret_and_the_station_their_keys() {
        let dir = scratch("enroll");
        let mission = Mission::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city/mission.toml"),
        )
        .unwrap();
        let e = enroll(&mission, &dir, &[], false).unwrap();
        assert_eq!(e.made.len(), 2);
        let enrolled = Enrolled::load(&e.robots).unwrap();
        let keys = enrolled.of(&mission).unwrap();
        for (i, (name, path, public)) in e.made.iter().enumerate() {
            assert_eq!(load_identity(path, name).unwrap().public(), *public);
            assert_eq!(keys[i], *public);
        }
        // Another robot's file, and the station's key, are refused by name.
        let e2 = load_identity(&e.made[0].1, "C2").unwrap_err().to_string();
        assert!(e2.contains("robot `C1`, not of `C2`"), "{e2}");
        assert!(
            load_identity(&e.robots, "C1")
                .unwrap_err()
                .to_string()
                .contains("this is the enrolled robots' keys")
        );
        // Kept unless forced; re-keying one robot keeps the other.
        assert!(enroll(&mission, &dir, &[], false).is_err());
        let again = enroll(&mission, &dir, &["C2".into()], true).unwrap();
        let keys2 = Enrolled::load(&again.robots).unwrap().of(&mission).unwrap();
        assert_eq!(keys2[0], keys[0]);
        assert_ne!(keys2[1], keys[1]);
        let e3 = enroll(&mission, &dir, &["C9".into()], true).unwrap_err().to_string();
        assert!(e3.contains("--robot") && e3.contains("no robot `C9`"), "{e3}");
        // A bad line is located; a missing robot named.
        let text = std::fs::read_to_string(&again.robots).unwrap();
        std::fs::write(&again.robots, text.replace("C2 ", "C2 zz")).unwrap();
        let e4 = Enrolled::load(&again.robots).unwrap_err().to_string();
        assert!(e4.contains("robots.pub:3:4") && e4.contains("robot `C2`"), "{e4}");
        let one = text.lines().take(2).collect::<Vec<_>>().join("\n");
        std::fs::write(&again.robots, one).unwrap();
        let e5 = Enrolled::load(&again.robots).unwrap().of(&mission).unwrap_err().to_string();
        assert!(e5.contains("C2 of mission rule-city are not enrolled"), "{e5}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
