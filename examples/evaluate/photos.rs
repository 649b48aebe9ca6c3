//! Scene sets built on real photographs (`evaluate --photos DIR OUT`): the 3×3
//! pattern composited at flight scale into photographs fetched by
//! `scripts/fetch-photos.sh`, with nothing kept out of the pattern's neighbourhood.
//!
//! Each pale photograph is also used lifted (ground brighter than the markers
//! nearly everywhere, [`LIFTED`]) and each dark one darkened with high-gain
//! noise ([`NIGHT`]), in their categories: the photographs alone never put the
//! markers below nearly all the ground's values, nor among dark noise.
//!
//! How a scene is made:
//! - the photograph is scaled to cover 1280×720 (zoomed 1-1.5× more), cropped at a
//!   random place and mirrored at random;
//! - with probability [`BOARD_P`] the pattern lies on a plain square board of a
//!   random colour (not the markers' own red), whose edge may pass anywhere, over
//!   or between the markers; otherwise straight on the photograph;
//! - the markers are drawn through the flight camera model (the pose of the
//!   crate's own evaluation: roll ±45°, tilt ±30°) with the renderer's exact
//!   area coverage (`colormark::synth::render` of white markers on black gives
//!   each pixel's covered fraction);
//! - per set: lighting (colour temperature, exposure with clipping, a shadow
//!   edge), an occluding wing edge or the frame's edge, drawn red objects;
//! - then motion blur, lens blur (σ 0.4-0.8 px), noise (σ 1-3), JPEG (85-95).
//!
//! The detector is given the pose perturbed by up to 0.5° and 3 m as in the
//! crate's evaluation. Each frame is detected by colormark (defaults) and by the
//! paper's method as far as the configuration reaches it ([`paper_config`]).

use std::collections::BTreeMap;
use std::error::Error;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use colormark::synth::{self, Background, Marker, SceneSpec, MARKER_RED};
use colormark::{Detector, DetectorConfig, Frame, Intrinsics, Pattern, Pose};
use image::{imageops, RgbImage};
use rayon::prelude::*;

use super::rng::{self, Stream};
use super::scenes::{self, BoxError, Camera, CORRECT_PX};
use super::stats::percentile;

/// Probability that the pattern lies on a plain board rather than on the photograph.
pub const BOARD_P: f64 = 0.5;
/// Board side (m) range; the pattern spans 10 m, so small boards leave markers off it.
pub const BOARD_SIDE_M: (f64, f64) = (8.0, 24.0);
/// Largest offset of the board's centre from the RCM along each plane axis, m.
pub const BOARD_OFFSET_M: f64 = 5.0;
/// Boards whose hue is this close to the markers' red with saturation above
/// [`BOARD_RED_SAT`] are redrawn: a marker on a board of its own colour is not there.
pub const BOARD_RED_HUE_DEG: f64 = 22.0;
pub const BOARD_RED_SAT: f64 = 0.45;
/// Extra zoom of the photograph beyond covering the frame.
pub const ZOOM: (f64, f64) = (1.0, 1.5);
/// Discoloured set: light colour temperature (K) on a 6500 K white balance,
/// exposure error (EV), shadow light fraction and the shadow's probability.
pub const TEMPERATURE_K: (f64, f64) = (3000.0, 9000.0);
pub const BALANCE_K: f64 = 6500.0;
pub const EXPOSURE_EV: f64 = 1.5;
pub const SHADOW_LIGHT: (f64, f64) = (0.35, 0.55);
pub const SHADOW_P: f64 = 0.5;
/// Skylight tint in the shadow (linear gains, bluish).
pub const SKY_TINT: [f64; 3] = [0.80, 0.95, 1.25];
/// Marker sizes (px) of the size set, and blur strengths R of the blur set.
pub const SIZES_PX: [f64; 9] = [4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 15.0, 18.0, 20.0];
pub const BLUR_R: [f64; 7] = [0.0, 0.005, 0.01, 0.015, 0.0175, 0.02, 0.025];
pub const OPERATING_PX: f64 = 15.0;
/// Marker size ranges of the other sets, px.
pub const HIDE_PX: (f64, f64) = (8.0, 20.0);
pub const HARD_PX: (f64, f64) = (10.0, 20.0);
/// Drawn red objects of the clutter-only set: count, size relative to a marker,
/// large objects and their size (px).
pub const CLUTTER_COUNT: (u64, u64) = (20, 60);
pub const CLUTTER_REL: (f64, f64) = (0.6, 1.5);
pub const CLUTTER_LARGE: (u64, u64) = (1, 3);
pub const CLUTTER_LARGE_PX: (f64, f64) = (40.0, 150.0);

/// One photograph of the manifest, scaled for use.
pub struct Photo {
    pub name: String,
    pub category: String,
    pub licence: String,
    pub image: RgbImage,
}

/// Pale ground lifted: every channel `LIFTED.0 + LIFTED.1 · v`, ground brighter
/// than the markers nearly everywhere, as sand, concrete or snow in sunlight.
pub const LIFTED: (f64, f64) = (228.0, 0.1);
/// Night: every channel `NIGHT.0 · v + NIGHT.1` with Gaussian noise of
/// `NIGHT.2` levels, the dark, high-gain ground of a frame at dusk under lit
/// markers.
pub const NIGHT: (f64, f64, f64) = (0.08, 4.0, 12.0);

/// A harder version of a pale or dark photograph, with its label: the pale
/// ones lifted ([`LIFTED`]), the dark ones darkened with noise ([`NIGHT`]), so
/// that the sets hold frames where the markers are darker than nearly all the
/// ground, and frames of dark noise. `None` for the other categories.
fn derived(category: &str, image: &RgbImage, seed: u64) -> Option<(&'static str, RgbImage)> {
    let mut out = image.clone();
    match category {
        "pale" => {
            for p in out.pixels_mut() {
                p.0 =
                    p.0.map(|v| (LIFTED.0 + LIFTED.1 * f64::from(v)).min(255.0) as u8);
            }
            Some(("lifted", out))
        }
        "dark" => {
            let mut rng = Stream::new(rng::mix(0x6e69_6768_7400 + seed));
            for p in out.pixels_mut() {
                p.0 = p.0.map(|v| {
                    (NIGHT.0 * f64::from(v) + NIGHT.1 + NIGHT.2 * gauss(&mut rng))
                        .round()
                        .clamp(0.0, 255.0) as u8
                });
            }
            Some(("night", out))
        }
        _ => None,
    }
}

/// Reads `DIR/manifest.tsv` and the photographs, with a harder version of each
/// pale and dark one (see [`derived`]), ordered so that consecutive scenes
/// cycle through the categories.
pub fn load(dir: &Path) -> Result<Vec<Photo>, Box<dyn Error>> {
    let manifest = dir.join("manifest.tsv");
    let text = std::fs::read_to_string(&manifest).map_err(|e| {
        format!(
            "{}: {e} (run scripts/fetch-photos.sh {} first)",
            manifest.display(),
            dir.display()
        )
    })?;
    let mut by_cat: BTreeMap<String, Vec<Photo>> = BTreeMap::new();
    for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split('\t').collect();
        let [name, file, _pkg, licence, category, ..] = f[..] else {
            return Err(format!("{}: bad line {line:?}", manifest.display()).into());
        };
        let path = dir.join(file);
        let img = image::open(&path)
            .map_err(|e| format!("{}: {e}", path.display()))?
            .to_rgb8();
        // Scale once so the largest zoom still covers the frame; per scene only a
        // crop and a mild resample remain.
        let (w, h) = (scenes::WIDTH, scenes::HEIGHT);
        let s = (f64::from(w) / f64::from(img.width())).max(f64::from(h) / f64::from(img.height()))
            * ZOOM.1;
        let (nw, nh) = (
            (f64::from(img.width()) * s).ceil() as u32,
            (f64::from(img.height()) * s).ceil() as u32,
        );
        let image = imageops::resize(&img, nw, nh, imageops::FilterType::Triangle);
        let list = by_cat.entry(category.to_string()).or_default();
        if let Some((how, derived)) = derived(category, &image, list.len() as u64) {
            list.push(Photo {
                name: format!("{name} ({how})"),
                category: category.to_string(),
                licence: licence.to_string(),
                image: derived,
            });
        }
        list.push(Photo {
            name: name.to_string(),
            category: category.to_string(),
            licence: licence.to_string(),
            image,
        });
    }
    let mut out = Vec::new();
    let mut lists: Vec<std::vec::IntoIter<Photo>> =
        by_cat.into_values().map(Vec::into_iter).collect();
    loop {
        let mut any = false;
        for l in &mut lists {
            if let Some(p) = l.next() {
                out.push(p);
                any = true;
            }
        }
        if !any {
            break;
        }
    }
    if out.is_empty() {
        return Err(format!("{}: no photographs", manifest.display()).into());
    }
    Ok(out)
}

/// What is done to the pattern in a set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// All nine markers visible.
    Plain,
    OneHidden,
    RcmHidden,
    /// Colour temperature, exposure and maybe a shadow edge (cause 4).
    Discoloured,
    /// Two or three markers hidden by a wing's edge or the frame's edge (cause 5).
    Edge,
    /// No pattern; drawn red objects.
    ClutterOnly,
}

#[derive(Debug, Clone, Copy)]
pub struct Cond {
    pub marker_px: (f64, f64),
    pub motion_r: f64,
    pub kind: Kind,
}

pub struct PSet {
    pub id: usize,
    pub name: &'static str,
    pub points: Vec<(String, Cond)>,
    pub factor: usize,
}

pub fn sets() -> Vec<PSet> {
    let c = |m: (f64, f64), kind| Cond {
        marker_px: m,
        motion_r: 0.0,
        kind,
    };
    vec![
        PSet {
            id: 1,
            name: "P1. Marker size (px)",
            points: SIZES_PX
                .iter()
                .map(|&s| (format!("{s}"), c((s, s), Kind::Plain)))
                .collect(),
            factor: 1,
        },
        PSet {
            id: 2,
            name: "P2. Motion blur R at 15 px",
            points: BLUR_R
                .iter()
                .map(|&r| {
                    let mut k = c((OPERATING_PX, OPERATING_PX), Kind::Plain);
                    k.motion_r = r;
                    (format!("{r}"), k)
                })
                .collect(),
            factor: 1,
        },
        PSet {
            id: 3,
            name: "P3. One marker hidden, 8-20 px",
            points: vec![("one hidden".into(), c(HIDE_PX, Kind::OneHidden))],
            factor: 2,
        },
        PSet {
            id: 4,
            name: "P4. RCM hidden, 8-20 px",
            points: vec![("rcm hidden".into(), c(HIDE_PX, Kind::RcmHidden))],
            factor: 2,
        },
        PSet {
            id: 5,
            name: "P5. Discoloured (3000-9000 K, ±1.5 EV, shadow edge), 10-20 px",
            points: vec![("discoloured".into(), c(HARD_PX, Kind::Discoloured))],
            factor: 2,
        },
        PSet {
            id: 6,
            name: "P6. Two or three markers hidden by an edge, 10-20 px",
            points: vec![("edge".into(), c(HARD_PX, Kind::Edge))],
            factor: 2,
        },
        PSet {
            id: 7,
            name: "P7. Clutter only (photographs and red objects, no pattern)",
            points: vec![("clutter only".into(), c(HIDE_PX, Kind::ClutterOnly))],
            factor: 4,
        },
    ]
}

/// The paper's method: `[detector] method = "paper"`
/// ([`DetectorConfig::with_paper_method`]): the equalised-value floor as the
/// paper has it, every blob may be the RCM or a marker whatever its size (no
/// area gate), all nine markers must be matched (Fig. 21: one missing fails),
/// no inferred RCM, no shape fit or rival test, no retries. What remains of
/// colormark: the sub-pixel centres of the matched markers.
pub fn paper_config(ours: &DetectorConfig) -> DetectorConfig {
    ours.clone().with_paper_method()
}

#[derive(Debug, Clone, Copy)]
pub struct PJob {
    pub set: usize,
    pub point: usize,
    pub index: usize,
    pub seed: u64,
    pub cond: Cond,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    Correct,
    Missed,
    Wrong,
    Error,
}

#[derive(Debug, Clone)]
pub struct Res {
    pub verdict: Verdict,
    pub err_px: Option<f64>,
    pub reason: String,
    pub inferred: bool,
    pub matched: usize,
    /// `Detection::hidden_row_resolved`.
    pub row_resolved: bool,
}

#[derive(Debug, Clone)]
pub struct POutcome {
    pub job: PJob,
    pub photo: usize,
    pub category: String,
    pub variant: String,
    pub marker_px: f64,
    pub hidden: Vec<usize>,
    pub truth: Option<[f64; 2]>,
    pub ours: Res,
    pub paper: Res,
    pub detect_ms: f64,
    /// After a `detect` that found the pattern: whether `track` on the identical
    /// frame and pose stayed in its window, and its time (median of
    /// [`TRACK_REPEATS`]), ms.
    pub track_hit: Option<bool>,
    pub track_ms: Option<f64>,
    pub build_error: Option<String>,
}

/// A frame and what it shows.
pub struct Built {
    pub image: RgbImage,
    pub pose: Pose,
    pub noisy: Pose,
    pub rcm_px: Option<[f64; 2]>,
    pub marker_px: f64,
    pub hidden: Vec<usize>,
    pub variant: String,
    pub photo: usize,
}

/// Linear light from an 8-bit sRGB-like value (gamma 2.2 is close enough here).
fn lin(v: f64) -> f64 {
    (v / 255.0).max(0.0).powf(2.2)
}
fn unlin(l: f64) -> f64 {
    255.0 * l.clamp(0.0, 1.0).powf(1.0 / 2.2)
}

/// sRGB colour of a black body at `t` kelvin (Helland's fit), 0-255.
fn blackbody(t: f64) -> [f64; 3] {
    let t = t / 100.0;
    let r = if t <= 66.0 {
        255.0
    } else {
        329.698_727_446 * (t - 60.0).powf(-0.133_204_759_2)
    };
    let g = if t <= 66.0 {
        99.470_802_586_1 * t.ln() - 161.119_568_166_1
    } else {
        288.122_169_528_3 * (t - 60.0).powf(-0.075_514_849_2)
    };
    let b = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.517_731_223_1 * (t - 10.0).ln() - 305.044_792_730_7
    };
    [r, g, b].map(|c| c.clamp(1.0, 255.0))
}

/// Linear per-channel gains of light at `t` K seen through a white balance for
/// `BALANCE_K`, green kept at 1.
fn temperature_gains(t: f64) -> [f64; 3] {
    let a = blackbody(t).map(lin);
    let b = blackbody(BALANCE_K).map(lin);
    let g = [a[0] / b[0], a[1] / b[1], a[2] / b[2]];
    [g[0] / g[1], 1.0, g[2] / g[1]]
}

fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let c = v * s;
    let hp = (h.rem_euclid(360.0)) / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [(r + m) * 255.0, (g + m) * 255.0, (b + m) * 255.0]
}

/// RGB float frame.
struct Buf {
    w: usize,
    h: usize,
    px: Vec<[f64; 3]>,
}

impl Buf {
    fn from_photo(p: &RgbImage, rng: &mut Stream) -> Self {
        let (w, h) = (scenes::WIDTH as usize, scenes::HEIGHT as usize);
        // Zoom within what the pre-scaled photograph holds, then a random crop.
        let zoom = rng.range(ZOOM.0, ZOOM.1) / ZOOM.1;
        let (pw, ph) = (f64::from(p.width()), f64::from(p.height()));
        let cover = (w as f64 / pw).max(h as f64 / ph);
        let s = cover.max(zoom); // source px per output px is 1/s
        let (cw, ch) = (w as f64 / s, h as f64 / s);
        let x0 = rng.range(0.0, (pw - cw).max(0.0));
        let y0 = rng.range(0.0, (ph - ch).max(0.0));
        let flip = rng.unit() < 0.5;
        let mut px = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let uu = if flip { w - 1 - u } else { u };
                let sx = (x0 + (uu as f64 + 0.5) / s - 0.5).clamp(0.0, pw - 1.0);
                let sy = (y0 + (v as f64 + 0.5) / s - 0.5).clamp(0.0, ph - 1.0);
                px.push(bilinear(p, sx, sy));
            }
        }
        Self { w, h, px }
    }

    fn blend(&mut self, alpha: &RgbImage, rgb: [f64; 3]) {
        for (p, a) in self.px.iter_mut().zip(alpha.pixels()) {
            let a = f64::from(a.0[0]) / 255.0;
            if a > 0.0 {
                for c in 0..3 {
                    p[c] = p[c] * (1.0 - a) + rgb[c] * a;
                }
            }
        }
    }

    fn to_image(&self) -> RgbImage {
        let mut img = RgbImage::new(self.w as u32, self.h as u32);
        for (o, p) in img.pixels_mut().zip(&self.px) {
            o.0 = p.map(|c| c.round().clamp(0.0, 255.0) as u8);
        }
        img
    }
}

fn bilinear(p: &RgbImage, x: f64, y: f64) -> [f64; 3] {
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(p.width() - 1), (y0 + 1).min(p.height() - 1));
    let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
    let g = |xx, yy| p.get_pixel(xx, yy).0.map(f64::from);
    let (a, b, c, d) = (g(x0, y0), g(x1, y0), g(x0, y1), g(x1, y1));
    let mut o = [0.0; 3];
    for i in 0..3 {
        o[i] = (a[i] * (1.0 - fx) + b[i] * fx) * (1.0 - fy) + (c[i] * (1.0 - fx) + d[i] * fx) * fy;
    }
    o
}

fn buf_sample(b: &Buf, x: f64, y: f64) -> [f64; 3] {
    let x = x.clamp(0.0, (b.w - 1) as f64);
    let y = y.clamp(0.0, (b.h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(b.w - 1), (y0 + 1).min(b.h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let g = |xx: usize, yy: usize| b.px[yy * b.w + xx];
    let (a, bb, c, d) = (g(x0, y0), g(x1, y0), g(x0, y1), g(x1, y1));
    let mut o = [0.0; 3];
    for i in 0..3 {
        o[i] = (a[i] * (1.0 - fx) + bb[i] * fx) * (1.0 - fy) + (c[i] * (1.0 - fx) + d[i] * fx) * fy;
    }
    o
}

/// Linear motion blur: the mean along a segment centred on each pixel.
fn motion_blur(b: &Buf, length: f64, angle_deg: f64) -> Buf {
    let n = (length.ceil() as usize).max(1) + 1;
    let (dx, dy) = (angle_deg.to_radians().cos(), angle_deg.to_radians().sin());
    let mut px = Vec::with_capacity(b.px.len());
    for v in 0..b.h {
        for u in 0..b.w {
            let mut s = [0.0; 3];
            for k in 0..n {
                let t = (k as f64 / (n - 1) as f64 - 0.5) * length;
                let q = buf_sample(b, u as f64 + t * dx, v as f64 + t * dy);
                for c in 0..3 {
                    s[c] += q[c];
                }
            }
            px.push(s.map(|c| c / n as f64));
        }
    }
    Buf { w: b.w, h: b.h, px }
}

fn gaussian_blur(b: &mut Buf, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|x| x / sum).collect();
    let (w, h) = (b.w as isize, b.h as isize);
    let mut tmp = vec![[0.0; 3]; b.px.len()];
    for v in 0..h {
        for u in 0..w {
            let mut s = [0.0; 3];
            for (j, kk) in k.iter().enumerate() {
                let uu = (u + j as isize - r).clamp(0, w - 1);
                let q = b.px[(v * w + uu) as usize];
                for c in 0..3 {
                    s[c] += kk * q[c];
                }
            }
            tmp[(v * w + u) as usize] = s;
        }
    }
    for v in 0..h {
        for u in 0..w {
            let mut s = [0.0; 3];
            for (j, kk) in k.iter().enumerate() {
                let vv = (v + j as isize - r).clamp(0, h - 1);
                let q = tmp[(vv * w + u) as usize];
                for c in 0..3 {
                    s[c] += kk * q[c];
                }
            }
            b.px[(v * w + u) as usize] = s;
        }
    }
}

fn gauss(rng: &mut Stream) -> f64 {
    let u1 = rng.unit().max(1e-300);
    let u2 = rng.unit();
    (-2.0f64 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn jpeg(img: &RgbImage, q: u8) -> Result<RgbImage, BoxError> {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, q).encode_image(img)?;
    Ok(image::load_from_memory(&bytes)?.to_rgb8())
}

/// Covered fraction of each pixel by the visible markers of `spec` (or the
/// board), from the crate's renderer: white shapes on black, nothing else.
fn coverage(spec: &SceneSpec) -> Result<RgbImage, BoxError> {
    let mut s = spec.clone();
    s.background = Background::Flat([0, 0, 0]);
    s.clutter = None;
    s.lens_blur_sigma_px = 0.0;
    s.motion_blur = None;
    s.noise_sigma = 0.0;
    s.gain = 1.0;
    s.jpeg_quality = None;
    for m in &mut s.markers {
        m.rgb = [255, 255, 255];
    }
    Ok(synth::render(&s)?.image)
}

fn project(k: &Intrinsics, pose: &Pose, p: [f64; 3]) -> Option<[f64; 2]> {
    colormark::project(k, pose, &nalgebra::Vector3::from(p)).map(|q| [q.x, q.y])
}

/// Half-plane `n·x ≥ c` or strip `|n·x − c| ≤ half` in image space.
#[derive(Clone, Copy)]
struct Occluder {
    n: [f64; 2],
    c: f64,
    strip: Option<f64>,
}

impl Occluder {
    /// Signed distance into the occluder, px (positive inside).
    fn depth(&self, p: [f64; 2]) -> f64 {
        let d = self.n[0] * p[0] + self.n[1] * p[1] - self.c;
        match self.strip {
            None => d,
            Some(half) => half - d.abs(),
        }
    }
}

/// Image points, px.
type Pixels = Vec<[f64; 2]>;

/// The pattern's scale and orientation in a scene, drawn before it is placed.
struct Geometry {
    k: Intrinsics,
    /// Marker side, px.
    m: f64,
    roll: f64,
    tilt: f64,
    axis: f64,
    /// How far every kept marker centre stays inside the frame, px.
    margin: f64,
}

impl Geometry {
    fn inside(&self, p: &[f64; 2], mg: f64) -> bool {
        let (w, h) = (f64::from(self.k.width()), f64::from(self.k.height()));
        p[0] >= mg - 1.0 && p[0] <= w - mg && p[1] >= mg - 1.0 && p[1] <= h - mg
    }

    /// The pose that puts the RCM at pixel `rcm`, and every marker's pixel (none
    /// when a marker falls behind the camera).
    fn project_at(
        &self,
        pattern: &Pattern,
        rcm: [f64; 2],
    ) -> Result<(Pose, Option<Pixels>), BoxError> {
        let pose = scenes::pose_for(&self.k, self.m, rcm, self.roll, self.tilt, self.axis)?;
        let px = pattern
            .markers()
            .iter()
            .map(|q| project(&self.k, &pose, [q.x, q.y, q.z]))
            .collect();
        Ok((pose, px))
    }
}

/// Where the pattern lies: its pose, the markers' pixels, the markers hidden
/// beyond the frame's border, and whether the scene is a frame-edge one.
type Placement = (Pose, Pixels, Vec<usize>, bool);

/// Places the whole pattern in the frame or, for a frame-edge scene, with two
/// or three markers beyond one border; a frame-edge draw that never cuts 2-3
/// markers falls back to a whole pattern (the caller then draws a wing edge).
fn place(
    g: &Geometry,
    pattern: &Pattern,
    frame_edge: bool,
    rng: &mut Stream,
) -> Result<Placement, BoxError> {
    let (w, h) = (f64::from(g.k.width()), f64::from(g.k.height()));
    let (m, margin) = (g.m, g.margin);
    // A frame-edge draw lets the RCM come within a pitch (2 marker sides) of a border.
    let reach = if frame_edge { margin - 2.2 * m } else { margin };
    for _ in 0..400 {
        let rcm = [rng.range(reach, w - reach), rng.range(reach, h - reach)];
        let (pose, px) = g.project_at(pattern, rcm)?;
        let Some(px) = px else { continue };
        if frame_edge {
            // Hidden: centre more than 0.75 side off the frame; kept: inside by margin.
            let off: Vec<usize> = (0..px.len())
                .filter(|&i| {
                    let p = px[i];
                    p[0] < -0.75 * m
                        || p[0] > w + 0.75 * m
                        || p[1] < -0.75 * m
                        || p[1] > h + 0.75 * m
                })
                .collect();
            let ok = (2..=3).contains(&off.len())
                && px
                    .iter()
                    .enumerate()
                    .all(|(i, p)| off.contains(&i) || g.inside(p, margin));
            if ok {
                return Ok((pose, px, off, true));
            }
        } else if px.iter().all(|p| g.inside(p, margin)) {
            return Ok((pose, px, Vec::new(), false));
        }
    }
    if frame_edge {
        for _ in 0..200 {
            let rcm = [rng.range(margin, w - margin), rng.range(margin, h - margin)];
            let (pose, px) = g.project_at(pattern, rcm)?;
            if let Some(px) = px.filter(|px| px.iter().all(|p| g.inside(p, margin))) {
                return Ok((pose, px, Vec::new(), false));
            }
        }
    }
    Err("no placement keeps the pattern in the frame".into())
}

/// The renderer's scene of the pattern's nine red markers at `pose`.
fn marker_spec(pattern: &Pattern, m: f64, pose: Pose) -> Result<SceneSpec, BoxError> {
    let mut spec = SceneSpec::flight(m, [0.0, 0.0], 0.0, 0.0, 0.0)?;
    spec.pose = pose;
    spec.markers = pattern
        .markers()
        .iter()
        .map(|q| Marker {
            position: [q.x, q.y, q.z],
            rgb: MARKER_RED,
            visible: true,
        })
        .collect();
    Ok(spec)
}

/// A wing edge: a half-plane or a strip that covers 2-3 marker centres deeply
/// enough and leaves the others clear; with the markers it covers.
fn wing_edge(
    px: &[[f64; 2]],
    m: f64,
    rng: &mut Stream,
) -> Result<(Occluder, Vec<usize>), BoxError> {
    for _ in 0..4000 {
        let t = rng.range(0.0, std::f64::consts::TAU);
        let n = [t.cos(), t.sin()];
        let proj: Vec<f64> = px.iter().map(|p| n[0] * p[0] + n[1] * p[1]).collect();
        let strip = rng.unit() < 0.4;
        let (lo, hi) = proj
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        let cc = rng.range(lo, hi);
        let occ = Occluder {
            n,
            c: cc,
            strip: strip.then(|| rng.range(0.8, 2.5) * m),
        };
        let d: Vec<f64> = px.iter().map(|&p| occ.depth(p)).collect();
        let covered: Vec<usize> = (0..d.len()).filter(|&i| d[i] > 0.0).collect();
        let clean = d.iter().all(|&x| x > 0.6 * m || x < -0.6 * m);
        if (2..=3).contains(&covered.len()) && clean {
            return Ok((occ, covered));
        }
    }
    Err("no wing edge hides two or three markers".into())
}

/// `variant` with `more` appended, comma-separated.
fn add_variant(variant: &str, more: &str) -> String {
    if variant.is_empty() {
        more.to_string()
    } else {
        format!("{variant}, {more}")
    }
}

/// A plain square board of a random colour (not the markers' red) in the marker
/// plane of `spec`; returns its label, or `None` when its coverage could not be
/// drawn.
fn draw_board(buf: &mut Buf, spec: &SceneSpec, rng: &mut Stream) -> Option<String> {
    let side = rng.range(BOARD_SIDE_M.0, BOARD_SIDE_M.1);
    let off = [
        rng.range(-BOARD_OFFSET_M, BOARD_OFFSET_M),
        rng.range(-BOARD_OFFSET_M, BOARD_OFFSET_M),
    ];
    let a = rng.range(0.0, 90.0).to_radians();
    let rgb = loop {
        let hue = rng.range(0.0, 360.0);
        let s = rng.unit();
        let v = rng.range(0.08, 1.0);
        let d = (hue - 0.0 + 180.0).rem_euclid(360.0) - 180.0;
        if !(d.abs() < BOARD_RED_HUE_DEG && s > BOARD_RED_SAT) {
            break hsv_to_rgb(hue, s, v);
        }
    };
    let mut board = spec.clone();
    board.marker_size_m = side;
    board.plane_axes = ([a.cos(), a.sin(), 0.0], [-a.sin(), a.cos(), 0.0]);
    board.markers = vec![Marker {
        position: [off[0], off[1], 0.0],
        rgb: [255; 3],
        visible: true,
    }];
    let cov = coverage(&board).ok()?;
    buf.blend(&cov, rgb);
    Some(format!(
        "board #{:02x}{:02x}{:02x}",
        rgb[0] as u8, rgb[1] as u8, rgb[2] as u8
    ))
}

/// The wing over `occ`: a plain light or dark grey surface, slightly graded.
fn draw_wing(buf: &mut Buf, occ: Occluder, rng: &mut Stream) {
    let base = rng.range(40.0, 235.0);
    let tint = [rng.range(0.95, 1.05), 1.0, rng.range(0.95, 1.05)];
    for v in 0..buf.h {
        for u in 0..buf.w {
            let d = occ.depth([u as f64, v as f64]);
            let a = (d + 0.5).clamp(0.0, 1.0);
            if a > 0.0 {
                let p = &mut buf.px[v * buf.w + u];
                let shade = base * (1.0 + 0.1 * (d / 200.0).tanh());
                for ch in 0..3 {
                    p[ch] = p[ch] * (1.0 - a) + (shade * tint[ch]).min(255.0) * a;
                }
            }
        }
    }
}

/// Cause 4: light of another colour temperature, an exposure error and maybe a
/// bluish shadow edge near the RCM at `rcm`; returns the label.
fn discolour(buf: &mut Buf, rcm: [f64; 2], m: f64, rng: &mut Stream) -> String {
    let t = rng.range(TEMPERATURE_K.0, TEMPERATURE_K.1);
    let ev = rng.range(-EXPOSURE_EV, EXPOSURE_EV);
    let gains = temperature_gains(t).map(|g| g * 2f64.powf(ev));
    let shadow = (rng.unit() < SHADOW_P).then(|| {
        let th = rng.range(0.0, std::f64::consts::TAU);
        let n = [th.cos(), th.sin()];
        let cc = n[0] * rcm[0] + n[1] * rcm[1] + rng.range(-1.5, 1.5) * m * 2.0;
        (
            n,
            cc,
            rng.range(SHADOW_LIGHT.0, SHADOW_LIGHT.1),
            rng.range(1.0, 4.0),
        )
    });
    for v in 0..buf.h {
        for u in 0..buf.w {
            let p = &mut buf.px[v * buf.w + u];
            let mut g = gains;
            if let Some((n, cc, f, pen)) = shadow {
                let d = n[0] * u as f64 + n[1] * v as f64 - cc;
                let a = (0.5 + d / pen).clamp(0.0, 1.0);
                for ch in 0..3 {
                    g[ch] *= 1.0 - a + a * f * SKY_TINT[ch];
                }
            }
            for ch in 0..3 {
                p[ch] = unlin(lin(p[ch]) * g[ch]);
            }
        }
    }
    format!(
        "{t:.0} K, {ev:+.2} EV{}",
        if shadow.is_some() { ", shadow" } else { "" }
    )
}

/// The camera's last steps: motion blur of `blur_px`, lens blur, sensor noise
/// and JPEG.
fn degrade(mut buf: Buf, blur_px: f64, rng: &mut Stream) -> Result<RgbImage, BoxError> {
    if blur_px > 0.0 {
        let ang = rng.range(0.0, 360.0);
        buf = motion_blur(&buf, blur_px, ang);
    }
    let sigma = rng.range(scenes::LENS_BLUR_PX.0, scenes::LENS_BLUR_PX.1);
    gaussian_blur(&mut buf, sigma);
    let noise = rng.range(scenes::NOISE_SIGMA.0, scenes::NOISE_SIGMA.1);
    let mut nr = Stream::new(rng.next_u64());
    for p in &mut buf.px {
        for ch in p.iter_mut() {
            *ch += noise * gauss(&mut nr);
        }
    }
    let q = rng.int(scenes::JPEG_Q.0, scenes::JPEG_Q.1) as u8;
    jpeg(&buf.to_image(), q)
}

/// Builds the frame of `job`.
pub fn build(job: &PJob, photos: &[Photo], pattern: &Pattern) -> Result<Built, BoxError> {
    let c = job.cond;
    let mut rng = Stream::new(job.seed);
    let k = Camera::Flight.intrinsics()?;
    let photo_i =
        (job.index + rng::mix(job.set as u64 * 131 + job.point as u64) as usize) % photos.len();
    let mut buf = Buf::from_photo(&photos[photo_i].image, &mut rng);

    let m = rng.range(c.marker_px.0, c.marker_px.1.max(c.marker_px.0));
    let roll = rng.range(-scenes::ROLL_DEG, scenes::ROLL_DEG);
    let tilt = rng.range(-scenes::TILT_DEG, scenes::TILT_DEG);
    let axis = rng.range(0.0, 180.0);
    let blur_px = c.motion_r * f64::from(k.width());
    let geometry = Geometry {
        k,
        m,
        roll,
        tilt,
        axis,
        margin: 0.75 * m + 1.0 + blur_px / 2.0,
    };
    let frame_edge = c.kind == Kind::Edge && rng.unit() < 0.4;
    let (pose, px, mut hidden, frame_edge) = place(&geometry, pattern, frame_edge, &mut rng)?;

    let mut spec = marker_spec(pattern, m, pose)?;
    match c.kind {
        Kind::OneHidden => hidden.push(rng.int(1, 8) as usize),
        Kind::RcmHidden => hidden.push(0),
        _ => {}
    }
    let mut variant = String::new();
    let mut wing = None;
    if c.kind == Kind::Edge && !frame_edge {
        let (occ, covered) = wing_edge(&px, m, &mut rng)?;
        hidden = covered;
        variant = if occ.strip.is_some() {
            "wing strip".into()
        } else {
            "wing edge".into()
        };
        wing = Some(occ);
    } else if frame_edge {
        variant = "frame edge".into();
    }
    for &i in &hidden {
        if let Some(mk) = spec.markers.get_mut(i) {
            mk.visible = false;
        }
    }
    if c.kind != Kind::ClutterOnly && rng.unit() < BOARD_P {
        if let Some(board) = draw_board(&mut buf, &spec, &mut rng) {
            variant = add_variant(&variant, &board);
        }
    }
    if c.kind == Kind::ClutterOnly {
        draw_clutter(&mut buf, &mut rng, m);
    } else if spec.markers.iter().any(|mk| mk.visible) {
        let cov = coverage(&spec)?;
        buf.blend(&cov, MARKER_RED.map(f64::from));
    }
    if let Some(occ) = wing {
        draw_wing(&mut buf, occ, &mut rng);
    }
    if c.kind == Kind::Discoloured {
        let light = discolour(&mut buf, px[0], m, &mut rng);
        variant = add_variant(&variant, &light);
    }
    let image = degrade(buf, blur_px, &mut rng)?;
    let (noisy, _, _) = scenes::perturb(&spec.pose, &mut rng)?;
    let rcm_px = (c.kind != Kind::ClutterOnly).then(|| px[0]);
    hidden.sort_unstable();
    Ok(Built {
        image,
        pose: spec.pose,
        noisy,
        rcm_px,
        marker_px: m,
        hidden,
        variant,
        photo: photo_i,
    })
}

/// Red objects anywhere (marker-sized squares, discs and ellipses, and a few large
/// ones), near the markers' colour.
fn draw_clutter(buf: &mut Buf, rng: &mut Stream, m: f64) {
    let n = rng.int(CLUTTER_COUNT.0, CLUTTER_COUNT.1);
    let large = rng.int(CLUTTER_LARGE.0, CLUTTER_LARGE.1);
    for i in 0..(n + large) {
        let size = if i < n {
            rng.range(CLUTTER_REL.0, CLUTTER_REL.1) * m
        } else {
            rng.range(CLUTTER_LARGE_PX.0, CLUTTER_LARGE_PX.1)
        };
        let centre = [rng.range(0.0, buf.w as f64), rng.range(0.0, buf.h as f64)];
        let shape = rng.int(0, 2);
        let ang = rng.range(0.0, std::f64::consts::PI);
        let aspect = if shape == 2 { rng.range(0.4, 1.0) } else { 1.0 };
        let bright = rng.range(0.8, 1.05);
        let rgb = MARKER_RED.map(|c| (f64::from(c) * bright).min(255.0));
        let (ca, sa) = (ang.cos(), ang.sin());
        let half = size / 2.0;
        let r = size;
        let (u0, u1) = (
            (centre[0] - r).floor().max(0.0) as usize,
            ((centre[0] + r).ceil() as usize).min(buf.w - 1),
        );
        let (v0, v1) = (
            (centre[1] - r).floor().max(0.0) as usize,
            ((centre[1] + r).ceil() as usize).min(buf.h - 1),
        );
        for v in v0..=v1 {
            for u in u0..=u1 {
                let mut hit = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let x = u as f64 - 0.375 + 0.25 * f64::from(sx) - centre[0];
                        let y = v as f64 - 0.375 + 0.25 * f64::from(sy) - centre[1];
                        let (a, b) = (ca * x + sa * y, -sa * x + ca * y);
                        let inside = match shape {
                            0 => a.abs() <= half && b.abs() <= half,
                            _ => (a / half).powi(2) + (b / (half * aspect)).powi(2) <= 1.0,
                        };
                        hit += usize::from(inside);
                    }
                }
                if hit > 0 {
                    let al = hit as f64 / 16.0;
                    let p = &mut buf.px[v * buf.w + u];
                    for ch in 0..3 {
                        p[ch] = p[ch] * (1.0 - al) + rgb[ch] * al;
                    }
                }
            }
        }
    }
}

fn judge(d: &colormark::Result<colormark::Outcome>, truth: Option<[f64; 2]>) -> Res {
    match d {
        Ok(Ok(d)) => {
            let err =
                truth.map(|t| ((d.rcm_px[0] - t[0]).powi(2) + (d.rcm_px[1] - t[1]).powi(2)).sqrt());
            let verdict = match err {
                Some(e) if e <= CORRECT_PX => Verdict::Correct,
                _ => Verdict::Wrong,
            };
            Res {
                verdict,
                err_px: err,
                reason: String::new(),
                inferred: d.rcm_inferred,
                matched: d.markers_matched,
                row_resolved: d.hidden_row_resolved,
            }
        }
        Ok(Err(r)) => Res {
            verdict: Verdict::Missed,
            err_px: None,
            reason: match r {
                // Which first miss the retries could not mend.
                colormark::NotFound::RecoveryBudget { first_miss, .. } => {
                    format!("RecoveryBudget:{first_miss:?}")
                }
                _ => format!("{:?}", r.kind()),
            },
            inferred: false,
            matched: 0,
            row_resolved: false,
        },
        Err(e) => error_res(&e.to_string()),
    }
}

fn error_res(e: &str) -> Res {
    Res {
        verdict: Verdict::Error,
        err_px: None,
        reason: e.to_string(),
        inferred: false,
        matched: 0,
        row_resolved: false,
    }
}

/// `track` calls timed per found scene; their median is reported.
pub const TRACK_REPEATS: usize = 3;

/// `track` on the frame and pose `detect` has just found the pattern in, as a
/// flight's next frame would be if nothing moved: whether the first call stayed
/// in its window, and the median time of [`TRACK_REPEATS`] calls, each right
/// after a `detect` of the same frame (so each starts from the same state).
fn track_after_detect(det: &mut Detector, frame: &Frame, pose: &Pose) -> (bool, f64) {
    let mut times = Vec::with_capacity(TRACK_REPEATS);
    let mut first_hit = None;
    for i in 0..TRACK_REPEATS {
        if i > 0 {
            let _ = det.detect(frame, pose);
        }
        let t = Instant::now();
        let _ = det.track(frame, pose);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        first_hit.get_or_insert(det.window_hit());
    }
    times.sort_by(f64::total_cmp);
    (first_hit.unwrap_or(false), percentile(&times, 0.5))
}

/// Builds and detects one scene; with `dump`, writes the frame when colormark is
/// not correct (and the first frame of every point).
pub fn run(
    job: &PJob,
    photos: &[Photo],
    pattern: &Pattern,
    dump: Option<&Path>,
    budget: u64,
) -> POutcome {
    let mut out = POutcome {
        job: *job,
        photo: 0,
        category: String::new(),
        variant: String::new(),
        marker_px: 0.0,
        hidden: Vec::new(),
        truth: None,
        ours: error_res("not built"),
        paper: error_res("not built"),
        detect_ms: 0.0,
        track_hit: None,
        track_ms: None,
        build_error: None,
    };
    let b = match build(job, photos, pattern) {
        Ok(b) => b,
        Err(e) => {
            out.build_error = Some(e.to_string());
            return out;
        }
    };
    out.photo = b.photo;
    out.category = photos[b.photo].category.clone();
    out.variant = b.variant.clone();
    out.marker_px = b.marker_px;
    out.hidden = b.hidden.clone();
    out.truth = b.rcm_px;
    let k = match Camera::Flight.intrinsics() {
        Ok(k) => k,
        Err(e) => {
            out.build_error = Some(e.to_string());
            return out;
        }
    };
    let frame = match Frame::from_rgb_image(&b.image) {
        Ok(f) => f,
        Err(e) => {
            out.build_error = Some(e.to_string());
            return out;
        }
    };
    let mut ours_cfg = DetectorConfig::new(k, pattern.clone());
    ours_cfg.matching.recovery_budget = budget;
    let paper_cfg = paper_config(&ours_cfg);
    match (Detector::new(ours_cfg), Detector::new(paper_cfg)) {
        (Ok(mut a), Ok(mut p)) => {
            // A detector in flight runs frame after frame with its buffers in use:
            // the frame is detected once to warm them and timed the second time
            // (the result is the same bit for bit).
            let _ = a.detect(&frame, &b.noisy);
            let t = Instant::now();
            let r = a.detect(&frame, &b.noisy);
            out.detect_ms = t.elapsed().as_secs_f64() * 1e3;
            out.ours = judge(&r, b.rcm_px);
            if matches!(r, Ok(Ok(_))) {
                let (hit, ms) = track_after_detect(&mut a, &frame, &b.noisy);
                out.track_hit = Some(hit);
                out.track_ms = Some(ms);
            }
            let r = p.detect(&frame, &b.noisy);
            out.paper = judge(&r, b.rcm_px);
        }
        (Err(e), _) | (_, Err(e)) => out.build_error = Some(e.to_string()),
    }
    if let Some(dir) = dump {
        let bad = out.ours.verdict != Verdict::Correct
            && !(job.cond.kind == Kind::ClutterOnly && out.ours.verdict == Verdict::Missed);
        if bad || job.index == 0 {
            let name = format!(
                "p{}_{:02}_{:03}_{}_{}_{}.png",
                job.set,
                job.point,
                job.index,
                photos[b.photo].name,
                format!("{:?}", out.ours.verdict).to_lowercase(),
                out.ours.reason
            );
            let _ = b.image.save(dir.join(&name));
            // A crop around the truth (or the frame's centre), enlarged, to look at.
            let c = b.rcm_px.unwrap_or([640.0, 360.0]);
            let half = (8.0 * b.marker_px).clamp(40.0, 200.0);
            let x0 = (c[0] - half).clamp(0.0, 1279.0 - 2.0 * half) as u32;
            let y0 = (c[1] - half).clamp(0.0, 719.0 - 2.0 * half) as u32;
            let side = (2.0 * half) as u32;
            let crop = imageops::crop_imm(&b.image, x0, y0, side, side).to_image();
            let big = imageops::resize(&crop, 480, 480, imageops::FilterType::Nearest);
            let _ = big.save(dir.join(name.replace(".png", "_crop.png")));
        }
    }
    out
}

/// Size of a fixture: a window of the flight camera's frame around the pattern,
/// small enough to commit.
pub const FIXTURE_WINDOW: (u32, u32) = (384, 288);

/// The job of scene `SET:POINT:INDEX` (`set_id` 1-7) under run seed `seed`: the
/// same scene `main` builds.
fn scene_job(
    sets: &[PSet],
    set_id: usize,
    point: usize,
    index: usize,
    seed: u64,
) -> Result<PJob, BoxError> {
    let si = sets
        .iter()
        .position(|s| s.id == set_id)
        .ok_or_else(|| format!("no set P{set_id}"))?;
    let cond = sets[si]
        .points
        .get(point)
        .ok_or_else(|| format!("set P{set_id} has no point {point}"))?
        .1;
    Ok(PJob {
        set: si,
        point,
        index,
        seed: rng::scene_seed(seed ^ 0x5048_4f54, si as u64, point as u64, index as u64),
        cond,
    })
}

/// Writes the frame `b` of scene `scene` (its `P1:2:3` name) as `PATH.png`,
/// `PATH.toml` (camera, perturbed pose, pattern and colour, loadable by
/// `colormark::FileConfig::load`) and `PATH.truth.toml`, cropped to a `window`
/// of the flight camera's frame around the RCM (or the frame's centre); a window
/// of the whole frame keeps the flight camera itself.
fn write_scene(
    path: &Path,
    b: &Built,
    photo: &Photo,
    pattern: &Pattern,
    scene: &str,
    window: (u32, u32),
) -> Result<(), BoxError> {
    let k = Camera::Flight.intrinsics()?;
    let (ww, wh) = window;
    if ww > k.width() || wh > k.height() {
        return Err(format!("window {ww}x{wh} larger than the frame").into());
    }
    let file = |ext: &str| {
        let mut p = path.as_os_str().to_owned();
        p.push(ext);
        PathBuf::from(p)
    };
    let c = b.rcm_px.unwrap_or([640.0, 360.0]);
    let x0 = (c[0] - f64::from(ww) / 2.0)
        .round()
        .clamp(0.0, f64::from(k.width() - ww)) as u32;
    let y0 = (c[1] - f64::from(wh) / 2.0)
        .round()
        .clamp(0.0, f64::from(k.height() - wh)) as u32;
    let img = imageops::crop_imm(&b.image, x0, y0, ww, wh).to_image();
    img.save(file(".png"))?;
    let (cx, cy) = (k.cx() - f64::from(x0), k.cy() - f64::from(y0));
    let r = b.noisy.rotation();
    let t = b.noisy.position();
    let rows: Vec<String> = (0..3)
        .map(|i| format!("[{:?}, {:?}, {:?}]", r[(i, 0)], r[(i, 1)], r[(i, 2)]))
        .collect();
    let markers: Vec<String> = pattern
        .markers()
        .iter()
        .map(|m| format!("[{:?}, {:?}, {:?}]", m.x, m.y, m.z))
        .collect();
    let mut toml = String::new();
    let _ = writeln!(
        toml,
        "# {} ({}), {}; scene {scene} of `evaluate --photos`\n\
         [camera]\nwidth = {ww}\nheight = {wh}\nfx = {:?}\nfy = {:?}\ncx = {cx:?}\ncy = {cy:?}\n\n\
         [pose]\nrotation = [{}]\nposition = [{:?}, {:?}, {:?}]\n\n\
         [pattern]\nmarker_size = {:?}\nmarkers = [{}]\n\n[color]\npreset = \"red\"",
        photo.name,
        photo.licence,
        if b.variant.is_empty() {
            "on the photograph"
        } else {
            b.variant.as_str()
        },
        k.fx(),
        k.fy(),
        rows.join(", "),
        t.x,
        t.y,
        t.z,
        scenes::MARKER_M,
        markers.join(", ")
    );
    std::fs::write(file(".toml"), toml)?;
    let truth = match b.rcm_px {
        Some(p) => {
            let (u, v) = (p[0] - f64::from(x0), p[1] - f64::from(y0));
            let (az, el) = (
                ((u - cx) / k.fx()).atan().to_degrees(),
                ((cy - v) / k.fy()).atan().to_degrees(),
            );
            format!(
                "found = true\nrcm_px = [{u:?}, {v:?}]\nazimuth_deg = {az:?}\nelevation_deg = {el:?}\nmarker_size_px = {:?}\n",
                b.marker_px
            )
        }
        None => "found = false\n".to_string(),
    };
    std::fs::write(file(".truth.toml"), truth)?;
    Ok(())
}

/// The flight camera's whole frame, as a [`write_scene`] window: the scene kept
/// as the evaluation detects on it.
fn flight_frame() -> Result<(u32, u32), Box<dyn Error>> {
    let k = Camera::Flight.intrinsics()?;
    Ok((k.width(), k.height()))
}

/// Writes scene `SETID:POINT:INDEX` as a fixture `PATH.png`, `PATH.toml` (the
/// window's camera and the perturbed pose) and `PATH.truth.toml`, and prints the
/// scene's photograph, variant and truth; `full`: the whole frame rather than
/// the fixtures' window.
pub fn fixture(dir: &Path, spec: &str, seed: u64, full: bool) -> Result<(), Box<dyn Error>> {
    let parts: Vec<&str> = spec.splitn(4, ':').collect();
    let [set_id, point, index, path] = parts[..] else {
        return Err(format!("--photo-fixture {spec}: expected SET:POINT:INDEX:PATH").into());
    };
    let (set_id, point, index): (usize, usize, usize) =
        (set_id.parse()?, point.parse()?, index.parse()?);
    let photos = load(dir)?;
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let job = scene_job(&sets(), set_id, point, index, seed).map_err(|e| e.to_string())?;
    let b = build(&job, &photos, &pattern).map_err(|e| e.to_string())?;
    let scene = format!("P{set_id}:{point}:{index}");
    let photo = &photos[b.photo];
    let window = if full {
        flight_frame()?
    } else {
        FIXTURE_WINDOW
    };
    write_scene(Path::new(path), &b, photo, &pattern, &scene, window).map_err(|e| e.to_string())?;
    // The true pose, for reference: how far off the sidecar's is.
    let d = (b.pose.position() - b.noisy.position()).norm();
    println!(
        "{path}: {} ({}), {}, hidden {:?}, {:.1} px markers, sidecar pose {d:.2} m off",
        photo.name, photo.category, b.variant, b.hidden, b.marker_px
    );
    Ok(())
}

/// The bench frames' scenes, `(set id, points, indices)`: every set, the ends and
/// the middle of the size and blur ranges, several scenes of each single-point
/// set (consecutive indices cycle through the photographs, so every category is
/// in), the clutter-only set's included. 40 frames.
const BENCH_SCENES: [(usize, &[usize], usize); 7] = [
    (1, &[0, 2, 4, 6, 8], 2),
    (2, &[0, 2, 4, 6], 2),
    (3, &[0], 4),
    (4, &[0], 4),
    (5, &[0], 4),
    (6, &[0], 4),
    (7, &[0], 6),
];

/// Writes the bench frames ([`BENCH_SCENES`] under run seed `seed`) into `out`
/// at the flight camera's full 1280×720, each as `NAME.png` with `NAME.toml` and
/// `NAME.truth.toml` as a fixture, and `frames.tsv` listing what each shows.
pub fn bench_frames(dir: &Path, out: &Path, seed: u64) -> Result<(), Box<dyn Error>> {
    let photos = load(dir)?;
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let sets = sets();
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let mut list = Vec::new();
    for &(set_id, points, n) in &BENCH_SCENES {
        for &point in points {
            for index in 0..n {
                list.push((set_id, point, index));
            }
        }
    }
    let full = flight_frame()?;
    let rows: Vec<Result<String, String>> = list
        .par_iter()
        .map(|&(set_id, point, index)| {
            let job = scene_job(&sets, set_id, point, index, seed).map_err(|e| e.to_string())?;
            let b = build(&job, &photos, &pattern).map_err(|e| e.to_string())?;
            let photo = &photos[b.photo];
            // A file name without spaces or brackets ("rocket (night)" is
            // rocket_night).
            let plain: String = photo
                .name
                .split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
                .filter(|w| !w.is_empty())
                .collect::<Vec<_>>()
                .join("_");
            let name = format!("p{set_id}_{point:02}_{index:02}_{plain}");
            let scene = format!("P{set_id}:{point}:{index}");
            write_scene(&out.join(&name), &b, photo, &pattern, &scene, full)
                .map_err(|e| format!("{name}: {e}"))?;
            Ok(format!(
                "{name}\t{scene}\t{}\t{}\t{:.2}\t{}\t{}",
                photo.name,
                photo.category,
                b.marker_px,
                b.rcm_px.is_some(),
                b.variant
            ))
        })
        .collect();
    let mut tsv = String::from("name\tscene\tphoto\tcategory\tmarker_px\tpattern\tvariant\n");
    for r in rows {
        let _ = writeln!(tsv, "{}", r?);
    }
    std::fs::write(out.join("frames.tsv"), &tsv)?;
    eprintln!(
        "wrote {} frames ({}x{}) with sidecars to {}",
        list.len(),
        full.0,
        full.1,
        out.display()
    );
    Ok(())
}

/// Runs the photo sets and writes `OUT/photos.md` and `OUT/photos.csv`.
pub fn main(
    dir: &Path,
    out: &Path,
    per_point: usize,
    seed: u64,
    only: &[usize],
    dump: bool,
    budget: u64,
) -> Result<(), Box<dyn Error>> {
    let t0 = Instant::now();
    let photos = load(dir)?;
    eprintln!(
        "photos: {} photographs loaded in {:.1} s",
        photos.len(),
        t0.elapsed().as_secs_f64()
    );
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let sets = sets();
    let mut jobs = Vec::new();
    for (si, s) in sets.iter().enumerate() {
        if !only.is_empty() && !only.contains(&s.id) {
            continue;
        }
        for (pi, (_, cond)) in s.points.iter().enumerate() {
            for index in 0..per_point * s.factor {
                jobs.push(PJob {
                    set: si,
                    point: pi,
                    index,
                    // Offset from the terrain sets' seeds so no scene is shared.
                    seed: rng::scene_seed(seed ^ 0x5048_4f54, si as u64, pi as u64, index as u64),
                    cond: *cond,
                });
            }
        }
    }
    let dump_dir: Option<PathBuf> = dump.then(|| out.join("photo_frames"));
    if let Some(d) = &dump_dir {
        std::fs::create_dir_all(d)?;
    }
    let total = jobs.len();
    let done = AtomicUsize::new(0);
    let started = Instant::now();
    let outcomes: Vec<POutcome> = jobs
        .par_iter()
        .map(|j| {
            let o = run(j, &photos, &pattern, dump_dir.as_deref(), budget);
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            if k.is_multiple_of((total / 10).max(1)) {
                eprintln!(
                    "  {k}/{total} photo scenes, {:.0} s",
                    started.elapsed().as_secs_f64()
                );
            }
            o
        })
        .collect();
    let report = report(
        &sets,
        &photos,
        &outcomes,
        per_point,
        started.elapsed().as_secs_f64(),
        budget,
    );
    std::fs::write(out.join("photos.md"), &report)?;
    std::fs::write(out.join("photos.csv"), csv(&sets, &photos, &outcomes))?;
    print!("{report}");
    Ok(())
}

fn csv(sets: &[PSet], photos: &[Photo], o: &[POutcome]) -> String {
    let mut s = String::from(
        "set,point,index,photo,category,marker_px,truth_u,truth_v,hidden,variant,ours,ours_err_px,ours_reason,ours_inferred,ours_matched,ours_row_resolved,paper,paper_err_px,paper_reason,detect_ms,track_hit,track_ms,build_error\n",
    );
    for x in o {
        let f = |e: Option<f64>| e.map_or(String::new(), |e| format!("{e:.4}"));
        let _ =
            writeln!(
            s,
            "{},{},{},{},{},{:.2},{:.2},{:.2},{},\"{}\",{:?},{},{},{},{},{},{:?},{},{},{:.3},{},{},\"{}\"",
            sets[x.job.set].id,
            sets[x.job.set].points[x.job.point].0,
            x.job.index,
            photos.get(x.photo).map_or("", |p| p.name.as_str()),
            x.category,
            x.marker_px,
            x.truth.map_or(f64::NAN, |t| t[0]),
            x.truth.map_or(f64::NAN, |t| t[1]),
            x.hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join(" "),
            x.variant,
            x.ours.verdict,
            f(x.ours.err_px),
            x.ours.reason,
            x.ours.inferred,
            x.ours.matched,
            x.ours.row_resolved,
            x.paper.verdict,
            f(x.paper.err_px),
            x.paper.reason,
            x.detect_ms,
            x.track_hit.map_or(String::new(), |h| h.to_string()),
            x.track_ms.map_or(String::new(), |t| format!("{t:.3}")),
            x.build_error.clone().unwrap_or_default()
        );
    }
    s
}

#[derive(Default)]
struct Tally {
    n: usize,
    correct: usize,
    missed: usize,
    wrong: usize,
    error: usize,
}

impl Tally {
    fn add(&mut self, v: Verdict) {
        self.n += 1;
        match v {
            Verdict::Correct => self.correct += 1,
            Verdict::Missed => self.missed += 1,
            Verdict::Wrong => self.wrong += 1,
            Verdict::Error => self.error += 1,
        }
    }
    fn pct(&self, k: usize) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            100.0 * k as f64 / self.n as f64
        }
    }
    /// For a pattern-free set, "correct" is "not found".
    fn row(&self, absent: bool) -> String {
        if absent {
            format!(
                "{:.1} % not found, {:.1} % wrong",
                self.pct(self.missed),
                self.pct(self.wrong)
            )
        } else {
            format!(
                "{:.1} / {:.1} / {:.1}",
                self.pct(self.correct),
                self.pct(self.missed),
                self.pct(self.wrong)
            )
        }
    }
}

/// Tracking on the found scenes of `o`: window hits and the time of a window
/// hit; `None` when nothing was found.
fn track_line(o: &[&POutcome]) -> Option<String> {
    let tracked: Vec<&POutcome> = o
        .iter()
        .copied()
        .filter(|x| x.track_hit.is_some())
        .collect();
    if tracked.is_empty() {
        return None;
    }
    let hit_ms = |want: bool| {
        let mut v: Vec<f64> = tracked
            .iter()
            .filter(|x| x.track_hit == Some(want))
            .filter_map(|x| x.track_ms)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (hits, misses) = (hit_ms(true), hit_ms(false));
    let n = tracked.len();
    let mut line = format!(
        "`track` right after a `detect` that found the pattern, identical frame and pose: \
         window hits {}/{n} ({:.1} %)",
        hits.len(),
        100.0 * hits.len() as f64 / n as f64
    );
    if !hits.is_empty() {
        let _ = write!(
            line,
            "; window-hit time median {:.3} ms, p95 {:.3} ms, max {:.3} ms",
            percentile(&hits, 0.5),
            percentile(&hits, 0.95),
            hits.last().copied().unwrap_or(0.0)
        );
    }
    if !misses.is_empty() {
        let _ = write!(
            line,
            "; {} fell back to the full frame (median {:.2} ms)",
            misses.len(),
            percentile(&misses, 0.5)
        );
    }
    let _ = write!(
        line,
        " (median of {TRACK_REPEATS} calls per scene; scenes run in parallel, so times are indicative)."
    );
    Some(line)
}

/// The tables of one set: by point, by photograph category, why colormark
/// missed, and tracking.
fn set_report(s: &mut String, set: &PSet, of_set: &[&POutcome]) {
    let absent = set
        .points
        .first()
        .is_some_and(|p| p.1.kind == Kind::ClutterOnly);
    let _ = writeln!(s, "## {}\n", set.name);
    let _ = writeln!(
        s,
        "| point | n | colormark | paper's method | colormark median / max ms |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (pi, (label, _)) in set.points.iter().enumerate() {
        let (mut a, mut b) = (Tally::default(), Tally::default());
        let mut ms = Vec::new();
        for x in of_set.iter().filter(|x| x.job.point == pi) {
            a.add(x.ours.verdict);
            b.add(x.paper.verdict);
            ms.push(x.detect_ms);
        }
        ms.sort_by(f64::total_cmp);
        let _ = writeln!(
            s,
            "| {label} | {} | {} | {} | {:.2} / {:.2} |",
            a.n,
            a.row(absent),
            b.row(absent),
            percentile(&ms, 0.5),
            ms.last().copied().unwrap_or(0.0)
        );
    }
    // By photo category.
    let mut cats: BTreeMap<&str, (Tally, Tally)> = BTreeMap::new();
    for x in of_set {
        let e = cats.entry(x.category.as_str()).or_default();
        e.0.add(x.ours.verdict);
        e.1.add(x.paper.verdict);
    }
    let _ = writeln!(s, "\nBy photograph category:\n");
    let _ = writeln!(s, "| category | n | colormark | paper's method |");
    let _ = writeln!(s, "|---|---|---|---|");
    for (c, (a, b)) in &cats {
        let _ = writeln!(
            s,
            "| {c} | {} | {} | {} |",
            a.n,
            a.row(absent),
            b.row(absent)
        );
    }
    // Why colormark missed.
    let mut why: BTreeMap<&str, usize> = BTreeMap::new();
    for x in of_set.iter().filter(|x| x.ours.verdict == Verdict::Missed) {
        *why.entry(x.ours.reason.as_str()).or_default() += 1;
    }
    if !why.is_empty() && !absent {
        let list: Vec<String> = why.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(s, "\ncolormark's not-found reasons: {}", list.join(", "));
    }
    // Detections whose RCM a hidden row's edge decided (see
    // `Detection::hidden_row_resolved`), and how many of them are wrong.
    let read = of_set.iter().filter(|x| x.ours.row_resolved);
    let (n, wrong) = read.fold((0, 0), |(n, w), x| {
        (n + 1, w + usize::from(x.ours.verdict == Verdict::Wrong))
    });
    if n > 0 {
        let _ = writeln!(
            s,
            "\ncolormark's detections read from what hid a row (`hidden_row_resolved`): {n}, {wrong} of them wrong."
        );
    }
    if let Some(t) = track_line(of_set) {
        let _ = writeln!(s, "\n{t}");
    }
    let _ = writeln!(s);
}

fn report(
    sets: &[PSet],
    photos: &[Photo],
    o: &[POutcome],
    per_point: usize,
    wall_s: f64,
    budget: u64,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Real-photograph sets\n");
    let budget = if budget == u64::MAX {
        "no limit".to_string()
    } else {
        budget.to_string()
    };
    let _ = writeln!(
        s,
        "{} scenes ({} per point, ×factor per set) on {} photographs in {wall_s:.0} s. \
         Cells: correct / not found / wrong, % (correct: RCM within {CORRECT_PX} px of the truth), \
         the detector given the perturbed pose (≤ {}°, ≤ {} m); colormark's recovery \
         budget {budget} pixel visits.\n",
        o.len(),
        per_point,
        photos.len(),
        scenes::POSE_ERR_DEG,
        scenes::POSE_ERR_M
    );
    let build_errors = o.iter().filter(|x| x.build_error.is_some()).count();
    if build_errors > 0 {
        let _ = writeln!(
            s,
            "{build_errors} scenes could not be built (counted as errors).\n"
        );
    }
    for (si, set) in sets.iter().enumerate() {
        let of_set: Vec<&POutcome> = o.iter().filter(|x| x.job.set == si).collect();
        if !of_set.is_empty() {
            set_report(&mut s, set, &of_set);
        }
    }
    // RCM accuracy at 15 px and timing.
    let acc: Vec<f64> = {
        let mut v: Vec<f64> = o
            .iter()
            .filter(|x| x.job.cond.kind == Kind::Plain && x.job.cond.motion_r == 0.0)
            .filter(|x| (x.marker_px - OPERATING_PX).abs() < 1e-9)
            .filter(|x| x.ours.verdict == Verdict::Correct)
            .filter_map(|x| x.ours.err_px)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    if !acc.is_empty() {
        let _ = writeln!(
            s,
            "RCM error at 15 px (colormark, correct detections, n = {}): median {:.3} px, p95 {:.3} px.\n",
            acc.len(),
            percentile(&acc, 0.5),
            percentile(&acc, 0.95)
        );
    }
    let mut found: Vec<f64> = o
        .iter()
        .filter(|x| x.ours.verdict == Verdict::Correct || x.ours.verdict == Verdict::Wrong)
        .map(|x| x.detect_ms)
        .collect();
    let mut nf: Vec<f64> = o
        .iter()
        .filter(|x| x.ours.verdict == Verdict::Missed)
        .map(|x| x.detect_ms)
        .collect();
    found.sort_by(f64::total_cmp);
    nf.sort_by(f64::total_cmp);
    let line = |v: &[f64]| {
        format!(
            "n {}, median {:.2} ms, p95 {:.2} ms, max {:.2} ms, over 3 ms {}",
            v.len(),
            percentile(v, 0.5),
            percentile(v, 0.95),
            v.last().copied().unwrap_or(0.0),
            v.iter().filter(|&&t| t > 3.0).count()
        )
    };
    let _ = writeln!(
        s,
        "colormark `detect` time (scenes run in parallel, so only indicative): found {}; not found {}.\n",
        line(&found),
        line(&nf)
    );
    let all: Vec<&POutcome> = o.iter().collect();
    if let Some(t) = track_line(&all) {
        let _ = writeln!(s, "All sets: {t}\n");
    }
    let _ = writeln!(s, "Photographs:\n");
    let _ = writeln!(s, "| photo | category | licence |");
    let _ = writeln!(s, "|---|---|---|");
    for p in photos {
        let _ = writeln!(s, "| {} | {} | {} |", p.name, p.category, p.licence);
    }
    s
}
