//! Frame → runs of in-gamut pixels, in one pass over the pixels.
//!
//! Equalisation (Section 3.1.1) only moves the value threshold, and the hue and
//! saturation test does not depend on it. So one pass computes, per pixel, the value
//! `max(r, g, b)` into the histogram and, for the pixels a cheap prefilter lets
//! through, the exact hue and saturation test, noting per 16-pixel chunk which
//! pixels pass and their value range. Once the histogram is complete the value
//! interval is known and the noted chunks become runs; only chunks the interval
//! cuts are read again. No HSV or equalised image is ever written.
//!
//! The stage hands on values: [`Classifier::scan`] gives a [`Scan`] (the frame it
//! read and its histogram); [`Scan::resolve`] applies each gamut's value interval
//! and gives a [`Classified`] pass, whose candidate runs later stages read and whose
//! [`Classified::cut`] re-cuts them at a stricter saturation floor. Each holds the
//! frame it came from, so no stage can be handed another frame's pixels.
//!
//! `pass` holds the pixel pass, `resolve` the value interval and the re-cut.

// Bounds: Bytes per row are at most 2^14·4, pixel and chunk counts below 2^28 (u32);
// histogram bins are indexed by u8 values into 256-entry arrays and chunk lanes by
// constants below `chunks_exact`'s length, so none of the indexing in the hot loops can
// fail; u16 prefilter products are at most 255·256.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

mod hue;
mod pass;
mod resolve;
#[cfg(test)]
mod tests;

pub(crate) use resolve::{Classified, SHARE_SAMPLE_STEP};

use crate::gamut::{ChromaTest, MAX_GAMUTS};
use crate::runs::{Runs, Window};
use crate::simd::{self, BitOps, Kernel};
use pass::{Band, BlockOut};
use std::sync::{Mutex, PoisonError};

/// Pixels tested exactly together when the prefilter lets any of them through:
/// short, so that one candidate pixel drags few others through the exact test.
const CHUNK: usize = simd::CHUNK;

/// What the pass's prefilter needs of one gamut's exact test.
#[derive(Debug, Clone, Copy)]
struct ChromaF {
    /// Saturation floor in 1/65536.
    s_lo: i64,
    /// Whether the hue range reaches the sectors where r, g, b is the largest
    /// channel (hue within 60° of 0°, 120°, 240°).
    sectors: [bool; 3],
}

impl ChromaF {
    fn new(t: &ChromaTest) -> Self {
        let (h_lo, h_hi, wraps, s_lo, _) = t.parts();
        // Sample the hue range in 1/16° steps (its own resolution); a grey pixel
        // (d = 0) has hue 0, in the r sector, which the sampling covers.
        let mut sectors = [false; 3];
        let full = 360 * crate::gamut::HUE_SCALE;
        for q in 0..full {
            let inside = if wraps {
                q >= h_lo || q <= h_hi
            } else {
                q >= h_lo && q <= h_hi
            };
            if inside {
                let deg = q / crate::gamut::HUE_SCALE;
                // Boundary hues (60°, 180°, 300°) belong to both neighbours.
                let near = |c: i32| {
                    let diff = (deg - c).rem_euclid(360);
                    diff <= 61 || diff >= 299
                };
                for (s, flag) in sectors.iter_mut().enumerate() {
                    *flag |= near(120 * s as i32);
                }
            }
        }
        Self { sectors, s_lo }
    }
}

/// Candidate runs of one gamut: pixels passing its full test, and, once the
/// recovery first asks for a stricter saturation floor or a hue window, the
/// saturation or hue code of each candidate in the window it looks in (read from
/// the frame once, so that further cuts do not read it again).
#[derive(Debug, Default, Clone)]
struct GamutCand {
    runs: Runs,
    /// Saturation of each candidate pixel of `s_win` in 1/255, rounded down, in
    /// run order; `s_win` is `None` until [`Classified::cut`] first needs it.
    s: Vec<u8>,
    s_win: Option<Window>,
    /// Each candidate pixel's place in the gamut's hue range, likewise (see `hue`).
    h: Vec<u8>,
    h_win: Option<Window>,
    /// Rows completed so far.
    rows: u32,
}

impl GamutCand {
    fn clear(&mut self) {
        self.runs.runs.clear();
        self.runs.row_end.clear();
        self.s.clear();
        self.s_win = None;
        self.h.clear();
        self.h_win = None;
        self.rows = 0;
    }

    /// Completes every row before `y` (no run is open between rows).
    fn end_rows_until(&mut self, y: u32) {
        while self.rows < y {
            // At most width/2 + 1 runs a row and 2^14 rows: the count fits in u32.
            self.runs.row_end.push(self.runs.runs.len() as u32);
            self.rows += 1;
        }
    }
}

/// Interleaved value histograms a band keeps (summed at the end).
const SUBS: usize = 8;

/// Most bands (threads) the pass is split into.
pub(crate) const MAX_THREADS: usize = 64;

/// The prefilter's thresholds, shared by all bands.
#[derive(Debug, Clone, Copy)]
struct Prefilter<'t> {
    s_lo_256: u16,
    /// 0xFF where r, g, b may be the largest channel.
    allow: [u8; 3],
    /// Least value a pixel may have ([`Classifier::set_value_floor`]).
    v_min: u8,
    kernel: Kernel,
    /// The exact hue and saturation tests, one a gamut.
    tests: &'t [ChromaTest],
    /// Whether the pass counts values into the histogram (see
    /// [`Classifier::scan_window`]'s `ranked`).
    ranked: bool,
}

/// Rows in one block of the pass: the unit the threads share out.
const BLOCK_ROWS: u32 = 8;

/// The classification stage for a fixed set of gamuts, with its per-frame state;
/// owned by the detector.
#[derive(Debug)]
pub(crate) struct Classifier {
    /// How rows are classified: the fastest kernel the CPU runs, asked once.
    kernel: Kernel,
    /// How a row's bits become runs, asked once.
    bit_ops: BitOps,
    cands: Vec<GamutCand>,
    /// The gamuts' exact tests (at most [`MAX_GAMUTS`]) and what the prefilter
    /// needs of each, made once with the classifier.
    tests: Vec<ChromaTest>,
    chroma: Vec<ChromaF>,
    /// The last pass's value histogram.
    hist: [u32; 256],
    /// The least value any gamut's value interval may start at (see
    /// [`Classifier::set_value_floor`]).
    value_floor: u8,
    /// One a thread.
    bands: Vec<Band>,
    /// One a block of rows; the first `n_blocks` hold the last pass's notes.
    blocks: Vec<Mutex<BlockOut>>,
    n_blocks: usize,
    /// The last pass's window: first row and column, and chunks a row.
    y_start: u32,
    x_start: u32,
    chunks_per_row: usize,
    /// `resolve`'s row scratch: one row's passing pixels as bits, and its runs'
    /// first pixels and ends, with room for [`simd::FLATTEN_SPARE`] more.
    row_bits: Vec<u16>,
    starts: Vec<u32>,
    ends: Vec<u32>,
}

impl Classifier {
    /// A classifier for the gamuts' exact `tests` (those past [`MAX_GAMUTS`] are
    /// ignored; the detector refuses more). Asks the CPU which kernels it runs.
    pub(crate) fn new(tests: &[ChromaTest]) -> Self {
        let tests = tests.get(..tests.len().min(MAX_GAMUTS)).unwrap_or(&[]);
        Self {
            kernel: Kernel::best(),
            bit_ops: BitOps::best(),
            // Sampling a hue range costs microseconds: once, here.
            chroma: tests.iter().map(ChromaF::new).collect(),
            tests: tests.to_vec(),
            cands: tests.iter().map(|_| GamutCand::default()).collect(),
            hist: [0; 256],
            value_floor: 0,
            bands: Vec::new(),
            blocks: Vec::new(),
            n_blocks: 0,
            y_start: 0,
            x_start: 0,
            chunks_per_row: 0,
            row_bits: Vec::new(),
            starts: Vec::new(),
            ends: Vec::new(),
        }
    }

    /// Reserves room for the worst case of a `width × height` frame with `threads`
    /// bands, so that the pass never allocates afterwards: every chunk noted, and
    /// every other pixel a run of its own.
    pub(crate) fn reserve(&mut self, width: u32, height: u32, threads: usize) {
        let (w, h) = (width as usize, height as usize);
        let runs = (w / 2 + 1) * h;
        let n_bands = threads.clamp(1, MAX_THREADS).min(h.max(1));
        self.bands.resize_with(n_bands, Band::default);
        let n_blocks = h.div_ceil(BLOCK_ROWS as usize);
        self.blocks.resize_with(n_blocks, Mutex::default);
        let rows = BLOCK_ROWS as usize;
        let cpr = w.div_ceil(CHUNK);
        self.row_bits.reserve(cpr);
        self.starts
            .reserve(cpr * CHUNK / 2 + 1 + simd::FLATTEN_SPARE);
        self.ends.reserve(cpr * CHUNK / 2 + 1 + simd::FLATTEN_SPARE);
        for block in &mut self.blocks {
            let out = block.get_mut().unwrap_or_else(PoisonError::into_inner);
            out.chunks.reserve(rows * cpr);
            out.busy.reserve(rows * cpr.div_ceil(64));
        }
        for band in &mut self.bands {
            band.win_max.reserve(w * 4);
            band.flag.reserve(w * 4);
            band.first_byte.reserve(w * 4);
            band.yuv_row.reserve(w * 3);
            band.vrow.reserve(w);
        }
        for c in &mut self.cands {
            c.runs.runs.reserve(runs);
            c.runs.row_end.reserve(h);
            c.s.reserve(w * h);
            c.h.reserve(w * h);
        }
    }

    /// The last pass's chunks with a passing pixel, by row and first pixel, read
    /// through the busy bits as `resolve` reads them (tests compare kernels); the
    /// entries of other chunks may be stale, so they are not looked at.
    #[cfg(test)]
    fn noted(&self) -> Vec<(u32, u32, simd::ChunkOut)> {
        let cpr = self.chunks_per_row;
        let mut out = Vec::new();
        for (k, slot) in self.blocks.iter().take(self.n_blocks).enumerate() {
            let block = slot.lock().unwrap();
            for (r, chunks) in block.chunks.chunks(cpr.max(1)).enumerate() {
                let busy = &block.busy[r * cpr.div_ceil(64)..][..cpr.div_ceil(64)];
                for (c, ch) in chunks.iter().enumerate() {
                    let flagged = busy[c / 64] >> (c % 64) & 1 == 1;
                    if flagged {
                        assert_ne!(ch.union(), 0, "busy chunk {c} has no pixel");
                        let y = self.y_start + k as u32 * BLOCK_ROWS + r as u32;
                        out.push((y, self.x_start + (c * CHUNK) as u32, *ch));
                    }
                }
            }
        }
        out
    }

    /// Pixels of value (largest channel) below `v` pass no gamut whatever the
    /// frame's histogram: the pass drops them with the prefilter, so that their
    /// chunks are neither tested nor noted. The detector sets the lowest its
    /// value floor may be held at (`value_floor_range.0`); every value interval
    /// `resolve` is given must then start at `v` or above, or the pixels below
    /// `v` in it are lost. 0 (the default) drops none.
    pub(crate) fn set_value_floor(&mut self, v: u8) {
        self.value_floor = v;
    }

    /// Uses `kernel` for the pass (tests compare kernels).
    #[cfg(test)]
    pub(crate) fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }
}
