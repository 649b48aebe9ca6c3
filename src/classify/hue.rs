//! Re-cutting a gamut's candidate pixels to a narrower window of its hue range.
//!
//! A marker that touches a region of similar hue (an orange-red object, red-brown
//! soil, skin) merges with it into one blob, and no saturation floor parts them
//! when the region is as saturated as the marker. Their hues still differ by a
//! few degrees, so a window narrower than the gamut, slid across it, keeps the
//! markers in one place and leaves most of the region out. Like the saturations
//! of [`Classified::cut`], each candidate's place in the hue range is read from
//! the frame once a frame, so that every window re-cuts without reading it again.

use super::resolve::{cut_by_code, fill_codes};
use super::{Classified, Classifier};
use crate::frame::Frame;
use crate::gamut::HUE_SCALE;
use crate::runs::{Runs, Window};

/// Hue code of a candidate outside the gamut's hue range (in no window).
const OUTSIDE: u8 = 255;
/// Hue codes across the gamut's hue range: `0..=HUE_CODES`.
const HUE_CODES: u8 = 254;
/// A full turn in 1/[`HUE_SCALE`] degree.
const FULL_TURN: i32 = 360 * HUE_SCALE;

/// Bits of the fixed-point reciprocals that replace the per-pixel divisions.
const RECIP_BITS: u32 = 40;

/// `⌈2^40 / v⌉` for v in 1..=255 (0 for 0): `(n · RECIP_40[v]) >> 40` is `⌊n / v⌋`
/// exactly for every n < 2^18 (the rounding error stays below n / 2^40 < 2^-22,
/// less than the 1/v a quotient's fraction keeps from the next integer).
const RECIP_40: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut v = 1;
    while v < 256 {
        t[v] = (1u64 << RECIP_BITS).div_ceil(v as u64);
        v += 1;
    }
    t
};

/// `n / d` rounded toward zero, as Rust's `/`, for |n| < 2^18 and d in 1..=255, by
/// reciprocal: an integer division costs tens of cycles and the hue codes take two
/// a candidate pixel.
#[inline(always)]
fn div_small(n: i32, d: i32) -> i32 {
    let m = RECIP_40
        .get(d.unsigned_abs() as usize)
        .copied()
        .unwrap_or(0);
    let q = ((u64::from(n.unsigned_abs()) * m) >> RECIP_BITS) as i32;
    if n < 0 {
        -q
    } else {
        q
    }
}

/// Hexcone hue in 1/[`HUE_SCALE`] degree (0 for grey), rounded toward zero in the
/// sector: the integer form of `gamut::rgb_to_hsv`'s hue, so that a frame's
/// candidates cost no float work.
fn hue_16(r: u8, g: u8, b: u8) -> i32 {
    let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
    let max = r.max(g).max(b);
    let d = max - r.min(g).min(b);
    if d == 0 {
        return 0;
    }
    // 60° a sector; |the channel difference| ≤ d ≤ 255, so each numerator stays
    // below 960 · 255 < 2^18.
    let k = 60 * HUE_SCALE;
    let h = if max == r {
        div_small(k * (g - b), d)
    } else if max == g {
        2 * k + div_small(k * (b - r), d)
    } else {
        4 * k + div_small(k * (r - g), d)
    };
    h.rem_euclid(FULL_TURN)
}

impl Classified<'_> {
    /// Cuts gamut `g`'s candidate runs inside `win` to the pixels whose hue code
    /// lies in `window` (inclusive, in 1/[`HUE_CODES`] of the gamut's hue range,
    /// which may wrap through 0°), into `out`.
    pub(crate) fn cut_hue(&mut self, g: usize, window: (u8, u8), win: &Window, out: &mut Runs) {
        self.cl.cut_hue(self.frame, g, window, win, out);
    }
}

impl Classifier {
    /// [`Classified::cut_hue`]; `frame` is the frame the pass read.
    fn cut_hue(&mut self, frame: &Frame, g: usize, window: (u8, u8), win: &Window, out: &mut Runs) {
        out.runs.clear();
        out.row_end.clear();
        let (Some(cand), Some(test)) = (self.cands.get_mut(g), self.tests.get(g)) else {
            return;
        };
        if cand.h_win != Some(*win) {
            // The range as the gamut's own test keeps it, in 1/16°.
            let (h_lo, h_hi, _, _, _) = test.parts();
            let lo = h_lo.rem_euclid(FULL_TURN);
            let span = match (h_hi - h_lo).rem_euclid(FULL_TURN) {
                0 => FULL_TURN,
                s => s,
            };
            // t · 254 / span by reciprocal, like the hue: t · 254 < 2^21, so
            // `⌈2^40 / span⌉` is exact (error below 2^-19 < 1/span).
            let span_recip = (1u64 << RECIP_BITS).div_ceil(span.unsigned_abs().into());
            fill_codes(frame, &cand.runs, win, &mut cand.h, |c| {
                let t = (hue_16(c[0], c[1], c[2]) - lo).rem_euclid(FULL_TURN);
                if t <= span {
                    // 0 ≤ t ≤ span ≤ 5760: the quotient is in 0..=254.
                    let n = u64::from(t.unsigned_abs()) * u64::from(HUE_CODES);
                    ((n * span_recip) >> RECIP_BITS) as u8
                } else {
                    OUTSIDE
                }
            });
            cand.h_win = Some(*win);
        }
        let cand = &*cand;
        let (lo, hi) = (window.0, window.1.min(HUE_CODES));
        cut_by_code(&cand.runs, &cand.h, win, out, |c| (lo..=hi).contains(&c));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reciprocal_division_is_exact() {
        // Every numerator the hue and its code can meet, against Rust's
        // division: 960 · diff over d with |diff| ≤ d, and t · 254 over span
        // for every t ≤ span.
        let k = 60 * HUE_SCALE;
        for d in 1..=255 {
            for diff in -d..=d {
                let n = k * diff;
                assert_eq!(div_small(n, d), n / d, "{n} / {d}");
            }
        }
        for span in 1..=FULL_TURN {
            let recip = (1u64 << RECIP_BITS).div_ceil(span as u64);
            for t in 0..=span {
                let n = t as u64 * u64::from(HUE_CODES);
                assert_eq!((n * recip) >> RECIP_BITS, n / span as u64, "{t} / {span}");
            }
        }
    }

    #[test]
    fn integer_hue_follows_the_float_hue() {
        // The sector's division rounds toward zero: within one 1/16° step of the
        // float hue.
        const TOL_16: f64 = 1.0;
        for r in (0..=255u8).step_by(5) {
            for g in (0..=255u8).step_by(7) {
                for b in (0..=255u8).step_by(11) {
                    let (h, s, _) = crate::gamut::rgb_to_hsv(r, g, b);
                    if s == 0.0 {
                        assert_eq!(hue_16(r, g, b), 0);
                        continue;
                    }
                    let want = h * 16.0;
                    let got = f64::from(hue_16(r, g, b));
                    let diff = (got - want).abs().min(5760.0 - (got - want).abs());
                    assert!(diff <= TOL_16, "{r} {g} {b}: {got} vs {want}");
                }
            }
        }
    }
}
