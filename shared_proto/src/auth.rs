//! Authentication of deployment messages (`docs/deployment.md`, "Threat
//! model"): what lets a car act only on its station's word, and lets the
//! station and the cars believe a car's words only from that car.
//!
//! - The **station key** (Ed25519) signs everything the station says:
//!   hellos, flashes, controls and lights. Cars are started with its
//!   public half and drop every unsigned or badly signed message.
//! - Each robot has an **identity key** of its own (Ed25519, [`CarKey`]),
//!   made by `rule-station enroll` and kept on that car alone; the station
//!   holds every robot's public half ([`CarPublic`]) and hands each car its
//!   team's in the signed flash. Everything a car says is signed with it:
//!   its hello answer (which names the car process's boot key), its flash
//!   answers, status and events, and its wait-and-leave frames. So a frame
//!   is attributable to one car: no other car, and no outsider, can speak
//!   for it, whatever keys of the run they hold.
//!
//! A car's signature covers a [`Context`] as well as the message: the kind
//! of frame, and the run (a wait-and-leave frame) or the flash it answers,
//! so that a frame of one kind or run is never taken for another.
//!
//! A frame is the message's bytes (with their CRC) followed by its
//! signature ([`SIG_LEN`] bytes). Everything here is `no_std` and
//! allocation-free except the helpers that build a frame.

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use sha2::{Digest, Sha256};

/// Bytes of a signature.
pub const SIG_LEN: usize = 64;
/// Bytes of every key.
pub const KEY_LEN: usize = 32;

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
        memo::signed(&self.0, &[b"station", msg], || self.0.sign(msg).to_bytes())
    }
}

fn short(f: &mut core::fmt::Formatter<'_>, what: &str, b: &[u8; KEY_LEN]) -> core::fmt::Result {
    write!(f, "{what}({:02x}{:02x}{:02x}{:02x}..)", b[0], b[1], b[2], b[3])
}

/// The station's public key.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct StationPublic(VerifyingKey);

impl core::fmt::Debug for StationPublic {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        short(f, "StationPublic", &self.0.to_bytes())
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
        memo::verified(&self.0, &[b"station", msg, sig], || {
            self.0.verify_strict(msg, &Signature::from_bytes(sig)).is_ok()
        })
    }
}

/// What a car's signature is about, besides the message's bytes: a
/// signature made for one context never verifies in another.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Context<'a> {
    /// The answer to the station's hello (it names the car process's boot
    /// key).
    Hello,
    /// An answer to one flash: the station's signature of that flash, so
    /// an acceptance names the flash (run, boot key, table, resume point)
    /// it accepts.
    Flash(&'a [u8; SIG_LEN]),
    /// A status or an event (they name the run, the process and the
    /// event's number themselves).
    Report,
    /// A wait-and-leave frame of a run (the frame names the plan, the
    /// meeting and the sender, not the run).
    Sync {
        /// The run.
        run: u64,
    },
}

impl Context<'_> {
    /// The digest a car signs: SHA-256 of a label, the context and the
    /// message.
    fn digest(&self, msg: &[u8]) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(b"rule-car signature v1");
        match self {
            Context::Hello => h.update([0]),
            Context::Flash(sig) => {
                h.update([1]);
                h.update(sig);
            }
            Context::Report => h.update([2]),
            Context::Sync { run } => {
                h.update([3]);
                h.update(run.to_le_bytes());
            }
        }
        h.update(msg);
        h.finalize().into()
    }
}

/// A robot's identity key: the secret that only that robot's car holds
/// (`rule-station enroll` makes one per robot).
#[derive(Clone)]
pub struct CarKey(SigningKey);

impl core::fmt::Debug for CarKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "CarKey({:?})", self.public())
    }
}

impl CarKey {
    /// The key of 32 secret bytes.
    pub fn from_secret(secret: [u8; KEY_LEN]) -> CarKey {
        CarKey(SigningKey::from_bytes(&secret))
    }

    /// The secret bytes, to store.
    pub fn secret(&self) -> [u8; KEY_LEN] {
        self.0.to_bytes()
    }

    /// The public half, which the station enrolls.
    pub fn public(&self) -> CarPublic {
        CarPublic(self.0.verifying_key())
    }

    /// Signs `msg` in `context`.
    pub fn sign(&self, context: Context<'_>, msg: &[u8]) -> [u8; SIG_LEN] {
        let digest = context.digest(msg);
        memo::signed(&self.0, &[b"car", &digest], || self.0.sign(&digest).to_bytes())
    }
}

/// A robot's public identity key.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct CarPublic(VerifyingKey);

impl core::fmt::Debug for CarPublic {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        short(f, "CarPublic", &self.0.to_bytes())
    }
}

impl core::hash::Hash for CarPublic {
    fn hash<H: core::hash::Hasher>(&self, h: &mut H) {
        self.0.to_bytes().hash(h);
    }
}

impl CarPublic {
    /// The key of its 32 bytes; `None` for bytes that are not a point of
    /// the curve, or a point of small order (a key anyone could sign for).
    pub fn from_bytes(bytes: &[u8; KEY_LEN]) -> Option<CarPublic> {
        VerifyingKey::from_bytes(bytes).ok().filter(|k| !k.is_weak()).map(CarPublic)
    }

    /// Its bytes.
    pub fn to_bytes(&self) -> [u8; KEY_LEN] {
        self.0.to_bytes()
    }

    /// `true` when `sig` is this car's signature of `msg` in `context`.
    pub fn verify(&self, context: Context<'_>, msg: &[u8], sig: &[u8; SIG_LEN]) -> bool {
        let digest = context.digest(msg);
        memo::verified(&self.0, &[b"car", &digest, sig], || {
            self.0.verify_strict(&digest, &Signature::from_bytes(sig)).is_ok()
        })
    }
}

/// A memo of signatures made and checked (with `std`): Ed25519 is
/// deterministic, so the same key, message and signature always give the
/// same answer, and the answer is remembered under the SHA-256 of all
/// three. Copies of one frame (duplicates on the network, the station's
/// relay, the model checks' millions of states) then cost one check. It
/// holds at most [`memo::MAX`] answers of each kind, and starts afresh when
/// full. Without `std` (the firmware) every call computes.
mod memo {
    #[cfg(feature = "std")]
    use super::Sha256;
    use super::{SIG_LEN, SigningKey, VerifyingKey};

    /// The most answers remembered of each kind.
    #[cfg(feature = "std")]
    pub(super) const MAX: usize = 1 << 16;

    #[cfg(feature = "std")]
    fn id(key: &[u8; 32], parts: &[&[u8]]) -> [u8; 32] {
        use sha2::Digest;
        let mut h = Sha256::new();
        h.update(key);
        for p in parts {
            h.update((p.len() as u64).to_le_bytes());
            h.update(p);
        }
        h.finalize().into()
    }

    #[cfg(feature = "std")]
    fn remembered<T: Copy>(
        memo: &std::sync::Mutex<Option<std::collections::HashMap<[u8; 32], T>>>,
        id: [u8; 32],
        f: impl FnOnce() -> T,
    ) -> T {
        let known = memo.lock().ok().and_then(|m| m.as_ref().and_then(|m| m.get(&id).copied()));
        if let Some(v) = known {
            return v;
        }
        let v = f();
        if let Ok(mut m) = memo.lock() {
            let m = m.get_or_insert_with(Default::default);
            if m.len() >= MAX {
                m.clear();
            }
            m.insert(id, v);
        }
        v
    }

    /// Whether `key` verifies `parts` (its message and signature), by `f`.
    pub(super) fn verified(key: &VerifyingKey, parts: &[&[u8]], f: impl FnOnce() -> bool) -> bool {
        #[cfg(feature = "std")]
        {
            static MEMO: std::sync::Mutex<Option<std::collections::HashMap<[u8; 32], bool>>> =
                std::sync::Mutex::new(None);
            remembered(&MEMO, id(key.as_bytes(), parts), f)
        }
        #[cfg(not(feature = "std"))]
        {
            let _ = (key, parts);
            f()
        }
    }

    /// `key`'s signature of `parts`, by `f`.
    pub(super) fn signed(
        key: &SigningKey,
        parts: &[&[u8]],
        f: impl FnOnce() -> [u8; SIG_LEN],
    ) -> [u8; SIG_LEN] {
        #[cfg(feature = "std")]
        {
            type Memo = std::sync::Mutex<Option<std::collections::HashMap<[u8; 32], [u8; 64]>>>;
            static MEMO: Memo = std::sync::Mutex::new(None);
            remembered(&MEMO, id(key.verifying_key().as_bytes(), parts), f)
        }
        #[cfg(not(feature = "std"))]
        {
            let _ = (key, parts);
            f()
        }
    }
}

/// A boot key's short name, carried in status and events: its first eight
/// bytes. (A boot key is 32 random bytes that each car process draws anew
/// at its start: it tells one process of a car from the next.)
pub fn boot_id(boot: &[u8; KEY_LEN]) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&boot[..8]);
    u64::from_le_bytes(b)
}

/// Why a frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AuthError {
    /// Too short to hold its signature.
    Truncated,
    /// The signature does not match.
    Forged,
}

impl core::fmt::Display for AuthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            AuthError::Truncated => "too short to be authenticated",
            AuthError::Forged => "its signature does not match",
        })
    }
}

impl core::error::Error for AuthError {}

/// A frame cut into its message and its signature.
///
/// # Errors
/// Too short to hold a signature.
pub fn split(frame: &[u8]) -> Result<(&[u8], &[u8; SIG_LEN]), AuthError> {
    let cut = frame.len().checked_sub(SIG_LEN).ok_or(AuthError::Truncated)?;
    let (msg, sig) = frame.split_at(cut);
    Ok((msg, sig.try_into().map_err(|_| AuthError::Truncated)?))
}

/// The message of a frame signed by the station.
///
/// # Errors
/// Too short, or not signed by `station`.
pub fn open_signed<'a>(frame: &'a [u8], station: &StationPublic) -> Result<&'a [u8], AuthError> {
    let (msg, sig) = split(frame)?;
    if station.verify(msg, sig) { Ok(msg) } else { Err(AuthError::Forged) }
}

/// The message of a frame signed by the car of `key` in `context`.
///
/// # Errors
/// Too short, or not signed by that car in that context.
pub fn open_car_signed<'a>(
    frame: &'a [u8],
    key: &CarPublic,
    context: Context<'_>,
) -> Result<&'a [u8], AuthError> {
    let (msg, sig) = split(frame)?;
    if key.verify(context, msg, sig) { Ok(msg) } else { Err(AuthError::Forged) }
}

/// `msg` followed by the station's signature.
#[cfg(feature = "alloc")]
pub fn signed(msg: &[u8], station: &StationKey) -> alloc::vec::Vec<u8> {
    let mut v = msg.to_vec();
    v.extend_from_slice(&station.sign(msg));
    v
}

/// `msg` followed by the car's signature in `context`.
#[cfg(feature = "alloc")]
pub fn car_signed(msg: &[u8], key: &CarKey, context: Context<'_>) -> alloc::vec::Vec<u8> {
    let mut v = msg.to_vec();
    v.extend_from_slice(&key.sign(context, msg));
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
    fn a_car_signature_holds_for_its_car_and_context_alone() {
        let (c1, c2) = (CarKey::from_secret([1; 32]), CarKey::from_secret([2; 32]));
        let msg = b"sync H1 #0 from C1";
        let frame = car_signed(msg, &c1, Context::Sync { run: 5 });
        assert_eq!(open_car_signed(&frame, &c1.public(), Context::Sync { run: 5 }), Ok(&msg[..]));
        // Another car, another run, another kind of frame: refused.
        assert_eq!(
            open_car_signed(&frame, &c2.public(), Context::Sync { run: 5 }),
            Err(AuthError::Forged)
        );
        for other in [Context::Sync { run: 6 }, Context::Report, Context::Hello] {
            assert_eq!(open_car_signed(&frame, &c1.public(), other), Err(AuthError::Forged));
        }
        let (f1, f2) = ([1u8; SIG_LEN], [2u8; SIG_LEN]);
        let answer = car_signed(msg, &c1, Context::Flash(&f1));
        assert!(open_car_signed(&answer, &c1.public(), Context::Flash(&f1)).is_ok());
        assert_eq!(
            open_car_signed(&answer, &c1.public(), Context::Flash(&f2)),
            Err(AuthError::Forged),
            "an answer to one flash is no answer to another"
        );
        for i in 0..frame.len() {
            let mut f = frame.clone();
            f[i] ^= 1;
            assert!(open_car_signed(&f, &c1.public(), Context::Sync { run: 5 }).is_err());
        }
        // A station signature of the same bytes is no car signature.
        let s = StationKey::from_secret([1; 32]);
        assert!(open_car_signed(&signed(msg, &s), &c1.public(), Context::Report).is_err());
        assert_eq!(CarPublic::from_bytes(&c1.public().to_bytes()), Some(c1.public()));
        // The identity point (small order) is no key.
        let mut weak = [0u8; 32];
        weak[0] = 1;
        assert_eq!(CarPublic::from_bytes(&weak), None);
        assert_eq!(
            open_car_signed(&frame[..3], &c1.public(), Context::Report),
            Err(AuthError::Truncated)
        );
    }

    #[test]
    fn a_boot_id_is_the_boot_key_s_first_bytes() {
        let boot = [0x42; 32];
        assert_eq!(boot_id(&boot), u64::from_le_bytes(boot[..8].try_into().unwrap()));
    }
}
