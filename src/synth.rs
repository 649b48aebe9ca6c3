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

use image::RgbImage;
use nalgebra::{Point2, Rotation3, Unit, Vector3};
use rayon::prelude::*;

use crate::camera::{self, Intrinsics, Pose};
use crate::error::{Error, Result};
use crate::pattern::Pattern;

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

/// Size of large clutter objects in pixels.
const LARGE_OBJECT_PX: (f64, f64) = (40.0, 150.0);

/// Placement attempts per clutter blob before it is dropped; keeps a keep-out
/// zone that covers the whole frame from looping forever.
const PLACEMENT_ATTEMPTS: usize = 64;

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
        let ray = k.unproject(&Point2::new(rcm_px[0], rcm_px[1]));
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

    let mut frame = Frame::new(w, h);
    match spec.background {
        Background::Flat(rgb) => frame.fill(to_f32(rgb)),
        Background::Terrain { seed } => terrain::paint(&mut frame, seed),
    }
    if let Some(c) = &spec.clutter {
        paint_clutter(&mut frame, c);
    }
    for (poly, rgb) in &outlines {
        frame.paint_polygon(poly, *rgb);
    }
    if let Some(mb) = &spec.motion_blur {
        frame = motion_blur(&frame, mb.length_px, mb.angle_deg);
    }
    if spec.lens_blur_sigma_px > 0.0 {
        frame = gaussian_blur(&frame, spec.lens_blur_sigma_px);
    }
    frame.gain_and_noise(spec.gain, spec.noise_sigma, spec.seed);
    let mut image = frame.quantise()?;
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
    Ok(Truth {
        rcm_px,
        markers_px,
        marker_size_px,
        azimuth_deg: ((rcm_px[0] - k.cx()) / k.fx()).atan().to_degrees(),
        elevation_deg: ((k.cy() - rcm_px[1]) / k.fy()).atan().to_degrees(),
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
    let mut out = Vec::new();
    for (i, m) in spec.markers.iter().enumerate().filter(|(_, m)| m.visible) {
        let centre = Vector3::from(m.position);
        let mut poly = Vec::with_capacity(local.len());
        for &(a, b) in &local {
            let world = centre + e1 * a + e2 * b;
            let Some(p) = camera::project(&spec.intrinsics, &spec.pose, &world) else {
                let depth_m = spec.pose.to_camera(&world).z;
                return Err(if i == 0 {
                    Error::RcmBehindCamera { depth_m }
                } else {
                    Error::MarkerBehindCamera { index: i, depth_m }
                });
            };
            poly.push([p.x, p.y]);
        }
        out.push((poly, to_f32(m.rgb)));
    }
    Ok(out)
}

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

// ---------------------------------------------------------------------------
// Exact polygon coverage.

/// An image point (u, v).
type Pt = [f64; 2];

#[derive(Clone, Copy)]
enum Axis {
    U,
    V,
}

fn coord(p: &Pt, axis: Axis) -> f64 {
    match axis {
        Axis::U => p[0],
        Axis::V => p[1],
    }
}

/// Sutherland–Hodgman against one axis-aligned half-plane: keeps the part with
/// `coord ≤ bound` (`below`) or `coord ≥ bound`.
fn clip(input: &[Pt], out: &mut Vec<Pt>, axis: Axis, bound: f64, below: bool) {
    out.clear();
    let inside = |p: &Pt| {
        if below {
            coord(p, axis) <= bound
        } else {
            coord(p, axis) >= bound
        }
    };
    let Some(&last) = input.last() else { return };
    let mut prev = last;
    for &cur in input {
        match (inside(&prev), inside(&cur)) {
            (true, true) => out.push(cur),
            (true, false) => out.push(crossing(&prev, &cur, axis, bound)),
            (false, true) => {
                out.push(crossing(&prev, &cur, axis, bound));
                out.push(cur);
            }
            (false, false) => {}
        }
        prev = cur;
    }
}

/// Where segment a-b meets the line `coord = bound`; the clipped coordinate is
/// set exactly so that adjacent pixels share their boundary.
fn crossing(a: &Pt, b: &Pt, axis: Axis, bound: f64) -> Pt {
    let (ca, cb) = (coord(a, axis), coord(b, axis));
    let d = cb - ca;
    let t = if d != 0.0 { (bound - ca) / d } else { 0.0 };
    match axis {
        Axis::U => [bound, a[1] + t * (b[1] - a[1])],
        Axis::V => [a[0] + t * (b[0] - a[0]), bound],
    }
}

/// Shoelace area (unsigned), taken about the first vertex to avoid cancellation
/// between large absolute coordinates.
fn area(poly: &[Pt]) -> f64 {
    let Some(o) = poly.first() else { return 0.0 };
    let mut s = 0.0;
    for w in poly.windows(2).skip(1) {
        if let [a, b] = w {
            s += (a[0] - o[0]) * (b[1] - o[1]) - (b[0] - o[0]) * (a[1] - o[1]);
        }
    }
    (s / 2.0).abs()
}

/// Calls `f(u, v, coverage)` for every pixel of a `width × height` frame that a
/// convex polygon covers, with the exact covered fraction of the pixel square.
fn for_each_coverage(
    poly: &[Pt],
    width: usize,
    height: usize,
    mut f: impl FnMut(usize, usize, f64),
) {
    if poly.len() < 3 || width == 0 || height == 0 || !poly.iter().flatten().all(|c| c.is_finite())
    {
        return;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in poly {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let (wf, hf) = ((width - 1) as f64, (height - 1) as f64);
    if hi[0] < -0.5 || hi[1] < -0.5 || lo[0] > wf + 0.5 || lo[1] > hf + 0.5 {
        return;
    }
    let first = |x: f64, max: f64| (x + 0.5).floor().clamp(0.0, max) as usize;
    let (v0, v1) = (first(lo[1], hf), first(hi[1], hf));
    let (mut tmp, mut strip, mut cell) = (Vec::new(), Vec::new(), Vec::new());
    for v in v0..=v1 {
        let vc = v as f64;
        clip(poly, &mut tmp, Axis::V, vc - 0.5, false);
        clip(&tmp, &mut strip, Axis::V, vc + 0.5, true);
        if strip.len() < 3 {
            continue;
        }
        let (sl, sh) = strip
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p[0]), h.max(p[0]))
            });
        if sh < -0.5 || sl > wf + 0.5 {
            continue;
        }
        for u in first(sl, wf)..=first(sh, wf) {
            let uc = u as f64;
            clip(&strip, &mut tmp, Axis::U, uc - 0.5, false);
            clip(&tmp, &mut cell, Axis::U, uc + 0.5, true);
            let a = area(&cell);
            if a > 0.0 {
                f(u, v, a.min(1.0));
            }
        }
    }
}

// ---------------------------------------------------------------------------
// Working frame.

/// Interleaved RGB in f32, 0-255 scale.
struct Frame {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Frame {
    fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width.saturating_mul(height).saturating_mul(3)],
        }
    }

    fn fill(&mut self, rgb: [f32; 3]) {
        for px in self.data.chunks_exact_mut(3) {
            px.copy_from_slice(&rgb);
        }
    }

    /// Composites a convex polygon with its coverage as opacity.
    fn paint_polygon(&mut self, poly: &[Pt], rgb: [f32; 3]) {
        let (w, h) = (self.width, self.height);
        let data = &mut self.data;
        for_each_coverage(poly, w, h, |u, v, cov| {
            let i = (v * w + u) * 3;
            if let Some(px) = data.get_mut(i..i + 3) {
                let c = cov as f32;
                for (p, m) in px.iter_mut().zip(rgb) {
                    *p += c * (m - *p);
                }
            }
        });
    }

    fn gain_and_noise(&mut self, gain: f64, sigma: f64, seed: u64) {
        let (g, row_len) = (gain as f32, self.width * 3);
        if row_len == 0 {
            return;
        }
        self.data
            .par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(y, row)| {
                // One stream per row keeps the result independent of thread count.
                let mut rng = SplitMix64::new(hash2(seed, y as i64, 0x6e6f697365));
                for p in row.iter_mut() {
                    *p *= g;
                    if sigma > 0.0 {
                        *p += (sigma * rng.normal()) as f32;
                    }
                }
            });
    }

    fn quantise(&self) -> Result<RgbImage> {
        let bytes: Vec<u8> = self
            .data
            .iter()
            .map(|&x| x.round().clamp(0.0, 255.0) as u8)
            .collect();
        let (w, h) = (self.width as u32, self.height as u32);
        RgbImage::from_raw(w, h, bytes).ok_or(Error::ZeroSize {
            width: w,
            height: h,
        })
    }

    /// Bilinear sample of channel `c` at (x, y), clamped to the frame.
    fn bilinear(&self, x: f64, y: f64, c: usize) -> f32 {
        let (wf, hf) = ((self.width - 1) as f64, (self.height - 1) as f64);
        let (x, y) = (x.clamp(0.0, wf), y.clamp(0.0, hf));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let at = |xx: usize, yy: usize| {
            self.data
                .get((yy * self.width + xx) * 3 + c)
                .copied()
                .unwrap_or(0.0)
        };
        let top = at(x0, y0) + fx * (at(x1, y0) - at(x0, y0));
        let bot = at(x0, y1) + fx * (at(x1, y1) - at(x0, y1));
        top + fy * (bot - top)
    }
}

/// Box blur along a segment of `length` px centred on each pixel, sampled at 4
/// points per pixel of length with bilinear interpolation (sub-pixel lengths
/// included), clamping at the border.
fn motion_blur(src: &Frame, length: f64, angle_deg: f64) -> Frame {
    if length.is_nan() || length <= 0.0 || src.width == 0 || src.height == 0 {
        return Frame {
            width: src.width,
            height: src.height,
            data: src.data.clone(),
        };
    }
    let n = ((4.0 * length).ceil() as usize).max(1);
    let (s, c) = angle_deg.to_radians().sin_cos();
    let offsets: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let t = -length / 2.0 + (k as f64 + 0.5) * length / n as f64;
            (t * c, t * s)
        })
        .collect();
    let inv = 1.0 / n as f32;
    let mut out = Frame::new(src.width, src.height);
    let w = src.width;
    out.data
        .par_chunks_mut(w * 3)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                for (ch, p) in px.iter_mut().enumerate() {
                    let sum: f32 = offsets
                        .iter()
                        .map(|&(dx, dy)| src.bilinear(x as f64 + dx, y as f64 + dy, ch))
                        .sum();
                    *p = sum * inv;
                }
            }
        });
    out
}

/// Separable Gaussian blur, kernel radius ⌈3σ⌉, clamping at the border.
fn gaussian_blur(src: &Frame, sigma: f64) -> Frame {
    let (w, h) = (src.width, src.height);
    if w == 0 || h == 0 {
        return Frame {
            width: w,
            height: h,
            data: src.data.clone(),
        };
    }
    let r = (3.0 * sigma).ceil().max(1.0) as usize;
    let mut kernel: Vec<f32> = (0..=2 * r)
        .map(|i| {
            let d = i as f64 - r as f64;
            (-d * d / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let total: f32 = kernel.iter().sum();
    for k in &mut kernel {
        *k /= total;
    }
    let row_len = w * 3;
    let mut tmp = Frame::new(w, h);
    tmp.data
        .par_chunks_mut(row_len)
        .zip(src.data.par_chunks(row_len))
        .for_each(|(dst, srow)| {
            for x in 0..w {
                for ch in 0..3 {
                    let mut acc = 0.0;
                    for (i, &kv) in kernel.iter().enumerate() {
                        let xi = (x + i).saturating_sub(r).min(w - 1);
                        acc += kv * srow.get(xi * 3 + ch).copied().unwrap_or(0.0);
                    }
                    if let Some(d) = dst.get_mut(x * 3 + ch) {
                        *d = acc;
                    }
                }
            }
        });
    let mut out = Frame::new(w, h);
    out.data
        .par_chunks_mut(row_len)
        .enumerate()
        .for_each(|(y, dst)| {
            for (i, &kv) in kernel.iter().enumerate() {
                let yi = (y + i).saturating_sub(r).min(h - 1);
                if let Some(srow) = tmp.data.get(yi * row_len..(yi + 1) * row_len) {
                    for (d, s) in dst.iter_mut().zip(srow) {
                        *d += kv * s;
                    }
                }
            }
        });
    out
}

fn jpeg_round_trip(image: &RgbImage, quality: u8) -> Result<RgbImage> {
    let bad = |_| Error::InvalidParameter {
        field: "jpeg_quality",
        value: f64::from(quality),
        expected: "a quality at which the frame encodes and decodes as JPEG",
    };
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .encode_image(image)
        .map_err(bad)?;
    Ok(
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .map_err(bad)?
            .to_rgb8(),
    )
}

// ---------------------------------------------------------------------------
// Clutter.

fn paint_clutter(frame: &mut Frame, c: &Clutter) {
    let mut rng = SplitMix64::new(c.seed);
    let (w, h) = (frame.width as f64, frame.height as f64);
    let base = to_f32(c.rgb);
    let jobs =
        std::iter::repeat_n(false, c.count).chain(std::iter::repeat_n(true, c.large_objects));
    for large in jobs {
        let (lo, hi) = if large { LARGE_OBJECT_PX } else { c.size_px };
        let size = rng.range(lo, hi);
        let angle = rng.range(0.0, std::f64::consts::PI);
        let kind = rng.next_u64() % 3;
        let aspect = rng.range(0.45, 1.0);
        let shade = rng.range(0.8, 1.05) as f32;
        // Rectangles reach furthest: half the diagonal of a size × size square.
        let reach = size * std::f64::consts::FRAC_1_SQRT_2;
        let mut centre = None;
        for _ in 0..PLACEMENT_ATTEMPTS {
            let p = [rng.range(0.0, w), rng.range(0.0, h)];
            let clear = c.keep_out.is_none_or(|(k, r)| {
                ((p[0] - k[0]).powi(2) + (p[1] - k[1]).powi(2)).sqrt() >= r + reach
            });
            if clear {
                centre = Some(p);
                break;
            }
        }
        let Some(p) = centre else { continue };
        let half = size / 2.0;
        let local: Vec<(f64, f64)> = match (large, kind) {
            (false, 0) => vec![(half, half), (-half, half), (-half, -half), (half, -half)],
            (true, 0) | (true, 2) => {
                let b = half * aspect;
                vec![(half, b), (-half, b), (-half, -b), (half, -b)]
            }
            (false, 1) | (true, 1) => ngon(half * equal_area_scale(DISC_SIDES), DISC_SIDES),
            _ => ngon(half * equal_area_scale(DISC_SIDES), DISC_SIDES)
                .into_iter()
                .map(|(x, y)| (x, y * aspect))
                .collect(),
        };
        let (s, co) = angle.sin_cos();
        let poly: Vec<Pt> = local
            .iter()
            .map(|&(x, y)| [p[0] + co * x - s * y, p[1] + s * x + co * y])
            .collect();
        frame.paint_polygon(&poly, base.map(|v| (v * shade).min(255.0)));
    }
}

// ---------------------------------------------------------------------------
// Deterministic randomness.

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast and good enough for layout
/// and noise; keeps the library free of a `rand` dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }

    /// Uniform in [0, 1) with 53 random bits.
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal by Box–Muller.
    fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // in (0, 1], so ln is finite
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// SplitMix64's output function: a bijective avalanche of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash of a seed and two integers, for lattice values and per-cell choices.
fn hash2(seed: u64, i: i64, j: i64) -> u64 {
    mix(seed
        ^ mix((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)))
}

fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

// ---------------------------------------------------------------------------
// Procedural terrain.

mod terrain {
    use super::{hash2, unit, Frame, SplitMix64};
    use rayon::prelude::*;

    /// Field colours with their relative frequencies: muted greens, browns and
    /// greys, and a rare ochre (hue ≈ 32°, outside a 340°-20° red gamut even
    /// with noise).
    const FIELDS: [([f32; 3], u64); 8] = [
        ([98.0, 118.0, 76.0], 6),   // meadow
        ([124.0, 136.0, 96.0], 5),  // pale grass
        ([110.0, 111.0, 82.0], 4),  // olive crop
        ([150.0, 141.0, 114.0], 4), // stubble
        ([124.0, 108.0, 88.0], 3),  // bare soil
        ([132.0, 130.0, 124.0], 2), // gravel, concrete
        ([86.0, 100.0, 68.0], 3),   // dark crop
        ([160.0, 124.0, 84.0], 1),  // ochre soil
    ];
    const WOOD: [f32; 3] = [62.0, 80.0, 56.0];
    const HEDGE: [f32; 3] = [72.0, 86.0, 62.0];

    /// Value noise on a coarse lattice, smoothstep-interpolated: the per-pixel
    /// cost is four lookups, whatever the octave.
    struct Lattice {
        nx: usize,
        ny: usize,
        inv_cell: f64,
        vals: Vec<f32>,
    }

    impl Lattice {
        fn new(width: usize, height: usize, cell: f64, rng: &mut SplitMix64) -> Self {
            // One spare node each side so that warped coordinates stay on it.
            let nx = (width as f64 / cell).ceil() as usize + 3;
            let ny = (height as f64 / cell).ceil() as usize + 3;
            let vals = (0..nx * ny)
                .map(|_| (2.0 * rng.next_f64() - 1.0) as f32)
                .collect();
            Self {
                nx,
                ny,
                inv_cell: 1.0 / cell,
                vals,
            }
        }

        /// Noise in [−1, 1] at pixel (x, y).
        fn at(&self, x: f64, y: f64) -> f32 {
            let gx = (x * self.inv_cell + 1.0).clamp(0.0, (self.nx - 2) as f64);
            let gy = (y * self.inv_cell + 1.0).clamp(0.0, (self.ny - 2) as f64);
            let (i, j) = (gx.floor() as usize, gy.floor() as usize);
            let s = |t: f64| (t * t * (3.0 - 2.0 * t)) as f32;
            let (tx, ty) = (s(gx - i as f64), s(gy - j as f64));
            let v = |a: usize, b: usize| self.vals.get(b * self.nx + a).copied().unwrap_or(0.0);
            let top = v(i, j) + tx * (v(i + 1, j) - v(i, j));
            let bot = v(i, j + 1) + tx * (v(i + 1, j + 1) - v(i, j + 1));
            top + ty * (bot - top)
        }
    }

    /// A straight road: `|n·p − c| ≤ half_width`.
    struct Road {
        n: (f64, f64),
        c: f64,
        half_width: f64,
        rgb: [f32; 3],
    }

    struct Terrain {
        seed: u64,
        warp: (Lattice, Lattice),
        wood: Lattice,
        tone: Lattice,
        texture: [Lattice; 3],
        grid: (f64, f64),
        cell: (f64, f64),
        roads: Vec<Road>,
    }

    impl Terrain {
        fn new(width: usize, height: usize, seed: u64) -> Self {
            let mut rng = SplitMix64::new(seed ^ 0x7465_7272_6169_6e00);
            let lattice = |cell: f64, rng: &mut SplitMix64| Lattice::new(width, height, cell, rng);
            let warp = (lattice(260.0, &mut rng), lattice(260.0, &mut rng));
            let wood = lattice(230.0, &mut rng);
            let tone = lattice(150.0, &mut rng);
            let texture = [
                lattice(19.0, &mut rng),
                lattice(11.0, &mut rng),
                lattice(4.0, &mut rng),
            ];
            let angle = rng.range(0.0, std::f64::consts::FRAC_PI_2);
            let cell = (rng.range(130.0, 260.0), rng.range(100.0, 200.0));
            let (w, h) = (width as f64, height as f64);
            let mut roads = Vec::new();
            let n_roads = 2 + (rng.next_u64() % 2) as usize;
            for k in 0..n_roads {
                let a = rng.range(0.0, std::f64::consts::PI);
                let n = (a.cos(), a.sin());
                let through = (rng.range(0.1 * w, 0.9 * w), rng.range(0.1 * h, 0.9 * h));
                let (half_width, rgb) = if k == 0 {
                    (rng.range(2.5, 3.5), [150.0, 149.0, 144.0])
                } else if k == 1 {
                    (rng.range(1.5, 2.5), [118.0, 118.0, 114.0])
                } else {
                    (rng.range(1.0, 1.8), [140.0, 126.0, 104.0])
                };
                roads.push(Road {
                    n,
                    c: n.0 * through.0 + n.1 * through.1,
                    half_width,
                    rgb,
                });
            }
            Self {
                seed,
                warp,
                wood,
                tone,
                texture,
                grid: angle.sin_cos(),
                cell,
                roads,
            }
        }

        fn colour(&self, x: f64, y: f64) -> [f32; 3] {
            let wx = x + 8.0 * f64::from(self.warp.0.at(x, y));
            let wy = y + 8.0 * f64::from(self.warp.1.at(x, y));
            let (s, c) = self.grid;
            let (a, b) = (wx * c + wy * s, -wx * s + wy * c);
            let (cw, ch) = self.cell;
            let fa = a / cw;
            let i = fa.floor();
            // Fields in a column are offset from their neighbours', like real plots.
            let stagger = unit(hash2(self.seed, i as i64, -1));
            let fb = b / ch + stagger;
            let j = fb.floor();
            let hsh = hash2(self.seed, i as i64, j as i64);
            let total: u64 = FIELDS.iter().map(|f| f.1).sum();
            let mut pick = hsh % total.max(1);
            let mut rgb = FIELDS[0].0;
            for (col, weight) in FIELDS {
                if pick < weight {
                    rgb = col;
                    break;
                }
                pick -= weight;
            }
            let jitter = 0.92 + 0.16 * unit(mix_down(hsh)) as f32;
            let mut col = rgb.map(|v| v * jitter);

            // Hedges along field borders.
            let edge = ((fa - i).min(1.0 - (fa - i)) * cw).min((fb - j).min(1.0 - (fb - j)) * ch);
            if edge < 1.2 {
                blend(&mut col, HEDGE, (0.7 * (1.2 - edge) / 1.2) as f32);
            }

            // Woodland patches with a canopy texture.
            let t = &self.texture;
            let wood = self.wood.at(x, y) + 0.2 * t[0].at(x, y);
            let wmix = smoothstep(0.33, 0.36, wood);
            if wmix > 0.0 {
                // Crowns in two flat tones: clumpy like trees, and cheap to compress.
                let canopy = if t[1].at(x, y) + 0.35 * t[2].at(x, y) > 0.1 {
                    1.08
                } else {
                    0.9
                };
                blend(&mut col, WOOD.map(|v| v * canopy), wmix);
            }

            // Fields vary only slowly: fine texture there costs PNG size, not realism.
            let shade = 1.0 + 0.03 * self.tone.at(x, y);
            col = col.map(|v| v * shade);

            for r in &self.roads {
                let d = (r.n.0 * x + r.n.1 * y - r.c).abs();
                let cover = (r.half_width + 0.5 - d).clamp(0.0, 1.0) as f32;
                if cover > 0.0 {
                    blend(&mut col, r.rgb, cover);
                }
            }
            col
        }
    }

    fn mix_down(h: u64) -> u64 {
        h.rotate_left(29) ^ 0x5851_F42D_4C95_7F2D
    }

    fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
        let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    }

    fn blend(col: &mut [f32; 3], to: [f32; 3], t: f32) {
        for (c, v) in col.iter_mut().zip(to) {
            *c += t * (v - *c);
        }
    }

    /// Fills the frame with terrain.
    pub(super) fn paint(frame: &mut Frame, seed: u64) {
        let (w, h) = (frame.width, frame.height);
        if w == 0 || h == 0 {
            return;
        }
        let t = Terrain::new(w, h, seed);
        frame
            .data
            .par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, px) in row.chunks_exact_mut(3).enumerate() {
                    px.copy_from_slice(&t.colour(x as f64, y as f64));
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Double round-off of clipping and shoelace sums over a few hundred pixels of
    /// a ~15 px polygon: each pixel's area is exact to ~1e-15 px².
    const INK_TOLERANCE_PX2: f64 = 1e-9;

    fn pixel_coverage(poly: &[Pt], width: usize, height: usize) -> Vec<f64> {
        let mut out = vec![0.0; width * height];
        for_each_coverage(poly, width, height, |u, v, c| out[v * width + u] += c);
        out
    }

    #[test]
    fn aligned_square_coverage_is_exact() {
        // Pixel-aligned: covers pixels 3..=5 × 4..=6 fully and nothing else.
        let sq = [[2.5, 3.5], [5.5, 3.5], [5.5, 6.5], [2.5, 6.5]];
        let cov = pixel_coverage(&sq, 10, 10);
        for v in 0..10 {
            for u in 0..10 {
                let want = if (3..=5).contains(&u) && (4..=6).contains(&v) {
                    1.0
                } else {
                    0.0
                };
                assert_eq!(cov[v * 10 + u], want, "pixel ({u}, {v})");
            }
        }
        assert_eq!(cov.iter().sum::<f64>(), 9.0);
        // Half-pixel aligned: edges cover exactly half, corners a quarter.
        let sq = [[2.0, 2.0], [5.0, 2.0], [5.0, 5.0], [2.0, 5.0]];
        let cov = pixel_coverage(&sq, 10, 10);
        assert_eq!(cov[2 * 10 + 2], 0.25);
        assert_eq!(cov[3 * 10 + 2], 0.5);
        assert_eq!(cov[3 * 10 + 3], 1.0);
        assert_eq!(cov.iter().sum::<f64>(), 9.0);
    }

    #[test]
    fn projected_square_ink_equals_area() {
        let mut spec = SceneSpec::flight(14.5, [40.3, 30.7], 23.0, 35.0, 70.0).unwrap();
        spec.markers.truncate(1);
        let outlines = marker_outlines(&spec).unwrap();
        let poly = &outlines[0].0;
        let cov = pixel_coverage(poly, 1280, 720);
        let ink: f64 = cov.iter().sum();
        let a = area(poly);
        assert!(a > 100.0, "a foreshortened 14.5 px square, area {a}");
        assert!((ink - a).abs() < INK_TOLERANCE_PX2, "ink {ink} vs area {a}");
        assert!(cov.iter().all(|&c| (0.0..=1.0).contains(&c)));
    }

    #[test]
    fn flight_places_rcm_and_sizes_marker() {
        // 1e-6 px: round-off of rotations on a ~2 km pose is ~1e-12 m·fx/depth.
        const PX_TOL: f64 = 1e-6;
        // 1e-3 relative: off-axis the RCM plane is oblique to the image plane by
        // atan(r/fx) ≤ 1.5° for r ≤ 367 px, shortening a side by ≤ 4e-4.
        const SIDE_REL_TOL: f64 = 1e-3;
        for (size, px, roll, tilt, axis) in [
            (14.5, [639.5, 359.5], 0.0, 0.0, 0.0),
            (10.0, [700.25, 300.75], 40.0, 0.0, 0.0),
            (14.5, [300.0, 500.0], -15.0, 30.0, 20.0),
        ] {
            let spec = SceneSpec::flight(size, px, roll, tilt, axis).unwrap();
            let truth = truth(&spec).unwrap();
            assert!(
                (truth.rcm_px[0] - px[0]).abs() < PX_TOL
                    && (truth.rcm_px[1] - px[1]).abs() < PX_TOL
            );
            assert!((truth.marker_size_px - size).abs() < 1e-9 * size);
            if tilt == 0.0 {
                let mut s = spec.clone();
                s.markers.truncate(1);
                let outline = &marker_outlines(&s).unwrap()[0].0;
                for k in 0..4 {
                    let (a, b) = (outline[k], outline[(k + 1) % 4]);
                    let side = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                    assert!(
                        (side / size - 1.0).abs() < SIDE_REL_TOL,
                        "side {side} for {size}"
                    );
                }
            }
        }
    }

    #[test]
    fn flight_roll_turns_the_grid() {
        let spec = SceneSpec::flight(14.5, [639.5, 359.5], 40.0, 0.0, 0.0).unwrap();
        let t = truth(&spec).unwrap();
        // Marker at world +x (index 5 in grid order) turns clockwise by 40°.
        let p = t.markers_px[5];
        let angle = (p[1] - t.rcm_px[1]).atan2(p[0] - t.rcm_px[0]).to_degrees();
        assert!((angle - 40.0).abs() < 0.1, "angle {angle}");
        let d = ((p[0] - t.rcm_px[0]).powi(2) + (p[1] - t.rcm_px[1]).powi(2)).sqrt();
        assert!(
            (d - 29.0).abs() < 0.01,
            "pitch {d} px for 4 m at 14.5 px per 2 m"
        );
    }

    fn red_centroid(img: &RgbImage, bg: f64) -> [f64; 2] {
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for (x, y, p) in img.enumerate_pixels() {
            let wgt = f64::from(p[0]) - bg;
            sx += wgt * f64::from(x);
            sy += wgt * f64::from(y);
            s += wgt;
        }
        [sx / s, sy / s]
    }

    #[test]
    fn isolated_marker_centroid_matches_truth() {
        // 0.02 px: 8-bit rounding of ~60 edge pixels moves the centroid of a
        // 14 px marker by < 0.01 px; the projected square's area centroid and its
        // projected centre differ by ~(size/depth)² ≈ 1e-6 px.
        const CENTROID_TOL_PX: f64 = 0.02;
        let bg = 40u8;
        for (blur, motion) in [
            (0.0, None),
            (
                1.0,
                Some(MotionBlur {
                    length_px: 6.3,
                    angle_deg: 30.0,
                }),
            ),
        ] {
            let mut spec = SceneSpec::flight(14.0, [640.37, 360.81], 17.0, 20.0, 45.0).unwrap();
            spec.background = Background::Flat([bg; 3]);
            for m in spec.markers.iter_mut().skip(1) {
                m.visible = false;
            }
            spec.lens_blur_sigma_px = blur;
            spec.motion_blur = motion;
            let scene = render(&spec).unwrap();
            let c = red_centroid(&scene.image, f64::from(bg));
            let t = scene.truth.rcm_px;
            assert!(
                (c[0] - t[0]).abs() < CENTROID_TOL_PX && (c[1] - t[1]).abs() < CENTROID_TOL_PX,
                "centroid {c:?} vs truth {t:?} (blur {blur})"
            );
        }
    }

    #[test]
    fn disc_centroid_and_area() {
        let mut spec = SceneSpec::flight(20.0, [100.6, 80.2], 0.0, 0.0, 0.0).unwrap();
        spec.shape = MarkerShape::Disc;
        spec.markers.truncate(1);
        let poly = &marker_outlines(&spec).unwrap()[0].0;
        // Equal-area 64-gon: the area of a 20 px disc, up to the obliquity of an
        // off-axis view (< 1e-3 relative, see flight_places_rcm_and_sizes_marker).
        let want = std::f64::consts::PI * 100.0;
        assert!((area(poly) / want - 1.0).abs() < 1e-3);
        spec.background = Background::Flat([0; 3]);
        let scene = render(&spec).unwrap();
        let c = red_centroid(&scene.image, 0.0);
        assert!(
            (c[0] - 100.6).abs() < 0.02 && (c[1] - 80.2).abs() < 0.02,
            "{c:?}"
        );
    }

    #[test]
    fn render_is_deterministic_and_seeded() {
        let mut spec = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
        spec.intrinsics = Intrinsics::new(320, 200, 14492.75, 14492.75, 159.5, 99.5).unwrap();
        spec.noise_sigma = 2.0;
        spec.clutter = Some(Clutter {
            count: 20,
            size_px: (8.0, 16.0),
            seed: 5,
            rgb: MARKER_RED,
            keep_out: Some(([159.5, 99.5], 60.0)),
            large_objects: 1,
        });
        let a = render(&spec).unwrap();
        let b = render(&spec).unwrap();
        assert_eq!(a.image, b.image);
        spec.seed = 1;
        assert_ne!(render(&spec).unwrap().image, a.image);
    }

    fn is_red(p: &image::Rgb<u8>) -> bool {
        let [r, g, b] = p.0.map(f64::from);
        let (mx, mn) = (r.max(g).max(b), r.min(g).min(b));
        if mx <= 0.0 || (mx - mn) / mx < 0.4 {
            return false;
        }
        let d = mx - mn;
        let hue = if mx == r {
            (60.0 * (g - b) / d).rem_euclid(360.0)
        } else if mx == g {
            60.0 * (b - r) / d + 120.0
        } else {
            60.0 * (r - g) / d + 240.0
        };
        !(20.0..340.0).contains(&hue)
    }

    #[test]
    fn terrain_stays_out_of_red_gamut_and_markers_are_in_it() {
        // Real terrain has the odd reddish pixel; a few in 10⁵ are isolated
        // specks the detector must shrug off, not marker-sized blobs.
        const MAX_RED_FRACTION: f64 = 1e-5;
        assert!(is_red(&image::Rgb(MARKER_RED)));
        let mut spec = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
        spec.noise_sigma = 2.0;
        for m in &mut spec.markers {
            m.visible = false;
        }
        for seed in [1, 2, 3] {
            spec.background = Background::Terrain { seed };
            let img = render(&spec).unwrap().image;
            let red = img.pixels().filter(|p| is_red(p)).count();
            let frac = red as f64 / f64::from(img.width() * img.height());
            assert!(
                frac < MAX_RED_FRACTION,
                "seed {seed}: {red} terrain pixels in the red gamut"
            );
        }
        // Clutter is red, inside the keep-out nothing is.
        spec.clutter = Some(Clutter {
            count: 30,
            size_px: (12.0, 17.0),
            seed: 9,
            rgb: MARKER_RED,
            keep_out: Some(([639.5, 359.5], 80.0)),
            large_objects: 2,
        });
        let img = render(&spec).unwrap().image;
        assert!(img.pixels().filter(|p| is_red(p)).count() > 30 * 100);
        for (x, y, p) in img.enumerate_pixels() {
            let d = ((f64::from(x) - 639.5).powi(2) + (f64::from(y) - 359.5).powi(2)).sqrt();
            assert!(
                d >= 79.0 || !is_red(p),
                "red at ({x}, {y}) inside the keep-out"
            );
        }
    }

    #[test]
    fn errors_instead_of_panics() {
        let good = SceneSpec::flight(14.5, [639.5, 359.5], 0.0, 0.0, 0.0).unwrap();
        let mut s = good.clone();
        s.markers[0].position = [0.0, 0.0, 1e5];
        assert!(matches!(render(&s), Err(Error::RcmBehindCamera { .. })));
        let mut s = good.clone();
        s.markers[3].position = [0.0, 0.0, 1e5];
        assert!(matches!(
            render(&s),
            Err(Error::MarkerBehindCamera { index: 3, .. })
        ));
        let mut s = good.clone();
        s.markers[2].position[1] = f64::NAN;
        assert!(matches!(render(&s), Err(Error::NonFinite { .. })));
        let mut s = good.clone();
        s.intrinsics = Intrinsics::new(9000, 8000, 1e4, 1e4, 4500.0, 4000.0).unwrap();
        assert!(matches!(render(&s), Err(Error::FrameTooLarge { .. })));
        let mut s = good.clone();
        s.clutter = Some(Clutter {
            count: MAX_CLUTTER + 1,
            size_px: (1.0, 1.0),
            seed: 0,
            rgb: MARKER_RED,
            keep_out: None,
            large_objects: 0,
        });
        assert!(matches!(render(&s), Err(Error::InvalidParameter { .. })));
        let mut s = good.clone();
        s.clutter = Some(Clutter {
            count: 10,
            size_px: (f64::NAN, 3.0),
            seed: 0,
            rgb: MARKER_RED,
            keep_out: Some(([0.0, 0.0], 1e308)),
            large_objects: 0,
        });
        assert!(render(&s).is_err());
        for bad in [f64::NAN, -1.0, 1e9] {
            let mut s = good.clone();
            s.lens_blur_sigma_px = bad;
            assert!(render(&s).is_err());
            let mut s = good.clone();
            s.noise_sigma = bad;
            assert!(render(&s).is_err());
            let mut s = good.clone();
            s.motion_blur = Some(MotionBlur {
                length_px: bad,
                angle_deg: 0.0,
            });
            assert!(render(&s).is_err());
        }
        let mut s = good.clone();
        s.plane_axes = ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!(render(&s).is_err());
        let mut s = good.clone();
        s.markers.clear();
        assert!(render(&s).is_err());
        let mut s = good.clone();
        s.jpeg_quality = Some(0);
        assert!(render(&s).is_err());
        assert!(SceneSpec::flight(0.0, [0.0, 0.0], 0.0, 0.0, 0.0).is_err());
        assert!(SceneSpec::flight(10.0, [f64::INFINITY, 0.0], 0.0, 0.0, 0.0).is_err());
        assert!(SceneSpec::flight(10.0, [0.0, 0.0], 0.0, 90.0, 0.0).is_err());
    }

    #[test]
    fn jpeg_round_trip_keeps_size() {
        let mut spec = SceneSpec::flight(14.5, [100.0, 100.0], 0.0, 0.0, 0.0).unwrap();
        spec.intrinsics = Intrinsics::new(200, 150, 14492.75, 14492.75, 99.5, 74.5).unwrap();
        spec.jpeg_quality = Some(80);
        let img = render(&spec).unwrap().image;
        assert_eq!(img.dimensions(), (200, 150));
    }
}
