//! Frame → runs of in-gamut pixels, in one pass over the pixels.
//!
//! Equalisation (Section 3.1.1) only moves the value threshold, and the hue and
//! saturation test does not depend on it. So one pass computes, per pixel, the value
//! `max(r, g, b)` into the histogram and, for the pixels a cheap prefilter lets
//! through, the exact hue and saturation test, noting per 16-pixel chunk which
//! pixels pass and their value range. Once the histogram is complete the value
//! interval is known and the noted chunks become runs; only chunks the interval
//! cuts are read again. No HSV or equalised image is ever written.

// Bounds: Bytes per row are at most 2^14·4, pixel and chunk counts below 2^28 (u32);
// histogram bins are indexed by u8 values into 256-entry arrays and chunk lanes by
// constants below `chunks_exact`'s length, so none of the indexing in the hot loops can
// fail; u16 prefilter products are at most 255·256.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use crate::frame::{Frame, PixelFormat};
use crate::gamut::ChromaTest;
use crate::simd::{self, ChunkOut, Kernel, Thresholds};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// A horizontal run of pixels `[x0, x1)` on one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// First pixel.
    pub x0: u32,
    /// One past the last pixel.
    pub x1: u32,
}

/// Runs of a whole frame, row by row. Owned by the detector and reused.
#[derive(Debug, Default, Clone)]
pub struct Runs {
    pub(crate) runs: Vec<Run>,
    /// `row_end[y]`: one past the index of row `y`'s last run.
    pub(crate) row_end: Vec<u32>,
}

impl Runs {
    /// Reserves room for the worst case of a `width × height` frame.
    pub(crate) fn reserve_for(&mut self, width: u32, height: u32) {
        self.runs
            .reserve((width as usize / 2 + 1) * height as usize);
        self.row_end.reserve(height as usize);
    }

    /// The runs of row `y` (empty past the last row).
    pub fn row(&self, y: usize) -> &[Run] {
        let start = if y == 0 {
            0
        } else {
            self.row_end.get(y - 1).copied().unwrap_or(0)
        };
        let end = self.row_end.get(y).copied().unwrap_or(start);
        self.runs.get(start as usize..end as usize).unwrap_or(&[])
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.row_end.len()
    }
    /// Total number of runs.
    pub fn len(&self) -> usize {
        self.runs.len()
    }
    /// Whether there are no runs.
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }
    /// Total pixels in runs.
    pub fn pixels(&self) -> u64 {
        self.runs.iter().map(|r| u64::from(r.x1 - r.x0)).sum()
    }
}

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

/// Most distinct gamuts one pattern may use (markers may each carry their own).
pub const MAX_GAMUTS: usize = simd::MAX_GAMUTS;

/// Candidate runs of one gamut: pixels passing its full test, and, once a stricter
/// saturation floor is first asked for, the saturation of each (read from the frame
/// once, so that further floors re-cut without reading it again).
#[derive(Debug, Default, Clone)]
struct GamutCand {
    runs: Runs,
    /// Saturation of each candidate pixel in 1/255, rounded down, in run order;
    /// empty until [`Classifier::finish`] first needs it.
    s: Vec<u8>,
    s_ready: bool,
    /// Rows completed so far.
    rows: u32,
}

impl GamutCand {
    fn clear(&mut self) {
        self.runs.runs.clear();
        self.runs.row_end.clear();
        self.s.clear();
        self.s_ready = false;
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
pub const MAX_THREADS: usize = 64;

/// The prefilter's thresholds, shared by all bands.
#[derive(Debug, Clone, Copy)]
struct Prefilter<'t> {
    s_lo_256: u16,
    /// 0xFF where r, g, b may be the largest channel.
    allow: [u8; 3],
    kernel: Kernel,
    /// The exact hue and saturation tests, one a gamut.
    tests: &'t [ChromaTest],
}

/// Rows in one block of the pass: the unit the threads share out.
const BLOCK_ROWS: u32 = 8;

/// What the pass notes in one block of rows: for each row, a bit set for each
/// chunk with a passing pixel and that chunk's [`ChunkOut`], so that `resolve`
/// visits those chunks alone.
#[derive(Debug, Default)]
struct BlockOut {
    /// Rows × chunks a row; only the entries of busy chunks are meaningful (the
    /// vector kernels leave the others as they were).
    chunks: Vec<ChunkOut>,
    /// Rows × words a row: bit c of a row's words is set when chunk c has a
    /// passing pixel.
    busy: Vec<u64>,
}

impl BlockOut {
    /// Sizes the block for `rows` rows of `chunks_per_row` chunks, within the room
    /// `Classifier::reserve` made. Every row's busy words, and the chunks they
    /// mark, are written by the pass, so nothing is cleared: a block that changes
    /// size (a tracking window, then a whole frame) only initialises the entries
    /// it gains.
    fn prepare(&mut self, rows: usize, chunks_per_row: usize) {
        let (n, words) = (rows * chunks_per_row, rows * chunks_per_row.div_ceil(64));
        self.chunks.resize(n, ChunkOut::EMPTY);
        self.busy.resize(words, 0);
    }
}

/// One thread's share of the pass: its histogram and its row scratch.
#[derive(Debug, Clone)]
struct Band {
    sub: [[u32; 256]; SUBS],
    /// Row scratch: max over each 3-byte window, and the prefilter's result there
    /// (the window max where it passes, kept ≥ 1; 0 where it fails).
    win_max: Vec<u8>,
    flag: Vec<u8>,
    /// 0xFF at each pixel's first byte of a row, 0 elsewhere (rebuilt when the row
    /// length changes).
    first_byte: Vec<u8>,
    /// One YUV row converted to RGB8.
    yuv_row: Vec<u8>,
    /// A vector kernel's values for one row.
    vrow: Vec<u8>,
}

impl Default for Band {
    fn default() -> Self {
        Self {
            sub: [[0; 256]; SUBS],
            win_max: Vec::new(),
            flag: Vec::new(),
            first_byte: Vec::new(),
            yuv_row: Vec::new(),
            vrow: Vec::new(),
        }
    }
}

impl Band {
    fn reset(&mut self) {
        self.sub = [[0; 256]; SUBS];
    }

    /// Scans `rows × cols` into the histogram and `out` (prepared for these rows).
    fn scan<const BPP: usize, const R: usize>(
        &mut self,
        frame: &Frame,
        rows: core::ops::Range<u32>,
        cols: core::ops::Range<u32>,
        pre: &Prefilter,
        out: &mut BlockOut,
    ) {
        let (c0, c1) = (cols.start as usize * BPP, cols.end as usize * BPP);
        let cpr = (cols.end - cols.start).div_ceil(CHUNK as u32) as usize;
        let wpr = cpr.div_ceil(64);
        let s_lo_256 = pre.s_lo_256;
        let [allow_r, allow_g, allow_b] = pre.allow;
        // The same thresholds by byte position within a pixel.
        let thr = Thresholds {
            s_lo_256,
            allow: if R == 0 {
                [allow_r, allow_g, allow_b]
            } else {
                [allow_b, allow_g, allow_r]
            },
        };
        let mut yuv_row = core::mem::take(&mut self.yuv_row);
        let rows_of_chunks = out.chunks.chunks_mut(cpr.max(1));
        let rows_of_busy = out.busy.chunks_mut(wpr.max(1));
        for ((y, chunks), busy) in rows.zip(rows_of_chunks).zip(rows_of_busy) {
            let full = frame.row_packed(y, &mut yuv_row);
            let row = full.get(c0..c1.min(full.len())).unwrap_or(&[]);
            let vector = pre.kernel != Kernel::Portable
                && self.scan_row_vector::<BPP, R>(row, &thr, pre, chunks, busy);
            if !vector {
                self.scan_row_portable::<BPP, R>(row, &thr, pre, chunks);
                for (word, group) in busy.iter_mut().zip(chunks.chunks(64)) {
                    let mut bits = 0u64;
                    for (c, ch) in group.iter().enumerate() {
                        bits |= u64::from(ch.union() != 0) << c;
                    }
                    *word = bits;
                }
            }
        }
        self.yuv_row = yuv_row;
    }

    /// One row by the portable loops: the value histogram, and each chunk's exact
    /// bits and value range into `chunks`.
    fn scan_row_portable<const BPP: usize, const R: usize>(
        &mut self,
        row: &[u8],
        thr: &Thresholds,
        pre: &Prefilter,
        chunks: &mut [ChunkOut],
    ) {
        chunks.fill(ChunkOut::EMPTY);
        let n_bytes = row.len();
        let s_lo_256 = thr.s_lo_256;
        let [allow_r, allow_g, allow_b] = pre.allow;
        self.win_max.resize(n_bytes, 0);
        self.flag.resize(n_bytes, 0);
        // The last two positions are no pixel's first byte; the chunk maxima
        // read them, so keep them 0.
        for f in self.flag.iter_mut().rev().take(2) {
            *f = 0;
        }
        if self.first_byte.len() != n_bytes {
            self.first_byte.clear();
            self.first_byte
                .extend((0..n_bytes).map(|i| if i % BPP == 0 { 0xFF } else { 0 }));
        }
        // Max and min over every window of 3 bytes: at a pixel's first byte the
        // window is exactly its colour bytes (alpha is the 4th). Plain slices
        // zipped so the loop vectorises at full byte width.
        if n_bytes >= 3 {
            let (a, b2, c2) = (&row[..n_bytes - 2], &row[1..n_bytes - 1], &row[2..]);
            for ((((mx, f), (&x0, &x1)), &x2), &first) in self
                .win_max
                .iter_mut()
                .zip(self.flag.iter_mut())
                .zip(a.iter().zip(b2.iter()))
                .zip(c2.iter())
                .zip(self.first_byte.iter())
            {
                let hi = x0.max(x1).max(x2);
                let lo = x0.min(x1).min(x2);
                *mx = hi;
                let d = u16::from(hi - lo);
                let pass = if d * 256 >= s_lo_256 * u16::from(hi) {
                    0xFF
                } else {
                    0
                };
                let (r, b) = if R == 0 { (x0, x2) } else { (x2, x0) };
                let sector = (if r == hi { allow_r } else { 0 })
                    | (if x1 == hi { allow_g } else { 0 })
                    | (if b == hi { allow_b } else { 0 });
                *f = hi.max(1) & pass & sector & first;
            }
        }
        for (c, ((mxc, fc), out)) in self
            .win_max
            .chunks(CHUNK * BPP)
            .zip(self.flag.chunks(CHUNK * BPP))
            .zip(chunks.iter_mut())
            .enumerate()
        {
            // Histogram with four interleaved counters, so repeated values do not
            // serialise on one counter.
            let mut quads_v = mxc.chunks_exact(4 * BPP);
            for qv in &mut quads_v {
                self.sub[0][usize::from(qv[0])] += 1;
                self.sub[1][usize::from(qv[BPP])] += 1;
                self.sub[2][usize::from(qv[2 * BPP])] += 1;
                self.sub[3][usize::from(qv[3 * BPP])] += 1;
            }
            for pv in quads_v.remainder().chunks(BPP) {
                self.sub[0][usize::from(pv.first().copied().unwrap_or(0))] += 1;
            }
            if max_byte(fc) > 0 {
                let mut mask = 0u16;
                for (i, px) in fc.chunks(BPP).enumerate().take(CHUNK) {
                    if px.first().is_some_and(|&f| f != 0) {
                        mask |= 1 << i;
                    }
                }
                let at = c * CHUNK * BPP;
                let px = row.get(at..(at + CHUNK * BPP).min(n_bytes)).unwrap_or(&[]);
                note::<BPP, R>(px, mask, pre.tests, out);
            }
        }
    }

    /// One row by a vector kernel: the value histogram from the kernel's values,
    /// the busy chunks and their bits straight from the kernel. `false` when the
    /// kernel declined the row.
    fn scan_row_vector<const BPP: usize, const R: usize>(
        &mut self,
        row: &[u8],
        thr: &Thresholds,
        pre: &Prefilter,
        chunks: &mut [ChunkOut],
        busy: &mut [u64],
    ) -> bool {
        let n = row.len() / BPP;
        self.vrow.resize(n, 0);
        let (v, tests) = (&mut self.vrow, pre.tests);
        if !simd::classify_row::<BPP, R>(pre.kernel, row, thr, tests, v, chunks, busy) {
            return false;
        }
        // Eight interleaved counters: neighbouring pixels often share a value,
        // and increments of one counter would wait on each other.
        let mut groups = self.vrow.chunks_exact(SUBS);
        for q in &mut groups {
            for (sub, &v) in self.sub.iter_mut().zip(q) {
                sub[usize::from(v)] += 1;
            }
        }
        for &v in groups.remainder() {
            self.sub[0][usize::from(v)] += 1;
        }
        true
    }
}

/// The portable path's exact stage: each gamut's hue and saturation test on the
/// pixels of `mask` in one chunk (`px`, its bytes, while they are in cache).
#[inline]
fn note<const BPP: usize, const R: usize>(
    px: &[u8],
    mask: u16,
    tests: &[ChromaTest],
    out: &mut ChunkOut,
) {
    let (ri, bi) = if R == 0 { (0, 2) } else { (2, 0) };
    let mut bits = mask;
    while bits != 0 {
        let i = bits.trailing_zeros();
        bits &= bits - 1;
        let Some(p) = px.get(i as usize * BPP..i as usize * BPP + 3) else {
            continue;
        };
        let (r, g, b) = (p[ri], p[1], p[bi]);
        out.mark(
            simd::exact_pixel(r, g, b, tests),
            i as usize,
            r.max(g).max(b),
        );
    }
}

/// Per-frame classification state, owned by the detector.
#[derive(Debug, Default)]
pub struct Classifier {
    /// How rows are classified: the fastest kernel the CPU runs.
    kernel: Kernel,
    cands: Vec<GamutCand>,
    tests: Vec<ChromaTest>,
    chroma: Vec<ChromaF>,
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
    /// Reserves room for the worst case of a `width × height` frame with `gamuts`
    /// gamuts and `threads` bands, so that the pass never allocates afterwards:
    /// every chunk noted, and every other pixel a run of its own.
    pub(crate) fn reserve(&mut self, width: u32, height: u32, gamuts: usize, threads: usize) {
        let (w, h) = (width as usize, height as usize);
        let runs = (w / 2 + 1) * h;
        self.chroma.reserve(MAX_GAMUTS);
        self.tests.reserve(MAX_GAMUTS);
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
        self.cands
            .resize_with(gamuts.min(MAX_GAMUTS), GamutCand::default);
        for c in &mut self.cands {
            c.runs.runs.reserve(runs);
            c.runs.row_end.reserve(h);
            c.s.reserve(w * h);
        }
    }

    /// The last pass's chunks with a passing pixel, by row and first pixel, read
    /// through the busy bits as `resolve` reads them (tests compare kernels); the
    /// entries of other chunks may be stale, so they are not looked at.
    #[cfg(test)]
    fn noted(&self) -> Vec<(u32, u32, ChunkOut)> {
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

    /// Uses `kernel` for the pass (tests compare kernels).
    #[cfg(test)]
    pub(crate) fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }

    /// The pass over the pixels: fills `hist` with the value histogram of the whole
    /// frame and notes the chunks whose pixels may pass one of `tests` (at most
    /// [`MAX_GAMUTS`]), with the exact test already run on them.
    /// [`Classifier::resolve`] then applies the value interval.
    pub(crate) fn scan(
        &mut self,
        frame: &Frame,
        tests: &[ChromaTest],
        threads: usize,
        hist: &mut [u32; 256],
    ) {
        let rows = 0..frame.height();
        self.scan_window(frame, tests, threads, rows, 0..frame.width(), hist);
    }

    /// [`Classifier::scan`] restricted to a window of rows and columns (the
    /// histogram then counts the window only).
    pub(crate) fn scan_window(
        &mut self,
        frame: &Frame,
        tests: &[ChromaTest],
        threads: usize,
        rows: core::ops::Range<u32>,
        cols: core::ops::Range<u32>,
        hist: &mut [u32; 256],
    ) {
        let rows = rows.start.min(frame.height())..rows.end.min(frame.height());
        let cols = cols.start.min(frame.width())..cols.end.min(frame.width());
        let tests = tests.get(..tests.len().min(MAX_GAMUTS)).unwrap_or(&[]);
        if self.tests != tests || self.chroma.len() != tests.len() {
            // Sampling a hue range costs microseconds: only when the gamuts change.
            self.chroma.clear();
            self.chroma.extend(tests.iter().map(ChromaF::new));
            self.tests.clear();
            self.tests.extend_from_slice(tests);
        }
        // Conservative saturation prefilter in 16-bit lanes: d·65536 ≥ s_lo·max
        // implies d·256 ≥ ⌊s_lo/256⌋·max, so a pixel failing the latter fails the
        // exact test too. With several gamuts the loosest bound serves.
        let s_lo_min = self
            .chroma
            .iter()
            .map(|c| c.s_lo.clamp(0, 1 << 16) as u32)
            .min()
            .unwrap_or(0);
        let s_lo_256 = (s_lo_min / 256).min(256) as u16;
        // Which channel may be the largest: a hue range that stays within one
        // sector (r, g or b largest) rules out the other channels' pixels with
        // three byte compares. 0xFF where allowed.
        let allow = |s: usize| {
            if self.chroma.iter().any(|c| c.sectors[s]) {
                0xFFu8
            } else {
                0
            }
        };
        let pre = Prefilter {
            s_lo_256,
            allow: [allow(0), allow(1), allow(2)],
            kernel: self.kernel,
            tests,
        };
        // Blocks of rows, taken in turn by whichever thread is free. The caller's
        // thread starts at once; helpers join when they wake (which takes longer
        // than a frame's pass on some machines), so a late helper costs nothing.
        // Each block is scanned exactly as one pass would scan its rows and the
        // blocks are read in row order, so the result is the same bit for bit
        // whatever the thread count; the histogram is a sum, in any order.
        let h = rows.end.saturating_sub(rows.start);
        let n_blocks = h.div_ceil(BLOCK_ROWS) as usize;
        if self.blocks.len() < n_blocks {
            // Only when `reserve` was not called for this size (the detector
            // always calls it): grow, once.
            self.blocks.resize_with(n_blocks, Mutex::default);
        }
        self.n_blocks = n_blocks;
        self.y_start = rows.start;
        self.x_start = cols.start;
        let cpr = (cols.end - cols.start).div_ceil(CHUNK as u32) as usize;
        self.chunks_per_row = cpr;
        let n_bands = threads.clamp(1, MAX_THREADS).min(n_blocks).max(1);
        if self.bands.len() < n_bands {
            // Only when `reserve` was not called for this thread count.
            self.bands.resize_with(n_bands, Band::default);
        }
        // Never shrunk: a one-thread window scan between two-thread frames keeps
        // the other band's buffers.
        let bands = self.bands.get_mut(..n_bands).unwrap_or(&mut []);
        let next = AtomicUsize::new(0);
        let blocks = self.blocks.get(..n_blocks).unwrap_or(&[]);
        let work = |band: &mut Band| {
            band.reset();
            loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(slot) = blocks.get(k) else { break };
                let mut out = slot.lock().unwrap_or_else(PoisonError::into_inner);
                let y0 = (rows.start + k as u32 * BLOCK_ROWS).min(rows.end);
                let y1 = (y0 + BLOCK_ROWS).min(rows.end);
                out.prepare((y1 - y0) as usize, cpr);
                let (c, o) = (cols.clone(), &mut *out);
                match frame.format() {
                    PixelFormat::Rgb8 | PixelFormat::I420 | PixelFormat::Nv12 => {
                        band.scan::<3, 0>(frame, y0..y1, c, &pre, o)
                    }
                    PixelFormat::Bgr8 => band.scan::<3, 2>(frame, y0..y1, c, &pre, o),
                    PixelFormat::Rgba8 => band.scan::<4, 0>(frame, y0..y1, c, &pre, o),
                    PixelFormat::Bgra8 => band.scan::<4, 2>(frame, y0..y1, c, &pre, o),
                }
            }
        };
        match bands.split_first_mut() {
            #[cfg(feature = "rayon")]
            Some((own, helpers)) if !helpers.is_empty() => {
                rayon::in_place_scope(|s| {
                    for helper in helpers {
                        s.spawn(|_| work(helper));
                    }
                    work(own);
                });
            }
            // Without `rayon` the first band takes every block (the shared counter
            // hands them out) and the others stay zero.
            Some((own, _)) => work(own),
            None => {}
        }
        *hist = [0; 256];
        for band in self.bands.iter().take(n_bands) {
            for sub in &band.sub {
                for (h, &c) in hist.iter_mut().zip(sub.iter()) {
                    *h += c;
                }
            }
        }
    }

    /// Gamut runs from the noted chunks, now that the value interval of each gamut
    /// (`None`: the gamut selects nothing this frame) is known: the pass already
    /// ran the exact hue and saturation test, so only the value is checked here,
    /// from each chunk's value range; only chunks the interval cuts are read again.
    pub(crate) fn resolve(&mut self, frame: &Frame, v_ranges: &[Option<(u8, u8)>]) {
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
                            let exact = ch.exact.get(g).copied().unwrap_or(0);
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
                    let n =
                        simd::row_runs(bits, words, self.x_start, &mut self.starts, &mut self.ends);
                    let starts = self.starts.get(..n).unwrap_or(&[]);
                    let ends = self.ends.get(..n).unwrap_or(&[]);
                    cand.runs
                        .runs
                        .extend(starts.iter().zip(ends).map(|(&x0, &x1)| Run { x0, x1 }));
                }
            }
            cand.end_rows_until(height);
        }
    }

    /// Cuts gamut `g`'s candidate runs to the pixels whose saturation (1/255) is at
    /// least `s_min`; `frame` is the frame the last pass classified.
    pub(crate) fn finish(&mut self, frame: &Frame, g: usize, s_min: u8, out: &mut Runs) {
        out.runs.clear();
        out.row_end.clear();
        let Some(cand) = self.cands.get_mut(g) else {
            return;
        };
        if s_min == 0 {
            out.runs.extend_from_slice(&cand.runs.runs);
            out.row_end.extend_from_slice(&cand.runs.row_end);
            return;
        }
        if !cand.s_ready {
            // First stricter floor this frame: the candidates' saturations, once.
            cand.s.clear();
            for y in 0..cand.runs.rows() {
                for run in cand.runs.row(y) {
                    let len = (run.x1 - run.x0) as usize;
                    frame.for_rgb_pieces(y as u32, run.x0, len, |piece| {
                        cand.s.extend(piece.iter().map(|c| {
                            simd::saturation_255(c[0].max(c[1]).max(c[2]), c[0].min(c[1]).min(c[2]))
                        }));
                    });
                }
            }
            cand.s_ready = true;
        }
        let cand = &*cand;
        let mut k = 0usize;
        for y in 0..cand.runs.rows() {
            for run in cand.runs.row(y) {
                let len = (run.x1 - run.x0) as usize;
                let sats = cand.s.get(k..k + len).unwrap_or(&[]);
                k += len;
                let mut open: Option<u32> = None;
                for (i, &s) in sats.iter().enumerate() {
                    let x = run.x0 + i as u32;
                    match (s >= s_min, open) {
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
}

/// The largest byte, sixteen lanes at a time.
#[inline(always)]
fn max_byte(bytes: &[u8]) -> u8 {
    let mut lanes = [0u8; 16];
    let mut blocks = bytes.chunks_exact(16);
    for b in &mut blocks {
        for (l, &x) in lanes.iter_mut().zip(b) {
            *l = (*l).max(x);
        }
    }
    let tail = blocks.remainder().iter().copied().max().unwrap_or(0);
    lanes.iter().copied().max().unwrap_or(0).max(tail)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blobs::Labeller;
    use crate::gamut::{Gamut, Preset};

    use crate::simd::test_bytes as bytes;

    /// Grey with red rectangles: runs that cross chunk boundaries, end at chunk
    /// ends, touch the row ends, and rows whose chunks are skipped.
    fn sparse(w: u32, h: u32) -> Vec<u8> {
        let mut buf = vec![100u8; (w * h * 3) as usize];
        let rnd = bytes(400, 11);
        for k in 0..100 {
            let x0 = u32::from(rnd[4 * k]) * w / 256;
            let y0 = u32::from(rnd[4 * k + 1]) * h / 256;
            let (rw, rh) = (
                1 + u32::from(rnd[4 * k + 2]) / 6,
                1 + u32::from(rnd[4 * k + 3]) / 40,
            );
            for y in y0..(y0 + rh).min(h) {
                for x in x0..(x0 + rw).min(w) {
                    let i = ((y * w + x) * 3) as usize;
                    buf[i..i + 3].copy_from_slice(&[225, 35, 40]);
                }
            }
        }
        buf
    }

    #[test]
    fn reciprocal_division_is_exact() {
        for v in 1..256u64 {
            for n in 0..(255 * 255 + 1) {
                assert_eq!((n * simd::RECIPROCAL[v as usize]) >> 32, n / v, "{n} / {v}");
            }
        }
    }

    #[test]
    fn lane_test_equals_integer_reference_on_sparse_scene() {
        let (w, h) = (203u32, 40u32);
        let buf = sparse(w, h);
        check_against_reference(&buf, w, h, &[Preset::Red]);
    }

    #[test]
    fn lane_test_equals_integer_reference() {
        let (w, h) = (197u32, 31u32);
        let buf = bytes((w * h * 3) as usize, 7);
        check_against_reference(
            &buf,
            w,
            h,
            &[
                Preset::Red,
                Preset::Green,
                Preset::Blue,
                Preset::Yellow,
                Preset::Magenta,
            ],
        );
    }

    fn check_against_reference(buf: &[u8], w: u32, h: u32, presets: &[Preset]) {
        for kernel in Kernel::available() {
            check_kernel(buf, w, h, presets, kernel);
        }
    }

    fn check_kernel(buf: &[u8], w: u32, h: u32, presets: &[Preset], kernel: Kernel) {
        let frame = Frame::rgb8(buf, w, h, w as usize * 3).unwrap();
        for &preset in presets {
            let g = Gamut::preset(preset);
            let t = g.chroma_test();
            let mut cl = Classifier::default();
            cl.set_kernel(kernel);
            let mut hist = [0u32; 256];
            cl.scan(&frame, &[t], 1, &mut hist);
            let mut want_hist = [0u32; 256];
            for p in buf.chunks_exact(3) {
                want_hist[usize::from(p[0].max(p[1]).max(p[2]))] += 1;
            }
            assert_eq!(hist, want_hist);
            let v = (64u8, 250u8);
            let mut runs = Runs::default();
            cl.resolve(&frame, &[Some(v)]);
            // Floors in the order the detector's retries use them, and back to 0.
            for s_min in [0u8, 115, 150, 200, 0] {
                cl.finish(&frame, 0, s_min, &mut runs);
                for y in 0..h {
                    let mut want = vec![false; w as usize];
                    for x in 0..w {
                        let [r, gg, b] = frame.rgb_at(x, y).unwrap();
                        let val = r.max(gg).max(b);
                        let sat = simd::saturation_255(val, r.min(gg).min(b));
                        want[x as usize] =
                            t.accepts(r, gg, b) && val >= v.0 && val <= v.1 && sat >= s_min;
                    }
                    let mut got = vec![false; w as usize];
                    for run in runs.row(y as usize) {
                        for x in run.x0..run.x1 {
                            got[x as usize] = true;
                        }
                    }
                    assert_eq!(got, want, "{kernel:?} {preset:?} s_min {s_min} row {y}");
                }
            }
        }
    }

    #[test]
    fn formats_classify_alike() {
        let (w, h) = (70u32, 9u32);
        let rgb = bytes((w * h * 3) as usize, 3);
        let mut bgra = Vec::new();
        for p in rgb.chunks_exact(3) {
            bgra.extend_from_slice(&[p[2], p[1], p[0], 0]);
        }
        let t = Gamut::preset(Preset::Red).chroma_test();
        let run = |f: Frame, kernel: Kernel| {
            let mut cl = Classifier::default();
            cl.set_kernel(kernel);
            let mut hist = [0u32; 256];
            cl.scan(&f, &[t], 1, &mut hist);
            let mut r = Runs::default();
            cl.resolve(&f, &[Some((0, 255))]);
            cl.finish(&f, 0, 0, &mut r);
            (hist, r.runs, r.row_end)
        };
        for kernel in Kernel::available() {
            let a = run(Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap(), kernel);
            let b = run(
                Frame::new(&bgra, w, h, w as usize * 4, PixelFormat::Bgra8).unwrap(),
                kernel,
            );
            assert_eq!(a, b, "{kernel:?}");
        }
    }

    /// The vector kernels note exactly the chunks, masks and histogram the portable
    /// loops do, on a whole scene-like frame in every packed format and with
    /// windows whose edges cut chunks.
    #[test]
    fn kernels_note_what_portable_notes() {
        let (w, h) = (203u32, 40u32);
        let rgb = sparse(w, h);
        let noise = bytes((w * h * 3) as usize, 5);
        let tests = [
            Gamut::preset(Preset::Red).chroma_test(),
            Gamut::preset(Preset::Green).chroma_test(),
        ];
        for buf in [&rgb, &noise] {
            let mut rgba = Vec::new();
            let mut bgr = Vec::new();
            for p in buf.chunks_exact(3) {
                rgba.extend_from_slice(&[p[0], p[1], p[2], 7]);
                bgr.extend_from_slice(&[p[2], p[1], p[0]]);
            }
            let frames = [
                Frame::rgb8(buf, w, h, w as usize * 3).unwrap(),
                Frame::new(&bgr, w, h, w as usize * 3, PixelFormat::Bgr8).unwrap(),
                Frame::new(&rgba, w, h, w as usize * 4, PixelFormat::Rgba8).unwrap(),
            ];
            for f in &frames {
                for (rows, cols) in [(0..h, 0..w), (3..29, 5..150), (0..h, 17..18)] {
                    let mut got = Vec::new();
                    for kernel in Kernel::available() {
                        let mut cl = Classifier::default();
                        cl.set_kernel(kernel);
                        let mut hist = [0u32; 256];
                        cl.scan_window(f, &tests, 1, rows.clone(), cols.clone(), &mut hist);
                        got.push((hist, cl.noted()));
                    }
                    for g in &got[1..] {
                        assert_eq!(g, &got[0], "{:?} {rows:?} {cols:?}", f.format());
                    }
                }
            }
        }
    }

    /// Rows of mixed texture: colour noise, short and long coloured segments, a
    /// red pixel every other pixel (the most runs a row can have), solid red, or
    /// grey, by row.
    fn mixed(w: u32, h: u32, seed: u64) -> Vec<u8> {
        let rnd = bytes((w * h * 4) as usize + 64, seed);
        let mut k = 0usize;
        let mut next = |m: u32| {
            k = (k + 1) % rnd.len();
            u32::from(rnd[k]) % m
        };
        let mut buf = vec![100u8; (w * h * 3) as usize];
        for y in 0..h {
            let mut x = 0u32;
            while x < w {
                let i = ((y * w + x) * 3) as usize;
                let mut len = 1;
                match (u64::from(y) + seed) % 6 {
                    0 => {
                        for c in 0..3 {
                            buf[i + c] = match next(256) as u8 {
                                b if b % 8 == 0 => 0,
                                b if b % 8 == 1 => 255,
                                b => b,
                            };
                        }
                    }
                    style @ (1 | 2) => {
                        len = 1 + next(if style == 1 { 8 } else { 200 });
                        let v = 40 + next(216) as u8;
                        let px = match next(4) {
                            0 => [v, v / 8, v / 7],
                            1 => [v / 9, v, v / 6],
                            2 => [v, v / 10, v],
                            _ => [v / 2, v / 2, v / 2],
                        };
                        for xx in x..(x + len).min(w) {
                            let j = ((y * w + xx) * 3) as usize;
                            let r = (i32::from(px[0]) + next(30) as i32 - 15).clamp(0, 255) as u8;
                            buf[j..j + 3].copy_from_slice(&[r, px[1], px[2]]);
                        }
                    }
                    3 if x % 2 == 1 => {}
                    3 | 4 => buf[i..i + 3].copy_from_slice(&[60 + next(190) as u8, 10, 12]),
                    _ => {}
                }
                x += len;
            }
        }
        buf
    }

    /// The runs `resolve` and `finish` give equal a pixel-by-pixel reference,
    /// and both labellings agree on them, for: rows up to the widest frame
    /// (16384 px, so every word of the busy bits is used), windows whose columns
    /// start and end inside chunks, four gamuts, value intervals that cut chunks
    /// or select nothing, a stricter saturation floor, packed RGB and BGRA, every
    /// kernel and one or three threads.
    #[test]
    fn runs_equal_pixel_reference_on_windows_wide_rows_and_gamuts() {
        let tests: Vec<ChromaTest> = [
            Gamut::preset(Preset::Red),
            Gamut::preset(Preset::Green),
            Gamut::preset(Preset::Magenta),
            Gamut::new((0.0, 360.0), (0.2, 1.0), (0.0, 1.0)).unwrap(),
        ]
        .iter()
        .map(Gamut::chroma_test)
        .collect();
        let intervals: [[Option<(u8, u8)>; 4]; 3] = [
            [
                Some((64, 250)),
                Some((0, 255)),
                Some((130, 140)),
                Some((90, 180)),
            ],
            [None, Some((100, 101)), Some((0, 255)), Some((200, 255))],
            [Some((0, 255)), None, None, Some((1, 254))],
        ];
        for (w, h) in [(16384u32, 6u32), (4097, 9), (1025, 7), (33, 3), (16, 2)] {
            let rgb = mixed(w, h, u64::from(w));
            let bgra: Vec<u8> = rgb
                .chunks_exact(3)
                .flat_map(|p| [p[2], p[1], p[0], 9])
                .collect();
            let frames = [
                Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap(),
                Frame::new(&bgra, w, h, w as usize * 4, PixelFormat::Bgra8).unwrap(),
            ];
            let windows = [
                (0..h, 0..w),
                (1..h, 37.min(w - 1)..w.saturating_sub(5).max(38.min(w))),
                (0..h, (w - 1)..w),
                (0..h, 5.min(w - 1)..(5 + 4096 + 63).min(w)),
            ];
            // One classifier for each kernel and thread count, reused over both
            // frames, every window and every interval: the pass leaves entries of
            // chunks without a passing pixel as they were, so a stale entry read
            // anywhere would show here.
            for (kernel, threads) in Kernel::available()
                .into_iter()
                .flat_map(|k| [1usize, 3].map(|t| (k, t)))
            {
                let mut cl = Classifier::default();
                cl.reserve(w, h, 4, threads);
                cl.set_kernel(kernel);
                let mut cases = Vec::new();
                for f in &frames {
                    for win in windows.clone() {
                        for vr in &intervals {
                            cases.push((f, win.clone(), vr));
                        }
                    }
                }
                for (f, (rows, cols), vr) in cases {
                    {
                        let mut hist = [0u32; 256];
                        cl.scan_window(f, &tests, threads, rows.clone(), cols.clone(), &mut hist);
                        cl.resolve(f, vr);
                        for (g, s_min) in (0..4).flat_map(|g| [(g, 0u8), (g, 150)]) {
                            let mut runs = Runs::default();
                            cl.finish(f, g, s_min, &mut runs);
                            assert_eq!(runs.rows(), h as usize);
                            for y in 0..h {
                                let mut want = vec![false; w as usize];
                                if let (true, Some((lo, hi))) = (rows.contains(&y), vr[g]) {
                                    for x in cols.clone() {
                                        let [r, gg, b] = f.rgb_at(x, y).unwrap();
                                        let v = r.max(gg).max(b);
                                        let sat = simd::saturation_255(v, r.min(gg).min(b));
                                        want[x as usize] = tests[g].accepts(r, gg, b)
                                            && (lo..=hi).contains(&v)
                                            && sat >= s_min;
                                    }
                                }
                                let mut got = vec![false; w as usize];
                                let mut end = None;
                                for run in runs.row(y as usize) {
                                    // Runs are non-empty, ordered and maximal.
                                    assert!(run.x0 < run.x1 && end.is_none_or(|e| run.x0 > e));
                                    end = Some(run.x1);
                                    got[run.x0 as usize..run.x1 as usize].fill(true);
                                }
                                assert!(
                                    got == want,
                                    "{kernel:?} {w}x{h} {:?} threads {threads} rows {rows:?} \
                                     cols {cols:?} {vr:?} gamut {g} s_min {s_min} y {y}",
                                    f.format()
                                );
                            }
                            let mut by_runs = Vec::new();
                            let n = Labeller::default().label(&runs, h, 1 << 20, 0, &mut by_runs);
                            for room in [1 << 20, 5] {
                                let mut l = Labeller::default();
                                l.reserve(runs.len(), room);
                                let mut blobs = Vec::new();
                                assert_eq!(l.label(&runs, h, 1 << 20, 0, &mut blobs), n);
                                assert_eq!(blobs, by_runs);
                            }
                        }
                    }
                }
            }
        }
    }
}
