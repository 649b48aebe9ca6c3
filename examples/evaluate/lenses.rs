//! The lens sets (`--lenses`): a Pi camera V2-like wide-angle camera and a
//! 120° fisheye, the pattern anywhere in the frame, corners included.
//!
//! Each wide-angle scene is detected three ways: rendered through the lens and
//! detected with its model; the same scene (RCM on the same frame pixel, same
//! size, pose conditions and degradations) rendered through a plain pinhole and
//! detected as such; and the lens frame detected with the distortion ignored.
//! Fisheye scenes have no pinhole twin (a pinhole of the same focal length
//! sees 92°, not 120°), only the model and the model ignored. The detection
//! time of the same frame with the model and with it ignored is taken side by
//! side (the faster of [`TIMING_REPEATS`] runs each). Writes
//! `OUT_DIR/lenses.csv` and `OUT_DIR/lenses.md`.

use std::error::Error;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use colormark::synth::{self, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Distortion, Frame, Intrinsics, Pattern, Pose};
use nalgebra::{Rotation3, Unit, Vector3};
use rayon::prelude::*;

use super::rng::{scene_seed, Stream};
use super::scenes::{self, BoxError};
use super::stats;

/// Scenes per lens set of a full run and of a `--quick` one.
pub const FULL_SCENES: usize = 200;
pub const QUICK_SCENES: usize = 20;
/// Set numbers in the scene seeds, clear of the main sets' 0-5.
const SEED_SET: [u64; 2] = [100, 101];
/// Marker drawing sizes, pixels (the 6-20 px).
const MARKER_PX: (f64, f64) = (6.0, 20.0);
/// Share of scenes whose RCM is drawn in a corner zone (the outer
/// [`CORNER_ZONE`] of the frame on both axes) rather than anywhere.
const CORNER_SHARE: f64 = 0.4;
const CORNER_ZONE: f64 = 0.15;
/// Placement attempts before a scene is given up.
const PLACEMENTS: usize = 200;
/// Detection timings are the fastest of this many runs on the same frame.
const TIMING_REPEATS: usize = 3;

/// Targets of the issue, degrees.
pub const TARGET_P95_DEG: f64 = 0.01;
pub const TARGET_MAX_DEG: f64 = 0.03;
pub const TARGET_FISHEYE_P95_DEG: f64 = 0.02;

/// The wide-angle camera: 1280×720 and fx = 1066 px, a 62° horizontal field
/// like the Pi camera V2's, the principal point a little off centre as
/// calibrations find it, and a five-term distortion of the size published V2
/// calibrations show (k1 ≈ 0.2, k2 ≈ −0.5, p of 10⁻³): about 10 px at the
/// corners.
pub fn wide() -> colormark::Result<(Intrinsics, Intrinsics)> {
    let plain = Intrinsics::new(1280, 720, 1066.0, 1064.5, 641.2, 357.9)?;
    let d = Distortion::radial_tangential(&[0.2, -0.5, 0.0012, -0.0009, 0.25])?;
    Ok((plain, plain.with_distortion(d)?))
}

/// The fisheye camera: 1280×720 equidistant with fx = 611 px, so the frame's
/// half-width is 60° off the axis (120° across, 69° in the corners), with
/// coefficients of the size fisheye calibrations give.
pub fn fisheye() -> colormark::Result<(Intrinsics, Intrinsics)> {
    let plain = Intrinsics::new(1280, 720, 611.0, 611.0, 640.3, 359.1)?;
    let d = Distortion::fisheye(&[-0.013, 0.021, -0.012, 0.0021])?;
    Ok((plain, plain.with_distortion(d)?))
}

/// What one detection gave.
#[derive(Debug, Clone)]
pub enum Det {
    /// Found within `scenes::CORRECT_PX` of the true RCM pixel: its angle error
    /// (2-D norm of azimuth and elevation errors), degrees, and pixel error.
    Correct {
        angle_deg: f64,
        px: f64,
    },
    Wrong,
    Missed(String),
    Error(String),
    /// Not run (no pinhole twin for a fisheye scene, or the scene failed).
    None,
}

impl Det {
    fn label(&self) -> String {
        match self {
            Det::Correct { .. } => "correct".into(),
            Det::Wrong => "wrong".into(),
            Det::Missed(r) => format!("missed:{r}"),
            Det::Error(e) => format!("error:{e}"),
            Det::None => String::new(),
        }
    }
    fn px(&self) -> Option<f64> {
        match self {
            Det::Correct { px, .. } => Some(*px),
            _ => None,
        }
    }
    fn angle(&self) -> Option<f64> {
        match self {
            Det::Correct { angle_deg, .. } => Some(*angle_deg),
            _ => None,
        }
    }
}

/// One lens scene's results.
pub struct LensOutcome {
    pub set: usize,
    pub index: usize,
    pub marker_px: f64,
    pub corner: bool,
    /// Where the RCM appears, pixels, and its distance from the principal
    /// point over the half-diagonal.
    pub rcm_px: [f64; 2],
    pub radius: f64,
    pub model: Det,
    pub plain: Det,
    pub ignored: Det,
    pub model_ms: f64,
    pub ignored_ms: f64,
    pub error: Option<String>,
}

/// The pose of a scene: the RCM on frame pixel `px` of lens camera `k` at
/// drawing size `m`, through `scenes::pose_for` on the undistorted pixel.
fn pose_at(
    k: &Intrinsics,
    plain: &Intrinsics,
    m: f64,
    px: [f64; 2],
    view: [f64; 3],
) -> Result<Pose, BoxError> {
    let ideal = k
        .undistort_pixel(px)
        .ok_or_else(|| BoxError::from("a pixel beyond the lens model"))?;
    Ok(scenes::pose_for(
        plain, m, ideal, view[0], view[1], view[2],
    )?)
}

/// Every marker of `pattern` inside the frame of `k` by `margin` px.
fn fits(k: &Intrinsics, pose: &Pose, pattern: &Pattern, margin: f64) -> bool {
    let (w, h) = (f64::from(k.width()), f64::from(k.height()));
    pattern.markers().iter().all(|mk| {
        colormark::project(k, pose, mk).is_some_and(|p| {
            p.x >= margin && p.x <= w - 1.0 - margin && p.y >= margin && p.y <= h - 1.0 - margin
        })
    })
}

/// The scene of `seed` through camera `k` with the pose `pose`; the
/// degradations are drawn from `rng` in the same order for every camera.
fn spec(
    k: Intrinsics,
    pose: Pose,
    m: f64,
    rcm: [f64; 2],
    rng: &mut Stream,
) -> Result<SceneSpec, BoxError> {
    let mut s = SceneSpec::flight(m, [639.5, 359.5], 0.0, 0.0, 0.0)?;
    s.intrinsics = k;
    s.pose = pose;
    s.background = Background::Terrain {
        seed: rng.next_u64(),
    };
    s.clutter = Some(Clutter {
        count: rng.int(scenes::CLUTTER_COUNT.0, scenes::CLUTTER_COUNT.1) as usize,
        size_px: (
            scenes::CLUTTER_SIZE_REL.0 * m,
            scenes::CLUTTER_SIZE_REL.1 * m,
        ),
        seed: rng.next_u64(),
        rgb: MARKER_RED,
        // The pattern reaches about 2.4 marker sides from the RCM.
        keep_out: Some((rcm, 3.5 * m + 2.0)),
        large_objects: rng.int(scenes::CLUTTER_LARGE.0, scenes::CLUTTER_LARGE.1) as usize,
    });
    s.lens_blur_sigma_px = rng.range(scenes::LENS_BLUR_PX.0, scenes::LENS_BLUR_PX.1);
    s.noise_sigma = rng.range(scenes::NOISE_SIGMA.0, scenes::NOISE_SIGMA.1);
    s.jpeg_quality = Some(rng.int(scenes::JPEG_Q.0, scenes::JPEG_Q.1) as u8);
    s.gain = rng.range(scenes::GAIN.0, scenes::GAIN.1);
    s.seed = rng.next_u64();
    Ok(s)
}

/// The perturbed pose of the main sets (`scenes::POSE_ERR_DEG`, `POSE_ERR_M`).
fn perturb(pose: &Pose, rng: &mut Stream) -> Result<Pose, BoxError> {
    let axis = Unit::new_normalize(Vector3::from(rng.unit_vector()));
    let angle = rng.range(0.0, scenes::POSE_ERR_DEG);
    let dir = Vector3::from(rng.unit_vector());
    let dist = rng.range(0.0, scenes::POSE_ERR_M);
    let rot = Rotation3::from_axis_angle(&axis, angle.to_radians());
    Ok(Pose::new(
        rot.matrix() * pose.rotation(),
        pose.position() + dir * dist,
    )?)
}

/// Detects `frame` with camera `k` given `pose`, judged against the scene's
/// truth; with `timing`, also the fastest of [`TIMING_REPEATS`] runs, ms.
fn detect(
    k: Intrinsics,
    pattern: &Pattern,
    frame: &Frame,
    pose: &Pose,
    truth: &synth::Truth,
    timing: bool,
) -> (Det, f64) {
    let mut d = match Detector::new(DetectorConfig::new(k, pattern.clone())) {
        Ok(d) => d,
        Err(e) => return (Det::Error(e.to_string()), 0.0),
    };
    let mut best = f64::INFINITY;
    let mut out = d.detect(frame, pose);
    for _ in 0..if timing { TIMING_REPEATS } else { 0 } {
        let t = Instant::now();
        out = d.detect(frame, pose);
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
    }
    let det = match out {
        Ok(Ok(found)) => {
            let px = (found.rcm_px[0] - truth.rcm_px[0]).hypot(found.rcm_px[1] - truth.rcm_px[1]);
            if px <= scenes::CORRECT_PX {
                let angle_deg = (found.azimuth_deg - truth.azimuth_deg)
                    .hypot(found.elevation_deg - truth.elevation_deg);
                Det::Correct { angle_deg, px }
            } else {
                Det::Wrong
            }
        }
        Ok(Err(r)) => Det::Missed(
            format!("{r:?}")
                .split([' ', '{'])
                .next()
                .unwrap_or("")
                .to_string(),
        ),
        Err(e) => Det::Error(e.to_string()),
    };
    (det, if timing { best } else { 0.0 })
}

/// Renders and detects one scene of lens set `set` (0 wide-angle, 1 fisheye).
fn run_one(set: usize, index: usize, seed: u64, pattern: &Pattern) -> LensOutcome {
    let mut out = LensOutcome {
        set,
        index,
        marker_px: 0.0,
        corner: false,
        rcm_px: [0.0; 2],
        radius: 0.0,
        model: Det::None,
        plain: Det::None,
        ignored: Det::None,
        model_ms: 0.0,
        ignored_ms: 0.0,
        error: None,
    };
    if let Err(e) = run_into(&mut out, seed, pattern) {
        out.error = Some(e.to_string());
    }
    out
}

fn run_into(out: &mut LensOutcome, seed: u64, pattern: &Pattern) -> Result<(), BoxError> {
    let (plain, k) = if out.set == 0 { wide()? } else { fisheye()? };
    let mut rng = Stream::new(seed);
    let m = rng.range(MARKER_PX.0, MARKER_PX.1);
    let view = [
        rng.range(-scenes::ROLL_DEG, scenes::ROLL_DEG),
        rng.range(-scenes::TILT_DEG, scenes::TILT_DEG),
        rng.range(0.0, 180.0),
    ];
    out.marker_px = m;
    out.corner = rng.unit() < CORNER_SHARE;
    let (w, h) = (f64::from(k.width()), f64::from(k.height()));
    let margin = 0.75 * m + 1.0;
    let mut placed = None;
    for _ in 0..PLACEMENTS {
        let (u, v) = if out.corner {
            let (a, b) = (rng.range(0.0, CORNER_ZONE), rng.range(0.0, CORNER_ZONE));
            let u = if rng.unit() < 0.5 {
                a * w
            } else {
                w - 1.0 - a * w
            };
            let v = if rng.unit() < 0.5 {
                b * h
            } else {
                h - 1.0 - b * h
            };
            (u, v)
        } else {
            (rng.range(0.0, w - 1.0), rng.range(0.0, h - 1.0))
        };
        let Ok(pose) = pose_at(&k, &plain, m, [u, v], view) else {
            continue;
        };
        if !fits(&k, &pose, pattern, margin) {
            continue;
        }
        // The pinhole twin: the RCM on the same frame pixel.
        let twin = if out.set == 0 {
            let p = scenes::pose_for(&plain, m, [u, v], view[0], view[1], view[2])?;
            if !fits(&plain, &p, pattern, margin) {
                continue;
            }
            Some(p)
        } else {
            None
        };
        placed = Some(([u, v], pose, twin));
        break;
    }
    let (rcm, pose, twin) = placed.ok_or("no placement keeps the pattern in the frame")?;
    out.rcm_px = rcm;
    let half_diag = 0.5 * w.hypot(h);
    out.radius = (rcm[0] - k.cx()).hypot(rcm[1] - k.cy()) / half_diag;

    // The degradations and the pose error, the same draws for both renderings.
    let conditions = rng.next_u64();
    let noisy = perturb(&pose, &mut rng)?;
    let lens_spec = spec(k, pose, m, rcm, &mut Stream::new(conditions))?;
    let scene = synth::render(&lens_spec)?;
    let frame = Frame::from_rgb_image(&scene.image)?;
    let (model, model_ms) = detect(k, pattern, &frame, &noisy, &scene.truth, true);
    let (ignored, ignored_ms) = detect(plain, pattern, &frame, &noisy, &scene.truth, true);
    out.model = model;
    out.ignored = ignored;
    out.model_ms = model_ms;
    out.ignored_ms = ignored_ms;
    if let Some(tp) = twin {
        // The twin's pose error is the same rotation and shift about its pose.
        let rot = noisy.rotation() * pose.rotation().transpose();
        let shift = noisy.position() - pose.position();
        let twin_noisy = Pose::new(rot * tp.rotation(), tp.position() + shift)?;
        let twin_spec = spec(plain, tp, m, rcm, &mut Stream::new(conditions))?;
        let twin_scene = synth::render(&twin_spec)?;
        let twin_frame = Frame::from_rgb_image(&twin_scene.image)?;
        out.plain = detect(
            plain,
            pattern,
            &twin_frame,
            &twin_noisy,
            &twin_scene.truth,
            false,
        )
        .0;
    }
    Ok(())
}

const SET_NAMES: [&str; 2] = [
    "Wide-angle (Pi camera V2-like, 62°)",
    "Fisheye (equidistant, 120°)",
];

/// Runs both lens sets and writes `lenses.csv` and `lenses.md` into `out`.
pub fn run(out: &Path, scenes_per_set: usize, seed: u64) -> Result<Vec<String>, Box<dyn Error>> {
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let jobs: Vec<(usize, usize)> = (0..2)
        .flat_map(|s| (0..scenes_per_set).map(move |i| (s, i)))
        .collect();
    eprintln!(
        "evaluate --lenses: {} scenes into {}",
        jobs.len(),
        out.display()
    );
    let started = Instant::now();
    let outcomes: Vec<LensOutcome> = jobs
        .par_iter()
        .map(|&(s, i)| run_one(s, i, scene_seed(seed, SEED_SET[s], 0, i as u64), &pattern))
        .collect();
    let wall_s = started.elapsed().as_secs_f64();

    let mut csv = csv::Writer::from_path(out.join("lenses.csv"))?;
    csv.write_record([
        "set",
        "index",
        "marker_px",
        "corner",
        "rcm_u",
        "rcm_v",
        "radius",
        "model",
        "model_angle_deg",
        "model_px",
        "plain",
        "plain_angle_deg",
        "ignored",
        "ignored_angle_deg",
        "model_ms",
        "ignored_ms",
        "error",
    ])?;
    let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.6}"));
    for o in &outcomes {
        csv.write_record([
            o.set.to_string(),
            o.index.to_string(),
            format!("{:.3}", o.marker_px),
            o.corner.to_string(),
            format!("{:.3}", o.rcm_px[0]),
            format!("{:.3}", o.rcm_px[1]),
            format!("{:.3}", o.radius),
            o.model.label(),
            num(o.model.angle()),
            num(o.model.px()),
            o.plain.label(),
            num(o.plain.angle()),
            o.ignored.label(),
            num(o.ignored.angle()),
            format!("{:.3}", o.model_ms),
            format!("{:.3}", o.ignored_ms),
            o.error.clone().unwrap_or_default(),
        ])?;
    }
    csv.flush()?;
    let md = report(&outcomes, scenes_per_set, seed, wall_s);
    std::fs::write(out.join("lenses.md"), md)?;
    Ok(vec!["lenses.csv".into(), "lenses.md".into()])
}

/// Count correct, and the angle errors of the correct ones, for one way of
/// detecting.
fn tally<'a>(os: impl Iterator<Item = &'a Det>) -> (usize, usize, usize, Vec<f64>) {
    let (mut correct, mut wrong, mut n) = (0, 0, 0);
    let mut angles = Vec::new();
    for d in os {
        match d {
            Det::None => continue,
            Det::Correct { angle_deg, .. } => {
                correct += 1;
                angles.push(*angle_deg);
            }
            Det::Wrong => wrong += 1,
            _ => {}
        }
        n += 1;
    }
    (n, correct, wrong, angles)
}

/// Percentile `p` (in %) of unsorted data; NaN if empty.
fn pct(v: &[f64], p: f64) -> f64 {
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    stats::percentile(&sorted, p / 100.0)
}

/// Which of a scene's detections a report row shows.
type Pick = fn(&LensOutcome) -> &Det;

fn report(outcomes: &[LensOutcome], per_set: usize, seed: u64, wall_s: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Lens sets\n");
    let _ = writeln!(
        s,
        "{per_set} scenes per set, run seed {seed}, {wall_s:.0} s. Markers {}-{} px, the RCM anywhere \
         in the frame ({:.0} % of scenes in a corner zone, the outer {:.0} % on both axes), roll ±{}°, \
         tilt ±{}°, the main sets' degradations (lens blur, noise, gain, JPEG, clutter) and pose \
         error (≤ {}°, ≤ {} m); detected with the perturbed pose. Angle error: the 2-D norm of the \
         azimuth and elevation errors of correct detections (within {} px of the true RCM).\n",
        MARKER_PX.0,
        MARKER_PX.1,
        CORNER_SHARE * 100.0,
        CORNER_ZONE * 100.0,
        scenes::ROLL_DEG,
        scenes::TILT_DEG,
        scenes::POSE_ERR_DEG,
        scenes::POSE_ERR_M,
        scenes::CORRECT_PX
    );
    for (set, name) in SET_NAMES.iter().enumerate() {
        let os: Vec<&LensOutcome> = outcomes.iter().filter(|o| o.set == set).collect();
        let errors = os.iter().filter(|o| o.error.is_some()).count();
        let _ = writeln!(s, "## {name}\n");
        let target = if set == 0 {
            format!("p95 ≤ {TARGET_P95_DEG}°, max ≤ {TARGET_MAX_DEG}°")
        } else {
            format!("p95 ≤ {TARGET_FISHEYE_P95_DEG}°")
        };
        let _ = writeln!(
            s,
            "Target: {target}. Scenes that could not be drawn: {errors}.\n"
        );
        let _ = writeln!(
            s,
            "| detection | scenes | correct | wrong | angle p50 | p95 | max | corner-zone p95 | corner-zone max |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        let rows: [(&str, Pick); 3] = [
            ("lens frame, with the model", |o| &o.model),
            ("pinhole twin (no distortion)", |o| &o.plain),
            ("lens frame, distortion ignored", |o| &o.ignored),
        ];
        for (label, pick) in rows {
            let (n, correct, wrong, a) = tally(os.iter().map(|o| pick(o)));
            if n == 0 {
                continue;
            }
            let (_, _, _, ac) = tally(os.iter().filter(|o| o.corner).map(|o| pick(o)));
            let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
            let _ = writeln!(
                s,
                "| {label} | {n} | {correct} | {wrong} | {:.4}° | {:.4}° | {:.4}° | {:.4}° | {:.4}° |",
                pct(&a, 50.0),
                pct(&a, 95.0),
                max(&a),
                pct(&ac, 95.0),
                max(&ac)
            );
        }
        let mut m_ms: Vec<f64> = Vec::new();
        let mut i_ms: Vec<f64> = Vec::new();
        for o in os.iter().filter(|o| o.error.is_none() && o.model_ms > 0.0) {
            m_ms.push(o.model_ms);
            i_ms.push(o.ignored_ms);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let _ = writeln!(
            s,
            "\nTime per frame, the same frames (fastest of {TIMING_REPEATS} runs each): with the model \
             median {:.2} ms, mean {:.2} ms; distortion ignored median {:.2} ms, mean {:.2} ms; \
             ratio of the means {:.3}.\n",
            pct(&m_ms, 50.0),
            mean(&m_ms),
            pct(&i_ms, 50.0),
            mean(&i_ms),
            mean(&m_ms) / mean(&i_ms)
        );
        // By distance from the principal point, where the model matters most.
        let _ = writeln!(s, "| radius (of half-diagonal) | scenes | model p95 | model max | ignored p95 | ignored max |");
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for (lo, hi) in [(0.0, 0.33), (0.33, 0.66), (0.66, 1.01)] {
            let band: Vec<&&LensOutcome> = os
                .iter()
                .filter(|o| o.radius >= lo && o.radius < hi)
                .collect();
            let (_, _, _, am) = tally(band.iter().map(|o| &o.model));
            let (_, _, _, ai) = tally(band.iter().map(|o| &o.ignored));
            let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
            let _ = writeln!(
                s,
                "| {lo:.2}-{:.2} | {} | {:.4}° | {:.4}° | {:.3}° | {:.3}° |",
                hi.min(1.0),
                band.len(),
                pct(&am, 95.0),
                max(&am),
                pct(&ai, 95.0),
                max(&ai)
            );
        }
        let _ = writeln!(s);
    }
    // An empty selection has no percentile: say so rather than print NaN.
    s.replace("NaN°", "–")
}
