//! Runs of in-gamut pixels, row by row: what the classification hands to the
//! labelling, the refinement and the recovery step.

// Bounds: Frame sides are at most 2^14 (`camera::MAX_SIDE`), so run counts stay
// below 2^28; a run's `x0 <= x1`, and `y - 1` is taken only for `y > 0`.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

/// A horizontal run of pixels `[x0, x1)` on one row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    /// First pixel.
    pub x0: u32,
    /// One past the last pixel.
    pub x1: u32,
}

/// Runs of a whole frame, row by row. Owned by the detector and reused.
#[derive(Debug, Default, Clone)]
pub struct Runs {
    pub(crate) runs: Vec<Run>,
    /// `row_end[y]`: one past the index of row `y`'s last run.
    pub(crate) row_end: Vec<u32>,
}

impl Runs {
    /// Reserves room for the worst case of a `width × height` frame.
    pub(crate) fn reserve_for(&mut self, width: u32, height: u32) {
        self.runs
            .reserve((width as usize / 2 + 1) * height as usize);
        self.row_end.reserve(height as usize);
    }

    /// The runs of row `y` (empty past the last row).
    pub fn row(&self, y: usize) -> &[Run] {
        // Past the last row there are no runs: that answer is the contract, not a
        // stand-in value.
        let Some((before, [end, ..])) = self.row_end.split_at_checked(y) else {
            return &[];
        };
        // Row 0 starts at the first run; every other row where the one before ends.
        let start = before.last().copied().unwrap_or(0);
        // `row_end` only grows and ends at `runs.len()`, so this always holds.
        let Some(row) = self.runs.get(start as usize..*end as usize) else {
            debug_assert!(false, "row {y}: runs {start}..{end} of {}", self.runs.len());
            return &[];
        };
        row
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.row_end.len()
    }
    /// The rows from the first that holds a run to the last that does (empty
    /// when none does): a window's re-cut fills a few rows of the frame's, and
    /// the rows outside it need not be visited.
    pub(crate) fn occupied_rows(&self) -> core::ops::Range<usize> {
        // `row_end` never decreases: rows before the first run end at 0, rows
        // from the last run's on at `runs.len()`.
        let first = self.row_end.partition_point(|&e| e == 0);
        let last = self
            .row_end
            .partition_point(|&e| (e as usize) < self.runs.len());
        first..(last + 1).min(self.row_end.len()).max(first)
    }
    /// Total number of runs.
    pub fn len(&self) -> usize {
        self.runs.len()
    }
    /// Whether there are no runs.
    #[allow(dead_code)] // With `len`, for the `internals` API.
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }
    /// Total pixels in runs.
    pub fn pixels(&self) -> u64 {
        self.runs.iter().map(|r| u64::from(r.x1 - r.x0)).sum()
    }
}

/// A rectangle of a frame, rows `y0..y1` and columns `x0..x1`: where the recovery
/// step looks again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Window {
    pub(crate) y0: u32,
    pub(crate) y1: u32,
    pub(crate) x0: u32,
    pub(crate) x1: u32,
}

impl Window {
    /// The whole of a `width × height` frame.
    pub(crate) fn whole(width: u32, height: u32) -> Self {
        Self {
            y0: 0,
            y1: height,
            x0: 0,
            x1: width,
        }
    }

    /// The part of the window inside `other` (empty, `x0 >= x1` or
    /// `y0 >= y1`, when they do not meet).
    pub(crate) fn within(&self, other: &Window) -> Window {
        Window {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        }
    }

    /// The part of `run` inside the window's columns, if any.
    pub(crate) fn clip(&self, run: &Run) -> Option<Run> {
        let (x0, x1) = (run.x0.max(self.x0), run.x1.min(self.x1));
        (x0 < x1).then_some(Run { x0, x1 })
    }

    /// Each row of `runs` in the window, with its runs clipped to the window, in
    /// order: `f(y, run)`.
    pub(crate) fn for_each_run(&self, runs: &Runs, mut f: impl FnMut(u32, Run)) {
        for y in self.y0..self.y1.min(runs.rows() as u32) {
            for run in runs.row(y as usize) {
                if let Some(r) = self.clip(run) {
                    f(y, r);
                }
            }
        }
    }

    /// Whether a blob's bounding box `[x0, y0, x1, y1]` (inclusive) meets the
    /// window.
    pub(crate) fn meets(&self, bbox: [u32; 4]) -> bool {
        bbox[0] < self.x1 && bbox[2] >= self.x0 && bbox[1] < self.y1 && bbox[3] >= self.y0
    }
}
