//! Synthetic camera frames with known truth, for tests, benchmarks and fixtures.
//!
//! The pattern is drawn through the same camera model the detector uses
//! ([`crate::camera::project`]: `M_c = R·(M − T)`, pixel centres on integers, u right,
//! v down), so the truth is exact up to the image degradations asked for.
//!
//! Pipeline of [`render`]: background → clutter → markers (visible ones) → motion
//! blur → lens blur → gain → noise → quantise to 8 bits → optional JPEG round trip.
//! Every shape is a polygon whose exact area inside each pixel square is its
//! coverage, so edges are anti-aliased without sampling bias and the intensity
//! centroid of a marker is its true position.

// Bounds: Image sides are at most `MAX_RENDER_SIDE` (2^13) and clutter counts at most
// `MAX_CLUTTER`; pixel index arithmetic stays below 2^28.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

mod canvas;
mod clutter;
mod coverage;
mod rng;
mod terrain;
#[cfg(test)]
mod tests;

use image::RgbImage;
use nalgebra::{Point2, Rotation3, Unit, Vector3};

use crate::camera::{self, Intrinsics, Pose};
use crate::error::{Error, Result};
use crate::pattern::Pattern;
use canvas::{gaussian_blur, jpeg_round_trip, motion_blur, Canvas};
use clutter::paint_clutter;
use coverage::Pt;

/// The red of the fixtures' markers: hue ≈ 358°, saturation ≈ 0.84.
pub const MARKER_RED: [u8; 3] = [225, 35, 40];

/// Largest image side for which [`render`] accepts a square frame: the frame's
/// area may be at most `MAX_RENDER_SIDE²` pixels, which bounds the working buffers
/// (12 bytes per pixel per working buffer, 805 MB at the limit).
pub const MAX_RENDER_SIDE: u32 = 8192;

/// Most markers one scene may draw; bounds the work per frame.
pub const MAX_SCENE_MARKERS: usize = 1024;

/// Most clutter blobs (and, separately, large objects) one scene may draw.
pub const MAX_CLUTTER: usize = 100_000;

/// Largest clutter blob side or diameter in pixels.
pub const MAX_CLUTTER_SIZE_PX: f64 = 1024.0;

/// Upper bound on `count × size_max²` of the clutter, in px², so that drawing it
/// takes bounded time whatever the count and size.
pub const MAX_CLUTTER_AREA_PX2: f64 = 268_435_456.0;

/// Largest lens-blur σ in pixels (the kernel then spans 385 pixels).
pub const MAX_BLUR_SIGMA_PX: f64 = 64.0;

/// Longest motion blur in pixels (1024 samples per pixel at the limit).
pub const MAX_MOTION_BLUR_PX: f64 = 256.0;

/// Polygon sides used for a disc.
pub const DISC_SIDES: usize = 64;

/// Marker size of [`SceneSpec::flight`], metres (the paper's 2 m markers).
pub const FLIGHT_MARKER_SIZE_M: f64 = 2.0;

/// Marker pitch of [`SceneSpec::flight`], metres.
pub const FLIGHT_PITCH_M: f64 = 4.0;

/// Shape of a marker on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerShape {
    /// A square of side `marker_size_m`, sides along the scene's `plane_axes`.
    Square,
    /// A disc of diameter `marker_size_m` (drawn as an equal-area
    /// [`DISC_SIDES`]-gon).
    Disc,
}

/// One marker of a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Centre in world coordinates, metres.
    pub position: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Whether it is drawn; invisible markers still get truth pixels.
    pub visible: bool,
}

/// What lies under the pattern.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Background {
    /// One colour.
    Flat([u8; 3]),
    /// Procedural aerial terrain: fields in muted greens, browns and greys (a few
    /// ochre ones), hedges, woodland patches, multi-octave texture and a few
    /// straight roads. Deterministic in `seed`.
    Terrain {
        /// Seed of the layout.
        seed: u64,
    },
}

/// Distractors of the marker colour, drawn in image space over the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clutter {
    /// Number of small blobs (squares, discs, ellipses); at most [`MAX_CLUTTER`].
    pub count: usize,
    /// Range of blob size (side or diameter) in pixels, `(min, max)`.
    pub size_px: (f64, f64),
    /// Seed of positions, shapes and sizes.
    pub seed: u64,
    /// Nominal colour; each blob gets a brightness between 80 % and 105 % of it.
    pub rgb: [u8; 3],
    /// Centre (pixels) and radius (pixels) of a disc no clutter touches, so that
    /// clutter sits beside the pattern rather than on it.
    pub keep_out: Option<([f64; 2], f64)>,
    /// Number of large objects (rectangles or discs, 40-150 px) of the same colour;
    /// at most [`MAX_CLUTTER`].
    pub large_objects: usize,
}

/// Linear motion blur: the frame averaged along a segment centred on each pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBlur {
    /// Segment length in pixels (the paper's Eq. 10: `R ×` image width); at most
    /// [`MAX_MOTION_BLUR_PX`].
    pub length_px: f64,
    /// Direction, degrees from the image's +u axis towards +v.
    pub angle_deg: f64,
}

/// Everything that determines a synthetic frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Camera intrinsics; also the frame size.
    pub intrinsics: Intrinsics,
    /// Camera pose.
    pub pose: Pose,
    /// Markers; index 0 is the RCM.
    pub markers: Vec<Marker>,
    /// Side of a square or diameter of a disc, metres.
    pub marker_size_m: f64,
    /// Marker shape.
    pub shape: MarkerShape,
    /// World directions along which a square's sides run; the markers lie in the
    /// plane they span. Normalised and made orthogonal (the second against the
    /// first) before use.
    pub plane_axes: ([f64; 3], [f64; 3]),
    /// Background.
    pub background: Background,
    /// Red distractors, if any.
    pub clutter: Option<Clutter>,
    /// Gaussian lens blur σ in pixels (0 = none); at most [`MAX_BLUR_SIGMA_PX`].
    pub lens_blur_sigma_px: f64,
    /// Linear motion blur, if any.
    pub motion_blur: Option<MotionBlur>,
    /// Additive Gaussian sensor noise σ on the 0-255 scale.
    pub noise_sigma: f64,
    /// Brightness multiplier (1 = none).
    pub gain: f64,
    /// JPEG quality 1-100 for an encode-decode round trip, if any.
    pub jpeg_quality: Option<u8>,
    /// Seed of the sensor noise.
    pub seed: u64,
}

/// What the frame shows, exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Projected RCM centre, pixels.
    pub rcm_px: [f64; 2],
    /// Projected marker centres in the order of [`SceneSpec::markers`].
    pub markers_px: Vec<[f64; 2]>,
    /// `fx × marker_size / depth` of the RCM, pixels.
    pub marker_size_px: f64,
    /// `atan((x − cx)/fx)` of the RCM, degrees.
    pub azimuth_deg: f64,
    /// `atan((cy − y)/fy)` of the RCM, degrees.
    pub elevation_deg: f64,
}

/// A rendered frame and its truth.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The frame.
    pub image: RgbImage,
    /// The truth.
    pub truth: Truth,
}

impl SceneSpec {
    /// The flight camera of the paper's Table 1 (f = 50 mm, pixel 3.45 µm, so
    /// fx = fy ≈ 14492.75 px; 1280×720, cx = 639.5, cy = 359.5) over the 3×3 grid
    /// of [`Pattern::grid3x3`] (2 m markers, 4 m pitch, world z = 0 plane, RCM at the
    /// origin), all markers [`MARKER_RED`] squares on a [`Background::Terrain`].
    ///
    /// The camera is placed so that the RCM's depth is `fx × 2 m / marker_px` (its
    /// drawn size is then `marker_px`) and the RCM lands on pixel `rcm_px`. With
    /// zero tilt the camera looks straight down (world +x right, +y up in the
    /// image); `tilt_deg` turns the view about the in-plane axis at `tilt_axis_deg`
    /// from world +x, so the plane is seen obliquely; `roll_deg` then rolls the
    /// camera about its optical axis (positive turns the scene clockwise).
    /// No blur, noise or clutter; set those fields afterwards.
    ///
    /// # Errors
    /// A non-finite argument, a `marker_px` that is not positive, or
    /// `|tilt_deg| ≥ 90` (the camera would be in or under the plane).
    pub fn flight(
        marker_px: f64,
        rcm_px: [f64; 2],
        roll_deg: f64,
        tilt_deg: f64,
        tilt_axis_deg: f64,
    ) -> Result<SceneSpec> {
        if !(marker_px.is_finite() && marker_px > 0.0) {
            return Err(Error::InvalidParameter {
                field: "marker_px",
                value: marker_px,
                expected: "finite and positive",
            });
        }
        finite("rcm_px", rcm_px[0])?;
        finite("rcm_px", rcm_px[1])?;
        finite("roll_deg", roll_deg)?;
        finite("tilt_axis_deg", tilt_axis_deg)?;
        if !(tilt_deg.is_finite() && tilt_deg.abs() < 90.0) {
            return Err(Error::InvalidParameter {
                field: "tilt_deg",
                value: tilt_deg,
                expected: "|tilt_deg| < 90",
            });
        }
        let k = Intrinsics::from_sensor(1280, 720, 50.0, 0.00345)?;
        let pattern = Pattern::grid3x3(FLIGHT_MARKER_SIZE_M, FLIGHT_PITCH_M)?;
        let rcm = pattern
            .markers()
            .first()
            .copied()
            .unwrap_or_else(Vector3::zeros);

        let a = tilt_axis_deg.to_radians();
        let axis = Unit::new_normalize(Vector3::new(a.cos(), a.sin(), 0.0));
        let tilt = Rotation3::from_axis_angle(&axis, tilt_deg.to_radians());
        // Tilting the view and its "up" together is a nadir view of a tilted plane.
        let view = tilt * Vector3::z();
        let up = tilt * Vector3::y();

        // Camera-frame ray through rcm_px with z = 1: placing the RCM at depth
        // `depth` along it puts it on rcm_px at exactly the requested size.
        // The flight camera has no distortion, so every finite pixel has a ray.
        let ray = k
            .unproject(&Point2::new(rcm_px[0], rcm_px[1]))
            .ok_or(Error::NonFinite {
                field: "rcm_px",
                value: rcm_px[0] + rcm_px[1],
            })?;
        let depth = k.fx() * FLIGHT_MARKER_SIZE_M / marker_px;
        let dist = depth * ray.norm();
        let position = rcm + view * dist;
        let base = Pose::look_at(position.into(), rcm.into(), up.into(), roll_deg)?;
        // `base` sends the RCM to the optical axis; turn the axis onto the ray.
        let turn =
            Rotation3::rotation_between(&Vector3::z(), &ray).unwrap_or_else(Rotation3::identity);
        let pose = Pose::new(turn.matrix() * base.rotation(), position)?;

        let markers = pattern
            .markers()
            .iter()
            .map(|m| Marker {
                position: [m.x, m.y, m.z],
                rgb: MARKER_RED,
                visible: true,
            })
            .collect();
        Ok(SceneSpec {
            intrinsics: k,
            pose,
            markers,
            marker_size_m: FLIGHT_MARKER_SIZE_M,
            shape: MarkerShape::Square,
            plane_axes: ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            background: Background::Terrain { seed: 1 },
            clutter: None,
            lens_blur_sigma_px: 0.0,
            motion_blur: None,
            noise_sigma: 0.0,
            gain: 1.0,
            jpeg_quality: None,
            seed: 0,
        })
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::NonFinite { field, value })
    }
}

fn in_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    expected: &'static str,
) -> Result<f64> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            field,
            value,
            expected,
        })
    }
}

/// Renders a scene.
///
/// # Errors
/// A frame of more than [`MAX_RENDER_SIDE`]² pixels ([`Error::FrameTooLarge`]); a
/// marker (or a corner of one drawn) on or behind the camera plane
/// ([`Error::RcmBehindCamera`], [`Error::MarkerBehindCamera`]); non-finite numbers
/// ([`Error::NonFinite`]); no markers, too many markers or clutter, or a blur,
/// noise, gain or JPEG quality out of range ([`Error::InvalidParameter`]); a bad
/// marker size ([`Error::InvalidMarkerSize`]).
pub fn render(spec: &SceneSpec) -> Result<Scene> {
    validate(spec)?;
    let k = &spec.intrinsics;
    let (w, h) = (k.width() as usize, k.height() as usize);
    let truth = truth(spec)?;
    let outlines = marker_outlines(spec)?;

    let mut canvas = Canvas::new(w, h);
    match spec.background {
        Background::Flat(rgb) => canvas.fill(to_f32(rgb)),
        Background::Terrain { seed } => terrain::paint(&mut canvas, seed, k),
    }
    if let Some(c) = &spec.clutter {
        paint_clutter(&mut canvas, c);
    }
    for (poly, rgb) in &outlines {
        canvas.paint_polygon(poly, *rgb);
    }
    if let Some(mb) = &spec.motion_blur {
        canvas = motion_blur(&canvas, mb.length_px, mb.angle_deg);
    }
    if spec.lens_blur_sigma_px > 0.0 {
        canvas = gaussian_blur(&canvas, spec.lens_blur_sigma_px);
    }
    canvas.gain_and_noise(spec.gain, spec.noise_sigma, spec.seed);
    let mut image = canvas.quantise()?;
    if let Some(q) = spec.jpeg_quality {
        image = jpeg_round_trip(&image, q)?;
    }
    Ok(Scene { image, truth })
}

fn validate(spec: &SceneSpec) -> Result<()> {
    let k = &spec.intrinsics;
    let area = u64::from(k.width()) * u64::from(k.height());
    let max = u64::from(MAX_RENDER_SIDE) * u64::from(MAX_RENDER_SIDE);
    if area > max {
        return Err(Error::FrameTooLarge {
            width: k.width(),
            height: k.height(),
            max: MAX_RENDER_SIDE,
        });
    }
    if spec.markers.is_empty() || spec.markers.len() > MAX_SCENE_MARKERS {
        return Err(Error::InvalidParameter {
            field: "markers",
            value: spec.markers.len() as f64,
            expected: "between 1 (the RCM) and MAX_SCENE_MARKERS markers",
        });
    }
    for m in &spec.markers {
        for &c in &m.position {
            finite("marker position", c)?;
        }
    }
    if !(spec.marker_size_m.is_finite() && spec.marker_size_m > 0.0) {
        return Err(Error::InvalidMarkerSize {
            value: spec.marker_size_m,
        });
    }
    for &c in spec.plane_axes.0.iter().chain(spec.plane_axes.1.iter()) {
        finite("plane_axes", c)?;
    }
    plane_basis(spec.plane_axes)?;
    if let Some(c) = &spec.clutter {
        validate_clutter(c)?;
    }
    in_range(
        "lens_blur_sigma_px",
        spec.lens_blur_sigma_px,
        0.0,
        MAX_BLUR_SIGMA_PX,
        "0 ≤ σ ≤ MAX_BLUR_SIGMA_PX",
    )?;
    if let Some(mb) = &spec.motion_blur {
        in_range(
            "motion_blur.length_px",
            mb.length_px,
            0.0,
            MAX_MOTION_BLUR_PX,
            "0 ≤ length ≤ MAX_MOTION_BLUR_PX",
        )?;
        finite("motion_blur.angle_deg", mb.angle_deg)?;
    }
    in_range("noise_sigma", spec.noise_sigma, 0.0, 255.0, "0 ≤ σ ≤ 255")?;
    in_range("gain", spec.gain, 0.0, 255.0, "0 ≤ gain ≤ 255")?;
    if let Some(q) = spec.jpeg_quality {
        in_range(
            "jpeg_quality",
            f64::from(q),
            1.0,
            100.0,
            "1 ≤ quality ≤ 100",
        )?;
    }
    Ok(())
}

fn validate_clutter(c: &Clutter) -> Result<()> {
    for (field, n) in [
        ("clutter.count", c.count),
        ("clutter.large_objects", c.large_objects),
    ] {
        if n > MAX_CLUTTER {
            return Err(Error::InvalidParameter {
                field,
                value: n as f64,
                expected: "at most MAX_CLUTTER",
            });
        }
    }
    let (lo, hi) = c.size_px;
    in_range(
        "clutter.size_px",
        lo,
        f64::MIN_POSITIVE,
        MAX_CLUTTER_SIZE_PX,
        "0 < min ≤ max ≤ MAX_CLUTTER_SIZE_PX",
    )?;
    in_range(
        "clutter.size_px",
        hi,
        lo,
        MAX_CLUTTER_SIZE_PX,
        "0 < min ≤ max ≤ MAX_CLUTTER_SIZE_PX",
    )?;
    let ink = c.count as f64 * hi * hi;
    if ink > MAX_CLUTTER_AREA_PX2 {
        return Err(Error::InvalidParameter {
            field: "clutter",
            value: ink,
            expected: "count × size_max² ≤ MAX_CLUTTER_AREA_PX2",
        });
    }
    if let Some((centre, radius)) = c.keep_out {
        finite("clutter.keep_out", centre[0])?;
        finite("clutter.keep_out", centre[1])?;
        in_range(
            "clutter.keep_out radius",
            radius,
            0.0,
            f64::MAX,
            "finite and ≥ 0",
        )?;
    }
    Ok(())
}

/// Orthonormal basis of the marker plane from the spec's axes.
fn plane_basis(axes: ([f64; 3], [f64; 3])) -> Result<(Vector3<f64>, Vector3<f64>)> {
    let a = Vector3::from(axes.0);
    let b = Vector3::from(axes.1);
    let an = a.norm();
    if !(an.is_finite() && an > 1e-12) {
        return Err(Error::InvalidParameter {
            field: "plane_axes",
            value: an,
            expected: "non-zero, non-parallel axes",
        });
    }
    let e1 = a / an;
    let b = b - e1 * e1.dot(&b);
    let bn = b.norm();
    // Relative to |b| so that the test does not depend on the axes' scale.
    if !(bn.is_finite() && bn > 1e-9 * Vector3::from(axes.1).norm()) || bn == 0.0 {
        return Err(Error::InvalidParameter {
            field: "plane_axes",
            value: bn,
            expected: "non-zero, non-parallel axes",
        });
    }
    Ok((e1, b / bn))
}

fn truth(spec: &SceneSpec) -> Result<Truth> {
    let k = &spec.intrinsics;
    let mut markers_px = Vec::with_capacity(spec.markers.len());
    let mut rcm_depth = 0.0;
    for (i, m) in spec.markers.iter().enumerate() {
        let c = spec.pose.to_camera(&Vector3::from(m.position));
        let p = k.project(&c).ok_or(if i == 0 {
            Error::RcmBehindCamera { depth_m: c.z }
        } else {
            Error::MarkerBehindCamera {
                index: i,
                depth_m: c.z,
            }
        })?;
        if i == 0 {
            rcm_depth = c.z;
        }
        markers_px.push([p.x, p.y]);
    }
    let rcm_px = markers_px.first().copied().unwrap_or([k.cx(), k.cy()]);
    let marker_size_px = finite("marker_size_px", k.fx() * spec.marker_size_m / rcm_depth)?;
    // Eq. (7)-(8) of the true ray: through a distorting lens that is the pinhole
    // pixel of the RCM, not the pixel where it appears.
    let ideal_px = if k.distortion().is_none() {
        rcm_px
    } else {
        let c = spec.pose.to_camera(&Vector3::from(
            spec.markers.first().map_or([0.0; 3], |m| m.position),
        ));
        [k.fx() * c.x / c.z + k.cx(), k.fy() * c.y / c.z + k.cy()]
    };
    Ok(Truth {
        rcm_px,
        markers_px,
        marker_size_px,
        azimuth_deg: ((ideal_px[0] - k.cx()) / k.fx()).atan().to_degrees(),
        elevation_deg: ((k.cy() - ideal_px[1]) / k.fy()).atan().to_degrees(),
    })
}

/// Image-space outlines of the visible markers, with their colours.
fn marker_outlines(spec: &SceneSpec) -> Result<Vec<(Vec<Pt>, [f32; 3])>> {
    let (e1, e2) = plane_basis(spec.plane_axes)?;
    let half = spec.marker_size_m / 2.0;
    let local: Vec<(f64, f64)> = match spec.shape {
        MarkerShape::Square => vec![(half, half), (-half, half), (-half, -half), (half, -half)],
        MarkerShape::Disc => ngon(half * equal_area_scale(DISC_SIDES), DISC_SIDES),
    };
    let distorted = !spec.intrinsics.distortion().is_none();
    let mut out = Vec::new();
    for (i, m) in spec.markers.iter().enumerate().filter(|(_, m)| m.visible) {
        let centre = Vector3::from(m.position);
        let project = |a: f64, b: f64| -> Result<Pt> {
            let world = centre + e1 * a + e2 * b;
            let Some(p) = camera::project(&spec.intrinsics, &spec.pose, &world) else {
                let depth_m = spec.pose.to_camera(&world).z;
                return Err(if i == 0 {
                    Error::RcmBehindCamera { depth_m }
                } else {
                    Error::MarkerBehindCamera { index: i, depth_m }
                });
            };
            Ok([p.x, p.y])
        };
        let mut poly = Vec::with_capacity(local.len());
        for (j, &(a, b)) in local.iter().enumerate() {
            let start = project(a, b)?;
            poly.push(start);
            if !distorted {
                continue;
            }
            // A lens bends the image of a straight edge: the edge is drawn as
            // chords of at most `MAX_CHORD_PX`, each end projected exactly.
            let (a1, b1) = local.get((j + 1) % local.len()).copied().unwrap_or((a, b));
            let end = project(a1, b1)?;
            let len = (end[0] - start[0]).hypot(end[1] - start[1]);
            let n = (len / MAX_CHORD_PX).ceil().clamp(1.0, MAX_CHORDS_PER_EDGE);
            let steps = n as usize;
            for s in 1..steps {
                let t = s as f64 / n;
                poly.push(project(a + t * (a1 - a), b + t * (b1 - b))?);
            }
        }
        out.push((poly, to_f32(m.rgb)));
    }
    Ok(out)
}

/// Longest chord of a marker edge drawn through a distorting lens, pixels. A
/// chord of length `l` on a curve of curvature `κ` is off it by `κ·l²/8`; the
/// image of a straight edge through the wide-angle and fisheye lenses of the
/// evaluation curves by less than 10⁻² per pixel, so 1 px chords stay within
/// 2·10⁻³ px of the true outline, a fraction of the coverage quantisation.
const MAX_CHORD_PX: f64 = 1.0;
/// Chords per edge at most: a marker edge hundreds of pixels long is far
/// larger than any the detector is sized for, and this bounds the polygon.
const MAX_CHORDS_PER_EDGE: f64 = 256.0;

/// Vertices of a regular n-gon of circumradius `r` about the origin, anticlockwise.
fn ngon(r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            (r * t.cos(), r * t.sin())
        })
        .collect()
}

/// Circumradius factor that gives an n-gon the area of the circle of radius 1:
/// `(n/2)·R²·sin(2π/n) = π`.
fn equal_area_scale(n: usize) -> f64 {
    let n = n.max(3) as f64;
    (std::f64::consts::TAU / (n * (std::f64::consts::TAU / n).sin())).sqrt()
}

fn to_f32(rgb: [u8; 3]) -> [f32; 3] {
    rgb.map(f32::from)
}
