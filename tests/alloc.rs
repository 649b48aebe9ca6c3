//! `detect` allocates nothing after the detector is built: every buffer is sized
//! for the worst case of the camera's frame when the `Detector` is made. With
//! `threads` ≥ 2 the only allocation is the job rayon boxes for each helper thread,
//! one per helper per frame, whatever the frame holds.
//!
//! The counters are the whole process's, so this suite has no test harness
//! (`harness = false`): the harness's own threads start the next test and print
//! results while one measures, and once counted 14 allocations that were not
//! `detect`'s. `main` runs the checks one after another, all four whatever
//! arguments it is given (a test name filters nothing here).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Pattern};

#[path = "common/blurred.rs"]
mod blurred;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);
/// Bytes currently allocated by the whole test binary.
static LIVE: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        LIVE.fetch_add(layout.size(), Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        LIVE.fetch_add(new_size, Ordering::SeqCst);
        LIVE.fetch_sub(layout.size(), Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn detect_does_not_allocate() {
    // Scenes of different content: found, hidden RCM, heavy clutter, no pattern.
    let mut frames = Vec::new();
    for (k, (hide_rcm, clutter, visible)) in [
        (false, 0, true),
        (true, 40, true),
        (false, 3000, true),
        (false, 200, false),
    ]
    .into_iter()
    .enumerate()
    {
        let mut spec = SceneSpec::flight(12.0, [600.0, 350.0], 15.0 * k as f64, 10.0, 0.0).unwrap();
        spec.background = Background::Terrain { seed: k as u64 };
        spec.noise_sigma = 2.0;
        spec.markers[0].visible = !hide_rcm;
        spec.markers.iter_mut().for_each(|m| m.visible &= visible);
        if clutter > 0 {
            spec.clutter = Some(Clutter {
                count: clutter,
                size_px: (2.0, 14.0),
                seed: k as u64,
                rgb: MARKER_RED,
                keep_out: Some(([600.0, 350.0], 45.0)),
                large_objects: 2,
            });
        }
        frames.push((spec.pose, render(&spec).unwrap().image));
    }
    let spec = SceneSpec::flight(12.0, [600.0, 350.0], 0.0, 0.0, 0.0).unwrap();
    for threads in [1usize, 2] {
        let mut cfg = DetectorConfig::new(spec.intrinsics, Pattern::grid3x3(2.0, 4.0).unwrap());
        cfg.threads = threads;
        let mut det = Detector::new(cfg).unwrap();
        let mut outcomes = Vec::new();
        for (pose, img) in &frames {
            let frame = Frame::from_rgb_image(img).unwrap();
            // A tracking call first: its one-thread window scan must not leave
            // the next two-thread pass short of buffers.
            let _ = det.track(&frame, pose).unwrap();
            let before = ALLOCS.load(Ordering::SeqCst);
            let d = det.detect(&frame, pose).unwrap();
            let after = ALLOCS.load(Ordering::SeqCst);
            // One pass over the pixels a frame; each hands one job to each helper.
            assert!(
                after - before < threads,
                "detect allocated {} times with {threads} threads",
                after - before
            );
            outcomes.push(d.is_ok());
        }
        // The frames exercise the found and not-found paths both.
        assert_eq!(outcomes, vec![true, true, true, false]);
    }
}

fn detect_does_not_allocate_on_a_hidden_row() {
    // A wing's edge hides a whole row: the relaxed match and the readings of
    // what hid it run (the first labelling finds too few markers).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/photo_wing_row.png");
    let img = colormark::image_io::open_rgb8(&path).unwrap();
    let cfg = colormark::FileConfig::load(&path.with_extension("toml")).unwrap();
    let mut det = Detector::new(cfg.detector.with_threads(1)).unwrap();
    let frame = Frame::from_rgb_image(&img).unwrap();
    // The first call sizes the buffers for this frame.
    assert!(det.detect(&frame, &cfg.pose).unwrap().is_ok());
    let before = ALLOCS.load(Ordering::SeqCst);
    let d = det.detect(&frame, &cfg.pose).unwrap();
    let after = ALLOCS.load(Ordering::SeqCst);
    // The reading of what hid the row did run, and says so.
    assert!(d.is_ok_and(|d| d.hidden_row_resolved), "{d:?}");
    assert_eq!(
        after - before,
        0,
        "detect allocated {} times",
        after - before
    );
}

fn detect_does_not_allocate_in_the_contrast_cut() {
    // Motion blur of R = 0.0175 over blue ground turns the markers magenta:
    // only the local-contrast cut finds them (not found with it off).
    // A 384×288 window of the flight camera around the pattern: rendering the
    // blur over the whole frame is slow under the aarch64 emulator.
    let spec = blurred::blurred_on([35, 55, 190], 0.0, 0.0, true);
    let scene = render(&spec).unwrap();
    let frame = Frame::from_rgb_image(&scene.image).unwrap();
    let cfg = DetectorConfig::new(spec.intrinsics, Pattern::grid3x3(2.0, 4.0).unwrap());
    let mut off = cfg.clone();
    off.matching.contrast_cut = false;
    let missed = Detector::new(off)
        .unwrap()
        .detect(&frame, &spec.pose)
        .unwrap();
    assert!(missed.is_err(), "found without the cut: {missed:?}");
    // Counted from the first call: the cut's buffers are reserved when the
    // detector is built, not sized by a frame.
    let mut det = Detector::new(cfg).unwrap();
    let before = ALLOCS.load(Ordering::SeqCst);
    let d = det.detect(&frame, &spec.pose).unwrap();
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(d.is_ok(), "{d:?}");
    assert_eq!(
        after - before,
        0,
        "detect allocated {} times",
        after - before
    );
}

/// The memory bound the README states for what `Detector::new` holds with the
/// default one gamut and 100,000 `max_blobs`: a part per pixel of the camera's frame
/// (worst-case runs, labels, candidate saturations)...
const BYTES_PER_PIXEL_BOUND: f64 = 16.0;
/// ...and a fixed part (the blob and moment lists for `max_blobs`, grids, tables).
const FIXED_BYTES_BOUND: f64 = 17.0e6;

fn detector_memory_is_bounded_as_documented() {
    for (w, h) in [(1280u32, 720u32), (3840, 2160)] {
        let k = colormark::Intrinsics::new(
            w,
            h,
            14493.0,
            14493.0,
            f64::from(w) / 2.0,
            f64::from(h) / 2.0,
        )
        .unwrap();
        let cfg = DetectorConfig::new(k, Pattern::grid3x3(2.0, 4.0).unwrap());
        let before = LIVE.load(Ordering::SeqCst);
        let det = Detector::new(cfg).unwrap();
        let held = LIVE.load(Ordering::SeqCst).saturating_sub(before);
        drop(det);
        let px = f64::from(w) * f64::from(h);
        eprintln!(
            "{w}x{h}: Detector::new holds {:.1} MB ({:.1} bytes a pixel)",
            held as f64 / 1e6,
            held as f64 / px
        );
        assert!(
            (held as f64) <= BYTES_PER_PIXEL_BOUND * px + FIXED_BYTES_BOUND,
            "{w}x{h}: {held} bytes"
        );
    }
}

fn main() {
    let checks: [(&str, fn()); 4] = [
        ("detect_does_not_allocate", detect_does_not_allocate),
        (
            "detect_does_not_allocate_on_a_hidden_row",
            detect_does_not_allocate_on_a_hidden_row,
        ),
        (
            "detect_does_not_allocate_in_the_contrast_cut",
            detect_does_not_allocate_in_the_contrast_cut,
        ),
        (
            "detector_memory_is_bounded_as_documented",
            detector_memory_is_bounded_as_documented,
        ),
    ];
    // A failed check panics, which fails the suite.
    for (name, check) in checks {
        check();
        println!("{name} ... ok");
    }
}
