//! Runs `Detector::track` on raw frames read back to back from a file or stdin
//! and prints one JSON line per frame.
//!
//! ```text
//! cargo run --release --example stream -- --config F.toml --format i420|nv12|yuyv|rgb24 \
//!     [--poses POSES.jsonl] [FILE|-]
//! ```
//! Frames have the config's camera size, tightly packed (I420 as
//! `rpicam-vid --codec yuv420 -o -` writes it). Each line is `"frame"` (0-based),
//! `"t"` when the poses file gives one, then the keys of the `detect` CLI without
//! `"image"`; `elapsed_ms` times `track`. The poses file holds one JSON object per
//! frame with the `[pose]` keys or the `[nav]` keys (station and mount default to
//! the config's `[nav]`) and an optional `"t"`; without it the config's pose serves
//! every frame. A stream that ends inside a frame, a poses file shorter than the
//! stream or a bad pose line is an error naming the frame, after every complete
//! frame before it was answered: exit 1. Once a second stderr shows the frames so
//! far, the frame rate and the p50/p99 `track` latency of the last second.

use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use colormark::{Detector, FileConfig, Frame, Pose};
use serde::Serialize;

#[path = "common/lines.rs"]
mod lines;

const USAGE: &str =
    "usage: stream --config F.toml --format i420|nv12|yuyv|rgb24 [--poses POSES.jsonl] [FILE|-]";

/// How often stderr gets the running figures.
const REPORT_EVERY: Duration = Duration::from_secs(1);

#[derive(Clone, Copy, PartialEq)]
enum Format {
    I420,
    Nv12,
    Yuyv,
    Rgb24,
}

impl Format {
    fn parse(s: &str) -> Result<Self, String> {
        match s {
            "i420" => Ok(Self::I420),
            "nv12" => Ok(Self::Nv12),
            "yuyv" => Ok(Self::Yuyv),
            "rgb24" => Ok(Self::Rgb24),
            _ => Err(format!("unknown --format `{s}`\n{USAGE}")),
        }
    }

    /// Bytes of one tightly packed frame.
    fn frame_bytes(self, w: usize, h: usize) -> usize {
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        match self {
            Self::I420 | Self::Nv12 => w * h + 2 * cw * ch,
            Self::Yuyv => 4 * cw * h,
            Self::Rgb24 => 3 * w * h,
        }
    }

    fn frame(self, buf: &[u8], w: u32, h: u32) -> colormark::Result<Frame<'_>> {
        let (wu, hu) = (w as usize, h as usize);
        let (cw, ch) = (wu.div_ceil(2), hu.div_ceil(2));
        let (y, chroma) = buf.split_at((wu * hu).min(buf.len()));
        match self {
            Self::I420 => {
                let (u, v) = chroma.split_at((cw * ch).min(chroma.len()));
                Frame::i420(y, wu, u, v, cw, w, h)
            }
            Self::Nv12 => Frame::nv12(y, wu, chroma, 2 * cw, w, h),
            Self::Yuyv => Frame::yuyv(buf, 4 * cw, w, h),
            Self::Rgb24 => Frame::rgb8(buf, w, h, 3 * wu),
        }
    }
}

struct Args {
    config: PathBuf,
    format: Format,
    poses: Option<PathBuf>,
    input: Option<PathBuf>,
}

fn parse_args() -> Result<Args, String> {
    use lexopt::prelude::*;
    let (mut config, mut format, mut poses, mut input) = (None, None, None, None);
    let mut parser = lexopt::Parser::from_env();
    let text = |e: lexopt::Error| e.to_string();
    while let Some(arg) = parser.next().map_err(text)? {
        match arg {
            Long("config") => config = Some(PathBuf::from(parser.value().map_err(text)?)),
            Long("poses") => poses = Some(PathBuf::from(parser.value().map_err(text)?)),
            Long("format") => {
                format = Some(Format::parse(
                    &parser.value().map_err(text)?.string().map_err(text)?,
                )?)
            }
            Short('h') | Long("help") => return Err(USAGE.into()),
            Value(v) if input.is_none() => {
                input = (v != "-").then(|| PathBuf::from(v));
            }
            _ => return Err(format!("{}\n{USAGE}", arg.unexpected())),
        }
    }
    Ok(Args {
        config: config.ok_or(format!("--config is required\n{USAGE}"))?,
        format: format.ok_or(format!("--format is required\n{USAGE}"))?,
        poses,
        input,
    })
}

/// One output line: the frame's index, its time when given, then the keys of
/// its outcome.
#[derive(Serialize)]
struct Line {
    frame: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    t: Option<f64>,
    #[serde(flatten)]
    keys: lines::Keys,
}

/// Fills `buf` from `r` as far as the input goes: the bytes read, fewer than
/// `buf.len()` only at its end.
fn read_frame(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// The poses file, one record per frame.
struct Poses {
    reader: BufReader<File>,
    line: String,
    line_no: usize,
}

impl Poses {
    /// Frame `frame`'s pose and time, or an error naming the frame and the line.
    fn next(&mut self, cfg: &FileConfig, frame: u64) -> Result<(Pose, Option<f64>), String> {
        self.line.clear();
        self.line_no += 1;
        let n = self
            .reader
            .read_line(&mut self.line)
            .map_err(|e| format!("frame {frame}: poses file line {}: {e}", self.line_no))?;
        if n == 0 {
            return Err(format!(
                "frame {frame}: the poses file ends after {} lines, before this frame's pose",
                self.line_no - 1
            ));
        }
        let at = |e: &dyn std::fmt::Display| {
            format!("frame {frame}: poses file line {}: {e}", self.line_no)
        };
        let mut v: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(&self.line).map_err(|e| at(&e))?;
        let t = match v.remove("t") {
            None => None,
            Some(t) => Some(t.as_f64().ok_or_else(|| at(&"`t` must be a number"))?),
        };
        let pose = cfg
            .pose_from_record(serde_json::Value::Object(v))
            .map_err(|e| at(&e))?;
        Ok((pose, t))
    }
}

/// Latencies since the last report, and the running totals.
struct Stats {
    start: Instant,
    last: Instant,
    frames: u64,
    frames_at_last: u64,
    window_ms: Vec<f64>,
}

impl Stats {
    fn record(&mut self, ms: f64) {
        self.frames += 1;
        self.window_ms.push(ms);
        if self.last.elapsed() >= REPORT_EVERY {
            self.report();
        }
    }

    fn report(&mut self) {
        let now = Instant::now();
        let secs = now.duration_since(self.last).as_secs_f64();
        let fps = (self.frames - self.frames_at_last) as f64 / secs.max(1e-9);
        self.window_ms.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            let n = self.window_ms.len();
            if n == 0 {
                return f64::NAN;
            }
            self.window_ms[((p * n as f64).ceil() as usize).clamp(1, n) - 1]
        };
        eprintln!(
            "stream: {} frames, {fps:.1} fps, track p50 {:.3} ms, p99 {:.3} ms",
            self.frames,
            pct(0.50),
            pct(0.99)
        );
        self.window_ms.clear();
        self.last = now;
        self.frames_at_last = self.frames;
    }
}

fn run(args: &Args) -> Result<(), String> {
    let cfg =
        FileConfig::load(&args.config).map_err(|e| format!("{}: {e}", args.config.display()))?;
    let mut det = Detector::new(cfg.detector.clone())
        .map_err(|e| format!("{}: {e}", args.config.display()))?;
    let k = cfg.detector.intrinsics;
    let (w, h) = (k.width(), k.height());
    let mut buf = vec![0u8; args.format.frame_bytes(w as usize, h as usize)];
    let mut input: Box<dyn Read> = match &args.input {
        Some(p) => Box::new(File::open(p).map_err(|e| format!("{}: {e}", p.display()))?),
        None => Box::new(io::stdin().lock()),
    };
    let mut poses = match &args.poses {
        Some(p) => Some(Poses {
            reader: BufReader::new(File::open(p).map_err(|e| format!("{}: {e}", p.display()))?),
            line: String::new(),
            line_no: 0,
        }),
        None => None,
    };
    let mut out = io::stdout().lock();
    let now = Instant::now();
    let mut stats = Stats {
        start: now,
        last: now,
        frames: 0,
        frames_at_last: 0,
        window_ms: Vec::with_capacity(4096),
    };
    let mut failed = None;
    for frame in 0u64.. {
        let got = read_frame(&mut input, &mut buf).map_err(|e| format!("frame {frame}: {e}"))?;
        if got == 0 {
            break;
        }
        if got < buf.len() {
            return Err(format!(
                "frame {frame}: the stream ends inside it ({got} of {} bytes)",
                buf.len()
            ));
        }
        let (pose, t) = match poses.as_mut() {
            Some(p) => p.next(&cfg, frame)?,
            None => (cfg.pose, None),
        };
        let f = args
            .format
            .frame(&buf, w, h)
            .map_err(|e| format!("frame {frame}: {e}"))?;
        let t0 = Instant::now();
        let result = det.track(&f, &pose);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        match result {
            Ok(outcome) => {
                let keys = lines::keys(&det, &pose, &outcome, ms);
                let line = lines::json_line(&Line { frame, t, keys });
                writeln!(out, "{line}").map_err(|e| format!("stdout: {e}"))?;
                stats.record(ms);
            }
            // An unusable pose spoils its frame only: say so and go on.
            Err(e) => {
                eprintln!("error: frame {frame}: {e}");
                failed = Some(e);
            }
        }
    }
    out.flush().map_err(|e| format!("stdout: {e}"))?;
    let total = stats.start.elapsed().as_secs_f64();
    eprintln!(
        "stream: done, {} frames in {total:.1} s ({:.1} fps)",
        stats.frames,
        stats.frames as f64 / total.max(1e-9)
    );
    match failed {
        Some(e) => Err(format!("some frames could not be used (the last: {e})")),
        None => Ok(()),
    }
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
