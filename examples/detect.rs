//! Detects the marker pattern in still images and prints one JSON line per image.
//!
//! ```text
//! cargo run --release --example detect -- [--config FILE.toml] [--overlay DIR] IMAGE...
//! ```
//! Without `--config`, each image uses its sidecar: the same path with `.toml`.
//! Errors (unreadable image, invalid config) print one line on stderr naming the
//! file and the field; the other images are still processed and the exit status
//! is 1. `elapsed_ms` times `Detector::detect` alone, not decoding.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use ab_glyph::FontRef;
use colormark::{Detection, Detector, FileConfig, Frame};
use image::{Rgb, RgbImage};
use imageproc::drawing::{
    draw_cross_mut, draw_hollow_circle_mut, draw_hollow_rect_mut, draw_line_segment_mut,
    draw_text_mut, text_size,
};
use imageproc::rect::Rect;
use serde::Serialize;

#[path = "common/lines.rs"]
mod lines;

const USAGE: &str = "usage: detect [--config FILE.toml] [--overlay DIR] IMAGE...";

struct Args {
    config: Option<PathBuf>,
    overlay: Option<PathBuf>,
    images: Vec<String>,
}

fn parse_args() -> Result<Args, String> {
    use lexopt::prelude::*;
    let mut a = Args {
        config: None,
        overlay: None,
        images: Vec::new(),
    };
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next().map_err(|e| e.to_string())? {
        match arg {
            Long("config") => a.config = Some(parser.value().map_err(|e| e.to_string())?.into()),
            Long("overlay") => a.overlay = Some(parser.value().map_err(|e| e.to_string())?.into()),
            Short('h') | Long("help") => return Err(USAGE.into()),
            Value(v) => a.images.push(v.string().map_err(|e| e.to_string())?),
            _ => return Err(arg.unexpected().to_string()),
        }
    }
    if a.images.is_empty() {
        return Err(USAGE.into());
    }
    Ok(a)
}

/// One output line: the image, then the keys of its outcome.
#[derive(Serialize)]
struct Line<'a> {
    image: &'a str,
    #[serde(flatten)]
    keys: lines::Keys,
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    if let Some(dir) = &args.overlay {
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!(
                "error: {}: cannot create overlay directory: {e}",
                dir.display()
            );
            return ExitCode::from(2);
        }
    }
    let mut detectors: HashMap<PathBuf, Result<(Detector, FileConfig), String>> = HashMap::new();
    let mut failed = false;
    for image in &args.images {
        let cfg_path = args
            .config
            .clone()
            .unwrap_or_else(|| Path::new(image).with_extension("toml"));
        let entry = detectors.entry(cfg_path.clone()).or_insert_with(|| {
            let cfg =
                FileConfig::load(&cfg_path).map_err(|e| format!("{}: {e}", cfg_path.display()))?;
            let det = Detector::new(cfg.detector.clone())
                .map_err(|e| format!("{}: {e}", cfg_path.display()))?;
            Ok((det, cfg))
        });
        let (det, cfg) = match entry {
            Ok(x) => x,
            Err(e) => {
                eprintln!("error: {image}: config {e}");
                failed = true;
                continue;
            }
        };
        let img = match colormark::image_io::open_rgb8(Path::new(image)) {
            Ok(i) => i,
            Err(e) => {
                eprintln!("error: {image}: cannot read image: {e}");
                failed = true;
                continue;
            }
        };
        let frame = match Frame::from_rgb_image(&img) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("error: {image}: {e}");
                failed = true;
                continue;
            }
        };
        let t0 = Instant::now();
        let result = det.detect(&frame, &cfg.pose);
        let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
        let det_ref: &Detector = det;
        match &result {
            Ok(outcome) => {
                let keys = lines::keys(det_ref, &cfg.pose, outcome, elapsed_ms);
                println!("{}", lines::json_line(&Line { image, keys }));
            }
            Err(e) => {
                // A frame of another size than the calibration's: name the file and
                // its keys too, since the size came from there.
                let calibration = match (e, &cfg.calibration) {
                    (colormark::Error::FrameSizeMismatch { .. }, Some(cal)) => format!(
                        ", calibration file {}: `image_width`, `image_height`",
                        cal.display()
                    ),
                    _ => String::new(),
                };
                eprintln!(
                    "error: {image}: {e} (config {}{calibration})",
                    cfg_path.display()
                );
                failed = true;
                continue;
            }
        }
        if let Some(dir) = &args.overlay {
            let detection = result.ok().and_then(Result::ok);
            let out = overlay(&img, det_ref, cfg, detection.as_ref());
            let stem = Path::new(image)
                .file_stem()
                .map_or("image".into(), |s| s.to_string_lossy().into_owned());
            let path = dir.join(format!("{stem}.png"));
            // An overlay directory that holds the PNG itself would replace
            // the user's image with its overlay: refused, the image kept.
            if same_file(Path::new(image), &path) {
                eprintln!(
                    "error: {}: the overlay would overwrite the image itself; give --overlay another directory",
                    path.display()
                );
                failed = true;
                continue;
            }
            if let Err(e) = out.save(&path) {
                eprintln!("error: {}: cannot write overlay: {e}", path.display());
                failed = true;
            }
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// Whether `a` and `b` name one existing file (either missing: no).
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

const YELLOW: Rgb<u8> = Rgb([255, 230, 0]);
const BLUE: Rgb<u8> = Rgb([40, 140, 255]);
const GREEN: Rgb<u8> = Rgb([0, 255, 80]);
const MAGENTA: Rgb<u8> = Rgb([255, 0, 255]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

/// The image with blobs (yellow boxes), the predicted pattern from the pose (blue
/// crosses and edges), matched markers (green circles), the RCM (magenta), and the
/// angles written at the top left.
fn overlay(img: &RgbImage, det: &Detector, cfg: &FileConfig, d: Option<&Detection>) -> RgbImage {
    let mut out = img.clone();
    for b in det.blobs() {
        let [x0, y0, x1, y1] = b.bbox;
        let r = Rect::at(x0 as i32 - 1, y0 as i32 - 1).of_size(x1 - x0 + 3, y1 - y0 + 3);
        draw_hollow_rect_mut(&mut out, r, YELLOW);
    }
    let k = &cfg.detector.intrinsics;
    if let Ok(pred) = cfg.detector.pattern.predict(k, &cfg.pose) {
        if let Some(p0) = pred.first() {
            for p in &pred {
                draw_line_segment_mut(
                    &mut out,
                    (p0.x as f32, p0.y as f32),
                    (p.x as f32, p.y as f32),
                    BLUE,
                );
                draw_cross_mut(&mut out, BLUE, p.x.round() as i32, p.y.round() as i32);
            }
        }
    }
    let text = match d {
        Some(d) => {
            for p in d.markers_px().iter().flatten() {
                draw_hollow_circle_mut(
                    &mut out,
                    (p[0].round() as i32, p[1].round() as i32),
                    12,
                    GREEN,
                );
            }
            let (x, y) = (d.rcm_px[0].round() as i32, d.rcm_px[1].round() as i32);
            for r in [16, 17, 18] {
                draw_hollow_circle_mut(&mut out, (x, y), r, MAGENTA);
            }
            draw_cross_mut(&mut out, MAGENTA, x, y);
            format!("az {:+.5}°  el {:+.5}°", d.azimuth_deg, d.elevation_deg)
        }
        None => "not found".to_string(),
    };
    draw_text(&mut out, 8, 8, &text, WHITE);
    out
}

/// The bundled font (examples/assets, with its licence) for the overlay's text.
static FONT_BYTES: &[u8] = include_bytes!("assets/DejaVuSans.ttf");
/// Text height on the overlay, pixels.
const TEXT_PX: f32 = 24.0;

/// Writes `text` with its top left at (x, y) on a darkened box, so it reads over
/// any background. Writes nothing if the bundled font does not parse.
fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, colour: Rgb<u8>) {
    let Ok(font) = FontRef::try_from_slice(FONT_BYTES) else {
        return;
    };
    let (tw, th) = text_size(TEXT_PX, &font, text);
    let (w, h) = img.dimensions();
    let pad = 4;
    for yy in (y - pad).max(0) as u32..((y + th as i32 + pad).max(0) as u32).min(h) {
        for xx in (x - pad).max(0) as u32..((x + tw as i32 + pad).max(0) as u32).min(w) {
            let p = img.get_pixel_mut(xx, yy);
            p.0 = p.0.map(|c| c / 4);
        }
    }
    draw_text_mut(img, colour, x, y, TEXT_PX, &font, text);
}
