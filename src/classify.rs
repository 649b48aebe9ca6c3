//! Frame → runs of in-gamut pixels: the value histogram (for equalisation) and the
//! per-pixel gamut test. These are the only passes over the pixels.

use crate::frame::{Frame, PixelFormat};
use crate::gamut::ChromaTest;

/// A horizontal run of in-gamut pixels `[x0, x1)` on one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Run {
    pub x0: u32,
    pub x1: u32,
}

/// Runs of a whole frame, row by row: the runs of row `y` are
/// `runs[row_end[y-1]..row_end[y]]`. Owned by the detector and reused.
#[derive(Debug, Default)]
pub(crate) struct Runs {
    pub runs: Vec<Run>,
    pub row_end: Vec<u32>,
}

impl Runs {
    pub(crate) fn row(&self, y: usize) -> &[Run] {
        let start = if y == 0 { 0 } else { self.row_end.get(y - 1).copied().unwrap_or(0) };
        let end = self.row_end.get(y).copied().unwrap_or(start);
        self.runs.get(start as usize..end as usize).unwrap_or(&[])
    }
}

/// 256-bin histogram of the value channel `max(r, g, b)` over every pixel.
pub(crate) fn value_histogram(frame: &Frame, hist: &mut [u32; 256]) {
    *hist = [0; 256];
    match frame.format() {
        PixelFormat::Rgb8 | PixelFormat::Bgr8 => hist_rows::<3>(frame, hist),
        PixelFormat::Rgba8 | PixelFormat::Bgra8 => hist_rows::<4>(frame, hist),
    }
}

fn hist_rows<const BPP: usize>(frame: &Frame, hist: &mut [u32; 256]) {
    // Four sub-histograms so that runs of equal values do not serialise on one
    // counter's store-to-load latency.
    let mut sub = [[0u32; 256]; 4];
    for y in 0..frame.height() {
        let row = frame.row(y);
        let mut quads = row.chunks_exact(4 * BPP);
        for q in &mut quads {
            for (k, h) in sub.iter_mut().enumerate() {
                let p = &q[k * BPP..k * BPP + 3];
                let v = p[0].max(p[1]).max(p[2]);
                h[usize::from(v)] += 1;
            }
        }
        for p in quads.remainder().chunks_exact(BPP) {
            let v = p[0].max(p[1]).max(p[2]);
            sub[0][usize::from(v)] += 1;
        }
    }
    for (i, h) in hist.iter_mut().enumerate() {
        *h = sub[0][i] + sub[1][i] + sub[2][i] + sub[3][i];
    }
}

/// Appends the runs of pixels that pass `test` and whose value lies in `v_range`.
pub(crate) fn classify(frame: &Frame, test: &ChromaTest, v_range: (u8, u8), out: &mut Runs) {
    out.runs.clear();
    out.row_end.clear();
    match frame.format() {
        PixelFormat::Rgb8 => classify_rows::<3, 0, 1, 2>(frame, test, v_range, out),
        PixelFormat::Bgr8 => classify_rows::<3, 2, 1, 0>(frame, test, v_range, out),
        PixelFormat::Rgba8 => classify_rows::<4, 0, 1, 2>(frame, test, v_range, out),
        PixelFormat::Bgra8 => classify_rows::<4, 2, 1, 0>(frame, test, v_range, out),
    }
}

fn classify_rows<const BPP: usize, const R: usize, const G: usize, const B: usize>(
    frame: &Frame,
    test: &ChromaTest,
    (v_lo, v_hi): (u8, u8),
    out: &mut Runs,
) {
    for y in 0..frame.height() {
        let row = frame.row(y);
        let mut start: Option<u32> = None;
        let mut x = 0u32;
        for p in row.chunks_exact(BPP) {
            let (r, g, b) = (p[R], p[G], p[B]);
            let v = r.max(g).max(b);
            let pass = v >= v_lo && v <= v_hi && test.accepts(r, g, b);
            match (pass, start) {
                (true, None) => start = Some(x),
                (false, Some(s)) => {
                    out.runs.push(Run { x0: s, x1: x });
                    start = None;
                }
                _ => {}
            }
            x += 1;
        }
        if let Some(s) = start {
            out.runs.push(Run { x0: s, x1: x });
        }
        // At most width/2 + 1 runs a row and 2^14 rows: the count fits in u32.
        out.row_end.push(out.runs.len() as u32);
    }
}
