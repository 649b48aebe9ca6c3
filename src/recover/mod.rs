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
use crate::detector::{Setup, Stages};
use crate::predict::Prediction;

/// Recovers a detection from a frame whose first match failed for `miss`, which
/// stays the reason when neither recovery finds the pattern.
pub(crate) fn recover(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    miss: NotFound,
) -> Outcome {
    if let Some(d) = recut::stricter_floors(setup, stages, classified, pred) {
        return Ok(d);
    }
    if let Some(d) = hue::windows(setup, stages, classified, pred) {
        return Ok(d);
    }
    if let Some(d) = relaxed::relaxed(setup, stages, classified, pred) {
        return Ok(d);
    }
    if let Some(d) = blur::merged(setup, stages, classified, pred, miss) {
        return Ok(d);
    }
    Err(miss)
}
