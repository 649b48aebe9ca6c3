//! The crate's one error type.

use thiserror::Error;

/// Everything that can make an input unusable.
///
/// "The pattern is not in this frame" is not an error: [`crate::Detector::detect`]
/// returns `Ok(Err(reason))` for it, the reason a [`crate::NotFound`].
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A frame or camera with a zero width or height.
    #[error("image size {width}x{height} has a zero side")]
    ZeroSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// A frame whose size differs from the size the detector was configured for.
    #[error(
        "frame is {frame_width}x{frame_height} but the camera is {camera_width}x{camera_height}"
    )]
    FrameSizeMismatch {
        /// Frame width.
        frame_width: u32,
        /// Frame height.
        frame_height: u32,
        /// Configured camera width.
        camera_width: u32,
        /// Configured camera height.
        camera_height: u32,
    },
    /// A row stride too small to hold one row of pixels.
    #[error("stride {stride} bytes is smaller than one row ({min} bytes) of plane {plane}")]
    StrideTooSmall {
        /// Which plane (0 for packed formats).
        plane: usize,
        /// The stride given.
        stride: usize,
        /// The smallest stride that holds one row.
        min: usize,
    },
    /// A pixel buffer shorter than the view it is said to hold.
    #[error("buffer of plane {plane} has {len} bytes but needs {needed}")]
    BufferTooShort {
        /// Which plane (0 for packed formats).
        plane: usize,
        /// The buffer length.
        len: usize,
        /// Bytes needed (stride × rows).
        needed: usize,
    },
    /// A frame larger than the crate's stated limits.
    #[error("image size {width}x{height} exceeds the limit of {max} pixels per side")]
    FrameTooLarge {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// The largest side accepted.
        max: u32,
    },
    /// A camera parameter that is not a finite positive number (focal lengths, pixel size).
    #[error("camera parameter `{field}` = {value} must be finite and positive")]
    InvalidIntrinsics {
        /// The parameter's name.
        field: &'static str,
        /// The bad value.
        value: f64,
    },
    /// A rotation that is not orthonormal with determinant +1, or has non-finite entries.
    #[error("rotation is not a proper orthonormal matrix (max |RᵀR − I| = {deviation:e}, det = {determinant})")]
    InvalidRotation {
        /// Largest deviation of RᵀR from the identity.
        deviation: f64,
        /// The determinant.
        determinant: f64,
    },
    /// A finite number outside the physical range the crate accepts for it (focal
    /// lengths, principal point, positions, marker size, pitch, angles).
    #[error("`{field}` = {value} is outside its accepted range [{min}, {max}]")]
    OutOfRange {
        /// The parameter's name.
        field: &'static str,
        /// The bad value.
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// A non-finite number where a finite one is needed.
    #[error("`{field}` must be finite, got {value}")]
    NonFinite {
        /// The field's name.
        field: &'static str,
        /// The bad value.
        value: f64,
    },
    /// A navigation input outside its physical range (see [`crate::Nav`]).
    #[error("navigation input `{field}` = {value} is out of range: expected {range}")]
    NavOutOfRange {
        /// The input's name, as the `[nav]` config key.
        field: &'static str,
        /// The bad value (for a vector, its norm or the offending component).
        value: f64,
        /// The accepted range, in words.
        range: &'static str,
    },
    /// Lens distortion coefficients that no model takes (see [`crate::Distortion`]).
    #[error("camera `{field}`: {reason}")]
    InvalidDistortion {
        /// The config key.
        field: &'static str,
        /// What is wrong, in words.
        reason: &'static str,
    },
    /// A calibration file that cannot be used (see [`crate::Calibration`]).
    #[error("calibration file {file}: `{key}` {reason}")]
    Calibration {
        /// The file, as given.
        file: String,
        /// The key at fault (empty when the file is not YAML at all).
        key: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A pattern with fewer markers than matching needs.
    #[error("a pattern needs at least {min} markers, got {count}")]
    TooFewMarkers {
        /// Markers given.
        count: usize,
        /// The minimum.
        min: usize,
    },
    /// A pattern with more markers than the crate supports.
    #[error("a pattern may have at most {max} markers, got {count}")]
    TooManyMarkers {
        /// Markers given.
        count: usize,
        /// The maximum.
        max: usize,
    },
    /// Two markers at the same place.
    #[error("markers {first} and {second} are at the same position")]
    DuplicateMarker {
        /// Index of the first (in the order given).
        first: usize,
        /// Index of the second.
        second: usize,
    },
    /// A marker size that is not finite and positive.
    #[error("marker size {value} m must be finite and positive")]
    InvalidMarkerSize {
        /// The bad value.
        value: f64,
    },
    /// The reference marker lies on or behind the camera's image plane.
    #[error("the RCM is behind the camera (depth {depth_m} m)")]
    RcmBehindCamera {
        /// Its depth along the optical axis.
        depth_m: f64,
    },
    /// Another marker lies on or behind the camera's image plane.
    #[error("marker {index} is behind the camera (depth {depth_m} m)")]
    MarkerBehindCamera {
        /// Index of the marker in the order given.
        index: usize,
        /// Its depth along the optical axis.
        depth_m: f64,
    },
    /// A colour gamut that selects nothing, or whose bounds are outside their range.
    #[error("gamut `{field}` range [{low}, {high}] is {problem}")]
    InvalidGamut {
        /// `hue_deg`, `saturation` or `value`.
        field: &'static str,
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
        /// What is wrong with it.
        problem: &'static str,
    },
    /// A matching or detector parameter out of its range.
    #[error("parameter `{field}` = {value} is out of range: {expected}")]
    InvalidParameter {
        /// The parameter's name.
        field: &'static str,
        /// The bad value.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// An image file that cannot be read: missing, not PNG or JPEG, cut short
    /// before its end mark, or not decodable ([`crate::image_io`]).
    #[error("{message}")]
    Image {
        /// What is wrong with it.
        message: String,
    },
    /// A configuration file that cannot be used.
    #[error("config: {message}")]
    Config {
        /// What is wrong, naming the key.
        message: String,
    },
}

/// Shorthand for this crate's results.
pub type Result<T> = core::result::Result<T, Error>;
