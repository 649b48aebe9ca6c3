//! RCM detection (Section 3.1.3, Eq. 6): every candidate blob is tried as the RCM;
//! the pattern tree is walked from it, each next marker predicted by the projected
//! edge vector from its parent's matched blob and matched to the nearest blob. The
//! candidate with the smallest summed error is the RCM.
//!
//! Beyond the paper: up to `max_missing` markers may be absent (each costs the gate
//! radius); when no candidate works as the RCM, every other marker is tried as the
//! anchor, so a hidden RCM can still be inferred from the rest; and the best
//! candidate is compared with the best one elsewhere in the frame (ambiguity).

// Bounds: Grid cells are at most 2^20 and blob indices below `MAX_BLOBS_LIMIT` (2^22),
// so the u32/usize index arithmetic cannot overflow.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::{Point2, Vector2};

use crate::blobs::Blob;
use crate::error::{Error, Result};
use crate::pattern::{Pattern, MAX_MARKERS};

/// Matching parameters. `Default` suits the paper's 3×3 pattern; start from it or
/// from [`MatchParams::for_markers`] and set fields (more may be added).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct MatchParams {
    /// Search radius around each predicted marker, as a fraction of the shortest
    /// predicted edge of the pattern graph: the paper's tolerance beyond which a
    /// candidate fails. At most 0.5, so no blob can serve two neighbouring
    /// predictions.
    pub gate_fraction: f64,
    /// Blob areas accepted as markers, relative to the area predicted from the pose
    /// and marker size: `(low, high)`.
    pub area_ratio: (f64, f64),
    /// Markers that may be missing from a match (each costs the gate radius). With
    /// `infer_rcm` the RCM may be one of them.
    pub max_missing: usize,
    /// Components in one frame beyond which the detector gives up on the frame.
    pub max_blobs: usize,
    /// Whether a hidden RCM may be inferred from the other markers.
    pub infer_rcm: bool,
    /// Largest accepted RMS residual of the similarity fit of the matched markers to
    /// the prediction, as a fraction of the predicted marker side.
    pub max_residual_fraction: f64,
    /// Largest accepted ratio of the best match's cost to the best competing
    /// match's cost elsewhere (1 = a tie); above it the frame is ambiguous.
    pub max_ambiguity: f64,
    /// Whether, when no marker-by-marker match is found, the pattern may be found
    /// as one group of streaks that motion blur merged (single-colour patterns).
    pub blur_merged: bool,
    /// Whether, when the re-cuts of the gamut's own pixels found no match, the
    /// frame near the predicted pattern may be cut again by local contrast in the
    /// gamut's colour: blur mixes each marker with the ground, and on coloured
    /// ground the mix leaves the gamut (see `docs/method.md`).
    pub contrast_cut: bool,
    /// Work a frame whose first match failed may cost beyond its pixel pass, in
    /// pixel visits (about 2 ns of one x86-64 core each): its first labelling and
    /// match are charged by the candidates' runs, blobs and pixels, and the
    /// recovery step (see [`crate::Detector::detect`]) may spend what is left.
    /// Every re-cut and relabelling charges the candidate pixels and runs it
    /// visits, every match
    /// [`MATCH_VISITS_PER_CANDIDATE`] a blob of marker area and
    /// [`MATCH_VISITS_PER_FRAGMENT`] any other, and the refinement of the
    /// markers it may match, the contrast cut the frame pixels it reads, the
    /// blur-merged search a visit a blob it gathers. When the
    /// next retry would overspend, the recovery stops and the frame is
    /// [`crate::NotFound::RecoveryBudget`]. This bounds the worst frames'
    /// time (a frame full of marker-coloured ground otherwise pays for every retry
    /// over a large part of the frame). `u64::MAX` lets every retry run.
    pub recovery_budget: u64,
    /// Attitude error of the navigation pose the detector allows for, degrees:
    /// the pattern is looked for only within the reach of the predicted one
    /// that this and [`MatchParams::pose_error_m`] give (with two marker sides
    /// for the markers' extent and blur), by the first match (unless
    /// [`MatchParams::whole_frame`]) and by every retry. The pixels outside are
    /// read for the value histogram alone. Default 0.75, one and a half times
    /// the 0.5° the crate's evaluation gives its poses; in `[0, 45]`.
    pub pose_error_deg: f64,
    /// Position error of the navigation pose allowed for likewise, metres.
    /// Default 4.5 (1.5 × the evaluation's 3 m); finite and `>= 0`.
    pub pose_error_m: f64,
    /// Whether the first match searches the whole frame's blobs, as the
    /// paper's method does, rather than those within the pose error's reach
    /// (the retries stay within that reach either way). Off by default: a
    /// pattern beyond the reach is one the pose says cannot be there, and on
    /// the 40 real-photograph bench frames classifying the reach alone takes
    /// 29 % fewer instructions at the median frame.
    pub whole_frame: bool,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            gate_fraction: 0.35,
            area_ratio: (0.2, 4.0),
            max_missing: 1,
            max_blobs: 100_000,
            infer_rcm: true,
            max_residual_fraction: 0.15,
            max_ambiguity: 0.7,
            blur_merged: true,
            contrast_cut: true,
            recovery_budget: DEFAULT_RECOVERY_BUDGET,
            pose_error_deg: 0.75,
            pose_error_m: 4.5,
            whole_frame: false,
        }
    }
}

impl MatchParams {
    /// The defaults for a pattern of `markers` markers: `max_missing` is lowered so
    /// that at least three markers remain for the shape check of the fit.
    pub fn for_markers(markers: usize) -> Self {
        let d = Self::default();
        Self {
            max_missing: d.max_missing.min(markers.saturating_sub(3)),
            ..d
        }
    }
}

impl MatchParams {
    /// The paper's detection rules as published (Sections 3.1.1-3.1.3), for a
    /// pattern of `markers` markers, on colormark's pixel pass: every blob may be
    /// the RCM whatever its area, every marker must be matched (Eq. 6), a hidden
    /// RCM is not inferred, no fit or rival match is checked, and nothing is
    /// retried when the match fails (no recovery, no blur-merged search). What
    /// remains of colormark is the pixel pass (the same equalisation and gamut)
    /// and the matched RCM's sub-pixel centre. The config file selects it with
    /// `[detector] method = "paper"`, which also leaves the equalised-value
    /// floor uncapped ([`crate::DetectorConfig::with_paper_method`] does both);
    /// the evaluation's "paper's method" column is that.
    pub fn paper(markers: usize) -> Self {
        let d = Self::for_markers(markers);
        Self {
            area_ratio: (0.0, 1.0e9),
            max_missing: 0,
            infer_rcm: false,
            max_residual_fraction: 1.0e6,
            max_ambiguity: 1.0,
            blur_merged: false,
            contrast_cut: false,
            recovery_budget: 0,
            whole_frame: true,
            ..d
        }
    }
}

/// Default [`MatchParams::recovery_budget`]: what bounds a frame's time. A
/// frame that spends it all costs the pixel pass (about 0.5 ms at 1280×720 on
/// one x86-64 core, not charged) and the budget's visits; at 1,300,000 the
/// clutter-only bench frame that spends it took 2.2-3.0 ms (median 2.5 ms),
/// where at 1,500,000 it took 2.8-3.6 ms in the same runs, over the 3 ms a
/// frame may take. Of the 2800 real-photograph scenes 3 are missed that
/// 1,500,000 found (blurred, R = 0.0175-0.02), and one is found from fewer
/// markers (`docs/performance.md` says what other budgets find and cost).
pub const DEFAULT_RECOVERY_BUDGET: u64 = 1_300_000;

/// What matching costs a blob that the area gate drops, in pixel visits: the
/// gate and the grid's count, measured at 3-20 ns a blob on x86-64 (a re-cut
/// pixel takes about 2 ns). Most blobs of a re-cut are such fragments.
pub const MATCH_VISITS_PER_FRAGMENT: u64 = 10;

/// What matching costs a candidate (a blob the area gate keeps), in pixel
/// visits: the walks from it as the RCM and, with the RCM inferred, as every
/// other anchor; measured at a median of 0.4-0.9 µs a candidate and a 90th
/// percentile of 1.8 µs on the real-photograph frames (x86-64).
pub const MATCH_VISITS_PER_CANDIDATE: u64 = 500;

/// Hard cap on `max_blobs`: bounds the per-frame buffers whatever the config says.
pub const MAX_BLOBS_LIMIT: usize = 1 << 22;

impl MatchParams {
    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the field.
    pub fn validate(&self, markers: usize) -> Result<()> {
        let bad = |field, value: f64, expected| {
            Err(Error::InvalidParameter {
                field,
                value,
                expected,
            })
        };
        if self.gate_fraction.is_nan() || self.gate_fraction <= 0.0 || self.gate_fraction > 0.5 {
            return bad("gate_fraction", self.gate_fraction, "in (0, 0.5]");
        }
        let (lo, hi) = self.area_ratio;
        if !(lo.is_finite() && lo >= 0.0) {
            return bad("area_ratio low", lo, "finite and >= 0");
        }
        if !(hi.is_finite() && hi > lo) {
            return bad("area_ratio high", hi, "finite and above the low bound");
        }
        if self.max_missing + 3 > markers {
            return bad(
                "max_missing",
                self.max_missing as f64,
                "at most the marker count minus 3",
            );
        }
        if self.max_blobs == 0 || self.max_blobs > MAX_BLOBS_LIMIT {
            return bad("max_blobs", self.max_blobs as f64, "in 1..=4194304");
        }
        if !(self.max_residual_fraction.is_finite() && self.max_residual_fraction > 0.0) {
            return bad(
                "max_residual_fraction",
                self.max_residual_fraction,
                "finite and positive",
            );
        }
        if !(self.max_ambiguity > 0.0 && self.max_ambiguity <= 1.0) {
            return bad("max_ambiguity", self.max_ambiguity, "in (0, 1]");
        }
        if !(0.0..=45.0).contains(&self.pose_error_deg) {
            return bad("pose_error_deg", self.pose_error_deg, "in [0, 45]");
        }
        if !(self.pose_error_m.is_finite() && self.pose_error_m >= 0.0) {
            return bad("pose_error_m", self.pose_error_m, "finite and >= 0");
        }
        Ok(())
    }
}

/// The best match of one frame, in canonical marker order.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Match {
    /// Matched blob per canonical marker, `None` when missing.
    pub blob: [Option<u32>; MAX_MARKERS],
    /// Eq. (6) sum of distances between predictions and matched blobs, pixels
    /// (missing markers excluded).
    pub error_px: f64,
    /// Ranking cost: the error plus the gate radius per missing marker.
    pub cost: f64,
    /// Best cost of a competing match elsewhere, `INFINITY` if none.
    pub rival_cost: f64,
}

impl Match {
    /// Cost ratio to the best competitor: 0 for none, 1 for a tie.
    pub(crate) fn ambiguity(&self) -> f64 {
        if self.rival_cost.is_finite() && self.rival_cost > 0.0 {
            (self.cost / self.rival_cost).clamp(0.0, 1.0)
        } else if self.rival_cost == 0.0 {
            1.0
        } else {
            0.0
        }
    }
}

/// Uniform grid over candidate blob centroids for nearest-neighbour queries, so
/// matching is linear in the number of blobs. Cells are the gate radius wide,
/// or wider where that would make far more cells than candidates.
#[derive(Debug, Default)]
struct Grid {
    cell: f64,
    /// `1 / cell`: a query's four cell indices multiply rather than divide.
    inv_cell: f64,
    /// Pixel position of the first cell's corner: the grid spans the
    /// candidates' centroids only.
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    /// Prefix offsets of each cell's entries in `items` (`cols·rows + 1` long).
    start: Vec<u32>,
    /// The candidates, cell by cell, each with the centroid and gamut a query
    /// reads: a query then reads consecutive entries, not a blob each (found
    /// through its index, checked against the blobs' count).
    items: Vec<Item>,
    /// Fill cursor per cell (scratch).
    cursor: Vec<u32>,
}

/// A candidate as the grid files it.
#[derive(Debug, Clone, Copy)]
struct Item {
    centroid: [f64; 2],
    blob: u32,
    gamut: u8,
}

/// The grid never has more cells than this, whatever the gate: bounds its memory.
const MAX_GRID_CELLS: f64 = (1u32 << 20) as f64;

/// Smallest grid cell side, pixels.
const MIN_CELL_PX: f64 = 4.0;

/// Most grid cells per candidate. The grid is cleared and summed cell by cell
/// on every match: gate-wide cells over the whole frame made a retry's match of
/// a few hundred blobs clear and copy 57,600 cells (4 px markers), over a tenth
/// of the instructions of a clutter frame's retries. Wider cells put more
/// candidates in each cell a query visits; the nearest is found the same.
const CELLS_PER_CANDIDATE: f64 = 4.0;

/// Cells are widened for want of candidates to at most this many times the
/// gate-wide side, so that a query visits at most this squared times the
/// area it would: candidates in a cluster, with a few far away, would
/// otherwise widen the cells to the whole span and put the cluster in one
/// cell that every query scans. A grid so keeps at least 1/MAX_WIDEN² of the
/// gate-wide cells over the span.
const MAX_WIDEN: f64 = 4.0;

impl Grid {
    fn build(&mut self, blobs: &[Blob], cands: &[u32], width: u32, height: u32, radius: f64) {
        let (w, h) = (f64::from(width), f64::from(height));
        // The candidates' centroids, clamped to the frame (a NaN one to 0,
        // as `index` puts it in the first cell).
        let (mut lo, mut hi) = ([w, h], [0.0f64, 0.0f64]);
        for b in cands.iter().filter_map(|&c| blobs.get(c as usize)) {
            let [x, y] = b.centroid;
            let (x, y) = (x.max(0.0).min(w), y.max(0.0).min(h));
            lo = [lo[0].min(x), lo[1].min(y)];
            hi = [hi[0].max(x), hi[1].max(y)];
        }
        if lo[0] > hi[0] || lo[1] > hi[1] {
            // No candidate: one empty cell.
            lo = [0.0, 0.0];
            hi = [0.0, 0.0];
        }
        let (span_x, span_y) = (hi[0] - lo[0], hi[1] - lo[1]);
        // The cell count at side `c` is at most (s_x/c + 1)(s_y/c + 1), which
        // is at most `most` for `c` at or above the positive root of
        // (most − 1)c² − (s_x + s_y)c − s_x·s_y = 0 (for `most` 1, any side
        // past the span).
        let fits = |c: f64, most: f64| (span_x / c + 1.0) * (span_y / c + 1.0) <= most;
        let side_for = |most: f64| {
            let (a, b) = (most - 1.0, span_x + span_y);
            if a > 0.0 {
                let root = (b + (b * b + 4.0 * a * span_x * span_y).sqrt()) / (2.0 * a);
                root * (1.0 + f64::EPSILON) + f64::EPSILON
            } else {
                b + 1.0
            }
        };
        // Cells at least 4 px wide and at least the gate, so a query visits at
        // most 3×3 cells; wider where the span would hold far more cells than
        // candidates (up to MAX_WIDEN times), and wide enough for the grid's
        // bound whatever the frame.
        let base = radius.max(MIN_CELL_PX);
        let mut cell = base;
        let few = (cands.len() as f64 * CELLS_PER_CANDIDATE).clamp(1.0, MAX_GRID_CELLS);
        if !fits(cell, few) {
            cell = side_for(few).min(base * MAX_WIDEN).max(base);
        }
        if !fits(cell, MAX_GRID_CELLS) {
            cell = cell.max(side_for(MAX_GRID_CELLS));
        }
        self.cell = cell;
        self.inv_cell = 1.0 / cell;
        self.origin = lo;
        self.cols = ((span_x / cell) as usize).saturating_add(1);
        self.rows = ((span_y / cell) as usize).saturating_add(1);
        let ncell = self.cols * self.rows;
        self.start.clear();
        self.start.resize(ncell + 1, 0);
        for &c in cands {
            if let Some(b) = blobs.get(c as usize) {
                let k = self.cell_of(b.centroid);
                if let Some(s) = self.start.get_mut(k + 1) {
                    *s += 1;
                }
            }
        }
        // Running sum: entry `k` becomes the first item of cell `k` (entry 0 was
        // never counted into, so it stays 0) and the last entry the total.
        let mut total = 0u32;
        for s in &mut self.start {
            total += *s;
            *s = total;
        }
        self.items.clear();
        self.items.resize(
            cands.len(),
            Item {
                centroid: [0.0; 2],
                blob: 0,
                gamut: 0,
            },
        );
        // Fill with a moving cursor per cell (the prefix array shifted by one);
        // the total past the last cell is no cell's cursor.
        self.cursor.clone_from(&self.start);
        self.cursor.pop();
        for &c in cands {
            if let Some(b) = blobs.get(c as usize) {
                let k = self.cell_of(b.centroid);
                if let Some(cur) = self.cursor.get_mut(k) {
                    if let Some(slot) = self.items.get_mut(*cur as usize) {
                        *slot = Item {
                            centroid: b.centroid,
                            blob: c,
                            gamut: b.gamut,
                        };
                    }
                    *cur += 1;
                }
            }
        }
    }

    /// The cell column (or row, `axis` 1) holding coordinate `v`, clamped to
    /// the grid. A float-to-integer cast truncates and saturates (a negative or
    /// NaN value gives 0), so no `floor` is needed: that is a library call on
    /// baseline x86-64, and `nearest` makes four per query. The cast is to
    /// `u32`, which x86-64 converts in a few instructions (to `usize`, a
    /// dozen: the range past 2^63 is handled apart), and by the inverse of the
    /// side: any monotonic index does, since blobs and queries are filed by
    /// the same one and ties go to the lower blob index.
    #[inline(always)]
    fn index(&self, v: f64, axis: usize) -> usize {
        let (o, last) = if axis == 0 {
            (self.origin[0], self.cols)
        } else {
            (self.origin[1], self.rows)
        };
        // `cols` and `rows` are at least 1 and at most 2^20 (MAX_GRID_CELLS).
        (((v - o) * self.inv_cell) as u32).min(last.saturating_sub(1) as u32) as usize
    }

    fn cell_of(&self, p: [f64; 2]) -> usize {
        self.index(p[1], 1) * self.cols + self.index(p[0], 0)
    }

    /// Nearest candidate within `radius` of `p` that is not in `used`; a point
    /// that is not finite finds nothing.
    fn nearest(&self, p: Point2<f64>, radius: f64, gamut: u8, used: &[u32]) -> Option<(u32, f64)> {
        let r2 = radius * radius;
        // Such a point's distances are NaN or infinite, beyond any gate whose
        // square is finite: only a gate of 1e154 px or more (an overflowed
        // prediction) needs the test, once a query rather than a candidate.
        if !(r2.is_finite() || (p.x.is_finite() && p.y.is_finite())) {
            return None;
        }
        // The cells the gate's square overlaps, clamped to the grid (a gate
        // past the grid's edge visits the edge cells, whose candidates then
        // all lie beyond the gate).
        let (x0, y0) = (self.index(p.x - radius, 0), self.index(p.y - radius, 1));
        let (x1, y1) = (self.index(p.x + radius, 0), self.index(p.y + radius, 1));
        // `index` never decreases as its argument grows (NaN gives 0 to both).
        debug_assert!(x0 <= x1 && y0 <= y1, "cells {x0}..={x1}, {y0}..={y1}");
        let mut best: Option<(u32, f64)> = None;
        // A row's cells are consecutive in `items`: cells `x0..=x1` of row `cy`
        // are one slice, from the first's start to the next one's. x0 <= x1 <
        // cols and y1 < rows, so every offset is below cols·rows + 1, and the
        // prefix offsets only grow up to `items.len()`.
        let mut k0 = y0 * self.cols + x0;
        let width = x1 - x0 + 1;
        for _ in y0..y1 + 1 {
            let (Some(&s), Some(&e)) = (self.start.get(k0), self.start.get(k0 + width)) else {
                debug_assert!(false, "cells {k0}+{width} of {}", self.start.len());
                return None;
            };
            k0 += self.cols;
            let Some(items) = self.items.get(s as usize..e as usize) else {
                debug_assert!(false, "items {s}..{e} of {}", self.items.len());
                return None;
            };
            for it in items {
                let i = it.blob;
                let (dx, dy) = (it.centroid[0] - p.x, it.centroid[1] - p.y);
                let d2 = dx * dx + dy * dy;
                // Ties go to the lower blob index, so the result does not depend
                // on the order cells are visited in.
                if d2 <= r2 && it.gamut == gamut {
                    let better = match best {
                        None => true,
                        Some((bi, bd)) => d2 < bd || (d2 == bd && i < bi),
                    };
                    if better && !used.contains(&i) {
                        best = Some((i, d2));
                    }
                }
            }
        }
        best.map(|(i, d2)| (i, d2.sqrt()))
    }
}

/// Per-frame matching state, owned by the detector.
#[derive(Debug, Default)]
pub(crate) struct Matcher {
    cands: Vec<u32>,
    grid: Grid,
}

/// What the walk needs of the prediction.
pub(crate) struct Target<'a> {
    /// Predicted pixels in canonical order (Eq. 5).
    pub pixels: &'a [Point2<f64>],
    /// The pattern, for its spanning trees.
    pub pattern: &'a Pattern,
    /// Gamut index of each canonical marker.
    pub gamut: &'a [u8],
    /// Predicted marker area in pixels².
    pub marker_area_px: f64,
}

/// One walk's outcome.
struct Walk {
    blob: [Option<u32>; MAX_MARKERS],
    error_px: f64,
    cost: f64,
}

impl Matcher {
    /// Reserves room for `blobs` candidates on a `width × height` frame, so that
    /// matching never allocates afterwards.
    pub(crate) fn reserve(&mut self, blobs: usize, width: u32, height: u32) {
        let cells = (f64::from(width) * f64::from(height) / (MIN_CELL_PX * MIN_CELL_PX))
            .min(MAX_GRID_CELLS) as usize
            + 1;
        self.cands.reserve(blobs);
        self.grid.items.reserve(blobs);
        // The grid may use up to MAX_GRID_CELLS plus a row and column of slack.
        let slack = (width as usize).max(height as usize) + 2;
        self.grid.start.reserve(cells + slack);
        self.grid.cursor.reserve(cells + slack);
    }

    /// Candidate blobs (area-gated), for the reasons.
    pub(crate) fn candidates(&self) -> &[u32] {
        &self.cands
    }

    /// Eq. (6) over every candidate; `None` when no candidate completes the walk.
    pub(crate) fn run(
        &mut self,
        blobs: &[Blob],
        pred: &Target,
        params: &MatchParams,
        width: u32,
        height: u32,
    ) -> Option<Match> {
        let (lo, hi) = params.area_ratio;
        let (amin, amax) = (pred.marker_area_px * lo, pred.marker_area_px * hi);
        self.cands.clear();
        for (i, b) in blobs.iter().enumerate() {
            let a = f64::from(b.area);
            if a >= amin && a <= amax {
                self.cands.push(i as u32);
            }
        }
        let n_markers = pred.pixels.len().min(MAX_MARKERS);
        if self.cands.len() + params.max_missing < n_markers {
            return None;
        }
        // Gate: a fraction of the shortest predicted edge of the RCM's tree (every
        // tree of a pattern is a minimum spanning tree, so all share that length).
        let mut shortest = f64::INFINITY;
        for &(c, p) in pred.pattern.tree(0) {
            if let (Some(pc), Some(pp)) = (pred.pixels.get(c), pred.pixels.get(p)) {
                shortest = shortest.min((pc - pp).norm());
            }
        }
        let radius = params.gate_fraction * shortest;
        if !(radius.is_finite() && radius > 0.0) {
            return None;
        }
        self.grid.build(blobs, &self.cands, width, height, radius);

        let mut best = self.search(blobs, pred, params, radius, 0);
        if best.is_none() && params.infer_rcm && params.max_missing > 0 {
            // The same markers found from another anchor are the same match, not
            // a rival; only a match on other blobs competes.
            for anchor in 1..n_markers {
                let Some(m) = self.search(blobs, pred, params, radius, anchor) else {
                    continue;
                };
                best = Some(match best {
                    None => m,
                    Some(b) => {
                        let separate = !shares_blobs(&b.blob, &m.blob);
                        let (win, lose) = if m.cost < b.cost { (m, b) } else { (b, m) };
                        let rival = if separate { lose.cost } else { lose.rival_cost };
                        Match {
                            rival_cost: win.rival_cost.min(rival),
                            ..win
                        }
                    }
                });
            }
        }
        best
    }

    /// Every candidate as canonical marker `anchor`: the best walk and the best
    /// walk from a blob that is not part of it (the rival).
    fn search(
        &self,
        blobs: &[Blob],
        pred: &Target,
        params: &MatchParams,
        radius: f64,
        anchor: usize,
    ) -> Option<Match> {
        let tree = pred.pattern.tree(anchor);
        // `gamut` has an entry per marker (canonical order) and `anchor` is one.
        let Some(&anchor_gamut) = pred.gamut.get(anchor) else {
            debug_assert!(false, "anchor {anchor} of {} gamuts", pred.gamut.len());
            return None;
        };
        let mut edge = [Vector2::zeros(); MAX_MARKERS];
        for &(c, p) in tree {
            if let (Some(pc), Some(pp), Some(e)) =
                (pred.pixels.get(c), pred.pixels.get(p), edge.get_mut(c))
            {
                *e = pc - pp;
            }
        }
        let mut best: Option<(u32, Walk)> = None;
        let mut rival_cost = f64::INFINITY;
        // One scratch for every walk of this search: most walks end at their
        // second or third marker, and filling a walk's arrays (MAX_MARKERS
        // entries each) afresh cost about a hundred instructions a walk, an
        // eighth of the matcher's on a clutter frame's retries.
        let mut scratch = Scratch {
            blob: [None; MAX_MARKERS],
            pos: [Point2::origin(); MAX_MARKERS],
            used: [0; MAX_MARKERS],
        };
        for &c in &self.cands {
            let Some(cb) = blobs.get(c as usize) else {
                continue;
            };
            if cb.gamut != anchor_gamut {
                continue;
            }
            // Prune against the rival bound too, so the rival's cost stays exact
            // whenever it could matter for the ambiguity test.
            let bound = rival_cost;
            let Some((error_px, cost)) = self.walk(
                blobs,
                pred,
                params,
                radius,
                anchor,
                c,
                tree,
                &edge,
                bound,
                &mut scratch,
            ) else {
                continue;
            };
            let w = Walk {
                blob: scratch.blob,
                error_px,
                cost,
            };
            match &best {
                Some((_, b)) if w.cost >= b.cost => {
                    // Competes only if it does not share the best walk's blobs.
                    if !shares_blobs(&b.blob, &w.blob) {
                        rival_cost = rival_cost.min(w.cost);
                    }
                }
                _ => {
                    if let Some((_, b)) = &best {
                        if !shares_blobs(&b.blob, &w.blob) {
                            rival_cost = rival_cost.min(b.cost);
                        }
                    }
                    best = Some((c, w));
                }
            }
        }
        best.map(|(_, w)| Match {
            blob: w.blob,
            error_px: w.error_px,
            cost: w.cost,
            rival_cost,
        })
    }

    /// Eq. (6) from candidate `c` as marker `anchor`, in `scratch` (whose
    /// `blob` then holds the walk's blobs): its error and cost, or `None` when
    /// more than `max_missing` markers are missing or the cost exceeds `bound`.
    /// A walk writes every entry it reads (the anchor first, then each marker
    /// after its parent, in the tree's order) and, when it completes, every
    /// marker's `blob` entry (a tree spans the pattern), so what an earlier walk
    /// left in `scratch` never shows.
    #[allow(clippy::too_many_arguments)]
    fn walk(
        &self,
        blobs: &[Blob],
        pred: &Target,
        params: &MatchParams,
        radius: f64,
        anchor: usize,
        c: u32,
        tree: &[(usize, usize)],
        edge: &[Vector2<f64>; MAX_MARKERS],
        bound: f64,
        scratch: &mut Scratch,
    ) -> Option<(f64, f64)> {
        let cb = blobs.get(c as usize)?;
        let (mut error_px, mut cost) = (0.0, 0.0);
        *scratch.blob.get_mut(anchor)? = Some(c);
        *scratch.pos.get_mut(anchor)? = Point2::new(cb.centroid[0], cb.centroid[1]);
        scratch.used[0] = c;
        let mut n_used = 1usize;
        let mut missing = 0usize;
        for &(child, parent) in tree {
            let p = *scratch.pos.get(parent)? + *edge.get(child)?;
            // A tree's markers each have a gamut; `n_used` only grows with an
            // entry of `used`.
            let (Some(&gamut), Some(used_now)) =
                (pred.gamut.get(child), scratch.used.get(..n_used))
            else {
                debug_assert!(false, "marker {child} or {n_used} used blobs out of range");
                return None;
            };
            match self.grid.nearest(p, radius, gamut, used_now) {
                Some((i, d)) => {
                    let b = blobs.get(i as usize)?;
                    *scratch.pos.get_mut(child)? = Point2::new(b.centroid[0], b.centroid[1]);
                    *scratch.blob.get_mut(child)? = Some(i);
                    if let Some(s) = scratch.used.get_mut(n_used) {
                        *s = i;
                        n_used += 1;
                    }
                    error_px += d;
                    cost += d;
                }
                None => {
                    missing += 1;
                    cost += radius;
                    *scratch.pos.get_mut(child)? = p;
                    *scratch.blob.get_mut(child)? = None;
                }
            }
            if missing > params.max_missing || cost > bound {
                return None;
            }
        }
        Some((error_px, cost))
    }
}

/// A walk's working state (see [`Matcher::walk`]).
struct Scratch {
    /// The blob matched to each canonical marker, `None` where missing.
    blob: [Option<u32>; MAX_MARKERS],
    /// Each marker's position: its blob's centroid, or where it was predicted.
    pos: [Point2<f64>; MAX_MARKERS],
    /// The blobs matched so far, first `n_used` entries.
    used: [u32; MAX_MARKERS],
}

/// Whether two walks use a common blob.
fn shares_blobs(a: &[Option<u32>; MAX_MARKERS], b: &[Option<u32>; MAX_MARKERS]) -> bool {
    a.iter()
        .flatten()
        .any(|x| b.iter().flatten().any(|y| x == y))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pattern::Pattern;
    use proptest::prelude::*;

    /// A one-pixel blob of gamut `gamut` at `c`.
    fn blob(c: [f64; 2], gamut: u8) -> Blob {
        Blob {
            area: 1,
            bbox: [0; 4],
            centroid: c,
            spread: [0.0; 3],
            gamut,
        }
    }

    /// The nearest blob of `cands` within `radius` of `p`, by looking at all of
    /// them: what the grid must answer whatever its cells.
    fn brute(
        blobs: &[Blob],
        cands: &[u32],
        p: Point2<f64>,
        radius: f64,
        gamut: u8,
        used: &[u32],
    ) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        for &i in cands {
            let b = &blobs[i as usize];
            let d2 = (b.centroid[0] - p.x).powi(2) + (b.centroid[1] - p.y).powi(2);
            let better = best.is_none_or(|(bi, bd)| d2 < bd || (d2 == bd && i < bi));
            if d2 <= radius * radius && better && b.gamut == gamut && !used.contains(&i) {
                best = Some((i, d2));
            }
        }
        best.map(|(i, d2)| (i, d2.sqrt()))
    }

    /// Eq. (6) from every candidate as marker `anchor`, each walk from fresh
    /// state and with the brute-force nearest: what `Matcher::search`, whose
    /// walks share one scratch and the grid, must answer. The pruning and the
    /// rival's rule are the search's own.
    fn reference_search(
        blobs: &[Blob],
        cands: &[u32],
        pred: &Target,
        max_missing: usize,
        radius: f64,
        anchor: usize,
    ) -> Option<([Option<u32>; MAX_MARKERS], f64, f64, f64)> {
        let tree = pred.pattern.tree(anchor);
        let mut best: Option<([Option<u32>; MAX_MARKERS], f64, f64)> = None;
        let mut rival = f64::INFINITY;
        for &c in cands {
            let cb = &blobs[c as usize];
            if cb.gamut != pred.gamut[anchor] {
                continue;
            }
            let mut blob = [None; MAX_MARKERS];
            let mut pos = vec![Point2::origin(); pred.pixels.len()];
            let mut used = vec![c];
            blob[anchor] = Some(c);
            pos[anchor] = Point2::new(cb.centroid[0], cb.centroid[1]);
            let (mut error, mut cost, mut missing) = (0.0, 0.0, 0);
            let mut alive = true;
            for &(child, parent) in tree {
                let p = pos[parent] + (pred.pixels[child] - pred.pixels[parent]);
                match brute(blobs, cands, p, radius, pred.gamut[child], &used) {
                    Some((i, d)) => {
                        let b = &blobs[i as usize];
                        pos[child] = Point2::new(b.centroid[0], b.centroid[1]);
                        blob[child] = Some(i);
                        used.push(i);
                        error += d;
                        cost += d;
                    }
                    None => {
                        missing += 1;
                        cost += radius;
                        pos[child] = p;
                    }
                }
                if missing > max_missing || cost > rival {
                    alive = false;
                    break;
                }
            }
            if !alive {
                continue;
            }
            let shares = |a: &[Option<u32>; MAX_MARKERS]| shares_blobs(a, &blob);
            match &best {
                Some((b, _, bc)) if cost >= *bc => {
                    if !shares(b) {
                        rival = rival.min(cost);
                    }
                }
                _ => {
                    if let Some((b, _, bc)) = &best {
                        if !shares(b) {
                            rival = rival.min(*bc);
                        }
                    }
                    best = Some((blob, error, cost));
                }
            }
        }
        best.map(|(b, e, c)| (b, e, c, rival))
    }

    proptest! {
        /// A pattern's markers (some missing, each a few pixels off its
        /// prediction) among clutter of both gamuts: the search from every
        /// anchor finds what walks from fresh state find, blobs, error, cost
        /// and rival alike. Walks that fail midway leave their blobs in the
        /// shared scratch; a later walk that misses a marker there must not
        /// report them.
        #[test]
        fn the_search_answers_as_walks_from_fresh_state(
            present in proptest::collection::vec(0.0f64..1.0, 9),
            jitter in proptest::collection::vec((-6.0f64..6.0, -6.0f64..6.0), 9),
            clutter in proptest::collection::vec((-90.0f64..90.0, -90.0f64..90.0, 0u8..2), 0..40),
            keep in 0.3f64..1.0,
            max_missing in 0usize..4,
            two_gamuts in any::<bool>(),
        ) {
            let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
            let pitch = 30.0;
            // Predicted pixels in canonical order, as the walks index them.
            let pixels: Vec<Point2<f64>> = pattern
                .order()
                .iter()
                .map(|&i| pattern.markers()[i])
                .map(|m| Point2::new(320.0 + m.x / 4.0 * pitch, 240.0 + m.y / 4.0 * pitch))
                .collect();
            // Canonical order puts the RCM first; with two gamuts every other
            // marker is of the second.
            let gamut: Vec<u8> = (0..pixels.len())
                .map(|i| u8::from(two_gamuts && i % 2 == 1))
                .collect();
            let mut blobs = Vec::new();
            for (i, p) in pixels.iter().enumerate() {
                if present[i] < keep {
                    blobs.push(blob([p.x + jitter[i].0, p.y + jitter[i].1], gamut[i]));
                }
            }
            for &(dx, dy, g) in &clutter {
                blobs.push(blob([320.0 + dx, 240.0 + dy], g));
            }
            let pred = Target {
                pixels: &pixels,
                pattern: &pattern,
                gamut: &gamut,
                marker_area_px: 1.0,
            };
            let params = MatchParams { max_missing, ..MatchParams::default() };
            let radius = params.gate_fraction * pitch;
            let mut m = Matcher {
                cands: (0..blobs.len() as u32).collect(),
                ..Matcher::default()
            };
            m.grid.build(&blobs, &m.cands, 640, 480, radius);
            for anchor in 0..pixels.len() {
                let got = m
                    .search(&blobs, &pred, &params, radius, anchor)
                    .map(|w| (w.blob, w.error_px, w.cost, w.rival_cost));
                let want = reference_search(&blobs, &m.cands, &pred, max_missing, radius, anchor);
                prop_assert_eq!(got, want, "anchor {}", anchor);
            }
        }

        /// Whatever the spread of the candidates (a cluster in a corner, or the
        /// whole frame), their number against the cells the gate asks for, and
        /// queries inside, beside or far outside the grid, the grid's nearest is
        /// the brute-force nearest, ties and all.
        #[test]
        fn the_grid_finds_the_nearest_candidate(
            pts in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0u8..2), 0..60),
            spread in 0.01f64..1.0,
            corner in (0.0f64..1.0, 0.0f64..1.0),
            radius in 0.5f64..80.0,
            queries in proptest::collection::vec((-0.3f64..1.3, -0.3f64..1.3), 1..20),
            snap in any::<bool>(),
        ) {
            let (w, h) = (640u32, 480u32);
            let (fw, fh) = (f64::from(w), f64::from(h));
            let at = |u: f64, v: f64| {
                let c = [
                    (corner.0 * (1.0 - spread) + u * spread) * fw,
                    (corner.1 * (1.0 - spread) + v * spread) * fh,
                ];
                // Snapped to whole pixels, centroids tie in distance.
                if snap { [c[0].round(), c[1].round()] } else { c }
            };
            let blobs: Vec<Blob> = pts.iter().map(|&(u, v, g)| blob(at(u, v), g)).collect();
            let cands: Vec<u32> = (0..blobs.len() as u32).collect();
            let mut grid = Grid::default();
            grid.build(&blobs, &cands, w, h, radius);
            // Widened only for want of candidates, and by at most MAX_WIDEN:
            // the cells then number at most CELLS_PER_CANDIDATE a candidate.
            let base = radius.max(MIN_CELL_PX);
            let cells = grid.cols as f64 * grid.rows as f64;
            prop_assert!(grid.cell >= base && grid.cell <= base * MAX_WIDEN);
            prop_assert!(
                grid.cell == base
                    || grid.cell == base * MAX_WIDEN
                    || cells <= (cands.len() as f64 * CELLS_PER_CANDIDATE).max(1.0)
            );
            let used = [0u32, 3];
            for &(u, v) in &queries {
                let p = Point2::new(u * fw, v * fh);
                for gamut in 0..2 {
                    prop_assert_eq!(
                        grid.nearest(p, radius, gamut, &used),
                        brute(&blobs, &cands, p, radius, gamut, &used)
                    );
                }
            }
        }
    }

    /// A query point that is not finite finds nothing, whatever the gate,
    /// one whose square overflows included (its distances would then pass).
    #[test]
    fn points_not_finite_find_nothing() {
        let blobs: Vec<Blob> = [[0.0, 0.0], [5.0, 5.0], [f64::INFINITY, 2.0], [639.0, 479.0]]
            .into_iter()
            .map(|c| blob(c, 0))
            .collect();
        let cands: Vec<u32> = (0..blobs.len() as u32).collect();
        let mut m = Matcher::default();
        m.reserve(blobs.len(), 640, 480);
        m.grid.build(&blobs, &cands, 640, 480, 3.0);
        for radius in [3.0, 1e155, f64::MAX] {
            for p in [
                [f64::NAN, 5.0],
                [f64::INFINITY, 5.0],
                [5.0, f64::NEG_INFINITY],
                [f64::INFINITY, f64::INFINITY],
            ] {
                let p = Point2::new(p[0], p[1]);
                assert_eq!(
                    m.grid.nearest(p, radius, 0, &[]),
                    None,
                    "{p:?}, radius {radius}"
                );
            }
        }
        // A finite point still finds its nearest under the widest gate.
        let p = Point2::new(4.0, 4.0);
        assert_eq!(m.grid.nearest(p, 1e155, 0, &[]).map(|(i, _)| i), Some(1));
    }

    /// Degenerate candidates and gates: NaN, infinite and off-frame
    /// centroids, a one-pixel frame, a gate wider than the frame, the largest
    /// frame. The grid answers as the brute force does, never panics, and
    /// stays within what `Matcher::reserve` reserved (no allocation).
    #[test]
    fn degenerate_grids_stay_within_the_reservation() {
        let odd = [
            [f64::NAN, 3.0],
            [f64::INFINITY, f64::NEG_INFINITY],
            [-50.0, 1e9],
            [0.0, 0.0],
            [5.5, 2.25],
        ];
        for (w, h) in [(1u32, 1u32), (640, 480), (16384, 16384)] {
            for radius in [1e-3, 3.0, 1e7] {
                for n in [0usize, 1, 5, 5000] {
                    let blobs: Vec<Blob> = (0..n)
                        .map(|i| match odd.get(i) {
                            Some(&c) => blob(c, 0),
                            // A cluster in one corner beside the odd ones.
                            None => blob([(i % 70) as f64, (i / 70) as f64], 0),
                        })
                        .collect();
                    let cands: Vec<u32> = (0..n as u32).collect();
                    let mut m = Matcher::default();
                    m.reserve(n, w, h);
                    let caps = (m.grid.start.capacity(), m.grid.cursor.capacity());
                    m.grid.build(&blobs, &cands, w, h, radius);
                    let label = format!("{w}x{h}, radius {radius}, {n} candidates");
                    assert!(
                        m.grid.cols * m.grid.rows <= MAX_GRID_CELLS as usize,
                        "{label}"
                    );
                    assert_eq!(
                        (m.grid.start.capacity(), m.grid.cursor.capacity()),
                        caps,
                        "{label}: the grid grew past its reservation"
                    );
                    for p in [
                        [0.0, 0.0],
                        [5.0, 2.0],
                        [f64::from(w), f64::from(h)],
                        [-9.0, 40.0],
                    ] {
                        let p = Point2::new(p[0], p[1]);
                        let want = brute(&blobs, &cands, p, radius, 0, &[]);
                        assert_eq!(m.grid.nearest(p, radius, 0, &[]), want, "{label}");
                    }
                }
            }
        }
    }
}
