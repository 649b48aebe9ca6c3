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

impl Classified<'_> {
    /// The frame the pass read.
    pub(crate) fn frame(&self) -> &Frame<'_> {
        self.frame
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
        self.cl.cut(self.frame, g, s_min, win, out);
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
    fn cut(&mut self, frame: &Frame, g: usize, s_min: u8, win: &Window, out: &mut Runs) {
        out.runs.clear();
        out.row_end.clear();
        let Some(cand) = self.cands.get_mut(g) else {
            return;
        };
        if s_min == 0 {
            cut_runs(&cand.runs, win, out);
            return;
        }
        if cand.s_win != Some(*win) {
            // First stricter floor in this window this frame: the candidates'
            // saturations, once.
            fill_codes(frame, &cand.runs, win, &mut cand.s, |px, out| {
                out.extend(px.iter().map(|c| {
                    simd::saturation_255(c[0].max(c[1]).max(c[2]), c[0].min(c[1]).min(c[2]))
                }));
            });
            cand.s_win = Some(*win);
        }
        let cand = &*cand;
        cut_by_code(&cand.runs, &cand.s, win, out, |s| s >= s_min);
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
/// runs, in order, in `codes`) passes `keep`, into `out`.
pub(super) fn cut_by_code(
    runs: &Runs,
    codes: &[u8],
    win: &Window,
    out: &mut Runs,
    keep: impl Fn(u8) -> bool,
) {
    let last = win.y1.min(runs.rows() as u32);
    for _ in 0..win.y0.min(last) {
        out.row_end.push(0);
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
            let Some(these) = codes.get(at..k) else {
                debug_assert!(false, "codes {at}..{k} of {}", codes.len());
                continue;
            };
            let mut open: Option<u32> = None;
            for (i, &c) in these.iter().enumerate() {
                let x = run.x0 + i as u32;
                match (keep(c), open) {
                    (true, None) => open = Some(x),
                    (false, Some(start)) => {
                        out.runs.push(Run { x0: start, x1: x });
                        open = None;
                    }
                    _ => {}
                }
            }
            if let Some(start) = open {
                out.runs.push(Run {
                    x0: start,
                    x1: run.x1,
                });
            }
        }
        out.row_end.push(out.runs.len() as u32);
    }
}
