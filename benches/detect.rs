//! Criterion benches of the whole `detect` and of each stage, on frames rendered by
//! the crate's own renderer: the flight camera, 14.5 px markers, terrain with red
//! clutter, mild noise.

use colormark::synth::{render, Background, Clutter, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Pattern};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn flight_scene() -> (SceneSpec, image::RgbImage) {
    let mut spec = SceneSpec::flight(14.5, [700.0, 330.0], 20.0, 15.0, 30.0).expect("scene");
    spec.background = Background::Terrain { seed: 11 };
    spec.clutter = Some(Clutter {
        count: 30,
        size_px: (8.0, 20.0),
        seed: 12,
        rgb: MARKER_RED,
        keep_out: Some(([700.0, 330.0], 70.0)),
        large_objects: 2,
    });
    spec.noise_sigma = 2.0;
    let scene = render(&spec).expect("render");
    (spec, scene.image)
}

fn benches(c: &mut Criterion) {
    let (spec, img) = flight_scene();
    let frame = Frame::from_rgb_image(&img).expect("frame");
    let cfg = DetectorConfig::new(
        spec.intrinsics,
        Pattern::grid3x3(2.0, 4.0).expect("pattern"),
    );
    let mut det = Detector::new(cfg).expect("detector");
    assert!(
        det.detect(&frame, &spec.pose).expect("detect").is_some(),
        "bench scene must be found"
    );

    let mut g = c.benchmark_group("1280x720");
    g.bench_function("detect", |b| {
        b.iter(|| black_box(det.detect(black_box(&frame), &spec.pose)))
    });
    g.bench_function("stage/classify+equalise", |b| {
        b.iter(|| black_box(det.classify(black_box(&frame))))
    });
    det.classify(&frame).expect("classify");
    g.bench_function("stage/label", |b| b.iter(|| black_box(det.label())));
    det.label();
    g.bench_function("stage/match", |b| {
        b.iter(|| black_box(det.match_pattern(&frame, &spec.pose)))
    });
    g.finish();
}

criterion_group!(detect, benches);
criterion_main!(detect);
