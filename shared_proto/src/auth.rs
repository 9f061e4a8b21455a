//! Authentication of deployment messages (`docs/deployment.md`, "Threat
//! model"): what lets a car act only on its station's word, and lets the
//! station and the cars believe only the team's reports.
//!
//! - The **station key** (Ed25519) signs everything the station says:
//!   flashes, controls and lights. Cars are started with its public half
//!   and drop every unsigned or badly signed message.
//! - The **team key** (32 bytes, one per run) tags, with HMAC-SHA256
//!   truncated to 16 bytes, every wait-and-leave frame of the team. It is
//!   derived by the station from its secret and the run, and reaches each
//!   car sealed inside its signed flash: X25519 between a fresh key of the
//!   station and the car's boot key (made anew by each car process, so an
//!   old flash never fits a new process), hashed with the run and robot.
//! - A **car key**, derived from the team key, the robot and the car's boot
//!   key, tags the car's status, events and flash acceptance: the station
//!   tells one car's reports from another's and from an earlier process's.
//!
//! A frame is the message's bytes (with their CRC) followed by its
//! signature ([`SIG_LEN`] bytes) or tag ([`TAG_LEN`] bytes). Everything here
//! is `no_std`, allocation-free and constant-time where it compares secrets.

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use hmac::{Hmac, Mac};
use sha2::Sha256;

/// Bytes of a station signature.
pub const SIG_LEN: usize = 64;
/// Bytes of a team or car tag.
pub const TAG_LEN: usize = 16;
/// Bytes of every key.
pub const KEY_LEN: usize = 32;

type HmacSha256 = Hmac<Sha256>;

fn hmac(key: &[u8], parts: &[&[u8]]) -> [u8; 32] {
    // HMAC takes keys of any length.
    let mut m = <HmacSha256 as Mac>::new_from_slice(key).unwrap_or_else(|_| unreachable!());
    for p in parts {
        m.update(p);
    }
    m.finalize().into_bytes().into()
}

/// The station's signing key.
#[derive(Clone)]
pub struct StationKey(SigningKey);

impl core::fmt::Debug for StationKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "StationKey({:?})", self.public())
    }
}

impl StationKey {
    /// The key of 32 secret bytes (from a CSPRNG, see `rule-station keygen`).
    pub fn from_secret(secret: [u8; KEY_LEN]) -> StationKey {
        StationKey(SigningKey::from_bytes(&secret))
    }

    /// The secret bytes, to store.
    pub fn secret(&self) -> [u8; KEY_LEN] {
        self.0.to_bytes()
    }

    /// The public half, which the cars are given.
    pub fn public(&self) -> StationPublic {
        StationPublic(self.0.verifying_key())
    }

    /// Signs `msg`.
    pub fn sign(&self, msg: &[u8]) -> [u8; SIG_LEN] {
        self.0.sign(msg).to_bytes()
    }

    /// The team key of a run of a plan: derived from the secret, so that
    /// every station process holding the key (`flash`, then `monitor`)
    /// finds the same one, and nobody else can.
    pub fn team_key(&self, run: u64, plan: u64) -> TeamKey {
        TeamKey(hmac(
            &self.0.to_bytes(),
            &[b"rule-station team key", &run.to_le_bytes(), &plan.to_le_bytes()],
        ))
    }
}

/// The station's public key.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct StationPublic(VerifyingKey);

impl core::fmt::Debug for StationPublic {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let b = self.0.to_bytes();
        write!(f, "StationPublic({:02x}{:02x}{:02x}{:02x}..)", b[0], b[1], b[2], b[3])
    }
}

impl StationPublic {
    /// The key of its 32 bytes; `None` for bytes that are not a point of
    /// the curve.
    pub fn from_bytes(bytes: &[u8; KEY_LEN]) -> Option<StationPublic> {
        VerifyingKey::from_bytes(bytes).ok().map(StationPublic)
    }

    /// Its bytes.
    pub fn to_bytes(&self) -> [u8; KEY_LEN] {
        self.0.to_bytes()
    }

    /// `true` when `sig` is the station's signature of `msg` (strict
    /// verification: no malleable or small-order signatures).
    pub fn verify(&self, msg: &[u8], sig: &[u8; SIG_LEN]) -> bool {
        self.0.verify_strict(msg, &Signature::from_bytes(sig)).is_ok()
    }
}

/// A symmetric key of the team or of one car.
#[derive(Clone, PartialEq, Eq)]
pub struct TeamKey([u8; KEY_LEN]);

impl core::fmt::Debug for TeamKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("TeamKey(..)")
    }
}

impl TeamKey {
    /// The key of its bytes.
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> TeamKey {
        TeamKey(bytes)
    }

    /// The tag of `msg`.
    pub fn tag(&self, msg: &[u8]) -> [u8; TAG_LEN] {
        let full = hmac(&self.0, &[msg]);
        let mut t = [0u8; TAG_LEN];
        t.copy_from_slice(&full[..TAG_LEN]);
        t
    }

    /// `true` when `tag` is the tag of `msg` (in constant time).
    pub fn check(&self, msg: &[u8], tag: &[u8]) -> bool {
        let mut m = <HmacSha256 as Mac>::new_from_slice(&self.0).unwrap_or_else(|_| unreachable!());
        m.update(msg);
        tag.len() == TAG_LEN && m.verify_truncated_left(tag).is_ok()
    }

    /// The key of one car process of the team: robot `robot` whose boot key
    /// starts with `boot`.
    pub fn car_key(&self, robot: u8, boot: u64) -> TeamKey {
        TeamKey(hmac(&self.0, &[b"rule-station car key", &[robot], &boot.to_le_bytes()]))
    }
}

/// The X25519 public key of a secret (a car's boot key, the station's key
/// of one flash).
pub fn public_of(secret: &[u8; KEY_LEN]) -> [u8; KEY_LEN] {
    x25519_dalek::x25519(*secret, x25519_dalek::X25519_BASEPOINT_BYTES)
}

/// A boot key's short name, carried in status and events: its first eight
/// bytes.
pub fn boot_id(boot_public: &[u8; KEY_LEN]) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&boot_public[..8]);
    u64::from_le_bytes(b)
}

fn wrap(shared: [u8; KEY_LEN], run: u64, robot: u8) -> Option<[u8; KEY_LEN]> {
    // A small-order public key makes the shared secret all zeros: refuse.
    if shared.iter().all(|&b| b == 0) {
        return None;
    }
    Some(hmac(&shared, &[b"rule-station sealed team key", &run.to_le_bytes(), &[robot]]))
}

/// The station's side: the team key sealed for one car, with the station's
/// key of this flash (`ephemeral`, fresh random bytes) and the car's boot
/// public key. `None` for a boot key of small order.
pub fn seal(
    ephemeral: &[u8; KEY_LEN],
    car_boot: &[u8; KEY_LEN],
    run: u64,
    robot: u8,
    team: &TeamKey,
) -> Option<[u8; KEY_LEN]> {
    let w = wrap(x25519_dalek::x25519(*ephemeral, *car_boot), run, robot)?;
    Some(core::array::from_fn(|i| team.0[i] ^ w[i]))
}

/// The car's side of [`seal`]: the team key from the sealed bytes, the car's
/// boot secret and the station's public key of the flash.
pub fn open(
    boot_secret: &[u8; KEY_LEN],
    station_ephemeral: &[u8; KEY_LEN],
    run: u64,
    robot: u8,
    sealed: &[u8; KEY_LEN],
) -> Option<TeamKey> {
    let w = wrap(x25519_dalek::x25519(*boot_secret, *station_ephemeral), run, robot)?;
    Some(TeamKey(core::array::from_fn(|i| sealed[i] ^ w[i])))
}

/// Why a frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AuthError {
    /// Too short to hold its signature or tag.
    Truncated,
    /// The signature or tag does not match.
    Forged,
}

impl core::fmt::Display for AuthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            AuthError::Truncated => "too short to be authenticated",
            AuthError::Forged => "its signature or tag does not match",
        })
    }
}

impl core::error::Error for AuthError {}

/// The message of a frame signed by the station.
///
/// # Errors
/// Too short, or not signed by `station`.
pub fn open_signed<'a>(frame: &'a [u8], station: &StationPublic) -> Result<&'a [u8], AuthError> {
    let cut = frame.len().checked_sub(SIG_LEN).ok_or(AuthError::Truncated)?;
    let (msg, sig) = frame.split_at(cut);
    let sig: &[u8; SIG_LEN] = sig.try_into().map_err(|_| AuthError::Truncated)?;
    if station.verify(msg, sig) { Ok(msg) } else { Err(AuthError::Forged) }
}

/// The message of a frame tagged with `key`.
///
/// # Errors
/// Too short, or not tagged with `key`.
pub fn open_tagged<'a>(frame: &'a [u8], key: &TeamKey) -> Result<&'a [u8], AuthError> {
    let cut = frame.len().checked_sub(TAG_LEN).ok_or(AuthError::Truncated)?;
    let (msg, tag) = frame.split_at(cut);
    if key.check(msg, tag) { Ok(msg) } else { Err(AuthError::Forged) }
}

/// `msg` followed by the station's signature.
#[cfg(feature = "alloc")]
pub fn signed(msg: &[u8], station: &StationKey) -> alloc::vec::Vec<u8> {
    let mut v = msg.to_vec();
    v.extend_from_slice(&station.sign(msg));
    v
}

/// `msg` followed by its tag under `key`.
#[cfg(feature = "alloc")]
pub fn tagged(msg: &[u8], key: &TeamKey) -> alloc::vec::Vec<u8> {
    let mut v = msg.to_vec();
    v.extend_from_slice(&key.tag(msg));
    v
}

#[cfg(all(test, feature = "alloc"))]
mod test {
    use super::*;

    #[test]
    fn signatures_verify_and_refuse_any_change() {
        let k = StationKey::from_secret([7; 32]);
        let msg = b"start plan 42";
        let frame = signed(msg, &k);
        assert_eq!(open_signed(&frame, &k.public()), Ok(&msg[..]));
        for i in 0..frame.len() {
            let mut f = frame.clone();
            f[i] ^= 1;
            assert_eq!(open_signed(&f, &k.public()), Err(AuthError::Forged), "byte {i}");
        }
        let other = StationKey::from_secret([8; 32]);
        assert_eq!(open_signed(&frame, &other.public()), Err(AuthError::Forged));
        assert_eq!(open_signed(&frame[..10], &k.public()), Err(AuthError::Truncated));
        let p = StationPublic::from_bytes(&k.public().to_bytes()).unwrap();
        assert_eq!(p, k.public());
    }

    #[test]
    fn tags_check_and_keys_separate() {
        let k = StationKey::from_secret([1; 32]);
        let team = k.team_key(5, 9);
        assert_eq!(team, k.team_key(5, 9));
        assert_ne!(team, k.team_key(6, 9), "another run, another key");
        assert_ne!(team, k.team_key(5, 10), "another plan, another key");
        let frame = tagged(b"sync", &team);
        assert_eq!(open_tagged(&frame, &team), Ok(&b"sync"[..]));
        let c1 = team.car_key(0, 11);
        assert_ne!(c1, team.car_key(1, 11));
        assert_ne!(c1, team.car_key(0, 12));
        assert_eq!(open_tagged(&frame, &c1), Err(AuthError::Forged));
        let mut f = frame.clone();
        *f.last_mut().unwrap() ^= 0x80;
        assert_eq!(open_tagged(&f, &team), Err(AuthError::Forged));
        assert_eq!(open_tagged(&frame[..3], &team), Err(AuthError::Truncated));
    }

    #[test]
    fn a_sealed_team_key_opens_only_for_its_car_run_and_robot() {
        let team = StationKey::from_secret([3; 32]).team_key(1, 2);
        let (car_secret, eph) = ([0x42; 32], [0x24; 32]);
        let car = public_of(&car_secret);
        let sealed = seal(&eph, &car, 77, 1, &team).unwrap();
        assert_ne!(sealed, team.0, "not in the clear");
        let eph_pub = public_of(&eph);
        assert_eq!(open(&car_secret, &eph_pub, 77, 1, &sealed), Some(team.clone()));
        assert_ne!(open(&[0x43; 32], &eph_pub, 77, 1, &sealed), Some(team.clone()));
        assert_ne!(open(&car_secret, &eph_pub, 78, 1, &sealed), Some(team.clone()));
        assert_ne!(open(&car_secret, &eph_pub, 77, 0, &sealed), Some(team.clone()));
        // A small-order point (here the identity's encoding) is refused.
        let mut zero = [0u8; 32];
        zero[0] = 1;
        assert_eq!(seal(&eph, &zero, 77, 1, &team), None);
        assert_eq!(boot_id(&car), u64::from_le_bytes(car[..8].try_into().unwrap()));
    }
}
