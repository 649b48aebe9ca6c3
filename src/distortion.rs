//! Lens distortion in OpenCV's models (see [`Distortion`]).

// Floating-point polynomial arithmetic only: nothing overflows or wraps, and
// every iteration checks its result is finite.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use crate::error::{Error, Result};

/// Undistortion stops when the distorted estimate is within this many
/// normalised units of the measured point: at a focal length of 10^4 px (the
/// paper's flight lens is 8.9·10^3 px) that is 10^-6 px, two decades below the
/// 10^-4 px the angles need.
pub const UNDISTORT_TOLERANCE: f64 = 1e-10;

/// Newton's method on these models converges in 3-6 steps over any field a
/// calibration covers; more means the point lies outside where the model is
/// invertible, and the undistortion reports failure instead of a guess.
const MAX_ITERATIONS: usize = 30;

/// The largest absolute coefficient accepted. Published calibrations stay
/// within a few units (rational models reach tens); beyond this the
/// polynomial's value at the frame's edge is meaningless.
pub const MAX_COEFFICIENT: f64 = 1.0e4;

/// A lens's distortion, in OpenCV's models and coefficient order.
///
/// Lens distortion in OpenCV's models and meaning, so calibrations made with
/// OpenCV or ROS carry over as they are.
///
/// Both models map a ray's normalised coordinates `(a, b) = (X/Z, Y/Z)` to
/// distorted normalised coordinates `(x'', y'')`; the pixel is then
/// `(fx·x'' + cx, fy·y'' + cy)`.
///
/// - **Pinhole with radial and tangential terms** (`cv::projectPoints`), with
///   `r² = a² + b²`:
///   `radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)`,
///   `x'' = a·radial + 2 p1 a b + p2 (r² + 2a²)`,
///   `y'' = b·radial + p1 (r² + 2b²) + 2 p2 a b`.
///   Four, five or eight coefficients `[k1, k2, p1, p2, k3, k4, k5, k6]`, the
///   missing ones zero.
/// - **Fisheye** (`cv::fisheye`, equidistant), with `θ = atan2(r, Z)`:
///   `θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`, `(x'', y'') = (θd / r)·(a, b)`
///   (taken on the ray, so it holds past 90° off-axis too).
///
/// The detector never remaps a frame: the prediction is distorted into the
/// image, and measured pixels are undistorted (Newton's method, to far below
/// the 1e-4 px the angles need) before any angle is taken.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum Distortion {
    /// A pure pinhole: no distortion (the default; results are those of the
    /// plain camera bit for bit).
    #[default]
    None,
    /// OpenCV's pinhole model, `[k1, k2, p1, p2, k3, k4, k5, k6]`.
    RadialTangential([f64; 8]),
    /// OpenCV's fisheye (equidistant) model, `[k1, k2, k3, k4]`.
    Fisheye([f64; 4]),
}

impl Distortion {
    /// The pinhole model from 4, 5 or 8 coefficients in OpenCV's order
    /// (`[k1, k2, p1, p2]`, `[k1, k2, p1, p2, k3]`,
    /// `[k1, k2, p1, p2, k3, k4, k5, k6]`). All zero is [`Distortion::None`].
    ///
    /// # Errors
    /// Another count, or a coefficient that is not finite or exceeds
    /// [`MAX_COEFFICIENT`].
    pub fn radial_tangential(coefficients: &[f64]) -> Result<Self> {
        if !matches!(coefficients.len(), 4 | 5 | 8) {
            return Err(Error::InvalidDistortion {
                field: "distortion",
                reason: "the pinhole model takes 4, 5 or 8 coefficients",
            });
        }
        check_coefficients(coefficients)?;
        let mut c = [0.0; 8];
        for (d, s) in c.iter_mut().zip(coefficients) {
            *d = *s;
        }
        Ok(if c.iter().all(|&k| k == 0.0) {
            Self::None
        } else {
            Self::RadialTangential(c)
        })
    }

    /// The fisheye model from `[k1, k2, k3, k4]`.
    ///
    /// # Errors
    /// Another count, or a coefficient that is not finite or exceeds
    /// [`MAX_COEFFICIENT`].
    pub fn fisheye(coefficients: &[f64]) -> Result<Self> {
        let c: [f64; 4] = coefficients
            .try_into()
            .map_err(|_| Error::InvalidDistortion {
                field: "distortion",
                reason: "the fisheye model takes 4 coefficients [k1, k2, k3, k4]",
            })?;
        check_coefficients(&c)?;
        Ok(Self::Fisheye(c))
    }

    /// Whether this is the plain pinhole.
    pub fn is_none(&self) -> bool {
        matches!(self, Self::None)
    }

    /// Distorts the ray `(x, y, z)` (camera frame) into normalised image
    /// coordinates `(x'', y'')`; `None` for a ray the model cannot image
    /// (behind a pinhole camera, or a non-finite result).
    pub fn distort_ray(&self, x: f64, y: f64, z: f64) -> Option<[f64; 2]> {
        let out = match self {
            Self::None | Self::RadialTangential(_) => {
                if z <= 0.0 {
                    return None;
                }
                self.distort([x / z, y / z])
            }
            Self::Fisheye(k) => {
                let r = x.hypot(y);
                let theta = r.atan2(z);
                let td = fisheye_theta_d(k, theta);
                // On the axis the scale θd/r tends to 1/z.
                let s = if r > 0.0 { td / r } else { 1.0 / z };
                [x * s, y * s]
            }
        };
        (out[0].is_finite() && out[1].is_finite()).then_some(out)
    }

    /// Distorts undistorted normalised coordinates `(a, b) = (X/Z, Y/Z)` of a
    /// ray in front of the camera.
    pub fn distort(&self, p: [f64; 2]) -> [f64; 2] {
        match self {
            Self::None => p,
            Self::RadialTangential(k) => rad_tan(k, p).0,
            Self::Fisheye(k) => {
                let r = p[0].hypot(p[1]);
                if r == 0.0 {
                    return p;
                }
                let s = fisheye_theta_d(k, r.atan()) / r;
                [p[0] * s, p[1] * s]
            }
        }
    }

    /// The undistorted normalised coordinates whose distortion is `d`, found by
    /// Newton's method to [`UNDISTORT_TOLERANCE`]; `None` where the model is not
    /// invertible there (no convergence, or a fisheye angle past 180°).
    pub fn undistort(&self, d: [f64; 2]) -> Option<[f64; 2]> {
        match self {
            Self::None => Some(d),
            Self::RadialTangential(k) => undistort_rad_tan(k, d),
            Self::Fisheye(k) => {
                let td = d[0].hypot(d[1]);
                if td == 0.0 {
                    return Some(d);
                }
                let theta = fisheye_theta(k, td)?;
                if theta >= std::f64::consts::FRAC_PI_2 {
                    // Past 90° off-axis there is no finite X/Z.
                    return None;
                }
                let s = theta.tan() / td;
                Some([d[0] * s, d[1] * s])
            }
        }
    }

    /// The undistorted unit ray through distorted normalised coordinates `d`;
    /// unlike [`Distortion::undistort`] it also covers fisheye rays past 90°.
    pub fn undistort_ray(&self, d: [f64; 2]) -> Option<[f64; 3]> {
        let v = match self {
            Self::Fisheye(k) => {
                let td = d[0].hypot(d[1]);
                if td == 0.0 {
                    [0.0, 0.0, 1.0]
                } else {
                    let theta = fisheye_theta(k, td)?;
                    let (s, c) = theta.sin_cos();
                    [d[0] / td * s, d[1] / td * s, c]
                }
            }
            _ => {
                let [a, b] = self.undistort(d)?;
                let n = (a * a + b * b + 1.0).sqrt();
                [a / n, b / n, 1.0 / n]
            }
        };
        v.iter().all(|x| x.is_finite()).then_some(v)
    }
}

fn check_coefficients(c: &[f64]) -> Result<()> {
    if c.iter()
        .all(|k| k.is_finite() && k.abs() <= MAX_COEFFICIENT)
    {
        Ok(())
    } else {
        Err(Error::InvalidDistortion {
            field: "distortion",
            reason: "coefficients must be finite and within ±1e4",
        })
    }
}

/// The pinhole model at `p` and its Jacobian `[[∂x/∂a, ∂x/∂b], [∂y/∂a, ∂y/∂b]]`.
fn rad_tan(k: &[f64; 8], p: [f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
    let [k1, k2, p1, p2, k3, k4, k5, k6] = *k;
    let [a, b] = p;
    let r2 = a * a + b * b;
    let num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
    let radial = num / den;
    // d(radial)/d(r²), then by the chain rule d(r²)/da = 2a, d(r²)/db = 2b.
    let dnum = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
    let dden = k4 + r2 * (2.0 * k5 + 3.0 * r2 * k6);
    let drad = (dnum * den - num * dden) / (den * den);
    let x = a * radial + 2.0 * p1 * a * b + p2 * (r2 + 2.0 * a * a);
    let y = b * radial + p1 * (r2 + 2.0 * b * b) + 2.0 * p2 * a * b;
    let j = [
        [
            radial + a * drad * 2.0 * a + 2.0 * p1 * b + p2 * 6.0 * a,
            a * drad * 2.0 * b + 2.0 * p1 * a + p2 * 2.0 * b,
        ],
        [
            b * drad * 2.0 * a + p1 * 2.0 * a + 2.0 * p2 * b,
            radial + b * drad * 2.0 * b + p1 * 6.0 * b + 2.0 * p2 * a,
        ],
    ];
    ([x, y], j)
}

fn undistort_rad_tan(k: &[f64; 8], d: [f64; 2]) -> Option<[f64; 2]> {
    // The distorted point is the natural start: the distortion is a small
    // perturbation of the identity wherever a calibration is valid.
    let mut p = d;
    for _ in 0..MAX_ITERATIONS {
        let ([x, y], j) = rad_tan(k, p);
        let (ex, ey) = (x - d[0], y - d[1]);
        if ex.abs().max(ey.abs()) <= UNDISTORT_TOLERANCE {
            return Some(p);
        }
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.is_finite() && det.abs() > 1e-12) {
            return None;
        }
        p = [
            p[0] - (j[1][1] * ex - j[0][1] * ey) / det,
            p[1] - (j[0][0] * ey - j[1][0] * ex) / det,
        ];
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
    }
    None
}

fn fisheye_theta_d(k: &[f64; 4], theta: f64) -> f64 {
    let t2 = theta * theta;
    theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
}

/// The off-axis angle θ in [0, π) whose distorted angle is `td`.
fn fisheye_theta(k: &[f64; 4], td: f64) -> Option<f64> {
    let mut theta = td.min(std::f64::consts::PI * 0.99);
    for _ in 0..MAX_ITERATIONS {
        let t2 = theta * theta;
        let f = fisheye_theta_d(k, theta) - td;
        if f.abs() <= UNDISTORT_TOLERANCE {
            return (0.0..std::f64::consts::PI)
                .contains(&theta)
                .then_some(theta);
        }
        let df = 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])));
        if !(df.is_finite() && df > 1e-9) {
            return None;
        }
        theta -= f / df;
        if !theta.is_finite() {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests;
