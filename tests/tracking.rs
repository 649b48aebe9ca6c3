//! Tracking: the window around the last detection is searched first, the whole
//! frame when that fails.

use colormark::synth::{render, Background, SceneSpec};
use colormark::{Detector, DetectorConfig, Frame, Pattern};

/// The core acceptance tolerance for the RCM.
const TOLERANCE_PX: f64 = 0.5;

#[test]
fn tracks_a_moving_pattern_and_recovers_after_losing_it() {
    let spec0 = SceneSpec::flight(12.0, [400.0, 300.0], 0.0, 10.0, 0.0).unwrap();
    let mut det = Detector::new(DetectorConfig::new(
        spec0.intrinsics,
        Pattern::grid3x3(2.0, 4.0).unwrap(),
    ))
    .unwrap();
    let mut hits = Vec::new();
    for k in 0..8u32 {
        // The pattern moves 9 px right and 4 px down a frame, and rolls 2°;
        // frame 4 has no pattern.
        let rcm = [400.0 + 9.0 * f64::from(k), 300.0 + 4.0 * f64::from(k)];
        let mut spec = SceneSpec::flight(12.0, rcm, 2.0 * f64::from(k), 10.0, 0.0).unwrap();
        spec.background = Background::Terrain { seed: u64::from(k) };
        spec.noise_sigma = 2.0;
        let gone = k == 4;
        spec.markers.iter_mut().for_each(|m| m.visible = !gone);
        let s = render(&spec).unwrap();
        let d = det
            .track(&Frame::from_rgb_image(&s.image).unwrap(), &spec.pose)
            .unwrap();
        if gone {
            assert!(d.is_err());
        } else {
            let d = d.unwrap_or_else(|r| panic!("frame {k}: {r:?}"));
            let e = ((d.rcm_px[0] - s.truth.rcm_px[0]).powi(2)
                + (d.rcm_px[1] - s.truth.rcm_px[1]).powi(2))
            .sqrt();
            assert!(e <= TOLERANCE_PX, "frame {k}: {e} px");
        }
        hits.push(det.window_hit());
    }
    // Frame 0 and the frame after the loss need the whole frame; the others hit.
    assert_eq!(
        hits,
        vec![false, true, true, true, false, false, true, true]
    );
}
