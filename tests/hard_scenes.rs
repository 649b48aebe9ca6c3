//! Detection beyond the paper: hidden markers, a hidden RCM, mixed colours, clutter
//! without a pattern, pose error.

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Gamut, Pattern, Pose, Preset};
use nalgebra::{Rotation3, Unit, Vector3};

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
) -> (
    Option<colormark::Detection>,
    colormark::synth::Truth,
    Detector,
) {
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
        let (d, truth, det) = run(&spec, cfg, &spec.pose.clone());
        let d = d.unwrap_or_else(|| panic!("marker {hidden} hidden: {:?}", det.not_found_reason()));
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
    let (d, truth, det) = run(&spec, cfg.clone(), &spec.pose.clone());
    let d = d.unwrap_or_else(|| panic!("{:?}", det.not_found_reason()));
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
    let (d, _, det) = run(&spec, strict, &spec.pose.clone());
    assert!(d.is_none(), "{:?}", det.not_found_reason());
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
    let d = d.unwrap_or_else(|| panic!("{:?}", det.not_found_reason()));
    assert!(!d.rcm_inferred, "the green RCM is seen in its own gamut");
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
    assert!(
        det.blobs().iter().any(|b| b.gamut == 1),
        "green blobs are labelled as the second gamut"
    );
    // Read as all-red, the RCM is missing and must be inferred instead.
    cfg.marker_gamuts = None;
    let (d, _, _) = run(&spec, cfg, &spec.pose.clone());
    assert!(d.is_some_and(|d| d.rcm_inferred));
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
        let (d, _, det) = run(&spec, cfg, &spec.pose.clone());
        assert!(d.is_none(), "seed {seed}: found {d:?}");
        assert!(det.not_found_reason().is_some());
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
    let (d, truth, det) = run(&spec, cfg, &noisy);
    let d = d.unwrap_or_else(|| panic!("{:?}", det.not_found_reason()));
    assert!(err(d.rcm_px, truth.rcm_px) <= SEEN_TOLERANCE_PX);
}
