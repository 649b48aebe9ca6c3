//! Re-cuts at stricter saturation floors: blur and haze bridge neighbouring
//! markers with pixels that are less saturated than the markers, and a stricter
//! floor separates them again. Re-cutting reuses the pass's candidate runs, so a
//! retry costs no pass over the frame.

use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{Setup, Stages};
use crate::predict::Prediction;
use crate::runs::Runs;

use super::{label_cut, Area, Budget, Relax};

/// Saturation floors (1/255) above the gamuts' own, strictest first: the
/// strictest keeps only the markers' own saturated core, which is what most often
/// parts them from what they merged with, so it is tried before the retries
/// spend their budget on the looser ones.
pub(super) const RETRY_SATURATIONS: [u8; 8] = [200, 180, 165, 155, 145, 135, 125, 115];

/// Which floors a call tries.
#[derive(Clone, Copy)]
pub(super) struct Floors<'a> {
    /// The floors, in order (a part of [`RETRY_SATURATIONS`]).
    pub(super) list: &'a [u8],
    /// Whether the base cut held a blob too large for a marker.
    pub(super) base_big: bool,
    /// Try them even without such a blob (tracking's window, whose few pixels
    /// make a retry cheap, so that the window reaches the floors the whole frame
    /// reached).
    pub(super) every: bool,
}

/// Labels and matches again at each of `floors` until one gives a detection;
/// `area.pixels` are the candidates' pixels inside `area.win`.
///
/// Re-cutting can only help while some blob is too large to be a marker (markers
/// bridged together), and a floor that keeps the same pixels as the one before
/// (the cuts are nested, so the same count) is not labelled and matched again,
/// and one that keeps every candidate ends the floors. With the budget, that
/// keeps adversarial frames (all red, colour noise) from paying for every retry.
pub(super) fn stricter_floors(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    area: Area,
    floors: Floors<'_>,
    budget: &mut Budget,
) -> Option<Detection> {
    let base = base_saturation(setup);
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    // Re-cutting parts blobs too large for markers: with none in the base cut
    // (the stages' blobs may be another window's by now) it cannot help.
    if !floors.every && !floors.base_big {
        return None;
    }
    let win = &area.win;
    // A floor that removes none of the candidates' pixels inside the window is
    // not labelled and matched again.
    let window_px = area.pixels;
    let first_floor = RETRY_SATURATIONS
        .iter()
        .copied()
        .find(|&s| s > base)
        .unwrap_or(0);
    let mut pixels = area.pixels;
    for &s_min in floors.list.iter().filter(|&&s| s > base) {
        // A cut visits the window's candidates (the first also reads their
        // saturations); the labelling then visits what it kept.
        let read = if s_min == first_floor {
            area.saturation_cost()
        } else {
            0
        };
        if !budget.take(area.cut_cost().saturating_add(read)) {
            return None;
        }
        for (g, runs) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
            classified.cut(g, s_min, win, runs);
        }
        let now = stages.runs.iter().map(Runs::pixels).sum::<u64>();
        // Every candidate kept: so would every looser floor (the cuts are nested).
        if now == window_px {
            break;
        }
        if now == pixels {
            continue;
        }
        pixels = now;
        let params = &setup.config.matching;
        match label_cut(setup, stages, classified, pred, params, Relax::Keep, budget)? {
            None => break,
            Some(Ok(d)) => return Some(d),
            Some(Err(_)) => {}
        }
    }
    None
}

/// Lowest saturation floor of the gamuts, in 1/255.
fn base_saturation(setup: &Setup) -> u8 {
    let s = setup
        .gamuts
        .iter()
        .map(|g| g.saturation().0)
        .fold(1.0, f64::min);
    (s * 255.0).floor().clamp(0.0, 255.0) as u8
}
