//! The ray, pan/tilt and range an antenna mount and a flight log use (see [`Pointing`]).

// Floating-point matrix and vector arithmetic (nalgebra): nothing here
// overflows or wraps, non-finite results are checked where they matter.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]
use nalgebra::Vector3;

use crate::camera::{Intrinsics, Pose};
use crate::detection::Detection;
use crate::detector::Detector;
use crate::error::{Error, Result};

/// Where the RCM is, as a mount and a log use it.
///
/// What an antenna mount and a flight log need beyond the paper's angles: the
/// ray to the RCM in camera and world frames, pan and tilt for an
/// azimuth-over-elevation mount, and the range.
///
/// The paper's Eq. 7-8 take the two image axes separately:
/// `azimuth = atan((x − cx)/fx)`, `elevation = atan((cy − y)/fy)`. A mount that
/// turns in azimuth and then tilts in elevation needs the angles of the ray
/// itself: `pan = atan2(x, z)`, `tilt = atan2(−y, hypot(x, z))` for the ray
/// (x, y, z) in camera coordinates. The pans agree; the tilts differ off-axis,
/// because after the pan the ray is nearer the axis than its image row says: at
/// 30° off-axis on both image axes Eq. 8 gives 30° and the mount's tilt is
/// 26.57° (3.4° apart). At the corner of the paper's 5° lens (2.5° on both
/// axes) they differ by 0.002°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pointing {
    /// Unit vector from the camera centre toward the RCM, camera frame
    /// (x right, y down, z forward).
    pub ray_camera: [f64; 3],
    /// The same ray in the world frame (station NED for poses from navigation).
    pub ray_world: [f64; 3],
    /// Pan and tilt of an azimuth-over-elevation mount aligned with the camera,
    /// degrees: pan positive right, tilt positive up.
    pub pan_tilt_deg: [f64; 2],
    /// The pose's distance from the camera centre to the RCM, metres.
    pub range_m: f64,
}

impl Pointing {
    /// The pointing of the RCM at frame `pixel` (a detection's `rcm_px`, where it
    /// appears in the image; undistorted here through the camera's lens model)
    /// seen from `pose`, whose RCM lies at `rcm_world` (the pattern's marker 0).
    ///
    /// Returns `None` when the numbers cannot give a direction (a non-finite
    /// pixel, or one where the lens model cannot be inverted); a detection's
    /// pixel always gives one.
    pub fn new(
        intrinsics: &Intrinsics,
        pose: &Pose,
        pixel: [f64; 2],
        rcm_world: &Vector3<f64>,
    ) -> Option<Self> {
        let ray = ray_camera(intrinsics, pixel)?;
        let world = pose.rotation().transpose() * ray;
        Some(Self {
            ray_camera: ray.into(),
            ray_world: world.into(),
            pan_tilt_deg: pan_tilt_deg(&ray),
            range_m: (rcm_world - pose.position()).norm(),
        })
    }
}

impl Detection {
    /// This detection's [`Pointing`] seen from `pose` by camera `intrinsics`,
    /// the RCM being at `rcm_world` (the pattern's marker 0); see also
    /// [`Detector::pointing`], which takes the camera and the pattern from the
    /// detector.
    pub fn pointing(
        &self,
        intrinsics: &Intrinsics,
        pose: &Pose,
        rcm_world: &Vector3<f64>,
    ) -> Option<Pointing> {
        Pointing::new(intrinsics, pose, self.rcm_px, rcm_world)
    }
}

impl Detector {
    /// Eq. (4)-(5) for the RCM alone: where `pose` puts the RCM in the image,
    /// the pixel the detector's prediction starts from. Its difference to a
    /// detection's `rcm_px` is the navigation's pointing error.
    ///
    /// # Errors
    /// A pose that puts the RCM behind the camera, as [`Detector::detect`].
    pub fn predicted_rcm_px(&self, pose: &Pose) -> Result<[f64; 2]> {
        let config = self.config();
        let rcm = rcm_world(self);
        let cam = pose.to_camera(&rcm);
        match config.intrinsics.project(&cam) {
            Some(p) => Ok([p.x, p.y]),
            None if !cam.z.is_finite() => Err(Error::NonFinite {
                field: "pose",
                value: cam.z,
            }),
            None => Err(Error::RcmBehindCamera { depth_m: cam.z }),
        }
    }

    /// The [`Pointing`] of `detection` seen from `pose`, with the detector's
    /// camera and pattern (the RCM is marker 0).
    pub fn pointing(&self, detection: &Detection, pose: &Pose) -> Option<Pointing> {
        detection.pointing(&self.config().intrinsics, pose, &rcm_world(self))
    }
}

/// The pattern's RCM (marker 0), world frame. A pattern has at least three
/// markers; the origin stands in should that ever not hold.
fn rcm_world(det: &Detector) -> Vector3<f64> {
    det.config()
        .pattern
        .markers()
        .first()
        .copied()
        .unwrap_or_else(Vector3::zeros)
}

/// The unit ray through frame `pixel` in camera coordinates: `K⁻¹·(u, v, 1)`
/// normalised, undistorted first through the camera's lens model when it has
/// one; `None` for a non-finite pixel or one the model cannot invert.
pub fn ray_camera(intrinsics: &Intrinsics, pixel: [f64; 2]) -> Option<Vector3<f64>> {
    if !intrinsics.distortion().is_none() {
        return intrinsics.undistorted_ray(pixel);
    }
    let v = Vector3::new(
        (pixel[0] - intrinsics.cx()) / intrinsics.fx(),
        (pixel[1] - intrinsics.cy()) / intrinsics.fy(),
        1.0,
    );
    let n = v.norm();
    (n.is_finite() && n > 0.0).then(|| v / n)
}

/// Pan and tilt in degrees of a camera-frame ray for an azimuth-over-elevation
/// mount aligned with the camera: `pan = atan2(x, z)` (positive right),
/// `tilt = atan2(−y, hypot(x, z))` (positive up).
pub fn pan_tilt_deg(ray: &Vector3<f64>) -> [f64; 2] {
    [
        ray.x.atan2(ray.z).to_degrees(),
        (-ray.y).atan2(ray.x.hypot(ray.z)).to_degrees(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::direction;

    /// Angles from a handful of trigonometric calls agree to rounding.
    const EXACT_DEG: f64 = 1e-9;

    fn camera() -> Intrinsics {
        // A 90°-wide 1000-px camera: fx = 500 px puts the edge at 45°.
        match Intrinsics::new(1001, 1001, 500.0, 500.0, 500.0, 500.0) {
            Ok(k) => k,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn on_axis_everything_is_zero() {
        let k = camera();
        let r = ray_camera(&k, [500.0, 500.0]).unwrap_or_else(|| panic!("ray"));
        assert_eq!(r, Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(pan_tilt_deg(&r), [0.0, 0.0]);
    }

    #[test]
    fn thirty_degrees_off_both_axes() {
        // x = z·tan 30°, y = −z·tan 30° (up): Eq. 7-8 give (30°, 30°); the
        // mount pans 30° and tilts atan(tan 30° · cos 30°) = atan(0.5) = 26.565°.
        let k = camera();
        let t = 30f64.to_radians().tan();
        let px = [500.0 + 500.0 * t, 500.0 - 500.0 * t];
        let (az, el) = direction::angles_deg(&k, px);
        assert!((az - 30.0).abs() < EXACT_DEG && (el - 30.0).abs() < EXACT_DEG);
        let r = ray_camera(&k, px).unwrap_or_else(|| panic!("ray"));
        let [pan, tilt] = pan_tilt_deg(&r);
        assert!((pan - 30.0).abs() < EXACT_DEG, "pan {pan}");
        assert!(
            (tilt - 0.5f64.atan().to_degrees()).abs() < EXACT_DEG,
            "tilt {tilt}"
        );
        assert!((r.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn pure_tilt_matches_elevation() {
        // On the vertical through the centre the two definitions coincide.
        let k = camera();
        let px = [500.0, 500.0 - 500.0 * 20f64.to_radians().tan()];
        let r = ray_camera(&k, px).unwrap_or_else(|| panic!("ray"));
        let [pan, tilt] = pan_tilt_deg(&r);
        let (_, el) = direction::angles_deg(&k, px);
        assert!(pan.abs() < EXACT_DEG && (tilt - el).abs() < EXACT_DEG);
    }

    #[test]
    fn world_ray_points_at_the_rcm() {
        // A camera 100 m south of the RCM looking north at it: the ray through
        // the RCM's projection is the world direction from camera to RCM.
        let k = camera();
        let rcm = Vector3::new(3.0, -4.0, 2.0);
        let pose = Pose::look_at([-100.0, 0.0, 0.0], [0.0; 3], [0.0, 0.0, -1.0], 0.0)
            .unwrap_or_else(|e| panic!("{e}"));
        let px = k
            .project(&pose.to_camera(&rcm))
            .unwrap_or_else(|| panic!("in view"));
        let p = Pointing::new(&k, &pose, [px.x, px.y], &rcm).unwrap_or_else(|| panic!("p"));
        let want = (rcm - pose.position()).normalize();
        assert!((Vector3::from(p.ray_world) - want).amax() < 1e-12);
        assert!((p.range_m - (rcm - pose.position()).norm()).abs() < 1e-12);
        assert!(ray_camera(&k, [f64::NAN, 0.0]).is_none());
    }

    #[test]
    fn detector_helpers_use_its_camera_and_pattern() {
        let k = camera();
        let pattern = crate::Pattern::grid3x3(2.0, 4.0).unwrap_or_else(|e| panic!("{e}"));
        let det = Detector::new(crate::DetectorConfig::new(k, pattern.clone()))
            .unwrap_or_else(|e| panic!("{e}"));
        let pose = Pose::look_at([-100.0, 30.0, -20.0], [0.0; 3], [0.0, 0.0, -1.0], 0.0)
            .unwrap_or_else(|e| panic!("{e}"));
        // Looking at the RCM: it is predicted at the principal point.
        let px = det
            .predicted_rcm_px(&pose)
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            (px[0] - 500.0).abs() < 1e-9 && (px[1] - 500.0).abs() < 1e-9,
            "{px:?}"
        );
        let d = Detection::new([520.0, 480.0], 0.0, 0.0, &[]).unwrap_or_else(|e| panic!("{e}"));
        let p = det
            .pointing(&d, &pose)
            .unwrap_or_else(|| panic!("pointing"));
        let rcm = pattern.markers()[0];
        assert_eq!(Some(p), Pointing::new(&k, &pose, d.rcm_px, &rcm));
        assert!(
            p.pan_tilt_deg[0] > 0.0 && p.pan_tilt_deg[1] > 0.0,
            "right and up"
        );
        // Behind the camera: an error, as `detect` gives.
        let away = Pose::look_at(
            [-100.0, 0.0, 0.0],
            [-200.0, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            0.0,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(
            det.predicted_rcm_px(&away),
            Err(Error::RcmBehindCamera { .. })
        ));
    }

    #[test]
    fn distorted_pixel_gives_the_undistorted_ray() {
        use crate::Distortion;
        let k = camera()
            .with_distortion(Distortion::radial_tangential(&[0.2, -0.5, 0.001, 0.0]).unwrap())
            .unwrap();
        let want = Vector3::new(0.4, -0.3, 1.0);
        let px = k.project(&want).unwrap_or_else(|| panic!("in view"));
        let r = ray_camera(&k, [px.x, px.y]).unwrap_or_else(|| panic!("ray"));
        assert!((r - want.normalize()).amax() < 1e-9, "{r}");
        // A fisheye ray past 90° off-axis still has a ray.
        let f = camera()
            .with_distortion(Distortion::fisheye(&[0.0; 4]).unwrap())
            .unwrap();
        let wide = ray_camera(&f, [500.0 + 500.0 * 1.7, 500.0]).unwrap_or_else(|| panic!("ray"));
        assert!(wide.z < 0.0 && (wide.x - 1.7f64.sin()).abs() < 1e-9);
    }
}
