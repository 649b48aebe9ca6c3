//! Tracking: a frame searched first in a window around where the last detection
//! should now be, with the last whole frame's value interval.

// Bounds: f64 and clamped u32 window edges only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use core::ops::Range;

use nalgebra::Vector2;

use crate::camera::{Intrinsics, Pose};
use crate::detection::{Detection, Outcome};
use crate::detector::{check_size, label, locate, Detector};
use crate::error::Result;
use crate::frame::Frame;
use crate::gamut::MAX_GAMUTS;
use crate::predict::Prediction;

impl Detector {
    /// Like [`Detector::detect`], but when the previous call found the pattern it
    /// first searches a window around where the pattern should now be (the last
    /// detection moved by the change in the predicted RCM pixel between the two
    /// poses), using the last full frame's equalised value threshold. When the
    /// window gives no detection, the whole frame is searched as by `detect`.
    ///
    /// # Errors
    /// As [`Detector::detect`].
    pub fn track(&mut self, frame: &Frame, pose: &Pose) -> Result<Outcome> {
        self.tracking.window_hit = false;
        self.stages.blobs.clear();
        let setup = &self.setup;
        let k = setup.config.intrinsics;
        let pred = Prediction::new(&setup.config.pattern, &k, pose, &mut self.stages.scratch)?;
        check_size(frame, &k)?;
        let v_ranges = self.tracking.v_ranges;
        if let Some((last, last_pred)) = self.tracking.last {
            let shift = pred.rcm() - last_pred;
            let window = window(&last, shift, pred.side_px(), &k);
            if let (Some((rows, cols)), true) = (window, v_ranges.iter().any(Option::is_some)) {
                let scan = self.classifier.scan_window(frame, 1, rows, cols);
                let n_gamuts = setup.gamuts.len().min(MAX_GAMUTS);
                let classified = scan.resolve(v_ranges.get(..n_gamuts).unwrap_or(&[]));
                let stages = &mut self.stages;
                let cands = |g: usize| classified.candidates(g);
                if label(setup, stages, n_gamuts, cands).is_ok() {
                    if let Ok(d) = locate(setup, stages, classified.frame(), cands, &pred) {
                        self.tracking.last = Some((d, pred.rcm()));
                        self.tracking.window_hit = true;
                        return Ok(Ok(d));
                    }
                }
            }
        }
        self.detect(frame, pose)
    }
}

/// The window: the last markers' box, moved by `shift`, grown by three marker
/// sides (inter-frame pose error and blur) and at least 16 px, clipped to the
/// frame; `None` when nothing of it is inside.
fn window(
    last: &Detection,
    shift: Vector2<f64>,
    side_px: f64,
    k: &Intrinsics,
) -> Option<(Range<u32>, Range<u32>)> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in last
        .markers_px()
        .iter()
        .flatten()
        .chain(core::iter::once(&last.rcm_px))
    {
        x0 = x0.min(p[0] + shift.x);
        y0 = y0.min(p[1] + shift.y);
        x1 = x1.max(p[0] + shift.x);
        y1 = y1.max(p[1] + shift.y);
    }
    let grow = (3.0 * side_px).max(16.0);
    let clip = |v: f64, max: u32| v.clamp(0.0, f64::from(max)) as u32;
    let cols = clip(x0 - grow, k.width())..clip(x1 + grow + 1.0, k.width());
    let rows = clip(y0 - grow, k.height())..clip(y1 + grow + 1.0, k.height());
    (!cols.is_empty() && !rows.is_empty()).then_some((rows, cols))
}
