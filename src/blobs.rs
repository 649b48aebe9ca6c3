//! Runs → 8-connected components → blobs with area, bounding box and centroid
//! (Eq. 1-3 with I(x, y) = 1 on the binarised gamut).

// Bounds: Run coordinates are below 2^14 (`camera::MAX_SIDE`) and run counts below 2^28,
// so the u32 index arithmetic cannot overflow; moment sums are u64 and stay below
// 2^14·2^14·2^14 = 2^42. Indexing is allowed where the bound is shown beside it
// (`// in bounds:`): `prev[i]`/`cur[j]` are guarded by the loop conditions,
// `parent` has an entry for every run (one-pass: every component) and parents
// point at earlier entries, and component ids index `moments` and `parent`, which
// grow together.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use crate::runs::{Run, Runs};

/// One connected region of in-gamut pixels (made by the detector; fields may be
/// added).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Blob {
    /// Eq. (1): number of pixels.
    pub area: u32,
    /// Inclusive bounding box `[x_min, y_min, x_max, y_max]`.
    pub bbox: [u32; 4],
    /// Eq. (2)-(3): centre of gravity, pixel-centre coordinates.
    pub centroid: [f64; 2],
    /// Central second moments `[σxx, σyy, σxy]` of the blob's pixels, px²: its
    /// spread, which tells a blur streak (and markers merged by one) from a marker.
    pub spread: [f64; 3],
    /// Index of the gamut whose pixels make up the blob (0 unless markers carry
    /// their own colours).
    pub gamut: u8,
}

/// Integer moments of one component, summed exactly.
#[derive(Debug, Clone, Copy)]
struct Moments {
    area: u64,
    sum_x: u64,
    sum_y: u64,
    sum_xx: u64,
    sum_yy: u64,
    sum_xy: u64,
    bbox: [u32; 4],
}

impl Moments {
    const ZERO: Self = Self {
        area: 0,
        sum_x: 0,
        sum_y: 0,
        sum_xx: 0,
        sum_yy: 0,
        sum_xy: 0,
        bbox: [u32::MAX, u32::MAX, 0, 0],
    };

    /// Adds run `[x0, x1)` of row `y`.
    #[inline(always)]
    fn add_run(&mut self, run: Run, y: u32) {
        let len = u64::from(run.x1 - run.x0);
        // Σx over [x0, x1) = len·(x0 + x1 − 1)/2, exact in integers.
        let sx = len * (u64::from(run.x0) + u64::from(run.x1) - 1) / 2;
        let yy = u64::from(y);
        self.area += len;
        self.sum_x += sx;
        self.sum_y += len * yy;
        self.sum_xx += sum_squares(u64::from(run.x0), len);
        self.sum_yy += len * yy * yy;
        self.sum_xy += sx * yy;
        self.bbox[0] = self.bbox[0].min(run.x0);
        self.bbox[1] = self.bbox[1].min(y);
        self.bbox[2] = self.bbox[2].max(run.x1 - 1);
        self.bbox[3] = self.bbox[3].max(y);
    }

    /// Adds another component's moments (two parts found to touch).
    fn merge(&mut self, o: &Self) {
        self.area += o.area;
        self.sum_x += o.sum_x;
        self.sum_y += o.sum_y;
        self.sum_xx += o.sum_xx;
        self.sum_yy += o.sum_yy;
        self.sum_xy += o.sum_xy;
        self.bbox[0] = self.bbox[0].min(o.bbox[0]);
        self.bbox[1] = self.bbox[1].min(o.bbox[1]);
        self.bbox[2] = self.bbox[2].max(o.bbox[2]);
        self.bbox[3] = self.bbox[3].max(o.bbox[3]);
    }

    fn blob(&self, gamut: u8) -> Blob {
        let a = self.area as f64;
        let (cx, cy) = (self.sum_x as f64 / a, self.sum_y as f64 / a);
        Blob {
            area: u32::try_from(self.area).unwrap_or(u32::MAX),
            bbox: self.bbox,
            centroid: [cx, cy],
            spread: [
                self.sum_xx as f64 / a - cx * cx,
                self.sum_yy as f64 / a - cy * cy,
                self.sum_xy as f64 / a - cx * cy,
            ],
            gamut,
        }
    }
}

/// `Σ x²` over the `len` values from `x0`, exact (`x0 + len` below 2^15):
/// `len·x0² + x0·len(len − 1) + (len − 1)len(2len − 1)/6`, one division where
/// the difference of two sums from 0 takes two, and no branch.
fn sum_squares(x0: u64, len: u64) -> u64 {
    // (len − 1)·len is even and (len − 1)·len·(2len − 1) divisible by 6 for
    // every len; `len` is at least 1 for a run, and 0 gives 0 (the wrapped
    // factor is multiplied by 0).
    let m = len.wrapping_sub(1).wrapping_mul(len);
    len * x0 * x0 + x0 * m + m.wrapping_mul(2 * len).wrapping_sub(m) / 6
}

/// Connected-component labelling on runs with union-find. Owns its buffers.
#[derive(Debug, Default)]
pub(crate) struct Labeller {
    parent: Vec<u32>,
    /// Run index → its component: in the one-pass labelling the component the
    /// run joined (which may since have merged into another), in the run-wise
    /// one the blob index (after flattening).
    blob_of: Vec<u32>,
    moments: Vec<Moments>,
    /// Runs and components [`Labeller::reserve`] made room for: a frame within
    /// both is labelled in one pass without allocating.
    room_runs: usize,
    room_blobs: usize,
}

/// `blob_of` mark of a component found past the blob limit.
const OVERFLOW: u32 = u32::MAX - 1;

/// The root of `i`'s component, halving the path on the way. `i` must be an
/// index of `parent`.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    loop {
        // in bounds: `i` is an index of `parent` (the caller's, then a parent's,
        // and parents only point at earlier entries of the same buffer).
        let p = parent[i as usize];
        if p == i {
            return i;
        }
        // in bounds: `p` is a parent.
        let gp = parent[p as usize];
        parent[i as usize] = gp;
        i = gp;
    }
}

impl Labeller {
    /// Reserves room for `runs` runs and `blobs` components, so that labelling
    /// never allocates afterwards.
    pub(crate) fn reserve(&mut self, runs: usize, blobs: usize) {
        self.room_runs = runs;
        self.room_blobs = blobs.saturating_add(1);
        self.parent.reserve(runs);
        self.blob_of.reserve(runs);
        self.moments.reserve(self.room_blobs);
    }

    /// Labels `runs` into `blobs` (appended to). Returns the number of components
    /// found; when `blobs` would then hold more than `max_blobs`, nothing is added,
    /// so no caller can mistake a truncated list for the whole.
    ///
    /// The one-pass labelling runs when the runs fit the room reserved; when more
    /// components start than there is room for (frames with more blobs than the
    /// limit, mostly) it stops and the run-wise labelling decides. Both give the
    /// same blobs in the same order.
    pub(crate) fn label(
        &mut self,
        runs: &Runs,
        height: u32,
        max_blobs: usize,
        gamut: u8,
        blobs: &mut Vec<Blob>,
    ) -> usize {
        let one_pass = if runs.len() <= self.room_runs {
            self.label_one_pass(self.room_blobs, runs, height, max_blobs, gamut, blobs)
        } else {
            None
        };
        match one_pass {
            Some(count) => count,
            None => self.label_by_runs(runs, height, max_blobs, gamut, blobs),
        }
    }

    /// One sweep over the runs: each run takes the component of the previous
    /// row's runs it touches (merging them when it touches several) or starts a
    /// new one, and adds its moments to it at once. Components are numbered as
    /// they start, so the smallest number of a merged component is that of its
    /// first run in raster order, and blobs come out in the order
    /// [`Labeller::label_by_runs`] gives. `None`, with `blobs` untouched, when
    /// more than `room` components start. Allocates only past the room
    /// [`Labeller::reserve`] made.
    pub(crate) fn label_one_pass(
        &mut self,
        room: usize,
        runs: &Runs,
        height: u32,
        max_blobs: usize,
        gamut: u8,
        blobs: &mut Vec<Blob>,
    ) -> Option<usize> {
        self.parent.clear();
        self.moments.clear();
        // blob_of[run]: the component the run joined (maybe merged away since).
        self.blob_of.clear();
        let mut merges = 0usize;
        let mut prev_base = 0usize;
        let mut prev: &[Run] = &[];
        // Rows before the first run and after the last add nothing; the row
        // before the first holds no run, so `prev` starts right.
        let rows = runs.occupied_rows();
        for y in rows.start..rows.end.min(height as usize) {
            let cur = runs.row(y);
            let cur_base = prev_base + prev.len();
            let mut i = 0usize;
            for b in cur {
                // Previous-row runs ending left of b (not even diagonally
                // touching) cannot touch later runs of this row either.
                while prev.get(i).is_some_and(|a| a.x1 < b.x0) {
                    i += 1;
                }
                let mut id = u32::MAX;
                let mut k = i;
                while let Some(a) = prev.get(k) {
                    if a.x0 > b.x1 {
                        break;
                    }
                    // in bounds: `blob_of` has an entry for every run before this
                    // row's, and `prev_base + k` is one of the previous row's.
                    let r = find(&mut self.parent, self.blob_of[prev_base + k]);
                    if id == u32::MAX {
                        id = r;
                    } else if r != id {
                        // Two components meet: the later-started one joins the
                        // earlier, moments and all.
                        let (keep, gone) = (id.min(r), id.max(r));
                        // in bounds: both are roots `find` returned, component ids.
                        self.parent[gone as usize] = keep;
                        let m = self.moments[gone as usize];
                        self.moments[keep as usize].merge(&m);
                        merges += 1;
                        id = keep;
                    }
                    k += 1;
                }
                if id == u32::MAX {
                    if self.moments.len() >= room {
                        return None;
                    }
                    id = self.moments.len() as u32;
                    self.moments.push(Moments::ZERO);
                    self.parent.push(id);
                }
                self.blob_of.push(id);
                // in bounds: `id` is a root `find` returned or the component
                // just pushed.
                self.moments[id as usize].add_run(*b, y as u32);
            }
            prev_base = cur_base;
            prev = cur;
        }
        let count = self.moments.len() - merges;
        if blobs.len().saturating_add(count) > max_blobs {
            return Some(count);
        }
        blobs.extend(
            self.moments
                .iter()
                .zip(self.parent.iter().enumerate())
                .filter(|(_, (i, &p))| p as usize == *i)
                .map(|(m, _)| m.blob(gamut)),
        );
        Some(count)
    }

    /// Union-find over the runs themselves, then moments in a second sweep: the
    /// labelling for any number of components (memory bounded by `max_blobs`).
    pub(crate) fn label_by_runs(
        &mut self,
        runs: &Runs,
        height: u32,
        max_blobs: usize,
        gamut: u8,
        blobs: &mut Vec<Blob>,
    ) -> usize {
        let n = runs.runs.len();
        self.parent.clear();
        self.parent.extend(0..n as u32);
        // Union runs that touch 8-connectedly across consecutive rows: a two-pointer
        // sweep, linear in the number of runs.
        let mut prev_base = 0usize;
        for y in 1..height as usize {
            let prev = runs.row(y - 1);
            let cur = runs.row(y);
            let cur_base = prev_base + prev.len();
            let (mut i, mut j) = (0usize, 0usize);
            // Root of the current run `j`, once it has touched the previous row (a
            // run's root can only change through its own unions, made here).
            let mut root_j: Option<(usize, u32)> = None;
            while i < prev.len() && j < cur.len() {
                let (a, b) = (prev[i], cur[j]);
                if a.x0 <= b.x1 && b.x0 <= a.x1 {
                    let ra = find(&mut self.parent, (prev_base + i) as u32);
                    let rb = match root_j {
                        Some((k, r)) if k == j => find(&mut self.parent, r),
                        // Untouched so far: a singleton, its own root.
                        _ => (cur_base + j) as u32,
                    };
                    let root = ra.min(rb);
                    if ra != rb {
                        // in bounds: both are roots `find` returned, run indices.
                        self.parent[ra.max(rb) as usize] = root;
                    }
                    root_j = Some((j, root));
                }
                // Advance whichever run ends first; on a tie both may still touch
                // the other row's next run, so advance the previous-row one.
                // Without a branch: on clutter the outcome is a coin toss.
                let step_i = usize::from(a.x1 <= b.x1);
                i += step_i;
                j += 1 - step_i;
            }
            prev_base = cur_base;
        }
        // Every parent has a smaller index, so one forward sweep leaves each run
        // pointing straight at its root.
        for i in 0..n {
            // in bounds: `parent` has the `n` runs' entries, and `p <= i`.
            let p = self.parent[i] as usize;
            self.parent[i] = self.parent[p];
        }
        // Accumulate exact integer moments per component.
        self.blob_of.clear();
        self.blob_of.resize(n, u32::MAX);
        self.moments.clear();
        let cap = max_blobs.saturating_sub(blobs.len()).saturating_add(1);
        let mut count = 0usize;
        let mut base = 0usize;
        for y in 0..height as usize {
            let row = runs.row(y);
            for (k, run) in row.iter().enumerate() {
                // in bounds: `idx` counts the runs of the rows so far, below
                // `n`, the length of `parent` and `blob_of`; a root is a run index.
                let idx = base + k;
                let root = self.parent[idx] as usize;
                let blob = match self.blob_of[root] {
                    OVERFLOW => continue,
                    u32::MAX => {
                        count += 1;
                        // Past the limit only count components, so memory stays
                        // bounded by `max_blobs` whatever the frame holds.
                        if self.moments.len() >= cap {
                            self.blob_of[root] = OVERFLOW;
                            continue;
                        }
                        let b = self.moments.len();
                        self.moments.push(Moments::ZERO);
                        self.blob_of[root] = b as u32;
                        b
                    }
                    b => b as usize,
                };
                self.blob_of[idx] = blob as u32;
                // in bounds: `blob` is an index of `moments`, pushed above.
                self.moments[blob].add_run(*run, y as u32);
            }
            base += row.len();
        }
        if blobs.len().saturating_add(count) > max_blobs {
            return count;
        }
        blobs.extend(self.moments.iter().map(|m| m.blob(gamut)));
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::Run;

    /// Builds runs from a literal mask, one string a row, `#` in gamut.
    fn runs_of(rows: &[&str]) -> Runs {
        let mut r = Runs::default();
        for row in rows {
            let mut start = None;
            for (x, c) in row.chars().chain(std::iter::once('.')).enumerate() {
                match (c == '#', start) {
                    (true, None) => start = Some(x as u32),
                    (false, Some(s)) => {
                        r.runs.push(Run {
                            x0: s,
                            x1: x as u32,
                        });
                        start = None;
                    }
                    _ => {}
                }
            }
            r.row_end.push(r.runs.len() as u32);
        }
        r
    }

    #[test]
    fn eight_connected_components_and_moments() {
        let rows = ["##....#", "..#...#", "...#...", "......#", "##.#.##"];
        let runs = runs_of(&rows);
        let mut l = Labeller::default();
        let mut blobs = Vec::new();
        let n = l.label(&runs, rows.len() as u32, 100, 0, &mut blobs);
        assert_eq!(n, 5, "{blobs:?}");
        // The diagonal chain ##, #, # is one blob of 4 pixels.
        let chain = blobs.iter().find(|b| b.bbox == [0, 0, 3, 2]).unwrap();
        assert_eq!(chain.area, 4);
        assert!(
            (chain.centroid[0] - 1.5).abs() < 1e-12 && (chain.centroid[1] - 0.75).abs() < 1e-12
        );
        let total: u32 = blobs.iter().map(|b| b.area).sum();
        assert_eq!(
            total,
            rows.iter()
                .map(|r| r.matches('#').count() as u32)
                .sum::<u32>()
        );
    }

    #[test]
    fn u_shape_merges() {
        let rows = ["#...#", "#...#", "#####"];
        let runs = runs_of(&rows);
        let mut blobs = Vec::new();
        assert_eq!(Labeller::default().label(&runs, 3, 10, 0, &mut blobs), 1);
        assert_eq!(blobs[0].area, 9);
    }

    #[test]
    fn too_many_blobs_leaves_list_empty() {
        let rows = ["#.#.#.#", ".......", "#.#.#.#"];
        let runs = runs_of(&rows);
        for room in [0, 5, 100] {
            let mut l = Labeller::default();
            l.reserve(runs.len(), room);
            let mut blobs = Vec::new();
            assert_eq!(l.label(&runs, 3, 5, 0, &mut blobs), 8, "room {room}");
            assert!(blobs.is_empty());
        }
    }

    /// Components that start apart and meet further down (a comb, a U, a W) merge
    /// in the one-pass labelling with their moments.
    #[test]
    fn one_pass_merges_components_that_meet_later() {
        let rows = [
            "#.#.#...#.#",
            "#.#.#...#.#",
            "#####....#.",
            "....#...#..",
            "....######.",
        ];
        let blobs = one_pass_as_run_wise(&runs_of(&rows));
        assert_eq!(blobs.len(), 1);
        assert_eq!(blobs[0].area, 24);
    }

    /// The one-pass labelling of `runs` (all its rows, room for 100 blobs),
    /// asserted equal to the run-wise labelling's count and blobs; its blobs.
    fn one_pass_as_run_wise(runs: &Runs) -> Vec<Blob> {
        let height = runs.rows() as u32;
        let mut reference = Vec::new();
        let n = Labeller::default().label_by_runs(runs, height, 100, 0, &mut reference);
        let mut l = Labeller::default();
        l.reserve(runs.len(), 100);
        let mut blobs = Vec::new();
        assert_eq!(
            l.label_one_pass(101, runs, height, 100, 0, &mut blobs),
            Some(n)
        );
        assert_eq!(blobs, reference);
        blobs
    }

    /// The closed form of a run's Σx² against the sum itself, for runs at the
    /// frame's left edge, of one pixel, and reaching the largest side.
    #[test]
    fn a_runs_sum_of_squares_is_the_sum() {
        for (x0, len) in [
            (0u64, 0u64),
            (0, 1),
            (0, 7),
            (5, 1),
            (5, 2),
            (13, 100),
            (16_000, 383),
            (1, 16_382),
        ] {
            let want: u64 = (x0..x0 + len).map(|x| x * x).sum();
            assert_eq!(sum_squares(x0, len), want, "x0 {x0}, len {len}");
        }
    }

    /// A window's re-cut fills a few rows of the frame's: the one-pass
    /// labelling visits only the rows from the first run to the last, and gives
    /// what the run-wise labelling over every row gives (rows, blobs and their
    /// moments, in frame coordinates).
    #[test]
    fn one_pass_over_the_occupied_rows_only() {
        let rows = [
            ".......", ".......", "..##...", ".#..#..", "....##.", ".......", "#......", ".......",
            ".......",
        ];
        let runs = runs_of(&rows);
        assert_eq!(runs.occupied_rows(), 2..7);
        assert_eq!(one_pass_as_run_wise(&runs).len(), 2);
        // No run at all, and runs on the first and last rows only.
        assert_eq!(runs_of(&["...", "..."]).occupied_rows(), 2..2);
        assert_eq!(runs_of(&["#..", "...", "..#"]).occupied_rows(), 0..3);
        assert_eq!(Runs::default().occupied_rows(), 0..0);
    }

    /// On random masks the components equal an 8-connected flood fill's: count,
    /// areas, boxes and centroids.
    #[test]
    fn matches_flood_fill_on_random_masks() {
        let (w, h) = (61usize, 37usize);
        let mut seed = 7u64;
        for density in [10u64, 30, 50, 70] {
            let mut mask = vec![false; w * h];
            for m in mask.iter_mut() {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                *m = (seed >> 33) % 100 < density;
            }
            let rows: Vec<String> = (0..h)
                .map(|y| {
                    (0..w)
                        .map(|x| if mask[y * w + x] { '#' } else { '.' })
                        .collect()
                })
                .collect();
            let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
            let runs = runs_of(&refs);
            let mut blobs = Vec::new();
            // The run-wise labelling; the one-pass labelling with room; and with
            // room for too few components, the one-pass labelling giving up
            // midway. All three give the same blobs, in the same order, bit for
            // bit.
            let n = Labeller::default().label_by_runs(&runs, h as u32, 100_000, 0, &mut blobs);
            for blob_room in [100_000, 3] {
                let mut l = Labeller::default();
                l.reserve(runs.len(), blob_room);
                let mut again = Vec::new();
                assert_eq!(l.label(&runs, h as u32, 100_000, 0, &mut again), n);
                assert_eq!(again, blobs, "density {density}, room {blob_room}");
                let mut fresh = Labeller::default();
                fresh.reserve(runs.len(), blob_room);
                let one_pass = fresh.label_one_pass(
                    blob_room + 1,
                    &runs,
                    h as u32,
                    100_000,
                    0,
                    &mut Vec::new(),
                );
                // Components may start apart and merge, so room for fewer starts
                // than components is certain to give up, room for more may not.
                match one_pass {
                    Some(count) => assert_eq!(count, n),
                    None => assert!(blob_room < 100_000, "gave up with room to spare"),
                }
                if blob_room < n {
                    assert_eq!(one_pass, None, "density {density}");
                }
            }
            // Flood fill reference, components in raster order of first pixel.
            let mut seen = vec![false; w * h];
            let mut want = Vec::new();
            for start in 0..w * h {
                if !mask[start] || seen[start] {
                    continue;
                }
                let (mut area, mut sx, mut sy) = (0u64, 0u64, 0u64);
                let mut pts = Vec::new();
                let mut bbox = [u32::MAX, u32::MAX, 0, 0];
                let mut stack = vec![start];
                seen[start] = true;
                while let Some(i) = stack.pop() {
                    let (x, y) = (i % w, i / w);
                    area += 1;
                    sx += x as u64;
                    sy += y as u64;
                    pts.push((x as f64, y as f64));
                    bbox = [
                        bbox[0].min(x as u32),
                        bbox[1].min(y as u32),
                        bbox[2].max(x as u32),
                        bbox[3].max(y as u32),
                    ];
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                                continue;
                            }
                            let j = ny as usize * w + nx as usize;
                            if mask[j] && !seen[j] {
                                seen[j] = true;
                                stack.push(j);
                            }
                        }
                    }
                }
                let (mx, my) = (sx as f64 / area as f64, sy as f64 / area as f64);
                let n = pts.len() as f64;
                let sxx = pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>() / n;
                let syy = pts.iter().map(|p| (p.1 - my).powi(2)).sum::<f64>() / n;
                let sxy = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / n;
                want.push((area as u32, bbox, [mx, my], [sxx, syy, sxy]));
            }
            assert_eq!(n, want.len(), "density {density}");
            let mut got: Vec<_> = blobs
                .iter()
                .map(|b| (b.area, b.bbox, b.centroid, b.spread))
                .collect();
            type Row = (u32, [u32; 4], [f64; 2], [f64; 3]);
            let key = |t: &Row| (t.1[1], t.1[0], t.1[3], t.1[2], t.0);
            got.sort_by_key(key);
            want.sort_by_key(key);
            for (g, e) in got.iter().zip(&want) {
                assert_eq!((g.0, g.1), (e.0, e.1), "density {density}");
                // Both divide the same exact integer sums: equal bit for bit.
                assert_eq!(g.2, e.2, "centroid, density {density}");
                for k in 0..3 {
                    assert!((g.3[k] - e.3[k]).abs() < 1e-6, "spread {k}: {g:?} {e:?}");
                }
            }
        }
    }
}
