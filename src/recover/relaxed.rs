//! Fewer markers under a tight fit: in a banked turn a wing's edge, or the
//! frame's edge, hides two or three markers at once. Up to [`RELAXED_MISSING`]
//! may then be missing, but only a match whose similarity fit is tight and
//! without a close rival is taken: fewer markers are more easily imitated by
//! clutter, so their shape must speak for them.

// Bounds: f64 and marker counts at most `MAX_MARKERS` only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use super::hue::TIGHT_RESIDUAL_FRACTION;
use super::occlusion::Unresolved;
use super::{marker_sized, Budget};
use crate::blobs::Blob;
use crate::classify::Classified;
use crate::detection::Detection;
use crate::detector::{locate_unless, Setup, Stages};
use crate::frame::Frame;
use crate::matching::{Match, MatchParams};
use crate::pattern::{Pattern, MAX_MARKERS};
use crate::predict::Prediction;
use crate::runs::{Runs, Window};

/// Most markers a relaxed match may miss.
const RELAXED_MISSING: usize = 3;
/// Largest ratio of a relaxed match's cost to its best rival's (the default
/// accepts 0.7).
const RELAXED_AMBIGUITY: f64 = 0.5;
/// Two pattern positions closer than this fraction of the marker size are one.
pub(super) const SAME_POSITION_FRACTION: f64 = 0.25;
/// Two matches read the same markers where each blob's centroid lies within
/// this fraction of the marker side of the other's. On the real-photograph
/// edge frame whose re-cuts read one hidden row's markers eight times, the
/// blobs moved by up to 0.7 px from the first reading (15 px markers, 0.05 of
/// the side) as the floors rose; a tenth of the side allows twice that.
const SAME_READING_FRACTION: f64 = 0.1;

/// Matches the first labelling's blobs within `win` again with up to
/// [`RELAXED_MISSING`] markers missing, under the tight fit and rival limits
/// (see [`on_blobs`]). Tried before the re-cuts: a frame where an edge hid
/// markers and nothing else went wrong needs no re-cut, and on the
/// real-photograph frames whose re-cuts spent the budget over a region of the
/// markers' hue this match had not been reached.
pub(super) fn first_blobs(
    setup: &Setup,
    stages: &mut Stages,
    classified: &Classified<'_>,
    pred: &Prediction,
    win: &Window,
    budget: &mut Budget,
) -> Option<Detection> {
    // Only blobs within the pose error's reach, as every retry (later retries
    // label again, so the list may shrink here).
    stages.blobs.retain(|b| win.meets(b.bbox));
    let params = setup.config.matching;
    on_blobs(
        setup,
        stages,
        classified.frame(),
        |g| classified.candidates(g),
        pred,
        &params,
        Cut::First,
        budget,
    )
}

/// Which labelling the blobs of a relaxed match come from.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Cut {
    /// The frame's first labelling.
    First,
    /// A re-cut at a stricter floor or a narrower hue window.
    Recut,
}

/// Matches the stages' blobs (cut into `runs`) with up to [`RELAXED_MISSING`]
/// markers missing, under `base` made stricter: the tight fit and rival limits.
/// `None` when the configuration wants every marker (`max_missing = 0`) or
/// already allows as many missing, when too few blobs pass the area gate, or
/// when the budget refuses the match. A match that fits the pattern shifted as
/// well is taken only when what hid its markers tells the readings apart, and
/// one of a re-cut's blobs (`cut`) that would fit it but for one marker is
/// refused.
#[allow(clippy::too_many_arguments)]
pub(super) fn on_blobs<'r>(
    setup: &Setup,
    stages: &mut Stages,
    frame: &Frame,
    runs: impl Fn(usize) -> Option<&'r Runs>,
    pred: &Prediction,
    base: &MatchParams,
    cut: Cut,
    budget: &mut Budget,
) -> Option<Detection> {
    let config = &setup.config;
    let mut params = *base;
    let n = config.pattern.len();
    let most = RELAXED_MISSING.min(n.saturating_sub(3));
    if params.max_missing == 0 || most <= params.max_missing {
        return None;
    }
    params.max_missing = most;
    params.max_residual_fraction = params.max_residual_fraction.min(TIGHT_RESIDUAL_FRACTION);
    params.max_ambiguity = params.max_ambiguity.min(RELAXED_AMBIGUITY);
    // Too few marker-sized blobs for even a relaxed match: nothing to pay for.
    let side = pred.side_px();
    if marker_sized(&stages.blobs, side, &params).saturating_add(most) < n {
        return None;
    }
    if !budget.take_matching(&stages.blobs, side, &params, n, 1, true) {
        return None;
    }
    // A hidden row's reading whose evidence the occlusion test found
    // undecided is not refined and tested again where a later re-cut's match
    // puts the same markers at the same places: that evidence is read from
    // the frame's pixels about the markers, not from the cut, and would be
    // found again. On a real-photograph edge frame the re-cuts read one such
    // reading eight times (the RCM within 0.02 px of the first), each read
    // costing about 0.8 M instructions, far past what the budget charges for
    // a match (which stays charged: only the time is saved).
    let undecided = stages.undecided;
    let mut reading = Reading::default();
    let d = locate_unless(setup, stages, frame, runs, pred, &params, |m, blobs| {
        reading = Reading::of(m, blobs);
        undecided.is_some_and(|u| u.same_as(&reading, SAME_READING_FRACTION * side))
    })
    .ok()?;
    let gamut_of = &setup.given_gamut;
    match least_off_shift(&setup.steps, &d) {
        // A hidden row: which reading is right, the frame's edge or an
        // occluder's edge may tell (see `occlusion`).
        0 => {
            let resolved = super::occlusion::resolve(
                frame,
                &stages.blobs,
                &config.pattern,
                gamut_of,
                &config.intrinsics,
                side,
                &params,
                &d,
            );
            // Only an undecided reading of every marker the match found: a
            // blob over a hidden place may be parted by a later re-cut, and a
            // marker the refinement dropped may be kept there.
            if resolved == Err(Unresolved::Undecided) && d.markers_matched == reading.seen() {
                stages.undecided = Some(reading);
            }
            resolved.ok()
        }
        // Every marker but one fits the pattern moved by a step as well: the
        // reading rests on that one blob. A re-cut leaves fragments of what
        // the markers merged with, and one where the shifted reading's hidden
        // row lies would make a wrong reading (in a 384x288 window of a
        // real-photograph edge scene a fragment of a brown region once stood
        // in for a marker and put the RCM a pitch off, 7 markers at a 0.35 px
        // fit): that blob must look like the cut's other markers. Refusing
        // every such reading cost 10 of the 2800 real-photograph scenes (hue
        // photographs whose re-cut parted all but two markers from what they
        // had merged with) and kept no wrong one out. The first labelling's
        // blobs are the frame's own, and such readings of them were right on
        // the real-photograph edge set (five of five).
        1 if cut == Cut::Recut => {
            deciders_marker_like(&setup.steps, &d, &stages.blobs, side).then_some(d)
        }
        _ => Some(d),
    }
}

/// Where a match put each marker (canonical order): its blob's centroid,
/// before refinement; `None` where missing.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Reading {
    at: [Option<[f64; 2]>; MAX_MARKERS],
}

impl Reading {
    /// The centroids of `m`'s blobs (indices into `blobs`).
    fn of(m: &Match, blobs: &[Blob]) -> Self {
        let mut at = [None; MAX_MARKERS];
        for (slot, b) in at.iter_mut().zip(&m.blob) {
            *slot = b.and_then(|i| blobs.get(i as usize)).map(|b| b.centroid);
        }
        Self { at }
    }

    /// How many markers it saw.
    fn seen(&self) -> usize {
        self.at.iter().flatten().count()
    }

    /// Whether `other` saw the same markers, each within `tol_px` of here.
    fn same_as(&self, other: &Reading, tol_px: f64) -> bool {
        self.at.iter().zip(&other.at).all(|(a, b)| match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]) <= tol_px,
            _ => false,
        })
    }
}

/// Whether the markers `d` saw are shift-ambiguous: [`least_off_shift`] is 0.
#[cfg(test)]
fn shift_ambiguous(pattern: &Pattern, gamut_of: &[u8], d: &Detection) -> bool {
    least_off_shift(&Steps::new(pattern, gamut_of), d) == 0
}

/// How many of the markers `d` saw, at the fewest, miss a marker of their own
/// colour when all are moved by one step between two markers of the pattern;
/// `usize::MAX` for a pattern without two markers. At 0 the same blobs fit the
/// pattern shifted by that step as well as here, and which marker is the RCM
/// cannot be told from them (a wing edge along a row of the grid hides the
/// whole row, and the two rows left fit either way): `occlusion::resolve` then
/// looks for what hid the markers. At 1 the reading rests on one blob (see
/// [`deciding_markers`]). A marker only lands on one of its own colour
/// (`gamut_of`, each marker's gamut in the pattern's order): colours tell the
/// readings apart where they differ. With at most one marker missing a grid has
/// no such step; with more it may.
pub(super) fn least_off_shift(steps: &Steps, d: &Detection) -> usize {
    let mut least = usize::MAX;
    steps.for_each(d, |off, _| least = least.min(off));
    least
}

/// The markers `d` saw that are, each, the only one to miss a marker of its
/// own colour under some step of the pattern (see [`least_off_shift`]): the
/// blobs a reading rests on, `true` at their index in the pattern's order.
fn deciding_markers(steps: &Steps, d: &Detection) -> [bool; MAX_MARKERS] {
    let mut deciding = [false; MAX_MARKERS];
    steps.for_each(d, |off, last| {
        if let (1, Some(slot)) = (off, last.and_then(|i| deciding.get_mut(i))) {
            *slot = true;
        }
    });
    deciding
}

/// For every step between two markers of a pattern (from one marker to
/// another, each ordered pair once), the markers that land on a marker of
/// their own colour when moved by it, as a mask (bit k: marker k in the
/// pattern's order): what [`least_off_shift`] and [`deciding_markers`] ask of
/// every relaxed match that completes, worked out once a detector. Worked out
/// for each match, the 72 steps of a 3×3 grid by 81 marker pairs took about
/// 67,000 instructions a match, 3 % of a real-photograph edge frame whose
/// re-cuts read eight relaxed matches.
#[derive(Debug, Clone, Default)]
pub(crate) struct Steps {
    /// The pattern's marker count: a detection's markers past it are none of
    /// the pattern's.
    n: usize,
    lands: Vec<u32>,
}

impl Steps {
    /// The steps of `pattern` whose markers' colours are `gamut_of` (each
    /// marker's gamut in the pattern's order; a marker past its end has gamut
    /// 0). Markers lie within [`SAME_POSITION_FRACTION`] of the marker size of
    /// where they land.
    pub(crate) fn new(pattern: &Pattern, gamut_of: &[u8]) -> Self {
        let world = pattern.markers();
        let tol = SAME_POSITION_FRACTION * pattern.marker_size_m();
        let gamut = |i: usize| gamut_of.get(i).copied().unwrap_or(0);
        let lands = |p: nalgebra::Vector3<f64>, g: u8| {
            world
                .iter()
                .enumerate()
                .any(|(j, q)| (q - p).norm() <= tol && gamut(j) == g)
        };
        let mut masks = Vec::with_capacity(world.len() * world.len().saturating_sub(1));
        for (i, a) in world.iter().enumerate() {
            for (j, b) in world.iter().enumerate() {
                if i == j {
                    continue;
                }
                let step = b - a;
                let mut mask = 0u32;
                // A pattern has at most MAX_MARKERS (32) markers: a bit each.
                for (k, m) in world.iter().enumerate().take(MAX_MARKERS) {
                    if lands(m + step, gamut(k)) {
                        mask |= 1 << k;
                    }
                }
                masks.push(mask);
            }
        }
        Self {
            n: world.len(),
            lands: masks,
        }
    }

    /// Calls `each` for every step with how many of the markers `d` saw miss
    /// a marker of their own colour when moved by it, and the index of the
    /// last of those.
    fn for_each(&self, d: &Detection, mut each: impl FnMut(usize, Option<usize>)) {
        let mut seen = 0u32;
        for (k, px) in d
            .markers_px()
            .iter()
            .enumerate()
            .take(self.n.min(MAX_MARKERS))
        {
            if px.is_some() {
                seen |= 1 << k;
            }
        }
        for &lands in &self.lands {
            let off = seen & !lands;
            let last = off.checked_ilog2().map(|k| k as usize);
            each(off.count_ones() as usize, last);
        }
    }
}

/// Largest ratio, either way, of the area of a blob a reading rests on to the
/// median area of the other markers' blobs in the same cut. Blur and a cut's
/// floor change every marker's blob alike; on the real-photograph sets such a
/// blob of a right reading was 0.79-2.0 times its peers, and 2.6 in one
/// blurred frame.
const DECIDING_AREA_RATIO: f64 = 3.0;
/// Largest compactness (see [`compactness`]) of a blob a reading rests on: a
/// square is 1.0 and a blur streak up to about three sides long stays below
/// 1.6 (an L × w rectangle scores (L² + w²) / (2·L·w)), while a ragged or
/// thin fragment of a region scores more (on the real-photograph sets right
/// readings' blobs scored 0.98-1.39).
const DECIDING_COMPACTNESS: f64 = 1.6;

/// A blob's second moments against those of a square of its area: the trace
/// of its spread over area / 6, 1.0 for a square of any orientation, more the
/// more its pixels spread (elongated, ragged or hollow). NaN for an empty blob.
fn compactness(b: &Blob) -> f64 {
    let [sxx, syy, _] = b.spread;
    (sxx + syy) * 6.0 / f64::from(b.area)
}

/// Whether every blob a reading of a re-cut's blobs rests on (see
/// [`deciding_markers`]) looks like a marker of the same cut: its area within
/// [`DECIDING_AREA_RATIO`] of the other seen markers' (their median) and its
/// pixels as compact as a marker's, blurred or not ([`DECIDING_COMPACTNESS`]).
/// A fragment of what the markers merged with, which a stricter floor or a
/// narrower hue window cut apart, must then have a marker's size and shape as
/// well as a marker's place. A seen marker without its blob (see [`blob_at`])
/// refuses the reading.
fn deciders_marker_like(steps: &Steps, d: &Detection, blobs: &[Blob], side_px: f64) -> bool {
    let deciding = deciding_markers(steps, d);
    let mut peer_areas = [0u32; MAX_MARKERS];
    let mut deciders = [None; MAX_MARKERS];
    let (mut n_peers, mut n_deciders) = (0, 0);
    for (px, &dec) in d.markers_px().iter().zip(&deciding) {
        let Some(p) = px else { continue };
        let Some(b) = blob_at(blobs, *p, side_px) else {
            return false;
        };
        if dec {
            if let Some(slot) = deciders.get_mut(n_deciders) {
                *slot = Some(b);
                n_deciders += 1;
            }
        } else if let Some(slot) = peer_areas.get_mut(n_peers) {
            *slot = b.area;
            n_peers += 1;
        }
    }
    let peers = peer_areas.get_mut(..n_peers).unwrap_or(&mut []);
    if peers.is_empty() {
        return false;
    }
    peers.sort_unstable();
    let median = f64::from(peers.get(n_peers / 2).copied().unwrap_or(0));
    deciders.iter().flatten().all(|b| {
        let ratio = f64::from(b.area) / median;
        // A NaN (an empty blob or peer) compares false: refused.
        (1.0 / DECIDING_AREA_RATIO..=DECIDING_AREA_RATIO).contains(&ratio)
            && compactness(b) <= DECIDING_COMPACTNESS
    })
}

/// The blob of a matched marker whose refined centre is `p`: the one whose
/// centroid lies nearest (refining moves a centre by at most a tenth of a
/// side), `None` when none lies within `side_px`.
fn blob_at(blobs: &[Blob], p: [f64; 2], side_px: f64) -> Option<&Blob> {
    let dist = |b: &&Blob| (b.centroid[0] - p[0]).hypot(b.centroid[1] - p[1]);
    let b = blobs.iter().min_by(|a, b| dist(a).total_cmp(&dist(b)))?;
    // A NaN distance (a degenerate centre) compares false: none.
    let near = dist(&b) <= side_px;
    near.then_some(b)
}

/// Median anisotropy (see [`anisotropy`]) of a match's blobs above which its
/// markers are taken for blur streaks. On the real-photograph sets the relaxed
/// matches kept in the edge set (sharp markers, an edge hiding a row) had a
/// median of 0.015-0.16 and those of the motion-blur set 0.22-0.79.
const STREAK_ANISOTROPY: f64 = 0.2;

/// How elongated a blob's pixels are: the difference of its spread's principal
/// variances over their sum, 0 for a square (or a disc), 1 for a line; NaN for
/// a blob without spread.
fn anisotropy(b: &Blob) -> f64 {
    let [sxx, syy, sxy] = b.spread;
    ((sxx - syy).powi(2) + 4.0 * sxy * sxy).sqrt() / (sxx + syy)
}

/// Whether the marker-scale blobs meeting `win` look like blur streaks: at
/// least [`MIN_STREAK_BLOBS`] of them, the first [`STREAK_SAMPLE`] with a
/// median anisotropy above [`STREAK_ANISOTROPY`], and those elongated that
/// much lying along one direction ([`STREAK_COHERENCE`]). Blobs from a third
/// of a marker's area to [`STREAK_AREAS`] markers count: a streak spreads a
/// marker along the blur. Clutter's blobs are often elongated too, but every
/// way, where motion blur draws every blob out along the same direction. It
/// only orders the retries.
pub(super) fn streaky(blobs: &[Blob], win: &crate::runs::Window, side_px: f64) -> bool {
    let area = side_px * side_px;
    let (lo, hi) = (area / 3.0, area * STREAK_AREAS);
    let mut a = [0.0f64; STREAK_SAMPLE];
    let mut n = 0;
    // The elongated blobs' axes as unit vectors of twice their angle (an axis
    // has no sign), summed, and their count.
    let (mut axes, mut long) = ([0.0f64; 2], 0usize);
    for b in blobs {
        let ar = f64::from(b.area);
        if ar < lo || ar > hi || !win.meets(b.bbox) {
            continue;
        }
        let Some(slot) = a.get_mut(n) else { break };
        *slot = anisotropy(b);
        n += 1;
        let [sxx, syy, sxy] = b.spread;
        let (c, s) = (sxx - syy, 2.0 * sxy);
        let norm = c.hypot(s);
        // A NaN anisotropy compares false.
        if *slot > STREAK_ANISOTROPY && norm > 0.0 {
            axes = [axes[0] + c / norm, axes[1] + s / norm];
            long += 1;
        }
    }
    if n < MIN_STREAK_BLOBS {
        return false;
    }
    let elongated = median_above_streak(a.get_mut(..n).unwrap_or(&mut []));
    // Past the median test at least half the blobs, so at least 2, are long.
    elongated && axes[0].hypot(axes[1]) >= STREAK_COHERENCE * long as f64
}

/// Least length of the mean of the elongated blobs' axes (as unit vectors of
/// twice their angle: 1 when all are parallel, about 1/√n for n lying every
/// way) for [`streaky`]. On the real-photograph sets, the frames without blur
/// whose blobs passed the median test had mostly 0.1-0.3 (three in four below
/// 0.5), the blur set's mostly 0.8-1.0.
const STREAK_COHERENCE: f64 = 0.5;

/// Fewest marker-scale blobs [`streaky`] judges.
const MIN_STREAK_BLOBS: usize = 3;
/// Largest blob [`streaky`] reads, in marker areas: a 15 px marker blurred by
/// R = 0.025 (32 px) covers about 3.1 marker areas.
const STREAK_AREAS: f64 = 6.0;
/// Most blobs [`streaky`] reads: bounds its work and its stack array.
const STREAK_SAMPLE: usize = 64;

/// Whether the markers `d` matched among `blobs` are blur streaks: the median
/// anisotropy of their blobs (see [`blob_at`]) above [`STREAK_ANISOTROPY`].
pub(super) fn streaked(d: &Detection, blobs: &[Blob], side_px: f64) -> bool {
    let mut a = [0.0f64; MAX_MARKERS];
    let mut n = 0;
    for p in d.markers_px().iter().flatten() {
        if let (Some(b), Some(slot)) = (blob_at(blobs, *p, side_px), a.get_mut(n)) {
            *slot = anisotropy(b);
            n += 1;
        }
    }
    median_above_streak(a.get_mut(..n).unwrap_or(&mut []))
}

/// Whether the median of anisotropies `a` (sorted in place) is above
/// [`STREAK_ANISOTROPY`]: none, or a NaN median, compares false.
fn median_above_streak(a: &mut [f64]) -> bool {
    a.sort_unstable_by(f64::total_cmp);
    a.get(a.len() / 2).is_some_and(|&m| m > STREAK_ANISOTROPY)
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

    /// Every step's misses counted marker by marker, as [`Steps`] worked
    /// them out before it kept them: how many of the seen markers miss one of
    /// their colour, and the last that does, for each step.
    fn misses_by_hand(
        pattern: &Pattern,
        gamut_of: &[u8],
        d: &Detection,
    ) -> Vec<(usize, Option<usize>)> {
        let world = pattern.markers();
        let tol = SAME_POSITION_FRACTION * pattern.marker_size_m();
        let colour = |i: usize| gamut_of.get(i).copied().unwrap_or(0);
        let mut out = Vec::new();
        for (i, a) in world.iter().enumerate() {
            for (j, b) in world.iter().enumerate() {
                if i == j {
                    continue;
                }
                let (mut off, mut last) = (0, None);
                for (k, px) in d.markers_px().iter().enumerate().take(world.len()) {
                    let moved = world[k] + (b - a);
                    let mut landed = false;
                    for (m, q) in world.iter().enumerate() {
                        landed |= colour(m) == colour(k) && (q - moved).norm() <= tol;
                    }
                    if px.is_some() && !landed {
                        off += 1;
                        last = Some(k);
                    }
                }
                out.push((off, last));
            }
        }
        out
    }

    proptest::proptest! {
        /// Whichever markers are seen and whatever their colours (up to three
        /// gamuts), on the 3×3 grid and on an irregular layout, the table of
        /// steps answers every step as counting marker by marker does.
        #[test]
        fn the_step_table_counts_as_marker_by_marker(
            seen in proptest::collection::vec(proptest::bool::ANY, 9),
            colours in proptest::collection::vec(0u8..3, 9),
            irregular in proptest::bool::ANY,
        ) {
            let pattern = if irregular {
                let markers = [
                    [0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.0, 4.0, 0.0],
                    [3.0, 4.0, 0.0], [9.0, 4.0, 0.0], [0.0, 8.0, 0.0], [6.0, 8.0, 0.0],
                    [3.0, 12.0, 0.0],
                ];
                Pattern::new(&markers, 1.0).unwrap()
            } else {
                Pattern::grid3x3(2.0, 4.0).unwrap()
            };
            let hidden: Vec<usize> = (0..9).filter(|&i| !seen[i]).collect();
            let d = seen_all_but(&pattern, &hidden);
            let steps = Steps::new(&pattern, &colours);
            let mut table = Vec::new();
            steps.for_each(&d, |off, last| table.push((off, last)));
            proptest::prop_assert_eq!(table, misses_by_hand(&pattern, &colours, &d));
        }
    }

    /// Two readings are the same when they saw the same markers, each within
    /// the tolerance of where the other put it; a marker seen in one only, or
    /// moved past the tolerance, makes them differ.
    #[test]
    fn readings_agree_marker_by_marker() {
        let mut a = Reading::default();
        for (i, slot) in a.at.iter_mut().enumerate().take(6) {
            *slot = Some([10.0 * i as f64, 5.0]);
        }
        // Within a tenth of a 15 px marker (1.5 px), as `on_blobs` asks.
        let tol = SAME_READING_FRACTION * 15.0;
        let mut b = a;
        b.at[2] = Some([20.0 + 1.2, 5.0 + 0.9]);
        assert!(a.same_as(&b, tol) && b.same_as(&a, tol));
        b.at[2] = Some([20.0 + 1.2, 5.0 + 1.0]);
        assert!(!a.same_as(&b, tol), "a marker 1.56 px away");
        let mut c = a;
        c.at[7] = Some([70.0, 5.0]);
        assert!(!a.same_as(&c, tol), "a marker seen by one only");
        c.at[7] = None;
        c.at[0] = None;
        assert!(!a.same_as(&c, tol));
        assert!(Reading::default().same_as(&Reading::default(), tol));
    }

    /// The index of the marker of `pattern` at (`x`, `y`).
    fn marker_at(pattern: &Pattern, x: f64, y: f64) -> usize {
        pattern
            .markers()
            .iter()
            .position(|m| m.x == x && m.y == y)
            .unwrap()
    }

    #[test]
    fn a_hidden_row_is_shift_ambiguous_and_scattered_misses_are_not() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let at = |x: f64, y: f64| marker_at(&pattern, x, y);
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

    #[test]
    fn a_reading_that_rests_on_one_marker_is_counted() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let p = 4.0;
        let at = |x: f64, y: f64| marker_at(&pattern, x, y);
        let off = |hidden: &[usize]| {
            least_off_shift(
                &Steps::new(&pattern, &ONE_COLOUR),
                &seen_all_but(&pattern, hidden),
            )
        };
        // A whole row hidden: ambiguous.
        assert_eq!(off(&[at(-p, -p), at(0.0, -p), at(p, -p)]), 0);
        // Two of that row hidden: only its third marker tells the readings
        // apart, so the reading rests on that one blob.
        assert_eq!(off(&[at(-p, -p), at(0.0, -p)]), 1);
        // Nothing hidden: a step moves a whole row or column off the grid.
        assert_eq!(off(&[]), 3);
    }

    /// A square blob of side `a` pixels centred on `c`, spread as a square's
    /// pixels are (a²/12 on each axis).
    fn square(c: [f64; 2], a: f64) -> Blob {
        let h = a / 2.0;
        Blob {
            area: (a * a) as u32,
            bbox: [
                (c[0] - h) as u32,
                (c[1] - h) as u32,
                (c[0] + h) as u32,
                (c[1] + h) as u32,
            ],
            centroid: c,
            spread: [a * a / 12.0, a * a / 12.0, 0.0],
            gamut: 0,
        }
    }

    #[test]
    fn the_blob_a_reading_rests_on_must_look_like_a_marker() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let at = |x: f64, y: f64| marker_at(&pattern, x, y);
        let p = 4.0;
        // Markers 20 px a side, 40 px apart: pattern metres × 10, off 100 px.
        let side = 20.0;
        let px = |m: &nalgebra::Vector3<f64>| [100.0 + 10.0 * m.x, 100.0 + 10.0 * m.y];
        let hidden = [at(-p, -p), at(0.0, -p)];
        let d = seen_all_but(&pattern, &hidden);
        let markers: Vec<Option<[f64; 2]>> = d
            .markers_px()
            .iter()
            .zip(pattern.markers())
            .map(|(s, m)| s.map(|_| px(m)))
            .collect();
        let d = Detection::new([100.0, 100.0], 0.0, 0.0, &markers).unwrap();
        // Only the third marker of the half-hidden row tells the readings apart.
        let deciding = deciding_markers(&Steps::new(&pattern, &ONE_COLOUR), &d);
        let decider = at(p, -p);
        for (i, &dec) in deciding.iter().enumerate().take(pattern.len()) {
            assert_eq!(dec, i == decider, "marker {i}");
        }
        let blobs_with = |decider_blob: Blob| -> Vec<Blob> {
            pattern
                .markers()
                .iter()
                .enumerate()
                .filter(|(i, _)| !hidden.contains(i))
                .map(|(i, m)| {
                    if i == decider {
                        decider_blob
                    } else {
                        square(px(m), side)
                    }
                })
                .collect()
        };
        let steps = Steps::new(&pattern, &ONE_COLOUR);
        let like = |blobs: &[Blob]| deciders_marker_like(&steps, &d, blobs, side);
        let centre = px(&pattern.markers()[decider]);
        assert!(like(&blobs_with(square(centre, side))), "a marker's blob");
        // A blob four times the others' area (two sides a side) is no marker.
        assert!(!like(&blobs_with(square(centre, 2.0 * side))));
        // Nor is a thin sliver of a marker's area: 80 × 5 px, compactness
        // (80² + 5²) / (2·80·5) ≈ 8.
        let mut sliver = square(centre, side);
        sliver.spread = [80.0 * 80.0 / 12.0, 5.0 * 5.0 / 12.0, 0.0];
        assert!(compactness(&sliver) > DECIDING_COMPACTNESS);
        assert!(!like(&blobs_with(sliver)));
        // A blur streak of twice a side's length still is (compactness 1.25).
        let mut streak = square(centre, side);
        streak.area = (2.0 * side * side) as u32;
        streak.spread = [4.0 * side * side / 12.0, side * side / 12.0, 0.0];
        assert!(like(&blobs_with(streak)));
        // No blob within a side of the decider's centre: refused.
        let far = square([centre[0] + 2.0 * side, centre[1]], side);
        assert!(!like(&blobs_with(far)));
    }

    #[test]
    fn streaks_are_told_from_square_markers() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let side = 20.0;
        let px = |m: &nalgebra::Vector3<f64>| [100.0 + 10.0 * m.x, 100.0 + 10.0 * m.y];
        let markers: Vec<Option<[f64; 2]>> =
            pattern.markers().iter().map(|m| Some(px(m))).collect();
        let d = Detection::new([100.0, 100.0], 0.0, 0.0, &markers).unwrap();
        let squares: Vec<Blob> = pattern
            .markers()
            .iter()
            .map(|m| square(px(m), side))
            .collect();
        assert!(!streaked(&d, &squares, side));
        // Streaks twice a side long, along a diagonal: anisotropy 0.6.
        let streaks: Vec<Blob> = squares
            .iter()
            .map(|b| Blob {
                spread: [
                    2.5 * side * side / 12.0,
                    2.5 * side * side / 12.0,
                    1.5 * side * side / 12.0,
                ],
                ..*b
            })
            .collect();
        assert!((anisotropy(&streaks[0]) - 0.6).abs() < 1e-12);
        assert!(streaked(&d, &streaks, side));
        // Without the blobs nothing is taken for a streak.
        assert!(!streaked(&d, &[], side));
    }

    /// The first labelling is read as streaked only from enough marker-scale
    /// blobs, most of them elongated, meeting the window.
    #[test]
    fn streaks_are_read_from_enough_elongated_marker_scale_blobs() {
        let side = 15.0;
        let win = crate::runs::Window {
            x0: 0,
            y0: 0,
            x1: 400,
            y1: 400,
        };
        // A streak: a marker drawn out to 2.5 sides along a diagonal.
        let streak = |c: [f64; 2]| Blob {
            area: (2.5 * side * side) as u32,
            spread: [
                3.0 * side * side / 12.0,
                3.0 * side * side / 12.0,
                2.0 * side * side / 12.0,
            ],
            ..square(c, side)
        };
        let at = |i: usize| [50.0 + 40.0 * i as f64, 100.0];
        let streaks: Vec<Blob> = (0..5).map(|i| streak(at(i))).collect();
        let squares: Vec<Blob> = (0..5).map(|i| square(at(i), side)).collect();
        assert!(streaky(&streaks, &win, side));
        assert!(!streaky(&squares, &win, side));
        // Streaks as long, but lying every way (along both diagonals, a row
        // and a column, as clutter's elongated blobs do), are not blur's; the
        // same all along a row are.
        let s2 = side * side / 12.0;
        let lying = |c: [f64; 2], spread: [f64; 3]| Blob {
            spread,
            ..streak(c)
        };
        let every_way: Vec<Blob> = [
            [3.0 * s2, 3.0 * s2, 2.0 * s2],
            [3.0 * s2, 3.0 * s2, -2.0 * s2],
            [5.0 * s2, s2, 0.0],
            [s2, 5.0 * s2, 0.0],
            [3.0 * s2, 3.0 * s2, 2.0 * s2],
        ]
        .into_iter()
        .enumerate()
        .map(|(i, sp)| lying(at(i), sp))
        .collect();
        assert!(!streaky(&every_way, &win, side));
        let along_rows: Vec<Blob> = (0..5).map(|i| lying(at(i), [5.0 * s2, s2, 0.0])).collect();
        assert!(streaky(&along_rows, &win, side));
        // Three streaks of five blobs: the median is a streak's.
        let mixed: Vec<Blob> = (0..5)
            .map(|i| {
                if i < 3 {
                    streak(at(i))
                } else {
                    square(at(i), side)
                }
            })
            .collect();
        assert!(streaky(&mixed, &win, side));
        // Too few to judge.
        assert!(!streaky(&streaks[..MIN_STREAK_BLOBS - 1], &win, side));
        // Fragments far below a marker's area, regions far above it, and
        // streaks outside the window do not count.
        let tiny: Vec<Blob> = (0..5)
            .map(|i| Blob {
                area: (side * side / 4.0) as u32,
                ..streak(at(i))
            })
            .collect();
        assert!(!streaky(&tiny, &win, side));
        let huge: Vec<Blob> = (0..5)
            .map(|i| Blob {
                area: (side * side * (STREAK_AREAS + 1.0)) as u32,
                ..streak(at(i))
            })
            .collect();
        assert!(!streaky(&huge, &win, side));
        let away = crate::runs::Window {
            x0: 0,
            y0: 300,
            x1: 400,
            y1: 400,
        };
        assert!(!streaky(&streaks, &away, side));
    }
}
