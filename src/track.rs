//! Tracking: a frame searched first in a window around where the last detection
//! should now be, with the last whole frame's value interval.
//!
//! The window search runs the same stages as `detect` on the window's pixels,
//! the recovery step included: a pattern that the whole frame only gave up after
//! a re-cut or as a blur-merged group is found the same way in the window, so
//! that on an unchanged frame and pose the window finds what the whole frame
//! found.

// Bounds: f64 and clamped u32 window edges only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use core::ops::Range;

use nalgebra::{Point2, Vector2};

use crate::camera::{Intrinsics, Pose};
use crate::detection::{Detection, Outcome};
use crate::detector::{check_size, label, locate, Detector, Stages};
use crate::error::Result;
use crate::frame::Frame;
use crate::gamut::MAX_GAMUTS;
use crate::predict::Prediction;
use crate::recover;

/// Marker sides the window reaches past the last detection's pixels: the pose's
/// error between frames and blur, and room for every blob the labelling and the
/// recovery read to lie wholly inside (a blob the window's edge cuts has another
/// centroid and area than in the whole frame).
const GROW_SIDES: f64 = 3.0;

/// The window's smallest margin, pixels: tiny markers still get room for the
/// pose's error.
const MIN_GROW_PX: f64 = 16.0;

impl Detector {
    /// Like [`Detector::detect`], but when the previous call found the pattern it
    /// first searches a window around where the pattern should now be (the last
    /// detection moved by the change in the predicted RCM pixel between the two
    /// poses), using the last full frame's equalised value threshold. When the
    /// window gives no detection, the frame is searched as by `detect` (within
    /// the pose error's reach of the predicted pattern, see
    /// [`crate::MatchParams::pose_error_deg`]).
    ///
    /// # Errors
    /// As [`Detector::detect`].
    pub fn track(&mut self, frame: &Frame, pose: &Pose) -> Result<Outcome> {
        self.tracking.window_hit = false;
        self.stages.blobs.clear();
        self.stages.streak_box = None;
        let setup = &self.setup;
        let k = setup.config.intrinsics;
        let pred = Prediction::new(&setup.config.pattern, &k, pose, &mut self.stages.scratch)?;
        check_size(frame, &k)?;
        let v_ranges = self.tracking.v_ranges;
        // One budget for the call: a window that fails leaves the full-frame
        // search what it did not spend.
        let mut budget = recover::Budget::new(setup);
        if let Some((last, last_pred, last_box)) = self.tracking.last {
            let shift = pred.rcm() - last_pred;
            let window = window(&last, last_pred, last_box, &pred, shift, &k);
            if let (Some((rows, cols)), true) = (window, v_ranges.iter().any(Option::is_some)) {
                let scanned = crate::runs::Window {
                    y0: rows.start,
                    y1: rows.end,
                    x0: cols.start,
                    x1: cols.end,
                };
                // The window's values are not ranked: the last whole frame's
                // intervals serve.
                let scan = self.classifier.scan_window(frame, 1, rows, cols, false);
                let n_gamuts = setup.gamuts.len().min(MAX_GAMUTS);
                let mut classified = scan.resolve(v_ranges.get(..n_gamuts).unwrap_or(&[]));
                let stages = &mut self.stages;
                let cands = |g: usize| classified.candidates(g);
                if label(setup, stages, n_gamuts, cands).is_ok() {
                    let first = locate(setup, stages, classified.frame(), cands, &pred);
                    let found = match first {
                        Ok(d) => Ok(d),
                        Err(miss) => {
                            let b = &mut budget;
                            let (p, every) = (&pred, true);
                            recover::recover(
                                setup,
                                stages,
                                &mut classified,
                                p,
                                miss,
                                every,
                                scanned,
                                b,
                            )
                        }
                    };
                    if let Ok(d) = found {
                        self.tracking.last = Some((d, pred.rcm(), extent(&d, &pred, stages)));
                        self.tracking.window_hit = true;
                        return Ok(Ok(d));
                    }
                }
            }
        }
        self.detect_within(frame, pose, &mut budget)
    }
}

/// The pixel box `[x0, y0, x1, y1]` a detection came from: its markers and RCM,
/// the pose's prediction moved onto the detected RCM (which places the markers a
/// detection did without, under the frame's roll and perspective), and a
/// blur-merged group's whole extent.
pub(crate) fn extent(d: &Detection, pred: &Prediction, stages: &Stages) -> [f64; 4] {
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    let mut add = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    };
    for p in d.markers_px().iter().flatten() {
        add(p[0], p[1]);
    }
    add(d.rcm_px[0], d.rcm_px[1]);
    let to_detected = Point2::from(d.rcm_px) - pred.rcm();
    for p in pred.pixels() {
        let q = p + to_detected;
        add(q.x, q.y);
    }
    if let (true, Some([x0, y0, x1, y1])) = (d.blur_merged, stages.streak_box) {
        add(f64::from(x0), f64::from(y0));
        add(f64::from(x1), f64::from(y1));
    }
    b
}

/// The window: the last detection's box (see [`extent`]) moved by `shift`, and
/// the box of the current prediction moved by the last frame's offset between
/// prediction and detection (so a roll or a perspective change since the last
/// frame is followed), grown by [`GROW_SIDES`] marker sides and at least
/// [`MIN_GROW_PX`], clipped to the frame; `None` when nothing of it is inside.
fn window(
    last: &Detection,
    last_pred: Point2<f64>,
    last_box: [f64; 4],
    pred: &Prediction,
    shift: Vector2<f64>,
    k: &Intrinsics,
) -> Option<(Range<u32>, Range<u32>)> {
    let [mut x0, mut y0, mut x1, mut y1] = [
        last_box[0] + shift.x,
        last_box[1] + shift.y,
        last_box[2] + shift.x,
        last_box[3] + shift.y,
    ];
    let offset = Point2::from(last.rcm_px) - last_pred;
    for p in pred.pixels() {
        let q = p + offset;
        x0 = x0.min(q.x);
        y0 = y0.min(q.y);
        x1 = x1.max(q.x);
        y1 = y1.max(q.y);
    }
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
        return None;
    }
    let grow = (GROW_SIDES * pred.side_px()).max(MIN_GROW_PX);
    let clip = |v: f64, max: u32| v.clamp(0.0, f64::from(max)) as u32;
    let cols = clip(x0 - grow, k.width())..clip(x1 + grow + 1.0, k.width());
    let rows = clip(y0 - grow, k.height())..clip(y1 + grow + 1.0, k.height());
    (!cols.is_empty() && !rows.is_empty()).then_some((rows, cols))
}
