use super::coverage::{area, for_each_coverage};
use super::*;

/// Double round-off of clipping and shoelace sums over a few hundred pixels of
/// a ~15 px polygon: each pixel's area is exact to ~1e-15 px².
const INK_TOLERANCE_PX2: f64 = 1e-9;

fn pixel_coverage(poly: &[Pt], width: usize, height: usize) -> Vec<f64> {
    let mut out = vec![0.0; width * height];
    for_each_coverage(poly, width, height, |u, v, c| out[v * width + u] += c);
    out
}

#[test]
fn aligned_square_coverage_is_exact() {
    // Pixel-aligned: covers pixels 3..=5 × 4..=6 fully and nothing else.
    let sq = [[2.5, 3.5], [5.5, 3.5], [5.5, 6.5], [2.5, 6.5]];
    let cov = pixel_coverage(&sq, 10, 10);
    for v in 0..10 {
        for u in 0..10 {
            let want = if (3..=5).contains(&u) && (4..=6).contains(&v) {
                1.0
            } else {
                0.0
            };
            assert_eq!(cov[v * 10 + u], want, "pixel ({u}, {v})");
        }
    }
    assert_eq!(cov.iter().sum::<f64>(), 9.0);
    // Half-pixel aligned: edges cover exactly half, corners a quarter.
    let sq = [[2.0, 2.0], [5.0, 2.0], [5.0, 5.0], [2.0, 5.0]];
    let cov = pixel_coverage(&sq, 10, 10);
    assert_eq!(cov[2 * 10 + 2], 0.25);
    assert_eq!(cov[3 * 10 + 2], 0.5);
    assert_eq!(cov[3 * 10 + 3], 1.0);
    assert_eq!(cov.iter().sum::<f64>(), 9.0);
}

#[test]
fn projected_square_ink_equals_area() {
    let mut spec = SceneSpec::flight(14.5, [40.3, 30.7], 23.0, 35.0, 70.0).unwrap();
    spec.markers.truncate(1);
    let outlines = marker_outlines(&spec).unwrap();
    let poly = &outlines[0].0;
    let cov = pixel_coverage(poly, 1280, 720);
    let ink: f64 = cov.iter().sum();
    let a = area(poly);
    assert!(a > 100.0, "a foreshortened 14.5 px square, area {a}");
    assert!((ink - a).abs() < INK_TOLERANCE_PX2, "ink {ink} vs area {a}");
    assert!(cov.iter().all(|&c| (0.0..=1.0).contains(&c)));
}

#[test]
fn flight_places_rcm_and_sizes_marker() {
    // 1e-6 px: round-off of rotations on a ~2 km pose is ~1e-12 m·fx/depth.
    const PX_TOL: f64 = 1e-6;
    // 1e-3 relative: off-axis the RCM plane is oblique to the image plane by
    // atan(r/fx) ≤ 1.5° for r ≤ 367 px, shortening a side by ≤ 4e-4.
    const SIDE_REL_TOL: f64 = 1e-3;
    for (size, px, roll, tilt, axis) in [
        (14.5, [639.5, 359.5], 0.0, 0.0, 0.0),
        (10.0, [700.25, 300.75], 40.0, 0.0, 0.0),
        (14.5, [300.0, 500.0], -15.0, 30.0, 20.0),
    ] {
        let spec = SceneSpec::flight(size, px, roll, tilt, axis).unwrap();
        let truth = truth(&spec).unwrap();
        assert!(
            (truth.rcm_px[0] - px[0]).abs() < PX_TOL && (truth.rcm_px[1] - px[1]).abs() < PX_TOL
        );
        assert!((truth.marker_size_px - size).abs() < 1e-9 * size);
        if tilt == 0.0 {
            let mut s = spec.clone();
            s.markers.truncate(1);
            let outline = &marker_outlines(&s).unwrap()[0].0;
            for k in 0..4 {
                let (a, b) = (outline[k], outline[(k + 1) % 4]);
                let side = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                assert!(
                    (side / size - 1.0).abs() < SIDE_REL_TOL,
                    "side {side} for {size}"
                );
            }
        }
    }
}

#[test]
fn flight_roll_turns_the_grid() {
    let spec = SceneSpec::flight(14.5, [639.5, 359.5], 40.0, 0.0, 0.0).unwrap();
    let t = truth(&spec).unwrap();
    // Marker at world +x (index 5 in grid order) turns clockwise by 40°.
    let p = t.markers_px[5];
    let angle = (p[1] - t.rcm_px[1]).atan2(p[0] - t.rcm_px[0]).to_degrees();
    assert!((angle - 40.0).abs() < 0.1, "angle {angle}");
    let d = ((p[0] - t.rcm_px[0]).powi(2) + (p[1] - t.rcm_px[1]).powi(2)).sqrt();
    assert!(
        (d - 29.0).abs() < 0.01,
        "pitch {d} px for 4 m at 14.5 px per 2 m"
    );
}

fn red_centroid(img: &RgbImage, bg: f64) -> [f64; 2] {
    let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        let wgt = f64::from(p[0]) - bg;
        sx += wgt * f64::from(x);
        sy += wgt * f64::from(y);
        s += wgt;
    }
    [sx / s, sy / s]
}

#[test]
fn isolated_marker_centroid_matches_truth() {
    // 0.02 px: 8-bit rounding of ~60 edge pixels moves the centroid of a
    // 14 px marker by < 0.01 px; the projected square's area centroid and its
    // projected centre differ by ~(size/depth)² ≈ 1e-6 px.
    const CENTROID_TOL_PX: f64 = 0.02;
    let bg = 40u8;
    for (blur, motion) in [
        (0.0, None),
        (
            1.0,
            Some(MotionBlur {
                length_px: 6.3,
                angle_deg: 30.0,
            }),
        ),
    ] {
        let mut spec = SceneSpec::flight(14.0, [640.37, 360.81], 17.0, 20.0, 45.0).unwrap();
        spec.background = Background::Flat([bg; 3]);
        for m in spec.markers.iter_mut().skip(1) {
            m.visible = false;
        }
        spec.lens_blur_sigma_px = blur;
        spec.motion_blur = motion;
        let scene = render(&spec).unwrap();
        let c = red_centroid(&scene.image, f64::from(bg));
        let t = scene.truth.rcm_px;
        assert!(
            (c[0] - t[0]).abs() < CENTROID_TOL_PX && (c[1] - t[1]).abs() < CENTROID_TOL_PX,
            "centroid {c:?} vs truth {t:?} (blur {blur})"
        );
    }
}

#[test]
fn disc_centroid_and_area() {
    let mut spec = SceneSpec::flight(20.0, [100.6, 80.2], 0.0, 0.0, 0.0).unwrap();
    spec.shape = MarkerShape::Disc;
    spec.markers.truncate(1);
    let poly = &marker_outlines(&spec).unwrap()[0].0;
    // Equal-area 64-gon: the area of a 20 px disc, up to the obliquity of an
    // off-axis view (< 1e-3 relative, see flight_places_rcm_and_sizes_marker).
    let want = std::f64::consts::PI * 100.0;
    assert!((area(poly) / want - 1.0).abs() < 1e-3);
    spec.background = Background::Flat([0; 3]);
    let scene = render(&spec).unwrap();
    let c = red_centroid(&scene.image, 0.0);
    assert!(
        (c[0] - 100.6).abs() < 0.02 && (c[1] - 80.2).abs() < 0.02,
        "{c:?}"
    );
}

#[test]
fn render_is_deterministic_and_seeded() {
    let mut spec = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
    spec.intrinsics = Intrinsics::new(320, 200, 14492.75, 14492.75, 159.5, 99.5).unwrap();
    spec.noise_sigma = 2.0;
    spec.clutter = Some(Clutter {
        count: 20,
        size_px: (8.0, 16.0),
        seed: 5,
        rgb: MARKER_RED,
        keep_out: Some(([159.5, 99.5], 60.0)),
        large_objects: 1,
    });
    let a = render(&spec).unwrap();
    let b = render(&spec).unwrap();
    assert_eq!(a.image, b.image);
    spec.seed = 1;
    assert_ne!(render(&spec).unwrap().image, a.image);
}

fn is_red(p: &image::Rgb<u8>) -> bool {
    let [r, g, b] = p.0.map(f64::from);
    let (mx, mn) = (r.max(g).max(b), r.min(g).min(b));
    if mx <= 0.0 || (mx - mn) / mx < 0.4 {
        return false;
    }
    let d = mx - mn;
    let hue = if mx == r {
        (60.0 * (g - b) / d).rem_euclid(360.0)
    } else if mx == g {
        60.0 * (b - r) / d + 120.0
    } else {
        60.0 * (r - g) / d + 240.0
    };
    !(20.0..340.0).contains(&hue)
}

#[test]
fn terrain_stays_out_of_red_gamut_and_markers_are_in_it() {
    // Real terrain has the odd reddish pixel; a few in 10⁵ are isolated
    // specks the detector must shrug off, not marker-sized blobs.
    const MAX_RED_FRACTION: f64 = 1e-5;
    assert!(is_red(&image::Rgb(MARKER_RED)));
    let mut spec = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
    spec.noise_sigma = 2.0;
    for m in &mut spec.markers {
        m.visible = false;
    }
    for seed in [1, 2, 3] {
        spec.background = Background::Terrain { seed };
        let img = render(&spec).unwrap().image;
        let red = img.pixels().filter(|p| is_red(p)).count();
        let frac = red as f64 / f64::from(img.width() * img.height());
        assert!(
            frac < MAX_RED_FRACTION,
            "seed {seed}: {red} terrain pixels in the red gamut"
        );
    }
    // Clutter is red, inside the keep-out nothing is.
    spec.clutter = Some(Clutter {
        count: 30,
        size_px: (12.0, 17.0),
        seed: 9,
        rgb: MARKER_RED,
        keep_out: Some(([639.5, 359.5], 80.0)),
        large_objects: 2,
    });
    let img = render(&spec).unwrap().image;
    assert!(img.pixels().filter(|p| is_red(p)).count() > 30 * 100);
    for (x, y, p) in img.enumerate_pixels() {
        let d = ((f64::from(x) - 639.5).powi(2) + (f64::from(y) - 359.5).powi(2)).sqrt();
        assert!(
            d >= 79.0 || !is_red(p),
            "red at ({x}, {y}) inside the keep-out"
        );
    }
}

#[test]
fn errors_instead_of_panics() {
    let good = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
    let mut s = good.clone();
    s.markers[0].position = [0.0, 0.0, 1e5];
    assert!(matches!(render(&s), Err(Error::RcmBehindCamera { .. })));
    let mut s = good.clone();
    s.markers[3].position = [0.0, 0.0, 1e5];
    assert!(matches!(
        render(&s),
        Err(Error::MarkerBehindCamera { index: 3, .. })
    ));
    let mut s = good.clone();
    s.markers[2].position[1] = f64::NAN;
    assert!(matches!(render(&s), Err(Error::NonFinite { .. })));
    let mut s = good.clone();
    s.intrinsics = Intrinsics::new(9000, 8000, 1e4, 1e4, 4500.0, 4000.0).unwrap();
    assert!(matches!(render(&s), Err(Error::FrameTooLarge { .. })));
    let mut s = good.clone();
    s.clutter = Some(Clutter {
        count: MAX_CLUTTER + 1,
        size_px: (1.0, 1.0),
        seed: 0,
        rgb: MARKER_RED,
        keep_out: None,
        large_objects: 0,
    });
    assert!(matches!(render(&s), Err(Error::InvalidParameter { .. })));
    let mut s = good.clone();
    s.clutter = Some(Clutter {
        count: 10,
        size_px: (f64::NAN, 3.0),
        seed: 0,
        rgb: MARKER_RED,
        keep_out: Some(([0.0, 0.0], 1e308)),
        large_objects: 0,
    });
    assert!(render(&s).is_err());
    for bad in [f64::NAN, -1.0, 1e9] {
        let mut s = good.clone();
        s.lens_blur_sigma_px = bad;
        assert!(render(&s).is_err());
        let mut s = good.clone();
        s.noise_sigma = bad;
        assert!(render(&s).is_err());
        let mut s = good.clone();
        s.motion_blur = Some(MotionBlur {
            length_px: bad,
            angle_deg: 0.0,
        });
        assert!(render(&s).is_err());
    }
    let mut s = good.clone();
    s.plane_axes = ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
    assert!(render(&s).is_err());
    let mut s = good.clone();
    s.markers.clear();
    assert!(render(&s).is_err());
    let mut s = good.clone();
    s.jpeg_quality = Some(0);
    assert!(render(&s).is_err());
    assert!(SceneSpec::flight(0.0, [0.0, 0.0], 0.0, 0.0, 0.0).is_err());
    assert!(SceneSpec::flight(10.0, [f64::INFINITY, 0.0], 0.0, 0.0, 0.0).is_err());
    assert!(SceneSpec::flight(10.0, [0.0, 0.0], 0.0, 90.0, 0.0).is_err());
}

#[test]
fn jpeg_round_trip_keeps_size() {
    let mut spec = SceneSpec::flight(14.5, [100.0, 100.0], 0.0, 0.0, 0.0).unwrap();
    spec.intrinsics = Intrinsics::new(200, 150, 14492.75, 14492.75, 99.5, 74.5).unwrap();
    spec.jpeg_quality = Some(80);
    let img = render(&spec).unwrap().image;
    assert_eq!(img.dimensions(), (200, 150));
}
