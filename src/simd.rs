//! Vector kernels of the pixel pass: one packed row of RGB-ordered or BGR-ordered
//! pixels in, each pixel's value `max(r, g, b)` and each 16-pixel chunk's prefilter
//! bits out.
//!
//! The portable pass in `classify` works on every byte position so that plain loops
//! vectorise, which does three times the work a pixel needs and a second, strided
//! loop for the histogram. These kernels split the channels with shuffles (AVX2 on
//! x86-64, chosen at run time) or structure loads (NEON, always present on aarch64)
//! and test 32 or 16 whole pixels at a time. [`pixel`] is the scalar reference; the
//! tests check every kernel against it, bit for bit, and `classify`'s tests check
//! the whole pass against the portable one.
//!
//! This is the crate's only module with `unsafe`: the loads and stores of vector
//! registers from slices, whose lengths are checked right before, and the call of a
//! function compiled for AVX2, made only after the CPU reported AVX2.

#![allow(unsafe_code)]
// Bounds: indices are chunk and lane numbers below the row's pixel count, which the
// caller sized `v` and `masks` for; u16 products are at most 255·256.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

/// Pixels a prefilter mask covers.
pub(crate) const CHUNK: usize = 16;

/// The prefilter's thresholds, as the pass applies them to the colour bytes of a
/// pixel in memory order (`x0, x1, x2`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Thresholds {
    /// Saturation floor in 1/256: a pixel passes when `d·256 ≥ s_lo_256·max`.
    pub s_lo_256: u16,
    /// 0xFF where byte k of a pixel may be its largest channel, else 0.
    pub allow: [u8; 3],
}

/// Which implementation classifies rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kernel {
    /// Plain loops in `classify` (every target).
    Portable,
    /// 32 pixels at a time with AVX2 shuffles.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// 16 pixels at a time with NEON structure loads.
    #[cfg(target_arch = "aarch64")]
    Neon,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub(crate) fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2;
        }
        #[cfg(target_arch = "aarch64")]
        return Kernel::Neon;
        #[allow(unreachable_code)]
        Kernel::Portable
    }

    /// Every kernel this CPU runs (the portable one first), for tests.
    #[cfg(test)]
    pub(crate) fn available() -> Vec<Self> {
        let mut k = vec![Kernel::Portable];
        if Kernel::best() != Kernel::Portable {
            k.push(Kernel::best());
        }
        k
    }
}

impl Default for Kernel {
    fn default() -> Self {
        Kernel::best()
    }
}

/// The scalar reference: the value of one pixel (colour bytes `x0, x1, x2`) and
/// whether it passes the prefilter: saturation at least the floor, and its largest
/// channel one the gamut's hue range may have.
#[inline(always)]
pub(crate) fn pixel(x0: u8, x1: u8, x2: u8, t: &Thresholds) -> (u8, bool) {
    let hi = x0.max(x1).max(x2);
    let lo = x0.min(x1).min(x2);
    let sat = u16::from(hi - lo) * 256 >= t.s_lo_256 * u16::from(hi);
    let sector = (x0 == hi && t.allow[0] != 0)
        || (x1 == hi && t.allow[1] != 0)
        || (x2 == hi && t.allow[2] != 0);
    (hi, sat && sector)
}

/// Classifies the packed row `row` of `BPP`-byte pixels (`BPP` is 3 or 4, colour in
/// the first three bytes) with a vector kernel: `v[i]` gets pixel i's value and
/// bit j of `masks[c]` tells whether pixel `16c + j` passed the prefilter. `v` must
/// hold one byte a pixel and `masks` one entry per started chunk. Returns `false`,
/// touching nothing, for [`Kernel::Portable`] or a size mismatch.
pub(crate) fn classify_row<const BPP: usize>(
    kernel: Kernel,
    row: &[u8],
    t: &Thresholds,
    v: &mut [u8],
    masks: &mut [u16],
) -> bool {
    let n = row.len() / BPP;
    if !(BPP == 3 || BPP == 4) || v.len() != n || masks.len() != n.div_ceil(CHUNK) {
        return false;
    }
    let done = match kernel {
        Kernel::Portable => return false,
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return false;
            }
            // SAFETY: the CPU has just reported AVX2, the only feature the function
            // is compiled for.
            unsafe { avx2::rows::<BPP>(row, t, v, masks) }
        }
        #[cfg(target_arch = "aarch64")]
        // SAFETY: NEON is part of the aarch64 baseline every aarch64 target
        // (and the Pi 4B's Cortex-A72) has.
        Kernel::Neon => unsafe { neon::rows::<BPP>(row, t, v, masks) },
    };
    // The pixels after the last whole block, one at a time.
    for c in masks.iter_mut().skip(done / CHUNK) {
        *c = 0;
    }
    for (i, (px, out)) in row
        .chunks_exact(BPP)
        .zip(v.iter_mut())
        .enumerate()
        .skip(done)
    {
        let (hi, pass) = pixel(px[0], px[1], px[2], t);
        *out = hi;
        if pass {
            if let Some(m) = masks.get_mut(i / CHUNK) {
                *m |= 1 << (i % CHUNK);
            }
        }
    }
    true
}

/// Byte shuffles that gather channel `c` of 16 `bpp`-byte pixels from source
/// register `s` (bytes `16s .. 16s + 16` of the pixels): lanes whose byte lies in
/// another register get 0x80, which makes the shuffle write zero.
#[cfg(any(target_arch = "x86_64", test))]
const fn gather(bpp: usize, c: usize, s: usize) -> [u8; 16] {
    let mut m = [0x80u8; 16];
    let mut j = 0;
    while j < 16 {
        let byte = bpp * j + c;
        if byte >= 16 * s && byte < 16 * s + 16 {
            m[j] = (byte - 16 * s) as u8;
        }
        j += 1;
    }
    m
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{gather, Thresholds, CHUNK};
    use core::arch::x86_64::*;

    /// Shuffles for channel c from register s, for 3- and 4-byte pixels.
    const G3: [[[u8; 16]; 3]; 3] = {
        let mut t = [[[0u8; 16]; 3]; 3];
        let mut c = 0;
        while c < 3 {
            let mut s = 0;
            while s < 3 {
                t[c][s] = gather(3, c, s);
                s += 1;
            }
            c += 1;
        }
        t
    };
    const G4: [[[u8; 16]; 4]; 3] = {
        let mut t = [[[0u8; 16]; 4]; 3];
        let mut c = 0;
        while c < 3 {
            let mut s = 0;
            while s < 4 {
                t[c][s] = gather(4, c, s);
                s += 1;
            }
            c += 1;
        }
        t
    };

    /// 16 bytes from `b[at..at + 16]`.
    #[inline(always)]
    fn load16(b: &[u8], at: usize) -> __m128i {
        let s = &b[at..at + 16];
        // SAFETY: `s` is exactly 16 readable bytes; the load is unaligned.
        unsafe { _mm_loadu_si128(s.as_ptr().cast()) }
    }

    /// The two 128-bit halves as one register (low: pixels 0..16 of the block).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn pair(lo: __m128i, hi: __m128i) -> __m256i {
        _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(lo), hi)
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn table(m: &[u8; 16]) -> __m256i {
        let x = load16(m, 0);
        pair(x, x)
    }

    /// Whole 32-pixel blocks of `row`; returns the pixels done. Callers must know
    /// that the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn rows<const BPP: usize>(
        row: &[u8],
        t: &Thresholds,
        v: &mut [u8],
        masks: &mut [u16],
    ) -> usize {
        const BLOCK: usize = 2 * CHUNK;
        // Shuffle tables for this pixel size: [channel][source register].
        let mut tabs = [[_mm256_setzero_si256(); 4]; 3];
        let regs = BPP;
        for (c, tc) in tabs.iter_mut().enumerate() {
            for (s, ts) in tc.iter_mut().enumerate().take(regs) {
                *ts = if BPP == 3 {
                    table(&G3[c][s])
                } else {
                    table(&G4[c][s])
                };
            }
        }
        let s_lo = _mm256_set1_epi16(t.s_lo_256 as i16);
        let allow = t.allow.map(|a| _mm256_set1_epi8(a as i8));
        let zero = _mm256_setzero_si256();
        let mut done = 0;
        for ((px, vo), mo) in row
            .chunks_exact(BLOCK * BPP)
            .zip(v.chunks_exact_mut(BLOCK))
            .zip(masks.chunks_exact_mut(2))
        {
            // Register s holds bytes 16s.. of pixels 0..16 (low half) and of
            // pixels 16..32 (high half).
            let half = CHUNK * BPP;
            let mut src = [zero; 4];
            for (s, r) in src.iter_mut().enumerate().take(regs) {
                *r = pair(load16(px, 16 * s), load16(px, half + 16 * s));
            }
            let mut ch = [zero; 3];
            for (c, out) in ch.iter_mut().enumerate() {
                let mut acc = zero;
                for (s, r) in src.iter().enumerate().take(regs) {
                    acc = _mm256_or_si256(acc, _mm256_shuffle_epi8(*r, tabs[c][s]));
                }
                *out = acc;
            }
            let [x0, x1, x2] = ch;
            let hi = _mm256_max_epu8(_mm256_max_epu8(x0, x1), x2);
            let lo = _mm256_min_epu8(_mm256_min_epu8(x0, x1), x2);
            let d = _mm256_sub_epi8(hi, lo);
            // d·256 ≥ s_lo·hi in unsigned 16-bit lanes (both sides ≤ 65280).
            let sat_half = |hi16: __m256i, d16: __m256i| {
                let lhs = _mm256_slli_epi16::<8>(d16);
                let rhs = _mm256_mullo_epi16(hi16, s_lo);
                _mm256_cmpeq_epi16(_mm256_max_epu16(lhs, rhs), lhs)
            };
            let sat = _mm256_packs_epi16(
                sat_half(
                    _mm256_unpacklo_epi8(hi, zero),
                    _mm256_unpacklo_epi8(d, zero),
                ),
                sat_half(
                    _mm256_unpackhi_epi8(hi, zero),
                    _mm256_unpackhi_epi8(d, zero),
                ),
            );
            let sector = _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_and_si256(_mm256_cmpeq_epi8(x0, hi), allow[0]),
                    _mm256_and_si256(_mm256_cmpeq_epi8(x1, hi), allow[1]),
                ),
                _mm256_and_si256(_mm256_cmpeq_epi8(x2, hi), allow[2]),
            );
            let bits = _mm256_movemask_epi8(_mm256_and_si256(sat, sector)) as u32;
            mo[0] = bits as u16;
            mo[1] = (bits >> 16) as u16;
            // SAFETY: `vo` is exactly 32 writable bytes; the store is unaligned.
            unsafe { _mm256_storeu_si256(vo.as_mut_ptr().cast(), hi) };
            done += BLOCK;
        }
        done
    }
}

#[cfg(target_arch = "aarch64")]
mod neon {
    use super::{Thresholds, CHUNK};
    use core::arch::aarch64::*;

    /// Whole 16-pixel blocks of `row`; returns the pixels done.
    #[target_feature(enable = "neon")]
    pub(super) fn rows<const BPP: usize>(
        row: &[u8],
        t: &Thresholds,
        v: &mut [u8],
        masks: &mut [u16],
    ) -> usize {
        let allow = t.allow.map(|a| vdupq_n_u8(a));
        let weights: [u8; 16] = [1, 2, 4, 8, 16, 32, 64, 128, 1, 2, 4, 8, 16, 32, 64, 128];
        // SAFETY: `weights` is 16 readable bytes.
        let weights = unsafe { vld1q_u8(weights.as_ptr()) };
        let mut done = 0;
        for ((px, vo), mo) in row
            .chunks_exact(CHUNK * BPP)
            .zip(v.chunks_exact_mut(CHUNK))
            .zip(masks.iter_mut())
        {
            let (x0, x1, x2) = if BPP == 3 {
                // SAFETY: `px` is exactly 48 readable bytes, what vld3q reads.
                let c = unsafe { vld3q_u8(px.as_ptr()) };
                (c.0, c.1, c.2)
            } else {
                // SAFETY: `px` is exactly 64 readable bytes, what vld4q reads.
                let c = unsafe { vld4q_u8(px.as_ptr()) };
                (c.0, c.1, c.2)
            };
            let hi = vmaxq_u8(vmaxq_u8(x0, x1), x2);
            let lo = vminq_u8(vminq_u8(x0, x1), x2);
            let d = vsubq_u8(hi, lo);
            // d·256 ≥ s_lo·hi in 16-bit lanes.
            let s_lo = t.s_lo_256;
            let sat_lo = vcgeq_u16(
                vshll_n_u8::<8>(vget_low_u8(d)),
                vmulq_n_u16(vmovl_u8(vget_low_u8(hi)), s_lo),
            );
            let sat_hi = vcgeq_u16(
                vshll_high_n_u8::<8>(d),
                vmulq_n_u16(vmovl_high_u8(hi), s_lo),
            );
            let sat = vcombine_u8(vmovn_u16(sat_lo), vmovn_u16(sat_hi));
            let sector = vorrq_u8(
                vorrq_u8(
                    vandq_u8(vceqq_u8(x0, hi), allow[0]),
                    vandq_u8(vceqq_u8(x1, hi), allow[1]),
                ),
                vandq_u8(vceqq_u8(x2, hi), allow[2]),
            );
            let bits = vandq_u8(vandq_u8(sat, sector), weights);
            *mo = u16::from(vaddv_u8(vget_low_u8(bits)))
                | (u16::from(vaddv_u8(vget_high_u8(bits))) << 8);
            // SAFETY: `vo` is exactly 16 writable bytes.
            unsafe { vst1q_u8(vo.as_mut_ptr(), hi) };
            done += CHUNK;
        }
        done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = s;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                let b = (z ^ (z >> 31)) as u8;
                // Many ties and extremes, where sector and saturation edges lie.
                match b % 8 {
                    0 => 0,
                    1 => 255,
                    2 => 128,
                    _ => b,
                }
            })
            .collect()
    }

    fn reference<const BPP: usize>(row: &[u8], t: &Thresholds) -> (Vec<u8>, Vec<u16>) {
        let n = row.len() / BPP;
        let mut v = vec![0; n];
        let mut m = vec![0u16; n.div_ceil(CHUNK)];
        for (i, px) in row.chunks_exact(BPP).enumerate() {
            let (hi, pass) = pixel(px[0], px[1], px[2], t);
            v[i] = hi;
            if pass {
                m[i / CHUNK] |= 1 << (i % CHUNK);
            }
        }
        (v, m)
    }

    fn check<const BPP: usize>() {
        for kernel in Kernel::available() {
            if kernel == Kernel::Portable {
                continue;
            }
            for (k, n) in [0usize, 1, 15, 16, 17, 31, 32, 33, 100, 1280]
                .iter()
                .enumerate()
            {
                let row = bytes(n * BPP, k as u64 + 1);
                for s_lo_256 in [0u16, 1, 50, 102, 200, 255, 256] {
                    for a in 0..8u8 {
                        let allow = [0, 1, 2].map(|b| if a >> b & 1 == 1 { 0xFF } else { 0 });
                        let t = Thresholds { s_lo_256, allow };
                        let mut v = vec![0xAA; *n];
                        let mut m = vec![0xAAAA; n.div_ceil(CHUNK)];
                        assert!(classify_row::<BPP>(kernel, &row, &t, &mut v, &mut m));
                        let want = reference::<BPP>(&row, &t);
                        assert_eq!((v, m), want, "{kernel:?} n={n} s={s_lo_256} a={a}");
                    }
                }
            }
        }
    }

    #[test]
    fn kernels_equal_scalar_reference_rgb() {
        check::<3>();
    }

    #[test]
    fn kernels_equal_scalar_reference_rgba() {
        check::<4>();
    }

    #[test]
    fn gather_tables_pick_each_byte_once() {
        for bpp in [3, 4] {
            for c in 0..3 {
                let mut seen = [0; 16];
                for s in 0..bpp {
                    for (j, &b) in gather(bpp, c, s).iter().enumerate() {
                        if b != 0x80 {
                            assert_eq!(16 * s + b as usize, bpp * j + c);
                            seen[j] += 1;
                        }
                    }
                }
                assert_eq!(seen, [1; 16], "bpp {bpp} channel {c}");
            }
        }
    }

    #[test]
    fn portable_and_mismatched_sizes_are_refused() {
        let t = Thresholds {
            s_lo_256: 0,
            allow: [0xFF; 3],
        };
        let row = [0u8; 48];
        assert!(!classify_row::<3>(
            Kernel::Portable,
            &row,
            &t,
            &mut [0; 16],
            &mut [0; 1]
        ));
        assert!(!classify_row::<3>(
            Kernel::best(),
            &row,
            &t,
            &mut [0; 15],
            &mut [0; 1]
        ));
    }
}
