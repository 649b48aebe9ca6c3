//! Criterion benches of the whole `detect` and of each stage, on frames rendered by
//! the crate's own renderer: the flight camera, 14.5 px markers, terrain with red
//! clutter, sensor noise. The 1280×720 frames are also written to
//! `target/bench-frames/<name>/` (eight copies each) so that
//! `../shared/tools/opencv_pipeline_speed.py` (or any OpenCV pipeline) can be timed
//! on the very same pixels. The `photos` group times `detect` on the six
//! real-photograph fixtures (`fixtures/photo_*`, shipped, so no download). The
//! `photo-frames` group times `detect` (and `track` after each found frame) on
//! the full-size real-photograph frames `evaluate --photo-bench-frames` writes
//! to `target/photo-frames/`, and is skipped when they are not there.

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Intrinsics, Pattern, Pose};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};

fn scene(
    seed: u64,
    clutter: usize,
    size: (f64, f64),
    visible: bool,
) -> (SceneSpec, image::RgbImage) {
    let mut spec = SceneSpec::flight(14.5, [700.0, 330.0], 20.0, 15.0, 30.0).expect("scene");
    spec.background = Background::Terrain { seed };
    spec.clutter = Some(Clutter {
        count: clutter,
        size_px: size,
        seed: seed + 1,
        rgb: MARKER_RED,
        keep_out: Some(([700.0, 330.0], 70.0)),
        large_objects: 2,
    });
    spec.markers.iter_mut().for_each(|m| m.visible = visible);
    spec.noise_sigma = 2.0;
    spec.seed = seed;
    let img = render(&spec).expect("render").image;
    (spec, img)
}

fn detector(k: Intrinsics, threads: usize) -> Detector {
    let mut cfg = DetectorConfig::new(k, Pattern::grid3x3(2.0, 4.0).expect("pattern"));
    cfg.threads = threads;
    cfg.matching.max_blobs = 200_000;
    Detector::new(cfg).expect("detector")
}

/// How long `f` takes, once: the side-by-side benches time two frames in turn
/// with it in every iteration.
fn timed(f: impl FnOnce()) -> Duration {
    let t0 = Instant::now();
    f();
    t0.elapsed()
}

fn bench_detect(
    g: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    name: &str,
    det: &mut Detector,
    img: &image::RgbImage,
    pose: &Pose,
) {
    let frame = Frame::from_rgb_image(img).expect("frame");
    g.bench_function(name, |b| {
        b.iter(|| black_box(det.detect(black_box(&frame), pose)))
    });
}

fn benches(c: &mut Criterion) {
    let (spec, img) = scene(11, 30, (8.0, 20.0), true);
    let (_, empty) = scene(21, 30, (8.0, 20.0), false);
    let (_, busy) = scene(31, 10_000, (1.5, 5.0), true);
    // One folder a frame, so an OpenCV timing of a folder times that frame alone.
    for (name, im) in [
        ("flight", &img),
        ("no_pattern", &empty),
        ("clutter10k", &busy),
    ] {
        let dir = std::path::Path::new("target/bench-frames").join(name);
        if std::fs::create_dir_all(&dir).is_ok() {
            let first = dir.join(format!("{name}.png"));
            if im.save(&first).is_ok() {
                // The OpenCV script times each frame five times; eight copies give
                // its median forty timings.
                for i in 1..8 {
                    let _ = std::fs::copy(&first, dir.join(format!("{name}_{i}.png")));
                }
            }
        }
    }
    let k = spec.intrinsics;
    let mut one = detector(k, 1);
    let mut two = detector(k, 2);
    let frame = Frame::from_rgb_image(&img).expect("frame");
    assert!(
        one.detect(&frame, &spec.pose).expect("detect").is_ok(),
        "bench scene must be found"
    );
    let busy_frame = Frame::from_rgb_image(&busy).expect("frame");
    assert!(
        one.detect(&busy_frame, &spec.pose).expect("detect").is_ok(),
        "busy scene must be found"
    );
    eprintln!("clutter10k frame: {} blobs", one.blobs().len());

    let mut g = c.benchmark_group("1280x720");
    bench_detect(&mut g, "detect/1-thread", &mut one, &img, &spec.pose);
    bench_detect(&mut g, "detect/2-threads", &mut two, &img, &spec.pose);
    bench_detect(
        &mut g,
        "detect-no-pattern/1-thread",
        &mut one,
        &empty,
        &spec.pose,
    );
    bench_detect(
        &mut g,
        "detect-10k-blobs/1-thread",
        &mut one,
        &busy,
        &spec.pose,
    );
    // The 10,000-blob frame's extra cost, measured side by side: each iteration
    // times the busy frame and the clean frame in turn and counts the difference,
    // so that a machine that slows down between two benches does not move it.
    for (name, det) in [("1-thread", &mut one), ("2-threads", &mut two)] {
        g.bench_function(format!("detect-10k-blobs-minus-clean/{name}"), |b| {
            b.iter_custom(|iters| {
                let mut extra = Duration::ZERO;
                for _ in 0..iters {
                    let busy = timed(|| {
                        black_box(det.detect(black_box(&busy_frame), &spec.pose)).ok();
                    });
                    let clean = timed(|| {
                        black_box(det.detect(black_box(&frame), &spec.pose)).ok();
                    });
                    extra += busy.saturating_sub(clean);
                }
                extra
            })
        });
    }
    // The same frame from memory rather than cache, as a camera delivers it: twelve
    // copies (33 MB, more than this machine's L3) detected in turn.
    let copies: Vec<image::RgbImage> = (0..12).map(|_| img.clone()).collect();
    let frames: Vec<Frame> = copies
        .iter()
        .map(|c| Frame::from_rgb_image(c).expect("frame"))
        .collect();
    let mut next = 0usize;
    g.bench_function("detect-from-memory/1-thread", |b| {
        b.iter(|| {
            next = (next + 1) % frames.len();
            black_box(one.detect(black_box(&frames[next]), &spec.pose))
        })
    });
    let _ = one.detect(&frame, &spec.pose).expect("detect");
    assert!(
        one.track(&frame, &spec.pose).expect("track").is_ok() && one.window_hit(),
        "tracking must hit"
    );
    g.bench_function("track-hit/1-thread", |b| {
        b.iter(|| black_box(one.track(black_box(&frame), &spec.pose)))
    });
    g.bench_function("stage/classify+equalise", |b| {
        b.iter(|| black_box(one.pass(black_box(&frame), &spec.pose).map(|p| p.is_ok())))
    });
    let mut pass = one
        .pass(&frame, &spec.pose)
        .expect("pass")
        .expect("pixels in range");
    g.bench_function("stage/label", |b| b.iter(|| black_box(pass.label())));
    pass.label().expect("label");
    g.bench_function("stage/match+refine", |b| {
        b.iter(|| black_box(pass.locate()))
    });
    g.finish();

    adversarial(c, k, &spec.pose);

    // 3840×2160: the same camera model with 3× the pixels a side; the pattern keeps
    // its pixel size, so only the per-pixel work grows.
    let k4 = Intrinsics::new(3840, 2160, k.fx(), k.fy(), 1919.5, 1079.5).expect("4k camera");
    let mut spec4 = spec.clone();
    spec4.intrinsics = k4;
    let img4 = render(&spec4).expect("render 4k").image;
    let mut det4 = detector(k4, 1);
    let f4 = Frame::from_rgb_image(&img4).expect("frame");
    assert!(
        det4.detect(&f4, &spec4.pose).expect("detect").is_ok(),
        "4K scene must be found"
    );
    let mut g = c.benchmark_group("3840x2160");
    bench_detect(&mut g, "detect/1-thread", &mut det4, &img4, &spec4.pose);
    // The scaling ratio measured side by side: each iteration times one
    // 3840×2160 frame and one 1280×720 frame in turn (so the large frame mostly
    // pushes the small one out of cache, as a camera's new frames arrive from
    // memory, and a machine that slows down slows both) and adds up their ratio
    // as milliseconds: the reported time in ms is the ratio.
    g.bench_function("ratio-to-1280x720-side-by-side", |b| {
        b.iter_custom(|iters| {
            let mut sum = 0.0;
            for _ in 0..iters {
                let large = timed(|| {
                    black_box(det4.detect(black_box(&f4), &spec4.pose)).ok();
                });
                let small = timed(|| {
                    black_box(one.detect(black_box(&frame), &spec.pose)).ok();
                });
                sum += large.as_secs_f64() / small.as_secs_f64().max(1e-9);
            }
            Duration::from_secs_f64(sum * 1e-3)
        })
    });
    g.finish();
}

/// `detect` on the real-photograph fixtures, one thread, each with its sidecar's
/// camera and (perturbed) pose: the frames where the first match fails and the
/// recovery retries run (found or not) are the ones the time budget is about.
fn photo_benches(c: &mut Criterion) {
    let mut paths: Vec<_> = std::fs::read_dir("fixtures")
        .expect("fixtures")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "png")
                && p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("photo_"))
        })
        .collect();
    paths.sort();
    let mut g = c.benchmark_group("photos");
    g.measurement_time(Duration::from_secs(2));
    g.warm_up_time(Duration::from_millis(500));
    for path in paths {
        let img = colormark::image_io::open_rgb8(&path).expect("fixture image");
        let cfg =
            colormark::FileConfig::load(&path.with_extension("toml")).expect("fixture sidecar");
        let mut det = Detector::new(cfg.detector.with_threads(1)).expect("detector");
        let frame = Frame::from_rgb_image(&img).expect("frame");
        let found = det.detect(&frame, &cfg.pose).expect("detect").is_ok();
        let name = path.file_stem().map(|n| n.to_string_lossy().into_owned());
        let label = format!(
            "{}/{}",
            name.unwrap_or_default(),
            if found { "found" } else { "not-found" }
        );
        g.bench_function(label, |b| {
            b.iter(|| black_box(det.detect(black_box(&frame), &cfg.pose)))
        });
    }
    g.finish();
}

/// Where the evaluation writes the full-size real-photograph frames, and how.
const PHOTO_FRAMES: &str = "target/photo-frames";
const PHOTO_FRAMES_HOW: &str = "scripts/fetch-photos.sh target/photos, then \
    cargo run --release --example evaluate -- --photos target/photos \
    --photo-bench-frames target/photo-frames";

/// `detect` on every full-size 1280×720 real-photograph frame the evaluation
/// wrote to [`PHOTO_FRAMES`] (found and not found; the frame budget of one thread
/// is about both), and `track` on the identical frame and pose after each found
/// one. Short measurements: forty frames stay well under two minutes.
fn photo_frame_benches(c: &mut Criterion) {
    let Ok(dir) = std::fs::read_dir(PHOTO_FRAMES) else {
        eprintln!("photo-frames: no {PHOTO_FRAMES}, skipped (make it with: {PHOTO_FRAMES_HOW})");
        return;
    };
    let mut paths: Vec<_> = dir
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    let mut g = c.benchmark_group("photo-frames");
    g.measurement_time(Duration::from_secs(1));
    g.warm_up_time(Duration::from_millis(300));
    g.sample_size(20);
    for path in paths {
        let img = colormark::image_io::open_rgb8(&path).expect("frame image");
        let cfg = colormark::FileConfig::load(&path.with_extension("toml")).expect("frame sidecar");
        let mut det = Detector::new(cfg.detector.with_threads(1)).expect("detector");
        let frame = Frame::from_rgb_image(&img).expect("frame");
        let found = det.detect(&frame, &cfg.pose).expect("detect").is_ok();
        let name = path
            .file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let what = if found { "found" } else { "not-found" };
        g.bench_function(format!("{name}/{what}"), |b| {
            b.iter(|| black_box(det.detect(black_box(&frame), &cfg.pose)))
        });
        if found {
            // The last detect found the pattern: the next frame, identical, should
            // be found in the window.
            let _ = det.detect(&frame, &cfg.pose).expect("detect");
            let _ = det.track(&frame, &cfg.pose).expect("track");
            if !det.window_hit() {
                println!(
                    "photo-frames: {name}: track missed its window (full-frame fallback timed)"
                );
            }
            g.bench_function(format!("{name}/track"), |b| {
                b.iter(|| black_box(det.track(black_box(&frame), &cfg.pose)))
            });
        }
    }
    g.finish();
}

/// Adversarial 1280×720 frames, for their cost against the clean frame of `benches`:
/// every pixel red; colour noise; a one-pixel red dot on every second pixel of
/// every second row (230,400 blobs, past the default blob limit).
fn adversarial(c: &mut Criterion, k: Intrinsics, pose: &Pose) {
    let (w, h) = (1280u32, 720u32);
    let all_red: Vec<u8> = MARKER_RED
        .iter()
        .copied()
        .cycle()
        .take((w * h * 3) as usize)
        .collect();
    let mut noise = vec![0u8; (w * h * 3) as usize];
    let mut x = 0x5EEDu64;
    for b in noise.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = (x >> 24) as u8;
    }
    let mut dots = vec![0u8; (w * h * 3) as usize];
    for y in (0..h as usize).step_by(2) {
        for x in (0..w as usize).step_by(2) {
            dots[(y * w as usize + x) * 3] = 255;
        }
    }
    let mut cfg = DetectorConfig::new(k, Pattern::grid3x3(2.0, 4.0).expect("pattern"));
    cfg.threads = 1;
    let mut adv = Detector::new(cfg).expect("detector");
    let mut g = c.benchmark_group("adversarial-1280x720");
    g.sample_size(20);
    for (name, buf) in [
        ("all-red", &all_red),
        ("colour-noise", &noise),
        ("dot-grid", &dots),
    ] {
        let f = Frame::rgb8(buf, w, h, w as usize * 3).expect("frame");
        g.bench_function(name, |b| {
            b.iter(|| black_box(adv.detect(black_box(&f), pose)))
        });
    }
    g.finish();
}

criterion_group!(detect, benches);
criterion_group!(photos, photo_benches);
criterion_group!(photo_frames, photo_frame_benches);
criterion_main!(detect, photos, photo_frames);
