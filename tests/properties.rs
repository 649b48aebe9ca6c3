//! Property tests on synthetic scenes rendered by the crate's own renderer.

mod common;

use colormark::project;
use colormark::synth::{render, Background, SceneSpec};
use colormark::{angles_deg, angles_from_sensor_deg, pixels_to_deg};
use colormark::{Detector, DetectorConfig, Frame, Intrinsics, Pattern, Pose};
use proptest::prelude::*;

/// Acceptance tolerance for the RCM position on clean synthetic scenes.
const RCM_TOLERANCE_PX: f64 = 0.5;
/// Pattern extent from the RCM in marker widths: the grid reaches ±2 widths
/// (pitch = 2 × marker size) on both axes, so √8 ≈ 2.83 to a corner marker's
/// centre plus √2/2 for its corner; 3.6 leaves a margin for perspective.
const EXTENT_IN_MARKERS: f64 = 3.6;
/// Round trips through project/unproject lose only double-precision round-off on
/// points a few kilometres away.
const ROUND_TRIP_M: f64 = 1e-6;
/// The two angle forms are the same formula in a different operation order.
const ANGLE_FORMS_DEG: f64 = 1e-12;

fn grid() -> Pattern {
    Pattern::grid3x3(2.0, 4.0).unwrap()
}

/// A random flight scene: roll, tilt up to 45°, 8-40 px markers, anywhere the
/// whole pattern fits, noisy terrain.
fn scene_strategy() -> impl Strategy<Value = (f64, f64, f64, f64, f64, f64, u64)> {
    (
        8.0f64..40.0,
        0.0f64..1.0,
        0.0f64..1.0,
        -180.0f64..180.0,
        -45.0f64..45.0,
        0.0f64..180.0,
        any::<u64>(),
    )
}

fn make_scene(
    size: f64,
    fx: f64,
    fy: f64,
    roll: f64,
    tilt: f64,
    axis: f64,
    seed: u64,
) -> (SceneSpec, colormark::synth::Scene) {
    let margin = EXTENT_IN_MARKERS * size;
    let x = margin + fx * (1280.0 - 1.0 - 2.0 * margin);
    let y = margin + fy * (720.0 - 1.0 - 2.0 * margin);
    let mut spec = SceneSpec::flight(size, [x, y], roll, tilt, axis).unwrap();
    spec.background = Background::Terrain { seed };
    spec.noise_sigma = 2.0;
    spec.seed = seed ^ 0x5EED;
    let scene = render(&spec).unwrap();
    (spec, scene)
}

proptest! {
    #![proptest_config(common::proptest_config(40))]

    #[test]
    fn finds_the_rcm_within_half_a_pixel((size, fx, fy, roll, tilt, axis, seed) in scene_strategy()) {
        let (spec, scene) = make_scene(size, fx, fy, roll, tilt, axis, seed);
        let mut det = Detector::new(DetectorConfig::new(spec.intrinsics, grid())).unwrap();
        let frame = Frame::from_rgb_image(&scene.image).unwrap();
        let d = det.detect(&frame, &spec.pose).unwrap();
        let d = d.map_err(|r| TestCaseError::fail(format!("not found: {r:?}")))?;
        let t = &scene.truth;
        let err = ((d.rcm_px[0] - t.rcm_px[0]).powi(2) + (d.rcm_px[1] - t.rcm_px[1]).powi(2)).sqrt();
        prop_assert!(err <= RCM_TOLERANCE_PX, "RCM {err} px from truth");
        let tol_deg = pixels_to_deg(&spec.intrinsics, RCM_TOLERANCE_PX);
        prop_assert!((d.azimuth_deg - t.azimuth_deg).abs() <= tol_deg);
        prop_assert!((d.elevation_deg - t.elevation_deg).abs() <= tol_deg);
        prop_assert_eq!(d.markers_matched, 9);
    }
}

proptest! {
    #![proptest_config(common::proptest_config(12))]

    #[test]
    fn shuffling_non_rcm_markers_changes_nothing(
        (size, fx, fy, roll, tilt, axis, seed) in scene_strategy(),
        perm in Just((1usize..9).collect::<Vec<_>>()).prop_shuffle(),
    ) {
        let (spec, scene) = make_scene(size, fx, fy, roll, tilt, axis, seed);
        let base = grid();
        let mut shuffled = vec![[0.0; 3]];
        for &i in &perm {
            let m = base.markers()[i];
            shuffled.push([m.x, m.y, m.z]);
        }
        let frame = Frame::from_rgb_image(&scene.image).unwrap();
        let mut a = Detector::new(DetectorConfig::new(spec.intrinsics, base.clone())).unwrap();
        let mut b = Detector::new(DetectorConfig::new(spec.intrinsics, Pattern::new(&shuffled, 2.0).unwrap())).unwrap();
        let da = a.detect(&frame, &spec.pose).unwrap().unwrap();
        let db = b.detect(&frame, &spec.pose).unwrap().unwrap();
        // Bit-for-bit the same answer; markers reported in each pattern's own order.
        prop_assert_eq!(da.rcm_px, db.rcm_px);
        prop_assert_eq!(da.azimuth_deg, db.azimuth_deg);
        prop_assert_eq!(da.elevation_deg, db.elevation_deg);
        prop_assert_eq!(da.match_error_px, db.match_error_px);
        prop_assert_eq!(da.markers_matched, db.markers_matched);
        for (k, &i) in perm.iter().enumerate() {
            prop_assert_eq!(da.markers_px()[i], db.markers_px()[k + 1]);
        }
    }
}

proptest! {
    #![proptest_config(common::proptest_config(256))]

    #[test]
    fn projection_round_trips(
        psi in -180.0f64..180.0, theta in -89.0f64..89.0, phi in -180.0f64..180.0,
        px in -50.0f64..50.0, py in -50.0f64..50.0, depth in 10.0f64..5000.0,
        u in 0.0f64..1279.0, v in 0.0f64..719.0,
    ) {
        let k = Intrinsics::from_sensor(1280, 720, 50.0, 0.00345).unwrap();
        let pose = Pose::from_euler_deg(psi, theta, phi, [px, py, -2000.0]).unwrap();
        let (a, b, c) = pose.euler_deg();
        let back = Pose::from_euler_deg(a, b, c, [px, py, -2000.0]).unwrap();
        prop_assert!((back.rotation() - pose.rotation()).amax() < 1e-12);
        // Pixel -> ray at a depth -> world -> pixel.
        let cam = k.unproject(&nalgebra::Point2::new(u, v)).unwrap() * depth;
        let m = pose.to_world(&cam);
        let p = project(&k, &pose, &m).unwrap();
        prop_assert!((p.x - u).abs() < 1e-6 && (p.y - v).abs() < 1e-6, "pixel {p} vs ({u}, {v})");
        let cam_again = pose.to_camera(&m);
        prop_assert!((cam_again - cam).norm() < ROUND_TRIP_M);
    }

    #[test]
    fn angle_forms_agree(u in -100.0f64..1380.0, v in -100.0f64..820.0, f_mm in 2.0f64..100.0, pix_um in 1.0f64..10.0) {
        let p_mm = pix_um / 1000.0;
        let k = Intrinsics::from_sensor(1280, 720, f_mm, p_mm).unwrap();
        let (az, el) = angles_deg(&k, [u, v]);
        let (az2, el2) = angles_from_sensor_deg([u, v], (1280, 720), p_mm, f_mm);
        prop_assert!((az - az2).abs() < ANGLE_FORMS_DEG && (el - el2).abs() < ANGLE_FORMS_DEG);
    }
}
