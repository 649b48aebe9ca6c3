//! The scalar reference every kernel is checked against: one pixel's prefilter
//! and exact test, and the saturation in 1/255 by reciprocal.

use super::Thresholds;
use crate::gamut::{ChromaTest, MAX_GAMUTS};

/// The scalar reference: the value of one pixel (colour bytes `x0, x1, x2`) and
/// whether it passes the prefilter: value at least `v_min`, saturation at least
/// the floor, and its largest channel one the gamut's hue range may have.
#[inline(always)]
pub(crate) fn pixel(x0: u8, x1: u8, x2: u8, t: &Thresholds) -> (u8, bool) {
    let hi = x0.max(x1).max(x2);
    let lo = x0.min(x1).min(x2);
    let sat = u16::from(hi - lo) * 256 >= t.s_lo_256 * u16::from(hi);
    let sector = (x0 == hi && t.allow[0] != 0)
        || (x1 == hi && t.allow[1] != 0)
        || (x2 == hi && t.allow[2] != 0);
    (hi, sat && sector && hi >= t.v_min)
}

/// `⌈2^32 / v⌉` for v in 1..=255 (0 for 0): `(n · RECIPROCAL[v]) >> 32` is
/// `⌊n / v⌋` exactly for every n < 2^16, since the rounding error n·(v − 2^32 mod v)
/// / (v·2^32) stays below 1/v.
pub(crate) const RECIPROCAL: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut v = 1;
    while v < 256 {
        t[v] = (1u64 << 32).div_ceil(v as u64);
        v += 1;
    }
    t
};

/// Saturation `(max − min)/max` in 1/255, rounded down (0 for black), by
/// reciprocal rather than division.
#[inline(always)]
pub(crate) fn saturation_255(hi: u8, lo: u8) -> u8 {
    let recip = RECIPROCAL.get(usize::from(hi)).copied().unwrap_or(0);
    ((u64::from(hi - lo) * 255 * recip) >> 32) as u8
}

/// The scalar reference of the exact stage: for a pixel the prefilter let through
/// (true `r, g, b`), bit g set when gamut g accepts it.
#[inline(always)]
pub(crate) fn exact_pixel(r: u8, g: u8, b: u8, tests: &[ChromaTest]) -> u8 {
    let mut bits = 0u8;
    for (k, t) in tests.iter().enumerate().take(MAX_GAMUTS) {
        bits |= u8::from(t.accepts_fast(r, g, b)) << k;
    }
    bits
}
