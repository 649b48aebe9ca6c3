//! The pass over the pixels: each row's values into the histogram and, per
//! 16-pixel chunk, which pixels pass each gamut's hue and saturation test, by a
//! vector kernel where the CPU has one and by portable loops otherwise. Blocks of
//! rows are shared out to the threads.

use super::{Classifier, Prefilter, BLOCK_ROWS, CHUNK, MAX_THREADS, SUBS};
use crate::frame::{Frame, PixelFormat};
use crate::gamut::ChromaTest;
use crate::simd::{self, ChunkOut, Kernel, Thresholds};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// A finished pass over one frame: the frame it read and its value histogram;
/// [`Scan::resolve`] turns it into runs once each gamut's value interval is known.
#[derive(Debug)]
pub(crate) struct Scan<'p> {
    pub(super) cl: &'p mut Classifier,
    pub(super) frame: &'p Frame<'p>,
}

impl Scan<'_> {
    /// The value histogram of the pixels the pass read.
    pub(crate) fn hist(&self) -> &[u32; 256] {
        &self.cl.hist
    }
}

/// What the pass notes in one block of rows: for each row, a bit set for each
/// chunk with a passing pixel and that chunk's [`ChunkOut`], so that `resolve`
/// visits those chunks alone.
#[derive(Debug, Default)]
pub(super) struct BlockOut {
    /// Rows × chunks a row; only the entries of busy chunks are meaningful (the
    /// vector kernels leave the others as they were).
    pub(super) chunks: Vec<ChunkOut>,
    /// Rows × words a row: bit c of a row's words is set when chunk c has a
    /// passing pixel.
    pub(super) busy: Vec<u64>,
}

impl BlockOut {
    /// Sizes the block for `rows` rows of `chunks_per_row` chunks, within the room
    /// `Classifier::reserve` made. Every row's busy words, and the chunks they
    /// mark, are written by the pass, so nothing is cleared: a block that changes
    /// size (a tracking window, then a whole frame) only initialises the entries
    /// it gains.
    #[inline]
    fn prepare(&mut self, rows: usize, chunks_per_row: usize) {
        let (n, words) = (rows * chunks_per_row, rows * chunks_per_row.div_ceil(64));
        self.chunks.resize(n, ChunkOut::EMPTY);
        self.busy.resize(words, 0);
    }
}

/// The value histogram counts every this many rows of the frame, and every
/// [`HIST_COL_STEP`]-th pixel of those rows (the even ones). It only ranks the
/// frame's values (the equalisation of Sec. 3.1.1): on the 40 real-photograph
/// bench frames the equalised level of every value from a quarter of the
/// pixels so taken is within one level of the whole frame's (every fourth row
/// and every other pixel: up to 6 levels off). Counting every pixel of every
/// other row took 1.2 M of the 4.8 M instructions of a found 1280×720 bench
/// frame (`p1_04_00_grass`); a quarter of the pixels take 0.7 M.
pub(crate) const HIST_ROW_STEP: u32 = 2;

/// See [`HIST_ROW_STEP`]; a row's pixels are counted from its first (the
/// window's first column).
pub(crate) const HIST_COL_STEP: usize = 2;

/// [`Classifier::scan_reach`] widens its window's columns to multiples of this
/// many pixels: the AVX2 kernel's block (NEON's is half of it). Even, as the
/// histogram's columns must be.
pub(super) const REACH_COL_BLOCK: u32 = 2 * CHUNK as u32;
const _: () = assert!((REACH_COL_BLOCK as usize).is_multiple_of(HIST_COL_STEP));

/// One thread's share of the pass: its histogram and its row scratch.
#[derive(Debug, Clone)]
pub(super) struct Band {
    sub: [[u32; 256]; SUBS],
    /// Row scratch: max over each 3-byte window, and the prefilter's result there
    /// (the window max where it passes, kept ≥ 1; 0 where it fails).
    pub(super) win_max: Vec<u8>,
    pub(super) flag: Vec<u8>,
    /// 0xFF at each pixel's first byte of a row, 0 elsewhere (rebuilt when the row
    /// length changes).
    pub(super) first_byte: Vec<u8>,
    /// One YUV row converted to RGB8.
    pub(super) yuv_row: Vec<u8>,
    /// A vector kernel's values for one row.
    pub(super) vrow: Vec<u8>,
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
    // `#[inline]` here, on `scan_row_vector`, `BlockOut::prepare` and
    // `simd::values_row`: the pass's pieces stay inlined whichever codegen
    // unit the compiler files them in (an unrelated change once split them
    // apart, and a found frame cost 0.5 % more instructions).
    #[inline]
    fn scan<const BPP: usize, const R: usize>(
        &mut self,
        frame: &Frame,
        rows: core::ops::Range<u32>,
        cols: core::ops::Range<u32>,
        pre: &Prefilter,
        out: &mut BlockOut,
    ) {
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
            v_min: pre.v_min,
        };
        let mut yuv_row = core::mem::take(&mut self.yuv_row);
        let rows_of_chunks = out.chunks.chunks_mut(cpr.max(1));
        let rows_of_busy = out.busy.chunks_mut(wpr.max(1));
        for ((y, chunks), busy) in rows.zip(rows_of_chunks).zip(rows_of_busy) {
            let row = frame.row_packed_cols(y, cols.clone(), &mut yuv_row);
            // The histogram counts every HIST_ROW_STEP-th row of the frame.
            let count = pre.ranked && y % HIST_ROW_STEP == 0;
            let vector = pre.kernel != Kernel::Portable
                && self.scan_row_vector::<BPP, R>(row, &thr, pre, count, chunks, busy);
            if !vector {
                self.scan_row_portable::<BPP, R>(row, &thr, pre, count, chunks);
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
    // Out of line: inlined into `scan`, it changed the code of the vector path's
    // row loop there and cost both paths instructions (callgrind counts).
    #[inline(never)]
    fn scan_row_portable<const BPP: usize, const R: usize>(
        &mut self,
        row: &[u8],
        thr: &Thresholds,
        pre: &Prefilter,
        count: bool,
        chunks: &mut [ChunkOut],
    ) {
        chunks.fill(ChunkOut::EMPTY);
        let n_bytes = row.len();
        let s_lo_256 = thr.s_lo_256;
        let v_min = thr.v_min;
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
                let bright = if hi >= v_min { 0xFF } else { 0 };
                *f = hi.max(1) & pass & sector & first & bright;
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
            // Every HIST_COL_STEP-th pixel: chunks start at even pixels.
            if count {
                let mut quads_v = mxc.chunks_exact(4 * HIST_COL_STEP * BPP);
                for qv in &mut quads_v {
                    self.sub[0][usize::from(qv[0])] += 1;
                    self.sub[1][usize::from(qv[HIST_COL_STEP * BPP])] += 1;
                    self.sub[2][usize::from(qv[2 * HIST_COL_STEP * BPP])] += 1;
                    self.sub[3][usize::from(qv[3 * HIST_COL_STEP * BPP])] += 1;
                }
                let rest = quads_v.remainder().iter().step_by(HIST_COL_STEP * BPP);
                for &v in rest {
                    self.sub[0][usize::from(v)] += 1;
                }
            }
            if max_byte(fc) > 0 {
                let mut mask = 0u16;
                for (i, px) in fc.chunks(BPP).enumerate().take(CHUNK) {
                    if px.first().is_some_and(|&f| f != 0) {
                        mask |= 1 << i;
                    }
                }
                // `win_max` and `flag` are as long as the row, so chunk `c`'s
                // bytes are there.
                let at = c * CHUNK * BPP;
                let Some(px) = row.get(at..(at + CHUNK * BPP).min(n_bytes)) else {
                    debug_assert!(false, "chunk {c} past the row's {n_bytes} bytes");
                    continue;
                };
                note::<BPP, R>(px, mask, pre.tests, out);
            }
        }
    }

    /// One row by a vector kernel: the value histogram from the kernel's values,
    /// the busy chunks and their bits straight from the kernel. `false` when the
    /// kernel declined the row.
    #[inline]
    fn scan_row_vector<const BPP: usize, const R: usize>(
        &mut self,
        row: &[u8],
        thr: &Thresholds,
        pre: &Prefilter,
        count: bool,
        chunks: &mut [ChunkOut],
        busy: &mut [u64],
    ) -> bool {
        let n = row.len() / BPP;
        self.vrow.resize(n, 0);
        let (v, tests) = (&mut self.vrow, pre.tests);
        if !simd::classify_row::<BPP, R>(pre.kernel, row, thr, tests, v, chunks, busy) {
            return false;
        }
        if !count {
            return true;
        }
        let vrow = core::mem::take(&mut self.vrow);
        self.count(&vrow);
        self.vrow = vrow;
        true
    }

    /// Adds this band's counts to `hist`.
    fn add_to(&self, hist: &mut [u32; 256]) {
        for sub in &self.sub {
            for (h, &c) in hist.iter_mut().zip(sub.iter()) {
                *h += c;
            }
        }
    }

    /// Counts every [`HIST_COL_STEP`]-th value of `values`, from its first.
    fn count(&mut self, values: &[u8]) {
        // Eight interleaved counters: neighbouring pixels often share a value,
        // and increments of one counter would wait on each other.
        let mut groups = values.chunks_exact(SUBS * HIST_COL_STEP);
        for q in &mut groups {
            let taken = q.iter().step_by(HIST_COL_STEP);
            for (sub, &v) in self.sub.iter_mut().zip(taken) {
                sub[usize::from(v)] += 1;
            }
        }
        for &v in groups.remainder().iter().step_by(HIST_COL_STEP) {
            self.sub[0][usize::from(v)] += 1;
        }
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
        // A flagged pixel's first byte has two more bytes after it in the row:
        // the last two positions are never flagged.
        let Some(p) = px.get(i as usize * BPP..i as usize * BPP + 3) else {
            debug_assert!(false, "pixel {i} of the mask lies past the chunk's bytes");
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

impl Classifier {
    /// The pass over the pixels of `frame`: its value histogram, and the chunks
    /// whose pixels may pass one of the gamuts, with the exact test already run
    /// on them. [`Scan::resolve`] then applies the value interval.
    #[cfg(test)]
    pub(crate) fn scan<'p>(&'p mut self, frame: &'p Frame<'p>, threads: usize) -> Scan<'p> {
        let rows = 0..frame.height();
        self.scan_window(frame, threads, rows, 0..frame.width(), true)
    }

    /// [`Classifier::scan`] restricted to the pixels of `win` (its columns
    /// widened to whole [`REACH_COL_BLOCK`]s), the histogram still counted over the whole
    /// frame exactly as `scan` counts it: the same value intervals, so each
    /// pixel of the window is classified as the whole frame's pass classifies
    /// it. The pixels outside are read for their values alone, on the
    /// histogram's rows only.
    pub(crate) fn scan_reach<'p>(
        &'p mut self,
        frame: &'p Frame<'p>,
        threads: usize,
        win: crate::runs::Window,
    ) -> Scan<'p> {
        let (w, h) = (frame.width(), frame.height());
        // Columns widened to whole blocks of the vector kernels (the pixels
        // of a row's last part-block go one at a time, at about 30
        // instructions a pixel), which also makes the first even.
        let block = REACH_COL_BLOCK;
        let x1 = win.x1.div_ceil(block).saturating_mul(block).min(w);
        let x0 = win.x0.min(x1);
        let x0 = x0 - x0 % block;
        let y1 = win.y1.min(h);
        let y0 = win.y0.min(y1);
        // An empty window (the pattern's reach wholly off the frame) stays
        // empty: widened, it would classify a strip at the frame's edge.
        let (x0, y0) = if win.x0 >= win.x1 || win.y0 >= win.y1 {
            (x1, y1)
        } else {
            (x0, y0)
        };
        let scan = self.scan_window(frame, threads, y0..y1, x0..x1, true);
        let cl = scan.cl;
        cl.count_outside(frame, y0..y1, x0..x1);
        Scan { cl, frame }
    }

    /// Adds to the histogram the values of the pixels outside `rows × cols`
    /// that `scan` counts (every [`HIST_ROW_STEP`]-th row, every
    /// [`HIST_COL_STEP`]-th column, from the frame's first).
    pub(super) fn count_outside(
        &mut self,
        frame: &Frame,
        rows: core::ops::Range<u32>,
        cols: core::ops::Range<u32>,
    ) {
        let (w, h) = (frame.width(), frame.height());
        let kernel = self.kernel;
        let Some(band) = self.bands.first_mut() else {
            return;
        };
        band.reset();
        let mut yuv_row = core::mem::take(&mut band.yuv_row);
        let mut v = core::mem::take(&mut band.vrow);
        // The packed rows `row_packed_cols` gives: YUV comes converted to RGB8.
        let bpp = match frame.format() {
            PixelFormat::Rgba8 | PixelFormat::Bgra8 => 4,
            _ => 3,
        };
        for y in (0..h).step_by(HIST_ROW_STEP as usize) {
            let spans = if rows.contains(&y) {
                [0..cols.start, cols.end..w]
            } else {
                [0..w, 0..0]
            };
            for span in spans {
                if span.is_empty() {
                    continue;
                }
                // Spans start at 0 or at the window's end, a whole block:
                // even, so this is 0 for every span `scan_reach` makes.
                let first = span.start as usize % HIST_COL_STEP;
                let row = frame.row_packed_cols(y, span.clone(), &mut yuv_row);
                v.resize(row.len() / bpp, 0);
                let ok = if bpp == 4 {
                    simd::values_row::<4>(kernel, row, &mut v)
                } else {
                    simd::values_row::<3>(kernel, row, &mut v)
                };
                if ok {
                    band.count(v.get(first..).unwrap_or(&[]));
                }
            }
        }
        band.yuv_row = yuv_row;
        band.vrow = v;
        band.add_to(&mut self.hist);
    }

    /// [`Classifier::scan`] restricted to a window of rows and columns (the
    /// histogram then counts the window only); without `ranked` the histogram
    /// is left empty, for a caller that brings its value intervals (tracking's
    /// window keeps the last whole frame's), which would count the values for
    /// nothing.
    pub(crate) fn scan_window<'p>(
        &'p mut self,
        frame: &'p Frame<'p>,
        threads: usize,
        rows: core::ops::Range<u32>,
        cols: core::ops::Range<u32>,
        ranked: bool,
    ) -> Scan<'p> {
        let rows = rows.start.min(frame.height())..rows.end.min(frame.height());
        let cols = cols.start.min(frame.width())..cols.end.min(frame.width());
        // Conservative saturation prefilter in 16-bit lanes: d·65536 ≥ s_lo·max
        // implies d·256 ≥ ⌊s_lo/256⌋·max, so a pixel failing the latter fails the
        // exact test too. With several gamuts the loosest bound serves.
        let s_lo_min = self
            .chroma
            .iter()
            .map(|c| c.s_lo.clamp(0, 1 << 16) as u32)
            .min()
            // Without a gamut nothing passes anyway; 0 lets every pixel through.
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
            v_min: self.value_floor,
            kernel: self.kernel,
            tests: &self.tests,
            ranked,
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
        // in bounds: `bands` was grown to `n_bands` above.
        let bands = &mut self.bands[..n_bands];
        let next = AtomicUsize::new(0);
        // in bounds: `blocks` was grown to `n_blocks` above.
        let blocks = &self.blocks[..n_blocks];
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
                    PixelFormat::Rgb8
                    | PixelFormat::I420
                    | PixelFormat::Nv12
                    | PixelFormat::Yuyv => band.scan::<3, 0>(frame, y0..y1, c, &pre, o),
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
            // Without `rayon` the detector accepts one thread only; a band
            // count above one (tests) is worked through in turn.
            #[cfg(not(feature = "rayon"))]
            Some((own, helpers)) => {
                work(own);
                helpers.iter_mut().for_each(work);
            }
            #[cfg(feature = "rayon")]
            Some((own, _)) => work(own),
            // `n_bands` is at least 1.
            None => {}
        }
        let hist = &mut self.hist;
        *hist = [0; 256];
        for band in self.bands.iter().take(n_bands) {
            band.add_to(hist);
        }
        Scan { cl: self, frame }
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
    // 0 is the identity of `max` on bytes, so no value is invented for an empty
    // tail. (`fold(0, u8::max)` says the same but is not vectorised: 12 % more
    // instructions on the portable path.)
    let tail = blocks.remainder().iter().copied().max().unwrap_or(0);
    lanes.iter().copied().max().unwrap_or(0).max(tail)
}
