//! Hue windows: a marker that touches a region of similar hue (an orange-red
//! object, red-brown soil, skin) merges with it, and no saturation floor parts
//! them when the region is as saturated as the marker. A window a third of the
//! gamut's hue range, slid across it, keeps the markers and leaves most of the
//! region out (see `classify::hue`).

use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{Setup, Stages};
use crate::predict::Prediction;

use super::{label_base, label_cut, Area, Budget, Relax};

/// Width of a hue window, in 1/254 of the gamut's hue range: a third of
/// it (about 13° of the red preset's 40°), wider than a marker's own hue spread
/// under noise and JPEG (a few degrees), narrower than the gap to an orange-red
/// region.
const HUE_WINDOW: u8 = 85;
/// First code of each window: they overlap by half a window, so a marker's hue
/// spread falls wholly inside one of them. The middle ones first: markers of the
/// gamut's own colour sit near its middle, and on the photograph sets every
/// pattern a hue window found was found in one of those three.
const HUE_STARTS: [u8; 5] = [42, 85, 127, 0, 169];

/// Largest RMS fit residual of a match found in a hue window, as a fraction of the
/// marker side (the default accepts 0.15; a true pattern cut out of a merged
/// region fits to a few hundredths). Streaks of motion blur cut into pieces fit
/// loosely, and the blur-merged search after this handles them better.
pub(super) const TIGHT_RESIDUAL_FRACTION: f64 = 0.08;

/// What is known of the base cut of a window: whether it holds a blob too large
/// to be a marker.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Big {
    /// It does (the first labelling's blob of that size lies wholly inside).
    Known,
    /// It may: the window's base cut is labelled to find out.
    Maybe,
    /// It does not (no such blob even meets the window).
    No,
}

/// Labels and matches each hue window of the candidates, while the candidates
/// hold a blob too large to be a marker (otherwise nothing is merged, and a
/// narrower hue only takes marker pixels away); `big` says what is known of
/// that.
pub(super) fn windows(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    area: Area,
    big: Big,
    budget: &mut Budget,
) -> Option<Detection> {
    let win = &area.win;
    let side_px = pred.side_px();
    let mut params = setup.config.matching;
    let amax = side_px * side_px * params.area_ratio.1;
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    // A window of the base cut holds no blob larger than the base cut's own: with
    // none too large for a marker there, nothing is merged.
    match big {
        Big::No => return None,
        Big::Known => {}
        Big::Maybe => {
            // The re-cuts labelled last; the candidates' own blobs decide.
            let cost = area.base_cost();
            if !budget.take(cost) || !label_base(setup, stages, classified, win) {
                return None;
            }
            if !stages.blobs.iter().any(|b| f64::from(b.area) > amax) {
                return None;
            }
        }
    }
    params.max_residual_fraction = params.max_residual_fraction.min(TIGHT_RESIDUAL_FRACTION);
    for (i, &start) in HUE_STARTS.iter().enumerate() {
        // A cut visits the window's candidates (the first also reads their
        // hues); the labelling then visits what it kept.
        let read = if i == 0 { area.hue_cost() } else { 0 };
        if !budget.take(area.cut_cost().saturating_add(read)) {
            return None;
        }
        let window = (start, start.saturating_add(HUE_WINDOW));
        for (g, runs) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
            classified.cut_hue(g, window, win, runs);
        }
        if let Some(Ok(d)) = label_cut(
            setup,
            stages,
            classified,
            pred,
            &params,
            Relax::Keep,
            budget,
        )? {
            return Some(d);
        }
    }
    None
}
