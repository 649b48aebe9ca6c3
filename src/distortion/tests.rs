use super::*;

/// Hand-worked values below are exact decimals or quotients evaluated to 12
/// digits; the formulas' few operations stay within 1e-12 of them.
const HAND: f64 = 1e-12;
/// Round trips distort -> undistort must return the point far below the
/// 1e-4 px the angles need at a focal length of 10^4 px (1e-8 normalised).
const ROUND_TRIP: f64 = 1e-9;

fn close(a: [f64; 2], b: [f64; 2], tol: f64) {
    let d = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    assert!(d <= tol, "{a:?} vs {b:?}: {d:e}");
}

fn model(c: &[f64]) -> Distortion {
    Distortion::radial_tangential(c).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn radial_by_hand() {
    // k1 = −0.1 at (0.5, 0): r² = 0.25, radial = 1 − 0.025 = 0.975.
    close(
        model(&[-0.1, 0.0, 0.0, 0.0]).distort([0.5, 0.0]),
        [0.4875, 0.0],
        HAND,
    );
}

#[test]
fn tangential_by_hand() {
    // p1 = 0.01, p2 = 0.02 at (0.2, 0.1): r² = 0.05;
    // x = 0.2 + 2·0.01·0.2·0.1 + 0.02·(0.05 + 0.08) = 0.2030,
    // y = 0.1 + 0.01·(0.05 + 0.02) + 2·0.02·0.2·0.1 = 0.1015.
    close(
        model(&[0.0, 0.0, 0.01, 0.02]).distort([0.2, 0.1]),
        [0.2030, 0.1015],
        HAND,
    );
}

#[test]
fn five_terms_by_hand() {
    // k1 = 0.1, k2 = −0.2, k3 = 0.4 at (0, 0.5): r² = 0.25,
    // radial = 1 + 0.025 − 0.0125 + 0.00625 = 1.01875.
    close(
        model(&[0.1, -0.2, 0.0, 0.0, 0.4]).distort([0.0, 0.5]),
        [0.0, 0.509375],
        HAND,
    );
}

#[test]
fn rational_by_hand() {
    // k1 = 0.1, k4 = 0.2 at (0.3, 0.4): r² = 0.25, radial = 1.025 / 1.05.
    let r = 1.025 / 1.05;
    close(
        model(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0]).distort([0.3, 0.4]),
        [0.3 * r, 0.4 * r],
        HAND,
    );
}

#[test]
fn fisheye_by_hand() {
    // k1 = 0.1 at (1, 0): θ = π/4, θd = θ(1 + 0.1θ²), on the x axis x'' = θd.
    let d = Distortion::fisheye(&[0.1, 0.0, 0.0, 0.0]).unwrap_or_else(|e| panic!("{e}"));
    let t = std::f64::consts::FRAC_PI_4;
    close(d.distort([1.0, 0.0]), [t * (1.0 + 0.1 * t * t), 0.0], HAND);
    // The ray form agrees and also images a ray 100° off the axis.
    let ray = d
        .distort_ray(1.0, 0.0, 1.0)
        .unwrap_or_else(|| panic!("ray"));
    close(ray, d.distort([1.0, 0.0]), HAND);
    assert!(d.distort_ray(1.0, 0.0, -0.2).is_some());
    assert!(Distortion::None.distort_ray(1.0, 0.0, -0.2).is_none());
}

#[test]
fn all_zero_is_the_pinhole() {
    assert!(model(&[0.0; 5]).is_none());
    assert_eq!(Distortion::None.distort([0.3, -0.2]), [0.3, -0.2]);
    assert_eq!(Distortion::None.undistort([0.3, -0.2]), Some([0.3, -0.2]));
}

/// A grid over the normalised field of a 1280×720 camera of about 62° (Pi
/// camera V2-like: corners at r ≈ 0.7).
fn field(half_w: f64, half_h: f64) -> impl Iterator<Item = [f64; 2]> {
    (0..=20).flat_map(move |i| {
        (0..=12).map(move |j| {
            [
                half_w * (f64::from(i) / 10.0 - 1.0),
                half_h * (f64::from(j) / 6.0 - 1.0),
            ]
        })
    })
}

#[test]
fn pinhole_round_trips() {
    // Coefficients of the size published Pi camera V2 calibrations show, and a
    // rational model of a wide lens.
    for c in [
        &[0.15, -0.35, 0.001, -0.0005, 0.2][..],
        &[0.2, -0.6, 0.0, 0.0],
        &[-0.3, 0.1, 0.0012, -0.0008, -0.02, 0.05, 0.01, 0.0],
    ] {
        let d = model(c);
        for p in field(0.6, 0.34) {
            let back = d
                .undistort(d.distort(p))
                .unwrap_or_else(|| panic!("{c:?} at {p:?}"));
            close(back, p, ROUND_TRIP);
        }
    }
}

#[test]
fn fisheye_round_trips_to_60_degrees() {
    // A 120° fisheye: up to 60° off the axis, tan 60° = 1.73.
    let d =
        Distortion::fisheye(&[-0.013, 0.004, -0.0011, 0.0002]).unwrap_or_else(|e| panic!("{e}"));
    for p in field(1.2, 1.2) {
        let back = d
            .undistort(d.distort(p))
            .unwrap_or_else(|| panic!("at {p:?}"));
        close(back, p, ROUND_TRIP);
    }
    // Rays past 90°: the ray form round trips.
    let ray: [f64; 3] = [0.9, 0.3, -0.3];
    let n = (ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2]).sqrt();
    let img = d
        .distort_ray(ray[0], ray[1], ray[2])
        .unwrap_or_else(|| panic!("img"));
    let back = d.undistort_ray(img).unwrap_or_else(|| panic!("back"));
    for (b, r) in back.iter().zip(ray) {
        assert!((b - r / n).abs() < ROUND_TRIP, "{back:?}");
    }
}

#[test]
fn bad_coefficients_are_errors() {
    for c in [
        &[0.1, 0.2][..],
        &[0.0; 6],
        &[f64::NAN, 0.0, 0.0, 0.0],
        &[2e4, 0.0, 0.0, 0.0],
    ] {
        assert!(matches!(
            Distortion::radial_tangential(c),
            Err(Error::InvalidDistortion {
                field: "distortion",
                ..
            })
        ));
    }
    assert!(Distortion::fisheye(&[0.1; 5]).is_err());
}
