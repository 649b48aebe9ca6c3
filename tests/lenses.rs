//! Detection through a distorting lens: frames rendered through the model,
//! detected with it (exact angles) and with it ignored (angles off by far more).

use colormark::synth::{render, SceneSpec};
use colormark::{Detector, DetectorConfig, Distortion, Frame, Intrinsics, Pattern, Pose};

/// The lens targets' p95 (wide-angle 0.01°, fisheye 0.02°): the angles
/// through the model are this close to the truth on a noiseless frame, near
/// the corners (a fisheye halves a corner marker's radial size there).
const WIDE_DEG: f64 = 0.01;
const FISHEYE_DEG: f64 = 0.02;
/// Ignoring a wide-angle lens's distortion near the corner costs more than
/// this (about 0.6° for the camera below).
const IGNORED_DEG: f64 = 0.1;

/// A camera 300 m above the pattern looking straight down, off to one side, so
/// the RCM appears near the frame's corner `(sign_u, sign_v)`.
fn scene(k: Intrinsics, sign: (f64, f64)) -> SceneSpec {
    let (du, dv) = (520.0 * sign.0, 290.0 * sign.1);
    let h = 300.0;
    let (x, y) = (-du / k.fx() * h, dv / k.fy() * h);
    let pose = Pose::look_at([x, y, -h], [x, y, 0.0], [0.0, 1.0, 0.0], 0.0).unwrap();
    let mut s = SceneSpec::flight(7.0, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
    s.intrinsics = k;
    s.pose = pose;
    s
}

fn angles(k: Intrinsics, spec: &SceneSpec) -> (f64, f64, [f64; 2]) {
    let scene = render(spec).unwrap();
    let frame = Frame::from_rgb_image(&scene.image).unwrap();
    let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
    let mut d = Detector::new(DetectorConfig::new(k, pattern)).unwrap();
    let det = d.detect(&frame, &spec.pose).unwrap().unwrap();
    let px = (det.rcm_px[0] - scene.truth.rcm_px[0]).hypot(det.rcm_px[1] - scene.truth.rcm_px[1]);
    let err = (det.azimuth_deg - scene.truth.azimuth_deg)
        .hypot(det.elevation_deg - scene.truth.elevation_deg);
    (err, px, det.rcm_px)
}

#[test]
fn wide_angle_and_fisheye_corners() {
    let wide = Intrinsics::new(1280, 720, 1066.0, 1066.0, 639.5, 359.5).unwrap();
    let fish = Intrinsics::new(1280, 720, 611.0, 611.0, 639.5, 359.5).unwrap();
    for (plain, d, tolerance) in [
        (
            wide,
            Distortion::radial_tangential(&[0.2, -0.5, 0.0012, -0.0009, 0.25]).unwrap(),
            WIDE_DEG,
        ),
        (
            fish,
            Distortion::fisheye(&[-0.013, 0.021, -0.012, 0.0021]).unwrap(),
            FISHEYE_DEG,
        ),
    ] {
        let k = plain.with_distortion(d).unwrap();
        for sign in [(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
            let spec = scene(k, sign);
            let (err, px, at) = angles(k, &spec);
            assert!(
                err < tolerance,
                "{d:?} {sign:?}: {err}° ({px} px) at {at:?}"
            );
            // The same frame with the distortion ignored: the pixel is the same
            // blob, the angle is the pinhole's and wrong. A fisheye frame may
            // not match at all without its model.
            if let Ok(Ok(det)) = {
                let scene = render(&spec).unwrap();
                let frame = Frame::from_rgb_image(&scene.image).unwrap();
                let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
                let mut dp = Detector::new(DetectorConfig::new(plain, pattern)).unwrap();
                dp.detect(&frame, &spec.pose)
                    .map(|o| o.map(|x| (x, scene.truth.azimuth_deg, scene.truth.elevation_deg)))
            } {
                let (x, az, el) = det;
                let e = (x.azimuth_deg - az).hypot(x.elevation_deg - el);
                assert!(e > IGNORED_DEG, "{d:?} {sign:?}: ignored only {e}°");
            }
        }
    }
}
