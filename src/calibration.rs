//! OpenCV and ROS calibration files (see [`Calibration`]).

use yaml_rust2::{Yaml, YamlLoader};

use crate::distortion::Distortion;
use crate::error::{Error, Result};

/// The largest calibration file read, bytes: real ones are about 1 kB; this
/// keeps a wrong path (an image, a log) from being parsed whole.
pub const MAX_FILE_BYTES: usize = 1 << 20;

/// What a calibration file says about a camera.
///
/// Camera calibration files as OpenCV and ROS write them, read as they are.
///
/// Two YAML forms are read, told apart by nothing but their keys, since both
/// use the same ones:
/// - OpenCV's `cv::FileStorage` (`%YAML:1.0`, `!!opencv-matrix` nodes with
///   `rows`, `cols`, `dt`, `data`), as `calibrate_camera` and the calibration
///   samples write: `image_width`, `image_height`, `camera_matrix`,
///   `distortion_coefficients`;
/// - ROS `camera_info` (camera_calibration_parsers): the same keys plus
///   `distortion_model` (`plumb_bob`, `rational_polynomial`, `equidistant`).
///
/// Without `distortion_model` the coefficient count picks the pinhole model
/// (4, 5 or 8 numbers), as OpenCV's own files have no model key; a fisheye
/// calibration from OpenCV says `distortion_model: fisheye` (or `equidistant`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Image size the calibration was made at, pixels.
    pub width: u32,
    /// Image size the calibration was made at, pixels.
    pub height: u32,
    /// `[fx, fy, cx, cy]`, pixels.
    pub fx_fy_cx_cy: [f64; 4],
    /// The lens model.
    pub distortion: Distortion,
}

/// Reads a calibration from YAML text; `file` names the file in errors.
///
/// # Errors
/// Text that is not YAML, or a key that is missing, of the wrong shape, or of
/// an unknown model: [`Error::Calibration`] naming the file and the key.
pub fn parse(text: &str, file: &str) -> Result<Calibration> {
    let err = |key: &str, reason: &str| Error::Calibration {
        file: file.to_owned(),
        key: key.to_owned(),
        reason: reason.to_owned(),
    };
    if text.len() > MAX_FILE_BYTES {
        return Err(err("", "larger than 1 MiB: not a calibration file"));
    }
    // OpenCV writes the YAML 1.0 directive as `%YAML:1.0`, which YAML 1.2
    // parsers reject; the rest of its output is plain YAML.
    let body = match text.trim_start().strip_prefix("%YAML:1.0") {
        Some(rest) => rest,
        None => text,
    };
    let docs = YamlLoader::load_from_str(body).map_err(|e| err("", &e.to_string()))?;
    let doc = docs
        .into_iter()
        .next()
        .ok_or_else(|| err("", "no YAML document"))?;

    let size = |key: &str| -> Result<u32> {
        match doc[key].as_i64() {
            Some(v) if v > 0 && v <= i64::from(u32::MAX) => Ok(v as u32),
            Some(_) => Err(err(key, "must be a positive whole number of pixels")),
            None => Err(err(key, "missing, or not a whole number")),
        }
    };
    let width = size("image_width")?;
    let height = size("image_height")?;

    let k = matrix(&doc["camera_matrix"]).map_err(|r| err("camera_matrix", r))?;
    let &[fx, skew, cx, zero_a, fy, cy, zero_b, zero_c, one] = k.as_slice() else {
        return Err(err("camera_matrix", "must be 3×3 (9 numbers)"));
    };
    if skew != 0.0 || zero_a != 0.0 || zero_b != 0.0 || zero_c != 0.0 || one != 1.0 {
        return Err(err(
            "camera_matrix",
            "must be [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew)",
        ));
    }

    let coefficients = match &doc["distortion_coefficients"] {
        Yaml::BadValue | Yaml::Null => Vec::new(),
        node => matrix(node).map_err(|r| err("distortion_coefficients", r))?,
    };
    let model = match &doc["distortion_model"] {
        Yaml::BadValue | Yaml::Null => None,
        Yaml::String(s) => Some(s.as_str()),
        _ => return Err(err("distortion_model", "must be a string")),
    };
    let distortion = match model {
        _ if coefficients.iter().all(|&c| c == 0.0)
            && !matches!(model, Some("equidistant" | "fisheye")) =>
        {
            Distortion::None
        }
        None | Some("plumb_bob" | "rational_polynomial" | "radtan") => {
            Distortion::radial_tangential(&coefficients).map_err(|_| {
                err(
                    "distortion_coefficients",
                    "the pinhole model takes 4, 5 or 8 finite coefficients",
                )
            })?
        }
        Some("equidistant" | "fisheye") => Distortion::fisheye(&coefficients).map_err(|_| {
            err(
                "distortion_coefficients",
                "the fisheye model takes 4 finite coefficients",
            )
        })?,
        Some(_) => {
            return Err(err(
                "distortion_model",
                "unknown model (known: plumb_bob, rational_polynomial, equidistant, fisheye)",
            ))
        }
    };
    Ok(Calibration {
        width,
        height,
        fx_fy_cx_cy: [fx, fy, cx, cy],
        distortion,
    })
}

/// The numbers of a matrix node: `{rows, cols, data: [...]}` (OpenCV and ROS)
/// or a bare sequence.
fn matrix(node: &Yaml) -> std::result::Result<Vec<f64>, &'static str> {
    let data = match node {
        Yaml::Array(a) => a,
        Yaml::Hash(_) => match &node["data"] {
            Yaml::Array(a) => a,
            _ => return Err("has no `data` sequence"),
        },
        Yaml::BadValue | Yaml::Null => return Err("missing"),
        _ => return Err("must be a matrix with `data`"),
    };
    if data.len() > 64 {
        return Err("has more numbers than any camera model");
    }
    let values: Option<Vec<f64>> = data
        .iter()
        .map(|v| match v {
            Yaml::Real(_) => v.as_f64(),
            Yaml::Integer(i) => Some(*i as f64),
            _ => None,
        })
        .collect();
    let values = values.ok_or("holds something that is not a number")?;
    if values.iter().any(|v| !v.is_finite()) {
        return Err("holds a non-finite number");
    }
    if let (Some(r), Some(c)) = (node["rows"].as_i64(), node["cols"].as_i64()) {
        if r.checked_mul(c) != Some(values.len() as i64) {
            return Err("`rows` × `cols` differs from the count of `data`");
        }
    }
    Ok(values)
}

#[cfg(test)]
mod tests;
