//! Every bad input the API can get yields its error, never a panic.

use colormark::{
    Detector, DetectorConfig, Error, Frame, Gamut, Intrinsics, MatchParams, Pattern, PixelFormat,
    Pose,
};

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
