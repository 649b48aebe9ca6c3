//! Fewer markers under a tight fit: in a banked turn a wing's edge, or the
//! frame's edge, hides two or three markers at once. Up to [`RELAXED_MISSING`]
//! may then be missing, but only a match whose similarity fit is tight and
//! without a close rival is taken: fewer markers are more easily imitated by
//! clutter, so their shape must speak for them.

// Bounds: f64 and marker counts at most `MAX_MARKERS` only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use super::hue::TIGHT_RESIDUAL_FRACTION;
use super::{label_base, Area, Budget};
use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{locate_with, Setup, Stages};
use crate::pattern::Pattern;
use crate::predict::Prediction;

/// Most markers a relaxed match may miss.
const RELAXED_MISSING: usize = 3;
/// Largest ratio of a relaxed match's cost to its best rival's (the default
/// accepts 0.7).
const RELAXED_AMBIGUITY: f64 = 0.5;
/// Two pattern positions closer than this fraction of the marker size are one.
pub(super) const SAME_POSITION_FRACTION: f64 = 0.25;

/// Matches the candidates again with up to [`RELAXED_MISSING`] markers missing,
/// under the tight fit and rival limits. Not tried when the configuration wants
/// every marker (`max_missing = 0`) or already allows as many missing. A match
/// that fits the pattern shifted as well is taken only when what hid its
/// markers tells the readings apart.
pub(super) fn relaxed(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    area: Area,
    budget: &mut Budget,
) -> Option<Detection> {
    let config = &setup.config;
    let mut params = config.matching;
    let n = config.pattern.len();
    let most = RELAXED_MISSING.min(n.saturating_sub(3));
    if params.max_missing == 0 || most <= params.max_missing {
        return None;
    }
    let cost = area.base_cost();
    if !budget.take(cost) || !label_base(setup, stages, classified, &area.win) {
        return None;
    }
    params.max_missing = most;
    params.max_residual_fraction = params.max_residual_fraction.min(TIGHT_RESIDUAL_FRACTION);
    params.max_ambiguity = params.max_ambiguity.min(RELAXED_AMBIGUITY);
    if !budget.take_matching(&stages.blobs, pred.side_px(), &params, n, 1, true) {
        return None;
    }
    let frame = classified.frame();
    let runs = core::mem::take(&mut stages.runs);
    let found = locate_with(setup, stages, frame, |g| runs.get(g), pred, &params);
    stages.runs = runs;
    let d = found.ok()?;
    let gamut_of = &setup.given_gamut;
    if !shift_ambiguous(&config.pattern, gamut_of, &d) {
        return Some(d);
    }
    // A hidden row: which reading is right, the frame's edge or an occluder's
    // edge may tell (see `occlusion`).
    super::occlusion::resolve(
        frame,
        &stages.blobs,
        &config.pattern,
        gamut_of,
        &config.intrinsics,
        pred.side_px(),
        &params,
        &d,
    )
}

/// Whether the markers `d` saw, each moved by the step between two markers of
/// the pattern, would all land on markers again: then the same blobs fit the
/// pattern shifted by that step as well as here, and which marker is the RCM
/// cannot be told (a wing edge along a row of the grid hides the whole row, and
/// the two rows left fit either way). A marker only lands on one of its own
/// colour (`gamut_of`, each marker's gamut in the pattern's order): colours
/// tell the readings apart where they differ. With at most one marker missing
/// a grid has no such step; with more it may. `occlusion::resolve` then looks
/// for what hid the markers.
pub(super) fn shift_ambiguous(pattern: &Pattern, gamut_of: &[u8], d: &Detection) -> bool {
    let world = pattern.markers();
    let tol = SAME_POSITION_FRACTION * pattern.marker_size_m();
    let gamut = |i: usize| gamut_of.get(i).copied().unwrap_or(0);
    let lands = |p: nalgebra::Vector3<f64>, g: u8| {
        world
            .iter()
            .enumerate()
            .any(|(j, q)| (q - p).norm() <= tol && gamut(j) == g)
    };
    let seen = || {
        d.markers_px()
            .iter()
            .zip(world)
            .enumerate()
            .filter_map(|(i, (px, m))| px.map(|_| (m, gamut(i))))
    };
    world.iter().enumerate().any(|(i, a)| {
        world.iter().enumerate().any(|(j, b)| {
            let step = b - a;
            i != j && seen().all(|(m, g)| lands(m + step, g))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every marker of one gamut.
    const ONE_COLOUR: [u8; 9] = [0; 9];

    /// A detection that saw the markers of `pattern` not in `hidden` (pixels are
    /// the pattern's own coordinates: only which markers were seen matters).
    fn seen_all_but(pattern: &Pattern, hidden: &[usize]) -> Detection {
        let px: Vec<Option<[f64; 2]>> = pattern
            .markers()
            .iter()
            .enumerate()
            .map(|(i, m)| (!hidden.contains(&i)).then_some([m.x, m.y]))
            .collect();
        Detection::new([0.0, 0.0], 0.0, 0.0, &px).unwrap()
    }

    #[test]
    fn a_hidden_row_is_shift_ambiguous_and_scattered_misses_are_not() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let at = |x: f64, y: f64| {
            pattern
                .markers()
                .iter()
                .position(|m| m.x == x && m.y == y)
                .unwrap()
        };
        let p = 4.0;
        // Whether the markers not in `hidden` (of colours `colours`) fit a step.
        let ambiguous = |colours: &[u8], hidden: &[usize]| {
            shift_ambiguous(&pattern, colours, &seen_all_but(&pattern, hidden))
        };
        // The row y = -p hidden: the two rows left fit the pattern moved by one
        // pitch as well, so which of them holds the RCM is unknowable.
        let row = [at(-p, -p), at(0.0, -p), at(p, -p)];
        assert!(ambiguous(&ONE_COLOUR, &row));
        // So is a hidden column.
        let column = [at(p, -p), at(p, 0.0), at(p, p)];
        assert!(ambiguous(&ONE_COLOUR, &column));
        // Nothing hidden, one hidden, or three hidden that leave every row and
        // column of the grid seen: every step moves some marker off the grid.
        assert!(!ambiguous(&ONE_COLOUR, &[]));
        assert!(!ambiguous(&ONE_COLOUR, &[row[0]]));
        let scattered = [at(-p, -p), at(p, 0.0), at(0.0, p)];
        assert!(!ambiguous(&ONE_COLOUR, &scattered));
        // Two of a row hidden with the corner opposite: the markers left still
        // span the grid, no step fits.
        let two = [at(-p, -p), at(0.0, -p), at(p, p)];
        assert!(!ambiguous(&ONE_COLOUR, &two));
        // Markers of two colours, the middle column green: a hidden row still
        // leaves the rows fitting a step down, but a hidden column leaves the
        // green markers landing on red places, which tells the readings apart.
        let mut colours = ONE_COLOUR;
        for i in [at(0.0, -p), at(0.0, 0.0), at(0.0, p)] {
            colours[i] = 1;
        }
        assert!(ambiguous(&colours, &row));
        assert!(!ambiguous(&colours, &column));
    }
}
