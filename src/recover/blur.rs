//! The last resort: when too few marker-sized blobs (or no match) were left,
//! motion blur may have merged the markers into streaks; look for the whole
//! pattern as one blur-merged group (see `streaks`). Only for patterns of one
//! colour.

// Bounds: f64 only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use super::{label_cost, streaks, Budget};
use crate::blobs::Blob;
use crate::classify::Classified;
use crate::detection::{Detection, NotFound};
use crate::detector::{label, Setup, Stages};
use crate::direction;
use crate::pattern::MAX_MARKERS;
use crate::predict::Prediction;
use crate::runs::Window;

/// Largest distance between a blur-merged group's unweighted and
/// colour-weighted centres, in marker sides, for its RCM to be reported. On
/// the real-photograph blur set (R = 0.015-0.025, 15 px markers) the groups
/// whose RCM came out more than 3 px off (counted wrong) had centres 0.6-4.4
/// px apart, those within 3 px mostly under 2 px; 2.5 px (a sixth of the
/// side) keeps the RCM's error within the evaluation's 3 px in all but a few
/// frames.
const MAX_CENTRE_DISAGREEMENT_SIDES: f64 = 2.5 / 15.0;

/// The pattern as one blur-merged group in the pass's candidate runs (those
/// within `scanned`, the part of the frame the pass classified), when the
/// first match failed for `miss` (too few blobs, or no match).
pub(super) fn merged(
    setup: &Setup,
    stages: &mut Stages,
    classified: &Classified<'_>,
    pred: &Prediction,
    miss: NotFound,
    scanned: Window,
    budget: &mut Budget,
) -> Option<Detection> {
    let config = &setup.config;
    if !config.matching.blur_merged
        || setup.gamuts.len() != 1
        || !matches!(
            miss,
            NotFound::TooFewBlobs { .. } | NotFound::NoMatch { .. }
        )
    {
        return None;
    }
    // Labelling the pass's candidates visits their runs; the streak
    // search then visits blobs.
    let frame_runs = classified.candidates(0).map_or(0, |r| r.len() as u64);
    if !budget.take(label_cost(frame_runs)) {
        return None;
    }
    // The re-cuts labelled into the one blob list the detector reserves (memory
    // stays one list, whatever `max_blobs` is), so the candidates' blobs are
    // labelled again.
    label(setup, stages, 1, |g| classified.candidates(g)).ok()?;
    let n = config.pattern.len();
    let k = config.intrinsics;
    let side_px = pred.side_px();
    // All or nothing: a search cut short could miss the rival group that makes
    // a found one ambiguous.
    let visits = streaks::visits(&stages.blobs, 0, side_px);
    if !budget.take(visits) {
        return None;
    }
    let fit = streaks::find(&stages.blobs, 0, pred.pixels(), side_px, scanned, visits)?;
    // The binary centre of mass shifts with the threshold under the streaks'
    // faint ends; weigh the group's pixels by colour strength instead, as for a
    // marker (the group stands in for one blob).
    let group = Blob {
        area: 0,
        bbox: fit.bbox,
        centroid: fit.centre_px,
        spread: [0.0; 3],
        gamut: 0,
    };
    let runs = classified.candidates(0)?;
    let weighted = stages
        .refiner
        .refine(classified.frame(), runs, &group, side_px);
    let rcm_px = [
        fit.rcm_px[0] + weighted[0] - fit.centre_px[0],
        fit.rcm_px[1] + weighted[1] - fit.centre_px[1],
    ];
    // The group's two centres, of its pixels and weighted by their colour,
    // agree when the group holds the pattern's streaks alone; a group that
    // also holds other colour (ground or a board of a hue the blur has mixed
    // towards the markers') shifts them apart, and its RCM is then no better
    // known than their distance.
    let disagreement = (weighted[0] - fit.centre_px[0]).hypot(weighted[1] - fit.centre_px[1]);
    if disagreement.is_nan() || disagreement > MAX_CENTRE_DISAGREEMENT_SIDES * side_px {
        return None;
    }
    // The offset is the prediction's; an RCM it puts off the frame (or a
    // non-finite one) is no detection.
    if !crate::detection::inside_frame(rcm_px, &k) {
        return None;
    }
    // Undistorted before Eq. (7)-(8), as for a matched RCM.
    let (azimuth_deg, elevation_deg) = direction::angles_deg(&k, k.undistort_pixel(rcm_px)?);
    stages.streak_box = Some(fit.bbox);
    Some(Detection {
        rcm_px,
        azimuth_deg,
        elevation_deg,
        markers_matched: 0,
        match_error_px: 0.0,
        rcm_inferred: true,
        residual_px: fit.residual_px,
        ambiguity: 0.0,
        blur_merged: true,
        hidden_row_resolved: false,
        markers: [None; MAX_MARKERS],
        n_markers: n,
    })
}
