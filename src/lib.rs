#![doc = include_str!("../README.md")]
// Only `simd` (vector loads, stores, feature-checked calls and one AVX2 instruction)
// may use `unsafe`.
#![deny(unsafe_code)]
#![deny(missing_docs)]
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

pub mod blobs;
#[cfg(feature = "config")]
pub mod calibration;
pub mod camera;
pub mod classify;
#[cfg(feature = "config")]
pub mod config;
pub mod detector;
pub mod direction;
pub mod distortion;
pub mod error;
pub mod frame;
pub mod gamut;
pub mod matching;
pub mod nav;
pub mod pattern;
pub mod pointing;
mod refine;
mod simd;
mod streaks;
pub mod synth;

pub use blobs::Blob;
pub use camera::{Intrinsics, Pose};
#[cfg(feature = "config")]
pub use config::FileConfig;
pub use detector::{Detection, Detector, DetectorConfig, NotFound};
pub use distortion::Distortion;
pub use error::{Error, Result};
pub use frame::{Frame, PixelFormat};
pub use gamut::{Gamut, Preset};
pub use matching::MatchParams;
pub use nav::{Attitude, Geodetic, Nav, UavPosition};
pub use pattern::Pattern;
pub use pointing::Pointing;
