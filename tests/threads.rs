//! The pixel pass split over threads gives the same result, bit for bit, on
//! scenes where the pattern is found (a comparison of misses alone would pass
//! with the detector switched off).

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Pattern};

/// Scenes of the six below that must be found, so that the comparison covers
/// detections and not only misses: two are too cluttered (one hides the RCM), the
/// other four are found.
const MIN_FOUND: usize = 4;

#[test]
fn threaded_detection_is_identical() {
    let mut found = 0;
    for k in 0..6u64 {
        let mut spec = SceneSpec::flight(
            8.0 + 3.0 * k as f64,
            [300.0 + 90.0 * k as f64, 200.0 + 50.0 * k as f64],
            20.0 * k as f64,
            15.0,
            10.0,
        )
        .unwrap();
        spec.background = Background::Terrain { seed: k };
        spec.noise_sigma = 2.5;
        spec.markers[(k % 9) as usize].visible = k % 3 != 0;
        spec.clutter = Some(Clutter {
            count: 200,
            size_px: (3.0, 20.0),
            seed: k,
            rgb: MARKER_RED,
            keep_out: None,
            large_objects: 2,
        });
        let img = render(&spec).unwrap().image;
        let frame = Frame::from_rgb_image(&img).unwrap();
        let mut results: Vec<(colormark::Outcome, Vec<colormark::Blob>)> = Vec::new();
        for threads in [1, 2, 3, 7] {
            let mut cfg = DetectorConfig::new(spec.intrinsics, Pattern::grid3x3(2.0, 4.0).unwrap());
            cfg.threads = threads;
            let mut det = Detector::new(cfg).unwrap();
            let d = det.detect(&frame, &spec.pose).unwrap();
            results.push((d, det.blobs().to_vec()));
        }
        found += usize::from(results[0].0.is_ok());
        for r in &results[1..] {
            assert_eq!(r, &results[0], "scene {k}");
        }
    }
    assert!(found >= MIN_FOUND, "found {found} of 6");
}
