//! Sub-pixel marker centres: a weighted centroid around each matched blob (Eq. 2-3
//! with a grey-level I(x, y) in place of the binary mask).
//!
//! The weight is a linear function of RGB, so a pixel a marker covers by a fraction
//! c over background B gets `c·w(marker) + (1 − c)·w(B)`: once the background level
//! is subtracted, the weight is proportional to coverage, and it stays so through
//! lens and motion blur (both linear). The binarised centroid, by contrast, moves in
//! whole-pixel steps as edges cross the threshold.
//!
//! Only pixels within [`INNER`] pixels of the blob's own mask are weighed, and the
//! background is sampled on the band just outside them, so the terrain beyond a
//! marker's edge barely enters. The linear function is Fisher's discriminant
//! between the blob and that band, `u = (Σ_band + λI)⁻¹ (mean_blob − mean_band)`: it
//! weighs the colour directions in which the local background varies least, so a
//! marker on the boundary of two fields still sees a flat background level.

// Bounds: Window sides are at most `MAX_WINDOW` + 1, so window index arithmetic
// stays below 2^16. Ring values are u8 values at most `OUTER` + 1, made by
// subtracting from it: the mask lies within the pixels within `INNER` of it,
// and those within the pixels within `OUTER`, so the result is never below 0.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::{Matrix3, Vector3};

use crate::blobs::Blob;
use crate::frame::Frame;
use crate::runs::Runs;

/// Pixels within this Chebyshev distance of the blob's mask are weighed: the
/// anti-aliased and lens-blurred edge lies within it.
const INNER: u32 = 2;
/// The background band reaches this far from the mask.
const OUTER: u32 = 4;
/// Band pixels within this Chebyshev radius of a pixel give its local background.
const LOCAL: usize = 3;

/// Windows larger than this (pixels a side) are not refined: bounds the work per
/// marker whatever a blob's size.
const MAX_WINDOW: u32 = 192;

/// Variance added to the band's covariance (grey levels²): sensor noise of about
/// σ = 2 keeps the inverse well conditioned on a flat background.
const NOISE_VARIANCE: f64 = 4.0;

/// Coverage weights are clamped to this: noise can push a fully covered pixel a
/// little above 1, but nothing should count as much more than a marker pixel.
const MAX_WEIGHT: f64 = 1.25;

/// Reusable scratch for [`Refiner::refine`].
#[derive(Debug, Default)]
pub(crate) struct Refiner {
    /// Each window pixel's ring about the mask: 0 in it, `INNER` within
    /// `INNER` of it (Chebyshev distance), `OUTER` within `OUTER`, `OUTER + 1`
    /// beyond. Compared with `INNER` and `OUTER` as the distance itself would be.
    dist: Vec<u8>,
    /// A row of bits per window row: the mask, then the pixels within `INNER`
    /// and within `OUTER` of it.
    mask: Vec<Bits>,
    near: Vec<Bits>,
    reach: Vec<Bits>,
    /// The rows grown along themselves (scratch of [`dilate`]).
    along: Vec<Bits>,
    band: Vec<f64>,
    /// Projection of each window pixel.
    proj: Vec<f64>,
    /// Summed-area table of (band projection, band count).
    sum: Vec<(f64, f64)>,
    /// The window's colours.
    rgb: Vec<[u8; 3]>,
}

/// Words of a window row's bits: a window is at most `MAX_WINDOW + 1` pixels
/// wide, and its bits grown by `OUTER` either way stay within the words.
const ROW_WORDS: usize = ((MAX_WINDOW + 1 + OUTER) as usize).div_ceil(64);

/// One window row as bits, pixel x at bit `x % 64` of word `x / 64`.
type Bits = [u64; ROW_WORDS];

/// `row` with each set bit's neighbours either side set too, in its first
/// `words` words (the rest hold no bit of a window that narrow).
fn grow(row: &Bits, words: usize) -> Bits {
    let mut out = *row;
    for (i, o) in out.iter_mut().enumerate().take(words) {
        let w = row.get(i).copied().unwrap_or(0);
        let before = i
            .checked_sub(1)
            .and_then(|j| row.get(j))
            .copied()
            .unwrap_or(0);
        let after = row.get(i + 1).copied().unwrap_or(0);
        *o = w | w << 1 | before >> 63 | w >> 1 | after << 63;
    }
    out
}

/// The bits within Chebyshev distance `k` of a set bit of `rows`, into `out`:
/// each row grown `k` pixels along it (into `along`), then each row the union
/// of the grown rows within `k` of it (the square of side `2k + 1` is a row of
/// it swept along a column). Rows past the window's hold no bit of the mask.
/// Only the first `words` words of a row are read and written: they hold the
/// window and `k` columns past it.
fn dilate(rows: &[Bits], k: usize, words: usize, along: &mut Vec<Bits>, out: &mut Vec<Bits>) {
    along.clear();
    along.extend(
        rows.iter()
            .map(|r| (0..k).fold(*r, |acc, _| grow(&acc, words))),
    );
    out.clear();
    out.extend((0..along.len()).map(|y| {
        let near = along.get(y.saturating_sub(k)..(y + k + 1).min(along.len()));
        near.unwrap_or(&[])
            .iter()
            .fold([0; ROW_WORDS], |mut acc, r| {
                for (a, &b) in acc.iter_mut().zip(r).take(words) {
                    *a |= b;
                }
                acc
            })
    }));
}

/// The low eight bits of `bits` spread one to a byte, bit i to the low bit of
/// byte i: eight pixels' bits as eight bytes, for [`Refiner::rings`].
fn spread(bits: u64) -> u64 {
    let x = bits & 0xff;
    let x = (x | x << 28) & 0x0000_000f_0000_000f;
    let x = (x | x << 14) & 0x0003_0003_0003_0003;
    (x | x << 7) & 0x0101_0101_0101_0101
}

/// Bit x of `row`.
#[cfg(test)]
fn bit(row: &Bits, x: usize) -> u8 {
    row.get(x / 64).map_or(0, |w| (w >> (x % 64) & 1) as u8)
}

impl Refiner {
    /// Reserves room for the largest window, so that refining never allocates.
    pub(crate) fn reserve(&mut self) {
        let side = (MAX_WINDOW + 1) as usize;
        let n = side * side;
        self.dist.reserve(n);
        for v in [
            &mut self.mask,
            &mut self.near,
            &mut self.reach,
            &mut self.along,
        ] {
            v.reserve(side);
        }
        self.band.reserve(n);
        self.proj.reserve(n);
        self.rgb.reserve(n);
        self.sum.reserve((side + 1) * (side + 1));
    }

    /// The weighted centroid of `blob`, whose pixels are among `runs` (its gamut's).
    /// Falls back to the blob's own centroid when the window is degenerate, the
    /// discriminant is undefined, or the result strays further from the binary
    /// centroid than `max_shift_px` (which only a spoilt window produces).
    pub(crate) fn refine(
        &mut self,
        frame: &Frame,
        runs: &Runs,
        blob: &Blob,
        max_shift_px: f64,
    ) -> [f64; 2] {
        let Some(win) = Window::around(frame, blob) else {
            return blob.centroid;
        };
        self.mask_distances(runs, blob, &win);
        self.read_colours(frame, &win);
        let Some((u, bg)) = self.discriminant() else {
            return blob.centroid;
        };
        self.project(&u, &bg, &win);
        let mid = self.band.len() / 2;
        let (_, &mut median, _) = self.band.select_nth_unstable_by(mid, f64::total_cmp);
        let (sw, sx, sy) = self.coverage_moments(&win, median);
        if sw.is_nan() || sw <= 0.0 {
            return blob.centroid;
        }
        let c = [sx / sw, sy / sw];
        let shift = ((c[0] - blob.centroid[0]).powi(2) + (c[1] - blob.centroid[1]).powi(2)).sqrt();
        if c[0].is_finite() && c[1].is_finite() && shift <= max_shift_px {
            c
        } else {
            blob.centroid
        }
    }

    /// Fills `dist` with each window pixel's ring about the blob's mask (the
    /// gamut's runs inside the blob's box: another blob inside a marker's box
    /// is too small to matter here), and `mask`, `near` and `reach` with the
    /// rings' bits. The rings come from the mask's bits grown by whole words;
    /// the two passes of a 3×3 chamfer, a pixel at a time, took about 38
    /// instructions a pixel.
    fn mask_distances(&mut self, runs: &Runs, blob: &Blob, win: &Window) {
        let [bx0, by0, bx1, by1] = blob.bbox;
        let (x0, y0, w, h) = (win.x0, win.y0, win.w, win.h);
        self.mask.clear();
        self.mask.resize(h, [0; ROW_WORDS]);
        // The box lies inside the window, which is the box grown and clipped to
        // the frame the box is in.
        debug_assert!(
            x0 <= bx0 && y0 <= by0 && ((bx1 - x0) as usize) < w && ((by1 - y0) as usize) < h
        );
        let box_rows = self.mask.iter_mut().skip((by0 - y0) as usize);
        for (y, bits) in (by0..=by1).zip(box_rows) {
            for r in runs.row(y as usize) {
                let (a, b) = (r.x0.max(bx0), r.x1.min(bx1 + 1));
                // x0 <= bx0 <= a < b <= bx1 + 1 <= x0 + w.
                for x in (a.saturating_sub(x0) as usize)..(b.saturating_sub(x0) as usize).min(w) {
                    if let Some(word) = bits.get_mut(x / 64) {
                        *word |= 1 << (x % 64);
                    }
                }
            }
        }
        self.rings(w);
    }

    /// `near`, `reach` and `dist` from the mask's bits, for a window `w` wide.
    fn rings(&mut self, w: usize) {
        // A window and its mask grown by `OUTER` past its last column.
        let words = (w + OUTER as usize).div_ceil(64).min(ROW_WORDS);
        dilate(
            &self.mask,
            INNER as usize,
            words,
            &mut self.along,
            &mut self.near,
        );
        // Squares grow by composing: within OUTER of the mask is within
        // OUTER - INNER of the pixels within INNER (a window is a rectangle, so
        // the pixel between lies in it).
        let step = (OUTER - INNER) as usize;
        dilate(&self.near, step, words, &mut self.along, &mut self.reach);
        // The ring's value from the bits (the mask lies within `near`, and
        // `near` within `reach`), eight pixels at a time: each byte of the
        // spread bits is 0 or 1, so no byte borrows from the next.
        let far = OUTER + 1;
        let (to_reach, to_near, to_mask) = (
            u64::from(far - OUTER),
            u64::from(OUTER - INNER),
            u64::from(INNER),
        );
        let ones = u64::from_le_bytes([1; 8]);
        self.dist.clear();
        self.dist.resize(w * self.mask.len(), 0);
        let rows = self.mask.iter().zip(&self.near).zip(&self.reach);
        for (out, ((m, n), r)) in self.dist.chunks_exact_mut(w.max(1)).zip(rows) {
            for (i, px) in out.chunks_mut(8).enumerate() {
                let byte =
                    |row: &Bits| spread(row.get(i / 8).copied().unwrap_or(0) >> (8 * (i % 8)));
                let d = u64::from(far) * ones
                    - byte(r) * to_reach
                    - byte(n) * to_near
                    - byte(m) * to_mask;
                for (p, b) in px.iter_mut().zip(d.to_le_bytes()) {
                    *p = b;
                }
            }
        }
    }

    /// Reads the window's colours once, row by row, into `rgb` (one entry per
    /// pixel of `dist`: the window lies inside the frame).
    fn read_colours(&mut self, frame: &Frame, win: &Window) {
        self.rgb.clear();
        for yy in 0..win.h as u32 {
            frame.for_rgb_pieces(win.y0 + yy, win.x0, win.w, |piece| {
                self.rgb.extend_from_slice(piece);
            });
        }
        debug_assert_eq!(self.rgb.len(), self.dist.len());
    }

    /// Fisher's discriminant between the blob (d = 0) and the band
    /// (INNER < d ≤ OUTER), scaled so that the blob's mean projects to 1 and the
    /// band's mean to 0: the direction `u` and the band's mean colour. `None` when
    /// the band or the blob is too small or the discriminant is undefined.
    fn discriminant(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        // The sums in integers: a window holds at most 193² pixels, so every
        // sum of channel products is below 2^32 and the same as summing in f64
        // (exact below 2^53), at a fraction of the instructions; the second
        // moments are symmetric, so six of the nine are summed.
        let (mut n, mut sum, mut sq) = (0u64, [0u64; 3], [0u64; 6]);
        let (mut nm, mut msum) = (0u64, [0u64; 3]);
        for (&d, &[r, g, b]) in self.dist.iter().zip(&self.rgb) {
            let (r, g, b) = (u64::from(r), u64::from(g), u64::from(b));
            if d == 0 {
                nm += 1;
                msum = [msum[0] + r, msum[1] + g, msum[2] + b];
            } else if u32::from(d) > INNER && u32::from(d) <= OUTER {
                n += 1;
                sum = [sum[0] + r, sum[1] + g, sum[2] + b];
                sq = [
                    sq[0] + r * r,
                    sq[1] + r * g,
                    sq[2] + r * b,
                    sq[3] + g * g,
                    sq[4] + g * b,
                    sq[5] + b * b,
                ];
            }
        }
        if n < 8 || nm < 1 {
            return None;
        }
        let f = |v: u64| v as f64;
        let (n, nm) = (f(n), f(nm));
        let sum = Vector3::new(f(sum[0]), f(sum[1]), f(sum[2]));
        let msum = Vector3::new(f(msum[0]), f(msum[1]), f(msum[2]));
        let [rr, rg, rb, gg, gb, bb] = sq.map(f);
        let sq = Matrix3::new(rr, rg, rb, rg, gg, gb, rb, gb, bb);
        let bg = sum / n;
        let cov = sq / n - bg * bg.transpose() + Matrix3::identity() * NOISE_VARIANCE;
        let contrast = msum / nm - bg;
        let inv = cov.try_inverse()?;
        let u = inv * contrast;
        let scale = u.dot(&contrast);
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        Some((u / scale, bg))
    }

    /// Projects every window pixel onto `u` (into `proj`), collects the band's
    /// projections (into `band`) and builds the summed-area table of the band's
    /// projections and counts (into `sum`), so that the background level around
    /// any pixel is a box sum in O(1).
    fn project(&mut self, u: &Vector3<f64>, bg: &Vector3<f64>, win: &Window) {
        let (w, h) = (win.w, win.h);
        // Every pixel's projection first, in a loop of its own free of the
        // band's branch and the table (fewer instructions than one loop doing
        // all three).
        self.proj.clear();
        // `u · (v − bg)` summed in nalgebra's order, (x + y) + z.
        let ([u0, u1, u2], [b0, b1, b2]) = ((*u).into(), (*bg).into());
        self.proj.extend(self.rgb.iter().map(|&[r, g, b]| {
            u0 * (f64::from(r) - b0) + u1 * (f64::from(g) - b1) + u2 * (f64::from(b) - b2)
        }));
        self.band.clear();
        self.sum.clear();
        self.sum.resize((w + 1) * (h + 1), (0.0, 0.0));
        // The table's row 0 and column 0 stay zero; entry (x + 1, y + 1) sums the
        // window's pixels left of and above (x, y) inclusive.
        let mut table = self.sum.chunks_exact_mut(w + 1);
        let Some(mut above) = table.next() else {
            debug_assert!(false, "summed-area table without rows");
            return;
        };
        let pixel_rows = self.dist.chunks_exact(w).zip(self.proj.chunks_exact(w));
        for ((dist_row, proj_row), sums) in pixel_rows.zip(table) {
            let mut row_acc = (0.0f64, 0.0f64);
            let cells = sums.iter_mut().zip(above.iter()).skip(1);
            for ((&d, &q), (slot, up)) in dist_row.iter().zip(proj_row).zip(cells) {
                let d = u32::from(d);
                if d > INNER && d <= OUTER {
                    self.band.push(q);
                    row_acc.0 += q;
                    row_acc.1 += 1.0;
                }
                *slot = (up.0 + row_acc.0, up.1 + row_acc.1);
            }
            above = sums;
        }
    }

    /// The coverage-weighted moments (Σw, Σw·x, Σw·y) of the pixels within INNER
    /// of the mask, in frame pixels. A pixel's background level is the mean
    /// projection of the band pixels within LOCAL of it (a marker on a field
    /// boundary sees each field on its own side), else the band's `median`.
    fn coverage_moments(&self, win: &Window, median: f64) -> (f64, f64, f64) {
        let (w, h) = (win.w, win.h);
        let table_row = |y: usize| self.sum.get(y * (w + 1)..(y + 1) * (w + 1));
        let (mut sw, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        // The pixels within INNER of the mask, read from their bits: most of a
        // window lies beyond them.
        let pixel_rows = self.near.iter().zip(self.proj.chunks_exact(w));
        for (yy, (near_row, proj_row)) in pixel_rows.enumerate() {
            // The box of rows within LOCAL of `yy`: table rows `ya` and `yb`,
            // both at most `h`, of the `h + 1` rows.
            let (ya, yb) = (yy.saturating_sub(LOCAL), (yy + LOCAL + 1).min(h));
            let (Some(top), Some(bottom)) = (table_row(ya), table_row(yb)) else {
                debug_assert!(false, "rows {ya}, {yb} of a {w}×{h} window's table");
                continue;
            };
            for (i, &word) in near_row.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let xx = 64 * i + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    // Bits past the window's last column are the mask grown
                    // past it.
                    let Some(&q) = proj_row.get(xx) else {
                        break;
                    };
                    // Columns `xa` and `xb` are at most `w`, of the `w + 1`.
                    let (xa, xb) = (xx.saturating_sub(LOCAL), (xx + LOCAL + 1).min(w));
                    let (Some(br), Some(bl), Some(tr), Some(tl)) =
                        (bottom.get(xb), bottom.get(xa), top.get(xb), top.get(xa))
                    else {
                        debug_assert!(false, "columns {xa}, {xb} of a {w}×{h} window's table");
                        continue;
                    };
                    let (bs, bn) = (br.0 - bl.0 - tr.0 + tl.0, br.1 - bl.1 - tr.1 + tl.1);
                    let level = if bn >= 3.0 { bs / bn } else { median };
                    // Coverage c from q = c·1 + (1 − c)·level (the marker projects to 1).
                    let span = 1.0 - level;
                    let wgt = if span > 0.1 {
                        ((q - level) / span).clamp(0.0, MAX_WEIGHT)
                    } else {
                        0.0
                    };
                    sw += wgt;
                    sx += wgt * f64::from(win.x0 + xx as u32);
                    sy += wgt * f64::from(win.y0 + yy as u32);
                }
            }
        }
        (sw, sx, sy)
    }
}

/// The pixels refined around one blob: its box grown by `OUTER`, clipped to the
/// frame.
struct Window {
    /// Frame column and row of the window's first pixel.
    x0: u32,
    y0: u32,
    /// Width and height, pixels: at least 3 and at most `MAX_WINDOW` + 1.
    w: usize,
    h: usize,
}

impl Window {
    /// The window around `blob`, or `None` when it is thinner than 3 pixels or
    /// wider or taller than `MAX_WINDOW` + 1.
    fn around(frame: &Frame, blob: &Blob) -> Option<Self> {
        let [bx0, by0, bx1, by1] = blob.bbox;
        let x0 = bx0.saturating_sub(OUTER);
        let y0 = by0.saturating_sub(OUTER);
        let x1 = bx1
            .saturating_add(OUTER)
            .min(frame.width().saturating_sub(1));
        let y1 = by1
            .saturating_add(OUTER)
            .min(frame.height().saturating_sub(1));
        if x1 < x0 + 2 || y1 < y0 + 2 || x1 - x0 > MAX_WINDOW || y1 - y0 > MAX_WINDOW {
            return None;
        }
        Some(Self {
            x0,
            y0,
            w: (x1 - x0 + 1) as usize,
            h: (y1 - y0 + 1) as usize,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The discriminant from integer sums is the one summed in f64, bit for
    /// bit, on windows of the largest size with colours up to 255 (where the
    /// sums are largest) and on random ones.
    #[test]
    fn integer_sums_give_the_f64_discriminant() {
        fn reference(dist: &[u8], rgb: &[[u8; 3]]) -> Option<(Vector3<f64>, Vector3<f64>)> {
            let (mut n, mut sum, mut sq) = (0.0f64, Vector3::zeros(), Matrix3::zeros());
            let (mut nm, mut msum) = (0.0f64, Vector3::zeros());
            for (&d, p) in dist.iter().zip(rgb) {
                let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                if d == 0 {
                    nm += 1.0;
                    msum += v;
                } else if u32::from(d) > INNER && u32::from(d) <= OUTER {
                    n += 1.0;
                    sum += v;
                    sq += v * v.transpose();
                }
            }
            if n < 8.0 || nm < 1.0 {
                return None;
            }
            let bg = sum / n;
            let cov = sq / n - bg * bg.transpose() + Matrix3::identity() * NOISE_VARIANCE;
            let contrast = msum / nm - bg;
            let u = cov.try_inverse()? * contrast;
            let scale = u.dot(&contrast);
            (scale.is_finite() && scale > 0.0).then(|| (u / scale, bg))
        }
        let side = (MAX_WINDOW + 1) as usize;
        let mut s = 7u64;
        let mut defined = 0;
        for case in 0..12 {
            let n = if case < 2 {
                side * side
            } else {
                50 + 97 * case
            };
            let mut r = Refiner::default();
            for i in 0..n {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let x = (s >> 33) as u32;
                r.dist.push((x % (OUTER + 2)) as u8);
                r.rgb.push(if case == 0 {
                    // Saturated colours: the largest sums.
                    [255, 255 * (i as u8 & 1), 255]
                } else {
                    [(x >> 8) as u8, (x >> 16) as u8, (x >> 3) as u8]
                });
            }
            let want = reference(&r.dist, &r.rgb);
            defined += usize::from(want.is_some());
            let got = r.discriminant();
            assert_eq!(
                got.map(|(u, bg)| (u.data.0, bg.data.0)),
                want.map(|(u, bg)| (u.data.0, bg.data.0)),
                "case {case}"
            );
        }
        // Not a comparison of two `None`s: the random windows have a defined
        // discriminant.
        assert!(defined >= 10, "{defined} of 12 defined");
    }

    /// Every pixel's projection is nalgebra's `u · (v − bg)` bit for bit, on
    /// random colours, directions and backgrounds (negative, tiny and large
    /// weights among them).
    #[test]
    fn projections_are_the_dot_product_bit_for_bit() {
        let mut s = 5u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s >> 11
        };
        for case in 0..20 {
            let (w, h) = (3 + case % 7, 3 + case % 5);
            let win = Window { x0: 0, y0: 0, w, h };
            let mut r = Refiner::default();
            for _ in 0..w * h {
                let x = next();
                r.rgb.push([x as u8, (x >> 8) as u8, (x >> 16) as u8]);
                r.dist.push((x % u64::from(OUTER + 2)) as u8);
            }
            let mut f =
                || (next() as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi(case as i32 % 9 - 4);
            let u = Vector3::new(f(), f(), f());
            let bg = Vector3::new(f() * 1e3, f() * 1e3, f() * 1e3);
            r.project(&u, &bg, &win);
            assert_eq!(r.proj.len(), w * h);
            for (p, &q) in r.rgb.iter().zip(&r.proj) {
                let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                assert_eq!(q.to_bits(), u.dot(&(v - bg)).to_bits(), "case {case}");
            }
        }
    }

    /// The rings from grown bits are those of the brute-force Chebyshev
    /// distance (0 on the mask, INNER within INNER, OUTER within OUTER, OUTER + 1
    /// beyond), and `near` holds the pixels within INNER, on windows from one
    /// pixel to the widest refined, in one word and across words.
    #[test]
    fn rings_match_the_brute_force_distance() {
        let mut s = 99u64;
        let widest = (MAX_WINDOW + 1) as usize;
        let sizes = [
            (23usize, 17usize),
            (1, 9),
            (9, 1),
            (3, 3),
            (64, 5),
            (65, 7),
            (130, 4),
            (widest, 6),
            (1, 1),
        ];
        let mut r = Refiner::default();
        for (w, h) in (0..27).map(|i| sizes[i % sizes.len()]) {
            let mut zeros = Vec::new();
            r.mask.clear();
            r.mask.resize(h, [0; ROW_WORDS]);
            for y in 0..h {
                for x in 0..w {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    // Sparse, with the first and last columns set now and then.
                    if (s >> 59) == 0 || (x == w - 1 && (s >> 40) & 7 == 0) {
                        r.mask[y][x / 64] |= 1 << (x % 64);
                        zeros.push((x, y));
                    }
                }
            }
            r.rings(w);
            let ring = |d: usize| match d {
                0 => 0,
                d if d <= INNER as usize => INNER as u8,
                d if d <= OUTER as usize => OUTER as u8,
                _ => (OUTER + 1) as u8,
            };
            let dist = |x: usize, y: usize| {
                zeros
                    .iter()
                    .map(|&(zx, zy)| x.abs_diff(zx).max(y.abs_diff(zy)))
                    .min()
                    .unwrap_or(usize::MAX)
            };
            let want: Vec<u8> = (0..w * h).map(|i| ring(dist(i % w, i / w))).collect();
            assert_eq!(r.dist, want, "{w}x{h}");
            for i in 0..w * h {
                let (x, y) = (i % w, i / w);
                assert_eq!(
                    bit(&r.near[y], x) == 1,
                    dist(x, y) <= INNER as usize,
                    "{w}x{h} ({x}, {y})"
                );
            }
        }
    }
}
