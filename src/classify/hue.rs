//! Re-cutting a gamut's candidate pixels to a narrower window of its hue range.
//!
//! A marker that touches a region of similar hue (an orange-red object, red-brown
//! soil, skin) merges with it into one blob, and no saturation floor parts them
//! when the region is as saturated as the marker. Their hues still differ by a
//! few degrees, so a window narrower than the gamut, slid across it, keeps the
//! markers in one place and leaves most of the region out. Like the saturations
//! of [`Classified::cut`], each candidate's place in the hue range is read from
//! the frame once a frame, so that every window re-cuts without reading it again.

use super::resolve::cut_by_code;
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
    // 60° a sector; |the channel difference| ≤ d, so each term stays below 2^16.
    let k = 60 * HUE_SCALE;
    let h = if max == r {
        k * (g - b) / d
    } else if max == g {
        2 * k + k * (b - r) / d
    } else {
        4 * k + k * (r - g) / d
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
            cand.h.clear();
            let h = &mut cand.h;
            win.for_each_run(&cand.runs, |y, run| {
                let len = (run.x1 - run.x0) as usize;
                frame.for_rgb_pieces(y, run.x0, len, |piece| {
                    h.extend(piece.iter().map(|c| {
                        let t = (hue_16(c[0], c[1], c[2]) - lo).rem_euclid(FULL_TURN);
                        if t <= span {
                            // t ≤ span ≤ 5760: the product fits in i32, the
                            // quotient in 0..=254.
                            (t * i32::from(HUE_CODES) / span) as u8
                        } else {
                            OUTSIDE
                        }
                    }));
                });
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
