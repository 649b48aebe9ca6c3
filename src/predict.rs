//! Section 3.1.2, Eq. (4)-(5): the pattern's markers projected from the pose from
//! navigation, and the marker side this gives, computed once a frame.

use nalgebra::{Point2, Vector3};

use crate::camera::{Intrinsics, Pose};
use crate::error::{Error, Result};
use crate::pattern::{Pattern, MAX_MARKERS};
use crate::runs::Window;

/// The predicted pattern of one frame: every marker's pixel in canonical order
/// (the RCM first, so there always is one) and the predicted marker side.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prediction {
    pixels: [Point2<f64>; MAX_MARKERS],
    /// Markers in the pattern: at least one, at most [`MAX_MARKERS`].
    n: usize,
    side_px: f64,
}

/// The marker side where the RCM appears through a distorting lens: the
/// geometric mean of the imaged lengths of a marker-sized segment along the
/// camera's x and y axes at the RCM. A lens that compresses its field towards
/// the edges (a wide-angle lens, and a fisheye far more) shrinks the markers
/// there below the pinhole side `f·s/z`, and the blob-size gates follow the
/// markers. `None` when a segment's end cannot be imaged.
// nalgebra vector arithmetic on f64: no overflow or wrap, the result is checked
// finite.
#[allow(clippy::arithmetic_side_effects)]
fn distorted_side_px(pattern: &Pattern, k: &Intrinsics, pose: &Pose) -> Option<f64> {
    let rcm = pose.to_camera(pattern.markers().first()?);
    let h = 0.5 * pattern.marker_size_m();
    let length = |d: Vector3<f64>| -> Option<f64> {
        let a = k.project(&(rcm - d))?;
        let b = k.project(&(rcm + d))?;
        Some((b - a).norm())
    };
    let lx = length(Vector3::new(h, 0.0, 0.0))?;
    let ly = length(Vector3::new(0.0, h, 0.0))?;
    let side = (lx * ly).sqrt();
    (side.is_finite() && side > 0.0).then_some(side)
}

impl Prediction {
    /// Eq. (4)-(5) for `pattern` seen by camera `k` at `pose`; `scratch` holds the
    /// projection (reserved for [`MAX_MARKERS`] points, so nothing allocates).
    ///
    /// # Errors
    /// A pose that puts a marker behind the camera.
    pub(crate) fn new(
        pattern: &Pattern,
        k: &Intrinsics,
        pose: &Pose,
        scratch: &mut Vec<Point2<f64>>,
    ) -> Result<Self> {
        let rcm_depth = pattern.predict_into(k, pose, scratch)?;
        // A pattern has at least `MIN_MARKERS` markers and `predict_into` fails
        // unless each is projected, so the RCM is there.
        let n = scratch.len();
        if n == 0 || n > MAX_MARKERS {
            return Err(Error::InvalidParameter {
                field: "pattern",
                value: n as f64,
                expected: "a pattern of 3 to 32 markers",
            });
        }
        let mut pixels = [Point2::origin(); MAX_MARKERS];
        for (slot, p) in pixels.iter_mut().zip(scratch.iter()) {
            *slot = *p;
        }
        let side_px = if k.distortion().is_none() {
            0.5 * (k.fx() + k.fy()) * pattern.marker_size_m() / rcm_depth
        } else {
            distorted_side_px(pattern, k, pose)
                .unwrap_or_else(|| 0.5 * (k.fx() + k.fy()) * pattern.marker_size_m() / rcm_depth)
        };
        Ok(Self { pixels, n, side_px })
    }

    /// The RCM's predicted pixel.
    pub(crate) fn rcm(&self) -> Point2<f64> {
        self.pixels[0]
    }

    /// Every marker's predicted pixel, canonical order.
    #[allow(clippy::indexing_slicing)] // `new` keeps 1 <= n <= MAX_MARKERS.
    pub(crate) fn pixels(&self) -> &[Point2<f64>] {
        &self.pixels[..self.n]
    }

    /// Predicted marker side, pixels.
    pub(crate) fn side_px(&self) -> f64 {
        self.side_px
    }

    /// The predicted markers' bounding box `[x0, y0, x1, y1]`, pixels.
    pub(crate) fn bbox(&self) -> [f64; 4] {
        let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for p in self.pixels() {
            b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
        }
        b
    }

    /// The part of a `width × height` frame within `margin_px` of the predicted
    /// markers' bounding box (clipped to the frame; empty when the box is wholly
    /// outside it).
    pub(crate) fn window(&self, margin_px: f64, width: u32, height: u32) -> Window {
        self.window_at([0.0, 0.0], margin_px, width, height)
    }

    /// [`Prediction::window`] of the predicted markers moved by `shift_px`.
    pub(crate) fn window_at(
        &self,
        shift_px: [f64; 2],
        margin_px: f64,
        width: u32,
        height: u32,
    ) -> Window {
        // Rounded addition is monotone: the shifted box is the box shifted.
        let [x0, y0, x1, y1] = self.bbox();
        let (x0, x1) = (x0 + shift_px[0], x1 + shift_px[0]);
        let (y0, y1) = (y0 + shift_px[1], y1 + shift_px[1]);
        // NaN or infinite edges clamp to the frame's sides (an `as` cast of NaN is 0).
        let clip = |v: f64, max: u32| v.clamp(0.0, f64::from(max)) as u32;
        let m = margin_px.max(0.0);
        Window {
            y0: clip(y0 - m, height),
            y1: clip(y1 + m + 1.0, height),
            x0: clip(x0 - m, width),
            x1: clip(x1 + m + 1.0, width),
        }
    }
}
