//! The detector: validated configuration, owned per-frame buffers, and `detect()`,
//! which reads like the paper's Section 3: blobs (3.1.1), prediction (3.1.2), RCM
//! detection (3.1.3), direction (3.2).

use core::fmt;

use nalgebra::Point2;

use crate::blobs::{Blob, Labeller};
use crate::camera::{Intrinsics, Pose};
use crate::classify::{Classifier, Runs};
use crate::direction;
use crate::error::{Error, Result};
use crate::frame::Frame;
use crate::gamut::Gamut;
use crate::matching::{MatchParams, Matcher, Prediction};
use crate::pattern::{Pattern, MAX_MARKERS};

/// Everything a [`Detector`] needs; checked by [`Detector::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorConfig {
    /// Camera intrinsics; frames must have its size.
    pub intrinsics: Intrinsics,
    /// The marker pattern (marker 0 is the RCM).
    pub pattern: Pattern,
    /// The markers' colour gamut.
    pub gamut: Gamut,
    /// Matching parameters.
    pub matching: MatchParams,
}

impl DetectorConfig {
    /// A configuration with the red preset and default matching.
    pub fn new(intrinsics: Intrinsics, pattern: Pattern) -> Self {
        Self {
            intrinsics,
            pattern,
            gamut: Gamut::default(),
            matching: MatchParams::default(),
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
        }
    }
}

/// A found pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The RCM's pixel (centroid of its blob).
    pub rcm_px: [f64; 2],
    /// Eq. (8): azimuth of the RCM, degrees, positive right of the optical axis.
    pub azimuth_deg: f64,
    /// Eq. (7): elevation of the RCM, degrees, positive above the optical axis.
    pub elevation_deg: f64,
    /// Markers matched to blobs, the RCM included.
    pub markers_matched: usize,
    /// Eq. (6): summed distance between predicted and matched markers, pixels.
    pub match_error_px: f64,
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
    hist: [u32; 256],
    classifier: Classifier,
    runs: Runs,
    labeller: Labeller,
    blobs: Vec<Blob>,
    predicted: Vec<Point2<f64>>,
    matcher: Matcher,
    reason: Option<NotFound>,
}

impl Detector {
    /// A detector for `config`.
    ///
    /// # Errors
    /// An invalid matching parameter, or a pattern larger than the matching
    /// parameters allow (`max_missing`).
    pub fn new(config: DetectorConfig) -> Result<Self> {
        config.matching.validate(config.pattern.len())?;
        Ok(Self {
            config,
            hist: [0; 256],
            classifier: Classifier::default(),
            runs: Runs::default(),
            labeller: Labeller::default(),
            blobs: Vec::new(),
            predicted: Vec::new(),
            matcher: Matcher::default(),
            reason: None,
        })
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
    /// [`Detector::not_found_reason`]. Equivalent to [`Detector::classify`],
    /// [`Detector::label`] and [`Detector::match_pattern`] in turn.
    ///
    /// # Errors
    /// A frame whose size differs from the camera's, or a pose that puts a marker
    /// behind the camera.
    pub fn detect(&mut self, frame: &Frame, pose: &Pose) -> Result<Option<Detection>> {
        self.reason = None;
        self.blobs.clear();
        // Check the pose before touching pixels: a bad pose is an error, not a miss.
        self.predict(pose)?;
        if !self.classify(frame)? || !self.label() {
            return Ok(None);
        }
        self.match_pattern(pose)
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
    /// (with a reason) when no pixel value can be in the gamut.
    ///
    /// # Errors
    /// A frame whose size differs from the camera's.
    pub fn classify(&mut self, frame: &Frame) -> Result<bool> {
        self.reason = None;
        self.blobs.clear();
        self.runs.runs.clear();
        self.runs.row_end.clear();
        let k = self.config.intrinsics;
        if frame.width() != k.width() || frame.height() != k.height() {
            return Err(Error::FrameSizeMismatch {
                frame_width: frame.width(),
                frame_height: frame.height(),
                camera_width: k.width(),
                camera_height: k.height(),
            });
        }
        let chroma = self.config.gamut.chroma_test();
        self.classifier.scan(frame, &chroma, &mut self.hist);
        let Some(v_range) = self.config.gamut.value_interval(&self.hist) else {
            self.reason = Some(NotFound::NoValueInRange);
            return Ok(false);
        };
        self.classifier.finish(v_range, &mut self.runs);
        Ok(true)
    }

    /// Stage 2 (Eq. 1-3): connected components of the last classified frame and
    /// their centroids. Returns `false` (with a reason) when there are more than
    /// `max_blobs`.
    pub fn label(&mut self) -> bool {
        self.blobs.clear();
        let limit = self.config.matching.max_blobs;
        let rows = u32::try_from(self.runs.rows()).unwrap_or(u32::MAX);
        let count = self
            .labeller
            .label(&self.runs, rows, limit, &mut self.blobs);
        if count > limit {
            self.reason = Some(NotFound::TooManyBlobs { count, limit });
            return false;
        }
        true
    }

    /// Stage 3 (Sections 3.1.2-3.2): prediction from `pose`, Eq. (6) over the
    /// blobs of the last labelled frame, and the RCM's direction (Eq. 7-8).
    ///
    /// # Errors
    /// A pose that puts a marker behind the camera.
    pub fn match_pattern(&mut self, pose: &Pose) -> Result<Option<Detection>> {
        self.reason = None;
        let side_px = self.predict(pose)?;
        let k = self.config.intrinsics;
        let pred = Prediction {
            pixels: &self.predicted,
            tree: self.config.pattern.tree(),
            marker_area_px: side_px * side_px,
        };
        let m = self.matcher.run(
            &self.blobs,
            &pred,
            &self.config.matching,
            k.width(),
            k.height(),
        );
        let n = self.config.pattern.len();
        let candidates = self.matcher.candidates().len();
        let Some(m) = m else {
            let needed = n - self.config.matching.max_missing;
            let reason = if candidates < needed {
                NotFound::TooFewBlobs { candidates, needed }
            } else {
                NotFound::NoMatch { candidates }
            };
            return Ok(self.not_found(reason));
        };

        // 3.2: direction of the RCM (Eq. 7-8).
        let Some(rcm) = self.blobs.get(m.rcm_blob) else {
            return Ok(self.not_found(NotFound::NoMatch { candidates }));
        };
        let rcm_px = rcm.centroid;
        let (azimuth_deg, elevation_deg) = direction::angles_deg(&k, rcm_px);
        let mut markers = [None; MAX_MARKERS];
        for (canon, &given) in self.config.pattern.order().iter().enumerate() {
            let px = m
                .blob
                .get(canon)
                .copied()
                .flatten()
                .and_then(|b| self.blobs.get(b as usize))
                .map(|b| b.centroid);
            if let Some(slot) = markers.get_mut(given) {
                *slot = px;
            }
        }
        Ok(Some(Detection {
            rcm_px,
            azimuth_deg,
            elevation_deg,
            markers_matched: m.matched,
            match_error_px: m.error_px,
            markers,
            n_markers: n,
        }))
    }

    fn not_found(&mut self, reason: NotFound) -> Option<Detection> {
        self.reason = Some(reason);
        None
    }
}
