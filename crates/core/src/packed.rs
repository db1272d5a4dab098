//! A task result's pixel sections, deflated on the wire (issue 14: the
//! bytes a task sends).
//!
//! Both the dense centre frame and the sparse window frames hold sums of
//! f32 deposits kept as f64 bits, and those bits repeat: the same energy
//! e_d is deposited again and again (equal deposition), so many pixels
//! hold the very same f32 triple, and the f64 sums of a few deposits end
//! in zero bytes. zlib (deflate, through `miniz_oxide`, pure Rust, already
//! in the tree for PNG) finds both: at 256² × 45 frames of cornell-caustics
//! the 168 k pixels of a task's window frames that hold one deposit hold
//! only 3 080 distinct triples, and deflate takes the sparse sections to
//! 37 % of their bytes, the dense centre frame to 47 % (`pmcer-time`) and
//! 80 % (`pmcer`, whose sums have more deposits: fewer zero bytes)
//! (docs/benchmarks.md §9). Lossless: what is inflated is
//! the encoder's input byte for byte, so the coordinator still adds the
//! worker's very bits.
//!
//! **Form.** A section is one method byte, then the unpacked length as a
//! varint, then the body: [`STORED`] (the bytes as they are) or
//! [`DEFLATE`] (a zlib stream, whose Adler-32 is checked). The encoder
//! deflates only where that is smaller and within [`MAX_RATIO`], so the
//! decoder can refuse, before inflating anything, a section that claims
//! more than [`MAX_RATIO`] times its own size (a "zip bomb" can cost the
//! coordinator at most that much memory per byte received, beside the
//! upload's own bound) or more than [`MAX_SECTION`].

use thiserror::Error;

/// The bytes as they are.
pub const STORED: u8 = 0;
/// A zlib stream.
pub const DEFLATE: u8 = 1;
/// The most a deflated section may expand (unpacked over packed bytes).
/// Real sections expand 2–3× (the module's header); an all-zero frame
/// would expand ~1000× and is sent stored instead (never more than before).
pub const MAX_RATIO: usize = 32;
/// The most one section may unpack to: a 4096 × 4096 dense frame (400 MiB).
pub const MAX_SECTION: usize = 4096 * 4096 * 24;
/// miniz's level 1 (its fastest). Level 6 (its default) made 6% fewer
/// bytes but cost 4% more CPU and 7% more wall time in a 128² × 8-frame
/// `pmcer-time` render (the worker compresses every result, in-process
/// too; docs/benchmarks.md §12); level 9 saved under 1% more than 6 at 256².
const LEVEL: u8 = 1;

/// Why bytes are not a packed section.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum PackError {
    /// Fewer bytes than the header.
    #[error("packed section: truncated header")]
    Truncated,
    /// A method byte that is neither stored nor deflate.
    #[error("packed section: unknown method {0}")]
    Method(u8),
    /// The unpacked length is past what the section may claim.
    #[error("packed section: {claimed} bytes claimed from {packed} packed (at most {MAX_RATIO}× and {MAX_SECTION})")]
    Claim {
        /// Unpacked length announced.
        claimed: u64,
        /// Bytes of the body.
        packed: usize,
    },
    /// A stored body whose length is not the one announced.
    #[error("packed section: stored body of {got} bytes, {want} announced")]
    Stored {
        /// Body bytes.
        got: usize,
        /// Announced.
        want: u64,
    },
    /// The zlib stream is malformed, fails its checksum, or does not
    /// inflate to exactly the announced length.
    #[error("packed section: the deflate stream is malformed or not of the announced {0} bytes")]
    Inflate(u64),
}

/// `raw` as a packed section: deflated when that is smaller and within
/// [`MAX_RATIO`], else stored.
pub fn pack(raw: &[u8]) -> Vec<u8> {
    let z = miniz_oxide::deflate::compress_to_vec_zlib(raw, LEVEL);
    let deflate = z.len() < raw.len() && raw.len() <= z.len() * MAX_RATIO && raw.len() <= MAX_SECTION;
    let body: &[u8] = if deflate { &z } else { raw };
    let mut out = Vec::with_capacity(11 + body.len());
    out.push(if deflate { DEFLATE } else { STORED });
    put_varint(&mut out, raw.len() as u64);
    out.extend_from_slice(body);
    out
}

/// The inverse of [`pack`], refusing anything else before it costs
/// more memory than [`MAX_RATIO`] times its bytes. (Bytes after the end of
/// a zlib stream are not looked at: the stream, its checksum and its
/// length are, and the whole result's SHA-256 covers every byte.)
pub fn unpack(b: &[u8]) -> Result<Vec<u8>, PackError> {
    let (&method, rest) = b.split_first().ok_or(PackError::Truncated)?;
    let mut at = 0usize;
    let claimed = get_varint(rest, &mut at)?;
    let body = &rest[at..];
    match method {
        STORED => {
            if body.len() as u64 != claimed {
                return Err(PackError::Stored { got: body.len(), want: claimed });
            }
            Ok(body.to_vec())
        }
        DEFLATE => {
            if claimed > MAX_SECTION as u64 || claimed > (body.len() as u64).saturating_mul(MAX_RATIO as u64) {
                return Err(PackError::Claim { claimed, packed: body.len() });
            }
            let out = miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(body, claimed as usize).map_err(|_| PackError::Inflate(claimed))?;
            if out.len() as u64 != claimed {
                return Err(PackError::Inflate(claimed));
            }
            Ok(out)
        }
        m => Err(PackError::Method(m)),
    }
}

/// The bytes `r`'s wire form (`packed` bytes long) would take with its
/// dense buffer and sparse frames in their raw, undeflated form (the few
/// bytes of length varints that differ are not counted): what deflate
/// saves, for the benchmarks and the size test.
pub fn unpacked_len(packed: u64, r: &crate::TaskResult) -> u64 {
    let flat: Vec<f64> = r.buffer.px.iter().flatten().copied().collect();
    let dense = shuffle_f64(&flat);
    let mut raw = packed - pack(&dense).len() as u64 + dense.len() as u64;
    for o in &r.others {
        let e = o.encode();
        raw = raw - pack(&e).len() as u64 + e.len() as u64;
    }
    raw
}

/// Little-endian f64 values regrouped by byte: all values' byte 0, then
/// all byte 1, … (their sign-and-exponent bytes, nearly alike, then sit
/// together, where deflate finds them: a dense frame packs ~15 % smaller
/// so than as whole values).
pub fn shuffle_f64(v: &[f64]) -> Vec<u8> {
    let n = v.len();
    let mut out = vec![0u8; n * 8];
    for (i, x) in v.iter().enumerate() {
        for (k, byte) in x.to_le_bytes().into_iter().enumerate() {
            out[k * n + i] = byte;
        }
    }
    out
}

/// The inverse of [`shuffle_f64`]; None when the length is not whole values.
pub fn unshuffle_f64(b: &[u8]) -> Option<Vec<f64>> {
    if b.len() % 8 != 0 {
        return None;
    }
    let n = b.len() / 8;
    Some(
        (0..n)
            .map(|i| {
                let mut x = [0u8; 8];
                for (k, byte) in x.iter_mut().enumerate() {
                    *byte = b[k * n + i];
                }
                f64::from_le_bytes(x)
            })
            .collect(),
    )
}

pub(crate) fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn get_varint(b: &[u8], at: &mut usize) -> Result<u64, PackError> {
    let mut v = 0u64;
    for k in 0..10 {
        let byte = *b.get(*at).ok_or(PackError::Truncated)?;
        *at += 1;
        v |= ((byte & 0x7f) as u64) << (7 * k);
        if byte & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(PackError::Truncated)
}

/// The dense buffer of a [`crate::TaskResult`] on the wire: width, height
/// and its pixels' f64 bits, shuffled by byte and packed.
/// `#[serde(with = "crate::packed::dense")]`. The pixel count is whatever
/// the bytes hold: that it is width × height is the coordinator's check
/// (validate.rs), which says so in its own words.
pub mod dense {
    use serde::Deserialize;
    use serde::de::{self, Deserializer};
    use serde::ser::{SerializeTuple, Serializer};
    use sweep_film::FrameBuffer;

    use super::{Bytes, pack, unpack, unshuffle_f64, shuffle_f64};

    /// Serialize `b` packed.
    pub fn serialize<S: Serializer>(b: &FrameBuffer, ser: S) -> Result<S::Ok, S::Error> {
        let flat: Vec<f64> = b.px.iter().flatten().copied().collect();
        let packed = pack(&shuffle_f64(&flat));
        let mut t = ser.serialize_tuple(3)?;
        t.serialize_element(&b.width)?;
        t.serialize_element(&b.height)?;
        t.serialize_element(&Bytes(&packed))?;
        t.end()
    }

    /// Deserialize a buffer written by [`serialize`], refusing malformed sections.
    pub fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<FrameBuffer, D::Error> {
        let (width, height, super::Packed(bytes)) = <(u32, u32, super::Packed)>::deserialize(de)?;
        let raw = unpack(&bytes).map_err(de::Error::custom)?;
        if raw.len() % 24 != 0 {
            return Err(de::Error::custom(format!("dense buffer: {} bytes is not a whole number of pixels", raw.len())));
        }
        let flat = unshuffle_f64(&raw).ok_or_else(|| de::Error::custom("dense buffer: not whole values"))?;
        let px = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        Ok(FrameBuffer { width, height, px })
    }
}

/// Bytes serialized as serde's bytes type (postcard: a length and the
/// bytes as they are).
pub(crate) struct Bytes<'a>(pub(crate) &'a [u8]);

impl serde::Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        ser.serialize_bytes(self.0)
    }
}

/// Owned bytes read as serde's bytes type (or a sequence of u8).
pub(crate) struct Packed(pub(crate) Vec<u8>);

impl<'de> serde::Deserialize<'de> for Packed {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Packed, D::Error> {
        use serde::de::{self, SeqAccess, Visitor};
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Packed;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("packed bytes")
            }
            fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Packed, E> {
                Ok(Packed(v.to_vec()))
            }
            fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<Packed, E> {
                Ok(Packed(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Packed, A::Error> {
                let mut v = Vec::new();
                while let Some(b) = a.next_element::<u8>()? {
                    v.push(b);
                }
                Ok(Packed(v))
            }
        }
        de.deserialize_byte_buf(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// pack → unpack is the identity on any bytes, compressible or not.
        #[test]
        fn any_bytes_round_trip(raw in proptest::collection::vec(any::<u8>(), 0..4000), rep in 0usize..6) {
            // Repeat part of it so that deflate is chosen too.
            let mut r = raw.clone();
            for _ in 0..rep { r.extend_from_slice(&raw[..raw.len() / 2]); }
            prop_assert_eq!(unpack(&pack(&r)).unwrap(), r);
        }

        /// shuffle → unshuffle keeps every bit of any f64 (NaNs, -0.0, subnormals).
        #[test]
        fn shuffle_round_trips_every_bit(bits in proptest::collection::vec(any::<u64>(), 0..500)) {
            let v: Vec<f64> = bits.iter().map(|&b| f64::from_bits(b)).collect();
            let back = unshuffle_f64(&shuffle_f64(&v)).unwrap();
            prop_assert_eq!(back.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), bits);
        }

        /// Garbage after the method byte is refused or unpacks; never a panic.
        #[test]
        fn arbitrary_input_never_panics(b in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = unpack(&b);
        }
    }

    #[test]
    fn compressible_bytes_are_deflated_and_incompressible_stored() {
        // Four symbols at random: 2 bits a byte of entropy; deflate at
        // level 1 reaches about 2.7, so anything past 4 means it did not
        // compress.
        let mut r = Lcg(5);
        let rep: Vec<u8> = (0..10_000).map(|_| (r.next() % 4) as u8).collect();
        let p = pack(&rep);
        assert_eq!(p[0], DEFLATE);
        assert!(p.len() < rep.len() / 2, "{} bytes", p.len());
        // All zeros deflate far past MAX_RATIO: sent stored, never larger than before + header.
        let zeros = vec![0u8; 100_000];
        let p = pack(&zeros);
        assert_eq!((p[0], p.len()), (STORED, zeros.len() + 1 + 3));
        assert_eq!(unpack(&p).unwrap(), zeros);
        let noise: Vec<u8> = (0..1000).map(|_| r.next() as u8).collect();
        assert_eq!(pack(&noise)[0], STORED);
    }

    /// A tiny generator (Knuth's MMIX LCG).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            self.0 >> 33
        }
    }

    #[test]
    fn malformed_sections_are_refused() {
        let mut r = Lcg(9);
        let rep: Vec<u8> = (0..5000).map(|_| (r.next() % 4) as u8).collect();
        let p = pack(&rep);
        assert_eq!(p[0], DEFLATE);
        for cut in 0..p.len() {
            assert!(unpack(&p[..cut]).is_err(), "cut at {cut}");
        }
        // A flipped body byte: the stream or its Adler-32 fails.
        for at in [4, p.len() / 2, p.len() - 1] {
            let mut bad = p.clone();
            bad[at] ^= 0x40;
            assert!(unpack(&bad).is_err(), "flip at {at}");
        }
        // Another announced length: refused, shorter or longer.
        let mut other = vec![DEFLATE];
        put_varint(&mut other, rep.len() as u64 - 1);
        other.extend_from_slice(&p[1 + 2..]);
        assert_eq!(unpack(&other), Err(PackError::Inflate(rep.len() as u64 - 1)));
        // A bomb: a claim past MAX_RATIO × the body, refused before inflating.
        let mut bomb = vec![DEFLATE];
        put_varint(&mut bomb, 1 << 40);
        bomb.extend_from_slice(&[0x78, 0x9c, 3, 0]);
        assert!(matches!(unpack(&bomb), Err(PackError::Claim { .. })));
        // Stored with the wrong length, and an unknown method.
        assert_eq!(unpack(&[STORED, 3, 1, 2]), Err(PackError::Stored { got: 2, want: 3 }));
        assert_eq!(unpack(&[7, 0]), Err(PackError::Method(7)));
        assert_eq!(unpack(&[]), Err(PackError::Truncated));
    }
}
