//! Cuts by local contrast: motion blur and lens blur mix each marker's colour
//! with the ground's, and on a coloured board or photograph the mix leaves the
//! gamut. Over a yellow board a blurred red marker keeps only a core of red
//! pixels a quarter of its area (broken up by noise, so below the area gate),
//! over a blue one its blur turns magenta, and where the blur is longer than the
//! gap between two markers the mix bridges them. No floor of the gamut's own
//! saturation or hue parts what the gamut never held.
//!
//! Mixing is linear in the pixel's colour, so a colour score linear in it, the
//! chroma along the gamut's middle hue, is linear in the share of the marker
//! that a pixel's blur window covered. Along a blur longer than the gap, the
//! share dips between two markers (to 0.32 of a marker at R = 0.0175 with 15 px
//! markers, from a plateau of 0.68 at each marker's middle); across it the ground
//! shows between the rows. A pixel is kept where its score is at least
//! [`KEEP_FRACTIONS`] of the way from the lowest score within a marker side to the
//! highest: the plateaus stay, the dips between them go, and each marker comes
//! back as one blob about its own size. The local ground and peak come from
//! blocks half a side wide, read at every other pixel of every other row.

// Bounds: a window lies inside a frame of sides at most 2^14
// (`camera::MAX_SIDE`) with `x0 < x1` and `y0 < y1`, and a block's side is at
// most the frame's larger side rounded up to even (`Grid::new` checks both),
// so pixel and block counts and indices stay below 2^29, and a score is at most
// 128 · 510 + 222 · 255 in size.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{Setup, Stages};
use crate::predict::Prediction;
use crate::runs::{Run, Runs, Window};
use crate::simd::{self, Kernel};

use super::{label_cut, Budget, Relax};

/// Blocks the local peak and ground are kept for, at most: reserved once, so
/// that a cut never allocates. A window with more blocks of half a marker
/// side gets larger blocks.
pub(crate) const MAX_BLOCKS: usize = 1 << 14;
/// Blocks a marker side: the peak and ground are kept for blocks of about half
/// a side (an even number of pixels).
const BLOCKS_PER_SIDE: f64 = 2.0;
/// Reach of the local peak and ground, in marker sides either way: a pixel in
/// the dip between two blurred markers sees both plateaus within one side, and
/// one beside a row sees the ground between rows (half a side away on the
/// grid pattern).
const REACH_SIDES: f64 = 1.0;
/// Where between the local ground and peak the cut lies, tried in order. The
/// dip between markers stays below 0.6 of a plateau until the blur nears the
/// marker pitch (0.47 at R = 0.0175, 0.71 at R = 0.02 with 15 px markers, from
/// the shares above); 0.75 keeps most of a marker, 0.85 parts markers whose dip
/// the lens blur and noise raised.
const KEEP_FRACTIONS: [f64; 2] = [0.75, 0.85];
/// Least difference between the local peak and ground: 40 of chroma (in 1/255
/// of full scale), in [`SCORE_SCALE`] units. Below it the block holds only ground and its
/// noise, and nothing there is cut (sensor noise of σ 3 spans about 25 within a
/// marker side).
const MIN_CONTRAST: i32 = 40 * SCORE_SCALE;
/// Rows, and pixels of a row, between those the block statistics read.
const STATS_STEP: usize = 2;
/// Pixel visits (see the budget's costs in `recover`) the statistics cost a
/// pixel they read, and a cut a pixel it reads: measured at 4.3-5.0 and
/// 4.3-6.5 ns on the blurred real-photograph frames, on a core that ran the
/// other retries 1.45 times slower than the one their costs were fitted on
/// (3.0-3.4 and 3.0-4.5 ns there). The cut has since been fused into one
/// pass that costs fewer instructions a pixel; the charges stay as fitted.
const STATS_VISITS_PER_PX: u64 = 2;
/// See [`STATS_VISITS_PER_PX`].
const CUT_VISITS_PER_PX: u64 = 2;

/// The buffers of the cut, reserved once.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    /// The highest score of each block, then of its reach.
    peak: Vec<i32>,
    /// The lowest score of each block, then of its reach.
    ground: Vec<i32>,
    /// The cut's score threshold of each block ([`NEVER`] where nothing is cut).
    thr: Vec<i32>,
    /// One filter pass's output.
    tmp: Vec<i32>,
    /// A row of the window's pixels, and their scores.
    row: Vec<[u8; 3]>,
    scores: Vec<i32>,
    /// The threshold of each pixel of a row of blocks, its spans of blocks
    /// that can be met (first block and one past the last), and a span's
    /// pixels that meet theirs, 64 a word.
    thr_px: Vec<i32>,
    spans: Vec<(usize, usize)>,
    words: Vec<u64>,
    /// The highest and lowest score of each sampled column over the sampled
    /// rows of a row of blocks so far.
    col_hi: Vec<i32>,
    col_lo: Vec<i32>,
}

/// The threshold of a block where nothing is cut: above any score.
const NEVER: i32 = i32::MAX;

/// Pixels of blocks that cannot be met between two spans that can, up to which
/// (or one block, where a block is wider) the cut tests both spans as one:
/// with the AVX2 test at about an instruction a pixel, a span's own setup
/// costs more than this many.
const SPAN_GAP_PX: usize = 64;

impl Scratch {
    /// Reserves room for [`MAX_BLOCKS`] and a row of `width` pixels.
    pub(crate) fn reserve(&mut self, width: u32) {
        for v in [
            &mut self.peak,
            &mut self.ground,
            &mut self.thr,
            &mut self.tmp,
        ] {
            v.reserve(MAX_BLOCKS);
        }
        for v in [
            &mut self.scores,
            &mut self.col_hi,
            &mut self.col_lo,
            &mut self.thr_px,
        ] {
            v.reserve(width as usize);
        }
        self.row.reserve(width as usize);
        self.words.reserve((width as usize).div_ceil(64));
        // Spans are at least a block apart.
        self.spans.reserve(MAX_BLOCKS.min(width as usize) / 2 + 1);
    }
}

/// The grid of blocks a cut reads. Blocks are laid from the frame's corner,
/// not the cut's window, and each is read wherever it lies within the pose
/// error's window, as is every block within the reach of one the cut meets: a
/// pixel's threshold then depends on the frame, the pose and that window
/// alone, and the cut of a part of it (tracking's window) is its whole cut
/// within that part, at no cost to the whole cut.
#[derive(Clone, Copy, Debug)]
struct Grid {
    /// Where the blocks are: the blocks meeting `cut`, and [`Grid::reach`]
    /// blocks beyond them each way, as far as they meet `read`.
    win: Window,
    /// Where the cut tests pixels, within `read`.
    cut: Window,
    /// Where the statistics read pixels: the pose error's window, within the
    /// frame.
    read: Window,
    /// Block side, pixels.
    bs: u32,
    /// Blocks either way over which a block's peak and ground are spread.
    reach: usize,
    nx: usize,
    ny: usize,
}

impl Grid {
    /// Blocks of about half `side_px` (an even number of pixels, so that the
    /// statistics' every other pixel falls evenly into blocks) for a cut of
    /// `cut`, a part of `basis`, in a frame of `frame` pixels. The block side
    /// grows where the blocks `basis` needs would be more than [`MAX_BLOCKS`]:
    /// it depends on `basis` (the pose error's window, the same for `detect` and
    /// tracking), not on the part cut. `None` when the blocks would be larger
    /// than a marker side (the peak and ground would mix markers and ground),
    /// or `cut` is empty or not within `basis` and the frame.
    fn new(cut: Window, basis: Window, frame: (u32, u32), side_px: f64) -> Option<Self> {
        let (fw, fh) = frame;
        let read = basis.within(&Window::whole(fw, fh));
        let inside =
            cut.x0 >= read.x0 && cut.y0 >= read.y0 && cut.x1 <= read.x1 && cut.y1 <= read.y1;
        if cut.x0 >= cut.x1 || cut.y0 >= cut.y1 || !inside {
            return None;
        }
        if !side_px.is_finite() {
            return None;
        }
        // A block larger than the frame is the frame: a marker side beyond the
        // frame (a degenerate pose) gives one block, not a side past u32.
        let most = 2 * fw.max(fh).div_ceil(2);
        let half = (side_px / BLOCKS_PER_SIDE).clamp(1.0, f64::from(most));
        // At least 2 and at most `most`, both even and within u32.
        let mut bs = (2.0 * (half / 2.0).round()).max(2.0) as u32;
        let laid = |w: Window, bs: u32| Self::laid(w, cut, read, bs, side_px);
        // Grow by steps of 2 until the blocks fit (a frame of at most 2^28
        // pixels fits in 2^14 blocks of side 2^7 or more).
        while laid(basis, bs).blocks() > MAX_BLOCKS && bs < most {
            bs += 2;
        }
        if f64::from(bs) > side_px {
            return None;
        }
        let grid = laid(cut, bs);
        // `cut` within `basis` needs no more blocks than it; any other is
        // refused rather than overrun the reserved buffers.
        (grid.blocks() <= MAX_BLOCKS).then_some(grid)
    }

    /// The grid of side `bs` for a cut of `cut`, its blocks laid over `over`
    /// and [`REACH_SIDES`] beyond, as far as they meet `read` (a block
    /// beyond it holds no statistics).
    fn laid(over: Window, cut: Window, read: Window, bs: u32, side_px: f64) -> Self {
        let (first, last) = (
            (read.x0 / bs, read.y0 / bs),
            (read.x1.div_ceil(bs), read.y1.div_ceil(bs)),
        );
        // More blocks than the frame has either way reach no farther (its
        // sides, and so `read`'s, are below 2^14 + 1).
        let reach = ((REACH_SIDES * side_px) / f64::from(bs))
            .round()
            .clamp(0.0, f64::from(last.0.max(last.1))) as u32;
        let (bx0, by0) = (
            (over.x0 / bs).saturating_sub(reach).max(first.0),
            (over.y0 / bs).saturating_sub(reach).max(first.1),
        );
        let (bx1, by1) = (
            (over.x1.div_ceil(bs) + reach).min(last.0).max(bx0),
            (over.y1.div_ceil(bs) + reach).min(last.1).max(by0),
        );
        let win = Window {
            x0: bx0 * bs,
            y0: by0 * bs,
            // The last block ends where `read` does, within the frame.
            x1: (bx1 * bs).min(read.x1).max(bx0 * bs),
            y1: (by1 * bs).min(read.y1).max(by0 * bs),
        };
        Self {
            win,
            cut,
            read,
            bs,
            reach: reach as usize,
            nx: (bx1 - bx0) as usize,
            ny: (by1 - by0) as usize,
        }
    }

    fn blocks(&self) -> usize {
        self.nx * self.ny
    }

    /// Pixels of the blocks the statistics sample: those within `read`.
    fn pixels(&self) -> u64 {
        let r = self.win.within(&self.read);
        u64::from(r.x1.saturating_sub(r.x0)) * u64::from(r.y1.saturating_sub(r.y0))
    }

    /// The cut's columns, from the blocks' left edge: `(first, one past the
    /// last)`.
    fn cut_cols(&self) -> (usize, usize) {
        (
            (self.cut.x0 - self.win.x0) as usize,
            (self.cut.x1 - self.win.x0) as usize,
        )
    }
}

/// Score units a unit of chroma (1/255 of full scale): the score is kept in
/// integers, which the compiler's vector loops read fastest.
const SCORE_SCALE: i32 = 256;

/// The colour score of a gamut: chroma along its middle hue, linear in r, g, b,
/// in [`SCORE_SCALE`] units.
#[derive(Clone, Copy)]
struct Score {
    /// Weights of 2r − g − b and of g − b.
    a: i32,
    b: i32,
    /// The same score as weights of r, g and b: `2a`, `b − a` and `−(a + b)`,
    /// at most 350 in size.
    w: [i16; 3],
}

impl Score {
    /// The score of the gamut whose hue range is `hue_deg` (wrapping through 0
    /// when the first bound is the larger).
    fn new(hue_deg: (f64, f64)) -> Self {
        let (lo, hi) = hue_deg;
        let mid = if lo <= hi {
            (lo + hi) / 2.0
        } else {
            ((lo + hi + 360.0) / 2.0) % 360.0
        };
        let (sin, cos) = mid.to_radians().sin_cos();
        // The opponent chroma (r − (g + b)/2, √3/2 (g − b)), whose angle is the
        // hexcone hue near the primaries, projected on the gamut's middle hue:
        // cos (r − (g + b)/2) + sin √3/2 (g − b), times SCORE_SCALE: at most
        // 128 and 222 in size.
        let half = f64::from(SCORE_SCALE) / 2.0;
        let a = (cos * half).round() as i32;
        let b = (sin * 3f64.sqrt() * half).round() as i32;
        // |a| ≤ 128 and |b| ≤ 222, so each weight fits i16.
        let w = [2 * a, b - a, -(a + b)].map(|v| v as i16);
        Self { a, b, w }
    }

    /// At most 128 · 510 + 222 · 255 in size: well within i32.
    #[inline]
    fn of(&self, [r, g, b]: [u8; 3]) -> i32 {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        self.a * (2 * r - g - b) + self.b * (g - b)
    }
}

/// Cuts the frame inside `basis` (the pose error's window) within `scanned`
/// (what the pass classified) by local contrast for each gamut, at each of
/// [`KEEP_FRACTIONS`], and labels and matches each cut until one gives a
/// detection. Which pixels are kept depends on the frame, the pose and
/// `basis`, not on `scanned` (see [`Grid`]).
pub(super) fn cut(
    setup: &Setup,
    stages: &mut Stages,
    classified: &Classified<'_>,
    pred: &Prediction,
    basis: Window,
    scanned: Window,
    budget: &mut Budget,
) -> Option<Detection> {
    if !setup.config.matching.contrast_cut {
        return None;
    }
    let frame = classified.frame();
    let (size, side) = ((frame.width(), frame.height()), pred.side_px());
    let grid = Grid::new(basis.within(&scanned), basis, size, side)?;
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    // The statistics read a quarter of the blocks' pixels.
    let read =
        (grid.pixels() / (STATS_STEP * STATS_STEP) as u64).saturating_mul(STATS_VISITS_PER_PX);
    let params = setup.config.matching;
    // The gamut whose block statistics the buffers hold: read once for the one
    // gamut of most patterns, again a fraction for each of several.
    let mut held: Option<usize> = None;
    for &keep in &KEEP_FRACTIONS {
        for (g, out) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
            let Some(gamut) = setup.gamuts.get(g) else {
                out.runs.clear();
                out.row_end.clear();
                continue;
            };
            let score = Score::new(gamut.hue_deg());
            let s = &mut stages.contrast;
            if held != Some(g) {
                if !budget.take(read) {
                    return None;
                }
                stats(frame, &grid, score, s);
                held = Some(g);
            }
            thresholds(s, keep);
            // The cut reads only the blocks where a marker may be, and is paid
            // for before it runs.
            let paid = cut_pixels(&grid, &s.thr);
            if !budget.take(paid.saturating_mul(CUT_VISITS_PER_PX)) {
                return None;
            }
            let read = cut_runs(frame, classified.kernel(), &grid, score, s, out);
            debug_assert_eq!(read, paid, "the cut read what it paid for");
        }
        if let Some(Ok(d)) = label_cut(
            setup,
            stages,
            classified,
            pred,
            &params,
            Relax::Never,
            budget,
        )? {
            return Some(d);
        }
    }
    None
}

/// Each block's highest and lowest score, then the highest and lowest within
/// the grid's reach either way (a square), into `s.peak` and `s.ground`. Every
/// other pixel of every other row is read: a marker blurred by the lens covers
/// more than two pixels either way, and along a motion blur its plateau is
/// as wide as the blur is longer than the marker (the score falls by 1/L of a
/// marker a pixel off it, L the blur's length), so its peak is still seen, at
/// a quarter of the reads.
fn stats(frame: &crate::frame::Frame<'_>, grid: &Grid, score: Score, s: &mut Scratch) {
    let nb = grid.blocks();
    s.peak.clear();
    s.peak.resize(nb, i32::MIN);
    s.ground.clear();
    s.ground.resize(nb, i32::MAX);
    let w = (grid.win.x1 - grid.win.x0) as usize;
    let bs = grid.bs as usize;
    // Blocks have an even side (see `Grid::new`) and start at an even pixel,
    // so a block holds bs / 2 of a row's samples, which are taken at even
    // columns and rows of the frame: the same pixels whichever blocks are
    // read. Those beyond `read` are never sampled and leave their columns'
    // extremes empty.
    let per_block = (bs / STATS_STEP).max(1);
    let r = grid.win.within(&grid.read);
    let (x0, y0) = (r.x0.next_multiple_of(2), r.y0.next_multiple_of(2));
    let skip = (x0.saturating_sub(grid.win.x0) / 2) as usize;
    let len = r.x1.saturating_sub(x0) as usize;
    // The sampled rows of a row of blocks are reduced column by column first
    // (element by element, which the compiler vectorises), and the columns into
    // blocks once a row of blocks.
    let rows = (y0..r.y1).step_by(STATS_STEP);
    let mut band: Option<usize> = None;
    for y in rows {
        let by = (y - grid.win.y0) as usize / bs;
        if band != Some(by) {
            if let Some(done) = band {
                fold_band(s, grid, done, per_block);
            }
            band = Some(by);
            s.col_hi.clear();
            s.col_hi.resize(w.div_ceil(STATS_STEP), i32::MIN);
            s.col_lo.clear();
            s.col_lo.resize(w.div_ceil(STATS_STEP), i32::MAX);
        }
        scores_of(frame, Span { y, x0, len }, score, &mut s.scores);
        let (Some(his), Some(los)) = (s.col_hi.get_mut(skip..), s.col_lo.get_mut(skip..)) else {
            continue;
        };
        for ((hi, lo), &v) in his.iter_mut().zip(los.iter_mut()).zip(&s.scores) {
            *hi = (*hi).max(v);
            *lo = (*lo).min(v);
        }
    }
    if let Some(done) = band {
        fold_band(s, grid, done, per_block);
    }
    spread(&mut s.peak, &mut s.tmp, grid, grid.reach, i32::max);
    spread(&mut s.ground, &mut s.tmp, grid, grid.reach, i32::min);
}

/// Pixels `x0 .. x0 + len` of row `y`.
#[derive(Clone, Copy)]
struct Span {
    y: u32,
    x0: u32,
    len: usize,
}

/// The bytes of `at` where the frame is packed RGB (`Rgb8`) and holds them,
/// to be read in place; `None` for any other format, whose pixels are
/// converted.
fn packed_rgb<'f>(frame: &crate::frame::Frame<'f>, at: Span) -> Option<&'f [u8]> {
    let start = at.x0 as usize * 3;
    (frame.format() == crate::frame::PixelFormat::Rgb8)
        .then(|| frame.row(at.y).get(start..start + 3 * at.len))
        .flatten()
}

/// The scores of every other pixel of `at` (its first, third, ...) into
/// `scores`: a packed RGB row read in place, a pair of pixels at a time; any
/// other format a pixel at a time (a YUV pixel is converted on its own anyway).
fn scores_of(frame: &crate::frame::Frame<'_>, at: Span, score: Score, scores: &mut Vec<i32>) {
    scores.clear();
    match packed_rgb(frame, at) {
        Some(bytes) => {
            let (pairs, last) = bytes.as_chunks::<6>();
            scores.extend(pairs.iter().map(|&[r, g, b, ..]| score.of([r, g, b])));
            if let [r, g, b] = *last {
                scores.push(score.of([r, g, b]));
            }
        }
        _ => {
            let xs = (at.x0..at.x0 + at.len as u32).step_by(STATS_STEP);
            scores.extend(xs.map(|x| score.of(frame.rgb_at(x, at.y).unwrap_or([0; 3]))));
        }
    }
}

/// The column extremes of row of blocks `by` into its blocks' peak and ground.
fn fold_band(s: &mut Scratch, grid: &Grid, by: usize, per_block: usize) {
    let row0 = by * grid.nx;
    let (Some(peak), Some(ground)) = (
        s.peak.get_mut(row0..row0 + grid.nx),
        s.ground.get_mut(row0..row0 + grid.nx),
    ) else {
        debug_assert!(false, "block row {by} of {}", grid.ny);
        return;
    };
    fold_blocks(peak, &s.col_hi, per_block, i32::max);
    fold_blocks(ground, &s.col_lo, per_block, i32::min);
}

/// Each block of `per_block` consecutive values of `cols` folded by `pick`
/// into its entry of `blocks` (a last, shorter block too). The usual block
/// widths get a loop of a known width, which the compiler unrolls: the loop
/// of any width cost about seven instructions a value, a twentieth of a
/// clutter frame's retries.
fn fold_blocks(
    blocks: &mut [i32],
    cols: &[i32],
    per_block: usize,
    pick: impl Fn(i32, i32) -> i32 + Copy,
) {
    match per_block {
        1 => fold_width::<1>(blocks, cols, pick),
        2 => fold_width::<2>(blocks, cols, pick),
        3 => fold_width::<3>(blocks, cols, pick),
        4 => fold_width::<4>(blocks, cols, pick),
        5 => fold_width::<5>(blocks, cols, pick),
        6 => fold_width::<6>(blocks, cols, pick),
        _ => {
            for (b, c) in blocks.iter_mut().zip(cols.chunks(per_block.max(1))) {
                *b = c.iter().copied().fold(*b, pick);
            }
        }
    }
}

/// [`fold_blocks`] for blocks of `N` values.
fn fold_width<const N: usize>(
    blocks: &mut [i32],
    cols: &[i32],
    pick: impl Fn(i32, i32) -> i32 + Copy,
) {
    let (whole, rest) = cols.as_chunks::<N>();
    for (b, c) in blocks.iter_mut().zip(whole) {
        *b = c.iter().copied().fold(*b, pick);
    }
    if let (Some(b), false) = (blocks.get_mut(whole.len()), rest.is_empty()) {
        *b = rest.iter().copied().fold(*b, pick);
    }
}

/// `v` (one value a block) replaced by `pick` over the blocks within `reach`
/// either way, along rows then columns; `tmp` is a pass's output.
fn spread(
    v: &mut [i32],
    tmp: &mut Vec<i32>,
    grid: &Grid,
    reach: usize,
    pick: impl Fn(i32, i32) -> i32,
) {
    let nx = grid.nx.max(1);
    tmp.clear();
    tmp.extend_from_slice(v);
    // Along a row, one offset at a time each way, element by element (which
    // the compiler vectorises; a fold over each block's reach was not).
    for (src, dst) in v.chunks(nx).zip(tmp.chunks_mut(nx)) {
        for d in 1..=reach.min(src.len().saturating_sub(1)) {
            let n = src.len() - d;
            let (Some(from_right), Some(left)) = (src.get(d..), dst.get_mut(..n)) else {
                continue;
            };
            for (a, &b) in left.iter_mut().zip(from_right) {
                *a = pick(*a, b);
            }
            let (Some(from_left), Some(right)) = (src.get(..n), dst.get_mut(d..)) else {
                continue;
            };
            for (a, &b) in right.iter_mut().zip(from_left) {
                *a = pick(*a, b);
            }
        }
    }
    let ny = grid.ny;
    for (j, dst) in v.chunks_mut(nx).enumerate() {
        let lo = j.saturating_sub(reach);
        let hi = (j + reach + 1).min(ny);
        let mut rows = tmp.chunks(nx).skip(lo).take(hi - lo);
        if let Some(first) = rows.next() {
            dst.copy_from_slice(first);
        }
        for row in rows {
            for (d, &t) in dst.iter_mut().zip(row) {
                *d = pick(*d, t);
            }
        }
    }
}

/// Each block's score threshold, into `s.thr`: `keep` of the way from its
/// ground to its peak, or [`NEVER`] where they differ by less than
/// [`MIN_CONTRAST`].
fn thresholds(s: &mut Scratch, keep: f64) {
    s.thr.clear();
    s.thr.extend(s.ground.iter().zip(&s.peak).map(|(&g, &p)| {
        let c = i64::from(p) - i64::from(g);
        if c >= i64::from(MIN_CONTRAST) {
            // Between g and p, both i32. The ceiling of the positive product
            // (below 2^19, so exact through i64) without `f64::ceil`, a
            // library call on baseline x86-64.
            let x = keep * c as f64;
            let t = x as i64;
            let up = t + i64::from((t as f64) < x);
            (i64::from(g) + up) as i32
        } else {
            NEVER
        }
    }));
}

/// The pixels of the cut's window in the blocks whose threshold `thr` can be
/// met: what [`cut_runs`] reads.
fn cut_pixels(grid: &Grid, thr: &[i32]) -> u64 {
    let bs = grid.bs;
    let (c0, c1) = grid.cut_cols();
    let mut px = 0u64;
    for (j, row) in thr.chunks(grid.nx.max(1)).enumerate() {
        // The block row's rows within the cut.
        let top = grid.win.y0 + j as u32 * bs;
        let rows = (top + bs)
            .min(grid.cut.y1)
            .saturating_sub(top.max(grid.cut.y0));
        if rows == 0 {
            continue;
        }
        let cols: usize = row
            .iter()
            .enumerate()
            .filter(|&(_, &t)| t != NEVER)
            .map(|(i, _)| {
                let at = i * bs as usize;
                (at + bs as usize).min(c1).saturating_sub(at.max(c0))
            })
            .sum();
        px += u64::from(rows) * cols as u64;
    }
    px
}

/// The pixels of the cut's window whose score meets their block's threshold,
/// as runs into `out` (rows before the window empty, rows after it left out).
/// Only the blocks whose threshold can be met are read; the pixels read are
/// returned.
fn cut_runs(
    frame: &crate::frame::Frame<'_>,
    kernel: Kernel,
    grid: &Grid,
    score: Score,
    s: &mut Scratch,
    out: &mut Runs,
) -> u64 {
    out.runs.clear();
    out.row_end.clear();
    for _ in 0..grid.cut.y0 {
        out.row_end.push(0);
    }
    let bs = grid.bs as usize;
    let w = (grid.win.x1 - grid.win.x0) as usize;
    // Columns from the blocks' left edge: the cut tests `c0 .. c1` only.
    let (c0, c1) = grid.cut_cols();
    // A threshold a pixel of the blocks' width: each band fills its spans'
    // (see below), and the rest keeps an earlier band's or cut's values,
    // never read.
    if s.thr_px.len() != w {
        s.thr_px.clear();
        s.thr_px.resize(w, NEVER);
    }
    // Spans at most this many pixels apart are tested as one.
    let gap = (SPAN_GAP_PX / bs.max(1)).max(1) * bs;
    let (mut read, mut band_read) = (0u64, 0u64);
    let mut band: Option<usize> = None;
    for y in grid.cut.y0..grid.cut.y1 {
        let by = (y - grid.win.y0) as usize / bs;
        let row0 = by * grid.nx;
        let t = s.thr.get(row0..row0 + grid.nx).unwrap_or(&[]);
        if band != Some(by) {
            // The spans of the cut's columns in consecutive blocks with a
            // threshold that can be met, and their pixels' thresholds, once a
            // row of blocks; and what a row of the band reads of those
            // blocks. Spans at most `gap` apart are tested as one, the blocks
            // between (whose threshold is never met) with them: a span's
            // setup costs more than testing that many pixels.
            s.spans.clear();
            band_read = 0;
            let mut open = None;
            // A last block that can never be met closes the row's last span.
            for (i, th) in t.iter().copied().chain([NEVER]).enumerate() {
                match (th != NEVER, open) {
                    (true, None) => open = Some(i),
                    (false, Some(first)) => {
                        open = None;
                        let (at, end) = ((first * bs).max(c0), (i * bs).min(c1));
                        if at >= end {
                            continue;
                        }
                        band_read += (end - at) as u64;
                        match s.spans.last_mut() {
                            Some(last) if at - last.1 <= gap => last.1 = end,
                            _ => s.spans.push((at, end)),
                        }
                    }
                    _ => {}
                }
            }
            // Only the spans' pixels are tested, so only theirs are filled
            // (filling the whole row was a tenth of the cut's time on a
            // clutter frame, where few blocks can be met): each block's
            // part of a span with its threshold.
            for &(at, end) in &s.spans {
                let mut x = at;
                while x < end {
                    let next = ((x / bs + 1) * bs).min(end);
                    let th = t.get(x / bs).copied().unwrap_or(NEVER);
                    if let Some(px) = s.thr_px.get_mut(x..next) {
                        px.fill(th);
                    }
                    x = next;
                }
            }
            band = Some(by);
        }
        read += band_read;
        for &(at, end) in &s.spans {
            let x0 = grid.win.x0 + at as u32;
            let len = end - at;
            let thr = s.thr_px.get(at..end).unwrap_or(&[]);
            s.words.clear();
            s.words.resize(len.div_ceil(64), 0);
            let n = match packed_rgb(frame, Span { y, x0, len }) {
                // A packed RGB row is read in place ...
                Some(bytes) => simd::score_masks(kernel, bytes, score.w, thr, &mut s.words),
                // ... any other format converted into `row` first.
                _ => {
                    s.row.clear();
                    s.row.resize(len, [0; 3]);
                    frame.rgb_span(y, x0, &mut s.row);
                    simd::score_masks(kernel, s.row.as_flattened(), score.w, thr, &mut s.words)
                }
            };
            debug_assert_eq!(n, len, "every pixel of the span is tested");
            push_runs(&s.words, x0, len as u32, &mut out.runs);
        }
        out.row_end.push(out.runs.len() as u32);
    }
    read
}

/// The runs of a span of `len` pixels from `x0` whose bits are set in `words`
/// (bit i of word k: pixel `x0 + 64k + i`; none set past `len`), into `runs`:
/// each change between set and clear bits starts or ends a run, so the loop
/// visits the runs' ends only, not the pixels.
fn push_runs(words: &[u64], x0: u32, len: u32, runs: &mut Vec<Run>) {
    let mut open: Option<u32> = None;
    let mut carry = 0u64;
    for (k, &word) in words.iter().enumerate() {
        let base = x0 + 64 * k as u32;
        let mut edges = word ^ (word << 1 | carry);
        while edges != 0 {
            let x = base + edges.trailing_zeros();
            edges &= edges - 1;
            match open.take() {
                Some(from) => runs.push(Run { x0: from, x1: x }),
                None => open = Some(x),
            }
        }
        carry = word >> 63;
    }
    if let Some(from) = open {
        runs.push(Run {
            x0: from,
            x1: x0 + len,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::Frame;

    #[test]
    fn the_score_follows_the_gamut_middle_hue() {
        // Red (340°-20°) wraps through 0: its middle is 0°, pure r − (g+b)/2.
        let red = Score::new((340.0, 20.0));
        assert_eq!((red.a, red.b), (128, 0));
        assert_eq!(red.of([255, 0, 0]), 255 * SCORE_SCALE);
        assert_eq!(red.of([90, 90, 90]), 0, "grey has no chroma");
        // Blue (200°-260°), middle 230°: blue scores high, red and yellow low.
        let blue = Score::new((200.0, 260.0));
        assert!(blue.of([0, 0, 255]) > 200 * SCORE_SCALE);
        assert!(blue.of([255, 0, 0]) < 0 && blue.of([255, 255, 0]) < 0);
        // Linear in the colour: a half-and-half mix scores the mean.
        let (m, g) = ([225, 35, 40], [35, 55, 190]);
        let mix = [130, 45, 115];
        assert_eq!(red.of(mix), (red.of(m) + red.of(g)) / 2);
    }

    #[test]
    fn blocks_stay_within_the_reserved_count_or_the_grid_is_refused() {
        let win = |w, h| Window {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let whole = |w, h, side| Grid::new(win(w, h), win(w, h), (w, h), side);
        let g = whole(600, 500, 15.0).unwrap();
        assert_eq!(g.bs, 8);
        assert!(g.blocks() <= MAX_BLOCKS);
        // A large window gets larger blocks, never more of them.
        let g = whole(16384, 16384, 200.0).unwrap();
        assert!(
            g.blocks() <= MAX_BLOCKS && g.bs >= 128,
            "{} blocks of {}",
            g.blocks(),
            g.bs
        );
        // Ordinary windows whose rounding alone would pass the block count
        // grow their blocks instead of refusing.
        for (w, h, side) in [(3840, 2160, 30.0), (1100, 720, 10.0), (580, 580, 6.0)] {
            let g = whole(w, h, side).unwrap();
            assert!(
                g.blocks() <= MAX_BLOCKS && g.bs.is_multiple_of(2),
                "{w}x{h} at {side} px"
            );
        }
        // A marker side far past the frame (a degenerate pose): one block the
        // frame's size, whose far edge stays within u32.
        let part = Window {
            x0: 4000,
            y0: 0,
            x1: 4300,
            y1: 200,
        };
        let g = Grid::new(part, part, (4300, 200), 1e15).unwrap();
        assert_eq!((g.nx, g.ny, g.bs), (1, 1, 4300));
        assert_eq!(g.win, win(4300, 200));
        // Blocks that would have to be larger than a marker: no grid.
        assert!(whole(16384, 16384, 20.0).is_none());
        assert!(whole(100, 100, f64::NAN).is_none());
        assert!(Grid::new(win(0, 100), win(100, 100), (100, 100), 10.0).is_none());
        // Nor for a cut past the frame.
        assert!(Grid::new(win(101, 100), win(100, 100), (100, 100), 10.0).is_none());
        // A part of a window: the blocks are laid from the frame's corner, a
        // reach beyond the part, and their side is the whole window's.
        let part = Window {
            x0: 37,
            y0: 21,
            x1: 90,
            y1: 60,
        };
        let g = Grid::new(part, win(600, 500), (600, 500), 15.0).unwrap();
        assert_eq!((g.bs, g.reach), (8, 2));
        assert_eq!(
            (g.win.x0, g.win.y0, g.win.x1, g.win.y1),
            (16, 0, 112, 80),
            "{g:?}"
        );
        assert_eq!((g.nx, g.ny), (12, 10));
        // Blocks grown for a wide window stay grown for its parts.
        let wide = whole(2000, 1500, 20.0).unwrap();
        let g = Grid::new(part, win(2000, 1500), (2000, 1500), 20.0).unwrap();
        assert!(wide.bs > 10 && g.bs == wide.bs, "{} {}", wide.bs, g.bs);
    }

    /// Max and min over the square reach equal the brute-force extremes, on
    /// grids one, two and seven blocks wide, with reaches up to past the grid.
    #[test]
    fn spread_is_the_extreme_over_the_square_reach() {
        for (nx, ny) in [(7usize, 5usize), (1, 4), (2, 3), (9, 1)] {
            let grid = Grid {
                win: Window {
                    x0: 0,
                    y0: 0,
                    x1: nx as u32,
                    y1: ny as u32,
                },
                cut: Window {
                    x0: 0,
                    y0: 0,
                    x1: nx as u32,
                    y1: ny as u32,
                },
                read: Window {
                    x0: 0,
                    y0: 0,
                    x1: nx as u32,
                    y1: ny as u32,
                },
                bs: 1,
                reach: 0,
                nx,
                ny,
            };
            let v0: Vec<i32> = (0..(nx * ny) as i32).map(|i| (i * 37 % 23) - 11).collect();
            for reach in 0..9usize {
                for (pick, first) in [
                    (i32::max as fn(i32, i32) -> i32, i32::MIN),
                    (i32::min, i32::MAX),
                ] {
                    let mut v = v0.clone();
                    let mut tmp = Vec::new();
                    spread(&mut v, &mut tmp, &grid, reach, pick);
                    for j in 0..ny {
                        for i in 0..nx {
                            let mut want = first;
                            for jj in j.saturating_sub(reach)..(j + reach + 1).min(ny) {
                                for ii in i.saturating_sub(reach)..(i + reach + 1).min(nx) {
                                    want = pick(want, v0[jj * nx + ii]);
                                }
                            }
                            assert_eq!(
                                v[j * nx + i],
                                want,
                                "{nx}x{ny} reach {reach} at ({i}, {j})"
                            );
                        }
                    }
                }
            }
        }
    }

    /// Two 15 px red markers 15 px apart on a row, blurred along the row by
    /// 22 px over blue ground, as a box filter (the linear mix of a motion
    /// blur): the gap between them dips to a third of a marker's colour, and the
    /// cut parts them where no red gamut holds the magenta mix.
    #[test]
    fn the_cut_parts_markers_that_blur_bridged_on_coloured_ground() {
        let (w, h) = (120usize, 60usize);
        let (m, g) = ([225.0, 35.0, 40.0], [35.0, 55.0, 190.0]);
        let share = |x: f64| -> f64 {
            // Share of [x - 11, x + 11] covered by markers at [30, 45) and [60, 75).
            let cover = |a: f64, b: f64| ((x + 11.0).min(b) - (x - 11.0).max(a)).max(0.0);
            (cover(30.0, 45.0) + cover(60.0, 75.0)) / 22.0
        };
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let a = if (22..38).contains(&y) {
                    share(x as f64 + 0.5)
                } else {
                    0.0
                };
                for c in 0..3 {
                    data[(y * w + x) * 3 + c] = (a * m[c] + (1.0 - a) * g[c]).round() as u8;
                }
            }
        }
        let frame = Frame::rgb8(&data, w as u32, h as u32, w * 3).unwrap();
        let win = Window {
            x0: 0,
            y0: 0,
            x1: w as u32,
            y1: h as u32,
        };
        let grid = Grid::new(win, win, (w as u32, h as u32), 15.0).unwrap();
        let score = Score::new((340.0, 20.0));
        let mut s = Scratch::default();
        s.reserve(w as u32);
        stats(&frame, &grid, score, &mut s);
        thresholds(&mut s, KEEP_FRACTIONS[0]);
        let mut out = Runs::default();
        let paid = cut_pixels(&grid, &s.thr);
        let read = cut_runs(&frame, Kernel::best(), &grid, score, &mut s, &mut out);
        assert!(read > 0 && read < (w * h) as u64, "{read} pixels read");
        assert_eq!(read, paid, "the cut reads what it is charged for");
        // The middle row holds two runs, one on each marker, parted at the gap.
        let row = out.row(30);
        assert_eq!(row.len(), 2, "{row:?}");
        let mid = |r: &Run| f64::from(r.x0 + r.x1) / 2.0;
        assert!(
            (mid(&row[0]) - 37.5).abs() <= 1.0 && (mid(&row[1]) - 67.5).abs() <= 1.0,
            "{row:?}"
        );
        assert!(row[0].x1 <= 52 && row[1].x0 >= 53, "{row:?}");
        // Nothing is cut on the plain ground above and below.
        assert!(out.row(5).is_empty() && out.row(50).is_empty());
        // The gap's middle is no red of the gamut's (its hue is beyond
        // 340°-20°): no floor of the gamut's own pixels parts the two.
        let gap = crate::gamut::rgb_to_hsv(
            data[(30 * w + 52) * 3],
            data[(30 * w + 52) * 3 + 1],
            data[(30 * w + 52) * 3 + 2],
        );
        assert!(gap.0 > 20.0 && gap.0 < 340.0, "gap hue {gap:?}");
    }

    /// The cut of a part of a window keeps, within that part, the pixels the
    /// whole window's cut keeps, and nothing outside it: tracking's window
    /// then finds what `detect` found. Random colours on the left of the
    /// frame (contrast in every block), plain grey with red squares on the
    /// right (blocks never cut beside blocks cut), parts at the window's
    /// edges, across the two halves and one pixel wide, at block sides of 2
    /// to 16, in the whole frame and in a window whose edges fall at odd
    /// pixels within blocks.
    #[test]
    fn a_part_is_cut_as_the_whole_window_cuts_it() {
        let (w, h) = (160u32, 90u32);
        let noise = crate::simd::test_bytes((w * h * 3) as usize, 21);
        let mut data = vec![0u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                let px = if x < 100 {
                    [noise[i], noise[i + 1], noise[i + 2]]
                } else if (x / 12 + y / 12).is_multiple_of(3) {
                    [220, 40, 35]
                } else {
                    [128, 128, 128]
                };
                data[i..i + 3].copy_from_slice(&px);
            }
        }
        let frame = Frame::rgb8(&data, w, h, (w * 3) as usize).unwrap();
        let whole = Window::whole(w, h);
        let score = Score::new((340.0, 20.0));
        let mut s = Scratch::default();
        s.reserve(w);
        let mut cut = |grid: &Grid| {
            stats(&frame, grid, score, &mut s);
            thresholds(&mut s, KEEP_FRACTIONS[0]);
            let mut out = Runs::default();
            let read = cut_runs(&frame, Kernel::best(), grid, score, &mut s, &mut out);
            assert_eq!(read, cut_pixels(grid, &s.thr));
            out
        };
        let mut compared = 0;
        let odd = Window {
            x0: 21,
            y0: 11,
            x1: 151,
            y1: 85,
        };
        for (basis, side) in [4.0, 9.0, 15.0, 31.0]
            .into_iter()
            .flat_map(|side| [(whole, side), (odd, side)])
        {
            let all = cut(&Grid::new(basis, basis, (w, h), side).unwrap());
            for (x0, y0, x1, y1) in [
                (37, 5, 150, 30),
                (0, 0, w, h),
                (101, 40, 107, 89),
                (95, 60, w, h),
                (1, 1, 2, 2),
                (0, 33, 64, 34),
                (22, 12, 23, 13),
            ] {
                let part = Window { x0, y0, x1, y1 }.within(&basis);
                if part.x0 >= part.x1 || part.y0 >= part.y1 {
                    continue;
                }
                let (y0, y1) = (part.y0, part.y1);
                let grid = Grid::new(part, basis, (w, h), side).unwrap();
                let got = cut(&grid);
                assert_eq!(got.rows(), y1 as usize, "{part:?}");
                for y in 0..y1 {
                    let want: Vec<Run> = if y < y0 {
                        Vec::new()
                    } else {
                        all.row(y as usize)
                            .iter()
                            .filter_map(|r| part.clip(r))
                            .collect()
                    };
                    assert_eq!(
                        got.row(y as usize),
                        &want[..],
                        "{side} px, {part:?}, row {y}"
                    );
                    compared += want.len();
                }
            }
        }
        assert!(compared > 1000, "{compared} runs compared");
    }

    /// The cut of each pixel on its own: set where its block's threshold can be
    /// met and its score meets it, consecutive set pixels of a row one run.
    fn cut_by_pixel(frame: &Frame<'_>, grid: &Grid, score: Score, thr: &[i32]) -> Runs {
        let mut out = Runs::default();
        out.row_end.extend((0..grid.cut.y0).map(|_| 0));
        let bs = grid.bs as usize;
        for y in grid.cut.y0..grid.cut.y1 {
            let mut open = None;
            for x in grid.cut.x0..grid.cut.x1 {
                let (bx, by) = (
                    (x - grid.win.x0) as usize / bs,
                    (y - grid.win.y0) as usize / bs,
                );
                let t = thr[by * grid.nx + bx];
                let on = t != NEVER && score.of(frame.rgb_at(x, y).unwrap()) >= t;
                match (on, open) {
                    (true, None) => open = Some(x),
                    (false, Some(from)) => {
                        out.runs.push(Run { x0: from, x1: x });
                        open = None;
                    }
                    _ => {}
                }
            }
            if let Some(from) = open {
                out.runs.push(Run {
                    x0: from,
                    x1: grid.cut.x1,
                });
            }
            out.row_end.push(out.runs.len() as u32);
        }
        out
    }

    /// The masked cut, with every kernel and on packed RGB (read in place) as
    /// on BGRA (converted first), gives the runs of the per-pixel cut: random
    /// colours against thresholds drawn from their scores' range, a quarter of
    /// the blocks never cut, with blocks of 2, 4, 8 and 76 pixels, so that
    /// spans (whose words count from their first pixel) end at many offsets
    /// within a word, on a word's edge, and past one word. One scratch serves
    /// every cut. Where the CPU has a vector kernel, it is among those compared.
    #[test]
    fn the_masked_cut_cuts_as_each_pixel_does() {
        let (w, h) = (203usize, 37usize);
        let rgb = crate::simd::test_bytes(w * h * 3, 11);
        let bgra: Vec<u8> = rgb
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0], 0])
            .collect();
        let frames = [
            Frame::rgb8(&rgb, w as u32, h as u32, w * 3).unwrap(),
            Frame::new(
                &bgra,
                w as u32,
                h as u32,
                w * 4,
                crate::frame::PixelFormat::Bgra8,
            )
            .unwrap(),
        ];
        let draws = crate::simd::test_bytes(1 << 14, 12);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert!(Kernel::available().len() > 1, "the AVX2 kernel is compared");
        }
        let mut cases = 0;
        let mut s = Scratch::default();
        s.reserve(w as u32);
        // The last two cut part of the frame: their blocks' edges lie
        // outside it and their spans are clipped to it.
        for (case, (win, side)) in [
            ((0, 0, 203, 37), 15.0),
            ((5, 3, 200, 36), 6.0),
            ((1, 0, 131, 37), 150.0),
            ((63, 2, 66, 30), 4.0),
            ((37, 5, 150, 30), 16.0),
            ((3, 1, 11, 36), 76.0),
        ]
        .into_iter()
        .enumerate()
        {
            let win = Window {
                x0: win.0,
                y0: win.1,
                x1: win.2,
                y1: win.3,
            };
            let whole = Window::whole(w as u32, h as u32);
            let grid = Grid::new(win, whole, (w as u32, h as u32), side).unwrap();
            for hue in [(340.0, 20.0), (200.0, 260.0), (40.0, 80.0)] {
                let score = Score::new(hue);
                let thr: Vec<i32> = (0..grid.blocks())
                    .map(|i| {
                        let d = draws[(i * 7 + case * 131) % draws.len()];
                        if d.is_multiple_of(4) {
                            NEVER
                        } else {
                            (i32::from(d) - 128) * 300
                        }
                    })
                    .collect();
                for frame in &frames {
                    let want = cut_by_pixel(frame, &grid, score, &thr);
                    assert!(want.runs.len() > 10, "{win:?}: too few runs to compare");
                    for kernel in Kernel::available() {
                        // One scratch for every cut, as a detector keeps it:
                        // what an earlier cut or band left in it never shows.
                        s.thr = thr.clone();
                        let mut out = Runs::default();
                        let read = cut_runs(frame, kernel, &grid, score, &mut s, &mut out);
                        assert_eq!(read, cut_pixels(&grid, &thr));
                        assert_eq!(out.runs, want.runs, "{kernel:?} {win:?} {hue:?}");
                        assert_eq!(out.row_end, want.row_end, "{kernel:?} {win:?} {hue:?}");
                        cases += 1;
                    }
                }
            }
        }
        assert!(cases >= 24);
    }

    /// The block folds of a known width give what folding each chunk of any
    /// width gives, for every width the match names and past them, with a
    /// last block shorter than the others, and with fewer blocks than chunks.
    #[test]
    fn blocks_fold_as_their_chunks_do() {
        let cols: Vec<i32> = crate::simd::test_bytes(97, 5)
            .iter()
            .map(|&b| (i32::from(b) - 128) * 1000)
            .collect();
        for per_block in 1..=9 {
            for len in [0, 1, per_block, 3 * per_block, 97] {
                let cols = &cols[..len];
                for n in [len.div_ceil(per_block), len / per_block / 2 + 1] {
                    for (pick, start) in [
                        (i32::max as fn(i32, i32) -> i32, i32::MIN),
                        (i32::min, i32::MAX),
                    ] {
                        let mut want = vec![start; n];
                        for (b, c) in want.iter_mut().zip(cols.chunks(per_block)) {
                            *b = c.iter().copied().fold(*b, pick);
                        }
                        let mut got = vec![start; n];
                        fold_blocks(&mut got, cols, per_block, pick);
                        assert_eq!(got, want, "width {per_block}, {len} values, {n} blocks");
                    }
                }
            }
        }
    }

    /// The weights of r, g and b give the same score as the opponent form.
    #[test]
    fn the_weights_score_as_the_opponent_form() {
        for hue in [
            (340.0, 20.0),
            (200.0, 260.0),
            (40.0, 80.0),
            (100.0, 170.0),
            (290.0, 330.0),
        ] {
            let score = Score::new(hue);
            for v in (0..1u32 << 24).step_by(4099) {
                let c = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
                assert_eq!(
                    crate::simd::linear_score(score.w, c),
                    score.of(c),
                    "{hue:?} {c:?}"
                );
            }
        }
    }

    /// Each block's threshold is `keep` of the way from its ground to its peak,
    /// rounded up as `f64::ceil` rounds, for every keep fraction and contrasts
    /// from the least cut to the largest two scores can differ by, and a block
    /// below the least contrast is never cut.
    #[test]
    fn thresholds_round_the_kept_share_up() {
        // The largest score in size (see the bounds at the top).
        let most = 128 * 510 + 222 * 255;
        let mut contrasts: Vec<i32> = (MIN_CONTRAST..MIN_CONTRAST + 5000).collect();
        contrasts.extend((0..4000).map(|i| MIN_CONTRAST + i * 61));
        contrasts.push(2 * most);
        for &keep in &KEEP_FRACTIONS {
            let mut s = Scratch::default();
            for &c in &contrasts {
                // Grounds below, at and above zero.
                for g in [-most, -7, 0, 3, most - c] {
                    s.ground.push(g);
                    s.peak.push(g + c);
                }
            }
            s.ground.push(5);
            s.peak.push(5 + MIN_CONTRAST - 1);
            thresholds(&mut s, keep);
            let want = s
                .ground
                .iter()
                .zip(&s.peak)
                .map(|(&g, &p)| {
                    let c = i64::from(p) - i64::from(g);
                    if c >= i64::from(MIN_CONTRAST) {
                        (i64::from(g) + (keep * c as f64).ceil() as i64) as i32
                    } else {
                        NEVER
                    }
                })
                .collect::<Vec<_>>();
            assert_eq!(s.thr, want, "keep {keep}");
            assert_eq!(s.thr.last(), Some(&NEVER));
        }
    }
}
