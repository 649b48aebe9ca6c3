//! Regenerates the shipped fixtures: `cargo run --release --example render -- [OUT_DIR]`.
//!
//! Each scene is written as `NAME.png`, the detector's config `NAME.toml` (the true
//! pose, no noise) and `NAME.truth.toml`.

use std::error::Error;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use colormark::synth::{self, Background, Clutter, SceneSpec};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::ImageEncoder;
use serde::Serialize;

/// Sensor noise of `flight_14px`. Noise is what PNG cannot compress (σ = 2 alone
/// costs 1.3 MB at 1280×720), so only that fixture and `blurred` carry any; the
/// others show quantisation only, to keep all fixtures under 3 MB.
const NOISE_MILD: f64 = 0.2;

/// A fixture: its name, what to draw, and whether the pattern is in it.
struct Fixture {
    name: &'static str,
    spec: SceneSpec,
    found: bool,
}

/// Reorders the markers after the RCM, so that the config does not list them in
/// grid order (the detector must not depend on it).
fn shuffle(spec: &mut SceneSpec) {
    const ORDER: [usize; 8] = [6, 2, 8, 1, 5, 3, 7, 4];
    let Some(rcm) = spec.markers.first().copied() else {
        return;
    };
    let mut out = vec![rcm];
    out.extend(ORDER.iter().filter_map(|&i| spec.markers.get(i).copied()));
    if out.len() == spec.markers.len() {
        spec.markers = out;
    }
}

/// Red distractors of marker size, some of them clear of the pattern.
fn clutter(seed: u64, keep_out: Option<([f64; 2], f64)>) -> Clutter {
    Clutter {
        count: 30,
        size_px: (11.0, 18.0),
        seed,
        rgb: [215, 38, 36],
        keep_out,
        large_objects: 2,
    }
}

fn fixtures() -> Result<Vec<Fixture>, Box<dyn Error>> {
    let mut out = Vec::new();

    let mut s = SceneSpec::flight(14.5, [641.3, 358.6], 0.0, 0.0, 0.0)?;
    s.background = Background::Terrain { seed: 11 };
    s.noise_sigma = NOISE_MILD;
    s.seed = 1;
    out.push(Fixture {
        name: "flight_14px",
        spec: s,
        found: true,
    });

    let mut s = SceneSpec::flight(10.0, [702.4, 331.2], 4.0, 0.0, 0.0)?;
    s.background = Background::Terrain { seed: 12 };
    s.seed = 2;
    out.push(Fixture {
        name: "small_10px",
        spec: s,
        found: true,
    });

    let mut s = SceneSpec::flight(14.5, [620.7, 371.2], 40.0, 0.0, 0.0)?;
    s.background = Background::Terrain { seed: 13 };
    s.seed = 3;
    out.push(Fixture {
        name: "rolled_40deg",
        spec: s,
        found: true,
    });

    let rcm = [655.2, 340.8];
    let mut s = SceneSpec::flight(14.5, rcm, -10.0, 15.0, 60.0)?;
    s.background = Background::Terrain { seed: 14 };
    // 75 px clears the pattern's corner markers (~41 px out, plus half a marker).
    s.clutter = Some(clutter(41, Some((rcm, 75.0))));
    s.seed = 4;
    shuffle(&mut s);
    out.push(Fixture {
        name: "clutter",
        spec: s,
        found: true,
    });

    let mut s = SceneSpec::flight(14.5, [300.0, 500.0], 0.0, 30.0, 20.0)?;
    s.background = Background::Terrain { seed: 15 };
    s.seed = 5;
    shuffle(&mut s);
    out.push(Fixture {
        name: "tilted_30deg",
        spec: s,
        found: true,
    });

    let mut s = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0)?;
    s.background = Background::Terrain { seed: 16 };
    s.clutter = Some(clutter(42, None));
    for m in &mut s.markers {
        m.visible = false;
    }
    s.seed = 6;
    out.push(Fixture {
        name: "no_pattern",
        spec: s,
        found: false,
    });

    let mut s = SceneSpec::flight(12.0, [512.6, 402.1], 10.0, 0.0, 0.0)?;
    s.background = Background::Terrain { seed: 17 };
    s.lens_blur_sigma_px = 0.6;
    s.noise_sigma = 2.0;
    s.seed = 7;
    out.push(Fixture {
        name: "blurred",
        spec: s,
        found: true,
    });

    Ok(out)
}

/// `NAME.toml`: the detector's config file (the format `FileConfig` reads).
#[derive(Serialize)]
struct ConfigFile {
    camera: CameraSection,
    pose: PoseSection,
    pattern: PatternSection,
    color: ColorSection,
}

#[derive(Serialize)]
struct CameraSection {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

#[derive(Serialize)]
struct PoseSection {
    rotation: [[f64; 3]; 3],
    position: [f64; 3],
}

#[derive(Serialize)]
struct PatternSection {
    marker_size: f64,
    markers: Vec<[f64; 3]>,
}

#[derive(Serialize)]
struct ColorSection {
    preset: &'static str,
}

/// `NAME.truth.toml`: what the scene shows (only `found` when it shows no pattern).
#[derive(Serialize)]
struct TruthFile {
    found: bool,
    #[serde(flatten)]
    drawn: Option<DrawnTruth>,
}

#[derive(Serialize)]
struct DrawnTruth {
    rcm_px: [f64; 2],
    azimuth_deg: f64,
    elevation_deg: f64,
    marker_size_px: f64,
    markers_px: Vec<[f64; 2]>,
}

/// The detector's config for a scene: camera, true pose, pattern, colour preset.
fn config_toml(spec: &SceneSpec) -> Result<String, toml::ser::Error> {
    let k = &spec.intrinsics;
    let r = spec.pose.rotation();
    let t = spec.pose.position();
    toml::to_string(&ConfigFile {
        camera: CameraSection {
            width: k.width(),
            height: k.height(),
            fx: k.fx(),
            fy: k.fy(),
            cx: k.cx(),
            cy: k.cy(),
        },
        pose: PoseSection {
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            position: [t.x, t.y, t.z],
        },
        pattern: PatternSection {
            marker_size: spec.marker_size_m,
            markers: spec.markers.iter().map(|m| m.position).collect(),
        },
        color: ColorSection { preset: "red" },
    })
}

fn truth_toml(truth: &synth::Truth, found: bool) -> Result<String, toml::ser::Error> {
    toml::to_string(&TruthFile {
        found,
        drawn: found.then(|| DrawnTruth {
            rcm_px: truth.rcm_px,
            azimuth_deg: truth.azimuth_deg,
            elevation_deg: truth.elevation_deg,
            marker_size_px: truth.marker_size_px,
            markers_px: truth.markers_px.clone(),
        }),
    })
}

fn write_png(path: &Path, img: &image::RgbImage) -> Result<(), Box<dyn Error>> {
    // Best compression and whichever filter packs smallest keep the shipped
    // fixtures small; the filter changes only the file, not the pixels.
    let mut best: Option<Vec<u8>> = None;
    for filter in [
        FilterType::Adaptive,
        FilterType::Paeth,
        FilterType::Avg,
        FilterType::Sub,
    ] {
        let mut bytes = Vec::new();
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Best, filter).write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )?;
        if best.as_ref().is_none_or(|b| bytes.len() < b.len()) {
            best = Some(bytes);
        }
    }
    fs::write(path, best.unwrap_or_default())?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut out = PathBuf::from("fixtures");
    let mut parser = lexopt::Parser::from_env();
    while let Some(arg) = parser.next()? {
        match arg {
            lexopt::Arg::Value(v) => out = v.into(),
            lexopt::Arg::Short('h') | lexopt::Arg::Long("help") => {
                println!("usage: render [OUT_DIR]   (default: fixtures)");
                return Ok(());
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let dir = out.as_path();
    fs::create_dir_all(dir)?;
    for f in fixtures()? {
        let start = Instant::now();
        let scene = synth::render(&f.spec)?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let config = config_toml(&f.spec)?;
        let truth = truth_toml(&scene.truth, f.found)?;
        write_png(&dir.join(format!("{}.png", f.name)), &scene.image)?;
        fs::write(dir.join(format!("{}.toml", f.name)), config)?;
        fs::write(dir.join(format!("{}.truth.toml", f.name)), truth)?;
        let [x, y] = scene.truth.rcm_px;
        println!(
            "{:<14} rendered in {ms:6.1} ms, RCM ({x:.3}, {y:.3}), marker {:.2} px{}",
            f.name,
            scene.truth.marker_size_px,
            if f.found { "" } else { " (not drawn)" }
        );
    }
    Ok(())
}
