//! Re-cuts at stricter saturation floors: blur and haze bridge neighbouring
//! markers with pixels that are less saturated than the markers, and a stricter
//! floor separates them again; and at saturation ceilings, for ground of the
//! markers' hue that is more saturated than they are. Re-cutting reuses the pass's candidate runs, so a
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
    // Re-cutting parts blobs too large for markers: with none in the base cut
    // (the stages' blobs may be another window's by now) it cannot help.
    if !floors.every && !floors.base_big {
        return None;
    }
    let win = &area.win;
    // A floor that removes none of the candidates' pixels inside the window is
    // not labelled and matched again.
    let window_px = area.pixels;
    let mut pixels = area.pixels;
    for &s_min in floors.list.iter().filter(|&&s| s > base) {
        let now = charged_cut(stages, classified, &area, budget, |c, g, runs| {
            c.cut(g, s_min, win, runs);
        })?;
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

/// Saturation ceilings (1/255), loosest first. Markers can lie on ground of
/// their own hue that is more saturated than they are (crimson paint on a red
/// flower's petals: saturation 0.85 against 0.99 on a held-out photograph),
/// and a floor then keeps the ground and drops the markers; a ceiling keeps
/// the markers and leaves the ground out. The loosest leaves out only the
/// most saturated ground, with room for a marker's blurred edge.
pub(super) const RETRY_CEILINGS: [u8; 2] = [240, 225];
/// Share of the window's candidates above the loosest ceiling from which the
/// ceilings are tried: a region more saturated than the markers. On the
/// held-out photograph whose markers only a ceiling parted from the petals,
/// 86-89 % were; on the found main-set frame whose hue windows the ceilings
/// had starved, 7 %.
const ABOVE_CEILING_SHARE: f64 = 0.5;

/// Labels and matches again at each of [`RETRY_CEILINGS`] until one gives a
/// detection, while the base cut holds a blob too large to be a marker (as
/// [`stricter_floors`]) and a sample finds at least [`ABOVE_CEILING_SHARE`] of
/// the window's candidates above the loosest ceiling; a ceiling that keeps the
/// same pixels as the one before (or every candidate) is not labelled and
/// matched.
pub(super) fn lower_ceilings(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    area: Area,
    floors: Floors<'_>,
    budget: &mut Budget,
) -> Option<Detection> {
    if !floors.every && !floors.base_big {
        return None;
    }
    let win = &area.win;
    // A region more saturated than the markers is most of the candidates (it
    // is larger than the pattern): a sample tells whether the loosest ceiling
    // would leave most of them out before their saturations are all read (on
    // a found real-photograph frame of the markers' hue that read and the
    // cuts had cost the budget its hue windows needed).
    if !budget.take(area.share_sample_cost()) {
        return None;
    }
    if classified.saturated_share(RETRY_CEILINGS[0], win) < ABOVE_CEILING_SHARE {
        return None;
    }
    let mut pixels = area.pixels;
    for &s_max in &RETRY_CEILINGS {
        let now = charged_cut(stages, classified, &area, budget, |c, g, runs| {
            c.cut_below(g, s_max, win, runs);
        })?;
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

/// Charges one saturation cut of `area` to `budget` and makes it, `cut`
/// filling each gamut's runs: the pixels it kept, or `None` when the budget
/// refuses it. A cut visits the window's candidates, and the first in the
/// window also reads their saturations; the labelling after it is charged
/// by what it kept.
fn charged_cut(
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    area: &Area,
    budget: &mut Budget,
    mut cut: impl FnMut(&mut Classified<'_>, usize, &mut Runs),
) -> Option<u64> {
    let read = if classified.saturations_read(&area.win) {
        0
    } else {
        area.saturation_cost()
    };
    if !budget.take(area.cut_cost().saturating_add(read)) {
        return None;
    }
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    for (g, runs) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
        cut(classified, g, runs);
    }
    Some(stages.runs.iter().map(Runs::pixels).sum::<u64>())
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
