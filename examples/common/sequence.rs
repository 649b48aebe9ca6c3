//! A rendered flight sequence as a camera would stream it: the scenes, their
//! config file and pose records, and the frames as raw I420 or YUYV bytes
//! (full-range BT.601, the inverse of the crate's conversion). Shared by the
//! soak example and the stream tests.
#![allow(dead_code)]

use colormark::synth::{render, Background, SceneSpec};
use colormark::Pose;
use image::RgbImage;

/// Frame `i` of a flight over the pattern: the RCM circles the image centre,
/// the camera rolls and tilts a little from frame to frame, the marker size
/// breathes between 12 and 16 px (altitude changes). The terrain's seed is
/// fixed so that only the camera moves.
pub fn flight_spec(i: usize) -> SceneSpec {
    let a = i as f64 * 0.35;
    let rcm = [639.5 + 220.0 * a.cos(), 359.5 + 120.0 * a.sin()];
    let mut spec = SceneSpec::flight(
        14.0 + 2.0 * (0.7 * a).sin(),
        rcm,
        8.0 * i as f64,
        6.0 + 4.0 * (0.5 * a).cos(),
        25.0 * i as f64,
    )
    .unwrap_or_else(|e| panic!("flight scene {i}: {e}"));
    spec.background = Background::Terrain { seed: 7 };
    spec.noise_sigma = 2.0;
    spec.seed = i as u64;
    spec
}

/// The rendered frame of `spec`.
pub fn render_rgb(spec: &SceneSpec) -> RgbImage {
    render(spec).unwrap_or_else(|e| panic!("render: {e}")).image
}

/// A config file for `spec`'s camera and pattern, posed as `spec`.
pub fn config_toml(spec: &SceneSpec) -> String {
    let k = &spec.intrinsics;
    let markers: Vec<[f64; 3]> = spec.markers.iter().map(|m| m.position).collect();
    format!(
        "[camera]\nwidth = {}\nheight = {}\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n\n\
         [pose]\nrotation = {:?}\nposition = {:?}\n\n\
         [pattern]\nmarker_size = {:?}\nmarkers = {:?}\n\n[color]\npreset = \"red\"\n",
        k.width(),
        k.height(),
        k.fx(),
        k.fy(),
        k.cx(),
        k.cy(),
        rows(&spec.pose),
        <[f64; 3]>::from(*spec.pose.position()),
        spec.marker_size_m,
        markers,
    )
}

fn rows(pose: &Pose) -> [[f64; 3]; 3] {
    let r = pose.rotation();
    [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]])
}

/// One line of a poses file: the `[pose]` keys of `pose`, and `t` if given.
pub fn pose_record(pose: &Pose, t: Option<f64>) -> String {
    let mut v = serde_json::json!({
        "rotation": rows(pose),
        "position": <[f64; 3]>::from(*pose.position()),
    });
    if let Some(t) = t {
        v["t"] = serde_json::json!(t);
    }
    v.to_string()
}

fn rgb_to_yuv(p: [u8; 3]) -> (f64, f64, f64) {
    let (r, g, b) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    (y, 128.0 + (b - y) / 1.772, 128.0 + (r - y) / 1.402)
}

fn q(x: f64) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

/// Tightly packed I420: the Y plane, then U and V, chroma averaged over 2×2.
pub fn i420(img: &RgbImage) -> Vec<u8> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut out = vec![0u8; w * h + 2 * cw * ch];
    let mut acc = vec![(0.0f64, 0.0f64, 0.0f64); cw * ch];
    for (x, y, p) in img.enumerate_pixels() {
        let (l, u, v) = rgb_to_yuv(p.0);
        out[y as usize * w + x as usize] = q(l);
        let a = &mut acc[(y as usize / 2) * cw + x as usize / 2];
        *a = (a.0 + u, a.1 + v, a.2 + 1.0);
    }
    for (i, a) in acc.iter().enumerate() {
        out[w * h + i] = q(a.0 / a.2);
        out[w * h + cw * ch + i] = q(a.1 / a.2);
    }
    out
}

/// Tightly packed YUYV: Y0 U Y1 V per pair, chroma averaged over the pair.
pub fn yuyv(img: &RgbImage) -> Vec<u8> {
    let (w, h) = (img.width(), img.height());
    let cw = w.div_ceil(2) as usize;
    let mut out = vec![0u8; 4 * cw * h as usize];
    for y in 0..h {
        for pair in 0..cw as u32 {
            let xs = [2 * pair, (2 * pair + 1).min(w - 1)];
            let [a, b] = xs.map(|x| rgb_to_yuv(img.get_pixel(x, y).0));
            let o = (y as usize * cw + pair as usize) * 4;
            out[o] = q(a.0);
            out[o + 1] = q((a.1 + b.1) / 2.0);
            out[o + 2] = q(b.0);
            out[o + 3] = q((a.2 + b.2) / 2.0);
        }
    }
    out
}
