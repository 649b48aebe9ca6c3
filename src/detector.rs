//! The detector: validated configuration, owned per-frame buffers, and `detect()`,
//! which reads like the paper's Section 3: blobs (3.1.1), prediction (3.1.2), RCM
//! detection (3.1.3), direction (3.2).

// Bounds: Marker counts are at most `pattern::MAX_MARKERS` and gamut counts at most
// `MAX_GAMUTS`; the rest is f64.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use core::fmt;

use nalgebra::{Point2, Vector2};

use crate::blobs::{Blob, Labeller};
use crate::camera::{Intrinsics, Pose};
use crate::classify::{Classifier, Runs, MAX_GAMUTS};
use crate::direction;
use crate::error::{Error, Result};
use crate::frame::Frame;
use crate::gamut::{ChromaTest, Gamut};
use crate::matching::{Match, MatchParams, Matcher, Prediction};
use crate::pattern::{Pattern, MAX_MARKERS};
use crate::refine::Refiner;

/// Saturation floors (1/255) tried, in order, when the gamut's own threshold finds
/// no pattern: blur and haze bridge neighbouring markers with pixels that are less
/// saturated than the markers, and a stricter floor separates them again. Re-cutting
/// reuses the first pass's candidates, so a retry costs no pass over the frame.
const RETRY_SATURATIONS: [u8; 8] = [115, 125, 135, 145, 155, 165, 180, 200];

/// Everything a [`Detector`] needs; checked by [`Detector::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorConfig {
    /// Camera intrinsics; frames must have its size.
    pub intrinsics: Intrinsics,
    /// The marker pattern (marker 0 is the RCM).
    pub pattern: Pattern,
    /// The markers' colour gamut (the default for every marker).
    pub gamut: Gamut,
    /// A gamut per marker, in the pattern's order, for patterns that mix colours;
    /// `None`: every marker uses `gamut`. At most [`MAX_GAMUTS`] distinct gamuts.
    pub marker_gamuts: Option<Vec<Gamut>>,
    /// Matching parameters.
    pub matching: MatchParams,
    /// Threads for the pass over the pixels (1: the calling thread only, as flight
    /// software that pins a core wants; more use rayon's global pool). Results are
    /// the same bit for bit for every value.
    pub threads: usize,
}

impl DetectorConfig {
    /// A configuration with the red preset and default matching
    /// ([`MatchParams::for_markers`]).
    pub fn new(intrinsics: Intrinsics, pattern: Pattern) -> Self {
        let matching = MatchParams::for_markers(pattern.len());
        Self {
            intrinsics,
            pattern,
            gamut: Gamut::default(),
            marker_gamuts: None,
            matching,
            threads: 1,
        }
    }
}

/// Why a frame gave no detection. Not an error: the pattern may simply not be there.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum NotFound {
    /// The equalised-value range selects no raw value in this frame.
    NoValueInRange,
    /// Fewer marker-sized blobs than the pattern needs.
    TooFewBlobs {
        /// Blobs of marker size.
        candidates: usize,
        /// Blobs the pattern needs.
        needed: usize,
    },
    /// More components than the configured limit: the detector gave up on the frame.
    TooManyBlobs {
        /// Components found.
        count: usize,
        /// The limit (`MatchParams::max_blobs`).
        limit: usize,
    },
    /// No candidate RCM completed the pattern within the tolerance.
    NoMatch {
        /// Candidates tried.
        candidates: usize,
    },
    /// The best match does not fit the predicted pattern's shape well enough.
    PoorFit {
        /// RMS residual of the similarity fit, pixels.
        residual_px: f64,
        /// The limit, pixels.
        limit_px: f64,
    },
    /// Another, separate group of blobs matches almost as well.
    Ambiguous {
        /// Best cost over the rival's (1 = a tie).
        ambiguity: f64,
    },
}

impl fmt::Display for NotFound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoValueInRange => write!(f, "no pixel value is in the equalised value range"),
            Self::TooFewBlobs { candidates, needed } => {
                write!(
                    f,
                    "{candidates} marker-sized blobs, the pattern needs {needed}"
                )
            }
            Self::TooManyBlobs { count, limit } => {
                write!(f, "gave up: {count} blobs exceed the limit of {limit}")
            }
            Self::NoMatch { candidates } => {
                write!(f, "no pattern match among {candidates} candidate blobs")
            }
            Self::PoorFit {
                residual_px,
                limit_px,
            } => {
                write!(
                    f,
                    "best match fits poorly: residual {residual_px:.2} px > {limit_px:.2} px"
                )
            }
            Self::Ambiguous { ambiguity } => {
                write!(
                    f,
                    "ambiguous: a separate match scores {ambiguity:.2} of the best"
                )
            }
        }
    }
}

/// A found pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The RCM's pixel: its blob's weighted centroid, or, when
    /// [`Detection::rcm_inferred`], the fit of the other markers.
    pub rcm_px: [f64; 2],
    /// Eq. (8): azimuth of the RCM, degrees, positive right of the optical axis.
    pub azimuth_deg: f64,
    /// Eq. (7): elevation of the RCM, degrees, positive above the optical axis.
    pub elevation_deg: f64,
    /// Markers matched to blobs and kept by the fit, the RCM included when seen.
    pub markers_matched: usize,
    /// Eq. (6): summed distance between predicted and matched markers, pixels.
    pub match_error_px: f64,
    /// Whether the RCM was hidden (or its blob rejected) and its pixel comes from a
    /// similarity fit of the other markers to the predicted pattern.
    pub rcm_inferred: bool,
    /// RMS residual of that fit over the matched markers, pixels: how well the
    /// markers found have the predicted shape (for a [`Detection::blur_merged`]
    /// one, the root of the spread across the blur beyond the predicted layout's).
    pub residual_px: f64,
    /// Best match's cost over the best separate rival's: 0 = no rival, 1 = a tie.
    pub ambiguity: f64,
    /// Whether motion blur had merged the markers into streaks, so that no marker
    /// could be matched on its own and the RCM is the pattern's centre of mass less
    /// its predicted offset (then `rcm_inferred` is set and `markers_matched` is 0).
    pub blur_merged: bool,
    markers: [Option<[f64; 2]>; MAX_MARKERS],
    n_markers: usize,
}

impl Detection {
    /// Matched marker pixels in the pattern's order (index 0 the RCM); `None` for a
    /// marker not matched.
    pub fn markers_px(&self) -> &[Option<[f64; 2]>] {
        self.markers.get(..self.n_markers).unwrap_or(&[])
    }
}

/// Finds the pattern in frames. Owns its buffers: after the first frame of a size,
/// `detect` reuses them. Each call starts from a clean state.
#[derive(Debug)]
pub struct Detector {
    config: DetectorConfig,
    /// Distinct gamuts, and the gamut index of each canonical marker.
    gamuts: Vec<Gamut>,
    /// The gamuts' hue/saturation tests in integer form, made once.
    tests: Vec<ChromaTest>,
    canon_gamut: Vec<u8>,
    hist: [u32; 256],
    v_ranges: [Option<(u8, u8)>; MAX_GAMUTS],
    classifier: Classifier,
    runs: Vec<Runs>,
    labeller: Labeller,
    blobs: Vec<Blob>,
    predicted: Vec<Point2<f64>>,
    matcher: Matcher,
    refiner: Refiner,
    reason: Option<NotFound>,
    /// The last detection and the RCM pixel its pose predicted, for tracking.
    last: Option<(Detection, Point2<f64>)>,
    window_hist: [u32; 256],
    window_hit: bool,
}

impl Detector {
    /// A detector for `config`.
    ///
    /// # Errors
    /// An invalid matching parameter, a `marker_gamuts` list whose length is not
    /// the marker count, or more than [`MAX_GAMUTS`] distinct gamuts.
    pub fn new(config: DetectorConfig) -> Result<Self> {
        config.matching.validate(config.pattern.len())?;
        if config.threads == 0 || config.threads > crate::classify::MAX_THREADS {
            return Err(Error::InvalidParameter {
                field: "threads",
                value: config.threads as f64,
                expected: "in 1..=64",
            });
        }
        let n = config.pattern.len();
        let per_marker: Vec<Gamut> = match &config.marker_gamuts {
            Some(list) if list.len() != n => {
                return Err(Error::InvalidParameter {
                    field: "marker_gamuts",
                    value: list.len() as f64,
                    expected: "one gamut per marker",
                })
            }
            Some(list) => list.clone(),
            None => vec![config.gamut; n],
        };
        let mut gamuts: Vec<Gamut> = Vec::new();
        let mut given_gamut = Vec::with_capacity(n);
        for g in &per_marker {
            let idx = match gamuts.iter().position(|x| x == g) {
                Some(i) => i,
                None => {
                    gamuts.push(*g);
                    gamuts.len() - 1
                }
            };
            given_gamut.push(idx as u8);
        }
        if gamuts.len() > MAX_GAMUTS {
            return Err(Error::InvalidParameter {
                field: "marker_gamuts",
                value: gamuts.len() as f64,
                expected: "at most 4 distinct gamuts",
            });
        }
        let canon_gamut = config
            .pattern
            .order()
            .iter()
            .map(|&i| given_gamut.get(i).copied().unwrap_or(0))
            .collect();
        let mut det = Self {
            runs: vec![Runs::default(); gamuts.len()],
            tests: gamuts.iter().map(Gamut::chroma_test).collect(),
            gamuts,
            canon_gamut,
            config,
            hist: [0; 256],
            v_ranges: [None; MAX_GAMUTS],
            classifier: Classifier::default(),
            labeller: Labeller::default(),
            blobs: Vec::new(),
            predicted: Vec::new(),
            matcher: Matcher::default(),
            refiner: Refiner::default(),
            reason: None,
            last: None,
            window_hist: [0; 256],
            window_hit: false,
        };
        det.reserve();
        Ok(det)
    }

    /// Reserves every buffer for the worst case of the camera's frame size, so
    /// that `detect` never allocates. See the README for the bound this gives.
    fn reserve(&mut self) {
        let k = self.config.intrinsics;
        let (w, h) = (k.width(), k.height());
        let max_blobs = self.config.matching.max_blobs;
        let runs = (w as usize / 2 + 1) * h as usize;
        self.classifier
            .reserve(w, h, self.gamuts.len(), self.config.threads);
        for r in &mut self.runs {
            r.reserve_for(w, h);
        }
        self.labeller.reserve(runs, max_blobs.min(runs));
        self.blobs.reserve(max_blobs.min(runs));
        self.predicted.reserve(MAX_MARKERS);
        self.matcher.reserve(max_blobs.min(runs), w, h);
        self.refiner.reserve();
    }

    /// The configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Why the last `detect` returned `Ok(None)`; `None` after a detection or error.
    pub fn not_found_reason(&self) -> Option<NotFound> {
        self.reason
    }

    /// The blobs of the last frame (for overlays and diagnostics).
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs
    }

    /// Finds the RCM in `frame` given the camera `pose` from navigation.
    ///
    /// Returns `Ok(None)` when the pattern is not found; the reason is then in
    /// [`Detector::not_found_reason`]. Runs [`Detector::classify`],
    /// [`Detector::label`] and [`Detector::match_pattern`]; when no pattern matches,
    /// it re-cuts the classified pixels at stricter saturation floors (which
    /// separates markers that blur has bridged) and tries again.
    ///
    /// # Errors
    /// A frame whose size differs from the camera's, or a pose that puts a marker
    /// behind the camera.
    pub fn detect(&mut self, frame: &Frame, pose: &Pose) -> Result<Option<Detection>> {
        self.window_hit = false;
        self.reason = None;
        self.blobs.clear();
        // Check the pose before touching pixels: a bad pose is an error, not a miss.
        let side_px = self.predict(pose)?;
        if !self.classify(frame)? || !self.label() {
            return Ok(None);
        }
        let first = self.match_pattern(frame, pose)?;
        if first.is_some() {
            self.remember(first);
            return Ok(first);
        }
        let first_reason = self.reason;
        let base = self.base_saturation();
        // Re-cutting can only help while some blob is too large to be a marker
        // (markers bridged together), and a floor that removes no pixel is not
        // labelled and matched again. Both keep adversarial frames (all red,
        // colour noise) from paying for every retry.
        let amax = side_px * side_px * self.config.matching.area_ratio.1;
        let mut pixels = self.runs.iter().map(Runs::pixels).sum::<u64>();
        for &s_min in RETRY_SATURATIONS.iter().filter(|&&s| s > base) {
            if !self.blobs.iter().any(|b| f64::from(b.area) > amax) {
                break;
            }
            self.recut(frame, s_min);
            let now = self.runs.iter().map(Runs::pixels).sum::<u64>();
            if now == pixels {
                continue;
            }
            pixels = now;
            if !self.label() {
                break;
            }
            if let Some(d) = self.match_pattern(frame, pose)? {
                self.remember(Some(d));
                return Ok(Some(d));
            }
        }
        if let Some(d) = self.merged_by_blur(frame, side_px, first_reason) {
            self.reason = None;
            self.remember(Some(d));
            return Ok(Some(d));
        }
        self.reason = first_reason;
        self.last = None;
        Ok(None)
    }

    /// The last resort of [`Detector::detect`]: when too few marker-sized blobs (or
    /// no match) were left, motion blur may have merged the markers into streaks;
    /// look for the whole pattern as one blur-merged group (see `streaks`). Only
    /// for patterns of one colour.
    fn merged_by_blur(
        &mut self,
        frame: &Frame,
        side_px: f64,
        reason: Option<NotFound>,
    ) -> Option<Detection> {
        if !self.config.matching.blur_merged
            || self.gamuts.len() != 1
            || !matches!(
                reason,
                Some(NotFound::TooFewBlobs { .. } | NotFound::NoMatch { .. })
            )
        {
            return None;
        }
        self.recut(frame, 0);
        if !self.label() {
            return None;
        }
        let n = self.config.pattern.len();
        let k = self.config.intrinsics;
        let fit = crate::streaks::find(
            &self.blobs,
            0,
            self.predicted.get(..n).unwrap_or(&[]),
            side_px,
            (k.width(), k.height()),
        )?;
        // The binary centre of mass shifts with the threshold under the streaks'
        // faint ends; weigh the group's pixels by colour strength instead, as for
        // a marker (the group stands in for one blob).
        let group = Blob {
            area: 0,
            bbox: fit.bbox,
            centroid: fit.centre_px,
            spread: [0.0; 3],
            gamut: 0,
        };
        let runs = self.runs.first()?;
        let weighted = self.refiner.refine(frame, runs, &group, side_px);
        let rcm_px = [
            fit.rcm_px[0] + weighted[0] - fit.centre_px[0],
            fit.rcm_px[1] + weighted[1] - fit.centre_px[1],
        ];
        // The offset is the prediction's; an RCM it puts off the frame (or a
        // non-finite one) is no detection.
        let inside = |v: f64, n: u32| v.is_finite() && v >= -0.5 && v <= f64::from(n) - 0.5;
        if !(inside(rcm_px[0], k.width()) && inside(rcm_px[1], k.height())) {
            return None;
        }
        let (azimuth_deg, elevation_deg) = direction::angles_deg(&k, rcm_px);
        Some(Detection {
            rcm_px,
            azimuth_deg,
            elevation_deg,
            markers_matched: 0,
            match_error_px: 0.0,
            rcm_inferred: true,
            residual_px: fit.residual_px,
            ambiguity: 0.0,
            blur_merged: true,
            markers: [None; MAX_MARKERS],
            n_markers: n,
        })
    }

    fn remember(&mut self, d: Option<Detection>) {
        self.last = d.map(|d| {
            (
                d,
                self.predicted.first().copied().unwrap_or(Point2::origin()),
            )
        });
    }

    /// Like [`Detector::detect`], but when the previous call found the pattern it
    /// first searches a window around where the pattern should now be (the last
    /// detection moved by the change in the predicted RCM pixel between the two
    /// poses), using the last full frame's equalised value threshold. When the
    /// window gives no detection, the whole frame is searched as by `detect`.
    ///
    /// # Errors
    /// As [`Detector::detect`].
    pub fn track(&mut self, frame: &Frame, pose: &Pose) -> Result<Option<Detection>> {
        self.window_hit = false;
        self.reason = None;
        self.blobs.clear();
        let side_px = self.predict(pose)?;
        let k = self.config.intrinsics;
        check_size(frame, &k)?;
        if let Some((last, last_pred)) = self.last {
            let now = self.predicted.first().copied().unwrap_or(last_pred);
            let shift = now - last_pred;
            // The window: the last markers' box, moved, grown by three marker
            // sides (inter-frame pose error and blur) and at least 16 px.
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in last
                .markers_px()
                .iter()
                .flatten()
                .chain(core::iter::once(&last.rcm_px))
            {
                x0 = x0.min(p[0] + shift.x);
                y0 = y0.min(p[1] + shift.y);
                x1 = x1.max(p[0] + shift.x);
                y1 = y1.max(p[1] + shift.y);
            }
            let grow = (3.0 * side_px).max(16.0);
            let clip = |v: f64, max: u32| v.clamp(0.0, f64::from(max)) as u32;
            let cols = clip(x0 - grow, k.width())..clip(x1 + grow + 1.0, k.width());
            let rows = clip(y0 - grow, k.height())..clip(y1 + grow + 1.0, k.height());
            if !cols.is_empty() && !rows.is_empty() && self.v_ranges.iter().any(Option::is_some) {
                self.classifier.scan_window(
                    frame,
                    &self.tests,
                    1,
                    rows,
                    cols,
                    &mut self.window_hist,
                );
                let n = self.gamuts.len().min(MAX_GAMUTS);
                self.classifier
                    .resolve(frame, self.v_ranges.get(..n).unwrap_or(&[]));
                self.recut(frame, 0);
                if self.label() {
                    if let Some(d) = self.match_pattern(frame, pose)? {
                        self.remember(Some(d));
                        self.window_hit = true;
                        return Ok(Some(d));
                    }
                }
            }
        }
        self.detect(frame, pose)
    }

    /// Whether the last [`Detector::track`] found the pattern in its window
    /// (rather than by searching the whole frame).
    pub fn window_hit(&self) -> bool {
        self.window_hit
    }

    /// Lowest saturation floor of the gamuts, in 1/255.
    fn base_saturation(&self) -> u8 {
        let s = self
            .gamuts
            .iter()
            .map(|g| g.saturation().0)
            .fold(1.0, f64::min);
        (s * 255.0).floor().clamp(0.0, 255.0) as u8
    }

    /// Section 3.1.2, Eq. (4)-(5): predicted marker pixels (canonical order) and
    /// the predicted marker side in pixels.
    fn predict(&mut self, pose: &Pose) -> Result<f64> {
        let k = self.config.intrinsics;
        let rcm_depth = self
            .config
            .pattern
            .predict_into(&k, pose, &mut self.predicted)?;
        Ok(0.5 * (k.fx() + k.fy()) * self.config.pattern.marker_size_m() / rcm_depth)
    }

    /// Stage 1 of [`Detector::detect`] (Section 3.1.1): value histogram, equalised
    /// value threshold and gamut test, one pass over the pixels. Returns `false`
    /// (with a reason) when no pixel value can be in any gamut.
    ///
    /// # Errors
    /// A frame whose size differs from the camera's.
    pub fn classify(&mut self, frame: &Frame) -> Result<bool> {
        self.reason = None;
        self.blobs.clear();
        self.runs.iter_mut().for_each(|r| {
            r.runs.clear();
            r.row_end.clear();
        });
        let k = self.config.intrinsics;
        check_size(frame, &k)?;
        self.classifier
            .scan(frame, &self.tests, self.config.threads, &mut self.hist);
        let mut any = false;
        for (slot, g) in self.v_ranges.iter_mut().zip(&self.gamuts) {
            *slot = g.value_interval(&self.hist);
            any |= slot.is_some();
        }
        if !any {
            self.reason = Some(NotFound::NoValueInRange);
            return Ok(false);
        }
        let n = self.gamuts.len().min(MAX_GAMUTS);
        self.classifier
            .resolve(frame, self.v_ranges.get(..n).unwrap_or(&[]));
        self.recut(frame, 0);
        Ok(true)
    }

    /// Cuts every gamut's classified pixels to its value interval and saturation
    /// floor `s_min` (1/255).
    fn recut(&mut self, frame: &Frame, s_min: u8) {
        for (g, runs) in self.runs.iter_mut().enumerate() {
            match self.v_ranges.get(g).copied().flatten() {
                Some(_) => self.classifier.finish(frame, g, s_min, runs),
                None => {
                    runs.runs.clear();
                    runs.row_end.clear();
                }
            }
        }
    }

    /// Stage 2 (Eq. 1-3): connected components of the last classified frame and
    /// their centroids. Returns `false` (with a reason) when there are more than
    /// `max_blobs`.
    pub fn label(&mut self) -> bool {
        self.blobs.clear();
        let limit = self.config.matching.max_blobs;
        let mut total = 0usize;
        for (g, runs) in self.runs.iter().enumerate() {
            let rows = u32::try_from(runs.rows()).unwrap_or(u32::MAX);
            let count = self
                .labeller
                .label(runs, rows, limit, g as u8, &mut self.blobs);
            total = total.saturating_add(count);
        }
        if total > limit {
            self.blobs.clear();
            self.reason = Some(NotFound::TooManyBlobs {
                count: total,
                limit,
            });
            return false;
        }
        true
    }

    /// Stage 3 (Sections 3.1.2-3.2): prediction from `pose`, Eq. (6) over the
    /// blobs of the last labelled frame, sub-pixel refinement of the matched markers
    /// in `frame`, a similarity fit to the prediction, and the RCM's direction
    /// (Eq. 7-8).
    ///
    /// # Errors
    /// A pose that puts a marker behind the camera.
    pub fn match_pattern(&mut self, frame: &Frame, pose: &Pose) -> Result<Option<Detection>> {
        self.reason = None;
        let side_px = self.predict(pose)?;
        let k = self.config.intrinsics;
        let params = self.config.matching;
        let pred = Prediction {
            pixels: &self.predicted,
            pattern: &self.config.pattern,
            gamut: &self.canon_gamut,
            marker_area_px: side_px * side_px,
        };
        let m = self
            .matcher
            .run(&self.blobs, &pred, &params, k.width(), k.height());
        let n = self.config.pattern.len();
        let candidates = self.matcher.candidates().len();
        let Some(m) = m else {
            let needed = n.saturating_sub(params.max_missing);
            let reason = if candidates < needed {
                NotFound::TooFewBlobs { candidates, needed }
            } else {
                NotFound::NoMatch { candidates }
            };
            return Ok(self.not_found(reason));
        };
        if m.ambiguity() > params.max_ambiguity {
            return Ok(self.not_found(NotFound::Ambiguous {
                ambiguity: m.ambiguity(),
            }));
        }
        let Some(fit) = self.fit(frame, &m, side_px) else {
            return Ok(self.not_found(NotFound::NoMatch { candidates }));
        };
        let limit_px = (params.max_residual_fraction * side_px).max(0.5);
        if fit.rms_px > limit_px {
            return Ok(self.not_found(NotFound::PoorFit {
                residual_px: fit.rms_px,
                limit_px,
            }));
        }
        let (rcm_px, rcm_inferred) = match fit.refined.first().copied().flatten() {
            Some(q) => (q, false),
            None => (
                fit.apply(self.predicted.first().copied().unwrap_or(Point2::origin())),
                true,
            ),
        };
        if !(rcm_px[0].is_finite() && rcm_px[1].is_finite()) {
            return Ok(self.not_found(NotFound::NoMatch { candidates }));
        }
        let (azimuth_deg, elevation_deg) = direction::angles_deg(&k, rcm_px);
        let mut markers = [None; MAX_MARKERS];
        for (canon, &given) in self.config.pattern.order().iter().enumerate() {
            if let (Some(slot), Some(px)) = (markers.get_mut(given), fit.refined.get(canon)) {
                *slot = *px;
            }
        }
        Ok(Some(Detection {
            rcm_px,
            azimuth_deg,
            elevation_deg,
            markers_matched: fit.refined.iter().flatten().count(),
            match_error_px: m.error_px,
            rcm_inferred,
            residual_px: fit.rms_px,
            ambiguity: m.ambiguity(),
            blur_merged: false,
            markers,
            n_markers: n,
        }))
    }

    /// Refines the matched markers' centres and fits the predicted pattern to them
    /// with a similarity (scale, rotation, shift), dropping markers that disagree
    /// with the fit (a decoy merged into a marker, say) while the match keeps
    /// enough markers. `None` if fewer than 2 markers remain.
    fn fit(&mut self, frame: &Frame, m: &Match, side_px: f64) -> Option<Fit> {
        let n = self.predicted.len().min(MAX_MARKERS);
        let max_shift_px = (0.1 * side_px).max(1.0);
        let mut refined = [None; MAX_MARKERS];
        for (k, slot) in refined.iter_mut().enumerate().take(n) {
            let Some(b) = m
                .blob
                .get(k)
                .copied()
                .flatten()
                .and_then(|i| self.blobs.get(i as usize))
            else {
                continue;
            };
            // The binary centroid is within about half a pixel of the truth; a
            // refined one further from it than that means the window is spoilt.
            let Some(runs) = self.runs.get(usize::from(b.gamut)) else {
                continue;
            };
            let q = self.refiner.refine(frame, runs, b, max_shift_px);
            *slot = Some(q);
        }
        // An outlier is a marker whose centre is off the fitted pattern by more
        // than a fifth of a marker (at least 0.75 px).
        let outlier_px = (0.2 * side_px).max(0.75);
        let min_kept = n.saturating_sub(self.config.matching.max_missing).max(3);
        loop {
            let fit = Fit::solve(self.predicted.get(..n).unwrap_or(&[]), &refined)?;
            let kept = refined.iter().flatten().count();
            let worst = fit.worst;
            match worst {
                Some((k, r)) if r > outlier_px && kept > min_kept => {
                    if let Some(s) = refined.get_mut(k) {
                        *s = None;
                    }
                }
                _ => return Some(Fit { refined, ..fit }),
            }
        }
    }

    fn not_found(&mut self, reason: NotFound) -> Option<Detection> {
        self.reason = Some(reason);
        None
    }
}

/// A frame of another size than the camera's is unusable input.
fn check_size(frame: &Frame, k: &Intrinsics) -> Result<()> {
    if frame.width() != k.width() || frame.height() != k.height() {
        return Err(Error::FrameSizeMismatch {
            frame_width: frame.width(),
            frame_height: frame.height(),
            camera_width: k.width(),
            camera_height: k.height(),
        });
    }
    Ok(())
}

/// A similarity `q = [a −b; b a]·(p − p̄) + q̄` fitted by least squares.
#[derive(Debug, Clone, Copy)]
struct Fit {
    a: f64,
    b: f64,
    p_mean: Vector2<f64>,
    q_mean: Vector2<f64>,
    rms_px: f64,
    /// Marker with the largest residual, and that residual.
    worst: Option<(usize, f64)>,
    refined: [Option<[f64; 2]>; MAX_MARKERS],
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

    fn apply(&self, p: Point2<f64>) -> [f64; 2] {
        let d = p.coords - self.p_mean;
        let q =
            Vector2::new(self.a * d.x - self.b * d.y, self.b * d.x + self.a * d.y) + self.q_mean;
        [q.x, q.y]
    }
}
