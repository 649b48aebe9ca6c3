//! The pattern when motion blur has merged its markers into streaks.
//!
//! A blur longer than the marker pitch smears neighbouring markers into each other:
//! along the blur the colour never dips between them (the two ramps add up to
//! about the plateau), so no threshold splits them and the marker-by-marker match
//! of Eq. (6) has too few blobs. But blur moves no mass, and it moves it along one
//! line only: the pixels of the blurred pattern keep the markers' centre of mass,
//! and across the blur their spread stays the layout's (along it, merging fills
//! the gaps and the streak ends add length, so the spread there may go either
//! way). So this finds a group of blobs, isolated from other colour and drawn out
//! along one common direction, whose spread across that direction is the predicted
//! layout's, and reports the RCM at the group's centre of mass less the predicted
//! offset between the two. Where the group lies is not compared with the
//! prediction (the ordinary match does not gate position either).

// Bounds: loops run over the blob list and a fixed number of seeds; all arithmetic is
// f64.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::Point2;

use crate::blobs::Blob;
use crate::runs::Window;

/// Smallest blob that seeds a search, in marker areas.
const MIN_SEED_SIDES2: f64 = 0.5;
/// Largest blobs tried as a starting point.
const MAX_SEEDS: usize = 32;
/// Blob visits the search may make in all (each seed's steps visit every blob):
/// fewer seeds on frames with many blobs keep a failing search to a few ms.
const MAX_VISITS: usize = 4_000_000;
/// Centre-of-mass steps from a seed; the window is the pattern's size, so a seed
/// inside the pattern settles in two or three.
const STEPS: usize = 6;
/// Longest blur considered, in marker sides (R = 0.03 at the flight camera's 15 px
/// markers is about 2.6 sides).
const MAX_BLUR_SIDES: f64 = 4.0;
/// How far the spread across the blur may differ from the layout's, as a fraction
/// of the layout's variance per axis: room for thresholding, perspective and noise,
/// small next to what a missing or extra marker changes (about 1/n of it, each).
const SHAPE_TOLERANCE: f64 = 0.08;
/// How much the spread along the blur may shrink, as a fraction of the layout's
/// variance per axis: markers merged without lengthening (a bar 2·pitch + side long
/// in place of three markers) lose about a quarter.
const MAX_SHRINK: f64 = 0.4;
/// Colour area just outside the group, as a fraction of the group's: more means the
/// group is part of something larger.
const MAX_SURROUNDING: f64 = 0.05;
/// The group's area against a marker side s and the longest blur considered L
/// (`MAX_BLUR_SIDES` sides): at least this
/// fraction of n·s² (a streak's faint ends fall below the threshold)...
const MIN_AREA: f64 = 0.3;
/// ...and at most this multiple of n·s·(s + L).
const MAX_AREA: f64 = 1.6;
/// Least share of a group's area in blobs drawn out along one common direction (the
/// area-weighted mean of each blob's doubled orientation, weighted by how elongated
/// it is): streaks all point along the blur, clutter points anywhere.
const MIN_COHERENCE: f64 = 0.45;
/// Most of its spread ellipse a group may fill: a solid shape of spread σ1, σ2 has
/// area 4π·σ1·σ2 (fill 1; a rectangle 0.95), while a pattern keeps gaps between
/// its rows of streaks (about 0.3 to 0.6).
const MAX_FILL: f64 = 0.8;

/// The pattern found as a blur-merged group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StreakFit {
    /// The RCM's pixel.
    pub rcm_px: [f64; 2],
    /// Direction of the blur, degrees in the image (x right, y down), 0..180.
    pub blur_deg: f64,
    /// The group's centre of mass (its pixels, unweighted) and the box around its
    /// blobs, for a weighted centroid over the group's pixels.
    pub centre_px: [f64; 2],
    pub bbox: [u32; 4],
    /// Root of the spread across the blur beyond the layout's, pixels: how far
    /// from pattern-shaped the group is.
    pub residual_px: f64,
}

/// Whether `v` lies in `[lo, hi]`; false for NaN, so every test written with it
/// rejects a non-finite quantity.
fn within(v: f64, lo: f64, hi: f64) -> bool {
    v >= lo && v <= hi
}

/// Symmetric 2×2 `[xx, yy, xy]`.
type Sym = [f64; 3];

fn eigen(m: Sym) -> (f64, f64) {
    let half = 0.5 * (m[0] + m[1]);
    let r = (0.25 * (m[0] - m[1]).powi(2) + m[2] * m[2]).sqrt();
    (half + r, half - r)
}

/// Area, centre of mass and spread of the blobs whose centres lie within `radius`
/// of `c`, and the area of the others that reach within `outer` of it.
struct Gathered {
    area: f64,
    centre: [f64; 2],
    spread: Sym,
    count: usize,
    surrounding: f64,
    bbox: [u32; 4],
}

fn gather(blobs: &[Blob], gamut: u8, c: [f64; 2], radius: f64, outer: f64) -> Gathered {
    let (mut a, mut sx, mut sy) = (0.0, 0.0, 0.0);
    let mut count = 0;
    let mut surrounding = 0.0;
    let (r2, o2) = (radius * radius, outer * outer);
    let mut bbox = [u32::MAX, u32::MAX, 0, 0];
    for b in blobs.iter().filter(|b| b.gamut == gamut) {
        let d2 = (b.centroid[0] - c[0]).powi(2) + (b.centroid[1] - c[1]).powi(2);
        let w = f64::from(b.area);
        if d2 <= r2 {
            bbox = [
                bbox[0].min(b.bbox[0]),
                bbox[1].min(b.bbox[1]),
                bbox[2].max(b.bbox[2]),
                bbox[3].max(b.bbox[3]),
            ];
            a += w;
            sx += w * b.centroid[0];
            sy += w * b.centroid[1];
            count += 1;
        } else {
            // Nearest point of the blob's box: a large object whose centre is far
            // may still reach up to the group.
            let [x0, y0, x1, y1] = b.bbox.map(f64::from);
            let nx = c[0].clamp(x0, x1) - c[0];
            let ny = c[1].clamp(y0, y1) - c[1];
            if nx * nx + ny * ny <= o2 {
                surrounding += w;
            }
        }
    }
    let centre = if a > 0.0 { [sx / a, sy / a] } else { c };
    let mut s = [0.0; 3];
    if a > 0.0 {
        for b in blobs.iter().filter(|b| b.gamut == gamut) {
            let (dx, dy) = (b.centroid[0] - c[0], b.centroid[1] - c[1]);
            if dx * dx + dy * dy <= r2 {
                let w = f64::from(b.area);
                let (ex, ey) = (b.centroid[0] - centre[0], b.centroid[1] - centre[1]);
                s[0] += w * (ex * ex + b.spread[0]);
                s[1] += w * (ey * ey + b.spread[1]);
                s[2] += w * (ex * ey + b.spread[2]);
            }
        }
        s.iter_mut().for_each(|v| *v /= a);
    }
    Gathered {
        area: a,
        centre,
        spread: s,
        count,
        surrounding,
        bbox,
    }
}

/// The area-weighted common direction of the blobs of at least half a marker
/// within `radius` of `c` (degrees, 0..180) and how coherent it is (0: none or
/// round blobs, 1: all drawn out along it).
fn orientation(
    blobs: &[Blob],
    gamut: u8,
    c: [f64; 2],
    radius: f64,
    side_px: f64,
) -> Option<(f64, f64)> {
    let (mut sx, mut sy, mut total) = (0.0, 0.0, 0.0);
    let r2 = radius * radius;
    let min_area = 0.5 * side_px * side_px;
    for b in blobs.iter().filter(|b| b.gamut == gamut) {
        let d2 = (b.centroid[0] - c[0]).powi(2) + (b.centroid[1] - c[1]).powi(2);
        let w = f64::from(b.area);
        if d2 > r2 || w < min_area {
            continue;
        }
        let [xx, yy, xy] = b.spread;
        let (l1, l2) = eigen(b.spread);
        if l1 <= 0.0 {
            continue;
        }
        // Anisotropy 0 (round) to 1 (a line), on the doubled angle.
        let aniso = ((l1 - l2.max(0.0)) / l1).clamp(0.0, 1.0);
        let phi2 = (2.0 * xy).atan2(xx - yy);
        sx += w * aniso * phi2.cos();
        sy += w * aniso * phi2.sin();
        total += w;
    }
    if total <= 0.0 {
        return None;
    }
    let deg = (0.5 * sy.atan2(sx)).to_degrees().rem_euclid(180.0);
    Some((deg, sx.hypot(sy) / total))
}

/// Blob visits a seed costs: up to STEPS + 2 gathers of two passes over the blobs.
fn per_seed(blobs: usize) -> u64 {
    (blobs as u64).saturating_mul(2 * (STEPS as u64 + 2)).max(1)
}

/// Seeds tried when each costs `per_seed` visits: as many as [`MAX_VISITS`]
/// allows, at least one, at most [`MAX_SEEDS`].
fn seed_count(per_seed: u64) -> usize {
    usize::try_from(MAX_VISITS as u64 / per_seed.max(1))
        .unwrap_or(MAX_SEEDS)
        .clamp(1, MAX_SEEDS)
}

/// Blob visits [`find`] makes over `blobs` (gamut `gamut`, marker side
/// `side_px`) when nothing limits it: a seed's cost for each blob large enough
/// to seed, as many as it tries.
pub(crate) fn visits(blobs: &[Blob], gamut: u8, side_px: f64) -> u64 {
    let p = per_seed(blobs.len());
    let min_seed = MIN_SEED_SIDES2 * side_px * side_px;
    let eligible = blobs
        .iter()
        .filter(|b| b.gamut == gamut && f64::from(b.area) >= min_seed)
        .count();
    p.saturating_mul(eligible.min(seed_count(p)) as u64)
}

/// Looks for the pattern (predicted marker pixels `predicted`, RCM first, all of
/// one gamut `gamut`; marker side `side_px`) as one blur-merged group of `blobs`
/// classified within `bounds` (the part of the frame the pass classified: the
/// pose error's reach, or the whole frame). `None` when no group qualifies or
/// two separate ones do. A group that touches the edge of `bounds` is not
/// taken: part of it may lie outside, and its centre of mass with it. The search makes at most
/// `max_visits` blob visits ([`visits`] is what it makes without that limit).
pub(crate) fn find(
    blobs: &[Blob],
    gamut: u8,
    predicted: &[Point2<f64>],
    side_px: f64,
    bounds: Window,
    max_visits: u64,
) -> Option<StreakFit> {
    let n = predicted.len();
    let rcm = *predicted.first()?;
    if n < 3 || !(side_px.is_finite() && side_px > 0.0) {
        return None;
    }
    let nf = n as f64;
    let mean = predicted
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p.x / nf, m[1] + p.y / nf]);
    // The layout's spread, each marker's own (a square's s²/12 an axis), and the
    // offset of the RCM from the centre of mass.
    let mut layout = [0.0; 3];
    let mut reach: f64 = 0.0;
    for p in predicted {
        let (dx, dy) = (p.x - mean[0], p.y - mean[1]);
        layout[0] += dx * dx / nf;
        layout[1] += dy * dy / nf;
        layout[2] += dx * dy / nf;
        reach = reach.max((dx * dx + dy * dy).sqrt());
    }
    let own = side_px * side_px / 12.0;
    let expected = [layout[0] + own, layout[1] + own, layout[2]];
    let offset = [rcm.x - mean[0], rcm.y - mean[1]];
    let max_blur = MAX_BLUR_SIDES * side_px;
    let tolerance = SHAPE_TOLERANCE * 0.5 * (layout[0] + layout[1]);
    // Blob centres of a merged group lie within the layout's reach (streak
    // centroids fall between markers); half a blur more covers a streak's end.
    let radius = reach + 0.5 * side_px + 0.25 * max_blur;
    let outer = radius + 0.5 * side_px;

    // Seeds: the largest blobs of the gamut, at least half a marker each.
    let mut seeds: [(u32, usize); MAX_SEEDS] = [(0, usize::MAX); MAX_SEEDS];
    let min_seed = MIN_SEED_SIDES2 * side_px * side_px;
    for (i, b) in blobs.iter().enumerate() {
        if b.gamut != gamut || f64::from(b.area) < min_seed {
            continue;
        }
        if let Some(last) = seeds.last_mut() {
            if b.area > last.0 || last.1 == usize::MAX {
                *last = (b.area, i);
                seeds.sort_unstable_by_key(|s| core::cmp::Reverse(s.0));
            }
        }
    }

    let mut best: Option<StreakFit> = None;
    let mut rival = false;
    let per_seed = per_seed(blobs.len());
    let n_seeds = usize::try_from(max_visits / per_seed)
        .unwrap_or(usize::MAX)
        .min(seed_count(per_seed));
    if n_seeds == 0 {
        return None;
    }
    for &(_, i) in seeds.iter().filter(|s| s.1 != usize::MAX).take(n_seeds) {
        let Some(seed) = blobs.get(i) else { continue };
        let mut c = seed.centroid;
        for _ in 0..STEPS {
            let g = gather(blobs, gamut, c, radius, outer);
            let moved = (g.centre[0] - c[0]).hypot(g.centre[1] - c[1]);
            c = g.centre;
            if moved < 0.01 {
                break;
            }
        }
        let g = gather(blobs, gamut, c, radius, outer);
        // Written as "keep only if", so that a NaN fails every test.
        if !(g.count > 0 && g.count <= 2 * n && g.surrounding <= MAX_SURROUNDING * g.area) {
            continue;
        }
        let [x0, y0, x1, y1] = g.bbox;
        if x0 <= bounds.x0
            || y0 <= bounds.y0
            || x1.saturating_add(1) >= bounds.x1
            || y1.saturating_add(1) >= bounds.y1
        {
            continue;
        }
        // The blur's direction, from the blobs' own elongation.
        let Some((blur_deg, coherence)) = orientation(blobs, gamut, c, radius, side_px) else {
            continue;
        };
        if !within(coherence, MIN_COHERENCE, f64::INFINITY) {
            continue;
        }
        // Across the blur the spread is the layout's; along it, anywhere from a
        // merged bar's shrink to a long blur's growth.
        let t = blur_deg.to_radians();
        let (ux, uy) = (-t.sin(), t.cos());
        let (vx, vy) = (t.cos(), t.sin());
        let var = |m: Sym, x: f64, y: f64| m[0] * x * x + m[1] * y * y + 2.0 * m[2] * x * y;
        let across = var(g.spread, ux, uy) - var(expected, ux, uy);
        let along = var(g.spread, vx, vy) - var(expected, vx, vy);
        let axis_var = 0.5 * (layout[0] + layout[1]);
        if !(across.abs() <= tolerance
            && along >= -MAX_SHRINK * axis_var
            && along <= max_blur * max_blur / 12.0 + tolerance)
        {
            continue;
        }
        let s2 = side_px * side_px;
        if !(g.area >= MIN_AREA * nf * s2
            && g.area <= MAX_AREA * nf * side_px * (side_px + max_blur))
        {
            continue;
        }
        let (s1, s2e) = eigen(g.spread);
        let ellipse = 4.0 * core::f64::consts::PI * (s1.max(0.0) * s2e.max(0.0)).sqrt();
        if !within(g.area, 0.0, MAX_FILL * ellipse) {
            continue;
        }
        let small = across;
        let fit = StreakFit {
            rcm_px: [c[0] + offset[0], c[1] + offset[1]],
            blur_deg,
            centre_px: c,
            bbox: g.bbox,
            residual_px: small.abs().sqrt(),
        };
        match best {
            None => best = Some(fit),
            Some(b) => {
                let apart = (b.rcm_px[0] - fit.rcm_px[0]).hypot(b.rcm_px[1] - fit.rcm_px[1]);
                if apart > side_px {
                    // Two separate groups both look like the pattern: say neither.
                    rival = true;
                }
            }
        }
    }
    if rival {
        return None;
    }
    best.filter(|f| f.rcm_px[0].is_finite() && f.rcm_px[1].is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blob standing for a filled rectangle (axis-aligned) of w × h pixels.
    fn rect(cx: f64, cy: f64, w: f64, h: f64) -> Blob {
        Blob {
            area: (w * h) as u32,
            bbox: [
                (cx - w / 2.0) as u32,
                (cy - h / 2.0) as u32,
                (cx + w / 2.0) as u32,
                (cy + h / 2.0) as u32,
            ],
            centroid: [cx, cy],
            spread: [w * w / 12.0, h * h / 12.0, 0.0],
            gamut: 0,
        }
    }

    fn grid(c: [f64; 2], pitch: f64) -> Vec<Point2<f64>> {
        // RCM first, then the eight around it.
        let mut v = vec![Point2::new(c[0], c[1])];
        for dy in [-1.0, 0.0, 1.0] {
            for dx in [-1.0, 0.0, 1.0] {
                if dx != 0.0 || dy != 0.0 {
                    v.push(Point2::new(c[0] + dx * pitch, c[1] + dy * pitch));
                }
            }
        }
        v
    }

    /// Three horizontal streaks: a 3×3 grid of 15 px markers at pitch 30 blurred by
    /// 32 px along x (each row one streak of 15 × (60 + 15 + 32)).
    fn merged_rows(c: [f64; 2], pitch: f64, side: f64, blur: f64) -> Vec<Blob> {
        [-1.0, 0.0, 1.0]
            .iter()
            .map(|&dy| rect(c[0], c[1] + dy * pitch, 2.0 * pitch + side + blur, side))
            .collect()
    }

    #[test]
    fn finds_the_centre_of_merged_rows() {
        let truth = [400.0, 300.0];
        let blobs = merged_rows(truth, 30.0, 15.0, 32.0);
        // The prediction is off by 40 px (pose error); the shape is right.
        let pred = grid([440.0, 280.0], 30.0);
        let f = find(&blobs, 0, &pred, 15.0, Window::whole(1280, 720), u64::MAX).expect("found");
        assert!((f.rcm_px[0] - truth[0]).abs() < 1e-9 && (f.rcm_px[1] - truth[1]).abs() < 1e-9);
        assert!(f.blur_deg < 1e-6 || f.blur_deg > 180.0 - 1e-6, "{f:?}");
    }

    #[test]
    fn clutter_shapes_are_not_taken() {
        let pred = grid([400.0, 300.0], 30.0);
        // One solid red square as large as the pattern.
        assert_eq!(
            find(
                &[rect(400.0, 300.0, 75.0, 75.0)],
                0,
                &pred,
                15.0,
                Window::whole(1280, 720),
                u64::MAX
            ),
            None
        );
        // Merged rows touching a larger red area just below them.
        let mut blobs = merged_rows([400.0, 300.0], 30.0, 15.0, 32.0);
        blobs.push(rect(400.0, 380.0, 200.0, 30.0));
        assert_eq!(
            find(&blobs, 0, &pred, 15.0, Window::whole(1280, 720), u64::MAX),
            None
        );
    }

    #[test]
    fn two_patterns_are_ambiguous() {
        let pred = grid([400.0, 300.0], 30.0);
        let mut blobs = merged_rows([300.0, 300.0], 30.0, 15.0, 32.0);
        blobs.extend(merged_rows([700.0, 300.0], 30.0, 15.0, 32.0));
        assert_eq!(
            find(&blobs, 0, &pred, 15.0, Window::whole(1280, 720), u64::MAX),
            None
        );
    }
}
