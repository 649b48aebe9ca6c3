//! Per-point statistics of outcomes.

use std::collections::BTreeMap;

use super::scenes::{Outcome, Res, Verdict};

/// Counts and error samples of one point (or any group of scenes).
#[derive(Debug, Default, Clone)]
pub struct Stats {
    pub n: usize,
    pub correct: usize,
    pub wrong: usize,
    pub missed: usize,
    /// Render or detect errors (the scene counts, the detection does not).
    pub errors: usize,
    pub render_errors: usize,
    /// Detections flagged `rcm_inferred`.
    pub inferred: usize,
    /// Correct detections flagged `rcm_inferred`.
    pub correct_inferred: usize,
    /// Not-found reasons by kind.
    pub reasons: BTreeMap<String, usize>,
    /// Error messages by text (render and detect).
    pub error_texts: BTreeMap<String, usize>,
    /// RCM pixel errors of correct detections.
    pub px_err: Vec<f64>,
    /// Angle errors (degrees) of correct detections.
    pub ang_err: Vec<f64>,
    /// Pixel errors of wrong detections.
    pub wrong_px: Vec<f64>,
}

impl Stats {
    /// Statistics of `outcomes`, taking the detection given the perturbed pose
    /// (`noisy`) or the true one.
    pub fn of<'a>(outcomes: impl IntoIterator<Item = &'a Outcome>, noisy: bool) -> Self {
        let mut s = Stats::default();
        for o in outcomes {
            s.n += 1;
            if let Some(e) = &o.render_error {
                s.render_errors += 1;
                *s.error_texts.entry(format!("render: {e}")).or_default() += 1;
            }
            let r = if noisy { &o.noisy } else { &o.exact };
            match r {
                Res::NotFound(reason) => *s.reasons.entry(reason.clone()).or_default() += 1,
                Res::Error(e) => *s.error_texts.entry(format!("detect: {e}")).or_default() += 1,
                _ => {}
            }
            let v = o.verdict(r);
            match v {
                Verdict::Correct => s.correct += 1,
                Verdict::Wrong => s.wrong += 1,
                Verdict::Missed => s.missed += 1,
                Verdict::Error => s.errors += 1,
            }
            if let Res::Found(f) = r {
                s.inferred += usize::from(f.rcm_inferred);
                if v == Verdict::Correct {
                    s.correct_inferred += usize::from(f.rcm_inferred);
                }
                match v {
                    Verdict::Correct => {
                        s.px_err.extend(o.px_error(f));
                        s.ang_err.extend(o.angle_error(f));
                    }
                    Verdict::Wrong => s.wrong_px.extend(o.px_error(f)),
                    _ => {}
                }
            }
        }
        s.px_err.sort_by(f64::total_cmp);
        s.ang_err.sort_by(f64::total_cmp);
        s.wrong_px.sort_by(f64::total_cmp);
        s
    }
}

/// A fraction as a percentage (NaN for an empty denominator).
pub fn pct(k: usize, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        100.0 * k as f64 / n as f64
    }
}

/// Linear-interpolation percentile (`q` in [0, 1]) of sorted data; NaN if empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let pos = q.clamp(0.0, 1.0) * (n - 1) as f64;
            let i = pos.floor() as usize;
            let frac = pos - i as f64;
            let a = sorted.get(i).copied().unwrap_or(f64::NAN);
            let b = sorted.get(i + 1).copied().unwrap_or(a);
            a + frac * (b - a)
        }
    }
}

/// Histogram of `data` over [0, hi) in `bins` bins, and the count at or above `hi`.
pub fn histogram(data: &[f64], hi: f64, bins: usize) -> (Vec<usize>, usize) {
    let mut counts = vec![0usize; bins];
    let mut over = 0;
    for &x in data {
        if x.is_nan() || x >= hi {
            over += 1;
            continue;
        }
        let i = ((x.max(0.0) / hi) * bins as f64) as usize;
        if let Some(c) = counts.get_mut(i.min(bins.saturating_sub(1))) {
            *c += 1;
        }
    }
    (counts, over)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles() {
        let d = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&d, 0.5), 3.0);
        assert_eq!(percentile(&d, 1.0), 5.0);
        assert!((percentile(&d, 0.95) - 4.8).abs() < 1e-12);
        assert!(percentile(&[], 0.5).is_nan());
        let (h, over) = histogram(&[0.0, 0.5, 0.99, 1.0, 7.0], 1.0, 2);
        assert_eq!((h, over), (vec![1, 2], 2));
    }
}
