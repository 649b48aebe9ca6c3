//! `detect` allocates nothing after the detector is built: every buffer is sized
//! for the worst case of the camera's frame when the `Detector` is made.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Pattern};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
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
    let mut det = Detector::new(DetectorConfig::new(
        spec.intrinsics,
        Pattern::grid3x3(2.0, 4.0).unwrap(),
    ))
    .unwrap();
    let mut outcomes = Vec::new();
    for (pose, img) in &frames {
        let frame = Frame::from_rgb_image(img).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        let d = det.detect(&frame, pose).unwrap();
        let after = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(
            after - before,
            0,
            "detect allocated {} times",
            after - before
        );
        outcomes.push(d.is_some());
    }
    // The frames exercise the found and not-found paths both.
    assert_eq!(outcomes, vec![true, true, true, false]);
}
