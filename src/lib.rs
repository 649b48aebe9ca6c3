#![doc = include_str!("../README.md")]
#![deny(missing_docs)]
// Library code never panics: these hold outside its tests (Cargo's `[lints]`
// table applies to every target and cannot exempt `cfg(test)` code, so they and
// `missing_docs` are set here). `unsafe_code` and `undocumented_unsafe_blocks`
// are in Cargo.toml.
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing,
        clippy::arithmetic_side_effects
    )
)]

mod blobs;
#[cfg(feature = "config")]
mod calibration;
mod camera;
mod classify;
#[cfg(feature = "config")]
mod config;
mod detection;
mod detector;
mod direction;
mod distortion;
mod error;
mod fit;
mod frame;
mod gamut;
#[cfg(feature = "image")]
pub mod image_io;
mod matching;
#[cfg(feature = "nav")]
mod nav;
mod pattern;
mod pointing;
mod predict;
mod recover;
mod refine;
mod runs;
mod simd;
#[cfg(feature = "synth")]
pub mod synth;
mod track;

/// The linear-algebra crate whose types (`Point2`, `Vector3`, `Matrix3`) appear
/// in this crate's API.
pub use nalgebra;

pub use blobs::Blob;
#[cfg(feature = "config")]
pub use calibration::{parse as parse_calibration, Calibration};
pub use camera::{
    centre, project, Intrinsics, Pose, MAX_ANGLE_DEG, MAX_FOCAL_LENGTH_MM, MAX_FOCAL_PX,
    MAX_PIXEL_SIZE_MM, MAX_POSITION_M, MAX_SIDE, MIN_DEPTH_M, MIN_FOCAL_LENGTH_MM, MIN_FOCAL_PX,
    MIN_PIXEL_SIZE_MM, PRINCIPAL_POINT_MARGIN, ROTATION_TOLERANCE,
};
#[cfg(feature = "config")]
pub use config::FileConfig;
pub use detection::{Detection, MissKind, NotFound, Outcome};
pub use detector::{Detector, DetectorConfig, DEFAULT_VALUE_FLOOR_RANGE};
pub use direction::{angle_from_sensor_deg, angles_deg, angles_from_sensor_deg, pixels_to_deg};
pub use distortion::{Distortion, MAX_COEFFICIENT, UNDISTORT_TOLERANCE};
pub use error::{Error, Result};
pub use frame::{Frame, PixelFormat};
pub use gamut::{equalisation_lut, rgb_to_hsv, Gamut, Preset, MAX_GAMUTS};
pub use matching::{
    MatchParams, DEFAULT_RECOVERY_BUDGET, MATCH_VISITS_PER_CANDIDATE, MATCH_VISITS_PER_FRAGMENT,
    MAX_BLOBS_LIMIT,
};
#[cfg(feature = "nav")]
pub use nav::{Attitude, Geodetic, Nav, UavPosition, QUATERNION_NORM_TOLERANCE};
pub use pattern::{
    Pattern, DUPLICATE_DISTANCE_M, MAX_MARKERS, MAX_MARKER_SIZE_M, MAX_PITCH_M, MIN_MARKERS,
    MIN_MARKER_SIZE_M, MIN_PITCH_M,
};
pub use pointing::{pan_tilt_deg, ray_camera, Pointing};

/// The stages one at a time, for benches and fuzzing: not a stable API.
#[cfg(feature = "internals")]
#[doc(hidden)]
pub mod internals;
