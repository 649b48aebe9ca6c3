//! RCM detection (Section 3.1.3, Eq. 6): every candidate blob is tried as the RCM;
//! the pattern tree is walked from it, each next marker predicted by the projected
//! edge vector from its parent's matched blob and matched to the nearest blob. The
//! candidate with the smallest summed error is the RCM.

use nalgebra::Point2;

use crate::blobs::Blob;
use crate::error::{Error, Result};
use crate::pattern::MAX_MARKERS;

/// Matching parameters. `Default` suits the paper's 3×3 pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchParams {
    /// Search radius around each predicted marker, as a fraction of the shortest
    /// predicted edge of the pattern graph: the paper's tolerance beyond which a
    /// candidate fails. Below 0.5 no blob can serve two neighbouring predictions.
    pub gate_fraction: f64,
    /// Blob areas accepted as markers, relative to the area predicted from the pose
    /// and marker size: `(low, high)`.
    pub area_ratio: (f64, f64),
    /// Non-RCM markers that may be missing from a match (each costs the gate radius).
    pub max_missing: usize,
    /// Components in one frame beyond which the detector gives up on the frame.
    pub max_blobs: usize,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            gate_fraction: 0.35,
            area_ratio: (0.2, 4.0),
            max_missing: 0,
            max_blobs: 100_000,
        }
    }
}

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
        if !(self.gate_fraction > 0.0 && self.gate_fraction <= 0.5) {
            return bad("gate_fraction", self.gate_fraction, "in (0, 0.5]");
        }
        let (lo, hi) = self.area_ratio;
        if !(lo.is_finite() && lo >= 0.0) {
            return bad("area_ratio low", lo, "finite and >= 0");
        }
        if !(hi.is_finite() && hi > lo) {
            return bad("area_ratio high", hi, "finite and above the low bound");
        }
        if self.max_missing + 2 > markers {
            return bad(
                "max_missing",
                self.max_missing as f64,
                "at most the marker count minus 2",
            );
        }
        if self.max_blobs == 0 || self.max_blobs > MAX_BLOBS_LIMIT {
            return bad("max_blobs", self.max_blobs as f64, "in 1..=4194304");
        }
        Ok(())
    }
}

/// The best match of one frame, in canonical marker order.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Match {
    /// Blob index of the RCM.
    pub rcm_blob: usize,
    /// Matched blob per canonical marker, `None` when missing.
    pub blob: [Option<u32>; MAX_MARKERS],
    /// Eq. (6) sum of distances between predictions and matched blobs, pixels
    /// (missing markers excluded).
    pub error_px: f64,
    pub matched: usize,
    /// Ranking cost: the error plus the gate radius per missing marker.
    pub cost: f64,
}

/// Uniform grid over candidate blob centroids for nearest-neighbour queries, so
/// matching is linear in the number of blobs. Cells are the gate radius wide.
#[derive(Debug, Default)]
struct Grid {
    cell: f64,
    cols: usize,
    rows: usize,
    /// Prefix offsets of each cell's entries in `items` (`cols·rows + 1` long).
    start: Vec<u32>,
    items: Vec<u32>,
}

/// The grid never has more cells than this, whatever the gate: bounds its memory.
const MAX_GRID_CELLS: f64 = (1u32 << 20) as f64;

impl Grid {
    fn build(&mut self, blobs: &[Blob], cands: &[u32], width: u32, height: u32, radius: f64) {
        let (w, h) = (f64::from(width), f64::from(height));
        let mut cell = radius.max(1.0);
        if (w / cell).ceil() * (h / cell).ceil() > MAX_GRID_CELLS {
            cell = (w * h / MAX_GRID_CELLS).sqrt().ceil() + 1.0;
        }
        self.cell = cell;
        self.cols = ((w / cell).ceil() as usize).max(1);
        self.rows = ((h / cell).ceil() as usize).max(1);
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
        for k in 0..ncell {
            let prev = self.start.get(k).copied().unwrap_or(0);
            if let Some(s) = self.start.get_mut(k + 1) {
                *s += prev;
            }
        }
        self.items.clear();
        self.items.resize(cands.len(), 0);
        // Fill with a moving cursor per cell (the prefix array shifted by one).
        let mut cursor: Vec<u32> = Vec::new();
        cursor.extend_from_slice(self.start.get(..ncell).unwrap_or(&[]));
        for &c in cands {
            if let Some(b) = blobs.get(c as usize) {
                let k = self.cell_of(b.centroid);
                if let Some(cur) = cursor.get_mut(k) {
                    if let Some(slot) = self.items.get_mut(*cur as usize) {
                        *slot = c;
                    }
                    *cur += 1;
                }
            }
        }
    }

    fn cell_of(&self, p: [f64; 2]) -> usize {
        let cx = ((p[0].max(0.0) / self.cell) as usize).min(self.cols - 1);
        let cy = ((p[1].max(0.0) / self.cell) as usize).min(self.rows - 1);
        cy * self.cols + cx
    }

    /// Nearest candidate within `radius` of `p` that is not in `used`.
    fn nearest(
        &self,
        blobs: &[Blob],
        p: Point2<f64>,
        radius: f64,
        used: &[u32],
    ) -> Option<(u32, f64)> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return None;
        }
        let c = self.cell;
        let x0 = ((p.x - radius) / c).floor().max(0.0) as usize;
        let y0 = ((p.y - radius) / c).floor().max(0.0) as usize;
        let x1 = (((p.x + radius) / c).floor().max(0.0) as usize).min(self.cols - 1);
        let y1 = (((p.y + radius) / c).floor().max(0.0) as usize).min(self.rows - 1);
        let r2 = radius * radius;
        let mut best: Option<(u32, f64)> = None;
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let k = cy * self.cols + cx;
                let (s, e) = (
                    self.start.get(k).copied().unwrap_or(0) as usize,
                    self.start.get(k + 1).copied().unwrap_or(0) as usize,
                );
                for &i in self.items.get(s..e).unwrap_or(&[]) {
                    let Some(b) = blobs.get(i as usize) else {
                        continue;
                    };
                    let (dx, dy) = (b.centroid[0] - p.x, b.centroid[1] - p.y);
                    let d2 = dx * dx + dy * dy;
                    // Ties go to the lower blob index, so the result does not depend
                    // on the order cells are visited in.
                    let better = match best {
                        None => true,
                        Some((bi, bd)) => d2 < bd || (d2 == bd && i < bi),
                    };
                    if d2 <= r2 && better && !used.contains(&i) {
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
pub(crate) struct Prediction<'a> {
    /// Predicted pixels in canonical order (Eq. 5).
    pub pixels: &'a [Point2<f64>],
    /// Spanning tree `(child, parent)` in walk order.
    pub tree: &'a [(usize, usize)],
    /// Predicted marker area in pixels².
    pub marker_area_px: f64,
}

impl Matcher {
    /// Candidate blobs (area-gated), for the overlay and the reasons.
    pub(crate) fn candidates(&self) -> &[u32] {
        &self.cands
    }

    /// Eq. (6) over every candidate; `None` when no candidate completes the walk.
    pub(crate) fn run(
        &mut self,
        blobs: &[Blob],
        pred: &Prediction,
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
        // Gate: a fraction of the shortest predicted edge.
        let mut edge = [nalgebra::Vector2::zeros(); MAX_MARKERS];
        let mut shortest = f64::INFINITY;
        for &(c, p) in pred.tree {
            if let (Some(pc), Some(pp), Some(e)) =
                (pred.pixels.get(c), pred.pixels.get(p), edge.get_mut(c))
            {
                *e = pc - pp;
                shortest = shortest.min(e.norm());
            }
        }
        let radius = params.gate_fraction * shortest;
        if !(radius.is_finite() && radius > 0.0) {
            return None;
        }
        self.grid.build(blobs, &self.cands, width, height, radius);

        let mut best: Option<Match> = None;
        let mut used = [0u32; MAX_MARKERS];
        let mut pos = [Point2::origin(); MAX_MARKERS];
        for &c in &self.cands {
            let Some(rcm) = blobs.get(c as usize) else {
                continue;
            };
            let mut m = Match {
                rcm_blob: c as usize,
                blob: [None; MAX_MARKERS],
                error_px: 0.0,
                matched: 1,
                cost: 0.0,
            };
            m.blob[0] = Some(c);
            pos[0] = Point2::new(rcm.centroid[0], rcm.centroid[1]);
            used[0] = c;
            let mut n_used = 1usize;
            let mut missing = 0usize;
            let mut cost = 0.0;
            let mut ok = true;
            for &(child, parent) in pred.tree {
                let (Some(&pp), Some(&e)) = (pos.get(parent), edge.get(child)) else {
                    ok = false;
                    break;
                };
                let p = pp + e;
                match self
                    .grid
                    .nearest(blobs, p, radius, used.get(..n_used).unwrap_or(&[]))
                {
                    Some((i, d)) => {
                        let Some(b) = blobs.get(i as usize) else {
                            continue;
                        };
                        if let Some(s) = pos.get_mut(child) {
                            *s = Point2::new(b.centroid[0], b.centroid[1]);
                        }
                        if let Some(s) = m.blob.get_mut(child) {
                            *s = Some(i);
                        }
                        if let Some(s) = used.get_mut(n_used) {
                            *s = i;
                            n_used += 1;
                        }
                        m.error_px += d;
                        m.matched += 1;
                        cost += d;
                    }
                    None => {
                        missing += 1;
                        cost += radius;
                        if let Some(s) = pos.get_mut(child) {
                            *s = p;
                        }
                    }
                }
                // Prune: this candidate can no longer beat the best one.
                let beaten = best.as_ref().is_some_and(|b| cost > b.cost);
                if missing > params.max_missing || beaten {
                    ok = false;
                    break;
                }
            }
            let better = best.as_ref().is_none_or(|b| cost < b.cost);
            if ok && better {
                m.cost = cost;
                best = Some(m);
            }
        }
        best
    }
}
