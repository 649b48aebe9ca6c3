//! A scan → runs: each gamut's value interval applied to the noted chunks, and
//! the re-cut of a gamut's candidate runs at a stricter saturation floor.

use super::pass::Scan;
use super::{Classifier, GamutCand, BLOCK_ROWS, CHUNK};
use crate::frame::Frame;
use crate::runs::{Run, Runs, Window};
use crate::simd;
use std::sync::PoisonError;

/// A classified frame: each gamut's candidate runs (pixels passing its hue,
/// saturation and value tests), and the frame they came from, which
/// [`Classified::cut`] reads for the saturations of a stricter floor.
#[derive(Debug)]
pub(crate) struct Classified<'p> {
    pub(super) cl: &'p mut Classifier,
    pub(super) frame: &'p Frame<'p>,
}

impl<'p> Scan<'p> {
    /// Gamut runs from the noted chunks, now that the value interval of each gamut
    /// (`None`: the gamut selects nothing this frame) is known: the pass already
    /// ran the exact hue and saturation test, so only the value is checked here,
    /// from each chunk's value range; only chunks the interval cuts are read again.
    pub(crate) fn resolve(self, v_ranges: &[Option<(u8, u8)>]) -> Classified<'p> {
        let Scan { cl, frame } = self;
        cl.resolve(frame, v_ranges);
        Classified { cl, frame }
    }
}

/// Rows and columns between the pixels [`Classified::saturated_share`] reads:
/// one candidate in 64, enough to tell a region's saturation (it is larger
/// than the pattern: hundreds of pixels read even at small markers) at a
/// small part of a saturation read's cost (one in 16 made a found
/// real-photograph frame cost 9 % more instructions).
pub(crate) const SHARE_SAMPLE_STEP: u32 = 8;

impl Classified<'_> {
    /// The frame the pass read.
    pub(crate) fn frame(&self) -> &Frame<'_> {
        self.frame
    }

    /// The vector kernel the pass ran with, for the stages after it.
    pub(crate) fn kernel(&self) -> crate::simd::Kernel {
        self.cl.kernel
    }

    /// Number of gamuts.
    pub(crate) fn gamuts(&self) -> usize {
        self.cl.cands.len()
    }

    /// Gamut `g`'s candidate runs (all rows, empty for a gamut without a value
    /// interval this frame); `None` past the last gamut.
    pub(crate) fn candidates(&self, g: usize) -> Option<&Runs> {
        self.cl.cands.get(g).map(|c| &c.runs)
    }

    /// Cuts gamut `g`'s candidate runs inside `win` to the pixels whose
    /// saturation (1/255) is at least `s_min`, into `out` (rows past the window's
    /// last are left out).
    pub(crate) fn cut(&mut self, g: usize, s_min: u8, win: &Window, out: &mut Runs) {
        self.cl.cut(self.frame, g, (s_min, u8::MAX), win, out);
    }

    /// Whether the candidates' saturations in `win` are read already (a floor
    /// or ceiling cut there last), so that the next cut there reads none.
    pub(crate) fn saturations_read(&self, win: &Window) -> bool {
        self.cl.cands.iter().all(|c| c.s_win == Some(*win))
    }

    /// The share of the candidates of every gamut inside `win` whose
    /// saturation (1/255) exceeds `s`, read from one pixel in
    /// [`SHARE_SAMPLE_STEP`] along every [`SHARE_SAMPLE_STEP`]-th row; 0 when
    /// none is read.
    pub(crate) fn saturated_share(&self, s: u8, win: &Window) -> f64 {
        let (mut above, mut read) = (0u64, 0u64);
        for cand in &self.cl.cands {
            let last = win.y1.min(cand.runs.rows() as u32);
            for y in (win.y0..last).step_by(SHARE_SAMPLE_STEP as usize) {
                for run in cand.runs.row(y as usize) {
                    let Some(run) = win.clip(run) else { continue };
                    // Columns on a frame-wide lattice, so that a run's
                    // place, not its start, decides what is read.
                    let x0 = run.x0.next_multiple_of(SHARE_SAMPLE_STEP);
                    for x in (x0..run.x1).step_by(SHARE_SAMPLE_STEP as usize) {
                        let Some([r, g, b]) = self.frame.rgb_at(x, y) else {
                            continue;
                        };
                        let sat = simd::saturation_255(r.max(g).max(b), r.min(g).min(b));
                        above += u64::from(sat > s);
                        read += 1;
                    }
                }
            }
        }
        if read == 0 {
            0.0
        } else {
            above as f64 / read as f64
        }
    }

    /// [`Classified::cut`] to the pixels whose saturation is at most `s_max`
    /// as well: markers on ground of their own hue but more saturated.
    pub(crate) fn cut_below(&mut self, g: usize, s_max: u8, win: &Window, out: &mut Runs) {
        self.cl.cut(self.frame, g, (0, s_max), win, out);
    }
}

impl Classifier {
    fn resolve(&mut self, frame: &Frame, v_ranges: &[Option<(u8, u8)>]) {
        self.cands
            .resize_with(self.chroma.len(), GamutCand::default);
        self.cands.iter_mut().for_each(GamutCand::clear);
        let height = frame.height();
        let cpr = self.chunks_per_row;
        let wpr = cpr.div_ceil(64);
        // At most one run every two pixels, and a row's chunks.
        let most_runs = cpr * CHUNK / 2 + 1 + simd::FLATTEN_SPARE;
        self.starts.resize(most_runs, 0);
        self.ends.resize(most_runs, 0);
        self.row_bits.resize(cpr, 0);
        for (g, cand) in self.cands.iter_mut().enumerate() {
            let Some((v_lo, v_hi)) = v_ranges.get(g).copied().flatten() else {
                cand.end_rows_until(height);
                continue;
            };
            // Blocks hold consecutive rows in order.
            for (k, slot) in self.blocks.iter_mut().take(self.n_blocks).enumerate() {
                let block = &*slot.get_mut().unwrap_or_else(PoisonError::into_inner);
                let y0 = self.y_start + k as u32 * BLOCK_ROWS;
                let rows = block
                    .chunks
                    .chunks(cpr.max(1))
                    .zip(block.busy.chunks(wpr.max(1)));
                for (r, (chunks, busy)) in rows.enumerate() {
                    if busy.iter().all(|&w| w == 0) {
                        continue;
                    }
                    let y = y0 + r as u32;
                    cand.end_rows_until(y);
                    // Each chunk's passing pixels, stored apart (no chunk waits on
                    // another's store), and the 64-pixel words that may hold any;
                    // then the runs from the row's start and end bits, without a
                    // branch a run: on clutter-heavy rows whether the next pixel
                    // starts or ends a run is a coin toss.
                    let bits = &mut self.row_bits;
                    bits.fill(0);
                    let words = simd::busy_words(busy);
                    for (wi, &word) in busy.iter().enumerate() {
                        let mut busy_bits = word;
                        while busy_bits != 0 {
                            let c = wi * 64 + busy_bits.trailing_zeros() as usize;
                            busy_bits &= busy_bits - 1;
                            let Some(ch) = chunks.get(c) else { break };
                            // in bounds: `g` is below `chroma.len()`, which
                            // `Classifier::new` keeps within MAX_GAMUTS, the
                            // length of `exact`.
                            let exact = ch.exact[g];
                            let pass = if ch.vmin >= v_lo && ch.vmax <= v_hi {
                                // Every passing pixel is within the value interval.
                                exact
                            } else if exact == 0 || ch.vmax < v_lo || ch.vmin > v_hi {
                                0
                            } else {
                                // The interval cuts this chunk: read its values again.
                                let x0 = self.x_start + (c * CHUNK) as u32;
                                let mut rgb = [[0u8; 3]; CHUNK];
                                frame.rgb_span(y, x0, &mut rgb);
                                let mut pass = 0u16;
                                for (i, c) in rgb.iter().enumerate() {
                                    let v = c[0].max(c[1]).max(c[2]);
                                    let inside = exact >> i & 1 == 1 && v >= v_lo && v <= v_hi;
                                    pass |= u16::from(inside) << i;
                                }
                                pass
                            };
                            if let Some(w) = bits.get_mut(c) {
                                *w = pass;
                            }
                        }
                    }
                    let n = simd::row_runs(
                        self.bit_ops,
                        bits,
                        words,
                        self.x_start,
                        &mut self.starts,
                        &mut self.ends,
                    );
                    // `row_runs` counts no more runs than either buffer holds.
                    debug_assert!(n <= self.starts.len().min(self.ends.len()));
                    let runs = self.starts.iter().zip(&self.ends).take(n);
                    cand.runs.runs.extend(runs.map(|(&x0, &x1)| Run { x0, x1 }));
                }
            }
            cand.end_rows_until(height);
        }
    }

    /// [`Classified::cut`]; `frame` is the frame the pass read.
    fn cut(&mut self, frame: &Frame, g: usize, band: (u8, u8), win: &Window, out: &mut Runs) {
        out.runs.clear();
        out.row_end.clear();
        let Some(cand) = self.cands.get_mut(g) else {
            return;
        };
        let (s_min, s_max) = band;
        if s_min == 0 && s_max == u8::MAX {
            cut_runs(&cand.runs, win, out);
            return;
        }
        if cand.s_win != Some(*win) {
            // First floor or ceiling in this window this frame: the candidates'
            // saturations, once.
            fill_codes(frame, &cand.runs, win, &mut cand.s, |px, out| {
                out.extend(px.iter().map(|c| {
                    simd::saturation_255(c[0].max(c[1]).max(c[2]), c[0].min(c[1]).min(c[2]))
                }));
            });
            cand.s_win = Some(*win);
        }
        let cand = &*cand;
        cut_by_code(&cand.runs, &cand.s, win, out, s_min..=s_max);
    }
}

/// Each pixel of `runs` inside `win`, in the order [`cut_by_code`] reads them,
/// coded into `codes` (cleared first) by `code`, which appends the codes of a
/// slice of pixels: a re-cut's per-pixel codes, read from `frame` once a window.
/// `code` takes a run's pixels at once so that its loop, not a call a pixel, is
/// what the compiler sees (a closure called a pixel was not inlined, and the
/// call cost more than the code).
pub(super) fn fill_codes(
    frame: &Frame,
    runs: &Runs,
    win: &Window,
    codes: &mut Vec<u8>,
    code: impl Fn(&[[u8; 3]], &mut Vec<u8>),
) {
    codes.clear();
    let rgb8 = frame.format() == crate::frame::PixelFormat::Rgb8;
    for y in win.y0..win.y1.min(runs.rows() as u32) {
        // A packed RGB row is read in place, looked up once a row: the runs are
        // short (a few pixels each on a cluttered region), and copying each into
        // a buffer first cost about a third of the fill.
        let row = if rgb8 { frame.row(y) } else { &[] };
        for run in runs.row(y as usize) {
            let Some(run) = win.clip(run) else { continue };
            let len = (run.x1 - run.x0) as usize;
            match row.get(run.x0 as usize * 3..run.x1 as usize * 3) {
                Some(px) if rgb8 => code(px.as_chunks::<3>().0, codes),
                _ => frame.for_rgb_pieces(y, run.x0, len, |piece| code(piece, codes)),
            }
        }
    }
}

/// `runs` inside `win`, clipped to it, into `out`: empty rows above the window,
/// then the window's rows.
fn cut_runs(runs: &Runs, win: &Window, out: &mut Runs) {
    let last = win.y1.min(runs.rows() as u32);
    for _ in 0..win.y0.min(last) {
        out.row_end.push(0);
    }
    for y in win.y0..last {
        for run in runs.row(y as usize) {
            if let Some(r) = win.clip(run) {
                out.runs.push(r);
            }
        }
        out.row_end.push(out.runs.len() as u32);
    }
}

/// `runs` inside `win` cut to the pixels whose code (one a pixel of the clipped
/// runs, in order, in `codes`) lies in `keep`, into `out`.
///
/// Each run's codes are tested sixteen at a time into a bit mask and the runs
/// read from the mask's rising and falling edges: a test and a branch a pixel
/// cost about 17 instructions a pixel on the re-cuts of cluttered frames (a
/// fifth of the costliest bench frames' instructions).
pub(super) fn cut_by_code(
    runs: &Runs,
    codes: &[u8],
    win: &Window,
    out: &mut Runs,
    keep: core::ops::RangeInclusive<u8>,
) {
    let (lo, hi) = (*keep.start(), *keep.end());
    let last = win.y1.min(runs.rows() as u32);
    for _ in 0..win.y0.min(last) {
        out.row_end.push(0);
    }
    if lo > hi {
        // Nothing is kept: the window's rows stay empty.
        for _ in win.y0..last {
            out.row_end.push(0);
        }
        return;
    }
    let mut k = 0usize;
    for y in win.y0..last {
        for run in runs.row(y as usize) {
            let Some(run) = win.clip(run) else { continue };
            let len = (run.x1 - run.x0) as usize;
            let at = k;
            k += len;
            // `codes` was read from the same clipped runs, one a pixel; a run
            // without its codes has no pixel that passes.
            if codes.len() < k {
                debug_assert!(false, "codes {at}..{k} of {}", codes.len());
                continue;
            }
            // Bit 0 of `prev`: the pixel before the group passes (then a run is
            // open, from `start`).
            let (mut prev, mut start) = (0u32, run.x0);
            // The run's whole groups, whose mask and last pixel are the same
            // for every group, then its last, shorter group: one loop with
            // the group's width worked out each time cost a fifth more.
            let whole = len - len % CODE_GROUP;
            let mut g = 0usize;
            while g < whole {
                let m = code_mask(codes, at + g, lo, hi) & WHOLE_GROUP;
                cut_edges(m, WHOLE_GROUP, prev, run.x0 + g as u32, &mut start, out);
                prev = m >> (CODE_GROUP - 1) & 1;
                g += CODE_GROUP;
            }
            if g < len {
                let n = len - g;
                // The group's pixels of this run.
                let live = (1u32 << n) - 1;
                let m = code_mask(codes, at + g, lo, hi) & live;
                cut_edges(m, live, prev, run.x0 + g as u32, &mut start, out);
                prev = m >> (n - 1) & 1;
            }
            if prev == 1 {
                out.runs.push(Run {
                    x0: start,
                    x1: run.x1,
                });
            }
        }
        out.row_end.push(out.runs.len() as u32);
    }
}

/// Pixels [`code_mask`] tests at once.
const CODE_GROUP: usize = simd::RANGE_LANES;
/// The mask of a whole group's pixels.
const WHOLE_GROUP: u32 = ((1u64 << CODE_GROUP) - 1) as u32;

/// The runs that group mask `m` of a run's pixels from `x` (`live`: the
/// group's pixels; bit 0 of `prev`: the pixel before it passes) ends, into
/// `out`; a run it starts sets `start`.
#[inline(always)]
fn cut_edges(m: u32, live: u32, prev: u32, x: u32, start: &mut u32, out: &mut Runs) {
    let shifted = m << 1 | prev;
    let rise = m & !shifted;
    // Pixel i fails and pixel i − 1 passes: a run ends before i.
    let fall = !m & shifted & live;
    let mut edges = rise | fall;
    while edges != 0 {
        let i = edges.trailing_zeros();
        edges &= edges - 1;
        if rise >> i & 1 == 1 {
            *start = x + i;
        } else {
            out.runs.push(Run {
                x0: *start,
                x1: x + i,
            });
        }
    }
}

/// Bit i set when `codes[at + i]` lies in `lo..=hi` (`lo ≤ hi`), for i in
/// 0..16; codes past the slice's end count as failing.
#[inline(always)]
fn code_mask(codes: &[u8], at: usize, lo: u8, hi: u8) -> u32 {
    if let Some(c) = codes.get(at..at + CODE_GROUP) {
        return simd::range_mask16(c, lo, hi);
    }
    // The last codes of the slice: the lanes past its end fail.
    let mut group = [0u8; CODE_GROUP];
    let tail = codes.get(at..).unwrap_or(&[]);
    for (lane, &c) in group.iter_mut().zip(tail) {
        *lane = c;
    }
    let n = tail.len().min(CODE_GROUP);
    simd::range_mask16(&group, lo, hi) & ((1u32 << n) - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The cut as one test a pixel, the form `cut_by_code` had before it read
    /// masks: the reference its runs must equal.
    fn cut_pixelwise(runs: &Runs, codes: &[u8], win: &Window, lo: u8, hi: u8) -> Runs {
        let mut out = Runs::default();
        let last = win.y1.min(runs.rows() as u32);
        out.row_end.extend((0..win.y0.min(last)).map(|_| 0));
        let mut k = 0usize;
        for y in win.y0..last {
            for run in runs.row(y as usize) {
                let Some(run) = win.clip(run) else { continue };
                let mut open = None;
                for x in run.x0..run.x1 {
                    let keep = codes.get(k).is_some_and(|&c| lo <= c && c <= hi);
                    k += 1;
                    match (keep, open) {
                        (true, None) => open = Some(x),
                        (false, Some(x0)) => {
                            out.runs.push(Run { x0, x1: x });
                            open = None;
                        }
                        _ => {}
                    }
                }
                if let Some(x0) = open {
                    out.runs.push(Run { x0, x1: run.x1 });
                }
            }
            out.row_end.push(out.runs.len() as u32);
        }
        out
    }

    /// Rows of sorted, disjoint runs over `width` columns from cut points: each
    /// row's points, sorted and paired, are its runs.
    fn runs_from(rows: &[Vec<u32>], width: u32) -> Runs {
        let mut runs = Runs::default();
        for row in rows {
            let mut xs: Vec<u32> = row.iter().map(|&x| x % (width + 1)).collect();
            xs.sort_unstable();
            xs.dedup();
            for pair in xs.chunks_exact(2) {
                runs.runs.push(Run {
                    x0: pair[0],
                    x1: pair[1],
                });
            }
            runs.row_end.push(runs.runs.len() as u32);
        }
        runs
    }

    proptest! {
        /// The masked cut gives exactly the per-pixel cut's runs, for runs of
        /// any length (across several 16-code groups, and the slice's last
        /// codes), windows that clip them, and code ranges that are empty,
        /// whole or of one code.
        #[test]
        fn masked_cut_equals_the_pixelwise_cut(
            rows in proptest::collection::vec(proptest::collection::vec(0u32..200, 0..12), 1..8),
            win in (0u32..10, 0u32..10, 0u32..120, 0u32..210),
            range in (0u8..=255, 0u8..=255),
            seed in 0u64..1000,
        ) {
            const WIDTH: u32 = 200;
            let runs = runs_from(&rows, WIDTH);
            let (y0, dy, x0, x1) = win;
            let win = Window { y0, y1: y0 + dy, x0, x1 };
            // One code a clipped pixel, as `fill_codes` leaves them (so the
            // last run's codes end the slice), in a narrow band around the
            // range's low end, so that runs are cut often.
            let mut n = 0usize;
            win.for_each_run(&runs, |_, r| n += (r.x1 - r.x0) as usize);
            let codes: Vec<u8> = crate::simd::test_bytes(n, seed)
                .iter()
                .map(|&b| range.0.wrapping_add(b % 8).wrapping_sub(2))
                .collect();
            let (lo, hi) = range;
            let mut out = Runs::default();
            cut_by_code(&runs, &codes, &win, &mut out, lo..=hi);
            let want = cut_pixelwise(&runs, &codes, &win, lo, hi);
            prop_assert_eq!(&out.runs, &want.runs);
            prop_assert_eq!(&out.row_end, &want.row_end);
        }
    }
}
