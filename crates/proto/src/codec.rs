//! Result payloads on the wire: "f64le-rgb", width·height·3 little-endian
//! f64 (exact: the coordinator sums the very bits the worker computed),
//! chunked at most 1 MiB per message, each chunk with its offset and CRC-32,
//! the whole with a SHA-256.

use sha2::{Digest, Sha256};

use crate::pb;

/// Name of the raw pixel codec: width·height·3 little-endian f64.
pub const CODEC_F64LE_RGB: &str = "f64le-rgb";

/// Results travel as the postcard encoding of `sweep_core::TaskResult`
/// (f64 buffers bit for bit: the coordinator sums exactly what the worker
/// computed). Version 2: window frames as sparse frames
/// (`sweep_core::sparse`) instead of dense buffers. Version 3: the dense
/// buffer and each sparse frame deflated (`sweep_core::packed`). A
/// coordinator refuses another version by name before receiving any data,
/// and refuses to resume a job folder holding unmerged results of another
/// version (coordinator compat.rs).
pub const CODEC_TASK_RESULT: &str = "postcard-task-result-3";
/// The codec of a preprocess part (the integrator's own wire form of it).
pub const CODEC_PREP_PART: &str = "sweep-prep-part-v2";

/// The SHA-256 digest every blob and result is named and checked by.
pub fn sha256(bytes: &[u8]) -> [u8; 32] {
    Sha256::digest(bytes).into()
}

/// Pixels in the [`CODEC_F64LE_RGB`] form.
pub fn encode_f64le(px: &[[f64; 3]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(px.len() * 24);
    for p in px {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out
}

/// None when the length is not a whole number of pixels.
pub fn decode_f64le(bytes: &[u8]) -> Option<Vec<[f64; 3]>> {
    if bytes.len() % 24 != 0 {
        return None;
    }
    Some(
        bytes
            .chunks_exact(24)
            .map(|p| {
                let f = |i: usize| f64::from_le_bytes(p[i * 8..i * 8 + 8].try_into().unwrap());
                [f(0), f(1), f(2)]
            })
            .collect(),
    )
}

/// The messages of one SubmitResult stream: header, data chunks, trailer.
pub fn result_messages(header: pb::ResultHeader, data: &[u8], chunk: usize) -> Vec<pb::ResultChunk> {
    use pb::result_chunk::Part;
    let chunk = chunk.clamp(1, crate::MAX_CHUNK_BYTES);
    let mut v = vec![pb::ResultChunk { part: Some(Part::Header(header)) }];
    for (i, c) in data.chunks(chunk).enumerate() {
        v.push(pb::ResultChunk {
            part: Some(Part::Data(pb::DataChunk {
                offset: (i * chunk) as u64,
                data: c.to_vec(),
                crc32: crc32(c),
            })),
        });
    }
    v.push(pb::ResultChunk { part: Some(Part::Trailer(pb::ResultTrailer { sha256: sha256(data).to_vec() })) });
    v
}

/// CRC-32 (IEEE), bitwise: chunks are small and this keeps the crate lean.
pub fn crc32(bytes: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
            *e = c;
        }
        t
    });
    let mut c = !0u32;
    for &b in bytes {
        c = t[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f64_round_trip_is_exact() {
        let px = vec![[0.1, -0.0, f64::MIN_POSITIVE], [1e300, 2.5, 3.0]];
        assert_eq!(decode_f64le(&encode_f64le(&px)).unwrap(), px);
        assert!(decode_f64le(&[0; 23]).is_none());
    }

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn chunks_cover_the_data() {
        let data: Vec<u8> = (0..=255).cycle().take(1000).collect();
        let m = result_messages(pb::ResultHeader::default(), &data, 300);
        assert_eq!(m.len(), 1 + 4 + 1);
    }
}
