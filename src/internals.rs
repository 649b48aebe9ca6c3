//! The stages one at a time, for benches and fuzzing (the `internals` feature;
//! not a stable API): [`Detector::pass`](crate::Detector::pass) runs the prediction and the
//! classification and hands back a [`Pass`](crate::internals::Pass), whose labelling and match can then
//! be run (and timed) on their own, as often as wanted.

use crate::camera::Pose;
use crate::classify::Classified;
use crate::detection::{NotFound, Outcome};
use crate::detector::{check_size, label, locate, Detector, Setup, Stages};
use crate::error::Result;
use crate::frame::Frame;
use crate::gamut::MAX_GAMUTS;
use crate::predict::Prediction;
use crate::Blob;

pub use crate::runs::{Run, Runs};

/// One frame classified, with the prediction from its pose: what the labelling
/// and the match read.
#[derive(Debug)]
pub struct Pass<'d> {
    setup: &'d Setup,
    stages: &'d mut Stages,
    classified: Classified<'d>,
    pred: Prediction,
    n_gamuts: usize,
}

impl Detector {
    /// The prediction and the classification of `frame` (Sections 3.1.1-3.1.2),
    /// as [`Detector::detect`] runs them; `Ok(Err(_))` when no pixel value is in
    /// any gamut's range.
    ///
    /// # Errors
    /// As [`Detector::detect`].
    pub fn pass<'d>(
        &'d mut self,
        frame: &'d Frame<'d>,
        pose: &Pose,
    ) -> Result<core::result::Result<Pass<'d>, NotFound>> {
        let setup = &self.setup;
        let k = setup.config.intrinsics;
        let pred = Prediction::new(&setup.config.pattern, &k, pose, &mut self.stages.scratch)?;
        check_size(frame, &k)?;
        let searched = crate::detector::searched(setup, &pred, frame);
        let scan = self
            .classifier
            .scan_reach(frame, setup.config.threads, searched);
        let v_ranges = crate::detector::value_ranges(
            &setup.gamuts,
            scan.hist(),
            setup.config.value_floor_range,
        );
        if v_ranges.iter().all(Option::is_none) {
            return Ok(Err(NotFound::NoValueInRange));
        }
        let n_gamuts = setup.gamuts.len().min(MAX_GAMUTS);
        let classified = scan.resolve(v_ranges.get(..n_gamuts).unwrap_or(&[]));
        Ok(Ok(Pass {
            setup,
            stages: &mut self.stages,
            classified,
            pred,
            n_gamuts,
        }))
    }
}

impl Pass<'_> {
    /// Eq. (1)-(3): labels the classified pixels into blobs.
    ///
    /// # Errors
    /// [`NotFound::TooManyBlobs`].
    pub fn label(&mut self) -> core::result::Result<(), NotFound> {
        let cands = |g: usize| self.classified.candidates(g);
        label(self.setup, self.stages, self.n_gamuts, cands)
    }

    /// Eq. (6)-(8) on the blobs of the last [`Pass::label`] (none before it):
    /// the match, its fit and the direction, without the recovery step.
    pub fn locate(&mut self) -> Outcome {
        let cands = |g: usize| self.classified.candidates(g);
        let frame = self.classified.frame();
        locate(self.setup, self.stages, frame, cands, &self.pred)
    }

    /// The blobs of the last [`Pass::label`].
    pub fn blobs(&self) -> &[Blob] {
        &self.stages.blobs
    }

    /// Each gamut's candidate runs.
    pub fn runs(&self, gamut: usize) -> Option<&Runs> {
        self.classified.candidates(gamut)
    }
}
