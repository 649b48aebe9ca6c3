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
use crate::runs::{Runs, Window};
use crate::simd::{self, FULL_TURN, HUE_CODES};

/// The hue range `h_lo..=h_hi` (1/16 degree, which may wrap through 0°) as
/// [`simd::hue_code`] takes it: its first hue in `0..FULL_TURN` and its span
/// (a whole turn for an empty difference).
fn hue_range(h_lo: i32, h_hi: i32) -> (i32, i32) {
    let span = match (h_hi - h_lo).rem_euclid(FULL_TURN) {
        0 => FULL_TURN,
        s => s,
    };
    (h_lo.rem_euclid(FULL_TURN), span)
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
        let Some(cand) = self.cands.get_mut(g) else {
            return;
        };
        if cand.h_win != Some(*win) {
            // The range as the gamut's own test keeps it.
            let range = self.tests.get(g).map_or((0, FULL_TURN), |t| {
                let (h_lo, h_hi, _, _, _) = t.parts();
                hue_range(h_lo, h_hi)
            });
            let kernel = self.kernel;
            fill_codes(frame, &cand.runs, win, &mut cand.h, |px, out| {
                simd::push_hue_codes(kernel, px, range, out);
            });
            cand.h_win = Some(*win);
        }
        let cand = &*cand;
        let (lo, hi) = (window.0, window.1.min(HUE_CODES));
        cut_by_code(&cand.runs, &cand.h, win, out, lo..=hi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gamut::HUE_SCALE;

    /// `hue_code` gives the reference code for every colour in a wrapping range
    /// (the red gamut's form), and on a grid of every third level in a plain and
    /// a whole-turn range and ranges of one step. Every colour of every range
    /// was checked once; the grid keeps the test short under emulation.
    #[test]
    fn hue_code_equals_the_integer_reference_for_every_colour() {
        /// Channel levels of the grid: every third, and the top.
        const GRID_STEP: usize = 3;
        let every: Vec<u8> = (0..=255).collect();
        let grid: Vec<u8> = (0..=255).step_by(GRID_STEP).chain([255]).collect();
        let ranges = [
            ((350 * HUE_SCALE, 30 * HUE_SCALE), &every),
            ((100 * HUE_SCALE, 140 * HUE_SCALE + 7), &grid),
            ((0, 0), &grid),
            ((5759, 0), &grid),
            ((3, 4), &grid),
        ];
        for ((h_lo, h_hi), levels) in ranges {
            let range = hue_range(h_lo, h_hi);
            for &r in levels {
                for &g in levels {
                    for &b in levels {
                        let want = reference_code(r, g, b, h_lo, h_hi);
                        assert_eq!(
                            simd::hue_code(&[r, g, b], range),
                            want,
                            "{r} {g} {b} {h_lo}..{h_hi}"
                        );
                    }
                }
            }
        }
    }

    /// The hexcone hue in 1/16 degree with the modulo and a division: the
    /// integer form `hue_code` stands for.
    fn reference_hue(r: u8, g: u8, b: u8) -> i32 {
        let (ri, gi, bi) = (i32::from(r), i32::from(g), i32::from(b));
        let max = ri.max(gi).max(bi);
        let d = max - ri.min(gi).min(bi);
        let k = 60 * HUE_SCALE;
        if d == 0 {
            0
        } else if max == ri {
            k * (gi - bi) / d
        } else if max == gi {
            2 * k + k * (bi - ri) / d
        } else {
            4 * k + k * (ri - gi) / d
        }
        .rem_euclid(FULL_TURN)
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
                    let got = reference_hue(r, g, b);
                    if s == 0.0 {
                        assert_eq!(got, 0);
                        continue;
                    }
                    let want = h * 16.0;
                    let got = f64::from(got);
                    let diff = (got - want).abs().min(5760.0 - (got - want).abs());
                    assert!(diff <= TOL_16, "{r} {g} {b}: {got} vs {want}");
                }
            }
        }
    }

    /// The code by the integer hue and a division: the form `hue_code`
    /// stands for.
    fn reference_code(r: u8, g: u8, b: u8, h_lo: i32, h_hi: i32) -> u8 {
        let h = reference_hue(r, g, b);
        let span = match (h_hi - h_lo).rem_euclid(FULL_TURN) {
            0 => FULL_TURN,
            s => s,
        };
        let t = (h - h_lo.rem_euclid(FULL_TURN)).rem_euclid(FULL_TURN);
        if t <= span {
            (t * i32::from(HUE_CODES) / span) as u8
        } else {
            simd::HUE_OUTSIDE
        }
    }

    /// `cut_hue` keeps exactly the candidates whose reference code lies in the
    /// window, on rows of mixed texture wider than one 64-pixel mask, in whole
    /// and partial windows of the frame, for a wrapping, a plain and a
    /// whole-turn hue range.
    #[test]
    fn hue_cut_equals_pixel_reference() {
        use crate::gamut::{ChromaTest, Gamut, Preset};
        let gamuts = [
            Gamut::preset(Preset::Red),
            Gamut::preset(Preset::Green),
            Gamut::new((0.0, 360.0), (0.2, 1.0), (0.0, 1.0)).unwrap(),
        ];
        let tests: Vec<ChromaTest> = gamuts.iter().map(Gamut::chroma_test).collect();
        let (w, h) = (700u32, 12u32);
        let rgb = super::super::tests::mixed(w, h, 7);
        let frame = Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap();
        let mut cl = Classifier::new(&tests);
        cl.reserve(w, h, 1);
        let mut classified = cl
            .scan_window(&frame, 1, 0..h, 0..w, true)
            .resolve(&[Some((0, 255)); 3]);
        let windows = [
            Window::whole(w, h),
            Window {
                x0: 3,
                y0: 2,
                x1: 650,
                y1: 11,
            },
        ];
        for (g, test) in tests.iter().enumerate() {
            let (h_lo, h_hi, _, _, _) = test.parts();
            for win in &windows {
                for window in [(0u8, 85u8), (42, 127), (169, 254), (0, 254)] {
                    let mut runs = Runs::default();
                    classified.cut_hue(g, window, win, &mut runs);
                    for y in 0..h {
                        let mut want = vec![false; w as usize];
                        if (win.y0..win.y1).contains(&y) {
                            for x in win.x0..win.x1 {
                                let [r, gg, b] = frame.rgb_at(x, y).unwrap();
                                let c = reference_code(r, gg, b, h_lo, h_hi);
                                want[x as usize] =
                                    test.accepts(r, gg, b) && (window.0..=window.1).contains(&c);
                            }
                        }
                        let got = super::super::tests::row_mask(&runs, y, w);
                        assert!(got == want, "gamut {g} {window:?} {win:?} row {y}");
                    }
                }
            }
        }
    }
}
