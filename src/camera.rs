//! Pinhole camera: intrinsics `K`, pose `R`, `T`, and the projection of Eq. (4)-(5).
//!
//! Conventions (also in the README):
//! - pixel (u, v) is centred on integer coordinates, u right, v down;
//! - camera frame: x right, y down, z forward along the optical axis;
//! - `R` rotates world coordinates into camera coordinates and `T` is the camera
//!   centre in world coordinates, so `M_c = R·(M_s − T)` (Eq. 4) and
//!   `s·m = K·M_c` (Eq. 5).

// Bounds: Only f64 arithmetic and image sides of at most 2^14: nothing here can
// overflow.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::{Matrix3, Point2, Vector3};

use crate::distortion::Distortion;
use crate::error::{Error, Result};

/// Points nearer than this along the optical axis are treated as behind the camera:
/// projecting them would divide by (almost) zero.
pub const MIN_DEPTH_M: f64 = 1e-6;

/// Largest accepted image side, so that every buffer the detector sizes from the
/// camera stays bounded (16384² RGB is 805 MB, beyond any flight camera).
pub const MAX_SIDE: u32 = 16384;

/// Focal lengths in pixels are accepted in [`MIN_FOCAL_PX`, `MAX_FOCAL_PX`].
///
/// 1 px is below any real lens (it would see almost a hemisphere across a
/// 16384-px frame, where the pinhole model has long stopped holding) and keeps
/// every angle of Eq. (7)-(8) strictly inside ±90°: a pixel in the frame is at
/// most about 2 × [`MAX_SIDE`] px from a principal point in its range, and that
/// over 1 px is an atan of about 89.998°, whereas a subnormal focal length (which
/// a bare "positive" check lets through) rounds the angle to exactly 90°.
pub const MIN_FOCAL_PX: f64 = 1.0;
/// Largest focal length in pixels: a 1 m lens on a 1 µm pixel, beyond any camera a
/// flight carries (the paper's is 50 mm / 3.45 µm ≈ 14 500 px).
pub const MAX_FOCAL_PX: f64 = 1e6;

/// Lens focal lengths are accepted in [`MIN_FOCAL_LENGTH_MM`, `MAX_FOCAL_LENGTH_MM`]:
/// from a 0.1 mm micro-camera lens to a 10 m telescope.
pub const MIN_FOCAL_LENGTH_MM: f64 = 0.1;
/// See [`MIN_FOCAL_LENGTH_MM`].
pub const MAX_FOCAL_LENGTH_MM: f64 = 1e4;
/// Pixel pitches are accepted in [`MIN_PIXEL_SIZE_MM`, `MAX_PIXEL_SIZE_MM`]: from
/// 0.1 µm (below the smallest sensor pixels made, about 0.5 µm) to 1 mm.
pub const MIN_PIXEL_SIZE_MM: f64 = 1e-4;
/// See [`MIN_PIXEL_SIZE_MM`].
pub const MAX_PIXEL_SIZE_MM: f64 = 1.0;

/// The principal point may lie up to this many image sides outside the image on
/// either side: `cx` in `[−w, 2w]`, `cy` in `[−h, 2h]`. It is normally near the
/// centre; a crop of a larger sensor can move it off the frame, but a point more
/// than a frame away is a unit or sign error.
pub const PRINCIPAL_POINT_MARGIN: f64 = 1.0;

/// Largest accepted |coordinate| of a world position (camera centre, look-at target,
/// marker), metres: 10 000 km holds any local frame on Earth, UTM northings (below
/// 10 000 km) included, and keeps `R·(M − T)` (Eq. 4) far from overflow.
pub const MAX_POSITION_M: f64 = 1e7;

/// Largest accepted |attitude angle| (ψ, θ, φ, roll), degrees. One turn either way
/// covers every attitude; larger values are unit errors (radians × 1000, say) and
/// lose precision in the sine and cosine.
pub const MAX_ANGLE_DEG: f64 = 360.0;

/// Largest accepted |RᵀR − I| entry. Navigation attitudes come as f32 or f64 matrices;
/// 1e-6 admits f32 round-off and rejects anything that is not a rotation.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Camera intrinsics in pixels: `K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, and
/// the lens's [`Distortion`] (none unless [`Intrinsics::with_distortion`] sets one).
///
/// With a distortion, [`Intrinsics::project`] gives the pixel where a point appears
/// in the raw frame, and [`Intrinsics::undistort_pixel`], [`Intrinsics::unproject`]
/// and [`crate::ray_camera`] invert it; without one every path is the plain
/// pinhole, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: Distortion,
}

/// A camera or frame side must be non-zero and at most [`MAX_SIDE`].
pub(crate) fn check_side(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::ZeroSize { width, height });
    }
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(Error::FrameTooLarge {
            width,
            height,
            max: MAX_SIDE,
        });
    }
    Ok(())
}

/// A camera parameter that must be positive and within `[min, max]`: not finite or
/// not positive is [`Error::InvalidIntrinsics`], finite but outside the range
/// [`Error::OutOfRange`]; both name the parameter.
fn positive_in(field: &'static str, value: f64, min: f64, max: f64) -> Result<f64> {
    if !(value.is_finite() && value > 0.0) {
        return Err(Error::InvalidIntrinsics { field, value });
    }
    in_range(field, value, min, max)
}

/// A finite value within `[min, max]`, else [`Error::NonFinite`] or
/// [`Error::OutOfRange`] naming `field`.
pub(crate) fn in_range(field: &'static str, value: f64, min: f64, max: f64) -> Result<f64> {
    let value = finite(field, value)?;
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(Error::OutOfRange {
            field,
            value,
            min,
            max,
        })
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::NonFinite { field, value })
    }
}

/// A world position: every coordinate finite and within ±[`MAX_POSITION_M`].
pub(crate) fn check_position(field: &'static str, p: &[f64; 3]) -> Result<()> {
    for &c in p {
        in_range(field, c, -MAX_POSITION_M, MAX_POSITION_M)?;
    }
    Ok(())
}

fn angle(field: &'static str, deg: f64) -> Result<f64> {
    in_range(field, deg, -MAX_ANGLE_DEG, MAX_ANGLE_DEG)
}

impl Intrinsics {
    /// Intrinsics from pixel focal lengths and principal point.
    ///
    /// Accepted ranges: sides 1..=[`MAX_SIDE`] px; `fx`, `fy` in
    /// [[`MIN_FOCAL_PX`], [`MAX_FOCAL_PX`]]; `cx` in `[−w, 2w]`, `cy` in `[−h, 2h]`
    /// ([`PRINCIPAL_POINT_MARGIN`]).
    ///
    /// # Errors
    /// A zero or oversized image side; a focal length that is not finite and
    /// positive ([`Error::InvalidIntrinsics`]) or outside its range
    /// ([`Error::OutOfRange`]); a principal point that is not finite
    /// ([`Error::NonFinite`]) or outside its range. Each names the parameter.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self> {
        check_side(width, height)?;
        let margin = |n: u32| PRINCIPAL_POINT_MARGIN * f64::from(n);
        Ok(Self {
            width,
            height,
            fx: positive_in("fx", fx, MIN_FOCAL_PX, MAX_FOCAL_PX)?,
            fy: positive_in("fy", fy, MIN_FOCAL_PX, MAX_FOCAL_PX)?,
            cx: in_range("cx", cx, -margin(width), f64::from(width) + margin(width))?,
            cy: in_range(
                "cy",
                cy,
                -margin(height),
                f64::from(height) + margin(height),
            )?,
            distortion: Distortion::None,
        })
    }

    /// The same camera with the lens distortion `distortion` (OpenCV's models, see
    /// [`Distortion`]).
    ///
    /// # Errors
    /// A coefficient that is not finite or beyond ±[`crate::MAX_COEFFICIENT`]
    /// ([`Error::InvalidDistortion`]): the variants' fields are public, so a
    /// model built by hand is checked here as [`Distortion::radial_tangential`]
    /// and [`Distortion::fisheye`] check theirs.
    pub fn with_distortion(self, distortion: Distortion) -> Result<Self> {
        let distortion = match distortion {
            Distortion::RadialTangential(c) => Distortion::radial_tangential(&c)?,
            Distortion::Fisheye(c) => Distortion::fisheye(&c)?,
            d => d,
        };
        Ok(Self { distortion, ..self })
    }

    /// The lens distortion ([`Distortion::None`] unless set).
    pub fn distortion(&self) -> &Distortion {
        &self.distortion
    }

    /// The same camera in a sensor mode of `width` × `height` pixels that bins or
    /// scales the full frame (a Pi camera's 2×2-binned mode, say): focal lengths
    /// scale with the side, the principal point as a pixel position whose centres
    /// are on integers, `(c + 0.5)·s − 0.5`, and the distortion, which acts on
    /// normalised coordinates, is unchanged.
    ///
    /// # Errors
    /// A zero or oversized side, or scaled values outside the ranges of
    /// [`Intrinsics::new`].
    pub fn scaled(&self, width: u32, height: u32) -> Result<Self> {
        check_side(width, height)?;
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        let k = Self::new(
            width,
            height,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
        )?;
        Ok(Self {
            distortion: self.distortion,
            ..k
        })
    }

    /// Intrinsics as the paper states them (Table 1): focal length and pixel size in
    /// millimetres, square pixels, principal point at the image centre
    /// (`cx = (width − 1)/2`, `cy = (height − 1)/2`).
    ///
    /// Accepted ranges: `focal_length_mm` in
    /// [[`MIN_FOCAL_LENGTH_MM`], [`MAX_FOCAL_LENGTH_MM`]], `pixel_size_mm` in
    /// [[`MIN_PIXEL_SIZE_MM`], [`MAX_PIXEL_SIZE_MM`]], and their ratio, the focal
    /// length in pixels, as for [`Intrinsics::new`].
    ///
    /// # Errors
    /// As [`Intrinsics::new`], and a focal length or pixel size that is not finite
    /// and positive or outside its range.
    pub fn from_sensor(
        width: u32,
        height: u32,
        focal_length_mm: f64,
        pixel_size_mm: f64,
    ) -> Result<Self> {
        let f = positive_in(
            "focal_length_mm",
            focal_length_mm,
            MIN_FOCAL_LENGTH_MM,
            MAX_FOCAL_LENGTH_MM,
        )?;
        let p = positive_in(
            "pixel_size_mm",
            pixel_size_mm,
            MIN_PIXEL_SIZE_MM,
            MAX_PIXEL_SIZE_MM,
        )?;
        let focal_px = f / p;
        Self::new(
            width,
            height,
            focal_px,
            focal_px,
            centre(width),
            centre(height),
        )
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Horizontal focal length in pixels.
    pub fn fx(&self) -> f64 {
        self.fx
    }
    /// Vertical focal length in pixels.
    pub fn fy(&self) -> f64 {
        self.fy
    }
    /// Principal point, horizontal.
    pub fn cx(&self) -> f64 {
        self.cx
    }
    /// Principal point, vertical.
    pub fn cy(&self) -> f64 {
        self.cy
    }

    /// The matrix `K` of Eq. (5).
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Eq. (5): camera coordinates to the pixel where the point appears in the
    /// frame, through the lens distortion when there is one; `None` when the point
    /// is not in front of the camera (or the model cannot image it).
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<Point2<f64>> {
        // NaN depth compares false and is rejected with the rest.
        if p_cam.z.is_nan() || p_cam.z <= MIN_DEPTH_M {
            return None;
        }
        let (u, v) = if self.distortion.is_none() {
            (
                self.fx * p_cam.x / p_cam.z + self.cx,
                self.fy * p_cam.y / p_cam.z + self.cy,
            )
        } else {
            // On the ray rather than on X/Z: the fisheye model is defined by the
            // ray's angle off the axis.
            let [x, y] = self.distortion.distort_ray(p_cam.x, p_cam.y, p_cam.z)?;
            (self.fx * x + self.cx, self.fy * y + self.cy)
        };
        (u.is_finite() && v.is_finite()).then(|| Point2::new(u, v))
    }

    /// A frame pixel's normalised coordinates `K⁻¹·(u, v, 1)`, before undistortion.
    fn normalised(&self, pixel: [f64; 2]) -> [f64; 2] {
        [
            (pixel[0] - self.cx) / self.fx,
            (pixel[1] - self.cy) / self.fy,
        ]
    }

    /// The pixel a frame pixel would be without the lens distortion, with the same
    /// `K`: the coordinates on which Eq. (7)-(8) hold. The pixel itself without a
    /// distortion; `None` where the lens model cannot be inverted (no convergence,
    /// or a fisheye ray 90° or more off the axis, which has no pinhole pixel).
    pub fn undistort_pixel(&self, pixel: [f64; 2]) -> Option<[f64; 2]> {
        if self.distortion.is_none() {
            return Some(pixel);
        }
        let [a, b] = self.distortion.undistort(self.normalised(pixel))?;
        let out = [self.fx * a + self.cx, self.fy * b + self.cy];
        (out[0].is_finite() && out[1].is_finite()).then_some(out)
    }

    /// The inverse of [`Intrinsics::project`]: the camera-frame direction through a
    /// frame pixel (undistorted first), scaled so that z = 1; `None` where
    /// [`Intrinsics::undistort_pixel`] is.
    pub fn unproject(&self, pixel: &Point2<f64>) -> Option<Vector3<f64>> {
        let [a, b] = if self.distortion.is_none() {
            self.normalised([pixel.x, pixel.y])
        } else {
            self.distortion
                .undistort(self.normalised([pixel.x, pixel.y]))?
        };
        Some(Vector3::new(a, b, 1.0))
    }

    /// The undistorted unit ray through a frame pixel, for a distorting lens
    /// (fisheye rays past 90° included); `None` where the model cannot be inverted.
    pub(crate) fn undistorted_ray(&self, pixel: [f64; 2]) -> Option<Vector3<f64>> {
        self.distortion
            .undistort_ray(self.normalised(pixel))
            .map(Vector3::from)
    }
}

/// The principal point coordinate of an image side: pixel centres are at integers,
/// so the centre of `n` pixels is at `(n − 1)/2`.
pub fn centre(n: u32) -> f64 {
    (f64::from(n) - 1.0) / 2.0
}

/// Camera attitude and position: `R` world→camera, `T` camera centre in world
/// coordinates (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    rotation: Matrix3<f64>,
    position: Vector3<f64>,
}

/// Passive (frame) rotation about x by `a` radians.
fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}
/// Passive (frame) rotation about y by `a` radians.
fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}
/// Passive (frame) rotation about z by `a` radians.
fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

impl Pose {
    /// A pose from a world→camera rotation matrix and the camera centre.
    ///
    /// # Errors
    /// A position coordinate that is not finite ([`Error::NonFinite`]) or beyond
    /// ±[`MAX_POSITION_M`] ([`Error::OutOfRange`]), both naming `position`;
    /// non-finite entries, or a matrix that is not a proper rotation within
    /// [`ROTATION_TOLERANCE`].
    pub fn new(rotation: Matrix3<f64>, position: Vector3<f64>) -> Result<Self> {
        check_position("position", &[position.x, position.y, position.z])?;
        let det = rotation.determinant();
        let deviation = if rotation.iter().all(|x| x.is_finite()) {
            (rotation.transpose() * rotation - Matrix3::identity()).amax()
        } else {
            f64::INFINITY
        };
        let proper = deviation <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE;
        if !proper {
            return Err(Error::InvalidRotation {
                deviation,
                determinant: det,
            });
        }
        Ok(Self { rotation, position })
    }

    /// A pose from rows of `R` (as the TOML config writes it) and the camera centre.
    ///
    /// # Errors
    /// As [`Pose::new`].
    pub fn from_rows(rows: [[f64; 3]; 3], position: [f64; 3]) -> Result<Self> {
        let r = Matrix3::new(
            rows[0][0], rows[0][1], rows[0][2], rows[1][0], rows[1][1], rows[1][2], rows[2][0],
            rows[2][1], rows[2][2],
        );
        Self::new(r, Vector3::from(position))
    }

    /// The paper's attitude angles (ψ, θ, φ) in degrees.
    ///
    /// Convention: the camera frame is reached from the world frame by turning ψ
    /// about world z, then θ about the new y, then φ about the newest x (z-y'-x''),
    /// so `R = Rx(φ)·Ry(θ)·Rz(ψ)` with passive rotations
    /// `Rz(a) = [[cos a, sin a, 0], [−sin a, cos a, 0], [0, 0, 1]]` and likewise for
    /// x and y. All zero gives `R = I`: the camera looks along world +z.
    ///
    /// # Errors
    /// An angle that is not finite or beyond ±[`MAX_ANGLE_DEG`], naming it; a
    /// position as for [`Pose::new`].
    pub fn from_euler_deg(psi: f64, theta: f64, phi: f64, position: [f64; 3]) -> Result<Self> {
        angle("psi", psi)?;
        angle("theta", theta)?;
        angle("phi", phi)?;
        let r = rx(phi.to_radians()) * ry(theta.to_radians()) * rz(psi.to_radians());
        Self::new(r, Vector3::from(position))
    }

    /// The attitude angles (ψ, θ, φ) in degrees of [`Pose::from_euler_deg`]'s
    /// convention; θ is in [−90°, 90°].
    pub fn euler_deg(&self) -> (f64, f64, f64) {
        let r = &self.rotation;
        // R = Rx(φ)Ry(θ)Rz(ψ): R[0][2] = −sin θ, R[0][1]/R[0][0] = tan ψ,
        // R[1][2]/R[2][2] = tan φ.
        let theta = (-r[(0, 2)]).clamp(-1.0, 1.0).asin();
        let psi = r[(0, 1)].atan2(r[(0, 0)]);
        let phi = r[(1, 2)].atan2(r[(2, 2)]);
        (psi.to_degrees(), theta.to_degrees(), phi.to_degrees())
    }

    /// A camera at `position` whose optical axis points at `target`, with image "up"
    /// as close as possible to `up`, then rolled by `roll_deg` about its optical axis
    /// (positive turns the scene clockwise in the image).
    ///
    /// # Errors
    /// `position` or `target` beyond ±[`MAX_POSITION_M`] or not finite, `roll_deg`
    /// beyond ±[`MAX_ANGLE_DEG`] or not finite, `target` at `position`, or `up`
    /// not finite or parallel to the view.
    pub fn look_at(
        position: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
        roll_deg: f64,
    ) -> Result<Self> {
        angle("roll_deg", roll_deg)?;
        check_position("position", &position)?;
        check_position("target", &target)?;
        let p = Vector3::from(position);
        let z = Vector3::from(target) - p;
        let zn = z.norm();
        if !(zn.is_finite() && zn > MIN_DEPTH_M) {
            return Err(Error::NonFinite {
                field: "look_at target distance",
                value: zn,
            });
        }
        let z = z / zn;
        // Image y points down, so the camera's y is the negative of "up" made
        // perpendicular to the axis.
        let up = Vector3::from(up);
        let y = -(up - z * z.dot(&up));
        let yn = y.norm();
        if !(yn.is_finite() && yn > 1e-9) {
            return Err(Error::NonFinite {
                field: "look_at up",
                value: yn,
            });
        }
        let y = y / yn;
        let x = y.cross(&z);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        // rz is passive: turning the camera frame by −roll turns the scene by +roll.
        let r = rz(-roll_deg.to_radians()) * r;
        Self::new(r, p)
    }

    /// `R`, world→camera.
    pub fn rotation(&self) -> &Matrix3<f64> {
        &self.rotation
    }
    /// `T`, the camera centre in world coordinates.
    pub fn position(&self) -> &Vector3<f64> {
        &self.position
    }

    /// Eq. (4): `M_c = R·(M_s − T)`.
    pub fn to_camera(&self, m_world: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (m_world - self.position)
    }

    /// The inverse of [`Pose::to_camera`].
    pub fn to_world(&self, m_cam: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * m_cam + self.position
    }
}

/// Eq. (4)-(5) together: a world point to a pixel, `None` behind the camera.
pub fn project(
    intrinsics: &Intrinsics,
    pose: &Pose,
    m_world: &Vector3<f64>,
) -> Option<Point2<f64>> {
    intrinsics.project(&pose.to_camera(m_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    const EPS: f64 = 1e-9; // double-precision round-off on metre-to-kilometre values

    #[test]
    fn euler_round_trip() {
        let pose = Pose::from_euler_deg(30.0, -20.0, 40.0, [1.0, 2.0, 3.0]).unwrap();
        let (psi, theta, phi) = pose.euler_deg();
        assert!((psi - 30.0).abs() < EPS && (theta + 20.0).abs() < EPS && (phi - 40.0).abs() < EPS);
    }

    #[test]
    fn project_unproject() {
        let k = Intrinsics::from_sensor(1280, 720, 50.0, 0.00345).unwrap();
        assert!((k.fx() - 14492.753623188406).abs() < 1e-6);
        let pose = Pose::from_euler_deg(5.0, 1.0, -3.0, [10.0, -4.0, -2000.0]).unwrap();
        let m = Vector3::new(3.0, 4.0, 0.0);
        let px = project(&k, &pose, &m).unwrap();
        let ray = k.unproject(&px).unwrap() * pose.to_camera(&m).z;
        assert!((pose.to_world(&ray) - m).norm() < 1e-6);
    }

    #[test]
    fn behind_camera_is_none() {
        let k = Intrinsics::new(10, 10, 5.0, 5.0, 4.5, 4.5).unwrap();
        assert!(k.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        assert!(k.project(&Vector3::new(0.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn look_at_centres_target_and_rolls() {
        let k = Intrinsics::new(101, 101, 100.0, 100.0, 50.0, 50.0).unwrap();
        let pose =
            Pose::look_at([0.0, 0.0, -100.0], [0.0, 0.0, 0.0], [0.0, -1.0, 0.0], 0.0).unwrap();
        let c = project(&k, &pose, &Vector3::zeros()).unwrap();
        assert!((c.x - 50.0).abs() < EPS && (c.y - 50.0).abs() < EPS);
        // World +x appears to the right with "up" = world −y.
        let r = project(&k, &pose, &Vector3::new(10.0, 0.0, 0.0)).unwrap();
        assert!(r.x > 50.0 && (r.y - 50.0).abs() < EPS);
        let rolled = Pose::look_at([0.0, 0.0, -100.0], [0.0; 3], [0.0, -1.0, 0.0], 90.0).unwrap();
        let q = project(&k, &rolled, &Vector3::new(10.0, 0.0, 0.0)).unwrap();
        assert!(
            q.y > 50.0 && (q.x - 50.0).abs() < 1e-6,
            "clockwise roll moves right to down"
        );
    }

    #[test]
    fn rejects_bad_rotation() {
        let mut m = Matrix3::identity();
        m[(0, 0)] = 1.1;
        assert!(matches!(
            Pose::new(m, Vector3::zeros()),
            Err(Error::InvalidRotation { .. })
        ));
        let reflect = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            Pose::new(reflect, Vector3::zeros()),
            Err(Error::InvalidRotation { .. })
        ));
    }

    /// Undistortion converges to `UNDISTORT_TOLERANCE` (1e-10 normalised) in
    /// normalised units; at fx ≈ 1000 px that is 1e-7 px, so 1e-6 px holds with
    /// room for the round trip's arithmetic.
    const ROUND_TRIP_PX: f64 = 1e-6;

    fn pi_v2() -> Intrinsics {
        Intrinsics::new(1280, 720, 1066.0, 1066.0, 639.5, 359.5)
            .unwrap()
            .with_distortion(Distortion::radial_tangential(&[0.2, -0.5, 0.001, -0.0015]).unwrap())
            .unwrap()
    }

    #[test]
    fn distorted_project_unproject_round_trip() {
        let fisheye = Intrinsics::new(1280, 720, 611.0, 611.0, 639.5, 359.5)
            .unwrap()
            .with_distortion(Distortion::fisheye(&[0.02, -0.01, 0.003, -0.0005]).unwrap())
            .unwrap();
        for k in [pi_v2(), fisheye] {
            for &(u, v) in &[
                (0.0, 0.0),
                (1279.0, 719.0),
                (639.5, 359.5),
                (100.25, 600.75),
                (1279.0, 0.0),
            ] {
                let ideal = k.undistort_pixel([u, v]).unwrap();
                let ray = k.unproject(&Point2::new(u, v)).unwrap();
                // The undistorted pixel is K applied to the undistorted ray.
                assert!((ideal[0] - (k.fx() * ray.x + k.cx())).abs() < 1e-9);
                let back = k.project(&(ray * 7.0)).unwrap();
                assert!(
                    (back.x - u).abs() < ROUND_TRIP_PX && (back.y - v).abs() < ROUND_TRIP_PX,
                    "{back} vs ({u}, {v})"
                );
            }
        }
    }

    #[test]
    fn distortion_moves_the_corners_by_pixels() {
        // The size of distortion a wide-angle calibration describes: several
        // pixels at the frame's corner, none at the principal point.
        let k = pi_v2();
        let c = k.undistort_pixel([639.5, 359.5]).unwrap();
        assert!((c[0] - 639.5).abs() < 0.01 && (c[1] - 359.5).abs() < 0.01);
        let corner = k.undistort_pixel([0.0, 0.0]).unwrap();
        assert!(corner[0].hypot(corner[1]) > 5.0, "{corner:?}");
        // Plain pinhole: the pixel itself, and unproject is K⁻¹ exactly.
        let plain = Intrinsics::new(1280, 720, 1066.0, 1066.0, 639.5, 359.5).unwrap();
        assert_eq!(plain.undistort_pixel([3.25, 7.5]), Some([3.25, 7.5]));
        assert_eq!(
            plain.unproject(&Point2::new(3.25, 7.5)),
            Some(Vector3::new(
                (3.25 - 639.5) / 1066.0,
                (7.5 - 359.5) / 1066.0,
                1.0
            ))
        );
    }

    #[test]
    fn with_distortion_checks_hand_made_models() {
        let k = Intrinsics::new(10, 10, 5.0, 5.0, 4.5, 4.5).unwrap();
        let bad = Distortion::RadialTangential([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            k.with_distortion(bad),
            Err(Error::InvalidDistortion { .. })
        ));
        assert!(k
            .with_distortion(Distortion::Fisheye([2e4, 0.0, 0.0, 0.0]))
            .is_err());
        // All-zero pinhole coefficients are no distortion at all.
        let zero = Distortion::RadialTangential([0.0; 8]);
        assert!(k.with_distortion(zero).unwrap().distortion().is_none());
    }

    #[test]
    fn scaled_bins_with_pixel_centres_on_integers() {
        let k = pi_v2();
        let half = k.scaled(640, 360).unwrap();
        assert_eq!((half.fx(), half.fy()), (533.0, 533.0));
        // Full-frame pixels 0 and 1 bin into half-frame pixel 0: centre 0.5 -> 0.
        assert_eq!((half.cx(), half.cy()), (319.5, 179.5));
        assert_eq!(half.distortion(), k.distortion());
        // The same ray lands on the binned pixel of the full-frame one.
        let ray = Vector3::new(0.3, -0.2, 1.0);
        let (a, b) = (k.project(&ray).unwrap(), half.project(&ray).unwrap());
        assert!(((a.x + 0.5) / 2.0 - 0.5 - b.x).abs() < 1e-9);
        assert!(((a.y + 0.5) / 2.0 - 0.5 - b.y).abs() < 1e-9);
        assert!(k.scaled(0, 360).is_err());
    }
}
