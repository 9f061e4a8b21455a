//! The station's key pair on disk (`rule-station keygen`): `station.key`,
//! the secret that signs every flash, control and light, and
//! `station.pub`, its public half, which every car is started with
//! (`rule-car --station-key`). Each file is one line of hexadecimal after
//! `#` comments; the secret is written readable by its owner only.

use std::path::{Path, PathBuf};

use shared_proto::auth::{KEY_LEN, StationKey, StationPublic};

use crate::diagnostic::{InputError, read_text};

/// The secret key's file name, in the current directory by default.
pub const SECRET_FILE: &str = "station.key";
/// The public key's file name.
pub const PUBLIC_FILE: &str = "station.pub";

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn parse(path: &Path, what: &str) -> Result<[u8; KEY_LEN], InputError> {
    let text = read_text(path)?;
    let line = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#'));
    let bad = || {
        InputError::file(path, format!("not a {what}: expected one line of 64 hexadecimal digits"))
            .with_help("make a key pair with `rule-station keygen`")
    };
    let line = line.ok_or_else(bad)?;
    if line.len() != 2 * KEY_LEN || !line.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad());
    }
    let mut k = [0u8; KEY_LEN];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&line[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    Ok(k)
}

/// Reads the station's secret key.
///
/// # Errors
/// A missing or malformed file (with the command that makes one).
pub fn load_secret(path: &Path) -> Result<StationKey, InputError> {
    if !path.exists() {
        return Err(InputError::file(path, "no station key here (deployments are signed)")
            .with_help("make one with `rule-station keygen`, or give its path with --key"));
    }
    Ok(StationKey::from_secret(parse(path, "station secret key")?))
}

/// Reads the station's public key.
///
/// # Errors
/// A missing or malformed file, or bytes that are not a public key.
pub fn load_public(path: &Path) -> Result<StationPublic, InputError> {
    if !path.exists() {
        return Err(InputError::file(path, "no station public key here (cars act on signed messages only)")
            .with_help("copy the station's station.pub here (`rule-station keygen` makes it), or give its path with --station-key"));
    }
    let bytes = parse(path, "station public key")?;
    StationPublic::from_bytes(&bytes)
        .ok_or_else(|| InputError::file(path, "not a station public key (not a curve point)"))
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
    let mut secret = [0u8; KEY_LEN];
    getrandom::fill(&mut secret)
        .map_err(|e| InputError::file(&secret_path, format!("no randomness to make a key: {e}")))?;
    let key = StationKey::from_secret(secret);
    std::fs::create_dir_all(dir)
        .map_err(|e| InputError::file(dir, format!("cannot create: {e}")))?;
    write_new(
        &secret_path,
        format!(
            "# rule-station secret key: it signs every flash, control and light. Keep it private.\n{}\n",
            hex(&key.secret())
        ),
        true,
    )?;
    write_new(
        &public_path,
        format!(
            "# rule-station public key: give it to every car (rule-car --station-key).\n{}\n",
            hex(&key.public().to_bytes())
        ),
        false,
    )?;
    Ok((secret_path, public_path, key.public()))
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
pub fn fingerprint(key: &StationPublic) -> String {
    hex(&key.to_bytes()[..8])
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn a_generated_pair_loads_and_matches() {
        let dir = std::env::temp_dir().join(format!("rule-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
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
        std::fs::write(&p, "# nothing\nzz\n").unwrap();
        assert!(load_public(&p).unwrap_err().to_string().contains("64 hexadecimal digits"));
        assert!(
            load_secret(&dir.join("none")).unwrap_err().to_string().contains("no station key here")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
