//! The matched markers' centres refined and the predicted pattern fitted to them
//! with a similarity (scale, rotation, shift), dropping markers that disagree with
//! the fit: the check that a match has the predicted shape, and, for a hidden RCM,
//! where the fit puts it.

// Bounds: Marker counts are at most `MAX_MARKERS`; the rest is f64.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::{Point2, Vector2};

use crate::blobs::Blob;
use crate::frame::Frame;
use crate::matching::{Match, MatchParams};
use crate::pattern::MAX_MARKERS;
use crate::predict::Prediction;
use crate::refine::Refiner;
use crate::runs::Runs;

/// An outlier's distance from the fit, in marker sides.
const OUTLIER_SIDES: f64 = 0.2;
/// ... or in RMS residuals the match allows, where that is less: at the default
/// 0.15 of a marker side, the same fifth of a side.
const OUTLIER_RESIDUALS: f64 = 4.0 / 3.0;
/// Relative margin by which a residual limit's outlier limit may exceed
/// [`OUTLIER_SIDES`] and the fit still count as tight (rounding only).
const TIGHT_MARGIN: f64 = 1e-9;
/// How far the RCM's centre may lie from where the other markers' fit puts it,
/// in marker sides, before it is inferred from them; never beyond the outlier
/// limit (a tight fit's is lower), nor below its 0.75 px floor. On the
/// real-photograph sets, 0.2 changed three scenes and 0.15 those and three
/// more, each one's RCM closer to the truth.
const RCM_OFF_SIDES: f64 = 0.15;

/// Refines the centres of `m`'s markers (blobs of `blobs`, pixels of `frame`,
/// each gamut's runs from `runs`) and fits the prediction to them, dropping the
/// worst marker while it is an outlier and more than `min_kept` markers remain
/// (`params` gives the markers a match may miss and the fit residual it allows),
/// and infers the RCM from the others where its own centre disagrees with them.
/// `None` if fewer than 2 markers remain, or if a tight fit keeps an outlier.
pub(crate) fn refine_and_fit<'r>(
    frame: &Frame,
    runs: impl Fn(usize) -> Option<&'r Runs>,
    blobs: &[Blob],
    m: &Match,
    pred: &Prediction,
    refiner: &mut Refiner,
    params: &MatchParams,
) -> Option<Fit> {
    let side_px = pred.side_px();
    let n = pred.pixels().len();
    let max_shift_px = (0.1 * side_px).max(1.0);
    let mut refined = [None; MAX_MARKERS];
    for (slot, blob) in refined.iter_mut().zip(&m.blob).take(n) {
        let Some(b) = blob.and_then(|i| blobs.get(i as usize)) else {
            continue;
        };
        // The binary centroid is within about half a pixel of the truth; a
        // refined one further from it than that means the window is spoilt.
        let Some(runs) = runs(usize::from(b.gamut)) else {
            continue;
        };
        *slot = Some(refiner.refine(frame, runs, b, max_shift_px));
    }
    settle(pred.pixels(), refined, &Limits::new(side_px, n, params))
}

/// What [`settle`] takes for an outlier and how many markers it keeps.
#[derive(Debug, Clone, Copy)]
struct Limits {
    outlier_px: f64,
    min_kept: usize,
    /// No fit that keeps an outlier is taken.
    tight: bool,
    /// How far the RCM's centre may lie from where the others put it.
    rcm_off_px: f64,
}

impl Limits {
    /// The limits for `n` markers of `side_px` under `params`.
    fn new(side_px: f64, n: usize, params: &MatchParams) -> Self {
        // An outlier is a marker whose centre is off the fitted pattern by
        // more than a fifth of a marker (at least 0.75 px), or by more than
        // [`OUTLIER_RESIDUALS`] of the RMS residual the match allows where
        // that is less.
        let by_residual = OUTLIER_RESIDUALS * params.max_residual_fraction;
        let outlier_sides = OUTLIER_SIDES.min(by_residual);
        Self {
            outlier_px: (outlier_sides * side_px).max(0.75),
            min_kept: n.saturating_sub(params.max_missing).max(3),
            // Where the match's residual limit sets the outlier limit (the
            // default's 0.15, where the two meet, and the retries that allow
            // only a tight fit: a hue window may leave part of a region on a
            // marker's blob, which shifts its centre), such a marker is
            // dropped (the RCM, if it is the one, is then inferred from the
            // others) and no fit that keeps one is taken. Only a looser
            // residual limit from the configuration keeps an outlier where
            // the match allows no more markers missing. The margin keeps
            // the default on the tight side whichever way its product rounds.
            tight: by_residual <= OUTLIER_SIDES * (1.0 + TIGHT_MARGIN),
            // Where no hidden RCM may be inferred (the paper's method), a
            // seen one is not replaced by the others' fit either.
            rcm_off_px: if params.infer_rcm {
                (RCM_OFF_SIDES.min(outlier_sides) * side_px).max(0.75)
            } else {
                f64::INFINITY
            },
        }
    }
}

/// Fits `pred` to the `refined` centres, dropping the worst marker while it is
/// an outlier and more than `limits.min_kept` remain, then holds the RCM to the
/// others' fit.
fn settle(
    pred: &[Point2<f64>],
    mut refined: [Option<[f64; 2]>; MAX_MARKERS],
    limits: &Limits,
) -> Option<Fit> {
    let fit = loop {
        let fit = Fit::solve(pred, &refined)?;
        let kept = refined.iter().flatten().count();
        match fit.worst {
            Some((k, r)) if r > limits.outlier_px && kept > limits.min_kept => {
                if let Some(s) = refined.get_mut(k) {
                    *s = None;
                }
            }
            Some((_, r)) if r > limits.outlier_px && limits.tight => return None,
            _ => break Fit { refined, ..fit },
        }
    };
    // The RCM's centre is the detection, so it must agree with the pattern
    // the other markers fit, not only with a fit it pulls towards itself (by
    // its leverage, 1/n of its offset at the 3×3 layout's centre, n the
    // markers fitted: an eighth where one was dropped). A blob the
    // ground beside it has leaked into keeps the match's shape and survives
    // the outlier test once another marker has taken the one drop it allows;
    // where the others' fit puts the RCM further away than `rcm_off_px`, the
    // RCM is inferred from them instead, as when it is hidden. That fit
    // stands on one marker fewer than the match needs, which the RCM's blob,
    // present at its predicted place, makes up for as evidence of the
    // pattern; with fewer still the RCM's own centre stays.
    let (Some(Some(rcm)), Some(rcm_pred)) = (fit.refined.first(), pred.first()) else {
        return Some(fit);
    };
    let mut others = fit.refined;
    if let Some(slot) = others.first_mut() {
        *slot = None;
    }
    if others.iter().flatten().count() < limits.min_kept.saturating_sub(1).max(3) {
        return Some(fit);
    }
    match fit.left_out_residual(*rcm_pred, *rcm) {
        Some(off) if off > limits.rcm_off_px => {}
        _ => return Some(fit),
    }
    let Some(without) = Fit::solve(pred, &others) else {
        return Some(fit);
    };
    // That fit is the one the loop settled on less the RCM, not pruned
    // again: where it shows an outlier the RCM no longer hid, a tight fit
    // refuses it as the loop would, and a looser one keeps it as the loop
    // keeps one it may not drop.
    if limits.tight && without.worst.is_some_and(|(_, r)| r > limits.outlier_px) {
        return None;
    }
    Some(without)
}

/// A similarity `q = [a −b; b a]·(p − p̄) + q̄` fitted by least squares.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fit {
    a: f64,
    b: f64,
    p_mean: Vector2<f64>,
    q_mean: Vector2<f64>,
    pub(crate) rms_px: f64,
    /// Marker with the largest residual, and that residual.
    worst: Option<(usize, f64)>,
    pub(crate) refined: [Option<[f64; 2]>; MAX_MARKERS],
    /// Markers fitted, and the spread `Σ|p − p̄|²` of their predictions.
    count: usize,
    sxx: f64,
}

impl Fit {
    fn solve(pred: &[Point2<f64>], obs: &[Option<[f64; 2]>; MAX_MARKERS]) -> Option<Self> {
        let pairs = || {
            pred.iter()
                .zip(obs.iter())
                .enumerate()
                .filter_map(|(k, (p, q))| q.map(|q| (k, p.coords, Vector2::new(q[0], q[1]))))
        };
        let count = pairs().count();
        if count < 2 {
            return None;
        }
        let c = count as f64;
        let p_mean = pairs().fold(Vector2::zeros(), |s, (_, p, _)| s + p) / c;
        let q_mean = pairs().fold(Vector2::zeros(), |s, (_, _, q)| s + q) / c;
        let (mut sxx, mut dot, mut cross) = (0.0, 0.0, 0.0);
        for (_, p, q) in pairs() {
            let (p, q) = (p - p_mean, q - q_mean);
            sxx += p.norm_squared();
            dot += p.dot(&q);
            cross += p.x * q.y - p.y * q.x;
        }
        if sxx.is_nan() || sxx <= 0.0 {
            return None;
        }
        let mut f = Self {
            a: dot / sxx,
            b: cross / sxx,
            p_mean,
            q_mean,
            rms_px: 0.0,
            worst: None,
            refined: *obs,
            count,
            sxx,
        };
        let mut ss = 0.0;
        for (k, p, q) in pairs() {
            let r = (Vector2::from(f.apply(Point2::from(p))) - q).norm();
            ss += r * r;
            if f.worst.is_none_or(|(_, w)| r > w) {
                f.worst = Some((k, r));
            }
        }
        f.rms_px = (ss / c).sqrt();
        Some(f)
    }

    /// How far the fit of the other markers puts a fitted marker (predicted
    /// at `p`, seen at `q`) from where it is seen, without solving that fit:
    /// the model is `q = A·p + t`, linear in `(a, b, t)`, so a point's residual in the
    /// fit without it is its residual over `1 − h`, `h` its leverage, which
    /// for a similarity is the same along both axes, `1/n + |p − p̄|²/Σ|p − p̄|²`.
    /// `None` where the others cannot fix the fit (`h` of 1).
    fn left_out_residual(&self, p: Point2<f64>, q: [f64; 2]) -> Option<f64> {
        let leverage = 1.0 / self.count as f64 + (p.coords - self.p_mean).norm_squared() / self.sxx;
        let [u, v] = self.apply(p);
        let keep = 1.0 - leverage;
        (keep > f64::EPSILON).then(|| (u - q[0]).hypot(v - q[1]) / keep)
    }

    pub(crate) fn apply(&self, p: Point2<f64>) -> [f64; 2] {
        let d = p.coords - self.p_mean;
        let q =
            Vector2::new(self.a * d.x - self.b * d.y, self.b * d.x + self.a * d.y) + self.q_mean;
        [q.x, q.y]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Marker side of the test layouts, pixels.
    const SIDE_PX: f64 = 15.0;
    /// The limits `refine_and_fit` sets for 15 px markers of a 3×3 pattern
    /// with the default match parameters.
    fn defaults() -> Limits {
        Limits::new(SIDE_PX, 9, &MatchParams::for_markers(9))
    }
    /// A fit's inferred RCM against its truth: the layout's centres are
    /// displaced by up to 0.42 px, and the similarity fitted to seven of them
    /// puts the RCM 0.11 px off; this leaves room and is a tenth of the 3 px
    /// outlier limit.
    const INFERRED_TOL_PX: f64 = 0.3;

    /// A 3×3 layout at a 30 px pitch, the RCM (canonical index 0) in the
    /// middle, and its centres seen shifted by (4, −3) px and rotated a little,
    /// each displaced by up to 0.3 px along both axes (0.42 px).
    fn layout() -> (Vec<Point2<f64>>, [Option<[f64; 2]>; MAX_MARKERS]) {
        let mut pred = vec![Point2::new(100.0, 100.0)];
        for (dx, dy) in [
            (-1, -1),
            (0, -1),
            (1, -1),
            (-1, 0),
            (1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ] {
            pred.push(Point2::new(
                100.0 + 30.0 * f64::from(dx),
                100.0 + 30.0 * f64::from(dy),
            ));
        }
        let (c, s) = (0.05_f64.cos(), 0.05_f64.sin());
        let mut obs = [None; MAX_MARKERS];
        for (k, (slot, p)) in obs.iter_mut().zip(&pred).enumerate() {
            let (x, y) = (p.x - 100.0, p.y - 100.0);
            let wobble = 0.3 * (k as f64 * 1.7).sin();
            *slot = Some([
                104.0 + c * x - s * y + wobble,
                97.0 + s * x + c * y - wobble,
            ]);
        }
        (pred, obs)
    }

    fn shift(obs: &mut [Option<[f64; 2]>; MAX_MARKERS], k: usize, by: [f64; 2]) {
        if let Some(Some(q)) = obs.get_mut(k) {
            *q = [q[0] + by[0], q[1] + by[1]];
        }
    }

    /// The left-out residual against the fit solved without the marker,
    /// for every marker of a layout with two of them displaced: the formula
    /// is exact, so they agree to rounding.
    #[test]
    fn a_left_out_residual_is_the_residual_in_the_others_fit() {
        const ROUNDING_PX: f64 = 1e-9;
        let (pred, mut obs) = layout();
        shift(&mut obs, 2, [3.0, -1.0]);
        shift(&mut obs, 0, [-0.7, 2.1]);
        let fit = Fit::solve(&pred, &obs).unwrap();
        for (k, p) in pred.iter().enumerate() {
            let q = obs[k].unwrap();
            let mut others = obs;
            others[k] = None;
            let [u, v] = Fit::solve(&pred, &others).unwrap().apply(*p);
            let solved = (u - q[0]).hypot(v - q[1]);
            let formula = fit.left_out_residual(*p, q).unwrap();
            assert!(
                (solved - formula).abs() < ROUNDING_PX,
                "marker {k}: {solved} vs {formula}"
            );
        }
    }

    #[test]
    fn an_rcm_off_the_others_fit_is_inferred_from_them() {
        let (pred, mut obs) = layout();
        let truth = obs[0].unwrap();
        // An outer marker far off takes the one drop the fit allows; the RCM,
        // 2.8 px off, is then within the outlier limit of the fit it pulls.
        shift(&mut obs, 3, [6.0, 0.0]);
        shift(&mut obs, 0, [2.8, 0.0]);
        let unchecked = Limits {
            rcm_off_px: f64::INFINITY,
            ..defaults()
        };
        let kept = settle(&pred, obs, &unchecked).unwrap();
        assert_eq!(kept.refined[3], None);
        assert!(
            kept.refined[0].is_some(),
            "the outlier test alone keeps the RCM"
        );

        let fit = settle(&pred, obs, &defaults()).unwrap();
        assert_eq!(fit.refined[0], None, "the RCM is inferred");
        assert_eq!(fit.refined.iter().flatten().count(), 7);
        let [u, v] = fit.apply(pred[0]);
        let err = (u - truth[0]).hypot(v - truth[1]);
        assert!(err < INFERRED_TOL_PX, "inferred RCM {err} px off");
    }

    #[test]
    fn an_rcm_near_the_others_fit_keeps_its_own_centre() {
        let (pred, mut obs) = layout();
        shift(&mut obs, 3, [6.0, 0.0]);
        shift(&mut obs, 0, [1.5, 0.0]);
        let fit = settle(&pred, obs, &defaults()).unwrap();
        assert_eq!(fit.refined[0], obs[0]);
    }

    #[test]
    fn with_too_few_others_the_rcm_keeps_its_own_centre() {
        // Two markers lost in refining leave six others, fewer than the seven
        // an inferred RCM needs; the RCM's centre stays as seen.
        let (pred, mut obs) = layout();
        obs[5] = None;
        obs[6] = None;
        shift(&mut obs, 0, [2.8, 0.0]);
        let fit = settle(&pred, obs, &defaults()).unwrap();
        assert_eq!(fit.refined[0], obs[0]);
        obs[6] = layout().1[6];
        let fit = settle(&pred, obs, &defaults()).unwrap();
        assert_eq!(fit.refined[0], None, "with seven others it is inferred");
    }

    #[test]
    fn the_default_fit_is_tight_and_a_looser_one_is_not() {
        // At the default residual limit the two outlier limits meet at a
        // fifth of a side; the fit there takes no fit that keeps an outlier,
        // as the real-photograph figures were measured.
        let d = defaults();
        assert!(d.tight);
        assert!((d.outlier_px - OUTLIER_SIDES * SIDE_PX).abs() < 1e-9);
        assert!((d.rcm_off_px - RCM_OFF_SIDES * SIDE_PX).abs() < 1e-9);
        assert_eq!(d.min_kept, 8);
        let loose = Limits::new(SIDE_PX, 9, &loose_params());
        assert!(!loose.tight);
        assert!((loose.outlier_px - d.outlier_px).abs() < 1e-9);
        // The paper's method infers no RCM, hidden or seen.
        let paper = Limits::new(SIDE_PX, 9, &MatchParams::paper(9));
        assert_eq!(paper.rcm_off_px, f64::INFINITY);
    }

    /// The default match parameters with a residual limit a configuration
    /// may loosen to, 0.2 of a side.
    fn loose_params() -> MatchParams {
        MatchParams {
            max_residual_fraction: 0.2,
            ..MatchParams::for_markers(9)
        }
    }

    #[test]
    fn a_tight_fit_takes_no_inferred_rcm_whose_others_keep_an_outlier() {
        // The RCM 3.2 px off and the middle-left marker 3.6 px off: with the
        // RCM pulling the fit that marker's residual is 2.87 px, within the
        // default 3 px outlier limit; in the fit of the others, 3.16 px, an
        // outlier the default (tight) fit does not keep, so it finds nothing
        // rather than infer the RCM from that fit. A looser residual limit
        // keeps it and infers the RCM (2.74 px off the others' fit).
        let (pred, mut obs) = layout();
        shift(&mut obs, 0, [2.5, -2.0]);
        shift(&mut obs, 5, [2.0, -3.0]);
        assert!(settle(&pred, obs, &defaults()).is_none());
        let loose = Limits::new(SIDE_PX, 9, &loose_params());
        let fit = settle(&pred, obs, &loose).unwrap();
        assert_eq!(fit.refined[0], None, "the RCM is inferred");
        assert_eq!(fit.refined.iter().flatten().count(), 8);
    }
}
