#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod camera;
pub mod error;
pub mod pattern;
pub mod synth;

pub use camera::{Intrinsics, Pose};
pub use error::{Error, Result};
pub use pattern::Pattern;
