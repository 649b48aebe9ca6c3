//! The NEON kernel: 16 pixels a step from structure loads, the exact test in
//! 32-bit lanes.

use super::{exact_params, ChunkOut, ExactParams, Thresholds, CHUNK, K60};
use crate::gamut::ChromaTest;
use core::arch::aarch64::*;

/// Lanes `4j .. 4j + 4` of `x` as 32-bit integers.
#[inline]
#[target_feature(enable = "neon")]
fn widen(x: uint8x16_t, j: usize) -> int32x4_t {
    let h = if j < 2 {
        vmovl_u8(vget_low_u8(x))
    } else {
        vmovl_high_u8(x)
    };
    let q = if j.is_multiple_of(2) {
        vmovl_u16(vget_low_u16(h))
    } else {
        vmovl_high_u16(h)
    };
    vreinterpretq_s32_u32(q)
}

/// One gamut's exact test, the lane form of `ChromaTest::accepts_fast`.
#[inline]
#[target_feature(enable = "neon")]
fn exact4(r: int32x4_t, g: int32x4_t, b: int32x4_t, p: &ExactParams) -> uint32x4_t {
    let zero = vdupq_n_s32(0);
    let max = vmaxq_s32(vmaxq_s32(r, g), b);
    let min = vminq_s32(vminq_s32(r, g), b);
    let d = vsubq_s32(max, min);
    let ds = vshlq_n_s32::<16>(d);
    let lo_s = vmulq_n_s32(max, p.s_lo);
    let hi_s = vmulq_n_s32(max, p.s_hi);
    let mut bad = vorrq_u32(vcgtq_s32(lo_s, ds), vcgtq_s32(ds, hi_s));
    if p.s_lo > 0 {
        bad = vorrq_u32(bad, vceqq_s32(max, zero));
    }
    let is_r = vceqq_s32(max, r);
    let is_g = vbicq_u32(vceqq_s32(max, g), is_r);
    let o = vbslq_s32(
        is_r,
        vsubq_s32(g, b),
        vbslq_s32(is_g, vsubq_s32(b, r), vsubq_s32(r, g)),
    );
    let kd = vmulq_n_s32(d, K60);
    let kd2 = vshlq_n_s32::<1>(kd);
    let kd4 = vshlq_n_s32::<2>(kd);
    let base = vbslq_s32(is_r, zero, vbslq_s32(is_g, kd2, kd4));
    let h = vaddq_s32(base, vmulq_n_s32(o, K60));
    let wrap = vandq_s32(
        vreinterpretq_s32_u32(vcltq_s32(h, zero)),
        vaddq_s32(kd2, kd4),
    );
    let hd = vaddq_s32(h, wrap);
    let lo = vmulq_n_s32(d, p.h_lo);
    let hi = vmulq_n_s32(d, p.h_hi);
    let not_above = vcgtq_s32(lo, hd);
    let not_below = vcgtq_s32(hd, hi);
    let hue_bad = if p.wraps {
        vandq_u32(not_above, not_below)
    } else {
        vorrq_u32(not_above, not_below)
    };
    vmvnq_u32(vorrq_u32(bad, hue_bad))
}

/// The first three bytes of each of the 16 pixels of `px`, `BPP` bytes a
/// pixel (3 or 4), as three registers: one structure load.
#[inline]
#[target_feature(enable = "neon")]
fn channels<const BPP: usize>(px: &[u8]) -> (uint8x16_t, uint8x16_t, uint8x16_t) {
    if BPP == 3 {
        let px = &px[..48];
        // SAFETY: `px` is exactly 48 readable bytes, what vld3q reads.
        let c = unsafe { vld3q_u8(px.as_ptr()) };
        (c.0, c.1, c.2)
    } else {
        let px = &px[..64];
        // SAFETY: `px` is exactly 64 readable bytes, what vld4q reads.
        let c = unsafe { vld4q_u8(px.as_ptr()) };
        (c.0, c.1, c.2)
    }
}

/// Each pixel's value, the largest of its colour bytes, into `v` for the
/// whole 16-pixel blocks of `row`; returns the pixels done (the value
/// histogram's pass over the pixels no gamut test needs).
#[target_feature(enable = "neon")]
pub(super) fn values<const BPP: usize>(row: &[u8], v: &mut [u8]) -> usize {
    let mut done = 0;
    for (px, vo) in row.chunks_exact(CHUNK * BPP).zip(v.chunks_exact_mut(CHUNK)) {
        let (x0, x1, x2) = channels::<BPP>(px);
        let hi = vmaxq_u8(vmaxq_u8(x0, x1), x2);
        // SAFETY: `vo` is exactly 16 writable bytes.
        unsafe { vst1q_u8(vo.as_mut_ptr(), hi) };
        done += CHUNK;
    }
    done
}

/// Whole 16-pixel blocks of `row`; returns the pixels done.
#[target_feature(enable = "neon")]
pub(super) fn rows<const BPP: usize, const R: usize>(
    row: &[u8],
    t: &Thresholds,
    tests: &[ChromaTest],
    v: &mut [u8],
    exact: &mut [ChunkOut],
    busy: &mut [u64],
) -> usize {
    let params = exact_params(tests);
    let params = params.get(..tests.len()).unwrap_or(&[]);
    let allow = t.allow.map(|a| vdupq_n_u8(a));
    let v_min = vdupq_n_u8(t.v_min);
    let weights: [u8; 16] = [1, 2, 4, 8, 16, 32, 64, 128, 1, 2, 4, 8, 16, 32, 64, 128];
    // SAFETY: `weights` is 16 readable bytes.
    let weights = unsafe { vld1q_u8(weights.as_ptr()) };
    let lane_bits: [u32; 4] = [1, 2, 4, 8];
    // SAFETY: `lane_bits` is 4 readable u32.
    let lane_bits = unsafe { vld1q_u32(lane_bits.as_ptr()) };
    let mut done = 0;
    // Busy bits of the 64 chunks of the current word.
    let mut word = 0u64;
    for (c, ((px, vo), eo)) in row
        .chunks_exact(CHUNK * BPP)
        .zip(v.chunks_exact_mut(CHUNK))
        .zip(exact.iter_mut())
        .enumerate()
    {
        let (x0, x1, x2) = channels::<BPP>(px);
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
        let sat_ok = vcombine_u8(vmovn_u16(sat_lo), vmovn_u16(sat_hi));
        let sector = vorrq_u8(
            vorrq_u8(
                vandq_u8(vceqq_u8(x0, hi), allow[0]),
                vandq_u8(vceqq_u8(x1, hi), allow[1]),
            ),
            vandq_u8(vceqq_u8(x2, hi), allow[2]),
        );
        // hi ≥ v_min: the pixels no value interval can take go no further.
        let bright = vcgeq_u8(hi, v_min);
        let fb = vandq_u8(vandq_u8(vandq_u8(sat_ok, sector), bright), weights);
        let flagged =
            u16::from(vaddv_u8(vget_low_u8(fb))) | (u16::from(vaddv_u8(vget_high_u8(fb))) << 8);
        // SAFETY: `vo` is exactly 16 writable bytes.
        unsafe { vst1q_u8(vo.as_mut_ptr(), hi) };
        if flagged != 0 {
            *eo = ChunkOut::EMPTY;
            let (r8, b8) = if R == 0 { (x0, x2) } else { (x2, x0) };
            for j in 0..4 {
                if (flagged >> (4 * j)) & 0xF == 0 {
                    continue;
                }
                let (r, g, b) = (widen(r8, j), widen(x1, j), widen(b8, j));
                for (e, p) in eo.exact.iter_mut().zip(params) {
                    let m = vaddvq_u32(vandq_u32(exact4(r, g, b, p), lane_bits)) as u16;
                    *e |= m << (4 * j);
                }
            }
            for e in eo.exact.iter_mut() {
                *e &= flagged;
            }
            let union = eo.union();
            if union != 0 {
                // The value range of the passing pixels: their lanes by the
                // same bit weights the flags were summed with.
                let bytes = vcombine_u8(vdup_n_u8(union as u8), vdup_n_u8((union >> 8) as u8));
                let sel = vtstq_u8(bytes, weights);
                eo.vmin = vminvq_u8(vorrq_u8(hi, vmvnq_u8(sel)));
                eo.vmax = vmaxvq_u8(vandq_u8(hi, sel));
                word |= 1 << (c % 64);
            }
        }
        if c % 64 == 63 {
            if let Some(w) = busy.get_mut(c / 64) {
                *w = word;
            }
            word = 0;
        }
        done += CHUNK;
    }
    if let Some(w) = busy.get_mut(done / CHUNK / 64) {
        // The last, partly filled word (or the word after the last: 0).
        *w |= word;
    }
    done
}
