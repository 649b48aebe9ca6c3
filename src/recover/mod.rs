//! The recovery step, after the paper's four steps found no pattern: first the
//! classified pixels re-cut at stricter saturation floors (which separates markers
//! that blur or haze has bridged), then at narrower hue windows (which separates
//! markers from regions of similar hue, see `hue`), then a match that may miss
//! more markers under a tight fit (see `relaxed`), and last the pattern looked
//! for as one group of streaks that motion blur merged (see `streaks`).

mod blur;
mod hue;
mod recut;
mod relaxed;
mod streaks;

use crate::classify::Classified;
use crate::detection::{NotFound, Outcome};
use crate::detector::{label, Setup, Stages};
use crate::predict::Prediction;
use crate::runs::Window;

/// Attitude error of the pose from navigation that the recovery allows for,
/// degrees: one and a half times the 0.5° the crate's evaluation gives its poses.
/// The first match searches the whole frame; the retries only look this far
/// from the predicted pattern, which keeps a frame without the pattern cheap.
const POSE_ERROR_DEG: f64 = 0.75;
/// Position error allowed for likewise, metres (1.5 × the evaluation's 3 m).
const POSE_ERROR_M: f64 = 4.5;
/// Marker sides added to the margin: a marker's own extent and its blur.
const MARGIN_SIDES: f64 = 2.0;

/// Recovers a detection from a frame whose first match failed for `miss`, which
/// stays the reason when no retry finds the pattern. Every retry looks in the
/// window where the pose's error lets the pattern be (see [`POSE_ERROR_DEG`]).
/// `every_floor`: try every stricter floor (see [`recut::stricter_floors`]).
pub(crate) fn recover(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    miss: NotFound,
    every_floor: bool,
) -> Outcome {
    let win = window(setup, pred);
    if win.x0 >= win.x1 || win.y0 >= win.y1 {
        return Err(miss);
    }
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    let pixels = window_pixels(classified, &win, n_gamuts);
    if let Some(d) =
        recut::stricter_floors(setup, stages, classified, pred, &win, pixels, every_floor)
    {
        return Ok(d);
    }
    if let Some(d) = hue::windows(setup, stages, classified, pred, &win) {
        return Ok(d);
    }
    if let Some(d) = relaxed::relaxed(setup, stages, classified, pred, &win) {
        return Ok(d);
    }
    // The blur-merged search looks at the whole frame: a streak group must be
    // isolated from other colour, which a window's edge would hide.
    if let Some(d) = blur::merged(setup, stages, classified, pred, miss) {
        return Ok(d);
    }
    Err(miss)
}

/// The frame's part within the pose error's reach of the predicted pattern.
fn window(setup: &Setup, pred: &Prediction) -> Window {
    let k = setup.config.intrinsics;
    let side = pred.side_px();
    let angle_px = k.fx().max(k.fy()) * POSE_ERROR_DEG.to_radians().tan();
    let shift_px = side * POSE_ERROR_M / setup.config.pattern.marker_size_m();
    let margin = angle_px + shift_px + MARGIN_SIDES * side;
    pred.window(margin, k.width(), k.height())
}

/// Labels each gamut's candidates inside `win` (cut into the stages' runs), as
/// the retries' base cut; `false` when there are too many blobs.
fn label_base(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    win: &Window,
) -> bool {
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    for (g, runs) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
        classified.cut(g, 0, win, runs);
    }
    let runs = core::mem::take(&mut stages.runs);
    let ok = label(setup, stages, n_gamuts, |g| runs.get(g)).is_ok();
    stages.runs = runs;
    ok
}

/// Pixels of the first `n_gamuts` gamuts' candidates inside `win` (below 2^28).
fn window_pixels(classified: &Classified<'_>, win: &Window, n_gamuts: usize) -> u64 {
    let mut n = 0u64;
    for g in 0..n_gamuts {
        if let Some(runs) = classified.candidates(g) {
            win.for_each_run(runs, |_, r| {
                n = n.saturating_add(u64::from(r.x1.saturating_sub(r.x0)));
            });
        }
    }
    n
}
