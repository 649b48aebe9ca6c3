//! The detector: validated configuration, owned per-frame buffers, and `detect()`,
//! which reads like the paper's Section 3: prediction (3.1.2), classification and
//! blobs (3.1.1), RCM detection (3.1.3), direction (3.2), then one recovery step
//! (see `recover`) when no pattern matched.

// Bounds: Marker counts are at most `MAX_MARKERS`, gamut counts at most
// `MAX_GAMUTS`, frame sides at most `MAX_SIDE` (2^14), so run counts stay below
// 2^28; the rest is f64.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use nalgebra::Point2;

use crate::blobs::{Blob, Labeller};
use crate::camera::{Intrinsics, Pose};
use crate::classify::{Classifier, MAX_THREADS};
use crate::detection::{Detection, NotFound, Outcome};
use crate::direction;
use crate::error::{Error, Result};
use crate::fit;
use crate::frame::Frame;
use crate::gamut::{Gamut, MAX_GAMUTS};
use crate::matching::{MatchParams, Matcher, Target};
use crate::pattern::{Pattern, MAX_MARKERS};
use crate::predict::Prediction;
use crate::recover;
use crate::refine::Refiner;
use crate::runs::Runs;

/// Everything a [`Detector`] needs; checked by [`Detector::new`]. Made by
/// [`DetectorConfig::new`] and the `with_` methods (fields may be added).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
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
    /// The raw values, `max(r, g, b)`, between which each gamut's
    /// equalised-value floor (Section 3.1.1) is held, `(lowest, highest)`. The
    /// paper's floor is a rank: the darkest quarter of the frame is dropped.
    /// In a pale, nearly uniform frame (sand, concrete, snow) nearly every
    /// ground pixel is brighter than the markers, so that floor climbs into
    /// the markers' own values and they vanish or shatter; held at or below
    /// `highest`, a pixel that bright and as saturated as the gamut asks always
    /// counts. In a dark, noisy frame the floor falls among the noise, whose
    /// hue is arbitrary and which bridges markers; held at or above `lowest`,
    /// the darkest pixels never count. `(0, 255)` is the paper's floor
    /// unchanged. Default [`DEFAULT_VALUE_FLOOR_RANGE`].
    pub value_floor_range: (u8, u8),
    /// Threads for the pass over the pixels (1: the calling thread only, as flight
    /// software that pins a core wants; more use rayon's global pool and need the
    /// `rayon` feature, without which [`Detector::new`] refuses them). Results are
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
            value_floor_range: DEFAULT_VALUE_FLOOR_RANGE,
            threads: 1,
        }
    }

    /// The default gamut for every marker.
    #[must_use]
    pub fn with_gamut(mut self, gamut: Gamut) -> Self {
        self.gamut = gamut;
        self
    }

    /// A gamut per marker, in the pattern's order (`None`: `gamut` for all).
    #[must_use]
    pub fn with_marker_gamuts(mut self, gamuts: Option<Vec<Gamut>>) -> Self {
        self.marker_gamuts = gamuts;
        self
    }

    /// Matching parameters.
    #[must_use]
    pub fn with_matching(mut self, matching: MatchParams) -> Self {
        self.matching = matching;
        self
    }

    /// The range the equalised-value floor is held in
    /// ([`DetectorConfig::value_floor_range`]).
    #[must_use]
    pub fn with_value_floor_range(mut self, lowest: u8, highest: u8) -> Self {
        self.value_floor_range = (lowest, highest);
        self
    }

    /// The paper's method as published (`[detector] method = "paper"`):
    /// [`MatchParams::paper`] and the equalised-value floor as it falls.
    #[must_use]
    pub fn with_paper_method(mut self) -> Self {
        self.matching = MatchParams::paper(self.pattern.len());
        self.value_floor_range = (0, u8::MAX);
        self
    }

    /// Threads for the pass over the pixels.
    #[must_use]
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads;
        self
    }
}

/// Default [`DetectorConfig::value_floor_range`]. Above: a pixel of value 80
/// and the preset gamuts' saturation 0.4 has a chroma, `max − min`, of at least
/// 32 levels, several times a camera's noise, so its hue is its surface's.
/// Below: under 24 a pixel's chroma is at most 24 levels, a few times the noise
/// of a dark frame's high gain, so its hue is mostly noise's.
pub const DEFAULT_VALUE_FLOOR_RANGE: (u8, u8) = (24, 80);

/// Each gamut's raw-value interval for a frame of value histogram `hist`: the
/// paper's equalised-value range (Section 3.1.1), its floor held within
/// `floor` (see [`DetectorConfig::value_floor_range`]); `None` for a gamut
/// whose top lies below the floor.
pub(crate) fn value_ranges(
    gamuts: &[Gamut],
    hist: &[u32; 256],
    floor: (u8, u8),
) -> [Option<(u8, u8)>; MAX_GAMUTS] {
    let mut v_ranges = [None; MAX_GAMUTS];
    for (slot, g) in v_ranges.iter_mut().zip(gamuts) {
        // A gamut whose values all lie below the floor's lowest has none left.
        *slot = g.value_interval(hist).and_then(|(lo, hi)| {
            let lo = lo.min(floor.1).max(floor.0);
            (lo <= hi).then_some((lo, hi))
        });
    }
    v_ranges
}

/// What the stages read of the configuration, fixed when the detector is made.
#[derive(Debug)]
pub(crate) struct Setup {
    pub(crate) config: DetectorConfig,
    /// Distinct gamuts (at most [`MAX_GAMUTS`]).
    pub(crate) gamuts: Vec<Gamut>,
    /// The gamut index of each canonical marker.
    pub(crate) canon_gamut: Vec<u8>,
    /// The gamut index of each marker in the pattern's given order.
    pub(crate) given_gamut: Vec<u8>,
    /// Which markers land on one of their colour under each step of the
    /// pattern (the relaxed matches' test for a shifted reading).
    pub(crate) steps: crate::recover::Steps,
}

/// The buffers of the stages after classification, reserved once.
#[derive(Debug, Default)]
pub(crate) struct Stages {
    /// Each gamut's runs at a stricter saturation floor (the recovery's re-cuts).
    pub(crate) runs: Vec<Runs>,
    pub(crate) labeller: Labeller,
    /// The blobs of the stage that labelled last.
    pub(crate) blobs: Vec<Blob>,
    pub(crate) matcher: Matcher,
    pub(crate) refiner: Refiner,
    /// Room for the predicted pixels.
    pub(crate) scratch: Vec<Point2<f64>>,
    /// The pixel box `[x0, y0, x1, y1]` of the blur-merged group the last
    /// recovery found the pattern as (a streak reaches well past the markers'
    /// centres, and tracking's window must hold all of it).
    pub(crate) streak_box: Option<[u32; 4]>,
    /// The local-contrast cut's block statistics.
    pub(crate) contrast: crate::recover::ContrastScratch,
    /// The last hidden row's reading whose evidence the occlusion test found
    /// undecided in this recovery (see `recover::relaxed::on_blobs`), as its
    /// match placed the markers: a later relaxed match of the same markers at
    /// the same places is not refined and tested again.
    pub(crate) undecided: Option<crate::recover::Reading>,
    /// Whether the last whole frame's recovery read blur streaks among its
    /// first blobs (`recover::relaxed::streaky`), which puts the contrast cut
    /// first. Tracking's window orders its retries by it rather than by its
    /// own blobs, which the window's edge may clip: the window then finds
    /// what the whole frame found.
    pub(crate) streaked: bool,
}

/// What tracking keeps from frame to frame.
#[derive(Debug)]
pub(crate) struct Tracking {
    /// The last detection, the RCM pixel its pose predicted, and the box of
    /// the pixels it came from (see [`crate::track::extent`]).
    pub(crate) last: Option<(Detection, Point2<f64>, [f64; 4])>,
    /// The last whole frame's value interval of each gamut.
    pub(crate) v_ranges: [Option<(u8, u8)>; MAX_GAMUTS],
    /// Whether the last `track` found the pattern in its window.
    pub(crate) window_hit: bool,
}

/// Finds the pattern in frames. Owns its buffers: after the first frame of a size,
/// `detect` reuses them. Each call starts from a clean state.
#[derive(Debug)]
pub struct Detector {
    pub(crate) setup: Setup,
    pub(crate) classifier: Classifier,
    pub(crate) stages: Stages,
    pub(crate) tracking: Tracking,
}

impl Detector {
    /// A detector for `config`. Asks the CPU once which vector kernels it runs.
    ///
    /// # Errors
    /// An invalid matching parameter, a `marker_gamuts` list whose length is not
    /// the marker count, more than [`MAX_GAMUTS`] distinct gamuts, or a thread
    /// count out of range.
    pub fn new(config: DetectorConfig) -> Result<Self> {
        config.matching.validate(config.pattern.len())?;
        if config.threads == 0 || config.threads > MAX_THREADS {
            return Err(Error::InvalidParameter {
                field: "threads",
                value: config.threads as f64,
                expected: "in 1..=64",
            });
        }
        let (lowest, highest) = config.value_floor_range;
        if lowest > highest {
            return Err(Error::InvalidParameter {
                field: "value_floor_range",
                value: f64::from(lowest),
                expected: "lowest ≤ highest",
            });
        }
        #[cfg(not(feature = "rayon"))]
        if config.threads > 1 {
            return Err(Error::InvalidParameter {
                field: "threads",
                value: config.threads as f64,
                expected: "1 (more threads need the `rayon` feature)",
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
        let tests: Vec<_> = gamuts.iter().map(Gamut::chroma_test).collect();
        let mut det = Self {
            classifier: Classifier::new(&tests),
            stages: Stages {
                runs: vec![Runs::default(); gamuts.len()],
                ..Stages::default()
            },
            setup: Setup {
                gamuts,
                canon_gamut,
                steps: crate::recover::Steps::new(&config.pattern, &given_gamut),
                given_gamut,
                config,
            },
            tracking: Tracking {
                last: None,
                v_ranges: [None; MAX_GAMUTS],
                window_hit: false,
            },
        };
        // Every value interval `value_ranges` gives starts at the floor's lowest
        // or above, so the pass may drop darker pixels at once.
        let lowest = det.setup.config.value_floor_range.0;
        det.classifier.set_value_floor(lowest);
        det.reserve();
        Ok(det)
    }

    /// Reserves every buffer for the worst case of the camera's frame size, so
    /// that `detect` never allocates. See the README for the bound this gives.
    fn reserve(&mut self) {
        let config = &self.setup.config;
        let k = config.intrinsics;
        let (w, h) = (k.width(), k.height());
        let max_blobs = config.matching.max_blobs;
        let runs = (w as usize / 2 + 1) * h as usize;
        self.classifier.reserve(w, h, config.threads);
        let s = &mut self.stages;
        for r in &mut s.runs {
            r.reserve_for(w, h);
        }
        s.labeller.reserve(runs, max_blobs.min(runs));
        s.blobs.reserve(max_blobs.min(runs));
        s.scratch.reserve(MAX_MARKERS);
        s.matcher.reserve(max_blobs.min(runs), w, h);
        s.refiner.reserve();
        s.contrast.reserve(w);
    }

    /// The configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.setup.config
    }

    /// The blobs of the last frame (for overlays and diagnostics): those of the
    /// last labelling `detect` or `track` ran.
    pub fn blobs(&self) -> &[Blob] {
        &self.stages.blobs
    }

    /// Finds the RCM in `frame` given the camera `pose` from navigation.
    ///
    /// Returns `Ok(Err(reason))` when the pattern is not found (see [`Outcome`]).
    /// The paper's steps run in order: the prediction from the pose (Eq. 4-5),
    /// the classification of the pixels and their blobs (Section 3.1.1, Eq. 1-3),
    /// the match (Eq. 6) with its fit, and the direction (Eq. 7-8). The pattern
    /// is looked for within the pose error's reach of the predicted one
    /// ([`MatchParams::pose_error_deg`], [`MatchParams::pose_error_m`]; the
    /// whole frame under [`MatchParams::whole_frame`]); the value histogram
    /// still ranks the whole frame. When no
    /// pattern matches, the recovery step re-cuts the classified pixels at
    /// stricter saturation floors and narrower hue windows (which separates markers
    /// that blur has bridged or that merged with ground of their hue), first where
    /// a partial match puts the pattern, then tries a match that misses more
    /// markers under a tight fit, then cuts the frame near the predicted pattern
    /// by local contrast in the gamut's colour (markers that blur mixed with
    /// coloured ground), and last looks for markers merged into streaks by
    /// motion blur; all of it within [`MatchParams::recovery_budget`].
    ///
    /// # Errors
    /// A frame whose size differs from the camera's, or a pose that puts a marker
    /// behind the camera.
    pub fn detect(&mut self, frame: &Frame, pose: &Pose) -> Result<Outcome> {
        let mut budget = recover::Budget::new(&self.setup);
        self.detect_within(frame, pose, &mut budget)
    }

    /// [`Detector::detect`] with the recovery's work taken from `budget`
    /// (tracking's fallback spends what its window left).
    pub(crate) fn detect_within(
        &mut self,
        frame: &Frame,
        pose: &Pose,
        budget: &mut recover::Budget,
    ) -> Result<Outcome> {
        self.tracking.window_hit = false;
        self.tracking.last = None;
        self.stages.blobs.clear();
        self.stages.streak_box = None;
        let setup = &self.setup;
        let k = setup.config.intrinsics;
        // Section 3.1.2 first: a bad pose is an error, not a miss, and is found
        // before touching pixels.
        let pred = Prediction::new(&setup.config.pattern, &k, pose, &mut self.stages.scratch)?;
        check_size(frame, &k)?;

        // Section 3.1.1: one pass over the pixels, then each gamut's equalised
        // value interval from the histogram.
        let searched = searched(setup, &pred, frame);
        let scan = self
            .classifier
            .scan_reach(frame, setup.config.threads, searched);
        let v_ranges = value_ranges(&setup.gamuts, scan.hist(), setup.config.value_floor_range);
        self.tracking.v_ranges = v_ranges;
        if v_ranges.iter().all(Option::is_none) {
            return Ok(Err(NotFound::NoValueInRange));
        }
        let n_gamuts = setup.gamuts.len().min(MAX_GAMUTS);
        let mut classified = scan.resolve(v_ranges.get(..n_gamuts).unwrap_or(&[]));

        // Eq. (1)-(3): the blobs.
        let stages = &mut self.stages;
        stages.streaked = false;
        let cands = |g: usize| classified.candidates(g);
        if let Err(miss) = label(setup, stages, n_gamuts, cands) {
            return Ok(Err(miss));
        }

        // Eq. (6)-(8): the match, its fit and the RCM's direction.
        let first = locate(setup, stages, classified.frame(), cands, &pred);
        let outcome = match first {
            Ok(d) => Ok(d),
            Err(miss) => recover::recover(
                setup,
                stages,
                &mut classified,
                &pred,
                miss,
                false,
                searched,
                budget,
            ),
        };
        self.tracking.last = outcome
            .ok()
            .map(|d| (d, pred.rcm(), crate::track::extent(&d, &pred, stages)));
        Ok(outcome)
    }

    /// Whether the last [`Detector::track`] found the pattern in its window
    /// (rather than by searching the whole frame).
    pub fn window_hit(&self) -> bool {
        self.tracking.window_hit
    }
}

/// The part of `frame` the first match searches and the pass classifies: the
/// pose error's reach of the predicted pattern, where the retries look too, or
/// the whole frame under [`MatchParams::whole_frame`] (the paper's method).
pub(crate) fn searched(setup: &Setup, pred: &Prediction, frame: &Frame) -> crate::runs::Window {
    if setup.config.matching.whole_frame {
        crate::runs::Window::whole(frame.width(), frame.height())
    } else {
        recover::window(setup, pred)
    }
}

/// Eq. (1)-(3): the connected components of each gamut's runs (`runs(g)`) and
/// their centroids into the stages' blobs; too many components is a miss.
pub(crate) fn label<'r>(
    setup: &Setup,
    stages: &mut Stages,
    n_gamuts: usize,
    runs: impl Fn(usize) -> Option<&'r Runs>,
) -> core::result::Result<(), NotFound> {
    let blobs = &mut stages.blobs;
    blobs.clear();
    let limit = setup.config.matching.max_blobs;
    let mut total = 0usize;
    for g in 0..n_gamuts {
        let Some(runs) = runs(g) else { continue };
        let rows = u32::try_from(runs.rows()).unwrap_or(u32::MAX);
        let count = stages.labeller.label(runs, rows, limit, g as u8, blobs);
        total = total.saturating_add(count);
    }
    if total > limit {
        blobs.clear();
        return Err(NotFound::TooManyBlobs {
            count: total,
            limit,
        });
    }
    Ok(())
}

/// Sections 3.1.3-3.2: Eq. (6) over the stages' blobs against the prediction,
/// sub-pixel refinement of the matched markers in `frame` (each gamut's runs from
/// `runs`), the similarity fit to the prediction, and the RCM's direction
/// (Eq. 7-8).
pub(crate) fn locate<'r>(
    setup: &Setup,
    stages: &mut Stages,
    frame: &Frame,
    runs: impl Fn(usize) -> Option<&'r Runs>,
    pred: &Prediction,
) -> Outcome {
    locate_with(setup, stages, frame, runs, pred, &setup.config.matching)
}

/// [`locate`] under matching parameters `params` other than the configuration's
/// (the recovery's stricter limits).
pub(crate) fn locate_with<'r>(
    setup: &Setup,
    stages: &mut Stages,
    frame: &Frame,
    runs: impl Fn(usize) -> Option<&'r Runs>,
    pred: &Prediction,
    params: &MatchParams,
) -> Outcome {
    locate_unless(setup, stages, frame, runs, pred, params, |_, _| false)
}

/// [`locate_with`], unless `skip` says of the match (before its markers are
/// refined) and the blobs it indexes that it is not worth refining: then
/// [`NotFound::NoMatch`].
pub(crate) fn locate_unless<'r>(
    setup: &Setup,
    stages: &mut Stages,
    frame: &Frame,
    runs: impl Fn(usize) -> Option<&'r Runs>,
    pred: &Prediction,
    params: &MatchParams,
    skip: impl FnOnce(&crate::matching::Match, &[Blob]) -> bool,
) -> Outcome {
    let config = &setup.config;
    let k = config.intrinsics;
    let params = *params;
    let side_px = pred.side_px();
    let target = Target {
        pixels: pred.pixels(),
        pattern: &config.pattern,
        gamut: &setup.canon_gamut,
        marker_area_px: side_px * side_px,
    };
    let blobs = &stages.blobs;
    let m = stages
        .matcher
        .run(blobs, &target, &params, k.width(), k.height());
    let n = config.pattern.len();
    let candidates = stages.matcher.candidates().len();
    let Some(m) = m else {
        let needed = n.saturating_sub(params.max_missing);
        return Err(if candidates < needed {
            NotFound::TooFewBlobs { candidates, needed }
        } else {
            NotFound::NoMatch { candidates }
        });
    };
    if m.ambiguity() > params.max_ambiguity {
        return Err(NotFound::Ambiguous {
            ambiguity: m.ambiguity(),
        });
    }
    if skip(&m, blobs) {
        return Err(NotFound::NoMatch { candidates });
    }
    let refiner = &mut stages.refiner;
    let Some(fit) = fit::refine_and_fit(frame, runs, blobs, &m, pred, refiner, &params) else {
        return Err(NotFound::NoMatch { candidates });
    };
    let limit_px = (params.max_residual_fraction * side_px).max(0.5);
    if fit.rms_px > limit_px {
        return Err(NotFound::PoorFit {
            residual_px: fit.rms_px,
            limit_px,
        });
    }
    let (rcm_px, rcm_inferred) = match fit.refined[0] {
        Some(q) => (q, false),
        None => (fit.apply(pred.rcm()), true),
    };
    if !(rcm_px[0].is_finite() && rcm_px[1].is_finite()) {
        return Err(NotFound::NoMatch { candidates });
    }
    // A refined RCM lies on its blob, inside the frame; an inferred one comes from
    // the fit and may not (the RCM hidden by the frame's edge). Every detection's
    // pixel is one the frame holds, as the blur-merged path also requires.
    if !crate::detection::inside_frame(rcm_px, &k) {
        return Err(NotFound::InferredOffFrame { rcm_px });
    }
    // Eq. (7)-(8) hold on pinhole coordinates: the RCM's frame pixel is
    // undistorted first (itself when the camera has no distortion).
    let Some(ideal_px) = k.undistort_pixel(rcm_px) else {
        return Err(NotFound::BeyondLensModel { rcm_px });
    };
    let (azimuth_deg, elevation_deg) = direction::angles_deg(&k, ideal_px);
    let mut markers = [None; MAX_MARKERS];
    for (canon, &given) in config.pattern.order().iter().enumerate() {
        if let (Some(slot), Some(px)) = (markers.get_mut(given), fit.refined.get(canon)) {
            *slot = *px;
        }
    }
    Ok(Detection {
        rcm_px,
        azimuth_deg,
        elevation_deg,
        markers_matched: fit.refined.iter().flatten().count(),
        match_error_px: m.error_px,
        rcm_inferred,
        residual_px: fit.rms_px,
        ambiguity: m.ambiguity(),
        blur_merged: false,
        hidden_row_resolved: false,
        markers,
        n_markers: n,
    })
}

/// A frame of another size than the camera's is unusable input.
pub(crate) fn check_size(frame: &Frame, k: &Intrinsics) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A histogram with `count` pixels at each value of each range.
    fn hist(parts: &[(core::ops::RangeInclusive<usize>, u32)]) -> [u32; 256] {
        let mut h = [0u32; 256];
        for (values, count) in parts {
            for v in values.clone() {
                h[v] = *count;
            }
        }
        h
    }

    #[test]
    fn the_value_floor_is_held_in_its_range() {
        let red = [Gamut::default()];
        let held = |h: &[u32; 256], range| value_ranges(&red, h, range)[0];
        // Pale ground, 230-250, with a few markers at 190-210: the paper's floor
        // (the darkest quarter dropped) lies within the ground, above every marker.
        let pale = hist(&[(190..=210, 1), (230..=250, 1000)]);
        let (paper_lo, _) = held(&pale, (0, 255)).unwrap();
        assert!(paper_lo > 210, "paper's floor {paper_lo}");
        assert_eq!(held(&pale, DEFAULT_VALUE_FLOOR_RANGE), Some((80, 255)));
        // A dark frame, 0-12, lit markers at 150-200: the paper's floor lies in
        // the dark noise; held, it is the range's lowest.
        let dark = hist(&[(0..=12, 1000), (150..=200, 1)]);
        let (paper_lo, _) = held(&dark, (0, 255)).unwrap();
        assert!(paper_lo < 12, "paper's floor {paper_lo}");
        assert_eq!(held(&dark, DEFAULT_VALUE_FLOOR_RANGE), Some((24, 255)));
        // A gamut that ends below the floor's lowest keeps nothing.
        let dim_gamut = [Gamut::new((340.0, 20.0), (0.4, 1.0), (0.0, 0.05)).unwrap()];
        assert_eq!(
            value_ranges(&dim_gamut, &dark, DEFAULT_VALUE_FLOOR_RANGE)[0],
            None
        );
        // An ordinary frame: the floor falls inside the range and is unchanged.
        let plain = hist(&[(0..=255, 10)]);
        let paper = held(&plain, (0, 255));
        assert_eq!(held(&plain, DEFAULT_VALUE_FLOOR_RANGE), paper);
    }
}
