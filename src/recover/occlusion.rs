//! Which marker is the RCM when an edge hides a whole row of the grid. The
//! markers left then fit the pattern shifted by one pitch as well as where the
//! match put them (see [`super::relaxed::least_off_shift`]), and the pose from
//! navigation is not precise enough to tell the two apart (its error is about a
//! pitch at flight range). What tells them apart is what hides the row:
//!
//! - the frame's edge: under the right reading the hidden markers lie beyond
//!   the frame, under the wrong one they would lie inside it, in plain view;
//! - an occluder (a wing in a banked turn): under the right reading a step in
//!   the image, from the ground around the pattern to the occluder, lies
//!   between the last row seen and the hidden one, and beyond it the occluder
//!   (out of focus, close to the lens) is plain; under the wrong reading the
//!   hidden row's place shows the ground going on, texture and all, or at most
//!   the edge of a board with ground beyond it.
//!
//! Each reading is scored by the weakest such evidence over its hidden markers
//! (every hidden marker must be explained), and a reading is taken only when it
//! is clearly better explained than every other; else the frame stays
//! ambiguous and nothing is reported.
//!
//! Where both readings show such a step (a wing's edge on one side of the
//! pattern, a board's edge over plain ground on the other), the step's size
//! says little: a board's edge over dark ground outscored a wing's nearly
//! five times on a real-photograph edge frame, and that reading was a pitch off.
//! What does tell them apart is how far the edge goes on: a wing's edge
//! crosses the frame, a board's ends at the board's corners. The edge found
//! beside the hidden places is followed past the pattern's ends (see
//! [`continuation`]); a reading whose edge goes on where every other's stops
//! is taken, and nothing is reported where that reading is not the one the
//! local evidence chose.

// Bounds: f64 sums and marker counts at most `MAX_MARKERS`; pixel indices are
// rounded from finite coordinates checked against the frame first.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::{Matrix3, Vector2, Vector3};

use super::relaxed::SAME_POSITION_FRACTION;
use crate::blobs::Blob;
use crate::camera::Intrinsics;
use crate::detection::{inside_frame, Detection};
use crate::direction;
use crate::frame::Frame;
use crate::matching::MatchParams;
use crate::pattern::{Pattern, MAX_MARKERS};

/// A hidden marker whose centre lies this many marker sides beyond the frame's
/// border cannot have been seen at all: the frame explains it.
const OFF_FRAME_SIDES: f64 = 0.5;
/// Evidence of a marker the frame's edge hides: above any step, since it
/// cannot have been seen.
const OFF_FRAME_EVIDENCE: f64 = 1.0e6;
/// The profiles run beside the line from a seen marker to a hidden one, this
/// fraction of their distance to either side: through the gaps between the
/// seen markers, where no marker's red (nor its blur) lies, so that an
/// occluder's edge close to the seen row is measured from the row itself.
const GAP_OFFSET: f64 = 0.5;
/// The profile ends this far beyond the hidden marker's centre, in marker
/// sides: an occluder that hides a marker covers a little beyond its centre,
/// but a wing's strip may end soon after (the ground beyond it would count
/// as the occluder's texture).
const PROFILE_END_SIDES: f64 = 0.25;
/// The far side of a split begins at least this many marker sides before the
/// hidden marker's centre (its near edge).
const FAR_SIDE_SIDES: f64 = 0.5;
/// Samples along the profile.
const PROFILE_SAMPLES: usize = 24;
/// Points averaged across the profile at each sample (suppresses texture).
const ACROSS_POINTS: usize = 5;
/// Half width of a profile, in marker sides: within the gap between two
/// markers (a side wide on the grid) with a blurred edge's margin.
const ACROSS_HALF_SIDES: f64 = 0.2;
/// Fewest samples on either side of a split.
const MIN_SIDE_SAMPLES: usize = 3;
/// Noise floor added to the within-side spread, RGB levels: sensor noise and
/// JPEG keep even a plain surface this uneven, so a step is measured against
/// at least this.
const NOISE_FLOOR: f64 = 4.0;
/// Least step score (the step over the far side's spread) that counts as an
/// occluder's edge: on the real-photograph edge set a wing scored 3.0-53
/// where it hid the markers, and a right reading that scored 3-4 had a rival
/// of at most 0.54 (ground going on); the rival ratio below keeps such weak
/// steps to readings whose rival shows nothing.
const MIN_EVIDENCE: f64 = 3.0;
/// Largest ratio of the second-best reading's evidence to the best's.
const RIVAL_RATIO: f64 = 0.5;
/// Least evidence of a reading whose edge the going-on test follows as a
/// rival (see [`going_on_decided`]): one whose step [`decided`] would not
/// let the best reading be taken against is not left out.
const FOLLOWED_EVIDENCE: f64 = RIVAL_RATIO * MIN_EVIDENCE;
/// Largest evidence the second-best reading may have under [`RIVAL_RATIO`]:
/// above it the rival's place shows an occluder-like step too (a board's edge
/// with plain ground beyond), and the best must then outscore it by
/// [`CLEAR_RIVAL_RATIO`].
const MAX_RIVAL_EVIDENCE: f64 = 4.0;
/// Largest ratio of a rival's evidence to the best's when the rival's is above
/// [`MAX_RIVAL_EVIDENCE`]. On the real-photograph edge set, where both readings
/// showed such a step, the wrong reading scored best at ratios 0.36, 0.76 and
/// 0.99 (a plain dark region beyond a board's edge scored 20.9 against the
/// wing's 7.6); the right readings taken at this limit scored 0.00-0.24.
const CLEAR_RIVAL_RATIO: f64 = 0.25;

/// A seen marker: its pattern position, its pixel and its gamut.
type Seen = (Vector3<f64>, [f64; 2], u8);

/// Of the readings of `d` shifted by a step of the pattern (the matched
/// markers taken as others of their own colour; `gamut_of` gives each
/// marker's gamut in the pattern's order), the one the frame and the image
/// explain best: `d` itself, or `d` read shifted, its RCM another of its
/// markers. [`Unresolved::Undecided`] when no reading is clearly best (the
/// rival's evidence over the best's above [`RIVAL_RATIO`] or
/// `params.max_ambiguity`, see [`decided`], and no reading's edge alone
/// goes on past the pattern, see [`going_on_decided`]) or when the two tests
/// choose different readings, [`Unresolved::Refused`] when a marker-sized blob
/// of `blobs` lies over a hidden place or the pattern is not planar. Allocates
/// nothing (`detect` allocates nothing).
#[allow(clippy::too_many_arguments)]
pub(super) fn resolve(
    frame: &Frame,
    blobs: &[Blob],
    pattern: &Pattern,
    gamut_of: &[u8],
    k: &Intrinsics,
    side_px: f64,
    params: &MatchParams,
    d: &Detection,
) -> Result<Detection, Unresolved> {
    use Unresolved::Refused;
    let world = pattern.markers();
    let z0 = world.first().ok_or(Refused)?.z;
    let tol = SAME_POSITION_FRACTION * pattern.marker_size_m();
    if world.iter().any(|m| (m.z - z0).abs() > tol) || side_px.is_nan() || side_px <= 0.0 {
        return Err(Refused);
    }
    let gamut = |i: usize| gamut_of.get(i).copied().unwrap_or(0);
    let mut seen_buf = [(Vector3::zeros(), [0.0; 2], 0u8); MAX_MARKERS];
    let mut n_seen = 0;
    for (i, (m, px)) in world.iter().zip(d.markers_px()).enumerate() {
        if let (Some(p), Some(slot)) = (px, seen_buf.get_mut(n_seen)) {
            *slot = (*m, *p, gamut(i));
            n_seen += 1;
        }
    }
    let seen = seen_buf.get(..n_seen).ok_or(Refused)?;
    let map = Affine::fit(seen).ok_or(Refused)?;
    // The marker at pattern position p, if any.
    let index_of = |p: Vector3<f64>| world.iter().position(|q| (q - p).norm() <= tol);

    // A reading moves every seen marker by one step onto a marker of its own
    // colour; the first seen marker then lands on some marker b, so the steps
    // are b − m_0 (step 0 is the match's own reading).
    let first = seen.first().ok_or(Refused)?.0;
    let area_min = params.area_ratio.0 * side_px * side_px;
    let (mut best, mut rival) = ((f64::NEG_INFINITY, Vector3::zeros()), f64::NEG_INFINITY);
    let mut readings = [Going::default(); MAX_MARKERS];
    let mut n_readings = 0;
    for b in world {
        let s = b - first;
        let fits = seen
            .iter()
            .all(|(m, _, g)| index_of(m + s).is_some_and(|j| gamut(j) == *g));
        if !fits {
            continue;
        }
        // Under step s the markers hidden are those no seen one lands on; in
        // the match's own coordinates they sit at m − s.
        let mut evidence = f64::INFINITY;
        let mut edges = [Vector2::zeros(); 2 * MAX_MARKERS];
        let mut n_edges = 0;
        let mut toward = Vector2::zeros();
        for (j, m) in world.iter().enumerate() {
            if seen.iter().any(|(q, _, _)| (q + s - m).norm() <= tol) {
                continue;
            }
            let h = m - s;
            // A marker-sized blob of the hidden marker's colour over its place
            // means the unmatched markers were missed (blur, a merge), not
            // hidden: no reading is trusted then.
            let at = map.apply(h);
            let colour = gamut(j);
            if blobs
                .iter()
                .any(|bl| bl.gamut == colour && f64::from(bl.area) >= area_min && covers(bl, at))
            {
                return Err(Refused);
            }
            let hid = hidden_evidence(frame, k, side_px, &map, seen, h);
            evidence = evidence.min(hid.evidence);
            let mut any = false;
            for e in hid.edges.into_iter().flatten() {
                if let Some(slot) = edges.get_mut(n_edges) {
                    *slot = e;
                    n_edges += 1;
                    any = true;
                }
            }
            // A place beyond the frame's border has no profile, and no
            // direction from a seen marker.
            if any {
                toward += hid.at - hid.from;
            }
        }
        if evidence.is_nan() {
            return Err(Refused);
        }
        // Only a reading whose hidden places show an occluder's step may be
        // taken, but every one close to that is followed as a rival (the
        // frame's edge has no edge to follow).
        let going_on = (FOLLOWED_EVIDENCE..OFF_FRAME_EVIDENCE)
            .contains(&evidence)
            .then(|| {
                let mut places = [Vector2::zeros(); MAX_MARKERS];
                for (p, m) in places.iter_mut().zip(world) {
                    *p = Vector2::from(map.apply(m - s));
                }
                let edges = edges.get(..n_edges).unwrap_or(&[]);
                let places = places.get(..world.len()).unwrap_or(&[]);
                continuation(frame, side_px, edges, places, toward)
            })
            .flatten();
        if let Some(slot) = readings.get_mut(n_readings) {
            *slot = Going {
                step: s,
                evidence,
                going_on,
            };
            n_readings += 1;
        }
        if evidence > best.0 {
            rival = best.0;
            best = (evidence, s);
        } else if evidence > rival {
            rival = evidence;
        }
    }
    let (best, step) = best;
    let readings = readings.get(..n_readings).unwrap_or(&[]);
    let local = decided(best, rival, params.max_ambiguity);
    let going = going_on_decided(readings, params.max_ambiguity);
    let (step, ratio) = match (local, going) {
        // Only the local test tells (a reading the frame's edge explains, an
        // edge that leaves the frame, or edges that go on alike): its
        // reading.
        (Some(ratio), None) => (step, ratio),
        // The two tests agree.
        (Some(ratio), Some((s, going_ratio))) if s == step => (step, ratio.max(going_ratio)),
        // Steps beside both readings' hidden places, and only one of them
        // goes on past the pattern: an occluder's edge, the other a board's.
        (None, Some((s, going_ratio))) => (s, going_ratio),
        // The tests disagree, or neither tells: nothing is reported.
        _ => return Err(Unresolved::Undecided),
    };
    shifted(d, world, seen, &map, step, tol, k, ratio).ok_or(Refused)
}

/// A reading of [`resolve`]: its step, its evidence beside the hidden places
/// ([`hidden_evidence`], the weakest over them) and how far the edge found
/// there goes on past the pattern ([`continuation`]'s median).
#[derive(Debug, Clone, Copy, Default)]
struct Going {
    step: Vector3<f64>,
    evidence: f64,
    going_on: Option<f64>,
}

/// The reading whose edge clearly goes on past the pattern while every other
/// reading's stops (see [`continuation`]), with the ratio of the next best
/// going-on to its own: it shows an occluder's step beside its hidden places
/// ([`MIN_EVIDENCE`]) and its edge goes on at a median of at least that too,
/// and every other reading with a step of at least [`FOLLOWED_EVIDENCE`]
/// goes on at most [`RIVAL_RATIO`] (and `max_ambiguity`) as strongly (one
/// too weak to be taken whose edge could not be followed goes on nowhere).
/// `None` when no reading does so, or when one that could be taken could not
/// be followed.
fn going_on_decided(readings: &[Going], max_ambiguity: f64) -> Option<(Vector3<f64>, f64)> {
    let mut best: Option<(Vector3<f64>, f64)> = None;
    let mut rival = 0.0f64;
    for r in readings.iter().filter(|r| r.evidence >= FOLLOWED_EVIDENCE) {
        let takeable = r.evidence >= MIN_EVIDENCE;
        // A reading that could be taken but whose edge could not be
        // followed might be the right one: nothing is decided without it. A
        // weaker rival's steps too weak to place an edge go on nowhere.
        let g = match r.going_on.filter(|g| !g.is_nan()) {
            Some(g) => g,
            None if !takeable && r.going_on.is_none() => 0.0,
            None => return None,
        };
        match best {
            Some((_, b)) if g <= b || !takeable => rival = rival.max(g),
            None if !takeable => rival = rival.max(g),
            _ => {
                rival = rival.max(best.map_or(0.0, |(_, b)| b));
                best = Some((r.step, g));
            }
        }
    }
    let (step, g) = best?;
    let ratio = rival / g;
    let limit = RIVAL_RATIO.min(max_ambiguity);
    // A NaN compares false: undecided.
    (g >= MIN_EVIDENCE && ratio <= limit).then_some((step, ratio))
}

/// Why [`resolve`] took no reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Unresolved {
    /// The evidence beside the hidden places told no reading from the others
    /// (see [`decided`]), nor did the edges followed past the pattern (see
    /// [`going_on_decided`]), or the two chose different readings: what the
    /// frame's pixels about the markers show, whichever cut the markers'
    /// blobs came from.
    Undecided,
    /// Any other reason: a blob of the cut over a hidden place (a re-cut that
    /// parts it may decide), a degenerate pattern or fit, a reading that
    /// leaves the frame.
    Refused,
}

/// Whether the best reading's evidence `best` clearly beats the rival's
/// `rival` (the next best; below 0 when there is none): its ratio of the two
/// when it does. The best must show an occluder's edge ([`MIN_EVIDENCE`]), the
/// rival score at most [`RIVAL_RATIO`] (and `max_ambiguity`) of it, and a
/// rival that shows an occluder-like step too ([`MAX_RIVAL_EVIDENCE`]) at most
/// [`CLEAR_RIVAL_RATIO`].
fn decided(best: f64, rival: f64, max_ambiguity: f64) -> Option<f64> {
    let rival = rival.max(0.0);
    let ratio = rival / best;
    let limit = RIVAL_RATIO.min(max_ambiguity);
    let clear = rival <= MAX_RIVAL_EVIDENCE || ratio <= CLEAR_RIVAL_RATIO;
    // A NaN anywhere compares false: undecided.
    (best >= MIN_EVIDENCE && ratio <= limit && clear).then_some(ratio)
}

/// `d` read with its markers moved by `step`: marker k takes the pixel of the
/// seen marker at m_k − step. The match's Eq. (6) error and fit residual are
/// kept: the same blobs, the same shape.
#[allow(clippy::too_many_arguments)]
fn shifted(
    d: &Detection,
    world: &[Vector3<f64>],
    seen: &[Seen],
    map: &Affine,
    step: Vector3<f64>,
    tol: f64,
    k: &Intrinsics,
    rival_ratio: f64,
) -> Option<Detection> {
    let mut markers = [None; MAX_MARKERS];
    for (slot, m) in markers.iter_mut().zip(world) {
        *slot = seen
            .iter()
            .find(|(q, _, _)| (q + step - m).norm() <= tol)
            .map(|(_, px, _)| *px);
    }
    let rcm_world = *world.first()?;
    let (rcm_px, inferred) = match markers.first().copied().flatten() {
        Some(px) => (px, false),
        None => (map.apply(rcm_world - step), true),
    };
    if !inside_frame(rcm_px, k) {
        return None;
    }
    let ideal = k.undistort_pixel(rcm_px)?;
    let (azimuth_deg, elevation_deg) = direction::angles_deg(k, ideal);
    let mut out = Detection {
        rcm_px,
        azimuth_deg,
        elevation_deg,
        rcm_inferred: inferred,
        ambiguity: d.ambiguity.max(rival_ratio),
        hidden_row_resolved: true,
        markers,
        ..*d
    };
    out.n_markers = world.len().min(MAX_MARKERS);
    Some(out)
}

/// How well the marker the reading hides at pattern position `h` (in the
/// match's coordinates) is explained: [`OFF_FRAME_EVIDENCE`] beyond the
/// frame's border (where it could not have been seen; a rival reading must
/// then show no occluder at all for this one to be taken), else the mean of
/// the strongest steps along two lines beside the one from the nearest seen
/// marker to it (see [`step_and_edge`]), with where those steps lie.
fn hidden_evidence(
    frame: &Frame,
    k: &Intrinsics,
    side_px: f64,
    map: &Affine,
    seen: &[Seen],
    h: Vector3<f64>,
) -> Hidden {
    let at = map.apply(h);
    let beyond = OFF_FRAME_SIDES * side_px;
    let (w, hgt) = (f64::from(k.width()), f64::from(k.height()));
    let mut out = Hidden {
        evidence: 0.0,
        from: Vector2::zeros(),
        at: Vector2::from(at),
        edges: [None; 2],
    };
    if at[0] < -beyond || at[1] < -beyond || at[0] > w + beyond || at[1] > hgt + beyond {
        out.evidence = OFF_FRAME_EVIDENCE;
        return out;
    }
    let Some((_, from, _)) = seen
        .iter()
        .min_by(|a, b| (a.0 - h).norm().total_cmp(&(b.0 - h).norm()))
    else {
        return out;
    };
    let (p0, p1) = (Vector2::from(*from), Vector2::from(at));
    out.from = p0;
    let side = Vector2::new(p0.y - p1.y, p1.x - p0.x) * GAP_OFFSET;
    let (a, ea) = step_and_edge(frame, side_px, p0 + side, p1 + side);
    let (b, eb) = step_and_edge(frame, side_px, p0 - side, p1 - side);
    out.evidence = 0.5 * (a + b);
    // Only a profile that found an occluder-like step places the edge: the
    // best split of one that found none lies anywhere.
    let edge = |score: f64, e: Option<Vector2<f64>>| e.filter(|_| score >= FOLLOWED_EVIDENCE);
    out.edges = [edge(a, ea), edge(b, eb)];
    out
}

/// What [`hidden_evidence`] found about one hidden place.
#[derive(Debug, Clone, Copy)]
struct Hidden {
    evidence: f64,
    /// The seen marker's pixel the profiles start beside, and the hidden
    /// place's.
    from: Vector2<f64>,
    at: Vector2<f64>,
    /// Where each profile's best split lies, where that profile found a
    /// step of at least [`FOLLOWED_EVIDENCE`].
    edges: [Option<Vector2<f64>>; 2],
}

/// Distances beyond the pattern's ends, in marker sides, at which
/// [`continuation`] looks for the edge going on: past the corners of a board
/// up to about twice the pattern's size (the real-photograph sets' boards
/// are squares of 4-12 sides about a pattern 5 sides across). A larger
/// board's edge goes on over most of them, as a wing's does, and leaves the
/// readings to the local evidence.
const GOING_ON_SIDES: [f64; 4] = [2.0, 4.0, 6.0, 8.0];
/// Half length of a profile across the edge line there, in marker sides:
/// within a wing's strip (at least 0.8 of a side wide) beyond the edge.
const ACROSS_EDGE_SIDES: f64 = 0.75;
/// Fewest profiles [`continuation`] must measure within the frame.
const MIN_GOING_ON: usize = 3;
/// Least root-mean-square spread of the edge points along their line, in
/// marker sides, for [`continuation`] to follow it: the hidden places of a
/// row lie a pitch (two sides) apart, and each has two profiles.
const MIN_EDGE_SPREAD_SIDES: f64 = 0.25;
/// Least ratio of the edge points' spread along their line to the spread
/// across it (of the second moments): points that do not lie along a line
/// give no direction.
const MIN_ELONGATION: f64 = 4.0;
/// Least cosine between the line's normal and the direction from the seen
/// markers to the hidden places: an edge between a seen row and a hidden
/// one runs along the rows, not towards the hidden places.
const MIN_TOWARD_COSINE: f64 = 0.5;

/// How strongly the edge a reading's profiles found (`edges`, fitted with a
/// line) goes on beyond the pattern's ends (its places `places` projected on
/// that line): the median step score across the line at [`GOING_ON_SIDES`]
/// beyond either end, from the seen side (`toward`, a direction from the seen
/// markers to the hidden places) to the hidden one, scored as
/// [`step_and_edge`] scores a step. An occluder's edge (a wing's) crosses the
/// frame; a board's edge ends at the board's corners, and beyond them both
/// sides are ground. `None` for fewer than two edges or fewer than
/// [`MIN_GOING_ON`] profiles within the frame.
fn continuation(
    frame: &Frame,
    side_px: f64,
    edges: &[Vector2<f64>],
    places: &[Vector2<f64>],
    toward: Vector2<f64>,
) -> Option<f64> {
    // A NaN side fails the comparison too.
    if edges.len() < 2 || side_px.is_nan() || side_px <= 0.0 {
        return None;
    }
    let n = edges.len() as f64;
    let c = edges.iter().fold(Vector2::zeros(), |a, e| a + e) / n;
    // The line's direction: the principal axis of the edge points.
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for e in edges {
        let d = e - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    // Edge points bunched together, or not along a line, or a line along
    // the direction from the seen markers to the hidden places, give no
    // line to follow.
    let half_sum = 0.5 * (sxx + syy);
    let spread = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (major, minor) = (half_sum + spread, half_sum - spread);
    let least = MIN_EDGE_SPREAD_SIDES * side_px;
    if !(major / n >= least * least && minor <= MIN_ELONGATION.recip() * major) {
        return None;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = Vector2::new(angle.cos(), angle.sin());
    let mut normal = Vector2::new(-dir.y, dir.x);
    let across = normal.dot(&toward);
    // A NaN compares false: no line.
    let towards = across.abs() >= MIN_TOWARD_COSINE * toward.norm();
    if !towards || across == 0.0 {
        return None;
    }
    if across < 0.0 {
        normal = -normal;
    }
    let (lo, hi) = places
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            let t = (p - c).dot(&dir);
            (lo.min(t), hi.max(t))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let half = ACROSS_EDGE_SIDES * side_px;
    let mut scores = [0.0; 2 * GOING_ON_SIDES.len()];
    let mut measured = 0;
    for d in GOING_ON_SIDES {
        for t in [hi + d * side_px, lo - d * side_px] {
            let q = c + dir * t;
            let score = across_step(frame, side_px, q - normal * half, q + normal * half);
            if let (Some(v), Some(slot)) = (score, scores.get_mut(measured)) {
                *slot = v;
                measured += 1;
            }
        }
    }
    let scores = scores.get_mut(..measured)?;
    if measured < MIN_GOING_ON {
        return None;
    }
    scores.sort_unstable_by(f64::total_cmp);
    // The median: a wing edge that meets another edge of the ground, or a
    // board's edge that a stripe of the ground happens to continue, moves one
    // or two profiles.
    let mid = measured / 2;
    let upper = scores.get(mid).copied()?;
    Some(if measured % 2 == 0 {
        0.5 * (upper + scores.get(mid - 1).copied()?)
    } else {
        upper
    })
}

/// The step score of the profile from `p0` to `p1` split near its middle
/// (as [`step_and_edge`] scores one), `None` where the profile leaves the frame.
fn across_step(frame: &Frame, side_px: f64, p0: Vector2<f64>, p1: Vector2<f64>) -> Option<f64> {
    let span = p1 - p0;
    let len = span.norm();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let profile = profile_along(frame, side_px, p0, span / len, len)?;
    // The edge may lie a sixth of the profile (about a quarter of a side)
    // either side of the line fitted near the pattern. A wider search finds
    // more of the ground's own edges beside a board's line (on the edge sets
    // it made a wrong reading's edge go on half as strongly as the wing's,
    // where it had gone on at 0.4 of it); the line's angle error past the
    // pattern can miss a wing's edge at the farthest profiles, which the
    // median tolerates.
    let third = PROFILE_SAMPLES / 3;
    Some(best_split(&profile, third..=PROFILE_SAMPLES - third).0)
}

/// Whether blob `b`'s box holds the pixel `at`.
fn covers(b: &Blob, at: [f64; 2]) -> bool {
    let [x0, y0, x1, y1] = b.bbox.map(f64::from);
    at[0] >= x0 - 0.5 && at[0] <= x1 + 0.5 && at[1] >= y0 - 0.5 && at[1] <= y1 + 0.5
}

/// The strongest step in the colour profile from `p0` (beside a seen marker's
/// centre) to `p1` (beside a hidden one's), and a little beyond: the
/// distance between the mean colours either side of the best split over the
/// far side's spread (plus [`NOISE_FLOOR`]), 0 when the profile leaves the
/// frame; and where that split lies (half way between the last sample before
/// it and the first after), `None` when nothing was measured or no step was
/// found (a score of 0).
fn step_and_edge(
    frame: &Frame,
    side_px: f64,
    p0: Vector2<f64>,
    p1: Vector2<f64>,
) -> (f64, Option<Vector2<f64>>) {
    let span = p1 - p0;
    let len = span.norm();
    if len.is_nan() || len <= side_px {
        return (0.0, None);
    }
    let along = span / len;
    let end = len + PROFILE_END_SIDES * side_px;
    // A profile that leaves the frame is not measured: its samples would no
    // longer sit where the split's bound below puts them.
    let Some(profile) = profile_along(frame, side_px, p0, along, end) else {
        return (0.0, None);
    };
    let n = PROFILE_SAMPLES;
    // The occluder covers the hidden marker's centre by some margin, so its
    // edge lies before the hidden marker's near edge: the far side always
    // holds that marker's whole place.
    let last = ((len - FAR_SIDE_SIDES * side_px) / end * (PROFILE_SAMPLES - 1) as f64).floor();
    let last = if last.is_finite() && last > 0.0 {
        last as usize
    } else {
        0
    };
    let (score, split) = best_split(&profile, MIN_SIDE_SAMPLES..=last.min(n - MIN_SIDE_SAMPLES));
    let t = end * (split as f64 - 0.5) / (PROFILE_SAMPLES - 1) as f64;
    (score, (score > 0.0).then(|| p0 + along * t))
}

/// The mean colours of [`PROFILE_SAMPLES`] samples from `p0` along the unit
/// direction `along` for `length` pixels, each of [`ACROSS_POINTS`] points
/// across it within [`ACROSS_HALF_SIDES`] of a side (which suppresses
/// texture); `None` where a point lies off the frame.
fn profile_along(
    frame: &Frame,
    side_px: f64,
    p0: Vector2<f64>,
    along: Vector2<f64>,
    length: f64,
) -> Option<[[f64; 3]; PROFILE_SAMPLES]> {
    let across = Vector2::new(-along.y, along.x);
    let half = ACROSS_HALF_SIDES * side_px;
    let mut profile = [[0.0f64; 3]; PROFILE_SAMPLES];
    for (i, slot) in profile.iter_mut().enumerate() {
        let t = length * i as f64 / (PROFILE_SAMPLES - 1) as f64;
        let mut sum = [0.0; 3];
        for j in 0..ACROSS_POINTS {
            let o = -half + 2.0 * half * j as f64 / (ACROSS_POINTS - 1) as f64;
            let rgb = rgb_near(frame, p0 + along * t + across * o)?;
            for (s, v) in sum.iter_mut().zip(rgb) {
                *s += f64::from(v);
            }
        }
        *slot = sum.map(|s| s / ACROSS_POINTS as f64);
    }
    Some(profile)
}

/// The best split of `profile` among `splits` (the index of the first sample
/// on the far side) and its score: the distance between the mean colours
/// either side over the far side's spread (plus [`NOISE_FLOOR`]); 0 and the
/// range's start when it is empty.
fn best_split(profile: &[[f64; 3]], splits: core::ops::RangeInclusive<usize>) -> (f64, usize) {
    let start = *splits.start();
    splits
        .filter(|&split| split > 0 && split < profile.len())
        .map(|split| {
            let (near, far) = profile.split_at(split);
            let (mn, _) = mean_and_squares(near);
            let (mf, sf) = mean_and_squares(far);
            let step = distance(&mn, &mf);
            // Only the far side's spread counts: an occluder close to the
            // lens is out of focus and plain, while ground beyond a board's
            // edge (the step a wrong reading may find) has texture.
            let spread = (sf / far.len() as f64).sqrt();
            (step / (spread + NOISE_FLOOR), split)
        })
        .fold((0.0, start), |a, b| if b.0 > a.0 { b } else { a })
}

/// The mean colour of `samples` and their summed squared distance from it.
fn mean_and_squares(samples: &[[f64; 3]]) -> ([f64; 3], f64) {
    let n = samples.len().max(1) as f64;
    let mut mean = [0.0; 3];
    for s in samples {
        for (m, v) in mean.iter_mut().zip(s) {
            *m += v / n;
        }
    }
    let squares = samples.iter().map(|s| distance(s, &mean).powi(2)).sum();
    (mean, squares)
}

/// The distance between two colours.
fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The frame's colour at the pixel nearest `q` (halves rounded up, as
/// `f64::round` rounds them away from zero), `None` off the frame.
fn rgb_near(frame: &Frame, q: Vector2<f64>) -> Option<[u8; 3]> {
    frame.rgb_at(nearest(q.x, frame.width())?, nearest(q.y, frame.height())?)
}

/// `v.round()` as an index below `n`, or `None` where that is off `0..n` (or
/// `v` is NaN). Without `f64::round`, which is a library call on baseline
/// x86-64 and was a tenth of the occlusion test's instructions: `round(v)`
/// lies in `0..n` exactly when `v` is in `(−0.5, n − 0.5)` (both bounds exact
/// for `n` below 2^52), and there the cast truncates and the fraction, exact
/// below 2^32, says whether to round up (a `v` in `(−0.5, 0)` casts to 0).
fn nearest(v: f64, n: u32) -> Option<u32> {
    if !(v > -0.5 && v < f64::from(n) - 0.5) {
        return None;
    }
    let t = v as u32;
    Some(if v - f64::from(t) >= 0.5 { t + 1 } else { t })
}

/// The least-squares affine map from the pattern's plane (x, y) to pixels,
/// fitted to the seen markers: over the pattern's extent plus a pitch the
/// projection's perspective is small against the step profile's width.
struct Affine {
    /// Rows: u = a·(x, y, 1), v = b·(x, y, 1).
    a: Vector3<f64>,
    b: Vector3<f64>,
}

impl Affine {
    /// `None` for fewer than three markers or markers on one line.
    fn fit(seen: &[Seen]) -> Option<Self> {
        if seen.len() < 3 {
            return None;
        }
        let mut ata = Matrix3::zeros();
        let (mut atu, mut atv) = (Vector3::zeros(), Vector3::zeros());
        for (m, px, _) in seen {
            let r = Vector3::new(m.x, m.y, 1.0);
            ata += r * r.transpose();
            atu += r * px[0];
            atv += r * px[1];
        }
        let inv = ata.try_inverse()?;
        let (a, b) = (inv * atu, inv * atv);
        (a.iter().chain(b.iter()).all(|v| v.is_finite())).then_some(Self { a, b })
    }

    fn apply(&self, m: Vector3<f64>) -> [f64; 2] {
        let r = Vector3::new(m.x, m.y, 1.0);
        [self.a.dot(&r), self.b.dot(&r)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 240;
    const H: u32 = 200;
    /// Marker side and pitch in pixels: the pattern seen head-on, 2 m markers
    /// at a 4 m pitch drawn 12 px a side.
    const SIDE: f64 = 12.0;
    const PITCH: f64 = 24.0;
    /// The RCM's pixel.
    const C: [f64; 2] = [120.0, 100.0];

    /// The 3×3 pattern, world (x, y) metres to pixels.
    fn px_of(m: &Vector3<f64>) -> [f64; 2] {
        [C[0] + m.x / 4.0 * PITCH, C[1] + m.y / 4.0 * PITCH]
    }

    /// The markers of `pattern` but `hidden`, red squares a side wide.
    fn paint_markers(rgb: &mut [u8], pattern: &Pattern, hidden: &[usize]) {
        for (j, m) in pattern.markers().iter().enumerate() {
            if hidden.contains(&j) {
                continue;
            }
            let p = px_of(m);
            for y in (p[1] - SIDE / 2.0) as u32..(p[1] + SIDE / 2.0) as u32 {
                for x in (p[0] - SIDE / 2.0) as u32..(p[0] + SIDE / 2.0) as u32 {
                    let i = ((y * W + x) * 3) as usize;
                    rgb[i..i + 3].copy_from_slice(&[220, 30, 30]);
                }
            }
        }
    }

    /// A textured ground (a deterministic speckle of ±25 levels about grey
    /// 120), the markers red except `hidden`, and with `occluder` the pixels
    /// with y below it painted plain grey 60 (a wing across the top rows).
    fn scene(pattern: &Pattern, hidden: &[usize], occluder: Option<f64>) -> Vec<u8> {
        let mut rgb = vec![0u8; (W * H * 3) as usize];
        for y in 0..H {
            for x in 0..W {
                let i = ((y * W + x) * 3) as usize;
                let speckle = ((x * 7919 + y * 104_729) % 51) as u8;
                rgb[i..i + 3].copy_from_slice(&[95 + speckle, 95 + speckle, 95 + speckle]);
            }
        }
        paint_markers(&mut rgb, pattern, hidden);
        if let Some(edge) = occluder {
            for y in 0..(edge as u32) {
                for x in 0..W {
                    let i = ((y * W + x) * 3) as usize;
                    rgb[i..i + 3].copy_from_slice(&[60, 60, 60]);
                }
            }
        }
        rgb
    }

    /// The match of the markers not in `hidden`, read with marker m taking
    /// the blob of the marker at m + `shift` (the other reading a matcher may
    /// have chosen).
    fn detection(pattern: &Pattern, hidden: &[usize], shift: Vector3<f64>) -> Detection {
        let world = pattern.markers();
        let px: Vec<Option<[f64; 2]>> = world
            .iter()
            .map(|m| {
                let j = world.iter().position(|q| (q - (m + shift)).norm() < 0.1)?;
                (!hidden.contains(&j)).then(|| px_of(&world[j]))
            })
            .collect();
        Detection::new(px[0].unwrap_or([0.0, 0.0]), 0.0, 0.0, &px).unwrap()
    }

    /// [`resolve`] for the one-colour 3×3 pattern under default matching.
    fn resolve_grid(
        frame: &Frame,
        blobs: &[Blob],
        pattern: &Pattern,
        k: &Intrinsics,
        d: &Detection,
    ) -> Option<Detection> {
        resolve_why(frame, blobs, pattern, k, d).ok()
    }

    /// [`resolve_grid`] with why it took no reading.
    fn resolve_why(
        frame: &Frame,
        blobs: &[Blob],
        pattern: &Pattern,
        k: &Intrinsics,
        d: &Detection,
    ) -> Result<Detection, Unresolved> {
        resolve(
            frame,
            blobs,
            pattern,
            &[0; 9],
            k,
            SIDE,
            &MatchParams::default(),
            d,
        )
    }

    fn intrinsics() -> Intrinsics {
        Intrinsics::new(W, H, 800.0, 800.0, 119.5, 99.5).unwrap()
    }

    /// The top row (y = −p) hidden: markers 1, 2, 3 of `Pattern::grid3x3`.
    const TOP_ROW: [usize; 3] = [1, 2, 3];

    #[test]
    fn nearest_rounds_as_f64_round_does() {
        // What `rgb_near` did with `f64::round`, for a side of `n` pixels.
        let by_round = |v: f64, n: u32| {
            let r = v.round();
            (r >= 0.0 && r < f64::from(n)).then_some(r as u32)
        };
        let n = 7u32;
        let mut values = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1e300, 1e300];
        for k in -20..=80 {
            let v = f64::from(k) / 8.0;
            // Each value, and the floats either side of it: halves and the
            // frame's edges are where rounding turns.
            values.extend([v, v.next_down(), v.next_up()]);
        }
        values.extend([0.49999999999999994, 6.499999999999999, -0.49999999999999994]);
        for v in values {
            assert_eq!(nearest(v, n), by_round(v, n), "v = {v:e}");
        }
        assert_eq!(nearest(0.0, 0), None, "a side without pixels");
    }

    #[test]
    fn an_occluders_edge_picks_the_reading_it_explains() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        // The wing's edge half way between the hidden top row and the row below.
        let rgb = scene(&pattern, &TOP_ROW, Some(C[1] - PITCH / 2.0));
        let frame = Frame::rgb8(&rgb, W, H, (W * 3) as usize).unwrap();
        let k = intrinsics();
        // Whichever reading the match chose, the RCM comes out at the centre.
        for shift in [Vector3::zeros(), Vector3::new(0.0, 4.0, 0.0)] {
            let d = detection(&pattern, &TOP_ROW, shift);
            let r =
                resolve_grid(&frame, &[], &pattern, &k, &d).expect("the wing explains one reading");
            assert_eq!(r.rcm_px, C, "shift {shift:?}");
            assert!(!r.rcm_inferred);
            assert!(r.ambiguity <= RIVAL_RATIO);
            // The reading rests on the wing's edge, and says so.
            assert!(!d.hidden_row_resolved && r.hidden_row_resolved);
        }
        // A blob of the gamut over a place a reading says is hidden: those
        // markers were missed, not hidden, and no reading is taken.
        let top = px_of(&pattern.markers()[TOP_ROW[1]]);
        let blob = Blob {
            area: 100,
            bbox: [
                top[0] as u32 - 5,
                top[1] as u32 - 5,
                top[0] as u32 + 5,
                top[1] as u32 + 5,
            ],
            centroid: top,
            spread: [8.0, 8.0, 0.0],
            gamut: 0,
        };
        let d = detection(&pattern, &TOP_ROW, Vector3::zeros());
        // Refused, not undecided: a re-cut that parts that blob may decide.
        assert_eq!(
            resolve_why(&frame, &[blob], &pattern, &k, &d).err(),
            Some(Unresolved::Refused)
        );
    }

    #[test]
    fn a_reading_is_taken_only_when_clearly_best() {
        let ambiguity = MatchParams::default().max_ambiguity;
        let taken = |best: f64, rival: f64| decided(best, rival, ambiguity).is_some();
        // A weak step where the rival's place shows nothing (ground going on).
        assert!(taken(3.5, 0.5));
        assert!(!taken(2.9, 0.0), "too weak a step for an occluder's edge");
        // The rival without an occluder-like step: up to half the best's.
        assert!(taken(7.0, 3.4));
        assert!(!taken(7.0, 3.6));
        // Both show such a step: the best must outscore it four times (the
        // wrong reading of a board's edge over plain ground scored 20.9 against
        // the wing's 7.6).
        assert!(taken(20.0, 4.4));
        assert!(!taken(20.9, 7.6));
        // The frame's edge explains its reading whatever the rival's step.
        assert!(taken(OFF_FRAME_EVIDENCE, 7.6));
        // No rival, or nothing measured.
        assert!(taken(5.0, f64::NEG_INFINITY));
        assert!(!taken(f64::NAN, 0.0));
        assert!(!taken(f64::NEG_INFINITY, f64::NEG_INFINITY));
        // A stricter configured ambiguity limit holds as well.
        assert!(decided(7.0, 3.4, 0.3).is_none());
    }

    /// A frame of plain dark ground (grey `GROUND`) with the pattern on a
    /// plain light board (grey `BOARD`, spanning the pattern's columns and a
    /// margin, from above the top row to `board_bottom`), the top row hidden
    /// by a wing (grey `wing`) over every row above `wing_edge`, across the
    /// whole frame. The board's lower edge over the plain ground beyond is an
    /// occluder-like step below the bottom row, where the other reading's
    /// hidden row would lie, but it stops at the board's corners; the wing's
    /// edge goes on.
    const GROUND: u8 = 30;
    const BOARD: u8 = 200;
    fn board_and_wing(pattern: &Pattern, wing: u8, wing_edge: f64, board_bottom: f64) -> Vec<u8> {
        let mut rgb = vec![GROUND; (W * H * 3) as usize];
        let (x0, x1) = (C[0] - 1.5 * PITCH, C[0] + 1.5 * PITCH);
        for y in 0..H {
            for x in 0..W {
                let (fx, fy) = (f64::from(x), f64::from(y));
                let i = ((y * W + x) * 3) as usize;
                if fy < wing_edge {
                    rgb[i..i + 3].fill(wing);
                } else if fx >= x0 && fx < x1 && fy < board_bottom {
                    rgb[i..i + 3].fill(BOARD);
                }
            }
        }
        paint_markers(&mut rgb, pattern, &TOP_ROW);
        rgb
    }

    #[test]
    fn the_edge_that_goes_on_past_the_pattern_is_the_occluders() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let k = intrinsics();
        let wing_edge = C[1] - PITCH / 2.0;
        let board_bottom = C[1] + 1.5 * PITCH;
        // A dark wing: both readings show a strong step beside their hidden
        // rows (board to wing, board to ground), too alike for the local
        // evidence; only the wing's edge goes on past the board.
        let rgb = board_and_wing(&pattern, 70, wing_edge, board_bottom);
        let frame = Frame::rgb8(&rgb, W, H, (W * 3) as usize).unwrap();
        for shift in [Vector3::zeros(), Vector3::new(0.0, 4.0, 0.0)] {
            let d = detection(&pattern, &TOP_ROW, shift);
            let r = resolve_grid(&frame, &[], &pattern, &k, &d)
                .expect("the wing's edge goes on, the board's stops");
            assert_eq!(r.rcm_px, C, "shift {shift:?}");
            assert!(r.hidden_row_resolved);
        }
        // A pale wing, close to the board's grey: the board's edge over the
        // dark ground now outscores the wing's step more than four times, and
        // the local evidence alone would take the board's reading, a pitch
        // off. Its edge stops where the wing's goes on: nothing is reported.
        let rgb = board_and_wing(&pattern, 185, wing_edge, board_bottom);
        let frame = Frame::rgb8(&rgb, W, H, (W * 3) as usize).unwrap();
        let d = detection(&pattern, &TOP_ROW, Vector3::zeros());
        assert_eq!(
            resolve_why(&frame, &[], &pattern, &k, &d).err(),
            Some(Unresolved::Undecided),
            "the two tests disagree"
        );
    }

    #[test]
    fn a_wings_edge_goes_on_and_a_boards_stops() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let wing_edge = C[1] - PITCH / 2.0;
        let board_bottom = C[1] + 1.5 * PITCH;
        let rgb = board_and_wing(&pattern, 70, wing_edge, board_bottom);
        let frame = Frame::rgb8(&rgb, W, H, (W * 3) as usize).unwrap();
        let places: Vec<Vector2<f64>> = pattern
            .markers()
            .iter()
            .map(|m| Vector2::from(px_of(m)))
            .collect();
        // Edge points as the profiles beside the hidden row find them, one
        // per profile, along each edge.
        let along = |y: f64| -> Vec<Vector2<f64>> {
            (0..6)
                .map(|i| Vector2::new(C[0] - PITCH + f64::from(i) * 0.4 * PITCH, y))
                .collect()
        };
        let up = Vector2::new(0.0, -1.0);
        let down = Vector2::new(0.0, 1.0);
        let wing = continuation(&frame, SIDE, &along(wing_edge), &places, up)
            .expect("the wing's edge is followed");
        let board = continuation(&frame, SIDE, &along(board_bottom), &places, down)
            .expect("the board's edge is followed");
        // Plain grey beyond the wing's edge, on the board and on the ground
        // alike; ground on both sides past the board's corners.
        assert!(wing >= MIN_EVIDENCE, "wing {wing}");
        assert!(
            board <= RIVAL_RATIO * wing && board < 1.0,
            "board {board}, wing {wing}"
        );
        // No line to follow: one point, points bunched together, points
        // across the rows, or no direction towards the hidden places.
        let point = Vector2::new(C[0], wing_edge);
        assert!(continuation(&frame, SIDE, &[point], &places, up).is_none());
        assert!(continuation(&frame, SIDE, &[point; 6], &places, up).is_none());
        let across: Vec<Vector2<f64>> = along(wing_edge)
            .iter()
            .map(|p| Vector2::new(C[0], p.x - C[0] + C[1]))
            .collect();
        assert!(continuation(&frame, SIDE, &across, &places, up).is_none());
        assert!(continuation(&frame, SIDE, &along(wing_edge), &places, Vector2::zeros()).is_none());
        assert!(continuation(&frame, f64::NAN, &along(wing_edge), &places, up).is_none());
    }

    #[test]
    fn a_going_on_edge_decides_only_when_it_alone_goes_on() {
        let ambiguity = MatchParams::default().max_ambiguity;
        let r = |y: f64, evidence: f64, going_on: Option<f64>| Going {
            step: Vector3::new(0.0, y, 0.0),
            evidence,
            going_on,
        };
        let step_of = |rs: &[Going]| going_on_decided(rs, ambiguity).map(|(s, _)| s.y);
        // The wing's edge goes on, the board's stops: the wing's reading,
        // though its step beside the hidden row is the smaller.
        assert_eq!(
            step_of(&[r(0.0, 36.9, Some(0.55)), r(4.0, 7.6, Some(39.7))]),
            Some(4.0)
        );
        // Both go on (a board larger than the reach, or two long edges).
        assert_eq!(
            step_of(&[r(0.0, 20.0, Some(30.0)), r(4.0, 10.0, Some(40.0))]),
            None
        );
        // A reading with no step beside its hidden places is out of it; one
        // with a step too weak to be taken, but close, is still a rival.
        assert_eq!(
            step_of(&[r(0.0, 1.0, Some(50.0)), r(4.0, 10.0, Some(20.0))]),
            Some(4.0)
        );
        assert_eq!(
            step_of(&[r(0.0, 2.0, Some(50.0)), r(4.0, 10.0, Some(20.0))]),
            None
        );
        assert_eq!(
            step_of(&[r(0.0, 2.0, Some(0.5)), r(4.0, 3.2, Some(20.0))]),
            Some(4.0)
        );
        // Such a rival's steps too weak to place an edge: it goes on nowhere.
        assert_eq!(
            step_of(&[r(0.0, 2.0, None), r(4.0, 3.2, Some(20.0))]),
            Some(4.0)
        );
        // A stepping reading whose edge could not be followed, or the best
        // edge too weak to be an occluder's: nothing is decided.
        assert_eq!(
            step_of(&[r(0.0, 20.0, None), r(4.0, 10.0, Some(40.0))]),
            None
        );
        assert_eq!(
            step_of(&[r(0.0, 20.0, Some(0.5)), r(4.0, 10.0, Some(2.5))]),
            None
        );
        assert_eq!(
            step_of(&[r(0.0, 20.0, Some(f64::NAN)), r(4.0, 10.0, Some(40.0))]),
            None
        );
        assert_eq!(step_of(&[]), None);
        // A stricter configured ambiguity limit holds as well.
        let rs = [r(0.0, 20.0, Some(15.0)), r(4.0, 10.0, Some(40.0))];
        assert!(going_on_decided(&rs, ambiguity).is_some());
        assert!(going_on_decided(&rs, 0.3).is_none());
    }

    #[test]
    fn without_an_occluder_or_with_the_frames_edge() {
        let pattern = Pattern::grid3x3(2.0, 4.0).unwrap();
        let k = intrinsics();
        // Nothing hides the row: both readings show ground alike, none is taken.
        let rgb = scene(&pattern, &TOP_ROW, None);
        let frame = Frame::rgb8(&rgb, W, H, (W * 3) as usize).unwrap();
        let d = detection(&pattern, &TOP_ROW, Vector3::zeros());
        assert_eq!(
            resolve_why(&frame, &[], &pattern, &k, &d).err(),
            Some(Unresolved::Undecided),
            "the evidence tells the readings apart no better"
        );
        // The same frame cut so the top row lies beyond its top border: the
        // reading whose hidden row is off the frame is taken.
        let cut = (C[1] - PITCH / 2.0) as usize;
        let rgb = rgb[cut * (W * 3) as usize..].to_vec();
        let h = H - cut as u32;
        let frame = Frame::rgb8(&rgb, W, h, (W * 3) as usize).unwrap();
        let k = Intrinsics::new(W, h, 800.0, 800.0, 119.5, 99.5 - cut as f64).unwrap();
        let moved = |p: [f64; 2]| [p[0], p[1] - cut as f64];
        let world = pattern.markers();
        let px: Vec<Option<[f64; 2]>> = world
            .iter()
            .enumerate()
            .map(|(j, m)| (!TOP_ROW.contains(&j)).then(|| moved(px_of(m))))
            .collect();
        let d = Detection::new(px[0].unwrap(), 0.0, 0.0, &px).unwrap();
        let r = resolve_grid(&frame, &[], &pattern, &k, &d).expect("the frame's edge explains it");
        assert_eq!(r.rcm_px, moved(C));
        assert!(r.hidden_row_resolved);
        // Plain dark ground beyond the bottom row (a board's edge), where the
        // other reading's hidden row would lie: that reading shows an
        // occluder-like step too, but the frame's edge explains its own
        // reading with certainty, and it is still taken.
        let mut rgb = rgb;
        let band = (C[1] + 1.5 * PITCH) as usize - cut;
        for px in rgb[band * (W * 3) as usize..].chunks_exact_mut(3) {
            px.copy_from_slice(&[30, 30, 30]);
        }
        let frame = Frame::rgb8(&rgb, W, h, (W * 3) as usize).unwrap();
        let r = resolve_grid(&frame, &[], &pattern, &k, &d)
            .expect("the frame's edge still explains it");
        assert_eq!(r.rcm_px, moved(C));
    }
}
