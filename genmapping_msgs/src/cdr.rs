//! Whole serialized ROS 2 messages: the 4-byte encapsulation header, then the CDR body.
//!
//! This is the payload of a DDS sample and of a rosbag2 message record. Alignment inside the
//! body is counted from the end of the header, which is why the body is (de)serialized on its
//! own after the header is written or checked.

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Encapsulation header of plain CDR, little endian (what ROS 2 writes on x86 and ARM).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Encapsulation header of plain CDR, big endian.
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// What can go wrong encoding or decoding a serialized message.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Fewer bytes than the encapsulation header needs.
    #[error("serialized message is {0} bytes, shorter than the 4-byte CDR encapsulation header")]
    ShortHeader(usize),
    /// An encapsulation other than plain CDR (e.g. XCDR2 or parameter lists).
    #[error(
        "unsupported CDR encapsulation {0:#04x} {1:#04x} (expected 00 01 for CDR_LE or 00 00 for CDR_BE)"
    )]
    UnknownEncapsulation(u8, u8),
    /// The body did not match the type (truncated, bad bool, bad UTF-8, ...).
    #[error("CDR body: {0}")]
    Body(#[from] cdr_encoding::Error),
}

/// Serializes `value` as a complete CDR little-endian message, header included.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE_HEADER);
    // The body goes through its own serializer so that its alignment starts at 0 after the
    // header, as the CDR encapsulation rules require.
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, value)?;
    Ok(out)
}

/// Deserializes a complete CDR message (little- or big-endian), header included.
///
/// Bytes after the body are ignored: writers may pad a sample to a multiple of 4.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    let Some((header, body)) = bytes.split_first_chunk::<4>() else {
        return Err(CdrError::ShortHeader(bytes.len()));
    };
    // Bytes 2..4 are encapsulation options (padding hints); they do not change the body.
    let value = match (header[0], header[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(body)?.0,
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(body)?.0,
        (a, b) => return Err(CdrError::UnknownEncapsulation(a, b)),
    };
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin_interfaces::Time;
    use crate::std_msgs::Header;

    /// A header whose 3-char frame id leaves the stream at an odd offset, followed by fields
    /// that need 4- and 8-byte alignment.
    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct Tricky {
        header: Header,
        flag: u8,
        count: u32,
        value: f64,
    }

    fn tricky() -> Tricky {
        Tricky {
            header: Header {
                stamp: Time {
                    sec: -3,
                    nanosec: 500,
                },
                frame_id: "map".into(),
            },
            flag: 7,
            count: 0x0102_0304,
            value: 1.5,
        }
    }

    #[test]
    fn alignment_counts_from_after_the_header() {
        let bytes = encode(&tricky()).unwrap();
        #[rustfmt::skip]
        let expected: Vec<u8> = vec![
            0x00, 0x01, 0x00, 0x00,             // encapsulation CDR_LE
            0xfd, 0xff, 0xff, 0xff,             // body 0: sec = -3
            0xf4, 0x01, 0x00, 0x00,             // body 4: nanosec = 500
            0x04, 0x00, 0x00, 0x00,             // body 8: string length 4 (with NUL)
            b'm', b'a', b'p', 0x00,             // body 12: "map\0"
            0x07,                               // body 16: flag
            0x00, 0x00, 0x00,                   // pad to 4
            0x04, 0x03, 0x02, 0x01,             // body 20: count
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf8, 0x3f, // body 24: 1.5 (8-aligned)
        ];
        assert_eq!(bytes, expected);
        assert_eq!(decode::<Tricky>(&bytes).unwrap(), tricky());
    }

    #[test]
    fn big_endian_is_decoded() {
        #[rustfmt::skip]
        let bytes: Vec<u8> = vec![
            0x00, 0x00, 0x00, 0x00,
            0xff, 0xff, 0xff, 0xfd,
            0x00, 0x00, 0x01, 0xf4,
            0x00, 0x00, 0x00, 0x04,
            b'm', b'a', b'p', 0x00,
            0x07, 0x00, 0x00, 0x00,
            0x01, 0x02, 0x03, 0x04,
            0x3f, 0xf8, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        ];
        assert_eq!(decode::<Tricky>(&bytes).unwrap(), tricky());
    }

    #[test]
    fn short_and_unknown_headers_are_errors() {
        assert!(matches!(
            decode::<Header>(&[]),
            Err(CdrError::ShortHeader(0))
        ));
        assert!(matches!(
            decode::<Header>(&[0x00, 0x01, 0x00]),
            Err(CdrError::ShortHeader(3))
        ));
        // 00 07 is XCDR2 little endian (PL_CDR2_LE): not plain CDR.
        assert!(matches!(
            decode::<Header>(&[0x00, 0x07, 0x00, 0x00, 0, 0, 0, 0]),
            Err(CdrError::UnknownEncapsulation(0x00, 0x07))
        ));
    }

    #[test]
    fn every_truncation_is_an_error() {
        let bytes = encode(&tricky()).unwrap();
        for len in 0..bytes.len() {
            assert!(
                decode::<Tricky>(&bytes[..len]).is_err(),
                "a message cut to {len} of {} bytes decoded",
                bytes.len()
            );
        }
    }

    #[test]
    fn absurd_lengths_are_errors_not_allocations() {
        // A sequence claiming 2^32-1 elements in a 12-byte message must fail fast.
        let mut bytes = CDR_LE_HEADER.to_vec();
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(&[0; 4]);
        assert!(decode::<Vec<u64>>(&bytes).is_err());
        assert!(decode::<String>(&bytes).is_err());
    }
}
