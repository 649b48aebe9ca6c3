use super::*;
use crate::blobs::Labeller;
use crate::frame::{Frame, PixelFormat};
use crate::gamut::{Gamut, Preset};
use crate::runs::{Runs, Window};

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
    // Value floors at or below the interval's start (64) drop no pixel the
    // interval keeps: the runs must equal the reference with each.
    let floors = [0u8, 64, 40];
    for (&preset, floor) in presets.iter().zip(floors.iter().cycle()) {
        let g = Gamut::preset(preset);
        let t = g.chroma_test();
        let mut cl = Classifier::new(&[t]);
        cl.set_kernel(kernel);
        cl.set_value_floor(*floor);
        let scan = cl.scan(&frame, 1);
        let hist = *scan.hist();
        // The histogram counts every HIST_COL_STEP-th pixel of every
        // HIST_ROW_STEP-th row.
        let mut want_hist = [0u32; 256];
        let rows = buf
            .chunks_exact(w as usize * 3)
            .step_by(super::pass::HIST_ROW_STEP as usize);
        let pixels = |r: &'_ [u8]| -> Vec<[u8; 3]> {
            let px = r.chunks_exact(3).step_by(super::pass::HIST_COL_STEP);
            px.map(|p| [p[0], p[1], p[2]]).collect()
        };
        for p in rows.flat_map(pixels) {
            want_hist[usize::from(p[0].max(p[1]).max(p[2]))] += 1;
        }
        assert_eq!(hist, want_hist);
        let v = (64u8, 250u8);
        let mut runs = Runs::default();
        let mut classified = scan.resolve(&[Some(v)]);
        // The whole frame, then a window inside it (the recovery's); ceilings
        // and floors in the orders the detector's retries use them, mixed
        // (they share the saturations read once a window), and back to the
        // whole band.
        let inner = Window {
            y0: h / 4,
            y1: h - h / 4,
            x0: w / 3 + 1,
            x1: w - w / 5,
        };
        let bands = [
            (0u8, 255u8),
            (0, 240),
            (0, 225),
            (115, 255),
            (150, 255),
            (200, 255),
            (0, 240),
            (0, 255),
        ];
        for win in [Window::whole(w, h), inner, Window::whole(w, h)] {
            for (s_min, s_max) in bands {
                if s_max == u8::MAX {
                    classified.cut(0, s_min, &win, &mut runs);
                } else {
                    classified.cut_below(0, s_max, &win, &mut runs);
                }
                for y in 0..h {
                    let mut want = vec![false; w as usize];
                    for x in 0..w {
                        let [r, gg, b] = frame.rgb_at(x, y).unwrap();
                        let val = r.max(gg).max(b);
                        let sat = simd::saturation_255(val, r.min(gg).min(b));
                        let inside = (win.x0..win.x1).contains(&x) && (win.y0..win.y1).contains(&y);
                        want[x as usize] = inside
                            && t.accepts(r, gg, b)
                            && val >= v.0
                            && val <= v.1
                            && sat >= s_min
                            && sat <= s_max;
                    }
                    let mut got = vec![false; w as usize];
                    for run in runs.row(y as usize) {
                        for x in run.x0..run.x1 {
                            got[x as usize] = true;
                        }
                    }
                    assert_eq!(
                        got, want,
                        "{kernel:?} {preset:?} floor {floor} {win:?} band {s_min}-{s_max} row {y}"
                    );
                }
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
        let mut cl = Classifier::new(&[t]);
        cl.set_kernel(kernel);
        let scan = cl.scan(&f, 1);
        let hist = *scan.hist();
        let mut r = Runs::default();
        let whole = Window::whole(f.width(), f.height());
        scan.resolve(&[Some((0, 255))]).cut(0, 0, &whole, &mut r);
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
                    let mut cl = Classifier::new(&tests);
                    cl.set_kernel(kernel);
                    let hist = *cl
                        .scan_window(f, 1, rows.clone(), cols.clone(), true)
                        .hist();
                    let noted = cl.noted();
                    // Unranked (tracking's window): the same chunks, no histogram.
                    let none = *cl
                        .scan_window(f, 1, rows.clone(), cols.clone(), false)
                        .hist();
                    assert_eq!(
                        none, [0u32; 256],
                        "{kernel:?}: an unranked pass counts nothing"
                    );
                    assert_eq!(cl.noted(), noted, "{kernel:?}: unranked, the same chunks");
                    got.push((hist, noted));
                }
                for g in &got[1..] {
                    assert_eq!(g, &got[0], "{:?} {rows:?} {cols:?}", f.format());
                }
            }
        }
    }
}

/// Row `y` of `runs` as one flag a pixel of a `w`-pixel row, checking that the
/// runs are non-empty, ordered and maximal.
pub(super) fn row_mask(runs: &Runs, y: u32, w: u32) -> Vec<bool> {
    let mut got = vec![false; w as usize];
    let mut end = None;
    for run in runs.row(y as usize) {
        assert!(run.x0 < run.x1 && end.is_none_or(|e| run.x0 > e));
        end = Some(run.x1);
        got[run.x0 as usize..run.x1 as usize].fill(true);
    }
    got
}

/// Rows of mixed texture: colour noise, short and long coloured segments, a
/// red pixel every other pixel (the most runs a row can have), solid red, or
/// grey, by row.
pub(super) fn mixed(w: u32, h: u32, seed: u64) -> Vec<u8> {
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
            let mut cl = Classifier::new(&tests);
            cl.reserve(w, h, threads);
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
                    let scan = cl.scan_window(f, threads, rows.clone(), cols.clone(), true);
                    let mut classified = scan.resolve(vr);
                    for (g, s_min) in (0..4).flat_map(|g| [(g, 0u8), (g, 150)]) {
                        let mut runs = Runs::default();
                        classified.cut(g, s_min, &Window::whole(w, h), &mut runs);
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
                            let got = row_mask(&runs, y, w);
                            assert!(
                                got == want,
                                "{kernel:?} {w}x{h} {:?} threads {threads} rows {rows:?} \
                                 cols {cols:?} {vr:?} gamut {g} s_min {s_min} y {y}",
                                f.format()
                            );
                        }
                        // The run-wise labelling, and the one-pass one with room
                        // and (giving up midway, then run-wise) without.
                        let mut by_runs = Vec::new();
                        let n =
                            Labeller::default().label_by_runs(&runs, h, 1 << 20, 0, &mut by_runs);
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

/// The pass over a reach (`scan_reach`) counts the histogram `scan` counts
/// over the whole frame, whatever the window: odd first columns, windows at
/// the frame's edges, empty, a column or a row wide, or past the frame; for
/// every kernel, thread count and pixel format, YUV (converted row by row)
/// included. Its candidates are the whole frame's inside the window (its
/// columns widened to whole blocks) and none outside.
#[test]
fn a_reach_is_the_whole_frame_within_it() {
    use super::pass::REACH_COL_BLOCK;
    let (w, h) = (203u32, 41u32);
    let tests = [
        Gamut::preset(Preset::Red).chroma_test(),
        Gamut::preset(Preset::Green).chroma_test(),
    ];
    let rgb = mixed(w, h, 3);
    let bgra: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|p| [p[2], p[1], p[0], 9])
        .collect();
    // YUYV: a luma a pixel, chroma a pixel pair, from the noise bytes.
    let yuyv_w = w - 1;
    let yuyv = bytes((yuyv_w * h * 2) as usize, 8);
    let frames = [
        Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap(),
        Frame::new(&bgra, w, h, w as usize * 4, PixelFormat::Bgra8).unwrap(),
        Frame::yuyv(&yuyv, yuyv_w as usize * 2, yuyv_w, h).unwrap(),
    ];
    let vr = [Some((30u8, 255u8)), Some((0, 200))];
    let windows = [
        (0, 0, 0, 0),
        (3, 29, 5, 150),
        (0, 41, 17, 18),
        (10, 11, 0, 203),
        (0, 41, 0, 203),
        (40, 41, 190, 203),
        (1, 40, 33, 97),
        (100, 200, 300, 400),
    ];
    for f in &frames {
        let (fw, fh) = (f.width(), f.height());
        for (kernel, threads) in Kernel::available()
            .into_iter()
            .flat_map(|k| [1usize, 3].map(|t| (k, t)))
        {
            let mut cl = Classifier::new(&tests);
            cl.reserve(fw, fh, threads);
            cl.set_kernel(kernel);
            let scan = cl.scan(f, threads);
            let hist = *scan.hist();
            let mut whole = scan.resolve(&vr);
            let all = Window::whole(fw, fh);
            let masks: Vec<Vec<Vec<bool>>> = (0..2)
                .map(|g| {
                    let mut runs = Runs::default();
                    whole.cut(g, 0, &all, &mut runs);
                    (0..fh).map(|y| row_mask(&runs, y, fw)).collect()
                })
                .collect();
            for (y0, y1, x0, x1) in windows {
                let win = Window { y0, y1, x0, x1 };
                let scan = cl.scan_reach(f, threads, win);
                let what = format!("{kernel:?} threads {threads} {:?} {win:?}", f.format());
                assert_eq!(scan.hist(), &hist, "{what}: the histogram");
                let mut reach = scan.resolve(&vr);
                let cx1 = x1.div_ceil(REACH_COL_BLOCK) * REACH_COL_BLOCK;
                let cx0 = x0 - x0 % REACH_COL_BLOCK;
                for (g, mask) in masks.iter().enumerate() {
                    let mut runs = Runs::default();
                    reach.cut(g, 0, &all, &mut runs);
                    for y in 0..fh {
                        let want: Vec<bool> = (0..fw)
                            .map(|x| {
                                let inside = (y0..y1).contains(&y) && (cx0..cx1).contains(&x);
                                inside && mask[y as usize][x as usize]
                            })
                            .collect();
                        assert_eq!(row_mask(&runs, y, fw), want, "{what}: gamut {g} row {y}");
                    }
                }
            }
        }
    }
}

/// `count_outside` counts the frame's even pixels of its even rows outside any
/// rectangle, odd first columns included (which `scan_reach` never passes it:
/// its windows start on whole blocks), against a count pixel by pixel.
#[test]
fn the_outside_count_takes_the_frames_own_columns() {
    let (w, h) = (203u32, 41u32);
    let rgb = mixed(w, h, 5);
    let f = Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap();
    let tests = [Gamut::preset(Preset::Red).chroma_test()];
    for kernel in Kernel::available() {
        // Windows ending on odd columns: the spans after them start odd.
        for (rows, cols) in [
            (3..29, 5..151),
            (0..41, 16..17),
            (10..11, 1..201),
            (0..0, 0..0),
        ] {
            let mut cl = Classifier::new(&tests);
            cl.set_kernel(kernel);
            // An empty window: the bands made, the histogram cleared.
            let _ = cl.scan_window(&f, 1, 0..0, 0..0, true);
            cl.count_outside(&f, rows.clone(), cols.clone());
            let mut want = [0u32; 256];
            for y in (0..h).step_by(2) {
                for x in (0..w).step_by(2) {
                    if rows.contains(&y) && cols.contains(&x) {
                        continue;
                    }
                    let [r, g, b] = f.rgb_at(x, y).unwrap();
                    want[usize::from(r.max(g).max(b))] += 1;
                }
            }
            assert_eq!(cl.hist, want, "{kernel:?} rows {rows:?} cols {cols:?}");
        }
    }
}

#[test]
fn the_saturated_share_reads_a_lattice_of_the_candidates() {
    // Crimson (saturation 216 of 255) in the left half, a deeper red (252) in
    // the right, both red to the gamut: a ceiling of 240 leaves out half.
    let (w, h) = (128u32, 16u32);
    let mut buf = Vec::with_capacity((w * h * 3) as usize);
    for _ in 0..h {
        for x in 0..w {
            buf.extend_from_slice(if x < w / 2 {
                &[226, 35, 40]
            } else {
                &[175, 2, 8]
            });
        }
    }
    let frame = Frame::rgb8(&buf, w, h, w as usize * 3).unwrap();
    let t = Gamut::preset(Preset::Red).chroma_test();
    let mut cl = Classifier::new(&[t]);
    let classified = cl.scan(&frame, 1).resolve(&[Some((24, 255))]);
    let whole = Window::whole(w, h);
    assert_eq!(classified.saturated_share(240, &whole), 0.5);
    assert_eq!(classified.saturated_share(200, &whole), 1.0);
    assert_eq!(classified.saturated_share(255, &whole), 0.0);
    // A window over the right half alone.
    let right = Window { x0: w / 2, ..whole };
    assert_eq!(classified.saturated_share(240, &right), 1.0);
    // No candidate in the window: nothing read.
    let empty = Window {
        x0: 3,
        x1: 3,
        ..whole
    };
    assert_eq!(classified.saturated_share(240, &empty), 0.0);
}
