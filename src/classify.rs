//! Frame → runs of in-gamut pixels, in one pass over the pixels.
//!
//! Equalisation (Section 3.1.1) only moves the value threshold, and the hue and
//! saturation test does not depend on it. So one pass computes, per pixel, the value
//! `max(r, g, b)` into the histogram and the hue/saturation test; pixels that pass
//! the latter are kept as runs with their values. Once the histogram is complete
//! the value interval is known and those few runs are cut to it. No HSV or
//! equalised image is ever written.

use crate::frame::{Frame, PixelFormat};
use crate::gamut::ChromaTest;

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

/// Pixels processed together: long enough for the vector loop, short enough that
/// the scratch stays in L1.
const CHUNK: usize = 64;

/// The hue/saturation test in `f32` lanes. Every quantity is an integer below 2^24
/// (hue·d ≤ 5760·255, d·65536 ≤ 255·65536), so `f32` arithmetic is exact and this
/// agrees bit for bit with [`ChromaTest::accepts`]; `f32` because it vectorises on
/// baseline x86-64 (SSE2) and aarch64 (NEON) alike.
#[derive(Debug, Clone, Copy)]
struct ChromaF {
    h_lo: f32,
    h_hi: f32,
    wraps: bool,
    s_lo: f32,
    s_hi: f32,
    s_lo_positive: bool,
}

impl ChromaF {
    fn new(t: &ChromaTest) -> Self {
        let (h_lo, h_hi, wraps, s_lo, s_hi) = t.parts();
        Self {
            h_lo: h_lo as f32,
            h_hi: h_hi as f32,
            wraps,
            s_lo: s_lo as f32,
            s_hi: s_hi as f32,
            s_lo_positive: s_lo > 0,
        }
    }
}

/// Most distinct gamuts one pattern may use (markers may each carry their own).
pub const MAX_GAMUTS: usize = 4;

/// Candidate runs of one gamut: pixels passing its hue/saturation test, with the
/// value of each of their pixels.
#[derive(Debug, Default, Clone)]
struct GamutCand {
    runs: Runs,
    v: Vec<u8>,
    /// Saturation of each candidate pixel in 1/255, for re-cutting at a stricter
    /// threshold without another pass over the frame.
    s: Vec<u8>,
    open: Option<u32>,
}

impl GamutCand {
    fn clear(&mut self) {
        self.runs.runs.clear();
        self.runs.row_end.clear();
        self.v.clear();
        self.s.clear();
        self.open = None;
    }

    /// Appends the passing pixels of one chunk starting at `x0`.
    fn push_chunk(&mut self, x0: u32, mask: &[u8], v: &[u8], sat: &[u8]) {
        for (i, ((&pass, &val), &s)) in mask.iter().zip(v.iter()).zip(sat.iter()).enumerate() {
            let x = x0 + i as u32;
            match (pass != 0, self.open) {
                (true, None) => self.open = Some(x),
                (false, Some(s)) => {
                    self.runs.runs.push(Run { x0: s, x1: x });
                    self.open = None;
                }
                _ => {}
            }
            if pass != 0 {
                self.v.push(val);
                self.s.push(s);
            }
        }
    }

    /// Closes an open run at `x` (a chunk with no passing pixel, or the row end).
    fn close(&mut self, x: u32) {
        if let Some(s) = self.open.take() {
            self.runs.runs.push(Run { x0: s, x1: x });
        }
    }

    fn end_row(&mut self, width: u32) {
        self.close(width);
        // At most width/2 + 1 runs a row and 2^14 rows: the count fits in u32.
        self.runs.row_end.push(self.runs.runs.len() as u32);
    }
}

/// Per-frame classification state, owned by the detector.
#[derive(Debug, Default, Clone)]
pub struct Classifier {
    cands: Vec<GamutCand>,
    /// Row scratch: max over each 3-byte window, and the prefilter flag.
    win_max: Vec<u8>,
    flag: Vec<u8>,
}

impl Classifier {
    /// Pass over the pixels: fills `hist` with the value histogram of the whole
    /// frame and keeps, per gamut, the runs that pass its hue/saturation test.
    /// At most [`MAX_GAMUTS`] tests are used.
    pub(crate) fn scan(&mut self, frame: &Frame, tests: &[ChromaTest], hist: &mut [u32; 256]) {
        let tests = tests.get(..tests.len().min(MAX_GAMUTS)).unwrap_or(&[]);
        self.cands.resize_with(tests.len(), GamutCand::default);
        self.cands.iter_mut().for_each(GamutCand::clear);
        let mut cs = [ChromaF::new(&ChromaTest::NONE); MAX_GAMUTS];
        for (c, t) in cs.iter_mut().zip(tests) {
            *c = ChromaF::new(t);
        }
        let cs = cs.get(..tests.len()).unwrap_or(&[]);
        let mut sub = [[0u32; 256]; 4];
        match frame.format() {
            PixelFormat::Rgb8 => self.scan_rows::<3, 0, 1, 2>(frame, cs, &mut sub),
            PixelFormat::Bgr8 => self.scan_rows::<3, 2, 1, 0>(frame, cs, &mut sub),
            PixelFormat::Rgba8 => self.scan_rows::<4, 0, 1, 2>(frame, cs, &mut sub),
            PixelFormat::Bgra8 => self.scan_rows::<4, 2, 1, 0>(frame, cs, &mut sub),
        }
        for (i, h) in hist.iter_mut().enumerate() {
            *h = sub[0][i] + sub[1][i] + sub[2][i] + sub[3][i];
        }
    }

    fn scan_rows<const BPP: usize, const R: usize, const G: usize, const B: usize>(
        &mut self,
        frame: &Frame,
        cs: &[ChromaF],
        sub: &mut [[u32; 256]; 4],
    ) {
        let mut v = [0u8; CHUNK];
        let mut m = [0u8; CHUNK];
        let mut sat = [0u8; CHUNK];
        // Conservative saturation prefilter in 16-bit lanes: d·65536 ≥ s_lo·max
        // implies d·256 ≥ ⌊s_lo/256⌋·max, so a pixel failing the latter fails the
        // exact test too. Only chunks with a pixel passing it get the exact test.
        // With several gamuts the loosest bound serves.
        let s_lo_min = cs.iter().map(|c| c.s_lo as u32).min().unwrap_or(0);
        let s_lo_256 = (s_lo_min / 256).min(256) as u16;
        let width = frame.width();
        for y in 0..frame.height() {
            let row = frame.row(y);
            let n_bytes = row.len();
            // Every position but the last two is overwritten below; those two are no
            // pixel's first byte, so stale values there are never read.
            self.win_max.resize(n_bytes, 0);
            self.flag.resize(n_bytes, 0);
            // Max and min over every window of 3 bytes: at a pixel's first byte the
            // window is exactly its colour bytes (alpha is the 4th). Plain slices
            // zipped so the loop vectorises at full byte width.
            if n_bytes >= 3 {
                let (a, b2, c2) = (&row[..n_bytes - 2], &row[1..n_bytes - 1], &row[2..]);
                for (((mx, f), (&x0, &x1)), &x2) in self
                    .win_max
                    .iter_mut()
                    .zip(self.flag.iter_mut())
                    .zip(a.iter().zip(b2.iter()))
                    .zip(c2.iter())
                {
                    let hi = x0.max(x1).max(x2);
                    let lo = x0.min(x1).min(x2);
                    *mx = hi;
                    let d = u16::from(hi - lo);
                    *f = u8::from(d * 256 >= s_lo_256 * u16::from(hi));
                }
            }
            let mut x0 = 0u32;
            for (chunk, (mxc, fc)) in row.chunks(CHUNK * BPP).zip(
                self.win_max
                    .chunks(CHUNK * BPP)
                    .zip(self.flag.chunks(CHUNK * BPP)),
            ) {
                let n = chunk.len() / BPP;
                // Histogram with four interleaved counters, so repeated values do not
                // serialise on one counter; and whether any pixel may pass.
                let mut any = 0u8;
                let mut quads_v = mxc.chunks_exact(4 * BPP);
                let mut quads_f = fc.chunks_exact(4 * BPP);
                for (qv, qf) in (&mut quads_v).zip(&mut quads_f) {
                    sub[0][usize::from(qv[0])] += 1;
                    sub[1][usize::from(qv[BPP])] += 1;
                    sub[2][usize::from(qv[2 * BPP])] += 1;
                    sub[3][usize::from(qv[3 * BPP])] += 1;
                    any |= qf[0] | qf[BPP] | qf[2 * BPP] | qf[3 * BPP];
                }
                for (pv, pf) in quads_v
                    .remainder()
                    .chunks(BPP)
                    .zip(quads_f.remainder().chunks(BPP))
                {
                    sub[0][usize::from(pv.first().copied().unwrap_or(0))] += 1;
                    any |= pf.first().copied().unwrap_or(0);
                }
                if any == 0 {
                    self.cands.iter_mut().for_each(|g| g.close(x0));
                } else {
                    for (g, c) in self.cands.iter_mut().zip(cs) {
                        chroma_chunk::<BPP, R, G, B>(chunk, c, &mut v, &mut m, &mut sat);
                        g.push_chunk(x0, m.get(..n).unwrap_or(&[]), &v, &sat);
                    }
                }
                x0 += n as u32;
            }
            self.cands.iter_mut().for_each(|g| g.end_row(width));
        }
    }

    /// Cuts gamut `g`'s candidate runs to the pixels whose value lies in
    /// `[v_lo, v_hi]` and whose saturation (1/255) is at least `s_min`.
    pub(crate) fn finish(&self, g: usize, (v_lo, v_hi): (u8, u8), s_min: u8, out: &mut Runs) {
        out.runs.clear();
        out.row_end.clear();
        let Some(cand) = self.cands.get(g) else {
            return;
        };
        let mut k = 0usize;
        for y in 0..cand.runs.rows() {
            for run in cand.runs.row(y) {
                let len = (run.x1 - run.x0) as usize;
                let vals = cand.v.get(k..k + len).unwrap_or(&[]);
                let sats = cand.s.get(k..k + len).unwrap_or(&[]);
                k += len;
                let mut open: Option<u32> = None;
                for (i, (&val, &s)) in vals.iter().zip(sats.iter()).enumerate() {
                    let x = run.x0 + i as u32;
                    let pass = val >= v_lo && val <= v_hi && s >= s_min;
                    match (pass, open) {
                        (true, None) => open = Some(x),
                        (false, Some(s)) => {
                            out.runs.push(Run { x0: s, x1: x });
                            open = None;
                        }
                        _ => {}
                    }
                }
                if let Some(s) = open {
                    out.runs.push(Run { x0: s, x1: run.x1 });
                }
            }
            out.row_end.push(out.runs.len() as u32);
        }
    }
}

/// Value and hue/saturation mask of up to [`CHUNK`] packed pixels. The pixels are
/// first split into planes, then tested in straight-line lane arithmetic with
/// selects, which the compiler vectorises (the split keeps the 3- or 4-byte stride
/// out of the arithmetic loop).
#[inline(always)]
fn chroma_chunk<const BPP: usize, const R: usize, const G: usize, const B: usize>(
    chunk: &[u8],
    c: &ChromaF,
    v_out: &mut [u8; CHUNK],
    m_out: &mut [u8; CHUNK],
    s_out: &mut [u8; CHUNK],
) {
    const K: f32 = 60.0 * crate::gamut::HUE_SCALE as f32;
    const SAT: f32 = crate::gamut::SAT_SCALE as f32;
    let mut rp = [0u8; CHUNK];
    let mut gp = [0u8; CHUNK];
    let mut bp = [0u8; CHUNK];
    for (i, p) in chunk.chunks_exact(BPP).take(CHUNK).enumerate() {
        rp[i] = p[R];
        gp[i] = p[G];
        bp[i] = p[B];
    }
    let (h_lo, h_hi, s_lo, s_hi) = (c.h_lo, c.h_hi, c.s_lo, c.s_hi);
    let wraps = c.wraps;
    let black_fails = c.s_lo_positive;
    for i in 0..CHUNK {
        let (r8, g8, b8) = (rp[i], gp[i], bp[i]);
        let max8 = r8.max(g8).max(b8);
        let min8 = r8.min(g8).min(b8);
        v_out[i] = max8;
        let (r, g, b) = (f32::from(r8), f32::from(g8), f32::from(b8));
        let max = f32::from(max8);
        let d = max - f32::from(min8);
        let is_r = r8 == max8;
        let is_g = !is_r & (g8 == max8);
        // Hexcone hue times d (OpenCV's sector order: r, then g, then b).
        let num = if is_r {
            g - b
        } else if is_g {
            b - r
        } else {
            r - g
        };
        let base = if is_r {
            0.0
        } else if is_g {
            2.0
        } else {
            4.0
        };
        let hd0 = K * (base * d + num);
        let hd = if hd0 < 0.0 { hd0 + 6.0 * K * d } else { hd0 };
        let (lo, hi) = (h_lo * d, h_hi * d);
        let above = hd >= lo;
        let below = hd <= hi;
        let hue_ok = if wraps { above | below } else { above & below };
        let ds = d * SAT;
        let sat_ok = (ds >= s_lo * max) & (ds <= s_hi * max) & !((max8 == 0) & black_fails);
        m_out[i] = u8::from(hue_ok & sat_ok);
        // Saturation in 1/255, rounded down, for stricter re-cuts.
        s_out[i] = if max8 == 0 {
            0
        } else {
            (d * 255.0 / max) as u8
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gamut::{Gamut, Preset};

    /// Deterministic pseudo-random bytes (SplitMix64).
    fn bytes(n: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = s;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31)) as u8
            })
            .collect()
    }

    #[test]
    fn lane_test_equals_integer_reference() {
        let (w, h) = (197u32, 31u32);
        let buf = bytes((w * h * 3) as usize, 7);
        let frame = Frame::rgb8(&buf, w, h, w as usize * 3).unwrap();
        for preset in [
            Preset::Red,
            Preset::Green,
            Preset::Blue,
            Preset::Yellow,
            Preset::Magenta,
        ] {
            let g = Gamut::preset(preset);
            let t = g.chroma_test();
            let mut cl = Classifier::default();
            let mut hist = [0u32; 256];
            cl.scan(&frame, &[t], &mut hist);
            let mut want_hist = [0u32; 256];
            for p in buf.chunks_exact(3) {
                want_hist[usize::from(p[0].max(p[1]).max(p[2]))] += 1;
            }
            assert_eq!(hist, want_hist);
            let v = (64u8, 250u8);
            let mut runs = Runs::default();
            cl.finish(0, v, 0, &mut runs);
            for y in 0..h {
                let mut want = vec![false; w as usize];
                for x in 0..w {
                    let [r, gg, b] = frame.rgb_at(x, y).unwrap();
                    let val = r.max(gg).max(b);
                    want[x as usize] = t.accepts(r, gg, b) && val >= v.0 && val <= v.1;
                }
                let mut got = vec![false; w as usize];
                for run in runs.row(y as usize) {
                    for x in run.x0..run.x1 {
                        got[x as usize] = true;
                    }
                }
                assert_eq!(got, want, "{preset:?} row {y}");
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
        let run = |f: Frame| {
            let mut cl = Classifier::default();
            let mut hist = [0u32; 256];
            cl.scan(&f, &[t], &mut hist);
            let mut r = Runs::default();
            cl.finish(0, (0, 255), 0, &mut r);
            (hist, r.runs, r.row_end)
        };
        let a = run(Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap());
        let b = run(Frame::new(&bgra, w, h, w as usize * 4, PixelFormat::Bgra8).unwrap());
        assert_eq!(a, b);
    }
}
