//! The TOML configuration file of the CLI, mapped onto [`DetectorConfig`] and a
//! [`Pose`]. Every key is checked: unknown keys, wrong types and invalid values are
//! errors that name the key.
//!
//! ```toml
//! [camera]            # pixels; or focal_length_mm + pixel_size_mm (cx, cy default to the centre)
//! width = 1280        # 1 ..= 16384
//! height = 720        # 1 ..= 16384
//! fx = 14492.75       # 1 ..= 1e6 px
//! fy = 14492.75       # 1 ..= 1e6 px
//! cx = 639.5          # -width ..= 2 * width
//! cy = 359.5          # -height ..= 2 * height
//! # focal_length_mm: 0.1 ..= 1e4, pixel_size_mm: 1e-4 ..= 1, their ratio as fx
//! # distortion = [k1, k2, p1, p2]     # or 5 or 8 terms, OpenCV's order; default none
//! # model = "pinhole"                 # or "fisheye" with distortion = [k1, k2, k3, k4]
//! # calibration = "cam.yaml"          # OpenCV or ROS YAML, relative to this file;
//! #                                   # the keys above override the file's
//!
//! [pose]
//! rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # world -> camera, rows
//! # or euler_deg = [psi, theta, phi], each -360 ..= 360
//! position = [0.0, 0.0, -2000.0]  # camera centre, metres, each -1e7 ..= 1e7
//!
//! # or, instead of [pose], the pose from navigation (feature `nav`, see `Nav`):
//! # [nav]
//! # station = [35.6812, 139.7671, 40.0]   # WGS84 lat_deg, lon_deg, height_m of the pattern's origin
//! # uav = [35.6950, 139.7600, 640.0]      # the camera centre, same form; or uav_ned = [n, e, d] metres
//! # attitude_deg = [roll, pitch, yaw]     # body in the UAV's NED; or attitude_quat = [w, x, y, z]
//! # mount_deg = [0.0, -90.0, 0.0]         # camera on the body, default [0, 0, 0]
//!
//! [pattern]
//! marker_size = 2.0   # metres, 1e-3 ..= 1e3
//! markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]]  # the first is the RCM; -1e7 ..= 1e7 m
//! colors = ["green", "red", { hue_deg = [340.0, 20.0] }]          # optional, one per marker
//!
//! [color]
//! preset = "red"   # or hue_deg = [340.0, 20.0], saturation = [0.4, 1.0], value = [0.25, 1.0]
//!
//! [matching]       # optional; defaults shown
//! gate_fraction = 0.35
//! area_ratio = [0.2, 4.0]
//! max_missing = 1      # lowered to markers − 3 for smaller patterns
//! max_blobs = 100000
//! infer_rcm = true
//! max_residual_fraction = 0.15
//! max_ambiguity = 0.7
//! blur_merged = true   # find markers merged by motion blur as one group
//! contrast_cut = true  # cut again by local contrast where blur mixed markers with the ground
//! recovery_budget = 1300000  # pixel visits a failed first match and its retries may cost
//! pose_error_deg = 0.75  # the pose's attitude error: the pattern is looked for within
//! pose_error_m = 4.5     #   these errors' reach of the predicted one, 0 ..= 45 deg, >= 0 m
//! whole_frame = false    # the first match searches the whole frame ("paper": true)
//!
//! [detector]       # optional
//! threads = 1      # threads for the pixel pass; results are identical for any value
//! method = "colormark"  # or "paper": the paper's rules as published (MatchParams::paper, the value floor as it falls)
//! value_floor_range = [24, 80]  # raw values the equalised-value floor is held in ("paper": [0, 255])
//! ```

// Bounds: Counts of config entries only.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::calibration::{self, Calibration, MAX_FILE_BYTES};
use crate::distortion::Distortion;

use crate::camera::{centre, Intrinsics, Pose};
use crate::classify::MAX_THREADS;
use crate::detector::{DetectorConfig, DEFAULT_VALUE_FLOOR_RANGE};
use crate::error::{Error, Result};
use crate::gamut::MAX_GAMUTS;
use crate::gamut::{Gamut, Preset};
use crate::matching::MatchParams;
#[cfg(feature = "nav")]
use crate::nav::{Attitude, Geodetic, Nav, UavPosition};
use crate::pattern::Pattern;

/// A parsed configuration file: the detector's configuration and the pose to use.
#[derive(Debug, Clone, PartialEq)]
pub struct FileConfig {
    /// The detector configuration.
    pub detector: DetectorConfig,
    /// The camera pose of `[pose]`, or the one `[nav]` gives.
    pub pose: Pose,
    /// The navigation solution of `[nav]` (`None` with `[pose]`): its station
    /// and mount are the defaults of [`FileConfig::pose_from_record`].
    #[cfg(feature = "nav")]
    pub nav: Option<Nav>,
    /// The calibration file `[camera] calibration` named, as resolved against the
    /// config file's directory (for messages about the frames' size).
    pub calibration: Option<std::path::PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    camera: RawCamera,
    pose: Option<RawPose>,
    nav: Option<RawNav>,
    pattern: RawPattern,
    color: Option<RawColor>,
    matching: Option<RawMatching>,
    detector: Option<RawDetector>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDetector {
    threads: Option<usize>,
    method: Option<String>,
    value_floor_range: Option<[u8; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    width: u32,
    height: u32,
    fx: Option<f64>,
    fy: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    focal_length_mm: Option<f64>,
    pixel_size_mm: Option<f64>,
    /// OpenCV's coefficients for `model`.
    distortion: Option<Vec<f64>>,
    /// "pinhole" (the default) or "fisheye".
    model: Option<String>,
    /// An OpenCV or ROS calibration file, relative to the config file.
    calibration: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    rotation: Option<[[f64; 3]; 3]>,
    /// (ψ, θ, φ) degrees, see [`Pose::from_euler_deg`].
    euler_deg: Option<[f64; 3]>,
    position: [f64; 3],
}

/// `[nav]`: the keys of [`Nav`]. Always read, so that a build without the
/// `nav` feature says why it refuses the section rather than "unknown field".
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(not(feature = "nav"), allow(dead_code))]
struct RawNav {
    station: [f64; 3],
    uav: Option<[f64; 3]>,
    uav_ned: Option<[f64; 3]>,
    attitude_deg: Option<[f64; 3]>,
    attitude_quat: Option<[f64; 4]>,
    mount_deg: Option<[f64; 3]>,
}

/// One pose record (a line of a stream's poses file): the keys of `[pose]` or
/// those of `[nav]`, where `station` and `mount_deg` may be left to the config.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRecord {
    rotation: Option<[[f64; 3]; 3]>,
    euler_deg: Option<[f64; 3]>,
    position: Option<[f64; 3]>,
    station: Option<[f64; 3]>,
    uav: Option<[f64; 3]>,
    uav_ned: Option<[f64; 3]>,
    attitude_deg: Option<[f64; 3]>,
    attitude_quat: Option<[f64; 4]>,
    mount_deg: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPattern {
    marker_size: f64,
    markers: Vec<[f64; 3]>,
    /// Optional per-marker gamuts, beside `markers`: preset names or gamut tables.
    colors: Option<Vec<RawColorEntry>>,
}

/// One entry of `[pattern] colors`: a preset name or a `{ hue_deg = .., .. }` table.
#[derive(Deserialize)]
#[serde(untagged)]
enum RawColorEntry {
    Name(String),
    Table(RawColor),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawColor {
    preset: Option<String>,
    hue_deg: Option<[f64; 2]>,
    saturation: Option<[f64; 2]>,
    value: Option<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMatching {
    gate_fraction: Option<f64>,
    area_ratio: Option<[f64; 2]>,
    max_missing: Option<usize>,
    max_blobs: Option<usize>,
    infer_rcm: Option<bool>,
    max_residual_fraction: Option<f64>,
    max_ambiguity: Option<f64>,
    blur_merged: Option<bool>,
    contrast_cut: Option<bool>,
    recovery_budget: Option<u64>,
    pose_error_deg: Option<f64>,
    pose_error_m: Option<f64>,
    whole_frame: Option<bool>,
}

/// A validation error as a config error prefixed by its section; a config error
/// already says where it is and passes unchanged.
fn in_section(section: &str, e: Error) -> Error {
    match e {
        Error::Config { .. } => e,
        e => Error::Config {
            message: format!("[{section}]: {e}"),
        },
    }
}

fn conflict(message: &str) -> Error {
    Error::Config {
        message: message.to_string(),
    }
}

/// The calibration file of `[camera] calibration`, read and checked against the
/// `[camera]` image size.
fn read_calibration(
    c: &RawCamera,
    name: &str,
    base: Option<&Path>,
) -> Result<(Calibration, PathBuf)> {
    let path = match base {
        Some(dir) => dir.join(name),
        None => PathBuf::from(name),
    };
    let file = path.display().to_string();
    let cal_err = |key: &str, reason: String| Error::Calibration {
        file: file.clone(),
        key: key.to_owned(),
        reason,
    };
    // Bounded read: one byte past the limit is enough for `parse` to refuse it.
    let mut text = String::new();
    std::fs::File::open(&path)
        .and_then(|f| f.take(MAX_FILE_BYTES as u64 + 1).read_to_string(&mut text))
        .map_err(|e| Error::Config {
            message: format!("[camera]: `calibration` = \"{name}\": cannot read {file}: {e}"),
        })?;
    let cal = calibration::parse(&text, &file)?;
    for (key, theirs, ours, our_key) in [
        ("image_width", cal.width, c.width, "width"),
        ("image_height", cal.height, c.height, "height"),
    ] {
        if theirs != ours {
            return Err(cal_err(
                key,
                format!(
                    "is {theirs} px but [camera] `{our_key}` is {ours} px \
                     (for a binned mode, calibrate at its size or scale the intrinsics)"
                ),
            ));
        }
    }
    Ok((cal, path))
}

/// The lens model of `[camera] distortion` and `model`, or the calibration
/// file's when `[camera]` gives none.
fn distortion(c: &RawCamera, cal: Option<&Calibration>) -> Result<Distortion> {
    let wrap = |e| in_section("camera", e);
    match (&c.distortion, c.model.as_deref()) {
        (Some(d), None | Some("pinhole")) => Distortion::radial_tangential(d).map_err(wrap),
        (Some(d), Some("fisheye")) => Distortion::fisheye(d).map_err(wrap),
        (None, Some("pinhole" | "fisheye")) => Err(conflict(
            "[camera]: `model` goes with `distortion` (its coefficients)",
        )),
        (_, Some(m)) => Err(Error::Config {
            message: format!("[camera]: unknown `model` \"{m}\" (\"pinhole\" or \"fisheye\")"),
        }),
        (None, None) => Ok(cal.map_or(Distortion::None, |c| c.distortion)),
    }
}

fn camera(c: &RawCamera, base: Option<&Path>) -> Result<(Intrinsics, Option<PathBuf>)> {
    let wrap = |e| in_section("camera", e);
    let (cal, cal_path) = match &c.calibration {
        Some(name) => {
            let (cal, path) = read_calibration(c, name, base)?;
            (Some(cal), Some(path))
        }
        None => (None, None),
    };
    // Each key of [camera] overrides the file's value of the same quantity.
    let file_k = cal.as_ref().map(|c| c.fx_fy_cx_cy);
    let k = match (c.fx, c.focal_length_mm) {
        (Some(fx), None) => {
            if c.pixel_size_mm.is_some() {
                return Err(conflict(
                    "[camera]: `pixel_size_mm` goes with `focal_length_mm`, not `fx`",
                ));
            }
            let fy = c.fy.or(file_k.map(|k| k[1])).unwrap_or(fx);
            Intrinsics::new(
                c.width,
                c.height,
                fx,
                fy,
                c.cx.or(file_k.map(|k| k[2])).unwrap_or(centre(c.width)),
                c.cy.or(file_k.map(|k| k[3])).unwrap_or(centre(c.height)),
            )
            .map_err(wrap)?
        }
        (None, Some(f)) => {
            if c.fy.is_some() {
                return Err(conflict(
                    "[camera]: `fy` goes with `fx`, not `focal_length_mm`",
                ));
            }
            let Some(p) = c.pixel_size_mm else {
                return Err(conflict(
                    "[camera]: `focal_length_mm` needs `pixel_size_mm`",
                ));
            };
            let k = Intrinsics::from_sensor(c.width, c.height, f, p).map_err(wrap)?;
            Intrinsics::new(
                c.width,
                c.height,
                k.fx(),
                k.fy(),
                c.cx.or(file_k.map(|k| k[2])).unwrap_or(k.cx()),
                c.cy.or(file_k.map(|k| k[3])).unwrap_or(k.cy()),
            )
            .map_err(wrap)?
        }
        (Some(_), Some(_)) => {
            return Err(conflict(
                "[camera]: give either `fx` or `focal_length_mm`, not both",
            ))
        }
        (None, None) => match file_k {
            Some([fx, fy, cx, cy]) => Intrinsics::new(
                c.width,
                c.height,
                fx,
                c.fy.unwrap_or(fy),
                c.cx.unwrap_or(cx),
                c.cy.unwrap_or(cy),
            )
            .map_err(|e| match &cal_path {
                // The numbers came from the file: name it.
                Some(p) => Error::Config {
                    message: format!("[camera]: calibration file {}: {e}", p.display()),
                },
                None => wrap(e),
            })?,
            None => return Err(conflict(
                "[camera]: missing `fx` (or `focal_length_mm` + `pixel_size_mm`, or `calibration`)",
            )),
        },
    };
    let k = k
        .with_distortion(distortion(c, cal.as_ref())?)
        .map_err(wrap)?;
    Ok((k, cal_path))
}

fn parse_gamut(c: Option<&RawColor>) -> Result<Gamut> {
    let Some(c) = c else {
        return Ok(Gamut::default());
    };
    let wrap = |e| in_section("color", e);
    match (&c.preset, c.hue_deg) {
        (Some(name), None) => {
            if c.saturation.is_some() || c.value.is_some() {
                return Err(conflict(
                    "[color]: `preset` cannot be combined with `saturation` or `value`",
                ));
            }
            Preset::from_name(name)
                .map(Gamut::preset)
                .ok_or_else(|| Error::Config {
                    message: format!(
                        "[color]: unknown `preset` \"{name}\" (one of {})",
                        Preset::NAMES.join(", ")
                    ),
                })
        }
        (None, Some(h)) => {
            let s = c.saturation.unwrap_or([0.4, 1.0]);
            let v = c.value.unwrap_or([0.25, 1.0]);
            Gamut::new((h[0], h[1]), (s[0], s[1]), (v[0], v[1])).map_err(wrap)
        }
        (Some(_), Some(_)) => Err(conflict(
            "[color]: give either `preset` or `hue_deg`, not both",
        )),
        (None, None) => Err(conflict("[color]: missing `preset` or `hue_deg`")),
    }
}

fn matching(m: Option<&RawMatching>, markers: usize, paper: bool) -> MatchParams {
    let d = if paper {
        MatchParams::paper(markers)
    } else {
        MatchParams::for_markers(markers)
    };
    let Some(m) = m else { return d };
    MatchParams {
        gate_fraction: m.gate_fraction.unwrap_or(d.gate_fraction),
        area_ratio: m.area_ratio.map_or(d.area_ratio, |a| (a[0], a[1])),
        max_missing: m.max_missing.unwrap_or(d.max_missing),
        max_blobs: m.max_blobs.unwrap_or(d.max_blobs),
        infer_rcm: m.infer_rcm.unwrap_or(d.infer_rcm),
        max_residual_fraction: m.max_residual_fraction.unwrap_or(d.max_residual_fraction),
        max_ambiguity: m.max_ambiguity.unwrap_or(d.max_ambiguity),
        blur_merged: m.blur_merged.unwrap_or(d.blur_merged),
        contrast_cut: m.contrast_cut.unwrap_or(d.contrast_cut),
        recovery_budget: m.recovery_budget.unwrap_or(d.recovery_budget),
        pose_error_deg: m.pose_error_deg.unwrap_or(d.pose_error_deg),
        pose_error_m: m.pose_error_m.unwrap_or(d.pose_error_m),
        whole_frame: m.whole_frame.unwrap_or(d.whole_frame),
    }
}

/// Which of two alternative keys (say `rotation` or `euler_deg`) was given.
enum OneOf<A, B> {
    First(A),
    Second(B),
}

/// Exactly one of the alternative keys `a` and `b` of `[section]`: the value of
/// the one given, or an error naming both when both or neither are.
fn one_of<A, B>(
    section: &str,
    (a_name, a): (&str, Option<A>),
    (b_name, b): (&str, Option<B>),
) -> Result<OneOf<A, B>> {
    match (a, b) {
        (Some(a), None) => Ok(OneOf::First(a)),
        (None, Some(b)) => Ok(OneOf::Second(b)),
        (Some(_), Some(_)) => Err(conflict(&format!(
            "[{section}]: give either `{a_name}` or `{b_name}`, not both"
        ))),
        (None, None) => Err(conflict(&format!(
            "[{section}]: missing `{a_name}` (or `{b_name}`)"
        ))),
    }
}

/// `[pose]`: a rotation (matrix rows or Euler angles) and a position.
fn pose(p: &RawPose) -> Result<Pose> {
    match one_of("pose", ("rotation", p.rotation), ("euler_deg", p.euler_deg))? {
        OneOf::First(r) => Pose::from_rows(r, p.position),
        // The angles' own names (psi, theta, phi) say which entry of the key.
        OneOf::Second(e) => {
            Pose::from_euler_deg(e[0], e[1], e[2], p.position).map_err(|e| match e {
                Error::OutOfRange { field, .. } | Error::NonFinite { field, .. }
                    if field != "position" =>
                {
                    Error::Config {
                        message: format!("[pose]: `euler_deg`: {e}"),
                    }
                }
                e => e,
            })
        }
    }
    .map_err(|e| in_section("pose", e))
}

/// `[nav]`: the navigation solution and the pose it gives (Section "frames" of
/// [`Nav`]); exactly one of `uav`/`uav_ned` and of `attitude_deg`/`attitude_quat`.
#[cfg(feature = "nav")]
fn nav_pose(n: &RawNav) -> Result<(Pose, Nav)> {
    let [lat, lon, h] = n.station;
    let uav = match one_of("nav", ("uav", n.uav), ("uav_ned", n.uav_ned))? {
        OneOf::First([lat, lon, h]) => UavPosition::Geodetic(Geodetic::new(lat, lon, h)),
        OneOf::Second(ned) => UavPosition::Ned(ned),
    };
    let attitude = match one_of(
        "nav",
        ("attitude_deg", n.attitude_deg),
        ("attitude_quat", n.attitude_quat),
    )? {
        OneOf::First(a) => Attitude::EulerDeg(a),
        OneOf::Second(q) => Attitude::Quaternion(q),
    };
    let nav = Nav::new(Geodetic::new(lat, lon, h), uav, attitude)
        .with_mount_deg(n.mount_deg.unwrap_or([0.0; 3]));
    let pose = nav.pose().map_err(|e| in_section("nav", e))?;
    Ok((pose, nav))
}

#[cfg(not(feature = "nav"))]
fn nav_pose(_: &RawNav) -> Result<(Pose, ())> {
    Err(conflict("[nav] needs the crate's `nav` feature"))
}

impl FileConfig {
    /// Parses a configuration from TOML text.
    ///
    /// # Errors
    /// [`Error::Config`] naming the key for syntax errors, unknown keys, missing keys
    /// and wrong types; the crate's validation errors, prefixed by the section, for
    /// invalid values.
    pub fn parse(text: &str) -> Result<Self> {
        Self::parse_in(text, None)
    }

    /// Parses a configuration from TOML text whose relative paths
    /// (`[camera] calibration`) are relative to `dir` (the current directory
    /// when `None`).
    ///
    /// # Errors
    /// As [`FileConfig::parse`], and a calibration file that cannot be read or
    /// used: [`Error::Calibration`] naming the file and its key (a size that
    /// differs from `[camera]`'s, an unknown model), or [`Error::Config`].
    pub fn parse_in(text: &str, dir: Option<&Path>) -> Result<Self> {
        let raw: RawFile = toml::from_str(text).map_err(|e| Error::Config {
            message: e.message().to_string() + &span_note(text, e.span()),
        })?;
        let (intrinsics, calibration) = camera(&raw.camera, dir)?;
        let (pose, nav) = match (&raw.pose, &raw.nav) {
            (Some(p), None) => (pose(p)?, None),
            (None, Some(n)) => {
                let (pose, nav) = nav_pose(n)?;
                (pose, Some(nav))
            }
            (Some(_), Some(_)) => {
                return Err(conflict(
                    "give either a [pose] or a [nav] section, not both",
                ))
            }
            (None, None) => {
                return Err(conflict(
                    "missing the camera pose: a [pose] section (or [nav])",
                ))
            }
        };
        #[cfg(not(feature = "nav"))]
        let _: Option<()> = nav;
        let pattern = Pattern::new(&raw.pattern.markers, raw.pattern.marker_size)
            .map_err(|e| in_section("pattern", e))?;
        let gamut = parse_gamut(raw.color.as_ref())?;
        let marker_gamuts = match &raw.pattern.colors {
            None => None,
            Some(list) => {
                if list.len() != pattern.len() {
                    return Err(Error::Config {
                        message: format!(
                            "[pattern]: `colors` has {} entries but `markers` has {}",
                            list.len(),
                            pattern.len()
                        ),
                    });
                }
                let mut out = Vec::with_capacity(list.len());
                for (i, entry) in list.iter().enumerate() {
                    let g = match entry {
                        RawColorEntry::Name(name) => Preset::from_name(name).map(Gamut::preset).ok_or_else(|| {
                            Error::Config {
                                message: format!(
                                    "[pattern]: `colors[{i}]` unknown preset \"{name}\" (one of {})",
                                    Preset::NAMES.join(", ")
                                ),
                            }
                        })?,
                        RawColorEntry::Table(t) => parse_gamut(Some(t)).map_err(|e| Error::Config {
                            message: format!("[pattern]: `colors[{i}]`: {e}"),
                        })?,
                    };
                    out.push(g);
                }
                // The detector's limit, checked here so that a file it would refuse
                // is refused with the key named.
                let mut distinct: Vec<&Gamut> = Vec::with_capacity(out.len());
                for g in &out {
                    if !distinct.contains(&g) {
                        distinct.push(g);
                    }
                }
                if distinct.len() > MAX_GAMUTS {
                    return Err(Error::Config {
                        message: format!(
                            "[pattern]: `colors` has {} distinct gamuts, at most {MAX_GAMUTS} are supported",
                            distinct.len()
                        ),
                    });
                }
                Some(out)
            }
        };
        // `[detector] method`: colormark's rules, or the paper's as published
        // (MatchParams::paper), which `[matching]` keys may still adjust.
        let paper = match raw.detector.as_ref().and_then(|d| d.method.as_deref()) {
            None | Some("colormark") => false,
            Some("paper") => true,
            Some(other) => {
                return Err(Error::Config {
                    message: format!(
                        "[detector]: `method` = {other:?} must be \"colormark\" or \"paper\""
                    ),
                })
            }
        };
        let matching = matching(raw.matching.as_ref(), pattern.len(), paper);
        matching
            .validate(pattern.len())
            .map_err(|e| in_section("matching", e))?;
        // The paper's floor is the equalised one as it falls.
        let value_floor_range = match raw.detector.as_ref().and_then(|d| d.value_floor_range) {
            Some([lo, hi]) if lo <= hi => (lo, hi),
            Some([lo, hi]) => {
                return Err(Error::Config {
                    message: format!(
                        "[detector]: `value_floor_range` = [{lo}, {hi}] must be [lowest, highest], lowest ≤ highest"
                    ),
                })
            }
            None if paper => (0, u8::MAX),
            None => DEFAULT_VALUE_FLOOR_RANGE,
        };
        let threads = raw.detector.as_ref().and_then(|d| d.threads).unwrap_or(1);
        if threads == 0 || threads > MAX_THREADS {
            return Err(Error::Config {
                message: format!("[detector]: `threads` = {threads} must be in 1..={MAX_THREADS}"),
            });
        }
        Ok(Self {
            detector: DetectorConfig {
                intrinsics,
                pattern,
                gamut,
                marker_gamuts,
                matching,
                value_floor_range,
                threads,
            },
            pose,
            #[cfg(feature = "nav")]
            nav,
            calibration,
        })
    }

    /// The pose of one record holding the keys of `[pose]` (`rotation` or
    /// `euler_deg`, and `position`) or those of `[nav]` (`uav` or `uav_ned`,
    /// `attitude_deg` or `attitude_quat`, and optionally `station` and
    /// `mount_deg`, which default to this config's `[nav]`; without a `[nav]`
    /// section `station` is needed and the mount is `[0, 0, 0]`). This is what a
    /// stream's poses file gives for each frame, e.g. a JSON object read with
    /// `serde_json` (its other keys removed first: unknown keys are errors).
    ///
    /// # Errors
    /// [`Error::Config`] naming the key for unknown, missing, conflicting or
    /// mistyped keys; the crate's validation errors, prefixed by the section,
    /// for invalid values.
    pub fn pose_from_record<'de, D: serde::Deserializer<'de>>(&self, record: D) -> Result<Pose> {
        let r = RawRecord::deserialize(record).map_err(|e| Error::Config {
            message: e.to_string(),
        })?;
        let pose_keys = r.rotation.is_some() || r.euler_deg.is_some() || r.position.is_some();
        let nav_keys = r.station.is_some()
            || r.uav.is_some()
            || r.uav_ned.is_some()
            || r.attitude_deg.is_some()
            || r.attitude_quat.is_some()
            || r.mount_deg.is_some();
        match (pose_keys, nav_keys) {
            (true, true) => Err(conflict(
                "give either the [pose] keys (rotation or euler_deg, position) or the [nav] keys, not both",
            )),
            (false, false) => Err(conflict(
                "missing the pose: `rotation` (or `euler_deg`) and `position`, or the [nav] keys",
            )),
            (true, false) => {
                let Some(position) = r.position else {
                    return Err(conflict("[pose]: missing `position`"));
                };
                pose(&RawPose {
                    rotation: r.rotation,
                    euler_deg: r.euler_deg,
                    position,
                })
            }
            (false, true) => self.record_nav_pose(&r),
        }
    }

    #[cfg(feature = "nav")]
    fn record_nav_pose(&self, r: &RawRecord) -> Result<Pose> {
        let station =
            match (r.station, self.nav) {
                (Some(s), _) => s,
                (None, Some(n)) => [n.station.lat_deg, n.station.lon_deg, n.station.height_m],
                (None, None) => return Err(conflict(
                    "[nav]: missing `station` (the config has no [nav] section to take it from)",
                )),
            };
        let mount_deg = r
            .mount_deg
            .or(self.nav.map(|n| n.mount_deg))
            .unwrap_or([0.0; 3]);
        nav_pose(&RawNav {
            station,
            uav: r.uav,
            uav_ned: r.uav_ned,
            attitude_deg: r.attitude_deg,
            attitude_quat: r.attitude_quat,
            mount_deg: Some(mount_deg),
        })
        .map(|(pose, _)| pose)
    }

    #[cfg(not(feature = "nav"))]
    fn record_nav_pose(&self, _: &RawRecord) -> Result<Pose> {
        Err(conflict("[nav] keys need the crate's `nav` feature"))
    }

    /// Reads and parses a configuration file; a calibration file it names is
    /// found relative to the file's directory.
    ///
    /// # Errors
    /// As [`FileConfig::parse_in`], and an unreadable file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Config {
            message: format!("cannot read: {e}"),
        })?;
        Self::parse_in(&text, path.parent())
    }
}

/// " (line L: `text`)" for a byte span, so that type errors, whose messages do
/// not repeat the key, still name it.
fn span_note(text: &str, span: Option<core::ops::Range<usize>>) -> String {
    let Some(span) = span else {
        return String::new();
    };
    let line = text
        .get(..span.start)
        .map_or(0, |t| t.matches('\n').count());
    let content = text.lines().nth(line).unwrap_or("").trim();
    let content: String = content.chars().take(80).collect();
    format!(" (line {}: `{content}`)", line + 1)
}

#[cfg(test)]
mod tests;
