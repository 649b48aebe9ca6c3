//! Re-cuts at stricter saturation floors: blur and haze bridge neighbouring
//! markers with pixels that are less saturated than the markers, and a stricter
//! floor separates them again. Re-cutting reuses the pass's candidate runs, so a
//! retry costs no pass over the frame.

use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{label, locate, Setup, Stages};
use crate::predict::Prediction;
use crate::runs::{Runs, Window};

/// Saturation floors (1/255) tried, in order, above the gamuts' own.
const RETRY_SATURATIONS: [u8; 8] = [115, 125, 135, 145, 155, 165, 180, 200];

/// Labels and matches again at each stricter floor until one gives a detection;
/// `pixels` are the candidates' pixels inside `win`.
///
/// Re-cutting can only help while some blob is too large to be a marker (markers
/// bridged together), and a floor that removes no pixel is not labelled and
/// matched again. Both keep adversarial frames (all red, colour noise) from paying
/// for every retry.
///
/// The first rule looks at every blob of the pass, so on a whole frame a large
/// object anywhere keeps the retries going. A window holds only the blobs near
/// the pattern: with `every_floor` (tracking's window, whose few pixels make a
/// retry cheap) the rule is not applied, so that the window reaches the floors
/// the whole frame reached.
pub(super) fn stricter_floors(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    win: &Window,
    pixels: u64,
    every_floor: bool,
) -> Option<Detection> {
    let base = base_saturation(setup);
    let side_px = pred.side_px();
    let amax = side_px * side_px * setup.config.matching.area_ratio.1;
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    // Only blobs that reach into the window are the retries' business.
    let big = |stages: &Stages| {
        stages
            .blobs
            .iter()
            .any(|b| f64::from(b.area) > amax && win.meets(b.bbox))
    };
    // A floor that removes none of the candidates' pixels inside the window is
    // not labelled and matched again.
    let mut pixels = pixels;
    for &s_min in RETRY_SATURATIONS.iter().filter(|&&s| s > base) {
        if !every_floor && !big(stages) {
            break;
        }
        for (g, runs) in stages.runs.iter_mut().enumerate().take(n_gamuts) {
            classified.cut(g, s_min, win, runs);
        }
        let now = stages.runs.iter().map(Runs::pixels).sum::<u64>();
        if now == pixels {
            continue;
        }
        pixels = now;
        // The cut runs move out while the stages label and match them.
        let runs = core::mem::take(&mut stages.runs);
        let found = match label(setup, stages, n_gamuts, |g| runs.get(g)) {
            Ok(()) => Some(locate(setup, stages, classified.frame(), |g| runs.get(g), pred).ok()),
            Err(_) => None,
        };
        stages.runs = runs;
        match found {
            None => break,
            Some(Some(d)) => return Some(d),
            Some(None) => {}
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
