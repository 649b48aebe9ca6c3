//! What one scene of the evaluation is, how it is drawn from its seed, and what
//! the detector made of it.

use std::time::Instant;

use colormark::synth::{self, Background, Clutter, MotionBlur, SceneSpec, MARKER_RED};
use colormark::{Detection, Detector, DetectorConfig, Frame, Intrinsics, Pattern, Pose};
use nalgebra::{Point2, Rotation3, Unit, Vector3};

use super::rng::Stream;

/// Error type of scene preparation; `Send` so that rayon workers can carry it.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// The flight camera of the paper's Table 1 (also what `SceneSpec::flight` uses).
pub const FLIGHT_FOCAL_MM: f64 = 50.0;
pub const FLIGHT_PIXEL_MM: f64 = 0.00345;
/// The Raspberry Pi V2 camera of the experiment (Table 3).
pub const PI_FOCAL_MM: f64 = 3.04;
pub const PI_PIXEL_MM: f64 = 0.00112;
pub const WIDTH: u32 = 1280;
pub const HEIGHT: u32 = 720;
/// The motion-blur set's window of the flight camera's frame, pixels.
pub const WINDOW: (u32, u32) = (384, 288);

/// Marker side (m) and pitch (m) of the 3×3 pattern.
pub const MARKER_M: f64 = synth::FLIGHT_MARKER_SIZE_M;
pub const PITCH_M: f64 = synth::FLIGHT_PITCH_M;

/// A detection is correct within this distance of the true RCM, pixels.
pub const CORRECT_PX: f64 = 3.0;

/// Ranges of the random conditions shared by all sets.
pub const ROLL_DEG: f64 = 45.0;
pub const TILT_DEG: f64 = 30.0;
pub const LENS_BLUR_PX: (f64, f64) = (0.4, 0.8);
pub const NOISE_SIGMA: (f64, f64) = (1.0, 3.0);
pub const JPEG_Q: (u64, u64) = (85, 95);
pub const GAIN: (f64, f64) = (0.7, 1.15);
pub const POSE_ERR_DEG: f64 = 0.5;
pub const POSE_ERR_M: f64 = 3.0;
/// Clutter of the normal sets: count, size relative to the marker, large objects.
pub const CLUTTER_COUNT: (u64, u64) = (20, 40);
pub const CLUTTER_SIZE_REL: (f64, f64) = (0.7, 1.4);
pub const CLUTTER_LARGE: (u64, u64) = (1, 3);
/// Heavier clutter of the clutter-only set.
pub const HEAVY_COUNT: (u64, u64) = (40, 80);
pub const HEAVY_SIZE_REL: (f64, f64) = (0.6, 1.5);
pub const HEAVY_LARGE: (u64, u64) = (2, 4);
/// Clutter density of the motion windows relative to the full frame.
pub const WINDOW_CLUTTER_DENSITY: f64 = 2.0;
/// Marker size range of the clutter-only and occlusion sets, pixels.
pub const SET4_MARKER_PX: (f64, f64) = (8.0, 20.0);

/// Which camera a scene is seen by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Camera {
    /// 1280×720, f = 50 mm, 3.45 µm pixels: fx ≈ 14493 px, 5.1° FOV.
    Flight,
    /// 1280×720, f = 3.04 mm, 1.12 µm pixels: fx ≈ 2714 px, 26.5° FOV.
    PiV2,
    /// A [`WINDOW`] of the flight camera's frame: the same fx, the principal
    /// point at the window's centre.
    FlightWindow,
}

impl Camera {
    pub fn intrinsics(self) -> colormark::Result<Intrinsics> {
        match self {
            Camera::Flight => {
                Intrinsics::from_sensor(WIDTH, HEIGHT, FLIGHT_FOCAL_MM, FLIGHT_PIXEL_MM)
            }
            Camera::PiV2 => Intrinsics::from_sensor(WIDTH, HEIGHT, PI_FOCAL_MM, PI_PIXEL_MM),
            Camera::FlightWindow => {
                let k = Intrinsics::from_sensor(WIDTH, HEIGHT, FLIGHT_FOCAL_MM, FLIGHT_PIXEL_MM)?;
                let (w, h) = WINDOW;
                Intrinsics::new(
                    w,
                    h,
                    k.fx(),
                    k.fy(),
                    colormark::centre(w),
                    colormark::centre(h),
                )
            }
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Camera::Flight => "flight (f 50 mm, fx 14493 px)",
            Camera::PiV2 => "Pi V2 (f 3.04 mm, fx 2714 px)",
            Camera::FlightWindow => "flight, 384x288 window",
        }
    }
}

/// Which markers are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hide {
    Nothing,
    /// One non-RCM marker, chosen at random.
    OneNonRcm,
    /// The RCM.
    Rcm,
    /// Every marker: a clutter-only frame.
    All,
}

/// The conditions of one point of a set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Condition {
    pub camera: Camera,
    /// Marker drawing size in pixels, fixed or uniform in a range.
    pub marker_px: (f64, f64),
    /// Motion-blur strength R of Eq. (10); the blur is `R × 1280` px long.
    pub motion_r: f64,
    pub hide: Hide,
    pub heavy_clutter: bool,
}

impl Condition {
    pub fn new(camera: Camera, marker_px: f64) -> Self {
        Self {
            camera,
            marker_px: (marker_px, marker_px),
            motion_r: 0.0,
            hide: Hide::Nothing,
            heavy_clutter: false,
        }
    }
}

/// One scene to render and detect.
#[derive(Debug, Clone, Copy)]
pub struct Job {
    pub set: usize,
    pub point: usize,
    pub index: usize,
    pub seed: u64,
    pub cond: Condition,
}

/// What the detector said about one frame given one pose.
#[derive(Debug, Clone)]
pub enum Res {
    Found(Found),
    NotFound(String),
    Error(String),
    /// The scene could not be rendered, so nothing was detected.
    Skipped,
}

/// The fields of a [`Detection`] the evaluation uses.
#[derive(Debug, Clone)]
pub struct Found {
    pub rcm_px: [f64; 2],
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub markers_matched: usize,
    pub rcm_inferred: bool,
    pub residual_px: f64,
    pub ambiguity: f64,
}

impl Found {
    fn from_detection(d: &Detection) -> Self {
        Self {
            rcm_px: d.rcm_px,
            azimuth_deg: d.azimuth_deg,
            elevation_deg: d.elevation_deg,
            markers_matched: d.markers_matched,
            rcm_inferred: d.rcm_inferred,
            residual_px: d.residual_px,
            ambiguity: d.ambiguity,
        }
    }
}

/// The truth of a rendered scene that the statistics need.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    pub rcm_px: [f64; 2],
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub marker_px: f64,
}

/// One scene's result.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub job: Job,
    pub truth: Option<Truth>,
    pub render_error: Option<String>,
    /// Detection given the true pose.
    pub exact: Res,
    /// Detection given the perturbed pose (the primary condition).
    pub noisy: Res,
    pub pose_err_deg: f64,
    pub pose_err_m: f64,
    pub hidden: Option<usize>,
    pub blur_px: f64,
    pub render_s: f64,
    pub detect_ms: f64,
    /// `track` on the same frame and perturbed pose right after a `detect` that
    /// found the pattern (`None` when it did not).
    pub track: Option<TrackCheck>,
}

/// What `track` did on the frame `detect` had just found the pattern in.
#[derive(Debug, Clone, Copy)]
pub struct TrackCheck {
    /// Whether `track` found the pattern inside its window.
    pub window_hit: bool,
    /// Distance between track's and detect's RCM, pixels (`None`: track found
    /// nothing).
    pub rcm_diff_px: Option<f64>,
    /// Whether every field of track's detection equals detect's exactly.
    pub identical: bool,
    pub track_ms: f64,
}

/// How a detection compares with the truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Correct,
    Wrong,
    Missed,
    Error,
}

impl Outcome {
    /// Whether the frame shows no marker at all.
    pub fn pattern_absent(&self) -> bool {
        self.job.cond.hide == Hide::All
    }

    /// RCM pixel error of a detection.
    pub fn px_error(&self, f: &Found) -> Option<f64> {
        let t = self.truth?;
        Some(((f.rcm_px[0] - t.rcm_px[0]).powi(2) + (f.rcm_px[1] - t.rcm_px[1]).powi(2)).sqrt())
    }

    /// |(az, el) − truth| as a 2-D norm, degrees.
    pub fn angle_error(&self, f: &Found) -> Option<f64> {
        let t = self.truth?;
        Some(
            ((f.azimuth_deg - t.azimuth_deg).powi(2) + (f.elevation_deg - t.elevation_deg).powi(2))
                .sqrt(),
        )
    }

    pub fn verdict(&self, r: &Res) -> Verdict {
        match r {
            Res::Found(f) => {
                if self.pattern_absent() {
                    return Verdict::Wrong;
                }
                match self.px_error(f) {
                    Some(e) if e <= CORRECT_PX => Verdict::Correct,
                    Some(_) => Verdict::Wrong,
                    None => Verdict::Error,
                }
            }
            Res::NotFound(_) => Verdict::Missed,
            Res::Error(_) | Res::Skipped => Verdict::Error,
        }
    }
}

/// The camera pose of `SceneSpec::flight` for any intrinsics: the RCM (world
/// origin) on pixel `rcm_px` at drawing size `marker_px`, the view tilted by
/// `tilt_deg` about the in-plane axis at `axis_deg`, rolled by `roll_deg`.
pub fn pose_for(
    k: &Intrinsics,
    marker_px: f64,
    rcm_px: [f64; 2],
    roll_deg: f64,
    tilt_deg: f64,
    axis_deg: f64,
) -> colormark::Result<Pose> {
    let a = axis_deg.to_radians();
    let axis = Unit::new_normalize(Vector3::new(a.cos(), a.sin(), 0.0));
    let tilt = Rotation3::from_axis_angle(&axis, tilt_deg.to_radians());
    let view = tilt * Vector3::z();
    let up = tilt * Vector3::y();
    let ray =
        k.unproject(&Point2::new(rcm_px[0], rcm_px[1]))
            .ok_or(colormark::Error::NonFinite {
                field: "rcm_px",
                value: rcm_px[0] + rcm_px[1],
            })?;
    let depth = k.fx() * MARKER_M / marker_px;
    let position = view * (depth * ray.norm());
    let base = Pose::look_at(position.into(), [0.0; 3], up.into(), roll_deg)?;
    let turn = Rotation3::rotation_between(&Vector3::z(), &ray).unwrap_or_else(Rotation3::identity);
    Pose::new(turn.matrix() * base.rotation(), position)
}

/// Projected marker centres for a pose, in pattern order (RCM first).
fn project_all(k: &Intrinsics, pose: &Pose, pattern: &Pattern) -> Result<Vec<[f64; 2]>, BoxError> {
    pattern
        .markers()
        .iter()
        .map(|m| {
            colormark::project(k, pose, m)
                .map(|p| [p.x, p.y])
                .ok_or_else(|| BoxError::from("a marker projects behind the camera"))
        })
        .collect()
}

/// The perturbed pose: attitude turned by a random angle in [0, `POSE_ERR_DEG`]
/// about a random axis, position moved by [0, `POSE_ERR_M`] in a random direction.
pub fn perturb(pose: &Pose, rng: &mut Stream) -> Result<(Pose, f64, f64), BoxError> {
    let axis = Unit::new_normalize(Vector3::from(rng.unit_vector()));
    let angle = rng.range(0.0, POSE_ERR_DEG);
    let dir = Vector3::from(rng.unit_vector());
    let dist = rng.range(0.0, POSE_ERR_M);
    let rot = Rotation3::from_axis_angle(&axis, angle.to_radians());
    let p = Pose::new(rot.matrix() * pose.rotation(), pose.position() + dir * dist)?;
    Ok((p, angle, dist))
}

/// Everything drawn from a scene's seed.
pub struct Prepared {
    pub spec: SceneSpec,
    pub noisy_pose: Pose,
    pub pose_err_deg: f64,
    pub pose_err_m: f64,
    pub hidden: Option<usize>,
    pub blur_px: f64,
}

/// Draws the scene of `job` from its seed.
pub fn prepare(job: &Job, pattern: &Pattern) -> Result<Prepared, BoxError> {
    let c = job.cond;
    let mut rng = Stream::new(job.seed);
    let k = c.camera.intrinsics()?;
    let (w, h) = (f64::from(k.width()), f64::from(k.height()));
    let m = rng.range(c.marker_px.0, c.marker_px.1.max(c.marker_px.0));
    let roll = rng.range(-ROLL_DEG, ROLL_DEG);
    let tilt = rng.range(-TILT_DEG, TILT_DEG);
    let axis = rng.range(0.0, 180.0);
    let blur_px = c.motion_r * f64::from(WIDTH);
    let blur_deg = rng.range(0.0, 360.0);

    // The RCM anywhere the whole pattern (each marker's extent plus half the
    // blur) fits in the frame: offsets from a centred view bound the range,
    // the drawn pose is checked and redrawn if perspective moved a marker out.
    let margin = 0.75 * m + 1.0 + blur_px / 2.0;
    let centre = [colormark::centre(k.width()), colormark::centre(k.height())];
    let at_centre = project_all(&k, &pose_for(&k, m, centre, roll, tilt, axis)?, pattern)?;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &at_centre {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i] - centre[i]);
            hi[i] = hi[i].max(p[i] - centre[i]);
        }
    }
    let u_range = (margin - lo[0], w - 1.0 - margin - hi[0]);
    let v_range = (margin - lo[1], h - 1.0 - margin - hi[1]);
    if u_range.0 > u_range.1 || v_range.0 > v_range.1 {
        return Err("the pattern does not fit in the frame".into());
    }
    let mut placed = None;
    for _ in 0..50 {
        let rcm = [
            rng.range(u_range.0, u_range.1),
            rng.range(v_range.0, v_range.1),
        ];
        let pose = pose_for(&k, m, rcm, roll, tilt, axis)?;
        let px = project_all(&k, &pose, pattern)?;
        let inside = px.iter().all(|p| {
            p[0] >= margin - 1.0 && p[0] <= w - margin && p[1] >= margin - 1.0 && p[1] <= h - margin
        });
        if inside {
            placed = Some((rcm, pose, px));
            break;
        }
    }
    let Some((rcm, pose, px)) = placed else {
        return Err("no RCM position keeps the pattern in the frame".into());
    };

    let mut spec = SceneSpec::flight(m, rcm, roll, tilt, axis)?;
    if c.camera != Camera::Flight {
        spec.intrinsics = k;
        spec.pose = pose;
    }
    let hidden = match c.hide {
        Hide::Nothing => None,
        Hide::Rcm => Some(0),
        Hide::OneNonRcm => Some(rng.int(1, spec.markers.len().saturating_sub(1) as u64) as usize),
        Hide::All => None,
    };
    for (i, mk) in spec.markers.iter_mut().enumerate() {
        mk.visible = match c.hide {
            Hide::All => false,
            _ => Some(i) != hidden,
        };
    }
    spec.background = Background::Terrain {
        seed: rng.next_u64(),
    };

    // Clutter beside the pattern: clear of a disc just outside its markers.
    let reach = px
        .iter()
        .map(|p| ((p[0] - rcm[0]).powi(2) + (p[1] - rcm[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    let keep_out = reach + 0.75 * m + 1.0 + blur_px / 2.0;
    let (count, size_rel, large) = if c.heavy_clutter {
        (HEAVY_COUNT, HEAVY_SIZE_REL, HEAVY_LARGE)
    } else {
        (CLUTTER_COUNT, CLUTTER_SIZE_REL, CLUTTER_LARGE)
    };
    let mut n = rng.int(count.0, count.1) as f64;
    let mut n_large = rng.int(large.0, large.1) as f64;
    if c.camera == Camera::FlightWindow {
        let area = (w * h) / f64::from(WIDTH * HEIGHT) * WINDOW_CLUTTER_DENSITY;
        n = (n * area).round();
        n_large = (n_large * area).round().max(1.0);
    }
    spec.clutter = Some(Clutter {
        count: n as usize,
        size_px: (size_rel.0 * m, size_rel.1 * m),
        seed: rng.next_u64(),
        rgb: MARKER_RED,
        keep_out: if c.heavy_clutter {
            None
        } else {
            Some((rcm, keep_out))
        },
        large_objects: n_large as usize,
    });
    spec.lens_blur_sigma_px = rng.range(LENS_BLUR_PX.0, LENS_BLUR_PX.1);
    spec.noise_sigma = rng.range(NOISE_SIGMA.0, NOISE_SIGMA.1);
    spec.jpeg_quality = Some(rng.int(JPEG_Q.0, JPEG_Q.1) as u8);
    spec.gain = rng.range(GAIN.0, GAIN.1);
    spec.seed = rng.next_u64();
    if blur_px > 0.0 {
        spec.motion_blur = Some(MotionBlur {
            length_px: blur_px,
            angle_deg: blur_deg,
        });
    }
    let (noisy_pose, pose_err_deg, pose_err_m) = perturb(&spec.pose, &mut rng)?;
    Ok(Prepared {
        spec,
        noisy_pose,
        pose_err_deg,
        pose_err_m,
        hidden,
        blur_px,
    })
}

fn detect(detector: &mut Detector, frame: &Frame, pose: &Pose) -> Res {
    describe_detect(&detector.detect(frame, pose))
}

fn describe_detect(r: &colormark::Result<colormark::Outcome>) -> Res {
    match r {
        Ok(Ok(d)) => Res::Found(Found::from_detection(d)),
        Ok(Err(r)) => Res::NotFound(reason_kind(&format!("{r:?}"))),
        Err(e) => Res::Error(e.to_string()),
    }
}

/// `track` on the frame and pose `detect` just found `found` in, on the same
/// detector: whether it stayed in its window and how its result compares.
fn track_check(
    detector: &mut Detector,
    frame: &Frame,
    pose: &Pose,
    found: &Detection,
) -> TrackCheck {
    let t = Instant::now();
    let r = detector.track(frame, pose);
    let track_ms = t.elapsed().as_secs_f64() * 1e3;
    let (rcm_diff_px, identical) = match &r {
        Ok(Ok(d)) => (
            Some((d.rcm_px[0] - found.rcm_px[0]).hypot(d.rcm_px[1] - found.rcm_px[1])),
            d == found,
        ),
        _ => (None, false),
    };
    TrackCheck {
        window_hit: detector.window_hit(),
        rcm_diff_px,
        identical,
        track_ms,
    }
}

/// The variant name of a `NotFound`'s `Debug` text (`NoMatch { .. }` → `NoMatch`).
fn reason_kind(dbg: &str) -> String {
    dbg.split([' ', '{', '(']).next().unwrap_or(dbg).to_string()
}

/// Renders and detects one scene. Never panics on a bad scene: render and
/// detect errors are recorded in the outcome.
/// With `frames`, the frame of each point's first scene is written there as PNG.
pub fn run(job: &Job, pattern: &Pattern, frames: Option<&std::path::Path>) -> Outcome {
    let mut out = Outcome {
        job: *job,
        truth: None,
        render_error: None,
        exact: Res::Skipped,
        noisy: Res::Skipped,
        pose_err_deg: 0.0,
        pose_err_m: 0.0,
        hidden: None,
        blur_px: 0.0,
        render_s: 0.0,
        detect_ms: 0.0,
        track: None,
    };
    let t0 = Instant::now();
    let prepared = prepare(job, pattern);
    let scene = prepared.and_then(|p| {
        synth::render(&p.spec)
            .map(|s| (p, s))
            .map_err(BoxError::from)
    });
    out.render_s = t0.elapsed().as_secs_f64();
    let (p, scene) = match scene {
        Ok(x) => x,
        Err(e) => {
            out.render_error = Some(e.to_string());
            return out;
        }
    };
    out.pose_err_deg = p.pose_err_deg;
    out.pose_err_m = p.pose_err_m;
    out.hidden = p.hidden;
    out.blur_px = p.blur_px;
    out.truth = Some(Truth {
        rcm_px: scene.truth.rcm_px,
        azimuth_deg: scene.truth.azimuth_deg,
        elevation_deg: scene.truth.elevation_deg,
        marker_px: scene.truth.marker_size_px,
    });
    if let (Some(dir), 0) = (frames, job.index) {
        let path = dir.join(frame_name(job));
        if let Err(e) = scene.image.save(&path) {
            eprintln!("warning: {}: {e}", path.display());
        }
    }
    let frame = match Frame::from_rgb_image(&scene.image) {
        Ok(f) => f,
        Err(e) => {
            out.exact = Res::Error(e.to_string());
            out.noisy = Res::Error(e.to_string());
            return out;
        }
    };
    let config = DetectorConfig::new(p.spec.intrinsics, pattern.clone());
    match Detector::new(config) {
        Ok(mut d) => {
            let t1 = Instant::now();
            let first = d.detect(&frame, &p.noisy_pose);
            out.detect_ms = t1.elapsed().as_secs_f64() * 1e3;
            out.noisy = describe_detect(&first);
            if let Ok(Ok(found)) = first {
                out.track = Some(track_check(&mut d, &frame, &p.noisy_pose, &found));
            }
            out.exact = detect(&mut d, &frame, &p.spec.pose);
        }
        Err(e) => {
            out.exact = Res::Error(e.to_string());
            out.noisy = Res::Error(e.to_string());
        }
    }
    out
}

/// File name of the saved frame of a job's point.
pub fn frame_name(job: &Job) -> String {
    format!("set{}_point{:02}.png", job.set, job.point)
}

/// Checks that [`pose_for`] reproduces `SceneSpec::flight`'s pose for the flight
/// camera, so that the Pi camera and window scenes are built the same way.
pub fn self_check() -> Result<(), BoxError> {
    let k = Camera::Flight.intrinsics()?;
    for (m, px, roll, tilt, axis) in [
        (15.0, [639.5, 359.5], 0.0, 0.0, 0.0),
        (8.0, [100.25, 600.5], -40.0, 25.0, 130.0),
        (20.0, [1000.0, 90.0], 33.0, -29.0, 10.0),
    ] {
        let a = SceneSpec::flight(m, px, roll, tilt, axis)?.pose;
        let b = pose_for(&k, m, px, roll, tilt, axis)?;
        let dr = (a.rotation() - b.rotation()).amax();
        let dt = (a.position() - b.position()).amax();
        if dr > 1e-12 || dt > 1e-6 {
            return Err(format!(
                "pose_for differs from SceneSpec::flight: rotation {dr:e}, position {dt:e} m"
            )
            .into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reason_kinds() {
        assert_eq!(reason_kind("NoMatch { candidates: 3 }"), "NoMatch");
        assert_eq!(reason_kind("NoValueInRange"), "NoValueInRange");
    }

    #[test]
    fn pose_for_matches_flight() {
        self_check().unwrap();
    }
}
