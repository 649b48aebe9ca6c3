//! The recovery step, after the paper's four steps found no pattern: first the
//! frame's blobs matched again with more markers allowed missing under a tight
//! fit (see `relaxed`: an edge hid them; taken at once only where no blob too
//! large for a marker could be parted by a re-cut), then the classified pixels
//! re-cut at stricter saturation floors (which separates markers that blur or
//! haze has bridged) and at narrower hue windows (which separates markers from
//! regions of similar hue, see `hue`), first where a partial match puts the
//! pattern, then near every blob too large for a marker within the pose error's
//! reach, each re-cut's blobs matched in full and, failing that, relaxed (the
//! first relaxed match kept until the re-cuts are done, then taken, or after
//! the contrast cut where its markers are blur streaks); then the frame cut
//! again by local contrast in the gamut's colour, for markers that blur mixed
//! with coloured ground (see `contrast`), and last the pattern looked
//! for as one group of streaks that motion blur merged (see `streaks`). Every
//! retry, and before them the frame's first labelling and match, is charged to a
//! work budget (`MatchParams::recovery_budget`) at its measured cost, which
//! bounds the time a frame costs.

mod blur;
mod contrast;
mod hue;
mod occlusion;
mod recut;
mod relaxed;
mod streaks;

use crate::blobs::Blob;
use crate::classify::{Classified, SHARE_SAMPLE_STEP};
use crate::detection::{Detection, NotFound, Outcome};
use crate::detector::{label, locate_with, Setup, Stages};
use crate::matching::MatchParams;
use crate::predict::Prediction;
use crate::runs::Window;

pub(crate) use contrast::Scratch as ContrastScratch;
pub(crate) use relaxed::{Reading, Steps};

/// Candidates per pixel [`Classified::saturated_share`] reads.
const SHARE_SAMPLE_EVERY: u64 = SHARE_SAMPLE_STEP as u64 * SHARE_SAMPLE_STEP as u64;

/// Marker sides added to the margin: a marker's own extent and its blur.
const MARGIN_SIDES: f64 = 2.0;

/// A window of the frame and the candidates' pixels and runs inside it.
#[derive(Clone, Copy)]
pub(super) struct Area {
    pub(super) win: Window,
    pub(super) pixels: u64,
    pub(super) runs: u64,
}

impl Area {
    /// The candidates of the first `n_gamuts` gamuts inside `win`.
    fn of(classified: &Classified<'_>, win: Window, n_gamuts: usize) -> Self {
        let (pixels, runs) = window_pixels(classified, &win, n_gamuts);
        Self { win, pixels, runs }
    }

    /// What a re-cut of the window costs (see [`CUT_PX_PER_VISIT`]).
    pub(super) fn cut_cost(&self) -> u64 {
        (self.pixels / CUT_PX_PER_VISIT)
            .saturating_add(self.runs.saturating_mul(CUT_VISITS_PER_RUN))
    }

    /// What reading the candidates' saturations costs, once a window.
    pub(super) fn saturation_cost(&self) -> u64 {
        self.pixels
            .saturating_mul(SATURATION_VISITS)
            .saturating_add(self.runs.saturating_mul(READ_VISITS_PER_RUN))
    }

    /// What the sample of [`Classified::saturated_share`] costs: one visit
    /// a pixel it reads, at least one.
    pub(super) fn share_sample_cost(&self) -> u64 {
        (self.pixels / SHARE_SAMPLE_EVERY).max(1)
    }

    /// What reading the candidates' hue codes costs, once a window.
    pub(super) fn hue_cost(&self) -> u64 {
        self.pixels
            .saturating_mul(HUE_VISITS)
            .saturating_add(self.runs.saturating_mul(HUE_READ_VISITS_PER_RUN))
    }

    /// What labelling the window's candidates as they are costs (the base cut
    /// of [`label_base`]: the runs clipped and copied, then labelled).
    pub(super) fn base_cost(&self) -> u64 {
        self.runs
            .saturating_mul(COPY_VISITS_PER_RUN)
            .saturating_add(label_cost(self.runs))
    }
}

/// What labelling a re-cut costs, `runs` the runs it kept (see
/// [`LABEL_VISITS_PER_RUN`]).
pub(super) fn label_cost(runs: u64) -> u64 {
    runs.saturating_mul(LABEL_VISITS_PER_RUN)
}

/// The work the retries may still spend, in candidate pixels visited (see
/// [`crate::MatchParams::recovery_budget`]).
pub(crate) struct Budget {
    /// The budget the call began with.
    limit: u64,
    left: u64,
    /// A retry was refused for want of budget.
    refused: bool,
    /// A part of this budget (see [`Budget::part`]) refused a retry: the
    /// retries after it ran, but the search was cut short all the same, and a
    /// frame where nothing is found says so.
    cut_short: bool,
    /// A relaxed match (see `relaxed`) found while blobs too large for markers
    /// were about: taken when the re-cuts find no full match (before the cuts
    /// for blur, or after the contrast cut where its markers are blur
    /// streaks, see [`Kept`]). A re-cut that parts those blobs finds more
    /// markers and places the RCM better (on the real-photograph blur set a
    /// relaxed match of 6-7 markers read first put the RCM up to 1.7 px off
    /// where a re-cut's 9 markers put it within 0.3 px), and a blur streak can
    /// pass for a hidden row. A part made by [`Budget::part`] starts with the
    /// whole's.
    fallback: Option<Kept>,
}

/// A relaxed match kept by [`Budget::keep`], and whether its markers' blobs
/// are blur streaks (see `relaxed::streaked`). A streaked one is taken only
/// after the contrast cut, which reads blurred markers whole: on the
/// real-photograph blur set, taken before it, such matches of 6-7 markers put
/// the RCM 0.22-2.2 px off in 12 scenes where the cut puts it within 0.32 px,
/// and 3.0 px off (a wrong detection) in one where the cut puts it 0.02 px off;
/// in two scenes the cut's reading is the farther (0.032 against 0.010 px, 2.29
/// against 1.47 px). The relaxed
/// matches of the edge set, which the contrast cut cannot find (too many
/// markers hidden) and whose time it would only add to, were not streaked.
#[derive(Clone, Copy)]
struct Kept {
    d: Detection,
    streaked: bool,
}

impl Budget {
    /// The configuration's budget, for one `detect` or `track` call.
    pub(crate) fn new(setup: &Setup) -> Self {
        Self::with_limit(setup.config.matching.recovery_budget)
    }

    /// A budget of `limit`, none of it spent.
    fn with_limit(limit: u64) -> Self {
        Self {
            limit,
            left: limit,
            refused: false,
            cut_short: false,
            fallback: None,
        }
    }

    /// Keeps `d` for when the re-cuts find no full match, unless one is kept
    /// already; `streaked`: its markers' blobs are blur streaks.
    pub(super) fn keep(&mut self, d: Detection, streaked: bool) {
        if self.fallback.is_none() {
            self.fallback = Some(Kept { d, streaked });
        }
    }

    /// Takes the match kept, if any and unless it is streaked and
    /// `streaked_too` is not set.
    fn take_kept(&mut self, streaked_too: bool) -> Option<Detection> {
        match self.fallback {
            Some(k) if streaked_too || !k.streaked => {
                self.fallback = None;
                Some(k.d)
            }
            _ => None,
        }
    }

    /// Spends what `part` (made by [`Budget::part`]) spent, and keeps its
    /// fallback.
    fn absorb(&mut self, part: Budget) {
        self.spend(part.spent());
        self.cut_short |= part.refused || part.cut_short;
        if let Some(k) = part.fallback {
            self.keep(k.d, k.streaked);
        }
    }

    /// A budget of `share` of this one's limit, at most what is left, for
    /// retries that should not spend it all; what it spends is spent here
    /// afterwards with [`Budget::absorb`]. Its refusal is its own: the later
    /// retries still run, and this budget is only marked cut short.
    fn part(&self, share: f64) -> Self {
        let cap = (self.limit as f64 * share.clamp(0.0, 1.0)) as u64;
        Self {
            fallback: self.fallback,
            // Once a retry was refused the retries end, in a part too.
            refused: self.refused,
            ..Self::with_limit(cap.min(self.left))
        }
    }

    /// Runs `retries` on a part of `share` of this budget ([`Budget::part`]),
    /// then takes back what it spent, its refusal and its fallback
    /// ([`Budget::absorb`]).
    fn within_part<T>(&mut self, share: f64, retries: impl FnOnce(&mut Budget) -> T) -> T {
        let mut part = self.part(share);
        let out = retries(&mut part);
        self.absorb(part);
        out
    }

    /// Work spent so far.
    fn spent(&self) -> u64 {
        self.limit.saturating_sub(self.left)
    }

    /// Takes `cost` pixels of work for the next retry; `false` (and the retries
    /// end) when that would overspend.
    pub(super) fn take(&mut self, cost: u64) -> bool {
        if self.refused || cost > self.left {
            self.refused = true;
            return false;
        }
        self.left = self.left.saturating_sub(cost);
        true
    }

    /// Spends `cost` pixel visits of work already done (not refused: the budget
    /// left may fall to nothing, and the next retry is then refused).
    fn spend(&mut self, cost: u64) {
        self.left = self.left.saturating_sub(cost);
    }

    /// Takes the work of matching `blobs` against markers of `side_px` under
    /// `params` with `walks` times the walks of a match a candidate, and, when
    /// `refine` and enough blobs pass the area gate for a match of `markers`
    /// markers, refining the matched markers ([`REFINE_VISITS_PER_PX`] each pixel
    /// of the largest marker blob the gate lets through). Most blobs of a re-cut
    /// are fragments below the gate, which cost little (see
    /// [`crate::matching::MATCH_VISITS_PER_FRAGMENT`]).
    pub(super) fn take_matching(
        &mut self,
        blobs: &[Blob],
        side_px: f64,
        params: &MatchParams,
        markers: usize,
        walks: u64,
        refine: bool,
    ) -> bool {
        use crate::matching::{MATCH_VISITS_PER_CANDIDATE, MATCH_VISITS_PER_FRAGMENT};
        let amax = side_px * side_px * params.area_ratio.1;
        let candidates = marker_sized(blobs, side_px, params);
        let fragments = blobs.len().saturating_sub(candidates) as u64;
        let mut cost = fragments
            .saturating_mul(MATCH_VISITS_PER_FRAGMENT)
            .saturating_add(
                (candidates as u64)
                    .saturating_mul(MATCH_VISITS_PER_CANDIDATE)
                    .saturating_mul(walks),
            );
        if refine && candidates.saturating_add(params.max_missing) >= markers {
            // A NaN or huge area (a degenerate prediction) saturates.
            let px = (amax * markers as f64 * REFINE_VISITS_PER_PX as f64).min(u64::MAX as f64);
            cost = cost.saturating_add(if px.is_finite() { px as u64 } else { u64::MAX });
        }
        self.take(cost)
    }
}

/// How many of `blobs` pass the area gate of `params` for markers of `side_px`.
pub(super) fn marker_sized(blobs: &[Blob], side_px: f64, params: &MatchParams) -> usize {
    let marker_area = side_px * side_px;
    let (amin, amax) = (
        marker_area * params.area_ratio.0,
        marker_area * params.area_ratio.1,
    );
    blobs
        .iter()
        .filter(|b| (amin..=amax).contains(&f64::from(b.area)))
        .count()
}

// What the re-cuts cost, in pixel visits (the unit: about 2 ns on one x86-64
// core), fitted to their times on the real-photograph frames. A cluttered
// region's candidates come in runs of a few pixels, a smooth one's in runs of
// hundreds, and each run costs a few tens of ns whatever its length.

/// Candidate pixels of a window a re-cut visit costs (0.5-0.7 ns a pixel) ...
const CUT_PX_PER_VISIT: u64 = 2;
/// ... and visits a run of it costs (about 20 ns).
const CUT_VISITS_PER_RUN: u64 = 10;
/// Visits reading a candidate's saturation costs, once a window (1.5-3 ns) ...
const SATURATION_VISITS: u64 = 1;
/// ... or its hue code (the hexcone hue and its place in the range, in vector
/// lanes, with AVX2 on x86-64: 1.3-1.8 ns) ...
const HUE_VISITS: u64 = 1;
/// ... and visits a run costs the saturation read (20-26 ns) ...
const READ_VISITS_PER_RUN: u64 = 12;
/// ... or the hue read (40-50 ns: the vector loop is entered once a run).
const HUE_READ_VISITS_PER_RUN: u64 = 24;
/// Visits clipping and copying a run costs, for a cut that keeps every
/// candidate (a few ns).
const COPY_VISITS_PER_RUN: u64 = 1;
/// Visits labelling a re-cut costs a run it kept (14-29 ns).
const LABEL_VISITS_PER_RUN: u64 = 12;

/// What the first labelling and match of a frame cost beyond its pixel pass, in
/// pixel visits, a run of candidates, a blob and [`FIRST_PX_PER_VISIT`]
/// candidate pixels: fitted to the times of the real-photograph frames whose
/// first match failed (about 49 ns a run, 28 ns a blob and 0.5 ns a pixel on one
/// x86-64 core; the pass over the frame's pixels, about 0.5 ms at 1280×720, is
/// the same for every frame and not charged).
const FIRST_VISITS_PER_RUN: u64 = 24;
/// See [`FIRST_VISITS_PER_RUN`].
const FIRST_VISITS_PER_BLOB: u64 = 14;
/// See [`FIRST_VISITS_PER_RUN`].
const FIRST_PX_PER_VISIT: u64 = 4;

/// The work of a frame's first labelling and match (see [`FIRST_VISITS_PER_RUN`])
/// of `classified`'s candidates into `blobs` blobs.
fn first_work(classified: &Classified<'_>, blobs: usize) -> u64 {
    let (mut runs, mut px) = (0u64, 0u64);
    for g in 0..classified.gamuts() {
        if let Some(r) = classified.candidates(g) {
            runs = runs.saturating_add(r.len() as u64);
            px = px.saturating_add(r.pixels());
        }
    }
    runs.saturating_mul(FIRST_VISITS_PER_RUN)
        .saturating_add((blobs as u64).saturating_mul(FIRST_VISITS_PER_BLOB))
        .saturating_add(px / FIRST_PX_PER_VISIT)
}

/// What refining a matched marker costs a pixel of its blob, in pixel visits:
/// the colour-weighted centre reads the frame's pixels again.
const REFINE_VISITS_PER_PX: u64 = 1;

/// Recovers a detection from a frame whose first match failed for `miss`, which
/// stays the reason when no retry finds the pattern, unless the retries stopped
/// at their work `budget` ([`NotFound::RecoveryBudget`]; one budget serves a whole
/// `detect` or `track` call). Every retry looks in the window where the pose's
/// error lets the pattern be (see [`MatchParams::pose_error_deg`]), or in part of it.
/// `every_floor`: try every stricter floor (see [`recut::Floors`]). `scanned`:
/// the part of the frame the pass classified (tracking's window; for `detect`
/// the pose error's reach, or the whole frame), beyond which the contrast cut
/// keeps no pixel (its statistics read a marker side beyond, so that its cut
/// of a part is the whole window's there) and at whose edge the blur-merged
/// search takes no group.
#[allow(clippy::too_many_arguments)]
pub(crate) fn recover(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    miss: NotFound,
    every_floor: bool,
    scanned: Window,
    budget: &mut Budget,
) -> Outcome {
    // The frame's own labelling and first match come out of the same budget:
    // what a frame costs in all is what the budget bounds, and a frame whose
    // clutter made those dear has that much less left for the retries.
    budget.spend(first_work(classified, stages.blobs.len()));
    // Whether a share ran out is this call's own: `track` calls this in its
    // window and then over the whole frame with one budget, and only a
    // refusal stops the second call's retries. So is the undecided reading:
    // the whole frame's first labelling is not the window's.
    budget.cut_short = false;
    stages.undecided = None;
    let win = window(setup, pred);
    if win.x0 >= win.x1 || win.y0 >= win.y1 {
        return Err(miss);
    }
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    let area = |win: Window| Area::of(classified, win, n_gamuts);
    // The re-cuts only part blobs too large to be markers: they look near those.
    let (focus, base_big, big_within, largest_px) = focus(setup, stages, pred, &win);
    let focus = area(focus);
    let region = is_region(pred, largest_px);
    let (strictest, looser) = recut::RETRY_SATURATIONS.split_at(1);
    let floors = |list| recut::Floors {
        list,
        base_big,
        every: every_floor,
    };
    let b = &mut *budget;
    // Cheapest first: a match of the first labelling's blobs that may miss
    // more markers (an edge hid them), then the re-cuts where a partial match
    // puts the pattern, then
    // near the blobs too large for markers (within the pose error's reach) the
    // strictest floor and the hue windows, which part most merges, then the
    // looser floors. A blob larger than the whole pattern is a region of the
    // markers' hue they merged into, not markers bridged to each other, and no
    // saturation floor parts such a merge: the hue windows go first there.
    let big = if big_within {
        hue::Big::Known
    } else if base_big {
        hue::Big::Maybe
    } else {
        hue::Big::No
    };
    // The relaxed match of the first labelling is taken at once only where no
    // blob too large for a marker is within reach (nothing a re-cut could
    // part); elsewhere it waits until the re-cuts' full matches have failed. In
    // tracking's window the re-cuts run without such a blob too (`every_floor`:
    // a blob the window's edge clips may be too large in the whole frame), and
    // it waits there as well, so that the window finds what the frame found.
    let early = relaxed::first_blobs(setup, stages, classified, pred, &win, b);
    let early = match early {
        Some(d) if base_big || every_floor => {
            b.keep(d, relaxed::streaked(&d, &stages.blobs, pred.side_px()));
            None
        }
        early => early,
    };
    // Blur streaks among the first labelling's blobs: the contrast cut, which
    // parts blurred markers where no floor or hue window does, goes first (see
    // [`EARLY_CONTRAST_SHARE`]), and the re-cuts after it.
    // Tracking's window (`every_floor`) takes the whole frame's reading.
    let blurred = if every_floor {
        stages.streaked
    } else {
        let s = relaxed::streaky(&stages.blobs, &win, pred.side_px());
        stages.streaked = s;
        s
    };
    let mut early_cut_short = false;
    let found = early
        .or_else(|| {
            if !blurred {
                return None;
            }
            let (d, short) = b.within_part(EARLY_CONTRAST_SHARE, |part| {
                let d = contrast::cut(setup, stages, classified, pred, win, scanned, part);
                (d, part.refused)
            });
            early_cut_short = short;
            d
        })
        .or_else(|| {
            local(
                setup,
                stages,
                classified,
                pred,
                &win,
                every_floor,
                region,
                b,
            )
        })
        .or_else(|| {
            // The re-cuts over the focus may spend only [`RECUT_SHARE`] of the
            // budget, so that the contrast cut after them keeps room.
            b.within_part(RECUT_SHARE, |part| {
                floors_and_hues(
                    setup,
                    stages,
                    classified,
                    pred,
                    focus,
                    floors(strictest),
                    big,
                    region,
                    part,
                )
                .or_else(|| {
                    recut::stricter_floors(
                        setup,
                        stages,
                        classified,
                        pred,
                        focus,
                        floors(looser),
                        part,
                    )
                })
            })
        })
        // The relaxed match kept on the way, before the cuts for blur: they
        // look at more of the frame, and on edge frames cost more than the
        // re-cuts (taken after them it made edge frames half as slow again).
        .or_else(|| b.take_kept(false))
        .or_else(|| {
            // A kept match of blur streaks waits for the contrast cut (whose
            // own blobs are not matched relaxed, see `label_cut`). The
            // contrast cut reads the frame's own pixels and keeps those
            // within what the pass classified (tracking's window stays a
            // window), as the pose error's window's cut keeps them there.
            // One that ran first to its end would cut the same again.
            let cut_again = !blurred || early_cut_short;
            cut_again
                .then(|| contrast::cut(setup, stages, classified, pred, win, scanned, b))
                .flatten()
                .or_else(|| b.take_kept(true))
        })
        // The blur-merged search looks at all the pass classified (the pose
        // error's reach, or the whole frame), not the retries' windows: a
        // streak group must be isolated from other colour, which a window's
        // edge close to the pattern would hide.
        .or_else(|| blur::merged(setup, stages, classified, pred, miss, scanned, b));
    match found {
        Some(d) => Ok(d),
        None if budget.refused || budget.cut_short => {
            Err(NotFound::budget_spent(budget.spent(), &miss))
        }
        None => Err(miss),
    }
}

/// The frame's part within the pose error's reach of the predicted pattern
/// ([`MatchParams::pose_error_deg`] and [`MatchParams::pose_error_m`]), where
/// the first match (but under [`MatchParams::whole_frame`]) and the retries
/// look: the retries only look this far from the predicted pattern, which
/// keeps a frame without the pattern cheap.
pub(crate) fn window(setup: &Setup, pred: &Prediction) -> Window {
    let k = setup.config.intrinsics;
    let m = &setup.config.matching;
    let side = pred.side_px();
    let angle_px = k.fx().max(k.fy()) * m.pose_error_deg.to_radians().tan();
    let shift_px = side * m.pose_error_m / setup.config.pattern.marker_size_m();
    let margin = angle_px + shift_px + MARGIN_SIDES * side;
    pred.window(margin, k.width(), k.height())
}

/// The part of `win` where re-cutting can change the match: within the
/// pattern's extent (and [`MARGIN_SIDES`]) of the blobs that meet `win` and are
/// too large to be markers. A stricter cut only shrinks and parts blobs, so the
/// pattern it could complete holds one of those; markers farther from them keep
/// their blobs. All of `win` when no blob is that large (the re-cuts then stop at
/// once, except in tracking's window, see [`recut::Floors`]). Also whether any
/// blob too large meets `win`, and whether one lies wholly inside it (the base
/// cut of the window then holds that blob whole, as large).
fn focus(
    setup: &Setup,
    stages: &Stages,
    pred: &Prediction,
    win: &Window,
) -> (Window, bool, bool, u32) {
    let side = pred.side_px();
    let amax = side * side * setup.config.matching.area_ratio.1;
    let mut bx = [u32::MAX, u32::MAX, 0u32, 0u32];
    let mut any = false;
    let mut within = false;
    let mut largest = 0u32;
    for b in &stages.blobs {
        if f64::from(b.area) > amax && win.meets(b.bbox) {
            any = true;
            largest = largest.max(b.area);
            // The bbox's far corner is inclusive, the window's exclusive.
            within |= b.bbox[0] >= win.x0
                && b.bbox[1] >= win.y0
                && b.bbox[2] < win.x1
                && b.bbox[3] < win.y1;
            bx = [
                bx[0].min(b.bbox[0]),
                bx[1].min(b.bbox[1]),
                bx[2].max(b.bbox[2]),
                bx[3].max(b.bbox[3]),
            ];
        }
    }
    if !any {
        return (*win, false, false, 0);
    }
    let [x0, y0, x1, y1] = pred.bbox();
    let extent = (x1 - x0).max(y1 - y0) + MARGIN_SIDES * side;
    // A NaN or huge extent (a degenerate prediction) keeps the whole window.
    if !(extent.is_finite() && extent < f64::from(u32::MAX / 4)) {
        return (*win, true, within, largest);
    }
    let e = extent.ceil() as u32;
    let focus = Window {
        x0: bx[0].saturating_sub(e).max(win.x0),
        y0: bx[1].saturating_sub(e).max(win.y0),
        x1: bx[2].saturating_add(1).saturating_add(e).min(win.x1),
        y1: bx[3].saturating_add(1).saturating_add(e).min(win.y1),
    };
    (focus, true, within, largest)
}

/// Blob area, in areas of the predicted pattern's bounding box (one marker side
/// added around it), beyond which a blob is taken for a region of the markers'
/// hue that markers merged into. Markers bridged to each other by blur or haze
/// stay within the pattern's extent; a region is as large as its object (on the
/// real-photograph frames whose pattern only a hue window found, 6 to 90 times
/// the pattern's area).
const REGION_PATTERN_AREAS: f64 = 1.5;

/// Whether a blob of `area_px` pixels is larger than markers bridged to each
/// other can make (see [`REGION_PATTERN_AREAS`]).
fn is_region(pred: &Prediction, area_px: u32) -> bool {
    let [x0, y0, x1, y1] = pred.bbox();
    let side = pred.side_px();
    let extent = (x1 - x0 + side) * (y1 - y0 + side);
    // A degenerate prediction (NaN) compares false: the usual order.
    f64::from(area_px) > REGION_PATTERN_AREAS * extent
}

/// Share of the budget the contrast cut may spend where it goes first (the
/// first labelling's blobs streaked, see [`relaxed::streaky`]). On the
/// real-photograph blur set, a contrast cut that found the pattern cost
/// 0.05-0.5 M visits, most under 0.3 M; on a wide window (large markers, a large
/// pose error) its statistics alone cost more than half of a 1.1 M budget, and
/// spent first they left the re-cuts that find such frames too little. A cut
/// this share stops runs again in its usual place, after the re-cuts.
const EARLY_CONTRAST_SHARE: f64 = 0.45;

/// Share of the budget the re-cuts in [`locus`]'s window may spend. On the
/// hue photographs whose retries ran out, the partial match had put that window
/// beside the pattern and its floors and hue windows spent 0.5-0.8 of the
/// budget for nothing; 0.3 leaves the whole window's retries the rest.
const LOCAL_SHARE: f64 = 0.3;

/// Share of the budget the re-cuts over the focus (every floor and the hue
/// windows, after [`local`]'s) may spend. On the blurred hue photographs whose
/// pattern only the contrast cut finds, those re-cuts spent 0.5-0.9 of the
/// budget for nothing before it and left it too little (it costs about 0.3 of
/// the budget there). Traced over the real-photograph scenes, no pattern
/// these re-cuts found had cost them more than half the budget; 0.55 leaves
/// a margin.
const RECUT_SHARE: f64 = 0.55;

/// Markers a locating match may miss (see [`locus`]).
const LOCUS_MISSING: usize = 6;
/// Walks a locating match costs a candidate, against a match's: its walks may go
/// on through up to [`LOCUS_MISSING`] misses, where the first match's stop at the
/// second (measured, a locating match took 0.3-0.4 µs a candidate, within one
/// match's charge; two keep room for frames whose walks run longer).
const LOCUS_MATCH_COST: u64 = 2;
/// Marker sides around the located pattern that its local re-cuts look at: the
/// marker's own half side, its blur, and the matcher's gate.
const LOCUS_MARGIN_SIDES: f64 = 3.5;

/// Where the pattern most likely is when the first match failed: the best match
/// of the first labelling's blobs that may miss up to [`LOCUS_MISSING`] markers
/// (the ones merged into a region of their hue, or bridged by blur), moved by its
/// markers' mean offset from the prediction, with [`LOCUS_MARGIN_SIDES`] around
/// it. `None` when no such match exists.
fn locus(
    setup: &Setup,
    stages: &mut Stages,
    pred: &Prediction,
    win: &Window,
    budget: &mut Budget,
) -> Option<Window> {
    let config = &setup.config;
    // Only blobs within the pose error's reach of the prediction may place the
    // pattern (every later retry labels again, so the list may shrink here).
    stages.blobs.retain(|b| win.meets(b.bbox));
    let n = config.pattern.len();
    let mut params = config.matching;
    params.max_missing = LOCUS_MISSING.min(n.saturating_sub(3));
    let side = pred.side_px();
    let target = crate::matching::Target {
        pixels: pred.pixels(),
        pattern: &config.pattern,
        gamut: &setup.canon_gamut,
        marker_area_px: side * side,
    };
    let k = config.intrinsics;
    // Walks that may miss six markers go on where the first match's stopped:
    // charged as that many matches; nothing is refined.
    if !budget.take_matching(&stages.blobs, side, &params, n, LOCUS_MATCH_COST, false) {
        return None;
    }
    let m = stages
        .matcher
        .run(&stages.blobs, &target, &params, k.width(), k.height())?;
    let (mut shift, mut count) = ([0.0f64; 2], 0u32);
    for (slot, p) in m.blob.iter().zip(pred.pixels()) {
        let Some(b) = slot.and_then(|i| stages.blobs.get(i as usize)) else {
            continue;
        };
        shift = [
            shift[0] + b.centroid[0] - p.x,
            shift[1] + b.centroid[1] - p.y,
        ];
        count = count.saturating_add(1);
    }
    if count < 3 {
        return None;
    }
    let c = f64::from(count);
    let shift = [shift[0] / c, shift[1] / c];
    let near = pred.window_at(shift, LOCUS_MARGIN_SIDES * side, k.width(), k.height());
    // Within the pose error's reach, as every retry.
    let local = near.within(win);
    (local.x0 < local.x1 && local.y0 < local.y1).then_some(local)
}

/// The re-cuts (saturation floors, then hue windows) first where [`locus`] puts
/// the pattern: a window of little more than the pattern, so that a pattern
/// whose markers merged with a large region of their hue costs a few retries over
/// it rather than over the whole reach of the pose's error.
#[allow(clippy::too_many_arguments)]
fn local(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    win: &Window,
    every_floor: bool,
    region: bool,
    budget: &mut Budget,
) -> Option<Detection> {
    let win = locus(setup, stages, pred, win, budget)?;
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    let area = Area::of(classified, win, n_gamuts);
    // The partial match stands in for a blob too large (its missing markers
    // merged into something): every floor may part them.
    let floors = recut::Floors {
        list: &recut::RETRY_SATURATIONS,
        base_big: true,
        every: every_floor,
    };
    // A partial match of three or four blobs can sit in clutter beside the
    // pattern, its window off the pattern; the re-cuts there may spend only
    // [`LOCAL_SHARE`] of the budget, so that the retries over the whole window
    // keep the rest.
    budget.within_part(LOCAL_SHARE, |part| {
        floors_and_hues(
            setup,
            stages,
            classified,
            pred,
            area,
            floors,
            hue::Big::Maybe,
            region,
            part,
        )
    })
}

/// The stricter saturation `floors` and the hue windows in `area`, the hue
/// windows first when the blob too large for a marker is a `region` (see
/// [`is_region`]): no saturation floor parts markers from a region of their own
/// hue and saturation, and on such frames the floors only cost time. There the
/// saturation ceilings go first, where the region is more saturated than the
/// loosest of them.
#[allow(clippy::too_many_arguments)]
fn floors_and_hues(
    setup: &Setup,
    stages: &mut Stages,
    classified: &mut Classified<'_>,
    pred: &Prediction,
    area: Area,
    floors: recut::Floors<'_>,
    big: hue::Big,
    region: bool,
    budget: &mut Budget,
) -> Option<Detection> {
    if region {
        // A region of the markers' own hue that is more saturated than they
        // are keeps them merged under every hue window and every floor, and
        // the saturation ceilings part them. They go first where a sample
        // says the region is that saturated (see `recut::lower_ceilings`):
        // the hue windows and floors cost more, and in a found frame only
        // the ceilings part such a region.
        recut::lower_ceilings(setup, stages, classified, pred, area, floors, budget)
            .or_else(|| hue::windows(setup, stages, classified, pred, area, big, budget))
            .or_else(|| {
                recut::stricter_floors(setup, stages, classified, pred, area, floors, budget)
            })
    } else {
        recut::stricter_floors(setup, stages, classified, pred, area, floors, budget)
            .or_else(|| hue::windows(setup, stages, classified, pred, area, big, budget))
    }
}

/// Labels the stages' cut runs (the first `n_gamuts` gamuts') and matches them
/// under `params`, the labelling (see [`label_cost`]) and the match charged to
/// `budget`; with `relax`, a failed match is tried relaxed and kept (see
/// below). `None` when the budget refuses the labelling; `Some(None)` when the
/// labelling gives up (too many blobs) or the budget refuses the match;
/// otherwise the match's outcome.
fn label_cut(
    setup: &Setup,
    stages: &mut Stages,
    classified: &Classified<'_>,
    pred: &Prediction,
    params: &crate::matching::MatchParams,
    relax: Relax,
    budget: &mut Budget,
) -> Option<Option<Outcome>> {
    let kept = stages.runs.iter().map(|r| r.len() as u64).sum::<u64>();
    if !budget.take(label_cost(kept)) {
        return None;
    }
    let n_gamuts = classified.gamuts().min(stages.runs.len());
    // The cut runs move out while the stages label and match them.
    let runs = core::mem::take(&mut stages.runs);
    let found = match label(setup, stages, n_gamuts, |g| runs.get(g)) {
        Ok(())
            if budget.take_matching(
                &stages.blobs,
                pred.side_px(),
                params,
                setup.config.pattern.len(),
                1,
                true,
            ) =>
        {
            let frame = classified.frame();
            let outcome = locate_with(setup, stages, frame, |g| runs.get(g), pred, params);
            // A re-cut may part the markers from what they merged with while an
            // edge hides others: the relaxed match then reads them, kept for
            // when no later cut finds the pattern in full. Once one is kept no
            // other is read: the first is the cheapest cut's, and a hidden
            // row's reading reads the frame's pixels around the pattern, which
            // the budget does not charge (read after every re-cut it made edge
            // frames up to three times slower).
            if relax == Relax::Keep && outcome.is_err() && budget.fallback.is_none() {
                if let Some(d) = relaxed::on_blobs(
                    setup,
                    stages,
                    frame,
                    |g| runs.get(g),
                    pred,
                    params,
                    relaxed::Cut::Recut,
                    budget,
                ) {
                    let streaked = relaxed::streaked(&d, &stages.blobs, pred.side_px());
                    budget.keep(d, streaked);
                }
            }
            Some(outcome)
        }
        _ => None,
    };
    stages.runs = runs;
    Some(found)
}

/// Whether [`label_cut`] tries a failed match relaxed.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Relax {
    /// Tried, and the first such match kept (the re-cuts).
    Keep,
    /// Not tried: the contrast cut's blobs are blurred markers, and a relaxed
    /// reading of them was never taken (on the blur set such readings, six
    /// markers with a hidden row read across a streak, were a pitch off), so
    /// reading one was work for nothing.
    Never,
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

/// Pixels and runs of the first `n_gamuts` gamuts' candidates inside `win`
/// (below 2^28).
fn window_pixels(classified: &Classified<'_>, win: &Window, n_gamuts: usize) -> (u64, u64) {
    let (mut n, mut k) = (0u64, 0u64);
    for g in 0..n_gamuts {
        if let Some(runs) = classified.candidates(g) {
            win.for_each_run(runs, |_, r| {
                n = n.saturating_add(u64::from(r.x1.saturating_sub(r.x0)));
                k = k.saturating_add(1);
            });
        }
    }
    (n, k)
}

#[cfg(test)]
mod tests {
    use super::Budget;

    /// A part holds its share of the limit, or what is left where that is
    /// less; its refusal stays its own, and what it spent is spent in the whole.
    #[test]
    fn a_part_caps_its_retries_and_leaves_the_rest() {
        let mut whole = Budget::with_limit(1000);
        let mut part = whole.part(0.3);
        assert!(part.take(200));
        assert!(!part.take(101), "a part refuses past its share");
        whole.spend(part.spent());
        assert!(!whole.refused);
        assert_eq!(whole.spent(), 200);
        assert!(whole.take(800), "the rest stays for the later retries");
        assert_eq!(
            whole.part(0.3).limit,
            0,
            "a part never holds more than is left"
        );
        assert_eq!(Budget::with_limit(10).part(f64::NAN).limit, 0);
    }

    /// A part that refused a retry leaves the whole cut short (a frame found
    /// nowhere then says the budget stopped its retries) without refusing the
    /// whole's later retries; a part that refused nothing leaves it whole.
    #[test]
    fn a_refused_part_cuts_the_search_short() {
        let mut whole = Budget::with_limit(1000);
        let mut part = whole.part(0.3);
        assert!(part.take(300));
        whole.absorb(part);
        assert!(
            !whole.cut_short,
            "a part that spent its share refused nothing"
        );
        let mut part = whole.part(0.3);
        assert!(!part.take(301));
        whole.absorb(part);
        assert!(whole.cut_short && !whole.refused);
        assert!(whole.take(700), "the later retries keep the rest");
        // A part of a budget that refused a retry refuses too.
        assert!(!whole.take(1));
        let mut part = whole.part(1.0);
        assert!(!part.take(0), "a refused budget's part takes nothing");
    }

    /// A detection at `rcm` that saw `seen` markers.
    fn seen(rcm: f64, seen: usize) -> crate::Detection {
        let px: Vec<Option<[f64; 2]>> = (0..9)
            .map(|i| (i < seen).then_some([i as f64, 0.0]))
            .collect();
        crate::Detection::new([rcm, 0.0], 0.0, 0.0, &px).unwrap()
    }

    /// The fallback is the first relaxed match kept; a part sees the whole's
    /// and brings its own back with what it spent.
    #[test]
    fn the_fallback_is_the_first_kept() {
        let mut part = Budget::with_limit(1000).part(0.3);
        assert!(part.take(100));
        part.keep(seen(3.0, 7), false);
        let mut whole = Budget::with_limit(1000);
        whole.absorb(part);
        assert_eq!(whole.spent(), 100);
        assert_eq!(whole.fallback.as_ref().map(|k| k.d.rcm_px[0]), Some(3.0));
        whole.keep(seen(4.0, 8), false);
        assert_eq!(whole.fallback.as_ref().map(|k| k.d.rcm_px[0]), Some(3.0));
        let part = whole.part(0.3);
        assert_eq!(part.fallback.as_ref().map(|k| k.d.rcm_px[0]), Some(3.0));
        let mut fresh = Budget::with_limit(1000);
        fresh.keep(seen(1.0, 6), false);
        fresh.keep(seen(2.0, 6), false);
        assert_eq!(fresh.fallback.as_ref().map(|k| k.d.rcm_px[0]), Some(1.0));
    }

    /// A streaked match waits for the contrast cut; a sharp one does not.
    #[test]
    fn a_streaked_match_is_taken_only_after_the_contrast_cut() {
        let mut b = Budget::with_limit(1000);
        b.keep(seen(5.0, 7), true);
        assert!(b.take_kept(false).is_none(), "not before the contrast cut");
        assert_eq!(b.take_kept(true).map(|d| d.rcm_px[0]), Some(5.0));
        assert!(b.take_kept(true).is_none(), "taken once");
        let mut b = Budget::with_limit(1000);
        b.keep(seen(6.0, 7), false);
        assert_eq!(b.take_kept(false).map(|d| d.rcm_px[0]), Some(6.0));
    }
}
