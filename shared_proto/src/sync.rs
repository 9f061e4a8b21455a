//! Wait-and-leave messages: what robots broadcast while they meet to serve a
//! shared request (paper, Sec. 3; the protocol is in `docs/wait-and-leave.md`).
//!
//! On the radio a message is its postcard encoding followed by the CRC-32
//! (ISO-HDLC) of those bytes, little-endian; [`SyncMessage::decode`] refuses
//! anything else. Messages are small (at most [`SyncMessage::MAX_LEN`] bytes)
//! and encoded into caller-provided buffers, without allocation.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::table::PeerSet;

/// One broadcast of the wait-and-leave protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SyncMessage {
    /// The plan hash of the sender's strategy table.
    pub mission: u64,
    /// The shared request, by index in the mission's alphabet.
    pub request: u16,
    /// Which occurrence of the request in the team's word (0-based).
    pub occurrence: u16,
    /// The sender's robot index.
    pub sender: u8,
    /// The robots the sender knows have arrived at the meeting place for
    /// this occurrence (itself included).
    pub present: PeerSet,
    /// The robots the sender knows are ready: they know everyone arrived.
    pub ready: PeerSet,
}

/// Why a received message was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum MessageError {
    /// Fewer bytes than a message needs.
    Truncated,
    /// The CRC does not match.
    BadCrc,
    /// The bytes do not decode as a message, or leave bytes over.
    Malformed,
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MessageError::Truncated => "truncated sync message",
            MessageError::BadCrc => "sync message with a bad CRC",
            MessageError::Malformed => "malformed sync message",
        })
    }
}

impl core::error::Error for MessageError {}

impl SyncMessage {
    /// The largest encoding: five varints, a byte, two u64 varints, the CRC.
    pub const MAX_LEN: usize = 10 + 3 + 3 + 1 + 10 + 10 + 4;

    /// Encodes the message into `buf` and returns the bytes written.
    ///
    /// # Errors
    /// `buf` is shorter than needed ([`SyncMessage::MAX_LEN`] always suffices).
    pub fn encode<'b>(&self, buf: &'b mut [u8]) -> Result<&'b [u8], MessageError> {
        crate::sealed::seal(self, buf).map_err(MessageError::from)
    }

    /// Decodes a message.
    ///
    /// # Errors
    /// Too short, a bad CRC, or bytes that are not exactly one message.
    ///
    /// # Panics
    /// Never, on any input.
    pub fn decode(bytes: &[u8]) -> Result<SyncMessage, MessageError> {
        crate::sealed::unseal(bytes).map_err(MessageError::from)
    }
}

impl From<crate::sealed::Unsealed> for MessageError {
    fn from(e: crate::sealed::Unsealed) -> Self {
        match e {
            crate::sealed::Unsealed::Truncated => MessageError::Truncated,
            crate::sealed::Unsealed::BadCrc => MessageError::BadCrc,
            crate::sealed::Unsealed::Malformed => MessageError::Malformed,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::table::CRC;

    fn msg() -> SyncMessage {
        SyncMessage {
            mission: 0x1122_3344_5566_7788,
            request: 5,
            occurrence: 1,
            sender: 2,
            present: PeerSet(0b111),
            ready: PeerSet(0b100),
        }
    }

    #[test]
    fn round_trip_and_golden_bytes() {
        let mut buf = [0u8; SyncMessage::MAX_LEN];
        let bytes = msg().encode(&mut buf).unwrap().to_vec();
        assert_eq!(
            &bytes[..bytes.len() - 4],
            &[
                0x88, 0xef, 0x99, 0xab, 0xc5, 0xe8, 0x8c, 0x91, 0x11, // mission varint
                5, 1, 2, 0b111, 0b100,
            ]
        );
        assert_eq!(SyncMessage::decode(&bytes), Ok(msg()));
    }

    #[test]
    fn refuses_damage() {
        let mut buf = [0u8; SyncMessage::MAX_LEN];
        let bytes = msg().encode(&mut buf).unwrap().to_vec();
        for n in 0..bytes.len() {
            assert!(SyncMessage::decode(&bytes[..n]).is_err());
        }
        let mut b = bytes.clone();
        b[9] ^= 1;
        assert_eq!(SyncMessage::decode(&b), Err(MessageError::BadCrc));
        let mut b = bytes[..bytes.len() - 4].to_vec();
        b.push(0);
        let crc = CRC.checksum(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(SyncMessage::decode(&b), Err(MessageError::Malformed));
        assert!(msg().encode(&mut [0u8; 8]).is_err());
    }
}
