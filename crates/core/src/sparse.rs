//! A frame's deposits in sparse form: only the pixels that received energy.
//!
//! A `pmcer-time` task deposits into every frame of its window (centre
//! ±20), but outside the centre only where its chains went. Dense buffers
//! for those frames cost frames × pixels on the wire and in the worker
//! (issue 14: 21× a frame-by-frame task at 256² × 45 frames); this form
//! costs what was deposited.
//!
//! **Exactness.** [`Gather`] sums each pixel's deposits from +0.0 in
//! deposit order, which is exactly what a dense buffer filled by
//! `FrameBuffer::add_f64` in that order holds; [`SparseFrame::merge_into`]
//! then adds each sum once, as `FrameBuffer::merge` did. A pixel the dense
//! buffer held at +0.0 added +0.0, which leaves any accumulator value
//! unchanged (accumulators start at +0.0 and never become -0.0 under
//! round-to-nearest: +0.0 + -0.0 = +0.0), so leaving it out changes no bit.
//!
//! **Wire form** (why not compressed tiles, or the raw deposit list): per
//! frame the number of pixels, then per pixel one varint `(gap << 4) | code`
//! (gap: index minus the previous index minus one, so runs of touched
//! pixels cost one byte) followed by the three channels. `code` 8: all
//! three are exactly f32 values, sent as f32 (a pixel that received one
//! deposit holds a widened f32: deposits are f32 RGB). `code` k ≤ 7: each
//! channel's f64 bits without their k low bytes, which are zero in all
//! three: a sum of a few f32 deposits of similar size needs about
//! 24 + log₂(count) mantissa bits, so its low two to three bytes are zero
//! (the same energy e_d is deposited again and again, §4 "equal
//! deposition"). Every value keeps its bits, so what the coordinator sums is
//! exactly what the worker computed. Raw deposits would cost 12 bytes
//! *each*, more than the sum for any pixel with two or more; compressed
//! tiles would need the dense tile in memory. On the wire this form is
//! then deflated (packed.rs): a general compressor does find more, the
//! f32 triples that equal deposition repeats across pixels (at 256² × 45
//! frames it takes these bytes to 37 %, docs/benchmarks.md §9).

use serde::de::{self, Deserializer};
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};
use sweep_film::FrameBuffer;

/// The deposits of one frame: strictly ascending pixel indices (row-major)
/// and, per pixel, the sum of what was deposited there.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseFrame {
    /// Frame the deposits belong to.
    pub frame: u32,
    /// Pixel indices, strictly ascending.
    pub pixels: Vec<u32>,
    /// Per pixel of `pixels`, the sum of its deposits (f64, in deposit order from +0.0).
    pub rgb: Vec<[f64; 3]>,
}

/// Why bytes are not a sparse frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SparseError {
    /// The bytes end inside a pixel.
    #[error("sparse frame: truncated at byte {0}")]
    Truncated(usize),
    /// More pixels announced than the bytes can hold.
    #[error("sparse frame: {count} pixels announced in {bytes} bytes")]
    Count {
        /// Pixels announced.
        count: u64,
        /// Bytes available.
        bytes: usize,
    },
    /// A pixel index past u32.
    #[error("sparse frame: pixel index past 2^32")]
    Index,
    /// A pixel code that is not 0–8.
    #[error("sparse frame: unknown pixel code at byte {0}")]
    Code(usize),
    /// A varint longer than ten bytes.
    #[error("sparse frame: malformed varint at byte {0}")]
    Varint(usize),
    /// Bytes left after the last pixel.
    #[error("sparse frame: {0} bytes after the last pixel")]
    Trailing(usize),
}

/// Per-pixel sums of deposits as they come, for frames kept sparse: the
/// memory of the pixels that received energy (a hash map entry each), not
/// of the deposits nor of frames × pixels. Each deposit is added to its
/// pixel's running sum at once, so a pixel's sum is its deposits added in
/// the order given, from +0.0: exactly what `FrameBuffer::add_f64` built.
#[derive(Default)]
pub struct Gather {
    sums: std::collections::HashMap<u64, [f64; 3], std::hash::BuildHasherDefault<KeyHasher>>,
}

impl Gather {
    /// Add one deposit (widened from f32, as a dense buffer's `add_f64` of it).
    pub fn add(&mut self, frame: u32, pixel: u32, c: [f32; 3]) {
        let p = self.sums.entry(((frame as u64) << 32) | pixel as u64).or_insert([0.0; 3]);
        p[0] += c[0] as f64;
        p[1] += c[1] as f64;
        p[2] += c[2] as f64;
    }

    /// One [`SparseFrame`] per frame that received deposits, ascending by
    /// frame, pixels ascending (sorting after the sums changes no sum).
    pub fn finish(self) -> Vec<SparseFrame> {
        let mut all: Vec<(u64, [f64; 3])> = self.sums.into_iter().collect();
        all.sort_unstable_by_key(|e| e.0);
        let mut out: Vec<SparseFrame> = Vec::new();
        for (k, c) in all {
            let (f, i) = ((k >> 32) as u32, k as u32);
            if out.last().is_none_or(|s| s.frame != f) {
                out.push(SparseFrame { frame: f, ..SparseFrame::default() });
            }
            let s = out.last_mut().expect("pushed above");
            s.pixels.push(i);
            s.rgb.push(c);
        }
        out
    }
}

/// The keys are (frame, pixel) packed in a u64: one multiply and a shift
/// mix them well enough for a hash table, far faster than SipHash (no
/// adversary chooses these keys).
#[derive(Default)]
pub struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, k: u64) {
        let h = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

/// [`Gather`] over a list of deposits (frame, pixel, rgb), in its order.
pub fn gather(deposits: Vec<(u32, u32, [f32; 3])>) -> Vec<SparseFrame> {
    let mut g = Gather::default();
    for (f, i, c) in deposits {
        g.add(f, i, c);
    }
    g.finish()
}

impl SparseFrame {
    /// Pixels that received deposits.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// True when no pixel received anything.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// `(pixel, rgb)` in ascending pixel order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, [f64; 3])> + '_ {
        self.pixels.iter().copied().zip(self.rgb.iter().copied())
    }

    /// Add these sums into a frame's accumulator, pixel by pixel
    /// (`FrameBuffer::add_f64`: the addition a dense merge made). Indices
    /// past the buffer are skipped (the coordinator refuses such results
    /// before they reach a merge: validate.rs).
    pub fn merge_into(&self, acc: &mut FrameBuffer) {
        let n = acc.px.len();
        for (i, c) in self.iter() {
            if (i as usize) < n {
                acc.add_f64(i as usize, c);
            }
        }
    }

    /// The dense buffer these sums describe (tests, tools).
    pub fn to_dense(&self, width: u32, height: u32) -> FrameBuffer {
        let mut b = FrameBuffer::new(width, height);
        self.merge_into(&mut b);
        b
    }

    /// The packed wire form (the module's header says why this one).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(10 + self.len() * 18);
        put_varint(&mut out, self.len() as u64);
        let mut next = 0u64;
        for (i, c) in self.iter() {
            let gap = i as u64 - next;
            next = i as u64 + 1;
            let code = code_of(&c);
            put_varint(&mut out, (gap << 4) | code as u64);
            for v in c {
                if code == NARROW {
                    out.extend_from_slice(&(v as f32).to_le_bytes());
                } else {
                    out.extend_from_slice(&v.to_bits().to_le_bytes()[code as usize..]);
                }
            }
        }
        out
    }

    /// The inverse of [`SparseFrame::encode`], refusing anything else.
    pub fn decode(frame: u32, b: &[u8]) -> Result<SparseFrame, SparseError> {
        let mut at = 0usize;
        let count = get_varint(b, &mut at)?;
        // Every pixel takes at least 1 + 3 bytes: refuse an announced count
        // the bytes cannot hold before reserving memory for it.
        if count > ((b.len() - at) / 4) as u64 {
            return Err(SparseError::Count { count, bytes: b.len() });
        }
        let mut s = SparseFrame { frame, pixels: Vec::with_capacity(count as usize), rgb: Vec::with_capacity(count as usize) };
        let mut next = 0u64;
        for _ in 0..count {
            let at0 = at;
            let tag = get_varint(b, &mut at)?;
            let i = next.checked_add(tag >> 4).filter(|&i| i <= u32::MAX as u64).ok_or(SparseError::Index)?;
            next = i + 1;
            let code = (tag & 15) as usize;
            let w = match code {
                NARROW_USIZE => 4,
                k if k < 8 => 8 - k,
                _ => return Err(SparseError::Code(at0)),
            };
            let chunk = b.get(at..at + 3 * w).ok_or(SparseError::Truncated(at))?;
            at += 3 * w;
            let v = |ch: usize| -> f64 {
                let c = &chunk[ch * w..(ch + 1) * w];
                if code == NARROW_USIZE {
                    f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64
                } else {
                    let mut bytes = [0u8; 8];
                    bytes[code..].copy_from_slice(c);
                    f64::from_bits(u64::from_le_bytes(bytes))
                }
            };
            s.pixels.push(i as u32);
            s.rgb.push([v(0), v(1), v(2)]);
        }
        if at != b.len() {
            return Err(SparseError::Trailing(b.len() - at));
        }
        Ok(s)
    }
}

/// The pixel code meaning "three f32".
const NARROW: u8 = 8;
const NARROW_USIZE: usize = NARROW as usize;

/// How a pixel travels: [`NARROW`] when all three channels are f32 values,
/// else the number of low bytes (≤ 7) that are zero in all three.
fn code_of(c: &[f64; 3]) -> u8 {
    if narrow(c) {
        return NARROW;
    }
    let zero_bytes = c.iter().map(|v| v.to_bits().trailing_zeros() / 8).min().unwrap_or(0);
    zero_bytes.min(7) as u8
}

/// Whether all three channels survive f64 → f32 → f64 bit for bit.
fn narrow(c: &[f64; 3]) -> bool {
    c.iter().all(|&v| ((v as f32) as f64).to_bits() == v.to_bits())
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn get_varint(b: &[u8], at: &mut usize) -> Result<u64, SparseError> {
    let start = *at;
    let mut v = 0u64;
    for k in 0..10 {
        let byte = *b.get(*at).ok_or(SparseError::Truncated(*at))?;
        *at += 1;
        v |= ((byte & 0x7f) as u64) << (7 * k);
        if byte & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(SparseError::Varint(start))
}

/// On the wire a sparse frame is the pair (frame, bytes): its
/// [`SparseFrame::encode`] form as a packed section (packed.rs: deflated,
/// which finds the repeated f32 triples of equal deposition), as serde's
/// bytes type, so postcard writes a length and the bytes as they are.
impl Serialize for SparseFrame {
    fn serialize<S: Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        let packed = crate::packed::pack(&self.encode());
        let mut t = ser.serialize_tuple(2)?;
        t.serialize_element(&self.frame)?;
        t.serialize_element(&crate::packed::Bytes(&packed))?;
        t.end()
    }
}

impl<'de> Deserialize<'de> for SparseFrame {
    fn deserialize<D: Deserializer<'de>>(de: D) -> Result<SparseFrame, D::Error> {
        let (frame, crate::packed::Packed(bytes)) = <(u32, crate::packed::Packed)>::deserialize(de)?;
        let raw = crate::packed::unpack(&bytes).map_err(de::Error::custom)?;
        SparseFrame::decode(frame, &raw).map_err(de::Error::custom)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A tiny deterministic generator for test data (Knuth's MMIX LCG;
    /// task.rs's tests use it too).
    pub(crate) struct Lcg(pub(crate) u64);
    impl Lcg {
        pub(crate) fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        fn f32(&mut self) -> f32 {
            (self.next() as f32 / (1u64 << 31) as f32) * 3.0
        }
    }

    fn deposits(n: usize, frames: u32, px: u32, seed: u64) -> Vec<(u32, u32, [f32; 3])> {
        let mut r = Lcg(seed);
        // Clustered pixels, so that many receive several deposits and many one.
        (0..n)
            .map(|_| {
                let f = (r.next() % frames as u64) as u32;
                let i = ((r.next() % 64) * (r.next() % 64) % px as u64) as u32;
                (f, i, [r.f32(), r.f32() * 1e-3, r.f32() * 1e3])
            })
            .collect()
    }

    /// The sparse sums merged into an accumulator give the very bits of
    /// the dense path (a buffer per frame filled deposit by deposit, then
    /// merged), on an accumulator that already holds values.
    #[test]
    fn merge_is_bit_identical_to_dense_buffers() {
        let (w, h, frames) = (40u32, 30u32, 5u32);
        let d = deposits(20_000, frames, w * h, 7);
        let mut start = FrameBuffer::new(w, h);
        let mut r = Lcg(99);
        for p in start.px.iter_mut().step_by(3) {
            *p = [r.f32() as f64 * 0.1, r.f32() as f64 / 7.0, 0.0];
        }
        // Dense, as the integrator did before.
        let mut dense: Vec<FrameBuffer> = (0..frames).map(|_| FrameBuffer::new(w, h)).collect();
        for &(f, i, c) in &d {
            dense[f as usize].add_f64(i as usize, [c[0] as f64, c[1] as f64, c[2] as f64]);
        }
        let sparse = gather(d);
        assert_eq!(sparse.iter().map(|s| s.frame).collect::<Vec<_>>(), (0..frames).collect::<Vec<_>>());
        for s in &sparse {
            let mut a = start.clone();
            a.merge(&dense[s.frame as usize]);
            let mut b = start.clone();
            s.merge_into(&mut b);
            let bits = |f: &FrameBuffer| f.px.iter().flat_map(|p| p.map(f64::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "frame {}", s.frame);
            assert!(s.pixels.windows(2).all(|p| p[0] < p[1]));
            assert!(s.len() < (w * h) as usize, "the test data must leave pixels untouched");
        }
    }

    /// Encode → decode is the identity on every bit, for every pixel code,
    /// and through postcard as part of a larger message.
    #[test]
    fn wire_form_is_lossless_and_compact() {
        let sparse = gather(deposits(5_000, 3, 4096, 3));
        let mut codes = [0usize; 9];
        for s in &sparse {
            let b = s.encode();
            let back = SparseFrame::decode(s.frame, &b).unwrap();
            assert_eq!(back.pixels, s.pixels);
            let bits = |v: &[[f64; 3]]| v.iter().flat_map(|p| p.map(f64::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&back.rgb), bits(&s.rgb));
            let mut payload = 0;
            for p in &s.rgb {
                let c = code_of(p) as usize;
                codes[c] += 1;
                payload += if c == 8 { 12 } else { 3 * (8 - c) };
            }
            // At most 2 bytes of index (gaps < 2^10 here) plus the values.
            assert!(b.len() <= 10 + s.len() * 2 + payload, "{} bytes", b.len());
            assert!(b.len() < s.len() * 24, "smaller than three f64 per pixel");
        }
        assert!(codes[8] > 100, "single deposits travel as f32: {codes:?}");
        assert!(codes[..8].iter().sum::<usize>() > 100, "sums travel as trimmed f64: {codes:?}");
        let msg = (17u32, sparse.clone(), String::from("tail"));
        let bytes = postcard::to_stdvec(&msg).unwrap();
        let back: (u32, Vec<SparseFrame>, String) = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, msg);
        // Special values keep their bits too, whatever their code.
        let odd = SparseFrame {
            frame: 1,
            pixels: vec![0, 5, 6, u32::MAX],
            rgb: vec![[-0.0, 1e-310, 0.1], [f64::MAX, 3.0, -2.5], [0.5, 0.25 + 2f64.powi(-40), 1.0], [0.0; 3]],
        };
        assert_eq!(odd.rgb.iter().map(code_of).collect::<Vec<_>>(), vec![0, 0, 1, 8]);
        let back = SparseFrame::decode(1, &odd.encode()).unwrap();
        assert_eq!(back.pixels, odd.pixels);
        assert_eq!(back.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(), odd.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>());
    }

    #[test]
    fn malformed_bytes_are_refused() {
        let s = SparseFrame { frame: 0, pixels: vec![3, 9], rgb: vec![[1.0; 3], [0.1; 3]] };
        let b = s.encode();
        for cut in 0..b.len() {
            assert!(SparseFrame::decode(0, &b[..cut]).is_err(), "cut at {cut}");
        }
        let mut long = b.clone();
        long.push(0);
        assert_eq!(SparseFrame::decode(0, &long), Err(SparseError::Trailing(1)));
        // A huge count in a few bytes: refused before any allocation.
        let mut huge = Vec::new();
        put_varint(&mut huge, u64::MAX >> 1);
        assert!(matches!(SparseFrame::decode(0, &huge), Err(SparseError::Count { .. })));
        // An index past u32.
        let mut past = Vec::new();
        put_varint(&mut past, 2);
        put_varint(&mut past, ((u32::MAX as u64) << 4) | 8);
        past.extend_from_slice(&[0; 12]);
        put_varint(&mut past, 8);
        past.extend_from_slice(&[0; 12]);
        assert_eq!(SparseFrame::decode(0, &past), Err(SparseError::Index));
        // A pixel code past 8.
        assert_eq!(SparseFrame::decode(0, &[1, 9, 0, 0, 0]), Err(SparseError::Code(1)));
        assert_eq!(SparseFrame::decode(0, &[0xff; 11]), Err(SparseError::Varint(0)));
    }
}
