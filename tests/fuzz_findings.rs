//! One test per input the fuzz targets found (see docs/robustness.md), rebuilt
//! as a plain scene so that it runs without a nightly toolchain.

use colormark::{Detector, DetectorConfig, Frame, Intrinsics, NotFound, Pattern, Pose};

/// Side of the painted marker squares, pixels (2 m markers at 100 m, f = 500 px).
const MARKER_PX: i64 = 10;

/// Finding 3 of the detect target: a pattern whose RCM is hidden was matched on
/// its other markers and the RCM inferred from them fell outside the frame, which
/// was reported as a detection (an RCM pixel below the last row). A sensor can only
/// vouch for a pixel it sees: such a match is "not found".
#[test]
fn inferred_rcm_outside_the_frame_is_not_found() {
    let (w, h) = (400u32, 300u32);
    let k = Intrinsics::new(w, h, 500.0, 500.0, 199.5, 149.5).unwrap();
    // R = I, camera 100 m before the pattern's plane: world (X, Y, 0) images at
    // (199.5 + 5X, 149.5 + 5Y).
    let pose = Pose::from_euler_deg(0.0, 0.0, 0.0, [0.0, 0.0, -100.0]).unwrap();
    // The RCM at Y = 34 m images at v = 319.5, 20 rows below the frame; the other
    // four markers are in view.
    let markers = [
        [0.0, 34.0, 0.0],
        [-8.0, 20.0, 0.0],
        [8.0, 20.0, 0.0],
        [-8.0, 6.0, 0.0],
        [8.0, 6.0, 0.0],
    ];
    let pattern = Pattern::new(&markers, 2.0).unwrap();
    let mut rgb = vec![128u8; (w * h * 3) as usize];
    for m in &markers[1..] {
        let (u, v) = (199.5 + 5.0 * m[0], 149.5 + 5.0 * m[1]);
        let (u0, v0) = ((u - 4.5) as i64, (v - 4.5) as i64);
        for y in v0..v0 + MARKER_PX {
            for x in u0..u0 + MARKER_PX {
                let i = ((y * i64::from(w) + x) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&[220, 30, 30]);
            }
        }
    }
    let frame = Frame::rgb8(&rgb, w, h, w as usize * 3).unwrap();
    let mut det = Detector::new(DetectorConfig::new(k, pattern)).unwrap();
    match det.detect(&frame, &pose).unwrap() {
        Err(NotFound::InferredOffFrame { rcm_px }) => {
            assert!(rcm_px[1] > f64::from(h) - 0.5, "{rcm_px:?}");
        }
        other => panic!("expected an off-frame inferred RCM to be not found: {other:?}"),
    }
}
