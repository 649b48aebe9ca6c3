//! The local-contrast cut's pixel test (see `recover::contrast`): a colour score
//! linear in r, g and b, `w_r·r + w_g·g + w_b·b`, against a threshold of each
//! pixel, over a span of packed RGB pixels, into bit masks of 64 pixels a word.
//!
//! The scalar loop took 13-15 instructions a pixel (three products, a compare
//! and a branch where a run starts or ends). The vector forms take 16 pixels a
//! step: AVX2 splits the channels with byte shuffles, widens them to 16 bits and
//! sums `w_r·r + w_g·g` and `w_b·b` by `madd` into 32-bit lanes; NEON splits
//! them by a structure load and sums the three products by multiply-accumulate
//! into 32-bit lanes. Both are exact: each weight lies within ±2^9 and each
//! channel below 2^8, so every sum is far inside i32, and the tests check every
//! kernel against [`score`] bit for bit.

use super::Kernel;

/// Pixels one vector step tests.
#[cfg(any(
    target_arch = "x86_64",
    all(target_arch = "aarch64", target_feature = "neon")
))]
const LANES: usize = 16;

/// A pixel's score: `w[0]·r + w[1]·g + w[2]·b`, exact in i32 (each term is at
/// most 2^15 · 2^8 in size).
#[inline(always)]
pub(crate) fn score(w: [i16; 3], [r, g, b]: [u8; 3]) -> i32 {
    i32::from(w[0]) * i32::from(r) + i32::from(w[1]) * i32::from(g) + i32::from(w[2]) * i32::from(b)
}

/// Sets bit i of `words[k]` (pixel `64k + i` of `bytes`, packed RGB, three
/// bytes a pixel) where the pixel's [`score`] is at least `thr` of that pixel,
/// and clears it otherwise, for the pixels that `bytes`, `thr` and `words` all
/// hold; bits and words past those are cleared. Returns the pixels tested.
pub(crate) fn score_masks(
    kernel: Kernel,
    bytes: &[u8],
    w: [i16; 3],
    thr: &[i32],
    words: &mut [u64],
) -> usize {
    let n = (bytes.len() / 3)
        .min(thr.len())
        .min(words.len().saturating_mul(64));
    words.fill(0);
    let (bytes, thr) = match (bytes.get(..3 * n), thr.get(..n)) {
        (Some(b), Some(t)) => (b, t),
        _ => return 0,
    };
    let done = match kernel {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2(super::Probed(())) => {
            // SAFETY: `Kernel::Avx2` is made only by `Kernel::best`, after the
            // CPU reported AVX2, the only feature the function is compiled for.
            unsafe { avx2::masks(bytes, w, thr, words) }
        }
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        // SAFETY: this variant exists only when the target enables NEON.
        Kernel::Neon => unsafe { neon::masks(bytes, w, thr, words) },
        Kernel::Portable => 0,
    };
    // The pixels after the last whole step, one at a time.
    let rest = bytes.chunks_exact(3).zip(thr).enumerate().skip(done);
    for (i, (px, &t)) in rest {
        let on = score(w, [px[0], px[1], px[2]]) >= t;
        if let Some(word) = words.get_mut(i / 64) {
            *word |= u64::from(on) << (i % 64);
        }
    }
    n
}

/// Runs a kernel's `step` (the pass bits of 16 pixels, 48 bytes, against 16
/// thresholds) over all of `bytes` (`thr` one a pixel, `words` cleared and room
/// for them): whole steps in place, the last part step from a copy padded with
/// pixels that fail. Returns the pixels done.
#[cfg(any(
    target_arch = "x86_64",
    all(target_arch = "aarch64", target_feature = "neon")
))]
#[inline(always)]
fn steps(
    bytes: &[u8],
    thr: &[i32],
    words: &mut [u64],
    mut step: impl FnMut(&[u8], &[i32]) -> u32,
) -> usize {
    let mut put = |s: usize, bits: u32| {
        if let Some(word) = words.get_mut(s / 4) {
            *word |= u64::from(bits & 0xFFFF) << (16 * (s % 4));
        }
    };
    let px = bytes.chunks_exact(3 * LANES);
    let (px_rest, t_rest) = (px.remainder(), thr.chunks_exact(LANES).remainder());
    let mut s = 0;
    for (p, t) in px.zip(thr.chunks_exact(LANES)) {
        put(s, step(p, t));
        s += 1;
    }
    let n = px_rest.len() / 3;
    if n == 0 || t_rest.len() != n {
        // Nothing left, or (never, as `score_masks` cuts both to one count)
        // rests that differ: the caller tests what is left a pixel at a time.
        return s * LANES;
    }
    let mut p = [0u8; 3 * LANES];
    let mut t = [i32::MAX; LANES];
    p[..3 * n].copy_from_slice(px_rest);
    t[..n].copy_from_slice(t_rest);
    // A padded pixel scores 0, below i32::MAX: it fails.
    put(s, step(&p, &t));
    s * LANES + n
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::avx2::{load16, G3};
    use super::steps;
    use core::arch::x86_64::*;

    /// 8 thresholds from `t[at..at + 8]`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load8(t: &[i32], at: usize) -> __m256i {
        let s = &t[at..at + 8];
        // SAFETY: `s` is exactly 8 readable i32s; the load is unaligned (and
        // the function is compiled for AVX2, which its callers' CPU has).
        unsafe { _mm256_loadu_si256(s.as_ptr().cast()) }
    }

    /// The pass bits of the 16 pixels of `px` (48 bytes) against `t` (16).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn step(px: &[u8], t: &[i32], tabs: &[[__m128i; 3]; 3], w_rg: __m256i, w_b: __m256i) -> u32 {
        let zero = _mm256_setzero_si256();
        let src = [load16(px, 0), load16(px, 16), load16(px, 32)];
        let mut ch = [zero; 3];
        for (out, tc) in ch.iter_mut().zip(tabs) {
            let mut acc = _mm_shuffle_epi8(src[0], tc[0]);
            acc = _mm_or_si128(acc, _mm_shuffle_epi8(src[1], tc[1]));
            acc = _mm_or_si128(acc, _mm_shuffle_epi8(src[2], tc[2]));
            *out = _mm256_cvtepu8_epi16(acc);
        }
        let [r, g, b] = ch;
        // Within each 128-bit half, `unpacklo` takes 16-bit lanes 0..4 and
        // `unpackhi` lanes 4..8: pixels 0..4 and 8..12, and 4..8 and 12..16.
        let s_lo = _mm256_add_epi32(
            _mm256_madd_epi16(_mm256_unpacklo_epi16(r, g), w_rg),
            _mm256_madd_epi16(_mm256_unpacklo_epi16(b, zero), w_b),
        );
        let s_hi = _mm256_add_epi32(
            _mm256_madd_epi16(_mm256_unpackhi_epi16(r, g), w_rg),
            _mm256_madd_epi16(_mm256_unpackhi_epi16(b, zero), w_b),
        );
        // The thresholds in the same order.
        let (t0, t1) = (load8(t, 0), load8(t, 8));
        let t_lo = _mm256_permute2x128_si256::<0x20>(t0, t1);
        let t_hi = _mm256_permute2x128_si256::<0x31>(t0, t1);
        // A pixel fails where its threshold exceeds its score; `packs` takes
        // the halves back into pixel order (16-bit lanes 0..8 of each half:
        // pixels 0..8, then 8..16).
        let fail = _mm256_packs_epi32(
            _mm256_cmpgt_epi32(t_lo, s_lo),
            _mm256_cmpgt_epi32(t_hi, s_hi),
        );
        let fail8 = _mm_packs_epi16(
            _mm256_castsi256_si128(fail),
            _mm256_extracti128_si256::<1>(fail),
        );
        !(_mm_movemask_epi8(fail8) as u32) & 0xFFFF
    }

    /// The masks of all of `bytes` (see [`steps`](super::steps)).
    #[target_feature(enable = "avx2")]
    pub(super) fn masks(bytes: &[u8], w: [i16; 3], thr: &[i32], words: &mut [u64]) -> usize {
        // Loops rather than `array::map`: its closures are not compiled for
        // AVX2, so whether they inline turned on unrelated changes to the
        // crate, and one build paid a call per row for these 9 loads.
        let mut tabs = [[_mm_setzero_si128(); 3]; 3];
        for (tc, gc) in tabs.iter_mut().zip(&G3) {
            for (t, m) in tc.iter_mut().zip(gc) {
                *t = load16(m, 0);
            }
        }
        // (r, g) pairs times (w_r, w_g), and (b, 0) pairs times (w_b, 0).
        let w_rg = _mm256_set1_epi32(i32::from(w[1] as u16) << 16 | i32::from(w[0] as u16));
        let w_b = _mm256_set1_epi32(i32::from(w[2] as u16));
        steps(bytes, thr, words, |p, t| step(p, t, &tabs, w_rg, w_b))
    }
}

#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
mod neon {
    use super::steps;
    use core::arch::aarch64::*;

    /// 8 thresholds from `t[at..at + 8]` as two registers.
    #[inline(always)]
    fn load8(t: &[i32], at: usize) -> (int32x4_t, int32x4_t) {
        let s = &t[at..at + 8];
        // SAFETY: `s` is exactly 8 readable i32s.
        unsafe { (vld1q_s32(s.as_ptr()), vld1q_s32(s.as_ptr().add(4))) }
    }

    /// Scores of the four pixels of `r`, `g`, `b` (16-bit lanes 0..4).
    #[inline]
    #[target_feature(enable = "neon")]
    fn score4(r: int16x4_t, g: int16x4_t, b: int16x4_t, w: int16x4_t) -> int32x4_t {
        let acc = vmull_lane_s16::<0>(r, w);
        let acc = vmlal_lane_s16::<1>(acc, g, w);
        vmlal_lane_s16::<2>(acc, b, w)
    }

    /// The pass bits of the 16 pixels of `px` (48 bytes) against `t` (16).
    #[inline]
    #[target_feature(enable = "neon")]
    fn step(px: &[u8], t: &[i32], wv: int16x4_t, weights: uint8x16_t) -> u32 {
        let px = &px[..48];
        // SAFETY: `px` is exactly 48 readable bytes.
        let c = unsafe { vld3q_u8(px.as_ptr()) };
        let mut pass = [vdupq_n_u32(0); 4];
        for (j, p) in pass.iter_mut().enumerate() {
            // Pixels 4j .. 4j + 4 of each channel, as 16-bit lanes.
            let quarter = |x: uint8x16_t| {
                let h = vreinterpretq_s16_u16(if j < 2 {
                    vmovl_u8(vget_low_u8(x))
                } else {
                    vmovl_high_u8(x)
                });
                if j.is_multiple_of(2) {
                    vget_low_s16(h)
                } else {
                    vget_high_s16(h)
                }
            };
            let sc = score4(quarter(c.0), quarter(c.1), quarter(c.2), wv);
            let (ta, tb) = load8(t, 8 * (j / 2));
            *p = vcgeq_s32(sc, if j.is_multiple_of(2) { ta } else { tb });
        }
        let p16 = vcombine_u16(vmovn_u32(pass[0]), vmovn_u32(pass[1]));
        let q16 = vcombine_u16(vmovn_u32(pass[2]), vmovn_u32(pass[3]));
        let p8 = vandq_u8(vcombine_u8(vmovn_u16(p16), vmovn_u16(q16)), weights);
        let lo = u32::from(vaddv_u8(vget_low_u8(p8)));
        let hi = u32::from(vaddv_u8(vget_high_u8(p8)));
        lo | hi << 8
    }

    /// The masks of all of `bytes` (see [`steps`](super::steps)).
    #[target_feature(enable = "neon")]
    pub(super) fn masks(bytes: &[u8], w: [i16; 3], thr: &[i32], words: &mut [u64]) -> usize {
        let wv = [w[0], w[1], w[2], 0];
        // SAFETY: `wv` is 4 readable i16s.
        let wv = unsafe { vld1_s16(wv.as_ptr()) };
        // Bit j of a byte lane j of each half, for the mask.
        let weights: [u8; 16] = [1, 2, 4, 8, 16, 32, 64, 128, 1, 2, 4, 8, 16, 32, 64, 128];
        // SAFETY: `weights` is 16 readable bytes.
        let weights = unsafe { vld1q_u8(weights.as_ptr()) };
        steps(bytes, thr, words, |p, t| step(p, t, wv, weights))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kernel's masks equal the scalar test's, on random colours with
    /// thresholds near their scores (ties among them), for weights of every
    /// sign up to and past the largest a gamut's score has (2a ≤ 256,
    /// |b − a| and |a + b| ≤ 350), on spans of every length up to 200 pixels
    /// and words too few for some. Where the CPU has a vector kernel, it is
    /// among those tested.
    #[test]
    fn kernels_mask_as_the_scalar_test() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert!(Kernel::available()
                .iter()
                .any(|k| matches!(k, Kernel::Avx2(_))));
        }
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        assert!(Kernel::available().contains(&Kernel::Neon));
        let bytes = crate::simd::test_bytes(3 * 4096, 7);
        let jitter = crate::simd::test_bytes(4096, 8);
        for w in [
            [256, 0, 0],
            [256, -128, -128],
            [-80, 350, -270],
            [-256, 350, 350],
            [-1, -350, -350],
        ] {
            let thr: Vec<i32> = bytes
                .chunks_exact(3)
                .zip(&jitter)
                .map(|(p, &j)| score(w, [p[0], p[1], p[2]]) + i32::from(j % 5) - 2)
                .collect();
            for n in (0..200).chain([4096]) {
                let want: Vec<bool> = (0..n)
                    .map(|i| score(w, [bytes[3 * i], bytes[3 * i + 1], bytes[3 * i + 2]]) >= thr[i])
                    .collect();
                assert!(want.iter().any(|&b| b) || n < 8, "{w:?} {n}: all fail");
                assert!(!want.iter().all(|&b| b) || n < 8, "{w:?} {n}: all pass");
                for kernel in Kernel::available() {
                    // Junk in the words: the call must clear them.
                    let mut words = vec![!0u64; n.div_ceil(64) + 1];
                    let done = score_masks(kernel, &bytes[..3 * n], w, &thr[..n], &mut words);
                    assert_eq!(done, n, "{kernel:?}");
                    for (i, &on) in want.iter().enumerate() {
                        assert_eq!(
                            words[i / 64] >> (i % 64) & 1 == 1,
                            on,
                            "{kernel:?} {w:?} {n} pixel {i}"
                        );
                    }
                    let past = n % 64;
                    if past != 0 {
                        assert_eq!(words[n / 64] >> past, 0, "{kernel:?}: bits past the span");
                    }
                    assert_eq!(*words.last().unwrap(), 0, "{kernel:?}: words past the span");
                    // Too few words: only the pixels they hold are tested.
                    if n > 64 {
                        let mut one = [!0u64; 1];
                        assert_eq!(
                            score_masks(kernel, &bytes[..3 * n], w, &thr[..n], &mut one),
                            64
                        );
                        assert_eq!(one[0], words[0], "{kernel:?}");
                    }
                }
            }
        }
    }
}
