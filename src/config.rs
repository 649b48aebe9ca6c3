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
//!
//! [detector]       # optional
//! threads = 1      # threads for the pixel pass; results are identical for any value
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
use crate::detector::DetectorConfig;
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

fn matching(m: Option<&RawMatching>, markers: usize) -> MatchParams {
    let d = MatchParams::for_markers(markers);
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
    }
}

/// `[pose]`: a rotation (matrix rows or Euler angles) and a position.
fn pose(p: &RawPose) -> Result<Pose> {
    match (p.rotation, p.euler_deg) {
        (Some(r), None) => Pose::from_rows(r, p.position),
        // The angles' own names (psi, theta, phi) say which entry of the key.
        (None, Some(e)) => {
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
        (Some(_), Some(_)) => {
            return Err(conflict(
                "[pose]: give either `rotation` or `euler_deg`, not both",
            ))
        }
        (None, None) => return Err(conflict("[pose]: missing `rotation` (or `euler_deg`)")),
    }
    .map_err(|e| in_section("pose", e))
}

/// `[nav]`: the navigation solution and the pose it gives (Section "frames" of
/// [`Nav`]); exactly one of `uav`/`uav_ned` and of `attitude_deg`/`attitude_quat`.
#[cfg(feature = "nav")]
fn nav_pose(n: &RawNav) -> Result<(Pose, Nav)> {
    let [lat, lon, h] = n.station;
    let uav = match (n.uav, n.uav_ned) {
        (Some([lat, lon, h]), None) => UavPosition::Geodetic(Geodetic::new(lat, lon, h)),
        (None, Some(ned)) => UavPosition::Ned(ned),
        (Some(_), Some(_)) => {
            return Err(conflict("[nav]: give either `uav` or `uav_ned`, not both"))
        }
        (None, None) => return Err(conflict("[nav]: missing `uav` (or `uav_ned`)")),
    };
    let attitude = match (n.attitude_deg, n.attitude_quat) {
        (Some(a), None) => Attitude::EulerDeg(a),
        (None, Some(q)) => Attitude::Quaternion(q),
        (Some(_), Some(_)) => {
            return Err(conflict(
                "[nav]: give either `attitude_deg` or `attitude_quat`, not both",
            ))
        }
        (None, None) => {
            return Err(conflict(
                "[nav]: missing `attitude_deg` (or `attitude_quat`)",
            ))
        }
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
        let matching = matching(raw.matching.as_ref(), pattern.len());
        matching
            .validate(pattern.len())
            .map_err(|e| in_section("matching", e))?;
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
mod tests {
    use super::*;

    const GOOD: &str = r#"
[camera]
width = 1280
height = 720
fx = 14492.75
fy = 14492.75
cx = 639.5
cy = 359.5

[pose]
rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
position = [0.0, 0.0, -2000.0]

[pattern]
marker_size = 2.0
markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]]

[color]
preset = "red"
"#;

    fn err(text: &str) -> String {
        match FileConfig::parse(text) {
            Err(Error::Config { message }) => message,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn parses_the_documented_example() {
        let c = FileConfig::parse(GOOD).unwrap();
        assert_eq!(c.detector.pattern.len(), 3);
        assert_eq!(c.detector.gamut, Gamut::preset(Preset::Red));
        assert_eq!(c.pose.position().z, -2000.0);
    }

    #[test]
    fn sensor_form() {
        let t = GOOD.replace(
            "fx = 14492.75\nfy = 14492.75\ncx = 639.5\ncy = 359.5",
            "focal_length_mm = 50.0\npixel_size_mm = 0.00345",
        );
        let c = FileConfig::parse(&t).unwrap();
        assert!((c.detector.intrinsics.fx() - 50.0 / 0.00345).abs() < 1e-9);
        assert_eq!(c.detector.intrinsics.cx(), 639.5);
    }

    #[test]
    fn per_marker_colors() {
        let t = GOOD.replace(
            "[-4.0, 0.0, 0.0]]",
            "[-4.0, 0.0, 0.0]]\ncolors = [\"green\", \"red\", { hue_deg = [350.0, 10.0], saturation = [0.5, 1.0] }]",
        );
        let c = FileConfig::parse(&t).unwrap();
        let g = c.detector.marker_gamuts.unwrap();
        assert_eq!(g[0], Gamut::preset(Preset::Green));
        assert_eq!(g[2].hue_deg(), (350.0, 10.0));
        assert_eq!(g[2].saturation(), (0.5, 1.0));
        let short = GOOD.replace(
            "[-4.0, 0.0, 0.0]]",
            "[-4.0, 0.0, 0.0]]\ncolors = [\"green\"]",
        );
        assert!(err(&short).contains("colors"));
        let bad = GOOD.replace(
            "[-4.0, 0.0, 0.0]]",
            "[-4.0, 0.0, 0.0]]\ncolors = [\"green\", \"red\", \"teal\"]",
        );
        assert!(err(&bad).contains("colors[2]"));
    }

    #[test]
    fn errors_name_the_key() {
        assert!(err(&GOOD.replace("cy = 359.5", "cy = 359.5\nzoom = 2")).contains("zoom"));
        assert!(err(&GOOD.replace("fx = 14492.75", "fx = nan")).contains("fx"));
        assert!(err(&GOOD.replace("width = 1280", "width = \"wide\"")).contains("width"));
        assert!(err(&GOOD.replace("[pattern]", "[patter]")).contains("patter"));
        let missing = GOOD.replace(
            "[camera]\nwidth = 1280\nheight = 720\n",
            "[camera]\nheight = 720\n",
        );
        assert!(err(&missing).contains("width"));
        assert!(err(&GOOD.replace("preset = \"red\"", "preset = \"teal\"")).contains("teal"));
        let no_pose = GOOD.replace("[pose]", "[posture]");
        assert!(err(&no_pose).contains("posture"));
        assert!(err(&GOOD.replace("marker_size = 2.0", "marker_size = -2.0")).contains("pattern"));
    }

    /// Both accepted by the parser, then refused by `Detector::new`: the `config`
    /// fuzz target's property (what parses, the detector takes) caught the first.
    #[test]
    fn detector_limits_are_config_errors() {
        let six = GOOD.replace(
            "markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]]",
            "markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, -4.0, 0.0], [4.0, 4.0, 0.0]]\n\
             colors = [\"green\", \"red\", \"blue\", \"yellow\", \"magenta\", { hue_deg = [350.0, 10.0] }]",
        );
        let m = err(&six);
        assert!(m.contains("`colors`") && m.contains("distinct"), "{m}");
        let four = six.replace(
            "\"magenta\", { hue_deg = [350.0, 10.0] }",
            "\"red\", \"red\"",
        );
        let c = FileConfig::parse(&four).unwrap();
        crate::Detector::new(c.detector).unwrap();
        for bad in ["0", "65"] {
            let m = err(&format!("{GOOD}\n[detector]\nthreads = {bad}\n"));
            assert!(m.contains("`threads`"), "{m}");
        }
        let c =
            FileConfig::parse(&format!("{GOOD}\n[detector]\nthreads = {MAX_THREADS}\n")).unwrap();
        crate::Detector::new(c.detector).unwrap();
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        // (from, to, what the message must contain): one value past each range.
        let cases = [
            ("fy = 14492.75", "fy = 1e-300", "`fy`"),
            ("fx = 14492.75", "fx = 2e6", "`fx`"),
            ("cx = 639.5", "cx = 2561.0", "`cx`"),
            ("cy = 359.5", "cy = -721.0", "`cy`"),
            ("[0.0, 0.0, -2000.0]", "[0.0, 0.0, -2e7]", "`position`"),
            ("marker_size = 2.0", "marker_size = 0.0001", "`marker_size`"),
            ("[4.0, 0.0, 0.0]", "[4e7, 0.0, 0.0]", "`markers`"),
        ];
        for (from, to, key) in cases {
            let m = err(&GOOD.replace(from, to));
            assert!(m.contains(key) && m.contains("range"), "{to}: {m}");
        }
        let sensor = |f: &str, p: &str| {
            GOOD.replace(
                "fx = 14492.75\nfy = 14492.75",
                &format!("focal_length_mm = {f}\npixel_size_mm = {p}"),
            )
        };
        assert!(err(&sensor("0.01", "0.00345")).contains("`focal_length_mm`"));
        assert!(err(&sensor("50.0", "2.0")).contains("`pixel_size_mm`"));
        let euler = GOOD.replace(
            "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "euler_deg = [0.0, 400.0, 0.0]",
        );
        let m = err(&euler);
        assert!(
            m.starts_with("[pose]: `euler_deg`") && m.contains("`theta`"),
            "{m}"
        );
    }

    /// GOOD with its `[pose]` replaced by `nav` (a `[nav]` section's body).
    #[cfg(feature = "nav")]
    fn with_nav(nav: &str) -> String {
        GOOD.replace(
            "[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nposition = [0.0, 0.0, -2000.0]",
            &format!("[nav]\n{nav}"),
        )
    }

    /// A camera 2000 m straight above the station looking down, from its keys.
    #[cfg(feature = "nav")]
    const DOWN: &str = "station = [35.6812, 139.7671, 40.0]\nuav_ned = [0.0, 0.0, -2000.0]\n\
                        attitude_deg = [0.0, 0.0, 0.0]\nmount_deg = [0.0, -90.0, 0.0]";

    #[cfg(feature = "nav")]
    #[test]
    fn nav_section_gives_the_pose_from_navigation() {
        let c = FileConfig::parse(&with_nav(DOWN)).unwrap();
        let nav = c.nav.unwrap();
        assert_eq!(nav.mount_deg, [0.0, -90.0, 0.0]);
        assert_eq!(c.pose, Pose::from_nav(&nav).unwrap());
        // Looking down with the body level and heading north: the optical axis
        // is world down, image right east, image down south (the mount's down
        // after pitching forward to down).
        let r = c.pose.rotation();
        let axis = r.row(2);
        assert!((axis[2] - 1.0).abs() < 1e-12, "optical axis {axis}");
        assert!((r.row(0)[1] - 1.0).abs() < 1e-12 && (r.row(1)[0] + 1.0).abs() < 1e-12);
        assert!((c.pose.position().z + 2000.0).abs() < 1e-9);
        // The same pose from a quaternion: the identity is level, heading north.
        let quat = DOWN.replace(
            "attitude_deg = [0.0, 0.0, 0.0]",
            "attitude_quat = [1.0, 0.0, 0.0, 0.0]",
        );
        assert_eq!(FileConfig::parse(&with_nav(&quat)).unwrap().pose, c.pose);
        // `mount_deg` defaults to zero: a forward-looking camera.
        let fwd = DOWN.replace("\nmount_deg = [0.0, -90.0, 0.0]", "");
        let c = FileConfig::parse(&with_nav(&fwd)).unwrap();
        assert!(
            (c.pose.rotation().row(2)[0] - 1.0).abs() < 1e-12,
            "looks north"
        );
        // A geodetic UAV position: 2000 m above the station's point.
        let geo = DOWN.replace(
            "uav_ned = [0.0, 0.0, -2000.0]",
            "uav = [35.6812, 139.7671, 2040.0]",
        );
        let g = FileConfig::parse(&with_nav(&geo)).unwrap();
        assert!((g.pose.position().z + 2000.0).abs() < 1e-6);
    }

    #[cfg(feature = "nav")]
    #[test]
    fn nav_errors_name_the_key() {
        let both = format!("{}\n[nav]\n{DOWN}\n", GOOD);
        let m = err(&both);
        assert!(m.contains("[pose]") && m.contains("[nav]"), "{m}");
        let neither = GOOD.replace(
            "[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nposition = [0.0, 0.0, -2000.0]",
            "",
        );
        assert!(err(&neither).contains("[pose]"));
        // (replace, by, what the message must contain)
        let cases = [
            (
                "uav_ned = [0.0, 0.0, -2000.0]",
                "uav_ned = [0.0, 0.0, -2000.0]\nuav = [35.0, 139.0, 10.0]",
                "`uav_ned`",
            ),
            ("uav_ned = [0.0, 0.0, -2000.0]", "", "`uav`"),
            (
                "attitude_deg = [0.0, 0.0, 0.0]",
                "attitude_deg = [0.0, 0.0, 0.0]\nattitude_quat = [1.0, 0.0, 0.0, 0.0]",
                "`attitude_quat`",
            ),
            ("attitude_deg = [0.0, 0.0, 0.0]", "", "`attitude_deg`"),
            ("station = [35.6812, 139.7671, 40.0]", "", "station"),
            (
                "station = [35.6812, 139.7671, 40.0]",
                "station = [95.0, 139.7671, 40.0]",
                "nav.station",
            ),
            (
                "attitude_deg = [0.0, 0.0, 0.0]",
                "attitude_quat = [2.0, 0.0, 0.0, 0.0]",
                "nav.attitude_quat",
            ),
            (
                "mount_deg = [0.0, -90.0, 0.0]",
                "mount_deg = [0.0, nan, 0.0]",
                "nav.mount_deg",
            ),
            (
                "mount_deg = [0.0, -90.0, 0.0]",
                "mount = [0.0, 0.0, 0.0]",
                "mount",
            ),
            (
                "uav_ned = [0.0, 0.0, -2000.0]",
                "uav_ned = [0.0, 0.0]",
                "uav_ned",
            ),
        ];
        for (from, to, key) in cases {
            let m = err(&with_nav(&DOWN.replace(from, to)));
            assert!(m.contains(key), "{to}: {m}");
        }
    }

    #[cfg(feature = "nav")]
    #[test]
    fn pose_records_take_either_keys() {
        let pose_cfg = FileConfig::parse(GOOD).unwrap();
        let nav_cfg = FileConfig::parse(&with_nav(DOWN)).unwrap();
        let rec = serde_json::json!({
            "rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            "position": [0.0, 0.0, -2000.0],
        });
        assert_eq!(pose_cfg.pose_from_record(&rec).unwrap(), pose_cfg.pose);
        // Station and mount from the config's [nav].
        let rec =
            serde_json::json!({"uav_ned": [0.0, 0.0, -2000.0], "attitude_deg": [0.0, 0.0, 0.0]});
        assert_eq!(nav_cfg.pose_from_record(&rec).unwrap(), nav_cfg.pose);
        let moved =
            serde_json::json!({"uav_ned": [10.0, 0.0, -2000.0], "attitude_deg": [0.0, 0.0, 0.0]});
        let p = nav_cfg.pose_from_record(&moved).unwrap();
        assert!((p.position().x - 10.0).abs() < 1e-12);
        // Without [nav], a nav record needs its station.
        let record_err = |c: &FileConfig, v: serde_json::Value| match c.pose_from_record(&v) {
            Err(Error::Config { message }) => message,
            other => panic!("expected a config error, got {other:?}"),
        };
        assert!(record_err(&pose_cfg, rec.clone()).contains("`station`"));
        let mixed = serde_json::json!({"position": [0.0, 0.0, -1.0], "uav_ned": [0.0, 0.0, -1.0]});
        assert!(record_err(&nav_cfg, mixed).contains("not both"));
        let unknown = serde_json::json!({"uav_ned": [0.0, 0.0, -1.0], "speed": 3.0});
        assert!(record_err(&nav_cfg, unknown).contains("speed"));
        let no_position = serde_json::json!({"euler_deg": [0.0, 0.0, 0.0]});
        assert!(record_err(&pose_cfg, no_position).contains("`position`"));
        assert!(record_err(&pose_cfg, serde_json::json!({})).contains("missing"));
    }

    fn camera_of(extra: &str) -> std::result::Result<Intrinsics, String> {
        FileConfig::parse(&GOOD.replace("cy = 359.5", &format!("cy = 359.5\n{extra}")))
            .map(|c| c.detector.intrinsics)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn distortion_keys() {
        let k = camera_of("distortion = [0.2, -0.5, 0.001, -0.002]").unwrap();
        assert_eq!(
            *k.distortion(),
            Distortion::RadialTangential([0.2, -0.5, 0.001, -0.002, 0.0, 0.0, 0.0, 0.0])
        );
        let k = camera_of("distortion = [0.2, -0.5, 0.0, 0.0, 0.3]").unwrap();
        assert_eq!(
            *k.distortion(),
            Distortion::RadialTangential([0.2, -0.5, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
        );
        let eight = camera_of("distortion = [1, 2, 0, 0, 3, 4, 5, 6]").unwrap();
        assert_eq!(
            *eight.distortion(),
            Distortion::RadialTangential([1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 5.0, 6.0])
        );
        let f = camera_of("model = \"fisheye\"\ndistortion = [0.01, -0.02, 0.003, 0.0]").unwrap();
        assert_eq!(
            *f.distortion(),
            Distortion::Fisheye([0.01, -0.02, 0.003, 0.0])
        );
        // No key: no distortion, and the camera of today's files.
        assert!(camera_of("").unwrap().distortion().is_none());
        for (extra, key) in [
            ("distortion = [0.1, 0.2, 0.3]", "`distortion`"),
            (
                "model = \"fisheye\"\ndistortion = [0.1, 0.2, 0.0, 0.0, 0.3]",
                "`distortion`",
            ),
            ("distortion = [0.1, 0.2, 0.0, 1e9]", "`distortion`"),
            (
                "model = \"kannala\"\ndistortion = [0.1, 0.2, 0.0, 0.0]",
                "`model`",
            ),
            ("model = \"fisheye\"", "`model`"),
            ("distortion = \"none\"", "distortion"),
        ] {
            let m = camera_of(extra).unwrap_err();
            assert!(m.contains(key), "{extra}: {m}");
        }
    }

    /// A scratch directory for calibration files, removed when dropped.
    struct Dir(std::path::PathBuf);
    impl Dir {
        fn new(name: &str) -> Self {
            let d =
                std::env::temp_dir().join(format!("colormark-cal-{}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            Self(d)
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const ROS_CAL: &str = "image_width: 1280
image_height: 720
camera_matrix:
  rows: 3
  cols: 3
  data: [1014.8, 0, 639.51, 0, 1015.2, 360.24, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.16, -0.39, 0.0011, -0.0004, 0.24]
";

    /// GOOD's [camera] without the focal length and principal point, naming `file`.
    fn with_calibration(file: &str, keys: &str) -> String {
        GOOD.replace(
            "fx = 14492.75\nfy = 14492.75\ncx = 639.5\ncy = 359.5",
            &format!("calibration = \"{file}\"\n{keys}"),
        )
    }

    #[test]
    fn calibration_file_relative_to_the_config() {
        let d = Dir::new("rel");
        std::fs::create_dir_all(d.0.join("cal")).unwrap();
        std::fs::write(d.0.join("cal/cam.yaml"), ROS_CAL).unwrap();
        let cfg = d.0.join("c.toml");
        std::fs::write(&cfg, with_calibration("cal/cam.yaml", "")).unwrap();
        let c = FileConfig::load(&cfg).unwrap();
        let k = c.detector.intrinsics;
        assert_eq!(
            (k.fx(), k.fy(), k.cx(), k.cy()),
            (1014.8, 1015.2, 639.51, 360.24)
        );
        assert_eq!(
            *k.distortion(),
            Distortion::RadialTangential([0.16, -0.39, 0.0011, -0.0004, 0.24, 0.0, 0.0, 0.0])
        );
        assert_eq!(c.calibration, Some(d.0.join("cal/cam.yaml")));
        // Keys in [camera] override the file's, one quantity each.
        std::fs::write(
            &cfg,
            with_calibration(
                "cal/cam.yaml",
                "fx = 1000.0\ncy = 359.5\ndistortion = [0.1, 0.0, 0.0, 0.0]",
            ),
        )
        .unwrap();
        let k = FileConfig::load(&cfg).unwrap().detector.intrinsics;
        assert_eq!(
            (k.fx(), k.fy(), k.cx(), k.cy()),
            (1000.0, 1015.2, 639.51, 359.5)
        );
        assert_eq!(
            *k.distortion(),
            Distortion::RadialTangential([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        );
        // The same text parsed without a directory looks in the current one.
        assert!(matches!(
            FileConfig::parse(&with_calibration("cal/cam.yaml", "")),
            Err(Error::Config { .. })
        ));
    }

    #[test]
    fn calibration_errors_name_file_and_key() {
        let d = Dir::new("bad");
        let cfg = d.0.join("c.toml");
        let cases = [
            (
                ROS_CAL.replace("image_width: 1280", "image_width: 1920"),
                "image_width",
            ),
            (
                ROS_CAL.replace("image_height: 720", "image_height: 1080"),
                "image_height",
            ),
            (
                ROS_CAL.replace("plumb_bob", "kannala_brandt"),
                "distortion_model",
            ),
            (
                ROS_CAL.replace("1014.8, 0, 639.51", "1014.8, 2, 639.51"),
                "camera_matrix",
            ),
        ];
        for (text, key) in cases {
            std::fs::write(d.0.join("cam.yaml"), &text).unwrap();
            std::fs::write(&cfg, with_calibration("cam.yaml", "")).unwrap();
            match FileConfig::load(&cfg) {
                Err(Error::Calibration { file, key: k, .. }) => {
                    assert_eq!(k, key);
                    assert_eq!(std::path::PathBuf::from(file), d.0.join("cam.yaml"));
                }
                other => panic!("{key}: {other:?}"),
            }
        }
        std::fs::write(&cfg, with_calibration("missing.yaml", "")).unwrap();
        let m = FileConfig::load(&cfg).unwrap_err().to_string();
        assert!(
            m.contains("`calibration`") && m.contains("missing.yaml"),
            "{m}"
        );
    }
}
