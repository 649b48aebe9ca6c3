//! What a frame gives: a [`Detection`] (Sections 3.1.3 and 3.2), or the
//! [`NotFound`] reason there is none.

use core::fmt;

use crate::error::{Error, Result};
use crate::pattern::MAX_MARKERS;

/// Why a frame gave no detection. Not an error: the pattern may simply not be there.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    /// The RCM is hidden and the pixel inferred for it from the other markers lies
    /// outside the frame: no pixel the sensor saw vouches for it.
    InferredOffFrame {
        /// The inferred pixel.
        rcm_px: [f64; 2],
    },
    /// The RCM was found at a pixel where the camera's lens model cannot be
    /// inverted (outside the field its calibration covers), so it has no
    /// trustworthy direction.
    BeyondLensModel {
        /// Where the RCM appears in the frame, pixels.
        rcm_px: [f64; 2],
    },
    /// The first match failed and the recovery's retries stopped at their work
    /// budget ([`crate::MatchParams::recovery_budget`]), or some of them at the
    /// share of it they may spend, and no retry found the pattern.
    // Non-exhaustive: what a budget stop reports may grow, as `first_miss` did.
    #[non_exhaustive]
    RecoveryBudget {
        /// Work charged to the budget, in pixel visits: the frame's first
        /// labelling and match, then the retries (matching and the streak
        /// search charged as the pixel visits that take as long).
        spent_px: u64,
        /// Why the first match failed: the reason a frame whose retries all
        /// ran and found nothing would give (a match's reason: the retries
        /// only follow a labelling that succeeded, so never
        /// `NoValueInRange`, `TooManyBlobs` or `RecoveryBudget`).
        first_miss: MissKind,
    },
}

/// Which [`NotFound`] reason, without its figures: why a frame's first match
/// failed, kept in [`NotFound::RecoveryBudget`] (a reason cannot hold another
/// without allocating, and `detect` allocates nothing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum MissKind {
    /// [`NotFound::NoValueInRange`].
    NoValueInRange,
    /// [`NotFound::TooFewBlobs`].
    TooFewBlobs,
    /// [`NotFound::TooManyBlobs`].
    TooManyBlobs,
    /// [`NotFound::NoMatch`].
    NoMatch,
    /// [`NotFound::PoorFit`].
    PoorFit,
    /// [`NotFound::Ambiguous`].
    Ambiguous,
    /// [`NotFound::InferredOffFrame`].
    InferredOffFrame,
    /// [`NotFound::BeyondLensModel`].
    BeyondLensModel,
    /// [`NotFound::RecoveryBudget`].
    RecoveryBudget,
}

impl NotFound {
    /// Which reason this is.
    pub fn kind(&self) -> MissKind {
        match self {
            Self::NoValueInRange => MissKind::NoValueInRange,
            Self::TooFewBlobs { .. } => MissKind::TooFewBlobs,
            Self::TooManyBlobs { .. } => MissKind::TooManyBlobs,
            Self::NoMatch { .. } => MissKind::NoMatch,
            Self::PoorFit { .. } => MissKind::PoorFit,
            Self::Ambiguous { .. } => MissKind::Ambiguous,
            Self::InferredOffFrame { .. } => MissKind::InferredOffFrame,
            Self::BeyondLensModel { .. } => MissKind::BeyondLensModel,
            Self::RecoveryBudget { .. } => MissKind::RecoveryBudget,
        }
    }

    /// The budget ran out after a first match that failed for `first`.
    pub(crate) fn budget_spent(spent_px: u64, first: &NotFound) -> Self {
        Self::RecoveryBudget {
            spent_px,
            first_miss: first.kind(),
        }
    }
}

impl fmt::Display for MissKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NoValueInRange => "no value in range",
            Self::TooFewBlobs => "too few marker-sized blobs",
            Self::TooManyBlobs => "too many blobs",
            Self::NoMatch => "no match",
            Self::PoorFit => "a poor fit",
            Self::Ambiguous => "an ambiguous match",
            Self::InferredOffFrame => "an inferred RCM off the frame",
            Self::BeyondLensModel => "an RCM beyond the lens model",
            Self::RecoveryBudget => "the work budget",
        })
    }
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
            Self::InferredOffFrame { rcm_px } => {
                write!(
                    f,
                    "the RCM inferred from the other markers, ({:.1}, {:.1}), is outside the frame",
                    rcm_px[0], rcm_px[1]
                )
            }
            Self::BeyondLensModel { rcm_px } => {
                write!(
                    f,
                    "the RCM at ({:.1}, {:.1}) lies where the lens model cannot be inverted",
                    rcm_px[0], rcm_px[1]
                )
            }
            Self::RecoveryBudget {
                spent_px,
                first_miss,
            } => write!(
                f,
                "first match: {first_miss}; the retries stopped at the frame's work budget ({spent_px} pixel visits)"
            ),
        }
    }
}

/// A found pattern.
///
/// With the `serde` feature it is `Serialize` and `Deserialize`, its matched
/// markers as the list `markers_px`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "DetectionRecord", into = "DetectionRecord")
)]
pub struct Detection {
    /// The RCM's pixel where it appears in the frame (not undistorted): its
    /// blob's weighted centroid, or, when [`Detection::rcm_inferred`], the fit
    /// of the other markers.
    pub rcm_px: [f64; 2],
    /// Eq. (8): azimuth of the RCM, degrees, positive right of the optical axis
    /// (from the undistorted pixel when the camera has a lens distortion).
    pub azimuth_deg: f64,
    /// Eq. (7): elevation of the RCM, degrees, positive above the optical axis
    /// (likewise undistorted).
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
    /// Whether an edge hid a whole row (or column) of the pattern, so that the
    /// markers seen fitted the pattern moved by one step as well as where they
    /// are, and which of them is the RCM was read from what hid the row: the
    /// frame's edge, or an occluder's edge in the image (see the recovery in
    /// `docs/method.md`). The markers' shape alone did not decide it, so a
    /// controller may weigh such a detection lower.
    pub hidden_row_resolved: bool,
    pub(crate) markers: [Option<[f64; 2]>; MAX_MARKERS],
    pub(crate) n_markers: usize,
}

impl Detection {
    /// A detection of the RCM at `rcm_px` in direction (`azimuth_deg`,
    /// `elevation_deg`), with the pattern's marker pixels `markers_px` in its order
    /// (index 0 the RCM; `None` for a marker not matched), as a detector or a
    /// replay of recorded results makes one. `markers_matched` counts the matched
    /// markers and `rcm_inferred` is set when the RCM is not among them; the
    /// match's figures of merit are 0 (set the public fields for others).
    ///
    /// # Errors
    /// More than [`MAX_MARKERS`] markers.
    pub fn new(
        rcm_px: [f64; 2],
        azimuth_deg: f64,
        elevation_deg: f64,
        markers_px: &[Option<[f64; 2]>],
    ) -> Result<Self> {
        if markers_px.len() > MAX_MARKERS {
            return Err(Error::TooManyMarkers {
                count: markers_px.len(),
                max: MAX_MARKERS,
            });
        }
        let mut markers = [None; MAX_MARKERS];
        for (slot, px) in markers.iter_mut().zip(markers_px) {
            *slot = *px;
        }
        Ok(Self {
            rcm_px,
            azimuth_deg,
            elevation_deg,
            markers_matched: markers_px.iter().flatten().count(),
            match_error_px: 0.0,
            rcm_inferred: !matches!(markers_px.first(), Some(Some(_))),
            residual_px: 0.0,
            ambiguity: 0.0,
            blur_merged: false,
            hidden_row_resolved: false,
            markers,
            n_markers: markers_px.len(),
        })
    }

    /// Matched marker pixels in the pattern's order (index 0 the RCM); `None` for a
    /// marker not matched.
    pub fn markers_px(&self) -> &[Option<[f64; 2]>] {
        debug_assert!(self.n_markers <= MAX_MARKERS);
        // Every constructor keeps `n_markers` within the array.
        self.markers.get(..self.n_markers).unwrap_or(&self.markers)
    }
}

/// What a frame gave: a [`Detection`], or why there is none.
///
/// [`Detector::detect`](crate::Detector::detect) returns
/// `Result<Outcome>`: the outer `Err` is unusable input (an [`Error`]), the inner
/// `Err` the [`NotFound`] reason of a frame without the pattern, which the CLI
/// prints (`Outcome::ok()` gives the detection alone).
pub type Outcome = core::result::Result<Detection, NotFound>;

/// The serialised form of a [`Detection`]: its public fields and its marker list.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
struct DetectionRecord {
    rcm_px: [f64; 2],
    azimuth_deg: f64,
    elevation_deg: f64,
    markers_matched: usize,
    match_error_px: f64,
    rcm_inferred: bool,
    residual_px: f64,
    ambiguity: f64,
    blur_merged: bool,
    // Absent from records written before it was reported.
    #[serde(default)]
    hidden_row_resolved: bool,
    markers_px: Vec<Option<[f64; 2]>>,
}

#[cfg(feature = "serde")]
impl From<Detection> for DetectionRecord {
    fn from(d: Detection) -> Self {
        Self {
            rcm_px: d.rcm_px,
            azimuth_deg: d.azimuth_deg,
            elevation_deg: d.elevation_deg,
            markers_matched: d.markers_matched,
            match_error_px: d.match_error_px,
            rcm_inferred: d.rcm_inferred,
            residual_px: d.residual_px,
            ambiguity: d.ambiguity,
            blur_merged: d.blur_merged,
            hidden_row_resolved: d.hidden_row_resolved,
            markers_px: d.markers_px().to_vec(),
        }
    }
}

#[cfg(feature = "serde")]
impl TryFrom<DetectionRecord> for Detection {
    type Error = Error;

    fn try_from(r: DetectionRecord) -> Result<Self> {
        let mut d = Detection::new(r.rcm_px, r.azimuth_deg, r.elevation_deg, &r.markers_px)?;
        d.markers_matched = r.markers_matched;
        d.match_error_px = r.match_error_px;
        d.rcm_inferred = r.rcm_inferred;
        d.residual_px = r.residual_px;
        d.ambiguity = r.ambiguity;
        d.blur_merged = r.blur_merged;
        d.hidden_row_resolved = r.hidden_row_resolved;
        Ok(d)
    }
}

/// Whether `px` lies on the frame of camera `k`: within the pixels' outer edges,
/// [−0.5, n − 0.5] on each axis (pixel centres are at integers). Every detection's
/// RCM pixel is one the frame holds.
pub(crate) fn inside_frame(px: [f64; 2], k: &crate::camera::Intrinsics) -> bool {
    let inside = |v: f64, n: u32| v.is_finite() && v >= -0.5 && v <= f64::from(n) - 0.5;
    inside(px[0], k.width()) && inside(px[1], k.height())
}
