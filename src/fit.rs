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

/// Refines the centres of `m`'s markers (blobs of `blobs`, pixels of `frame`,
/// each gamut's runs from `runs`) and fits the prediction to them, dropping the
/// worst marker while it is an outlier and more than `min_kept` markers remain
/// (`params` gives the markers a match may miss and the fit residual it allows).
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
    let max_missing = params.max_missing;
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
    // An outlier is a marker whose centre is off the fitted pattern by more
    // than a fifth of a marker (at least 0.75 px), or by more than
    // [`OUTLIER_RESIDUALS`] of the RMS residual the match allows where that is
    // less. A retry that allows only a tight fit (a hue window may leave part
    // of a region on a marker's blob, which shifts its centre) drops such a
    // marker (the RCM, if it is the one, is then inferred from the others),
    // and takes no fit that keeps one.
    let tight = OUTLIER_RESIDUALS * params.max_residual_fraction < OUTLIER_SIDES;
    let outlier_px = (OUTLIER_SIDES * side_px)
        .min(OUTLIER_RESIDUALS * params.max_residual_fraction * side_px)
        .max(0.75);
    let min_kept = n.saturating_sub(max_missing).max(3);
    loop {
        let fit = Fit::solve(pred.pixels(), &refined)?;
        let kept = refined.iter().flatten().count();
        match fit.worst {
            Some((k, r)) if r > outlier_px && kept > min_kept => {
                if let Some(s) = refined.get_mut(k) {
                    *s = None;
                }
            }
            Some((_, r)) if r > outlier_px && tight => return None,
            _ => return Some(Fit { refined, ..fit }),
        }
    }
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

    pub(crate) fn apply(&self, p: Point2<f64>) -> [f64; 2] {
        let d = p.coords - self.p_mean;
        let q =
            Vector2::new(self.a * d.x - self.b * d.y, self.b * d.x + self.a * d.y) + self.q_mean;
        [q.x, q.y]
    }
}
