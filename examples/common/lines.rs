//! The JSON lines of the `detect` and `stream` examples (README, "The CLI"):
//! the keys of one frame's outcome, in the contract's order, and the contract's
//! formatting.

use std::io;

use colormark::{Detector, Outcome, Pose};
use serde::Serialize;

/// The keys of a found pattern, in the order of the contract: the detection's
/// figures, then what the pose gives (prediction, ray, mount angles, range).
#[derive(Serialize)]
pub struct FoundKeys {
    found: bool,
    rcm_px: [f64; 2],
    azimuth_deg: f64,
    elevation_deg: f64,
    markers_matched: usize,
    match_error_px: f64,
    elapsed_ms: f64,
    rcm_inferred: bool,
    residual_px: f64,
    ambiguity: f64,
    blur_merged: bool,
    hidden_row_resolved: bool,
    predicted_rcm_px: Option<[f64; 2]>,
    ray_world: Option<[f64; 3]>,
    pan_tilt_deg: Option<[f64; 2]>,
    range_m: Option<f64>,
}

/// The keys of a frame without the pattern.
#[derive(Serialize)]
pub struct NotFoundKeys {
    found: bool,
    reason: String,
    predicted_rcm_px: Option<[f64; 2]>,
}

/// One frame's keys, found or not.
#[derive(Serialize)]
#[serde(untagged)]
pub enum Keys {
    /// The pattern was found.
    Found(FoundKeys),
    /// It was not, and why.
    NotFound(NotFoundKeys),
}

/// The keys of `outcome`, which `det` gave for a frame seen from `pose`;
/// `elapsed_ms` is the time the detector took.
pub fn keys(det: &Detector, pose: &Pose, outcome: &Outcome, elapsed_ms: f64) -> Keys {
    // The detector has already refused a pose that puts the RCM behind the
    // camera, so this is there; `null` should that ever not hold.
    let predicted_rcm_px = det.predicted_rcm_px(pose).ok();
    match outcome {
        Ok(d) => {
            let p = det.pointing(d, pose);
            Keys::Found(FoundKeys {
                found: true,
                rcm_px: d.rcm_px,
                azimuth_deg: d.azimuth_deg,
                elevation_deg: d.elevation_deg,
                markers_matched: d.markers_matched,
                match_error_px: d.match_error_px,
                elapsed_ms,
                rcm_inferred: d.rcm_inferred,
                residual_px: d.residual_px,
                ambiguity: d.ambiguity,
                blur_merged: d.blur_merged,
                hidden_row_resolved: d.hidden_row_resolved,
                predicted_rcm_px,
                ray_world: p.map(|p| p.ray_world),
                pan_tilt_deg: p.map(|p| p.pan_tilt_deg),
                range_m: p.map(|p| p.range_m),
            })
        }
        Err(reason) => Keys::NotFound(NotFoundKeys {
            found: false,
            reason: reason.to_string(),
            predicted_rcm_px,
        }),
    }
}

/// serde_json's compact output with the contract's spacing (`"key": value, ...`)
/// and numbers as Rust prints them (`0`, not `0.0`; no exponents), so the lines
/// stay the same text they have always been.
struct LineFormatter;

/// `, ` before every member of an object or array but its first.
fn separator<W: ?Sized + io::Write>(w: &mut W, first: bool) -> io::Result<()> {
    if first {
        Ok(())
    } else {
        w.write_all(b", ")
    }
}

impl serde_json::ser::Formatter for LineFormatter {
    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        separator(w, first)
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        w.write_all(b": ")
    }
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        separator(w, first)
    }
    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, value: f64) -> io::Result<()> {
        // Only finite values get here: serde_json writes `null` for the others.
        write!(w, "{value}")
    }
}

/// `value` as one JSON line.
pub fn json_line(value: &impl Serialize) -> String {
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut out, LineFormatter);
    match value.serialize(&mut ser) {
        Ok(()) => String::from_utf8_lossy(&out).into_owned(),
        // Serialising these structs into memory cannot fail; say so if it ever does.
        Err(e) => format!("{{\"error\": \"{e}\"}}"),
    }
}
