//! The "sane detection" property shared by `tests/no_panic.rs` and the fuzz target
//! `fuzz/fuzz_targets/detect.rs` (which includes this file by path).

use colormark::{Detection, MatchParams};

/// The property's allowance around the pixel-centre grid [0, w − 1] × [0, h − 1].
pub const BOUND_SLACK_PX: f64 = 1.0;

/// The sanity property of one detection.
pub fn check(d: &Detection, w: u32, h: u32, n_markers: usize, params: &MatchParams) {
    let in_range = |v: f64, n: u32| {
        v.is_finite() && v >= -BOUND_SLACK_PX && v <= f64::from(n) - 1.0 + BOUND_SLACK_PX
    };
    assert!(
        in_range(d.rcm_px[0], w) && in_range(d.rcm_px[1], h),
        "RCM {:?} outside the {w}x{h} frame: {d:?}",
        d.rcm_px
    );
    assert!(
        d.azimuth_deg.is_finite() && d.azimuth_deg.abs() < 90.0,
        "{d:?}"
    );
    assert!(
        d.elevation_deg.is_finite() && d.elevation_deg.abs() < 90.0,
        "{d:?}"
    );
    assert!(d.markers_matched <= n_markers, "{d:?}");
    assert_eq!(d.markers_px().len(), n_markers, "{d:?}");
    for p in d.markers_px().iter().flatten() {
        assert!(p[0].is_finite() && p[1].is_finite(), "{d:?}");
    }
    assert!(
        d.match_error_px.is_finite() && d.match_error_px >= 0.0,
        "{d:?}"
    );
    assert!(d.residual_px.is_finite() && d.residual_px >= 0.0, "{d:?}");
    // Accepted detections are at most as ambiguous as configured (0 = no rival).
    assert!(
        d.ambiguity >= 0.0 && d.ambiguity <= params.max_ambiguity,
        "{d:?}"
    );
}
