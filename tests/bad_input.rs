//! Every bad input the API can get yields its error, never a panic.

use colormark::{
    Detector, DetectorConfig, Error, Frame, Gamut, Intrinsics, MatchParams, Pattern, PixelFormat,
    Pose,
};
use colormark::{
    MAX_ANGLE_DEG, MAX_FOCAL_LENGTH_MM, MAX_FOCAL_PX, MAX_PIXEL_SIZE_MM, MAX_POSITION_M, MAX_SIDE,
    MIN_FOCAL_LENGTH_MM, MIN_FOCAL_PX, MIN_PIXEL_SIZE_MM,
};
use colormark::{MAX_MARKER_SIZE_M, MAX_PITCH_M, MIN_MARKER_SIZE_M, MIN_PITCH_M};

fn intrinsics() -> Intrinsics {
    Intrinsics::new(64, 48, 500.0, 500.0, 31.5, 23.5).unwrap()
}

fn grid() -> Pattern {
    Pattern::grid3x3(2.0, 4.0).unwrap()
}

fn looking_down() -> Pose {
    Pose::from_rows(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0, 0.0, -500.0],
    )
    .unwrap()
}

#[test]
fn zero_frame_size() {
    let buf = [0u8; 16];
    assert_eq!(
        Frame::rgb8(&buf, 0, 4, 0).unwrap_err(),
        Error::ZeroSize {
            width: 0,
            height: 4
        }
    );
    assert_eq!(
        Frame::rgb8(&buf, 4, 0, 12).unwrap_err(),
        Error::ZeroSize {
            width: 4,
            height: 0
        }
    );
    assert!(matches!(
        Intrinsics::new(0, 10, 1.0, 1.0, 0.0, 0.0),
        Err(Error::ZeroSize { .. })
    ));
}

#[test]
fn mismatched_frame_size() {
    let mut det = Detector::new(DetectorConfig::new(intrinsics(), grid())).unwrap();
    let buf = vec![0u8; 65 * 48 * 3];
    let frame = Frame::rgb8(&buf, 65, 48, 65 * 3).unwrap();
    assert_eq!(
        det.detect(&frame, &looking_down()).unwrap_err(),
        Error::FrameSizeMismatch {
            frame_width: 65,
            frame_height: 48,
            camera_width: 64,
            camera_height: 48
        }
    );
}

#[test]
fn buffer_shorter_than_stride_times_height() {
    let buf = vec![0u8; 64 * 3 * 48 - 1];
    assert_eq!(
        Frame::rgb8(&buf, 64, 48, 64 * 3).unwrap_err(),
        Error::BufferTooShort {
            plane: 0,
            len: 64 * 3 * 48 - 1,
            needed: 64 * 3 * 48
        }
    );
    // A padded stride needs stride × height bytes, not just the pixels.
    let buf = vec![0u8; 200 * 48 - 1];
    assert!(matches!(
        Frame::rgb8(&buf, 64, 48, 200),
        Err(Error::BufferTooShort { needed: 9600, .. })
    ));
    let buf = vec![0u8; 64 * 4 * 48 - 4];
    assert!(matches!(
        Frame::new(&buf, 64, 48, 256, PixelFormat::Rgba8),
        Err(Error::BufferTooShort { .. })
    ));
}

#[test]
fn stride_smaller_than_row() {
    let buf = vec![0u8; 64 * 3 * 48];
    assert_eq!(
        Frame::rgb8(&buf, 64, 48, 64 * 3 - 1).unwrap_err(),
        Error::StrideTooSmall {
            plane: 0,
            stride: 191,
            min: 192
        }
    );
}

#[test]
fn bad_focal_lengths() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            Intrinsics::new(64, 48, bad, 500.0, 31.5, 23.5),
            Err(Error::InvalidIntrinsics { field: "fx", .. })
        ));
        assert!(matches!(
            Intrinsics::new(64, 48, 500.0, bad, 31.5, 23.5),
            Err(Error::InvalidIntrinsics { field: "fy", .. })
        ));
        assert!(matches!(
            Intrinsics::from_sensor(64, 48, bad, 0.001),
            Err(Error::InvalidIntrinsics {
                field: "focal_length_mm",
                ..
            })
        ));
        assert!(matches!(
            Intrinsics::from_sensor(64, 48, 3.0, bad),
            Err(Error::InvalidIntrinsics {
                field: "pixel_size_mm",
                ..
            })
        ));
    }
    assert!(matches!(
        Intrinsics::new(64, 48, 500.0, 500.0, f64::NAN, 23.5),
        Err(Error::NonFinite { field: "cx", .. })
    ));
}

#[test]
fn non_orthonormal_rotation() {
    let scaled = [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Pose::from_rows(scaled, [0.0; 3]),
        Err(Error::InvalidRotation { .. })
    ));
    let sheared = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Pose::from_rows(sheared, [0.0; 3]),
        Err(Error::InvalidRotation { .. })
    ));
    let mirror = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
    assert!(matches!(
        Pose::from_rows(mirror, [0.0; 3]),
        Err(Error::InvalidRotation { .. })
    ));
    let nan = [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Pose::from_rows(nan, [0.0; 3]),
        Err(Error::InvalidRotation { .. })
    ));
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert!(matches!(
        Pose::from_rows(id, [f64::NAN, 0.0, 0.0]),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn fewer_than_three_markers() {
    assert_eq!(
        Pattern::new(&[[0.0; 3], [4.0, 0.0, 0.0]], 2.0).unwrap_err(),
        Error::TooFewMarkers { count: 2, min: 3 }
    );
    assert!(matches!(
        Pattern::new(&[], 2.0),
        Err(Error::TooFewMarkers { count: 0, .. })
    ));
}

#[test]
fn duplicate_marker_positions() {
    let m = [
        [0.0, 0.0, 0.0],
        [4.0, 0.0, 0.0],
        [0.0, 4.0, 0.0],
        [4.0, 0.0, 0.0],
    ];
    assert_eq!(
        Pattern::new(&m, 2.0).unwrap_err(),
        Error::DuplicateMarker {
            first: 1,
            second: 3
        }
    );
}

#[test]
fn rcm_behind_camera() {
    let mut det = Detector::new(DetectorConfig::new(intrinsics(), grid())).unwrap();
    let buf = vec![0u8; 64 * 48 * 3];
    let frame = Frame::rgb8(&buf, 64, 48, 64 * 3).unwrap();
    // Camera at z = +500 looking along +z: the pattern at z = 0 is behind it.
    let behind = Pose::from_rows(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0, 0.0, 500.0],
    )
    .unwrap();
    assert!(matches!(
        det.detect(&frame, &behind),
        Err(Error::RcmBehindCamera { .. })
    ));
}

#[test]
fn empty_or_inverted_gamut() {
    let e = |r: colormark::Result<Gamut>, f: &str| match r {
        Err(Error::InvalidGamut { field, .. }) => assert_eq!(field, f),
        other => panic!("expected an InvalidGamut for {f}, got {other:?}"),
    };
    e(Gamut::new((20.0, 20.0), (0.4, 1.0), (0.25, 1.0)), "hue_deg");
    e(
        Gamut::new((10.0, 20.0), (0.5, 0.5), (0.25, 1.0)),
        "saturation",
    );
    e(
        Gamut::new((10.0, 20.0), (0.9, 0.4), (0.25, 1.0)),
        "saturation",
    );
    e(Gamut::new((10.0, 20.0), (0.4, 1.0), (1.0, 0.25)), "value");
    e(
        Gamut::new((-10.0, 20.0), (0.4, 1.0), (0.25, 1.0)),
        "hue_deg",
    );
}

#[test]
fn bad_matching_parameters() {
    let mut cfg = DetectorConfig::new(intrinsics(), grid());
    cfg.matching = MatchParams::default();
    cfg.matching.gate_fraction = f64::NAN;
    assert!(matches!(
        Detector::new(cfg.clone()),
        Err(Error::InvalidParameter {
            field: "gate_fraction",
            ..
        })
    ));
    cfg.matching = MatchParams::default();
    cfg.matching.max_missing = 8;
    assert!(matches!(
        Detector::new(cfg.clone()),
        Err(Error::InvalidParameter {
            field: "max_missing",
            ..
        })
    ));
    cfg.matching = MatchParams::default();
    cfg.matching.area_ratio = (2.0, 1.0);
    assert!(matches!(
        Detector::new(cfg.clone()),
        Err(Error::InvalidParameter { .. })
    ));
    cfg.matching = MatchParams::default();
    cfg.matching.max_blobs = 0;
    assert!(matches!(
        Detector::new(cfg),
        Err(Error::InvalidParameter {
            field: "max_blobs",
            ..
        })
    ));
}

#[test]
fn empty_frame_is_not_found_with_reason() {
    let mut det = Detector::new(DetectorConfig::new(intrinsics(), grid())).unwrap();
    let buf = vec![90u8; 64 * 48 * 3];
    let frame = Frame::rgb8(&buf, 64, 48, 64 * 3).unwrap();
    assert!(det.detect(&frame, &looking_down()).unwrap().is_err());
}

/// Found by the `fuzz/` target `detect` (inputs, base64, `9gED8TdwG5iE//sO` and
/// `vhqZmZmZmZmZ//3//w==`): a positive but subnormal `fy` was accepted, and
/// `atan((cy − y)/fy)` then rounded to an elevation of exactly 90° in a
/// blur-merged detection. Focal lengths now have a physical range.
#[test]
fn fuzz_subnormal_focal_lengths_are_rejected() {
    for (w, h, fx, fy, cx, cy) in [
        (255, 469, 114.35546875, 1e-300, 127.0, 234.0),
        (205, 332, 179.99267578125, 3.23786e-319, 102.0, 165.5),
    ] {
        assert_eq!(
            Intrinsics::new(w, h, fx, fy, cx, cy).unwrap_err(),
            Error::OutOfRange {
                field: "fy",
                value: fy,
                min: MIN_FOCAL_PX,
                max: MAX_FOCAL_PX
            }
        );
        assert!(matches!(
            Intrinsics::new(w, h, fy, fx, cx, cy),
            Err(Error::OutOfRange { field: "fx", .. })
        ));
    }
}

/// The field an `OutOfRange` error names, or a panic naming what came instead.
fn out_of_range<T: std::fmt::Debug>(r: colormark::Result<T>) -> &'static str {
    match r {
        Err(Error::OutOfRange { field, .. }) => field,
        other => panic!("expected OutOfRange, got {other:?}"),
    }
}

#[test]
fn camera_numbers_outside_their_physical_range() {
    let (w, h) = (64, 48);
    let (fw, fh) = (f64::from(w), f64::from(h));
    let new = |fx, fy, cx, cy| Intrinsics::new(w, h, fx, fy, cx, cy);
    // The bounds themselves are accepted...
    for (fx, cx, cy) in [(MIN_FOCAL_PX, -fw, -fh), (MAX_FOCAL_PX, 2.0 * fw, 2.0 * fh)] {
        new(fx, fx, cx, cy).unwrap();
    }
    // ...and one step beyond each is an error naming the parameter.
    let below = |x: f64| x.next_down();
    let above = |x: f64| x.next_up();
    assert_eq!(
        out_of_range(new(below(MIN_FOCAL_PX), 500.0, 31.5, 23.5)),
        "fx"
    );
    assert_eq!(
        out_of_range(new(above(MAX_FOCAL_PX), 500.0, 31.5, 23.5)),
        "fx"
    );
    assert_eq!(
        out_of_range(new(500.0, below(MIN_FOCAL_PX), 31.5, 23.5)),
        "fy"
    );
    assert_eq!(
        out_of_range(new(500.0, above(MAX_FOCAL_PX), 31.5, 23.5)),
        "fy"
    );
    assert_eq!(out_of_range(new(500.0, 500.0, below(-fw), 23.5)), "cx");
    assert_eq!(out_of_range(new(500.0, 500.0, above(2.0 * fw), 23.5)), "cx");
    assert_eq!(out_of_range(new(500.0, 500.0, 31.5, below(-fh))), "cy");
    assert_eq!(out_of_range(new(500.0, 500.0, 31.5, above(2.0 * fh))), "cy");
    assert!(matches!(
        Intrinsics::new(MAX_SIDE + 1, 48, 500.0, 500.0, 31.5, 23.5),
        Err(Error::FrameTooLarge { .. })
    ));
    let sensor = |f, p| Intrinsics::from_sensor(w, h, f, p);
    sensor(MIN_FOCAL_LENGTH_MM, MIN_PIXEL_SIZE_MM).unwrap();
    assert_eq!(
        out_of_range(sensor(below(MIN_FOCAL_LENGTH_MM), 0.005)),
        "focal_length_mm"
    );
    assert_eq!(
        out_of_range(sensor(above(MAX_FOCAL_LENGTH_MM), 0.005)),
        "focal_length_mm"
    );
    assert_eq!(
        out_of_range(sensor(3.0, below(MIN_PIXEL_SIZE_MM))),
        "pixel_size_mm"
    );
    assert_eq!(
        out_of_range(sensor(3.0, above(MAX_PIXEL_SIZE_MM))),
        "pixel_size_mm"
    );
    // Each in range, but their ratio, the focal length in pixels, is not.
    assert_eq!(
        out_of_range(sensor(MAX_FOCAL_LENGTH_MM, MIN_PIXEL_SIZE_MM)),
        "fx"
    );
    assert_eq!(
        out_of_range(sensor(MIN_FOCAL_LENGTH_MM, MAX_PIXEL_SIZE_MM)),
        "fx"
    );
}

#[test]
fn pose_numbers_outside_their_physical_range() {
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let far = MAX_POSITION_M.next_up();
    Pose::from_rows(id, [MAX_POSITION_M, -MAX_POSITION_M, 0.0]).unwrap();
    for p in [[far, 0.0, 0.0], [0.0, -far, 0.0], [0.0, 0.0, 1e300]] {
        assert_eq!(out_of_range(Pose::from_rows(id, p)), "position");
        assert_eq!(
            out_of_range(Pose::from_euler_deg(0.0, 0.0, 0.0, p)),
            "position"
        );
        assert_eq!(
            out_of_range(Pose::look_at(p, [0.0; 3], [0.0, -1.0, 0.0], 0.0)),
            "position"
        );
        assert_eq!(
            out_of_range(Pose::look_at([0.0, 0.0, -1.0], p, [0.0, -1.0, 0.0], 0.0)),
            "target"
        );
    }
    let big = MAX_ANGLE_DEG.next_up();
    Pose::from_euler_deg(MAX_ANGLE_DEG, -MAX_ANGLE_DEG, MAX_ANGLE_DEG, [0.0; 3]).unwrap();
    assert_eq!(
        out_of_range(Pose::from_euler_deg(big, 0.0, 0.0, [0.0; 3])),
        "psi"
    );
    assert_eq!(
        out_of_range(Pose::from_euler_deg(0.0, -big, 0.0, [0.0; 3])),
        "theta"
    );
    assert_eq!(
        out_of_range(Pose::from_euler_deg(0.0, 0.0, big, [0.0; 3])),
        "phi"
    );
    assert_eq!(
        out_of_range(Pose::look_at(
            [0.0, 0.0, -1.0],
            [0.0; 3],
            [0.0, -1.0, 0.0],
            -big
        )),
        "roll_deg"
    );
}

#[test]
fn pattern_numbers_outside_their_physical_range() {
    let three = |x: f64| [[0.0, 0.0, 0.0], [x, 0.0, 0.0], [0.0, 4.0, 0.0]];
    Pattern::new(&three(MAX_POSITION_M), MIN_MARKER_SIZE_M).unwrap();
    Pattern::new(&three(4.0), MAX_MARKER_SIZE_M).unwrap();
    assert_eq!(
        out_of_range(Pattern::new(&three(MAX_POSITION_M.next_up()), 2.0)),
        "markers"
    );
    assert_eq!(
        out_of_range(Pattern::new(&three(4.0), MIN_MARKER_SIZE_M.next_down())),
        "marker_size"
    );
    assert_eq!(
        out_of_range(Pattern::new(&three(4.0), MAX_MARKER_SIZE_M.next_up())),
        "marker_size"
    );
    Pattern::grid3x3(2.0, MIN_PITCH_M).unwrap();
    Pattern::grid3x3(2.0, MAX_PITCH_M).unwrap();
    for pitch in [MIN_PITCH_M.next_down(), MAX_PITCH_M.next_up(), -4.0, 0.0] {
        assert_eq!(out_of_range(Pattern::grid3x3(2.0, pitch)), "pitch");
    }
    assert!(matches!(
        Pattern::grid3x3(2.0, f64::NAN),
        Err(Error::NonFinite { field: "pitch", .. })
    ));
}
