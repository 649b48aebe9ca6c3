//! Tracking: the window around the last detection is searched first, the whole
//! frame when that fails.

use colormark::synth::{render, Background, SceneSpec};
use colormark::{Detector, DetectorConfig, Frame, Intrinsics, Pattern};

#[path = "common/blurred.rs"]
mod blurred;

/// The size of the blurred scenes' frames (the evaluation's motion-blur window).
const WINDOW: (u32, u32) = (384, 288);

/// The core acceptance tolerance for the RCM.
const TOLERANCE_PX: f64 = 0.5;

#[test]
fn tracks_a_moving_pattern_and_recovers_after_losing_it() {
    let spec0 = SceneSpec::flight(12.0, [400.0, 300.0], 0.0, 10.0, 0.0).unwrap();
    let mut det = Detector::new(DetectorConfig::new(
        spec0.intrinsics,
        Pattern::grid3x3(2.0, 4.0).unwrap(),
    ))
    .unwrap();
    let mut hits = Vec::new();
    for k in 0..8u32 {
        // The pattern moves 9 px right and 4 px down a frame, and rolls 2°;
        // frame 4 has no pattern.
        let rcm = [400.0 + 9.0 * f64::from(k), 300.0 + 4.0 * f64::from(k)];
        let mut spec = SceneSpec::flight(12.0, rcm, 2.0 * f64::from(k), 10.0, 0.0).unwrap();
        spec.background = Background::Terrain { seed: u64::from(k) };
        spec.noise_sigma = 2.0;
        let gone = k == 4;
        spec.markers.iter_mut().for_each(|m| m.visible = !gone);
        let s = render(&spec).unwrap();
        let d = det
            .track(&Frame::from_rgb_image(&s.image).unwrap(), &spec.pose)
            .unwrap();
        if gone {
            assert!(d.is_err());
        } else {
            let d = d.unwrap_or_else(|r| panic!("frame {k}: {r:?}"));
            let e = ((d.rcm_px[0] - s.truth.rcm_px[0]).powi(2)
                + (d.rcm_px[1] - s.truth.rcm_px[1]).powi(2))
            .sqrt();
            assert!(e <= TOLERANCE_PX, "frame {k}: {e} px");
        }
        hits.push(det.window_hit());
    }
    // Frame 0 and the frame after the loss need the whole frame; the others hit.
    assert_eq!(
        hits,
        vec![false, true, true, true, false, false, true, true]
    );
}

/// `track` on the frame and pose `detect` has just found the pattern in must find
/// it inside its window, with the same detection; `what` names the scene.
/// Returns whether detect found the pattern, and whether as a blur-merged group.
fn window_finds_what_detect_found(
    det: &mut Detector,
    frame: &Frame,
    pose: &colormark::Pose,
    what: &str,
) -> Option<bool> {
    let d = det.detect(frame, pose).unwrap().ok()?;
    let t = det.track(frame, pose).unwrap();
    assert!(
        det.window_hit(),
        "{what}: track fell back to the whole frame ({t:?})"
    );
    // The window's pixels are the frame's, so the stages see the same blobs:
    // the result is the same to the bit, not merely close.
    assert_eq!(t, Ok(d), "{what}: the window's detection differs");
    Some(d.blur_merged)
}

#[test]
fn track_on_the_detected_frame_stays_in_its_window() {
    use colormark::synth::{Clutter, MotionBlur, MARKER_RED};
    let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
    let (mut found, mut blur_merged, mut total) = (0, 0, 0);
    // Sizes, rolls and tilts across the evaluation's ranges; clutter with large
    // objects (whose blobs, far from the pattern, the window does not hold), and
    // motion blur long enough that only the recovery step (re-cuts, or the
    // pattern as one blur-merged group) finds the pattern.
    for i in 0..18u32 {
        let f = f64::from(i);
        let size = [6.0, 10.0, 15.0][i as usize % 3];
        let roll = -40.0 + 5.0 * f;
        let tilt = [0.0, 30.0, -25.0][(i as usize / 3) % 3];
        let rcm = [250.0 + 45.0 * f, 150.0 + 23.0 * f];
        let mut spec = SceneSpec::flight(size, rcm, roll, tilt, 20.0 * f).unwrap();
        let mut rcm = rcm;
        if i >= 6 {
            // Blurred scenes in a window of the flight camera's frame (rendering
            // motion blur over a whole frame takes seconds): the same pose seen
            // through the principal point moved by the window's corner.
            let k = spec.intrinsics;
            let corner = [rcm[0] - 160.0 - 3.0 * f, rcm[1] - 150.0 + 2.0 * f];
            spec.intrinsics = Intrinsics::new(
                WINDOW.0,
                WINDOW.1,
                k.fx(),
                k.fy(),
                k.cx() - corner[0],
                k.cy() - corner[1],
            )
            .unwrap();
            rcm = [rcm[0] - corner[0], rcm[1] - corner[1]];
        }
        spec.background = Background::Terrain { seed: u64::from(i) };
        spec.noise_sigma = 2.0;
        spec.lens_blur_sigma_px = 0.6;
        spec.seed = u64::from(i);
        spec.jpeg_quality = Some(90);
        spec.clutter = Some(Clutter {
            count: 30,
            size_px: (0.7 * size, 1.4 * size),
            seed: 100 + u64::from(i),
            rgb: MARKER_RED,
            keep_out: Some((rcm, 4.0 * size + 2.0 * size)),
            large_objects: 3,
        });
        if i >= 6 {
            // 1.3 to 2.6 marker sides of blur, in any direction.
            spec.motion_blur = Some(MotionBlur {
                length_px: size * (1.3 + 0.1 * (f - 6.0)),
                angle_deg: 37.0 * f,
            });
        }
        let s = render(&spec).unwrap();
        let frame = Frame::from_rgb_image(&s.image).unwrap();
        let mut det = Detector::new(DetectorConfig::new(spec.intrinsics, pattern.clone())).unwrap();
        total += 1;
        if let Some(merged) =
            window_finds_what_detect_found(&mut det, &frame, &spec.pose, &format!("scene {i}"))
        {
            found += 1;
            blur_merged += usize::from(merged);
        }
    }
    // The check is only worth something if detect found most of the scenes,
    // the blurred ones included.
    assert!(
        found >= total - 2,
        "detect found only {found} of {total} scenes"
    );
    eprintln!("{found} of {total} found, {blur_merged} blur-merged");
}

#[test]
fn track_on_every_fixture_stays_in_its_window() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let mut found = 0;
    for name in [
        "blurred",
        "clutter",
        "flight_14px",
        "rolled_40deg",
        "small_10px",
        "tilted_30deg",
    ] {
        let cfg = colormark::FileConfig::load(&dir.join(format!("{name}.toml"))).unwrap();
        let img = colormark::image_io::open_rgb8(&dir.join(format!("{name}.png"))).unwrap();
        let frame = Frame::from_rgb_image(&img).unwrap();
        let mut det = Detector::new(cfg.detector.clone()).unwrap();
        if window_finds_what_detect_found(&mut det, &frame, &cfg.pose, name).is_some() {
            found += 1;
        }
    }
    assert_eq!(
        found, 6,
        "detect should find the pattern on every such fixture"
    );
}

/// Markers that motion blur mixed with blue ground are found only by the
/// local-contrast cut (`contrast_cut`); `track` on the same frame finds them in
/// its window too, by the same cut inside the window, without the full frame.
#[test]
fn track_finds_in_its_window_what_the_contrast_cut_found() {
    let spec = blurred::blurred_on([35, 55, 190], 90.0, 0.0, false);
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
    let mut det = Detector::new(cfg).unwrap();
    let d = det.detect(&frame, &spec.pose).unwrap().unwrap();
    let t = det.track(&frame, &spec.pose).unwrap().unwrap();
    assert!(det.window_hit(), "track fell back to the whole frame");
    let off_px = ((t.rcm_px[0] - d.rcm_px[0]).powi(2) + (t.rcm_px[1] - d.rcm_px[1]).powi(2)).sqrt();
    assert!(
        off_px <= WINDOW_CUT_TOLERANCE_PX,
        "window's RCM {off_px} px from the frame's"
    );
}

/// How far the RCM `track` finds by the contrast cut in its window may lie from
/// the one `detect` found by the cut over the pose error's reach: the cut's
/// blocks start at the window's corner, so a block's threshold, and with it a
/// marker blob's edge pixels, can differ (measured: 0.002 px); a tenth of a
/// pixel is far inside any pointing need.
const WINDOW_CUT_TOLERANCE_PX: f64 = 0.1;
