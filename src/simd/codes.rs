//! Hue codes of a run of candidate pixels, for the hue windows' re-cut (see
//! `classify::hue`): one byte a pixel, its place in a gamut's hue range. The
//! code is written without branches or look-ups, so that a run becomes vector
//! code; on x86-64 the same loop is compiled a second time for AVX2 and chosen
//! at run time, since the baseline's SSE2 leaves most of it scalar.

use super::Kernel;

/// Hue code of a pixel outside the range (in no window).
pub(crate) const HUE_OUTSIDE: u8 = 255;
/// Hue codes across the range: `0..=HUE_CODES`.
pub(crate) const HUE_CODES: u8 = 254;
/// 60° in 1/16 degree, the unit of the hue ranges.
const SECTOR: i32 = 60 * crate::gamut::HUE_SCALE;
/// A full turn likewise.
pub(crate) const FULL_TURN: i32 = 6 * SECTOR;

/// A pixel's place in the hue range `(lo, span)` (its start in `0..FULL_TURN`
/// and its length, both in 1/16 degree, the span a whole turn at most):
/// `t · 254 / span`, `t` the hexcone hue past `lo` (rounded toward zero in its
/// sector), or [`HUE_OUTSIDE`] past the range's end.
///
/// The sector is picked by selects and the two divisions are done in `f32`,
/// where they are exact: each numerator is an integer below 2^24 (960 · 255
/// and 5760 · 254), which `f32` holds exactly; a quotient that is not an
/// integer lies at least 1/255 (or 1/5760) from one, far more than half a unit
/// in the last place of a quotient below 1024 (2^-15), so truncating the
/// rounded quotient gives the integer one. The tests compare every colour with
/// the integer form.
#[inline(always)]
pub(crate) fn hue_code(c: &[u8; 3], (lo, span): (i32, i32)) -> u8 {
    let (r, g, b) = (i32::from(c[0]), i32::from(c[1]), i32::from(c[2]));
    let max = r.max(g).max(b);
    let d = max - r.min(g).min(b);
    let is_r = max == r;
    let is_g = !is_r & (max == g);
    let start = if is_r {
        0
    } else if is_g {
        2 * SECTOR
    } else {
        4 * SECTOR
    };
    let diff = if is_r {
        g - b
    } else if is_g {
        b - r
    } else {
        r - g
    };
    // A grey pixel (d = 0) has r = max and no difference: hue 0.
    let q = (SECTOR * diff) as f32 / d.max(1) as f32;
    // SAFETY: |q| ≤ 960 · 255, finite and far inside i32. (`as` would check
    // for NaN and saturate, lane by lane, which kept the loop scalar.)
    let h = start + unsafe { q.to_int_unchecked::<i32>() };
    // h lies in [-60°, 300°] and lo in [0, 360°): a turn added to a negative
    // value puts each in range, as `rem_euclid` would, in one add.
    let h = h + (FULL_TURN & (h >> 31));
    let t = h - lo;
    let t = t + (FULL_TURN & (t >> 31));
    let code = (t * i32::from(HUE_CODES)) as f32 / span.max(1) as f32;
    // SAFETY: 0 ≤ t < 2 · FULL_TURN and span ≥ 1, so the quotient is finite and
    // below 2^22.
    let code = unsafe { code.to_int_unchecked::<i32>() };
    if t <= span {
        code as u8
    } else {
        HUE_OUTSIDE
    }
}

/// Appends the [`hue_code`] of each of `px` to `out`, with `kernel`'s
/// instructions.
pub(crate) fn push_hue_codes(kernel: Kernel, px: &[[u8; 3]], range: (i32, i32), out: &mut Vec<u8>) {
    match kernel {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2(super::Probed(())) => {
            // SAFETY: `Probed` is made only by `Kernel::best` after the CPU
            // reported AVX2, the only feature the function is compiled for.
            unsafe { push_avx2(px, range, out) }
        }
        _ => push(px, range, out),
    }
}

/// A plain loop over a slice, written so that nothing in it is a call: an
/// iterator adapter's `fold` was left out of line, compiled for the baseline.
#[inline(always)]
fn push(px: &[[u8; 3]], range: (i32, i32), out: &mut Vec<u8>) {
    let start = out.len();
    // Within the room `Classifier::reserve` made (a code a pixel).
    out.resize(start.saturating_add(px.len()), 0);
    if let Some(dst) = out.get_mut(start..) {
        for (o, c) in dst.iter_mut().zip(px) {
            *o = hue_code(c, range);
        }
    }
}

/// [`push`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn push_avx2(px: &[[u8; 3]], range: (i32, i32), out: &mut Vec<u8>) {
    push(px, range, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kernel's codes equal the scalar ones, for colours spread over the
    /// whole cube (in runs of every length up to 70, so that vector bodies and
    /// their tails both run), in a wrapping, a whole-turn and a one-step range.
    #[test]
    fn kernels_code_as_the_scalar_form() {
        // Every seventh colour in order (the scalar form's exactness is checked
        // on every colour in `classify::hue`).
        const STRIDE: usize = 7;
        let colours: Vec<[u8; 3]> = (0..1u32 << 24)
            .step_by(STRIDE)
            .map(|v| [(v >> 16) as u8, (v >> 8) as u8, v as u8])
            .collect();
        for range in [(350 * 16, 40 * 16), (0, FULL_TURN), (17, 1)] {
            let want: Vec<u8> = colours.iter().map(|c| hue_code(c, range)).collect();
            for kernel in Kernel::available() {
                let mut got = Vec::with_capacity(colours.len());
                let mut at = 0;
                let mut len = 0;
                while at < colours.len() {
                    let end = (at + len).min(colours.len());
                    push_hue_codes(kernel, &colours[at..end], range, &mut got);
                    at = end;
                    len = (len + 1) % 71;
                }
                assert!(got == want, "{kernel:?} {range:?}");
            }
        }
    }
}
