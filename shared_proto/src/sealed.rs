//! A message sealed with its CRC: its postcard bytes followed by the
//! CRC-32 ([`CRC`], little-endian) of those bytes. Wait-and-leave frames
//! ([`crate::sync`]) and deployment messages ([`crate::deploy`]) travel so;
//! a board's link frames are COBS frames with the CRC inside
//! ([`crate::link`]), a strategy table ends with the CRC of its header and
//! steps ([`crate::table`]).

use serde::{Deserialize, Serialize};

use crate::table::{CRC, CRC_LEN};

/// Why sealed bytes do not open.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Unsealed {
    /// No room for a message and its CRC.
    Truncated,
    /// The CRC does not match.
    BadCrc,
    /// The bytes are not exactly one message.
    Malformed,
}

/// `msg` sealed into `buf`: the bytes written, or `Truncated` when `buf`
/// is too short.
pub(crate) fn seal<'b, T: Serialize>(msg: &T, buf: &'b mut [u8]) -> Result<&'b [u8], Unsealed> {
    let room = buf.len().checked_sub(CRC_LEN).ok_or(Unsealed::Truncated)?;
    let n = postcard::to_slice(msg, &mut buf[..room]).map_err(|_| Unsealed::Truncated)?.len();
    let crc = CRC.checksum(&buf[..n]);
    buf[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    Ok(&buf[..n + CRC_LEN])
}

/// `msg` sealed into a new vector.
#[cfg(feature = "alloc")]
pub(crate) fn seal_vec<T: Serialize>(msg: &T) -> alloc::vec::Vec<u8> {
    // postcard into a Vec cannot fail for the product's messages.
    let mut v = postcard::to_allocvec(msg).unwrap_or_default();
    let crc = CRC.checksum(&v);
    v.extend_from_slice(&crc.to_le_bytes());
    v
}

/// The one message sealed in `bytes`, borrowing from them.
///
/// # Panics
/// Never, on any input.
pub(crate) fn unseal<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, Unsealed> {
    if bytes.len() <= CRC_LEN {
        return Err(Unsealed::Truncated);
    }
    let (body, crc) = bytes.split_at(bytes.len() - CRC_LEN);
    if CRC.checksum(body).to_le_bytes() != [crc[0], crc[1], crc[2], crc[3]] {
        return Err(Unsealed::BadCrc);
    }
    match postcard::take_from_bytes::<T>(body) {
        Ok((m, [])) => Ok(m),
        _ => Err(Unsealed::Malformed),
    }
}
