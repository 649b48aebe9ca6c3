//! Ground-station direction from the RCM pixel (Section 3.2, Eq. 7-8), in the
//! paper's sensor form and in pixel-intrinsics form.

use crate::camera::Intrinsics;

/// Azimuth and elevation of an undistorted pixel, degrees.
///
/// For a camera with lens distortion, pass the pixel through
/// [`Intrinsics::undistort_pixel`] first (the detector does): Eq. (7)-(8) hold on
/// pinhole coordinates. Without distortion the frame pixel is the undistorted one.
///
/// `azimuth = atan((x − cx)/fx)`, positive right of the optical axis;
/// `elevation = atan((cy − y)/fy)`, positive above it.
///
/// Both are finite and strictly inside ±90° for any finite pixel less than about
/// 10¹⁵ focal lengths from the principal point: the atan of a finite ratio
/// rounds to exactly ±90° only beyond that. [`Intrinsics`] holds focal lengths to
/// at least [`crate::camera::MIN_FOCAL_PX`] and the principal point within a frame
/// of the image, so every pixel of the frame, and far beyond, is well inside.
pub fn angles_deg(k: &Intrinsics, pixel: [f64; 2]) -> (f64, f64) {
    let az = ((pixel[0] - k.cx()) / k.fx()).atan().to_degrees();
    let el = ((k.cy() - pixel[1]) / k.fy()).atan().to_degrees();
    (az, el)
}

/// The paper's form of Eq. (7)-(8): one angle from the RCM's offset `d_px` from the
/// image centre in pixels, the sensor size `sensor_mm` and pixel count `image_px`
/// along that direction, and the focal length `focal_mm`:
/// `atan(d · (S / I) / L)`, in degrees.
pub fn angle_from_sensor_deg(d_px: f64, sensor_mm: f64, image_px: f64, focal_mm: f64) -> f64 {
    (d_px * (sensor_mm / image_px) / focal_mm)
        .atan()
        .to_degrees()
}

/// Eq. (7)-(8) in sensor form for a pixel: (azimuth, elevation) in degrees, given
/// the pixel pitch and focal length in millimetres and the image size in pixels,
/// with the centre at `((w − 1)/2, (h − 1)/2)`.
pub fn angles_from_sensor_deg(
    pixel: [f64; 2],
    image_px: (u32, u32),
    pixel_size_mm: f64,
    focal_mm: f64,
) -> (f64, f64) {
    let (w, h) = (f64::from(image_px.0), f64::from(image_px.1));
    let dx = pixel[0] - (w - 1.0) / 2.0;
    let dy = (h - 1.0) / 2.0 - pixel[1];
    (
        angle_from_sensor_deg(dx, w * pixel_size_mm, w, focal_mm),
        angle_from_sensor_deg(dy, h * pixel_size_mm, h, focal_mm),
    )
}

/// Degrees subtended by `px` pixels at the image centre, for turning a pixel
/// tolerance into an angular one.
pub fn pixels_to_deg(k: &Intrinsics, px: f64) -> f64 {
    (px / k.fx().min(k.fy())).atan().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both forms evaluate the same atan of algebraically equal arguments; only the
    /// order of floating-point operations differs.
    const FORMS_AGREE_DEG: f64 = 1e-12;

    #[test]
    fn signs() {
        let k = Intrinsics::new(1280, 720, 1000.0, 1000.0, 639.5, 359.5).unwrap();
        let (az, el) = angles_deg(&k, [739.5, 259.5]);
        assert!(az > 0.0 && el > 0.0);
        assert!((az - 0.1f64.atan().to_degrees()).abs() < 1e-12);
    }

    #[test]
    fn extreme_intrinsics_keep_angles_inside_90() {
        use crate::camera::{MAX_SIDE, MIN_FOCAL_PX, PRINCIPAL_POINT_MARGIN};
        let n = f64::from(MAX_SIDE);
        let m = PRINCIPAL_POINT_MARGIN * n;
        // The farthest a pixel of the frame (one pixel of slack either side, as
        // the detection property allows) can be from an accepted principal point.
        for (c, px) in [(-m, n), (n + m, -1.0)] {
            let k = Intrinsics::new(MAX_SIDE, MAX_SIDE, MIN_FOCAL_PX, MIN_FOCAL_PX, c, c).unwrap();
            let (az, el) = angles_deg(&k, [px, px]);
            assert!(az.is_finite() && az.abs() < 90.0, "azimuth {az}");
            assert!(el.is_finite() && el.abs() < 90.0, "elevation {el}");
        }
        // Far outside the frame still: a billion pixels off.
        let k = Intrinsics::new(16, 16, MIN_FOCAL_PX, MIN_FOCAL_PX, 7.5, 7.5).unwrap();
        let (az, el) = angles_deg(&k, [1e9, -1e9]);
        assert!(az < 90.0 && el < 90.0, "{az} {el}");
    }

    #[test]
    fn two_forms_agree() {
        let (f_mm, p_mm) = (50.0, 0.00345);
        let k = Intrinsics::from_sensor(1280, 720, f_mm, p_mm).unwrap();
        for &px in &[
            [0.0, 0.0],
            [1279.0, 719.0],
            [639.5, 359.5],
            [100.25, 600.75],
        ] {
            let a = angles_deg(&k, px);
            let b = angles_from_sensor_deg(px, (1280, 720), p_mm, f_mm);
            assert!((a.0 - b.0).abs() < FORMS_AGREE_DEG && (a.1 - b.1).abs() < FORMS_AGREE_DEG);
        }
    }
}
