//! Motion-blurred patterns over plain ground: the scenes that only the
//! local-contrast cut finds, shared by the suites that check it.

use colormark::synth::{Background, MotionBlur, SceneSpec};

/// The 384×288 window of the flight camera around the image centre, which keeps
/// the rendering fast (a motion blur over the whole frame takes seconds, more
/// under the aarch64 emulator).
pub fn window_384(spec: &SceneSpec) -> colormark::Intrinsics {
    let full = spec.intrinsics;
    colormark::Intrinsics::new(
        384,
        288,
        full.fx(),
        full.fy(),
        full.cx() - (640.0 - 192.0),
        full.cy() - (360.0 - 144.0),
    )
    .unwrap()
}

/// 15 px markers at the flight frame's centre, rolled `roll_deg` and tilted 10°,
/// over plain `ground`, blurred by R = 0.0175 (22 px, longer than the 15 px gap
/// between markers) at `angle_deg`, with lens blur σ 0.6 px and noise σ 2; seen
/// through the 384×288 window when `window`.
pub fn blurred_on(ground: [u8; 3], angle_deg: f64, roll_deg: f64, window: bool) -> SceneSpec {
    let mut spec = SceneSpec::flight(15.0, [640.0, 360.0], roll_deg, 10.0, 0.0).unwrap();
    if window {
        spec.intrinsics = window_384(&spec);
    }
    spec.background = Background::Flat(ground);
    spec.noise_sigma = 2.0;
    spec.lens_blur_sigma_px = 0.6;
    spec.motion_blur = Some(MotionBlur {
        length_px: 0.0175 * 1280.0,
        angle_deg,
    });
    spec
}
