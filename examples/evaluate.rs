//! Reproduces the paper's Section 5 evaluation (Hirai & Ueba 2025, Figs. 11-17,
//! Table 4) on synthetic flight-like frames from `colormark::synth`, and writes a
//! Markdown report with PNG plots.
//!
//! ```text
//! cargo run --release --example evaluate -- [--quick] [--scenes N] [--seed S]
//!     [--only 1,2,3,4] [--motion-full-frame] [--frames] [--replay SET:POINT:INDEX]
//!     [--lenses] OUT_DIR
//! ```
//!
//! `--photos DIR` runs the real-photograph sets of `evaluate/photos.rs` instead
//! (`photos.md`, `photos.csv`); with `--photo-fixture SET:POINT:INDEX:PATH` it
//! writes one scene as a fixture (a 384×288 window; `--photo-frame` the same
//! spec at the full 1280×720 the evaluation detects on), and with
//! `--photo-bench-frames FRAMES` (no OUT_DIR needed) it writes the fixed
//! selection of full-size frames, with sidecars, that the `photo-frames` bench
//! group times.
//!
//! `--lenses` runs the wide-angle and fisheye lens sets of `evaluate/lenses.rs`
//! instead (`--scenes N` per set, `--quick` a few), into `lenses.md` and
//! `lenses.csv`.
//!
//! `--quick` runs 10 scenes per point instead of 100, `--scenes N` any number;
//! `--only` runs some of the four sets; `--motion-full-frame` renders set 3 at the
//! full 1280×720 instead of a 384×288 window (about 10× slower); `--frames` writes
//! the first frame of every point to `OUT_DIR/frames/`; `--replay` renders one
//! scene (the `set`, `point` and `index` columns of `scenes.csv`), writes its frame
//! to `OUT_DIR/replay_SET_POINT_INDEX.png`, prints the outcome and writes no report.
//!
//! Every scene is drawn from its own seed (a hash of the run seed, the set, the
//! point and the scene index), so a run is reproducible and a `--quick` run is the
//! first scenes of each point of the full run. Scenes are rendered and detected in
//! parallel with rayon. A render or detect error is counted and reported, never a
//! panic. Writes `OUT_DIR/report.md`, `OUT_DIR/*.png` and `OUT_DIR/scenes.csv`.

#[path = "evaluate/lenses.rs"]
mod lenses;
#[path = "evaluate/photos.rs"]
mod photos;
#[path = "evaluate/plot.rs"]
mod plot;
#[path = "evaluate/report.rs"]
mod report;
#[path = "evaluate/rng.rs"]
mod rng;
#[path = "evaluate/scenes.rs"]
mod scenes;
#[path = "evaluate/stats.rs"]
mod stats;

use std::error::Error;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use colormark::Pattern;
use rayon::prelude::*;

use scenes::{Camera, Condition, Hide, Job, Outcome};

/// Scenes per point of a full run, and of a `--quick` run.
const FULL_PER_POINT: usize = 100;
const QUICK_PER_POINT: usize = 10;
/// The clutter-only set gets this many times the per-point count: its target
/// (≥ 99 % not found) needs more scenes to resolve.
const CLUTTER_ONLY_FACTOR: usize = 2;
/// Default run seed.
const RUN_SEED: u64 = 20250216;

/// Marker sizes of set 1, pixels.
const SIZES_PX: [f64; 18] = [
    3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0,
    20.0,
];
/// Motion-blur strengths R of set 3.
const MOTION_R: [f64; 10] = [
    0.0, 0.005, 0.01, 0.0125, 0.015, 0.0175, 0.02, 0.0225, 0.025, 0.03,
];
/// The marker size of sets 2 and 3 (the paper's Section 5.3-5.4), pixels.
const OPERATING_PX: f64 = 15.0;

/// Set identifiers (indices into [`Plan::sets`]).
pub const SET_SIZE: usize = 0;
pub const SET_ACCURACY: usize = 1;
pub const SET_MOTION: usize = 2;
pub const SET_CLUTTER: usize = 3;
pub const SET_HIDE_ONE: usize = 4;
pub const SET_HIDE_RCM: usize = 5;

/// One set: its name and points (a label, an x value for plots, the conditions).
pub struct Set {
    pub name: &'static str,
    pub points: Vec<(String, f64, Condition)>,
    pub per_point: usize,
}

/// Everything the run does.
pub struct Plan {
    pub sets: Vec<Set>,
    pub quick: bool,
    pub seed: u64,
    pub per_point: usize,
    /// Set numbers (1-4) to run; empty for all.
    pub only: Vec<usize>,
    /// Whether each point's first frame is saved under `frames/`.
    pub frames: bool,
}

impl Plan {
    fn new(args: &Args, per_point: usize) -> Self {
        let motion_camera = if args.motion_full_frame {
            Camera::Flight
        } else {
            Camera::FlightWindow
        };
        let set4_px = scenes::SET4_MARKER_PX;
        let set4 = |hide: Hide, heavy: bool| Condition {
            camera: Camera::Flight,
            marker_px: set4_px,
            motion_r: 0.0,
            hide,
            heavy_clutter: heavy,
        };
        let sets = vec![
            Set {
                name: "1. Detection rate vs marker size",
                points: SIZES_PX
                    .iter()
                    .map(|&s| (format!("{s}"), s, Condition::new(Camera::Flight, s)))
                    .collect(),
                per_point,
            },
            Set {
                name: "2. Direction accuracy at 15 px",
                points: vec![
                    (
                        "flight".into(),
                        0.0,
                        Condition::new(Camera::Flight, OPERATING_PX),
                    ),
                    ("pi".into(), 1.0, Condition::new(Camera::PiV2, OPERATING_PX)),
                ],
                per_point,
            },
            Set {
                name: "3. Detection rate vs motion blur",
                points: MOTION_R
                    .iter()
                    .map(|&r| {
                        let mut c = Condition::new(motion_camera, OPERATING_PX);
                        c.motion_r = r;
                        (format!("{r}"), r, c)
                    })
                    .collect(),
                per_point,
            },
            Set {
                name: "4. Clutter only",
                points: vec![("clutter only".into(), 0.0, set4(Hide::All, true))],
                per_point: per_point * CLUTTER_ONLY_FACTOR,
            },
            Set {
                name: "4a. One non-RCM marker hidden",
                points: vec![("one hidden".into(), 0.0, set4(Hide::OneNonRcm, false))],
                per_point,
            },
            Set {
                name: "4b. RCM hidden",
                points: vec![("rcm hidden".into(), 0.0, set4(Hide::Rcm, false))],
                per_point,
            },
        ];
        Self {
            sets,
            quick: args.quick,
            seed: args.seed,
            per_point,
            only: args.only.clone(),
            frames: args.frames,
        }
    }

    /// Whether set index `si` is run (the paper-style set number is 1-4).
    pub fn runs(&self, si: usize) -> bool {
        let number = match si {
            SET_SIZE => 1,
            SET_ACCURACY => 2,
            SET_MOTION => 3,
            _ => 4,
        };
        self.only.is_empty() || self.only.contains(&number)
    }

    fn jobs(&self) -> Vec<Job> {
        let mut jobs = Vec::new();
        for (si, set) in self.sets.iter().enumerate() {
            if !self.runs(si) {
                continue;
            }
            for (pi, (_, _, cond)) in set.points.iter().enumerate() {
                for index in 0..set.per_point {
                    jobs.push(Job {
                        set: si,
                        point: pi,
                        index,
                        seed: rng::scene_seed(self.seed, si as u64, pi as u64, index as u64),
                        cond: *cond,
                    });
                }
            }
        }
        jobs
    }
}

struct Args {
    quick: bool,
    per_point: Option<usize>,
    seed: u64,
    only: Vec<usize>,
    motion_full_frame: bool,
    frames: bool,
    replay: Option<(usize, usize, usize)>,
    /// Run the lens sets (evaluate/lenses.rs) instead of the main ones.
    lenses: bool,
    out: PathBuf,
    /// The real-photograph sets instead: the photographs' directory, the sets
    /// (P1-P7) to run, whether failing frames are written, and one scene to
    /// write as a fixture.
    photos: Option<PathBuf>,
    photo_sets: Vec<usize>,
    photo_frames: bool,
    photo_fixture: Option<String>,
    /// Whether `photo_fixture` is written as the whole frame.
    photo_fixture_full: bool,
    /// Where to write the bench's full-size real-photograph frames.
    photo_bench_frames: Option<PathBuf>,
    /// colormark's recovery budget in the photograph sets (`none`: no limit).
    recovery_budget: u64,
}

const USAGE: &str = "usage: evaluate [--quick] [--scenes N] [--seed S] [--only 1,2,3,4] \
                     [--motion-full-frame] [--frames] [--replay SET:POINT:INDEX] \
                     [--photos DIR [--photo-sets 1,..,7] [--photo-frames] \
                     [--photo-fixture|--photo-frame SET:POINT:INDEX:PATH] [--photo-bench-frames DIR] \
                     [--recovery-budget N|none]] \
                     [--lenses] OUT_DIR";

/// A list of set numbers 1-4 (`--only 1,3`).
fn parse_only(v: &str) -> Result<Vec<usize>, String> {
    let mut only = Vec::new();
    for part in v.split(',') {
        let n: usize = part
            .trim()
            .parse()
            .map_err(|e| format!("--only {v}: {e}"))?;
        if !(1..=4).contains(&n) {
            return Err(format!("--only {v}: sets are numbered 1-4"));
        }
        only.push(n);
    }
    Ok(only)
}

/// `SET:POINT:INDEX` of `--replay`.
fn parse_replay(v: &str) -> Result<(usize, usize, usize), String> {
    let n: Vec<usize> = v
        .split(':')
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|e| format!("--replay {v}: {e}"))?;
    let [set, point, index] = n[..] else {
        return Err(format!("--replay {v}: expected SET:POINT:INDEX"));
    };
    Ok((set, point, index))
}

fn parse_args() -> Result<Args, Box<dyn Error>> {
    use lexopt::prelude::*;
    let mut a = Args {
        quick: false,
        per_point: None,
        seed: RUN_SEED,
        only: Vec::new(),
        motion_full_frame: false,
        frames: false,
        replay: None,
        lenses: false,
        out: PathBuf::new(),
        photos: None,
        photo_sets: Vec::new(),
        photo_frames: false,
        photo_fixture: None,
        photo_fixture_full: false,
        photo_bench_frames: None,
        recovery_budget: colormark::DEFAULT_RECOVERY_BUDGET,
    };
    let mut out = None;
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            Long("quick") => a.quick = true,
            Long("scenes") => {
                let n: usize = parser.value()?.parse()?;
                if n == 0 {
                    return Err("--scenes must be at least 1".into());
                }
                a.per_point = Some(n);
            }
            Long("seed") => a.seed = parser.value()?.parse()?,
            Long("only") => a.only.extend(parse_only(&parser.value()?.string()?)?),
            Long("motion-full-frame") => a.motion_full_frame = true,
            Long("frames") => a.frames = true,
            Long("replay") => a.replay = Some(parse_replay(&parser.value()?.string()?)?),
            Long("lenses") => a.lenses = true,
            Long("photos") => a.photos = Some(PathBuf::from(parser.value()?)),
            Long("photo-sets") => {
                for part in parser.value()?.string()?.split(',') {
                    a.photo_sets.push(part.trim().parse()?);
                }
            }
            Long("photo-frames") => a.photo_frames = true,
            Long("recovery-budget") => {
                a.recovery_budget = match parser.value()?.string()?.as_str() {
                    "none" => u64::MAX,
                    n => n.parse()?,
                }
            }
            Long("photo-fixture") => a.photo_fixture = Some(parser.value()?.string()?),
            Long("photo-frame") => {
                a.photo_fixture = Some(parser.value()?.string()?);
                a.photo_fixture_full = true;
            }
            Long("photo-bench-frames") => a.photo_bench_frames = Some(parser.value()?.into()),
            Short('h') | Long("help") => return Err(USAGE.into()),
            Value(v) if out.is_none() => out = Some(PathBuf::from(v)),
            Value(_) => return Err(format!("more than one OUT_DIR\n{USAGE}").into()),
            _ => return Err(format!("{}\n{USAGE}", arg.unexpected()).into()),
        }
    }
    // Writing the bench frames makes no report, so it needs no OUT_DIR.
    a.out = match (out, &a.photo_bench_frames) {
        (Some(o), _) => o,
        (None, Some(d)) => d.clone(),
        (None, None) => return Err(USAGE.into()),
    };
    Ok(a)
}

/// Renders and detects one scene of the plan, saves its frame and prints the outcome.
fn replay(
    plan: &Plan,
    (set, point, index): (usize, usize, usize),
    pattern: &Pattern,
    out: &std::path::Path,
) -> Result<(), Box<dyn Error>> {
    let s = plan
        .sets
        .get(set)
        .ok_or_else(|| format!("--replay: no set {set} (0-{})", plan.sets.len() - 1))?;
    let (_, _, cond) = s
        .points
        .get(point)
        .ok_or_else(|| format!("--replay: set {set} has no point {point}"))?;
    let job = Job {
        set,
        point,
        index,
        seed: rng::scene_seed(plan.seed, set as u64, point as u64, index as u64),
        cond: *cond,
    };
    let prepared = scenes::prepare(&job, pattern).map_err(|e| e.to_string())?;
    let scene = colormark::synth::render(&prepared.spec)?;
    let path = out.join(format!("replay_{set}_{point}_{index}.png"));
    scene.image.save(&path)?;
    let o = scenes::run(&job, pattern, None);
    println!("{}", path.display());
    println!("truth: {:?}", o.truth);
    println!("perturbed pose: {:?} -> {:?}", o.noisy, o.verdict(&o.noisy));
    println!("true pose: {:?} -> {:?}", o.exact, o.verdict(&o.exact));
    Ok(())
}

/// How the run went, for the report.
pub struct RunInfo {
    pub wall_s: f64,
    /// User + system CPU time of the process, from `/proc/self/stat` (Linux).
    pub cpu_s: Option<f64>,
    /// `/proc/loadavg`'s 1-minute load at the start and the end (Linux).
    pub load: (Option<f64>, Option<f64>),
}

/// User + system CPU seconds of this process so far, if `/proc` has them.
fn cpu_seconds() -> Option<f64> {
    /// Linux reports these times in USER_HZ, 100 on every mainstream platform.
    const TICKS_PER_S: f64 = 100.0;
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields of the line, the 12th and 13th after it.
    let rest = stat.rsplit_once(')')?.1;
    let mut f = rest.split_whitespace().skip(11);
    let utime: f64 = f.next()?.parse().ok()?;
    let stime: f64 = f.next()?.parse().ok()?;
    Some((utime + stime) / TICKS_PER_S)
}

/// The 1-minute load average, if `/proc/loadavg` exists.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = parse_args()?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("{}: cannot create: {e}", args.out.display()))?;
    scenes::self_check().map_err(|e| e.to_string())?;
    let frames_dir = args.out.join("frames");
    if args.frames {
        std::fs::create_dir_all(&frames_dir)
            .map_err(|e| format!("{}: cannot create: {e}", frames_dir.display()))?;
    }
    let frames = args.frames.then_some(frames_dir.as_path());
    if args.lenses {
        let n = args.per_point.unwrap_or(if args.quick {
            lenses::QUICK_SCENES
        } else {
            lenses::FULL_SCENES
        });
        let files = lenses::run(&args.out, n, args.seed)?;
        eprintln!("evaluate --lenses: wrote {}", files.join(", "));
        return Ok(());
    }
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let per_point = args.per_point.unwrap_or(if args.quick {
        QUICK_PER_POINT
    } else {
        FULL_PER_POINT
    });
    if let (Some(dir), Some(spec)) = (&args.photos, &args.photo_fixture) {
        return photos::fixture(dir, spec, args.seed, args.photo_fixture_full);
    }
    if let (Some(dir), Some(frames)) = (&args.photos, &args.photo_bench_frames) {
        return photos::bench_frames(dir, frames, args.seed);
    }
    if let Some(dir) = &args.photos {
        return photos::main(
            dir,
            &args.out,
            per_point,
            args.seed,
            &args.photo_sets,
            args.photo_frames,
            args.recovery_budget,
        );
    }
    let plan = Plan::new(&args, per_point);
    if let Some(which) = args.replay {
        return replay(&plan, which, &pattern, &args.out);
    }
    let jobs = plan.jobs();
    let total = jobs.len();
    eprintln!(
        "evaluate: {total} scenes on {} threads into {}",
        rayon::current_num_threads(),
        args.out.display()
    );

    let load_start = load_average();
    let cpu_start = cpu_seconds();
    let started = Instant::now();
    let done = AtomicUsize::new(0);
    let step = (total / 20).max(1);
    let outcomes: Vec<Outcome> = jobs
        .par_iter()
        .map(|job| {
            let o = scenes::run(job, &pattern, frames);
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            if k.is_multiple_of(step) || k == total {
                eprintln!(
                    "  {k}/{total} scenes, {:.0} s",
                    started.elapsed().as_secs_f64()
                );
            }
            o
        })
        .collect();
    let wall_s = started.elapsed().as_secs_f64();
    let info = RunInfo {
        wall_s,
        cpu_s: cpu_seconds().zip(cpu_start).map(|(b, a)| b - a),
        load: (load_start, load_average()),
    };

    let files = report::write(&plan, &outcomes, &info, &args.out)?;
    eprintln!(
        "evaluate: {total} scenes in {wall_s:.0} s; wrote {}",
        files.join(", ")
    );
    Ok(())
}
