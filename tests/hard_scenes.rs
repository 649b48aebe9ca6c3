//! Detection beyond the paper: hidden markers, a hidden RCM, mixed colours, clutter
//! without a pattern, pose error.

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Gamut, Pattern, Pose, Preset};
use nalgebra::{Rotation3, Unit, Vector3};

#[path = "common/blurred.rs"]
mod blurred;

/// RCM accuracy required when the RCM's own blob is seen (the core tolerance).
const SEEN_TOLERANCE_PX: f64 = 0.5;
/// RCM accuracy required when it is inferred from the other eight markers: the fit
/// averages eight refined centres, so it is nearly as good; 1 px leaves room for
/// the perspective the similarity fit does not model.
const INFERRED_TOLERANCE_PX: f64 = 1.0;

fn grid() -> Pattern {
    Pattern::grid3x3(2.0, 4.0).unwrap()
}

fn scene(size: f64, rcm: [f64; 2], roll: f64, tilt: f64, seed: u64) -> SceneSpec {
    let mut spec = SceneSpec::flight(size, rcm, roll, tilt, 35.0).unwrap();
    spec.background = Background::Terrain { seed };
    spec.noise_sigma = 2.0;
    spec.lens_blur_sigma_px = 0.6;
    spec.seed = seed;
    spec
}

fn err(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn run(
    spec: &SceneSpec,
    cfg: DetectorConfig,
    pose: &Pose,
) -> (colormark::Outcome, colormark::synth::Truth, Detector) {
    let s = render(spec).unwrap();
    let mut det = Detector::new(cfg).unwrap();
    let d = det
        .detect(&Frame::from_rgb_image(&s.image).unwrap(), pose)
        .unwrap();
    (d, s.truth, det)
}

#[test]
fn any_one_hidden_non_rcm_marker_is_tolerated() {
    for hidden in 1..9 {
        let mut spec = scene(12.0, [600.0, 380.0], 25.0, 20.0, hidden as u64);
        spec.markers[hidden].visible = false;
        let cfg = DetectorConfig::new(spec.intrinsics, grid());
        let (d, truth, _) = run(&spec, cfg, &spec.pose.clone());
        let d = d.unwrap_or_else(|r| panic!("marker {hidden} hidden: {:?}", r));
        assert!(!d.rcm_inferred);
        assert_eq!(d.markers_matched, 8);
        assert!(d.markers_px()[hidden].is_none());
        assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
    }
}

#[test]
fn hidden_rcm_is_inferred_and_flagged() {
    let mut spec = scene(14.5, [500.0, 300.0], -30.0, 25.0, 4);
    spec.markers[0].visible = false;
    let cfg = DetectorConfig::new(spec.intrinsics, grid());
    let (d, truth, _) = run(&spec, cfg.clone(), &spec.pose.clone());
    let d = d.unwrap_or_else(|r| panic!("{:?}", r));
    assert!(d.rcm_inferred);
    assert!(d.markers_px()[0].is_none());
    assert!(
        err(d.rcm_px, truth.rcm_px) <= INFERRED_TOLERANCE_PX,
        "{:?} vs {:?}",
        d.rcm_px,
        truth.rcm_px
    );
    // Without inference the same frame is not found.
    let mut strict = cfg;
    strict.matching.infer_rcm = false;
    let (d, _, _) = run(&spec, strict, &spec.pose.clone());
    assert!(d.is_err(), "{d:?}");
}

#[test]
fn green_rcm_among_red_markers() {
    let mut spec = scene(14.5, [640.0, 360.0], 10.0, 10.0, 5);
    spec.markers[0].rgb = [40, 200, 60];
    // A red decoy exactly where the RCM is would be wrong colour for it; put red
    // clutter around to make a red-only reading of the pattern unreliable.
    let mut gamuts = vec![Gamut::preset(Preset::Red); 9];
    gamuts[0] = Gamut::preset(Preset::Green);
    let mut cfg = DetectorConfig::new(spec.intrinsics, grid());
    cfg.marker_gamuts = Some(gamuts);
    let (d, truth, det) = run(&spec, cfg.clone(), &spec.pose.clone());
    let d = d.unwrap_or_else(|r| panic!("{:?}", r));
    assert!(!d.rcm_inferred, "the green RCM is seen in its own gamut");
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
    assert!(
        det.blobs().iter().any(|b| b.gamut == 1),
        "green blobs are labelled as the second gamut"
    );
    // Read as all-red, the RCM is missing and must be inferred instead.
    cfg.marker_gamuts = None;
    let (d, _, _) = run(&spec, cfg, &spec.pose.clone());
    assert!(d.is_ok_and(|d| d.rcm_inferred));
}

#[test]
fn red_clutter_without_pattern_is_not_found() {
    for seed in 0..12u64 {
        let mut spec = scene(12.0, [640.0, 360.0], 0.0, 0.0, 100 + seed);
        spec.markers.iter_mut().for_each(|m| m.visible = false);
        spec.clutter = Some(Clutter {
            count: 300,
            size_px: (8.0, 16.0),
            seed,
            rgb: MARKER_RED,
            keep_out: None,
            large_objects: 3,
        });
        let cfg = DetectorConfig::new(spec.intrinsics, grid());
        let (d, _, _) = run(&spec, cfg, &spec.pose.clone());
        assert!(d.is_err(), "seed {seed}: found {d:?}");
    }
}

#[test]
fn pose_error_of_half_a_degree_and_three_metres_is_tolerated() {
    let spec = scene(10.0, [400.0, 250.0], 40.0, 30.0, 9);
    let truth_pose = spec.pose;
    let axis = Unit::new_normalize(Vector3::new(0.3, -0.8, 0.5));
    let dr = Rotation3::from_axis_angle(&axis, 0.5f64.to_radians());
    let t = truth_pose.position() + Vector3::new(2.0, -1.5, 1.9);
    let noisy = Pose::new(dr.matrix() * truth_pose.rotation(), t).unwrap();
    let cfg = DetectorConfig::new(spec.intrinsics, grid());
    let (d, truth, _) = run(&spec, cfg, &noisy);
    let d = d.unwrap_or_else(|r| panic!("{:?}", r));
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
}

/// A pose 5° off (several times the 0.75° the default reach allows for) puts
/// the pattern beyond the pose error's reach: by default it is not looked for
/// there, so not found (rather than found somewhere the pose rules out); the
/// first match over the whole frame (`whole_frame`, as the paper's method
/// searches) finds it, and so does a reach widened to the larger error.
#[test]
fn a_pattern_beyond_the_pose_errors_reach_is_looked_for_only_when_asked() {
    let spec = scene(10.0, [640.0, 360.0], 20.0, 20.0, 12);
    let truth_pose = spec.pose;
    let axis = Unit::new_normalize(Vector3::new(0.6, 0.8, 0.0));
    let dr = Rotation3::from_axis_angle(&axis, 5f64.to_radians());
    let off = Pose::new(dr.matrix() * truth_pose.rotation(), *truth_pose.position()).unwrap();
    let cfg = DetectorConfig::new(spec.intrinsics, grid());
    let (d, _, det) = run(&spec, cfg.clone(), &off);
    let predicted = det.predicted_rcm_px(&off).unwrap();
    assert!(d.is_err(), "found {d:?} beyond the reach");
    let mut whole = cfg.clone();
    whole.matching.whole_frame = true;
    let (d, truth, _) = run(&spec, whole, &off);
    let d = d.unwrap_or_else(|r| panic!("whole frame: {r:?}"));
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
    // The pose put the pattern far from where it is: more than the default
    // reach's margin (about 60 px here) away.
    assert!(
        err(predicted, truth.rcm_px) > 80.0,
        "predicted {predicted:?}"
    );
    let mut wide = cfg;
    wide.matching.pose_error_deg = 6.0;
    let (d, truth, _) = run(&spec, wide, &off);
    let d = d.unwrap_or_else(|r| panic!("reach of 6 deg: {r:?}"));
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
}

/// Accuracy required of a blur-merged detection: the centre of mass of thresholded
/// streaks shifts with the terrain and noise under their faint ends (1.2 to 1.6 px
/// on the four scenes below; p95 2.6 px over the full evaluation's blur-merged
/// detections); the evaluation's "correct" is 3 px, and 2 px keeps a margin inside it.
const MERGED_TOLERANCE_PX: f64 = 2.0;

/// Motion blur of R = 0.025 (32 px, longer than the 30 px marker pitch) merges the
/// markers into streaks; the pattern is still found, from its centre of mass, and
/// flagged, and at least one such frame is found only by that path (not at all
/// with `blur_merged` off). A 384×288 window of the flight camera keeps the
/// rendering fast.
#[test]
fn markers_merged_by_motion_blur_are_found_and_flagged() {
    let mut found = 0;
    let mut merged = 0;
    let angles = [0.0, 30.0, 90.0, 135.0];
    for (k, &angle) in angles.iter().enumerate() {
        let mut spec = SceneSpec::flight(15.0, [640.0, 360.0], 10.0 * k as f64, 10.0, 0.0).unwrap();
        spec.intrinsics = blurred::window_384(&spec);
        spec.background = Background::Terrain {
            seed: 40 + k as u64,
        };
        spec.noise_sigma = 2.0;
        spec.lens_blur_sigma_px = 0.6;
        spec.seed = 40 + k as u64;
        spec.motion_blur = Some(colormark::synth::MotionBlur {
            length_px: 0.025 * 1280.0,
            angle_deg: angle,
        });
        let cfg = DetectorConfig::new(spec.intrinsics, grid());
        let (d, truth, _) = run(&spec, cfg.clone(), &spec.pose.clone());
        let d = match d {
            Ok(d) => d,
            Err(r) => {
                eprintln!("blur at {angle}°: not found ({r:?})");
                continue;
            }
        };
        let e = err(d.rcm_px, truth.rcm_px);
        assert!(
            e <= MERGED_TOLERANCE_PX,
            "blur at {angle}°: {e} px off ({d:?})"
        );
        if d.blur_merged {
            assert!(d.rcm_inferred && d.markers_matched == 0);
            let mut off = cfg.clone();
            off.matching.blur_merged = false;
            let (without, _, _) = run(&spec, off, &spec.pose.clone());
            assert!(without.is_err(), "blur at {angle}°: found without the path");
            merged += 1;
        }
        found += 1;
    }
    // The evaluation measures the rate over many scenes; here most must succeed,
    // and the blur-merged path must be what finds some.
    assert!(found >= 3, "found {found} of {}", angles.len());
    assert!(merged >= 1, "none of {found} found as blur-merged");
}

/// RCM accuracy required of a pattern found by the local-contrast cut: each
/// marker comes back as the plateau of its blur, which a symmetric blur keeps
/// centred on the marker; noise and the cut's block thresholds move it by a few
/// tenths of a pixel. 1 px keeps a margin.
const CONTRAST_TOLERANCE_PX: f64 = 1.0;

/// Motion blur of R = 0.0175 (22 px, longer than the 15 px gap between markers)
/// over plain coloured ground: the blur mixes each marker with the ground, so
/// over yellow only a core of the marker stays in the red gamut, over blue it
/// turns magenta, over pale pink it pales, and along the blur neighbouring
/// markers are bridged. The local-contrast cut finds these; with it off, the
/// gamut's own re-cuts find fewer.
#[test]
fn blurred_markers_on_coloured_ground_are_found_by_local_contrast() {
    let grounds: [[u8; 3]; 3] = [[175, 195, 25], [35, 55, 190], [215, 175, 225]];
    let angles = [0.0, 90.0];
    let (mut found, mut found_without, mut n) = (0, 0, 0);
    for (i, &ground) in grounds.iter().enumerate() {
        for (j, &angle) in angles.iter().enumerate() {
            let seed = 60 + (2 * i + j) as u64;
            let mut spec = blurred::blurred_on(ground, angle, 12.0 * j as f64, true);
            spec.seed = seed;
            n += 1;
            let cfg = DetectorConfig::new(spec.intrinsics, grid());
            let (d, truth, _) = run(&spec, cfg.clone(), &spec.pose.clone());
            let mut off = cfg;
            off.matching.contrast_cut = false;
            let (without, _, _) = run(&spec, off, &spec.pose.clone());
            if without.is_ok() {
                found_without += 1;
            }
            let Ok(d) = d else { continue };
            let e = err(d.rcm_px, truth.rcm_px);
            assert!(
                e <= CONTRAST_TOLERANCE_PX,
                "ground {ground:?}, blur at {angle}°: {e} px off ({d:?})"
            );
            found += 1;
        }
    }
    assert!(found == n, "found {found} of {n}");
    assert!(
        found_without < found,
        "found {found_without} of {n} without the cut as well"
    );
}

/// RCM accuracy required of markers cut out of ground of their own hue: the
/// ceiling keeps each marker's core and a little of its edge, which refinement
/// then reads from the frame (0.02-0.12 px on the real-photograph scenes).
const CEILING_TOLERANCE_PX: f64 = 0.5;

#[test]
fn markers_on_more_saturated_ground_of_their_hue_are_cut_out_below_it() {
    // Crimson markers (hue 358°, saturation 0.85) on a red of the same hue but
    // saturation 0.99, as paint on a red flower's petals: every marker merges
    // with the ground, and no hue window or saturation floor parts them.
    for (i, roll) in [0.0, 30.0].into_iter().enumerate() {
        let mut spec = SceneSpec::flight(15.0, [640.0, 360.0], roll, 10.0, 0.0).unwrap();
        spec.intrinsics = blurred::window_384(&spec);
        spec.background = Background::Flat([175, 2, 8]);
        for m in &mut spec.markers {
            m.rgb = [226, 35, 40];
        }
        spec.noise_sigma = 2.0;
        spec.lens_blur_sigma_px = 0.6;
        spec.seed = 90 + i as u64;
        let cfg = DetectorConfig::new(spec.intrinsics, grid());
        let (d, truth, _) = run(&spec, cfg, &spec.pose.clone());
        let d = d.unwrap_or_else(|r| panic!("roll {roll}: {r:?}"));
        let e = err(d.rcm_px, truth.rcm_px);
        assert!(e <= CEILING_TOLERANCE_PX, "roll {roll}: {e} px off");
        assert!(!d.rcm_inferred);
    }
}
