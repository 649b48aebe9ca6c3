//! "No panic, sane result": whatever the configuration, pose and frame, `detect`
//! returns, and a detection it returns is sane. A proptest version of the
//! `fuzz/` target `detect`, adversarial frames, and cases the fuzzers found.

mod common;
#[path = "common/sane.rs"]
mod sane;

use colormark::centre;
use colormark::synth::MARKER_RED;
use colormark::MAX_BLOBS_LIMIT;
use colormark::{
    Detector, DetectorConfig, Frame, Gamut, Intrinsics, MatchParams, NotFound, Pattern,
    PixelFormat, Pose, Preset,
};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use sane::check;

/// Largest generated side: small frames keep the property cheap (see CASES).
const MAX_PROP_SIDE: u32 = 320;
/// Cases of the property: about a second in release (the budget for this file is 20 s).
const CASES: u32 = 512;
/// Painted marker squares are clamped to this side so painting stays cheap.
const MAX_PAINT_SIDE_PX: f64 = 64.0;
/// Bytes a buffer may have beyond stride × height, or miss when negative.
const MAX_BUFFER_DELTA: i64 = 64;
/// Cap on an allocated buffer whatever stride and height claim.
const MAX_BUFFER_BYTES: usize = 1 << 20;
/// Free-form patterns go past the crate's 32 markers to reach that limit.
const MAX_PROP_MARKERS: usize = 36;

const SPECIALS: [f64; 12] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE,
    f64::EPSILON,
    1e300,
    -1e300,
    1e-300,
];

/// Mostly `nominal ± spread`, sometimes exactly the nominal, and when `wild`
/// sometimes a special value (NaN, infinities, zero, extremes) or raw bits. Tame
/// numbers stay within a tenth of the spread, so that tame cases get past
/// validation and into the pixel stages.
fn num(nominal: f64, spread: f64, wild: bool) -> BoxedStrategy<f64> {
    if wild {
        prop_oneof![
            14 => (nominal - spread)..=(nominal + spread),
            3 => Just(nominal),
            2 => prop::sample::select(SPECIALS.to_vec()),
            1 => any::<f64>(),
        ]
        .boxed()
    } else {
        let s = spread / 10.0;
        prop_oneof![3 => (nominal - s)..=(nominal + s), 1 => Just(nominal)].boxed()
    }
}

fn side(wild: bool) -> BoxedStrategy<u32> {
    if wild {
        prop_oneof![9 => 1..=MAX_PROP_SIDE, 1 => Just(0u32)].boxed()
    } else {
        // Room for the tame pattern (about 60 px across) anywhere near the centre.
        (MAX_PROP_SIDE / 2..=MAX_PROP_SIDE).boxed()
    }
}

#[derive(Debug, Clone)]
enum CameraSpec {
    Pixels {
        fx: f64,
        fy: Option<f64>,
        cx: f64,
        cy: f64,
    },
    Sensor {
        focal_mm: f64,
        pixel_mm: f64,
    },
}

fn camera(wild: bool) -> impl Strategy<Value = (u32, u32, CameraSpec)> {
    (side(wild), side(wild)).prop_flat_map(move |(w, h)| {
        let pixels = (
            num(500.0, 400.0, wild),
            prop::option::of(num(500.0, 400.0, wild)),
            num(centre(w), f64::from(w) / 4.0, wild),
            num(centre(h), f64::from(h) / 4.0, wild),
        )
            .prop_map(|(fx, fy, cx, cy)| CameraSpec::Pixels { fx, fy, cx, cy });
        let sensor = (num(2.5, 2.0, wild), num(0.005, 0.004, wild))
            .prop_map(|(focal_mm, pixel_mm)| CameraSpec::Sensor { focal_mm, pixel_mm });
        (Just(w), Just(h), prop_oneof![3 => pixels, 1 => sensor])
    })
}

fn intrinsics(w: u32, h: u32, c: &CameraSpec) -> colormark::Result<Intrinsics> {
    match *c {
        CameraSpec::Pixels { fx, fy, cx, cy } => {
            Intrinsics::new(w, h, fx, fy.unwrap_or(fx), cx, cy)
        }
        CameraSpec::Sensor { focal_mm, pixel_mm } => {
            Intrinsics::from_sensor(w, h, focal_mm, pixel_mm)
        }
    }
}

#[derive(Debug, Clone)]
enum PoseSpec {
    Euler([f64; 3], [f64; 3]),
    /// A proper rotation from (ψ, θ) with some entries nudged or replaced.
    Rows([f64; 2], Vec<(usize, usize, f64)>, [f64; 3]),
    LookAt([f64; 3], [f64; 3], [f64; 3], f64),
}

fn position(wild: bool) -> impl Strategy<Value = [f64; 3]> {
    // Camera on world −z looking along +z (R = I) at the pattern in z = 0.
    (
        num(0.0, 20.0, wild),
        num(0.0, 20.0, wild),
        num(-100.0, 80.0, wild),
    )
        .prop_map(|(x, y, z)| [x, y, z])
}

fn pose_spec(wild: bool) -> impl Strategy<Value = PoseSpec> {
    let angles = (
        num(0.0, 180.0, wild),
        num(0.0, 30.0, wild),
        num(0.0, 30.0, wild),
    )
        .prop_map(|(a, b, c)| [a, b, c]);
    let entry = (0usize..3, 0usize..3, num(0.0, 1.0, wild));
    let rows = (
        (num(0.0, 180.0, wild), num(0.0, 30.0, wild)),
        prop::collection::vec(entry, 0..3),
        position(wild),
    )
        .prop_map(|((a, b), e, p)| PoseSpec::Rows([a, b], e, p));
    let target = (
        num(0.0, 10.0, wild),
        num(0.0, 10.0, wild),
        num(0.0, 1.0, wild),
    );
    let up = (
        num(0.0, 1.0, wild),
        num(-1.0, 1.0, wild),
        num(0.0, 1.0, wild),
    );
    let look_at = (position(wild), target, up, num(0.0, 180.0, wild)).prop_map(
        |(p, (tx, ty, tz), (ux, uy, uz), r)| PoseSpec::LookAt(p, [tx, ty, tz], [ux, uy, uz], r),
    );
    prop_oneof![
        (angles, position(wild)).prop_map(|(a, p)| PoseSpec::Euler(a, p)),
        rows,
        look_at,
    ]
}

fn pose(spec: &PoseSpec) -> colormark::Result<Pose> {
    match spec {
        PoseSpec::Euler(a, p) => Pose::from_euler_deg(a[0], a[1], a[2], *p),
        PoseSpec::Rows(a, entries, p) => {
            let mut r = Pose::from_euler_deg(a[0], a[1], 0.0, [0.0; 3])
                .map_or_else(|_| Matrix3::identity(), |q| *q.rotation());
            for &(i, j, v) in entries {
                // Ordinary values nudge the entry by up to twice the orthonormality
                // tolerance (1e-6), so both sides of it are tried; specials replace it.
                r[(i, j)] = if v.is_finite() && v.abs() <= 1.0 {
                    r[(i, j)] + v * 2e-6
                } else {
                    v
                };
            }
            Pose::new(r, Vector3::from(*p))
        }
        PoseSpec::LookAt(p, t, u, roll) => Pose::look_at(*p, *t, *u, *roll),
    }
}

/// Marker positions, or `Err(pitch)` for the 3×3 grid, and the marker size.
type PatternSpec = (Result<Vec<[f64; 3]>, f64>, f64);

fn pattern_spec(wild: bool) -> impl Strategy<Value = PatternSpec> {
    // A coarse lattice, so duplicate markers come up as well as distinct ones.
    let lattice = || prop_oneof![3 => (-3i32..=3).prop_map(|i| 4.0 * f64::from(i)), 1 => num(0.0, 12.0, wild)];
    let marker = (
        lattice(),
        lattice(),
        prop_oneof![3 => Just(0.0), 1 => num(0.0, 2.0, wild)],
    )
        .prop_map(|(x, y, z)| [x, y, z]);
    let free = prop::collection::vec(marker, 0..=MAX_PROP_MARKERS).prop_map(Ok);
    let grid = num(4.0, 3.0, wild).prop_map(Err);
    let shape = if wild {
        prop_oneof![grid, free].boxed()
    } else {
        grid.boxed()
    };
    (shape, num(2.0, 1.5, wild))
}

fn pattern(spec: &PatternSpec) -> colormark::Result<Pattern> {
    match &spec.0 {
        Ok(markers) => Pattern::new(markers, spec.1),
        Err(pitch) => Pattern::grid3x3(spec.1, *pitch),
    }
}

#[derive(Debug, Clone)]
enum GamutSpec {
    Preset(usize),
    Custom([f64; 6]),
}

fn gamut_spec(wild: bool) -> impl Strategy<Value = GamutSpec> {
    let custom = (
        (num(340.0, 40.0, wild), num(20.0, 40.0, wild)),
        (num(0.4, 0.4, wild), num(1.0, 0.6, wild)),
        (num(0.25, 0.25, wild), num(1.0, 0.75, wild)),
    )
        .prop_map(|((h0, h1), (s0, s1), (v0, v1))| GamutSpec::Custom([h0, h1, s0, s1, v0, v1]));
    // Tame cases mostly look for the red they paint.
    let red = if wild { 0 } else { 6 };
    prop_oneof![
        red => Just(GamutSpec::Preset(0)),
        2 => (0usize..5).prop_map(GamutSpec::Preset),
        1 => custom,
    ]
}

fn gamut(spec: &GamutSpec) -> colormark::Result<Gamut> {
    const PRESETS: [Preset; 5] = [
        Preset::Red,
        Preset::Yellow,
        Preset::Green,
        Preset::Blue,
        Preset::Magenta,
    ];
    match *spec {
        GamutSpec::Preset(i) => Ok(Gamut::preset(PRESETS[i % PRESETS.len()])),
        GamutSpec::Custom(b) => Gamut::new((b[0], b[1]), (b[2], b[3]), (b[4], b[5])),
    }
}

/// Overrides of the matching defaults; `None` keeps the default.
#[derive(Debug, Clone, Default)]
struct MatchingSpec {
    gate_fraction: Option<f64>,
    area_ratio: Option<(f64, f64)>,
    max_missing: Option<usize>,
    max_blobs: Option<usize>,
    infer_rcm: Option<bool>,
    max_residual_fraction: Option<f64>,
    max_ambiguity: Option<f64>,
    recovery_budget: Option<u64>,
}

fn sometimes<T: std::fmt::Debug>(s: impl Strategy<Value = T>) -> impl Strategy<Value = Option<T>> {
    prop::option::weighted(0.25, s)
}

fn matching_spec(wild: bool) -> BoxedStrategy<MatchingSpec> {
    if !wild {
        return Just(MatchingSpec::default()).boxed();
    }
    let blobs = prop::sample::select(vec![
        0,
        1,
        2,
        9,
        100,
        MAX_BLOBS_LIMIT,
        MAX_BLOBS_LIMIT + 1,
        usize::MAX,
    ]);
    (
        sometimes(num(0.35, 0.3, wild)),
        sometimes((num(0.2, 0.5, wild), num(4.0, 4.0, wild))),
        sometimes(0..=MAX_PROP_MARKERS),
        sometimes(blobs),
        sometimes(any::<bool>()),
        sometimes(num(0.15, 0.5, wild)),
        sometimes(num(0.7, 0.5, wild)),
        sometimes(prop::sample::select(vec![0, 1, 1_000, 700_000, u64::MAX])),
    )
        .prop_map(|(g, a, m, b, i, r, am, rb)| MatchingSpec {
            gate_fraction: g,
            area_ratio: a,
            max_missing: m,
            max_blobs: b,
            infer_rcm: i,
            max_residual_fraction: r,
            max_ambiguity: am,
            recovery_budget: rb,
        })
        .boxed()
}

fn matching(spec: &MatchingSpec, markers: usize) -> MatchParams {
    let d = MatchParams::for_markers(markers);
    let mut m = d;
    m.gate_fraction = spec.gate_fraction.unwrap_or(d.gate_fraction);
    m.area_ratio = spec.area_ratio.unwrap_or(d.area_ratio);
    m.max_missing = spec.max_missing.unwrap_or(d.max_missing);
    m.max_blobs = spec.max_blobs.unwrap_or(d.max_blobs);
    m.infer_rcm = spec.infer_rcm.unwrap_or(d.infer_rcm);
    m.max_residual_fraction = spec
        .max_residual_fraction
        .unwrap_or(d.max_residual_fraction);
    m.max_ambiguity = spec.max_ambiguity.unwrap_or(d.max_ambiguity);
    m.recovery_budget = spec.recovery_budget.unwrap_or(d.recovery_budget);
    m
}

#[derive(Debug, Clone)]
enum Stride {
    /// One row plus this much padding.
    Padded(usize),
    /// This much short of one row.
    Short(usize),
    Any(u16),
    Max,
}

#[derive(Debug, Clone)]
enum Background {
    Flat([u8; 3]),
    Noise(u64),
}

#[derive(Debug, Clone)]
struct FrameSpec {
    /// `None`: the camera's size.
    size: Option<(u32, u32)>,
    format: PixelFormat,
    stride: Stride,
    len_delta: i64,
    background: Background,
    /// Per marker: drawn or not, offset in 1/8 px, and a colour other than red.
    markers: Vec<(bool, i8, i8, Option<[u8; 3]>)>,
    clutter: Vec<(u32, u32, u8, [u8; 3])>,
}

fn frame_spec(wild: bool) -> impl Strategy<Value = FrameSpec> {
    let format = prop::sample::select(vec![
        PixelFormat::Rgb8,
        PixelFormat::Bgr8,
        PixelFormat::Rgba8,
        PixelFormat::Bgra8,
    ]);
    let padded = (0usize..=16).prop_map(Stride::Padded);
    let (size, stride, len_delta) = if wild {
        (
            prop::option::weighted(0.1, (side(wild), side(wild))).boxed(),
            prop_oneof![
                5 => padded,
                1 => (1usize..=4).prop_map(Stride::Short),
                1 => any::<u16>().prop_map(Stride::Any),
                1 => Just(Stride::Max),
            ]
            .boxed(),
            prop_oneof![7 => Just(0i64), 1 => -MAX_BUFFER_DELTA..=MAX_BUFFER_DELTA].boxed(),
        )
    } else {
        (Just(None).boxed(), padded.boxed(), Just(0i64).boxed())
    };
    // Tame frames draw (almost) every marker in red, within half a pixel of its
    // prediction; wild ones drop, move and recolour markers freely.
    let (p_drawn, p_other, jitter) = if wild {
        (0.9, 0.2, any::<i8>().boxed())
    } else {
        (0.97, 0.03, (-4i8..=4).boxed())
    };
    let marker = (
        prop::bool::weighted(p_drawn),
        prop_oneof![3 => Just(0i8), 1 => jitter.clone()],
        prop_oneof![3 => Just(0i8), 1 => jitter],
        prop::option::weighted(p_other, any::<[u8; 3]>()),
    );
    let background = prop_oneof![
        if wild { 1 } else { 3 } => any::<[u8; 3]>().prop_map(Background::Flat),
        1 => any::<u64>().prop_map(Background::Noise)
    ];
    (
        size,
        format,
        stride,
        len_delta,
        background,
        prop::collection::vec(marker, MAX_PROP_MARKERS),
        prop::collection::vec(
            (
                0..=MAX_PROP_SIDE,
                0..=MAX_PROP_SIDE,
                1u8..=8,
                any::<[u8; 3]>(),
            ),
            0..16,
        ),
    )
        .prop_map(
            |(size, format, stride, len_delta, background, markers, clutter)| FrameSpec {
                size,
                format,
                stride,
                len_delta,
                background,
                markers,
                clutter,
            },
        )
}

/// One case of the property: everything `detect` is given, as specifications.
#[derive(Debug, Clone)]
struct Case {
    camera: (u32, u32, CameraSpec),
    pose: PoseSpec,
    pattern: PatternSpec,
    gamut: GamutSpec,
    /// One gamut per marker: a count offset (0..=2, minus one), a palette and picks.
    marker_gamuts: Option<(usize, Vec<GamutSpec>, Vec<usize>)>,
    matching: MatchingSpec,
    frame: FrameSpec,
}

/// Tame cases (half) keep to valid, nominal inputs and mostly reach `detect`; wild
/// ones add NaN, infinities, bad strides, odd patterns and parameters.
fn case() -> impl Strategy<Value = Case> {
    let one = |wild: bool| {
        (
            camera(wild),
            pose_spec(wild),
            pattern_spec(wild),
            gamut_spec(wild),
            prop::option::weighted(
                0.2,
                (
                    0usize..=2,
                    prop::collection::vec(gamut_spec(wild), 1..6),
                    prop::collection::vec(any::<usize>(), MAX_PROP_MARKERS),
                ),
            ),
            matching_spec(wild),
            frame_spec(wild),
        )
            .prop_map(
                |(camera, pose, pattern, gamut, marker_gamuts, matching, frame)| Case {
                    camera,
                    pose,
                    pattern,
                    gamut,
                    marker_gamuts,
                    matching,
                    frame,
                },
            )
    };
    prop_oneof![one(false), one(true)]
}

/// Where and how a frame's pixels are laid out.
struct Layout {
    w: u32,
    h: u32,
    stride: usize,
    format: PixelFormat,
}

impl Layout {
    fn put(&self, buf: &mut [u8], x: i64, y: i64, rgb: [u8; 3]) {
        if x < 0 || y < 0 || x >= i64::from(self.w) || y >= i64::from(self.h) {
            return;
        }
        // Byte order of red, green, blue within a pixel.
        let order = match self.format {
            PixelFormat::Bgr8 | PixelFormat::Bgra8 => [2, 1, 0],
            _ => [0, 1, 2],
        };
        let at = (y as usize)
            .saturating_mul(self.stride)
            .saturating_add(x as usize * self.format.bytes_per_pixel());
        for (c, &o) in order.iter().enumerate() {
            if let Some(b) = buf.get_mut(at.saturating_add(o)) {
                *b = rgb[c];
            }
        }
    }

    fn fill_rect(&self, buf: &mut [u8], (x0, y0): (i64, i64), (x1, y1): (i64, i64), rgb: [u8; 3]) {
        for y in y0.max(0)..y1.min(i64::from(self.h)) {
            for x in x0.max(0)..x1.min(i64::from(self.w)) {
                self.put(buf, x, y, rgb);
            }
        }
    }
}

/// xorshift64: a cheap deterministic byte stream for noise frames.
fn noise(buf: &mut [u8], seed: u64) {
    let mut s = seed | 1;
    for b in buf.iter_mut() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        *b = (s >> 24) as u8;
    }
}

/// Paints squares of `side_px` (clamped) at the predicted marker pixels.
fn paint_markers(
    buf: &mut [u8],
    at: &Layout,
    k: &Intrinsics,
    pose: &Pose,
    pattern: &Pattern,
    spec: &FrameSpec,
) {
    let Ok(pixels) = pattern.predict(k, pose) else {
        return;
    };
    for ((p, m), &(drawn, dx, dy, colour)) in
        pixels.iter().zip(pattern.markers()).zip(&spec.markers)
    {
        let side =
            (k.fx() * pattern.marker_size_m() / pose.to_camera(m).z).clamp(1.0, MAX_PAINT_SIDE_PX);
        let (cx, cy) = (p.x + f64::from(dx) / 8.0, p.y + f64::from(dy) / 8.0);
        if !(drawn && cx.is_finite() && cy.is_finite() && side.is_finite()) {
            continue;
        }
        let half = side / 2.0;
        at.fill_rect(
            buf,
            ((cx - half).round() as i64, (cy - half).round() as i64),
            ((cx + half).round() as i64, (cy + half).round() as i64),
            colour.unwrap_or(MARKER_RED),
        );
    }
}

/// Runs `detect` twice and checks the property; returns whether it found the
/// pattern.
fn detect_checked(det: &mut Detector, frame: &Frame, pose: &Pose) -> bool {
    let (w, h) = (frame.width(), frame.height());
    let n = det.config().pattern.len();
    let params = det.config().matching;
    let first = det.detect(frame, pose);
    // A miss carries its reason by type; only a detection has more to check.
    if let Ok(Ok(d)) = &first {
        check(d, w, h, n, &params);
    }
    // Every call starts from a clean state: the same input, the same answer.
    // Compared as Debug text: exact for every f64 (shortest round-trip form),
    // and a NaN in an error (a depth overflowing to NaN) equals itself.
    let again = det.detect(frame, pose);
    assert_eq!(format!("{first:?}"), format!("{again:?}"));
    matches!(first, Ok(Ok(_)))
}

/// Builds and runs one case: `None` when the input was rejected before `detect`,
/// else whether the pattern was found.
fn run_case(c: &Case) -> Option<bool> {
    let (cam_w, cam_h, cam) = &c.camera;
    let (k, pose, pattern) = (
        intrinsics(*cam_w, *cam_h, cam),
        pose(&c.pose),
        pattern(&c.pattern),
    );
    let f = &c.frame;
    let (w, h) = f.size.unwrap_or((*cam_w, *cam_h));
    let row = w as usize * f.format.bytes_per_pixel();
    let stride = match f.stride {
        Stride::Padded(p) => row + p,
        Stride::Short(s) => row.saturating_sub(s),
        Stride::Any(s) => usize::from(s),
        Stride::Max => usize::MAX,
    };
    let len = stride
        .saturating_mul(h as usize)
        .saturating_add_signed(f.len_delta as isize)
        .min(MAX_BUFFER_BYTES);
    let mut buf = vec![0u8; len];
    let at = Layout {
        w,
        h,
        stride,
        format: f.format,
    };
    match f.background {
        Background::Flat(rgb) => at.fill_rect(&mut buf, (0, 0), (w.into(), h.into()), rgb),
        Background::Noise(seed) => noise(&mut buf, seed),
    }
    if let (Ok(k), Ok(pose), Ok(pattern)) = (&k, &pose, &pattern) {
        paint_markers(&mut buf, &at, k, pose, pattern, f);
    }
    for &(x, y, s, rgb) in &f.clutter {
        let (x, y, s) = (i64::from(x), i64::from(y), i64::from(s));
        at.fill_rect(&mut buf, (x, y), (x + s, y + s), rgb);
    }

    let (k, pose, pattern, gamut) = (k.ok()?, pose.ok()?, pattern.ok()?, gamut(&c.gamut).ok()?);
    let n = pattern.len();
    let mut config = DetectorConfig::new(k, pattern);
    config.gamut = gamut;
    if let Some((offset, palette, picks)) = &c.marker_gamuts {
        let palette: Vec<Gamut> = palette.iter().filter_map(|g| self::gamut(g).ok()).collect();
        if !palette.is_empty() {
            let count = n + offset - 1;
            let list = (0..count)
                .map(|i| palette[picks.get(i).copied().unwrap_or(0) % palette.len()])
                .collect();
            config.marker_gamuts = Some(list);
        }
    }
    config.matching = matching(&c.matching, n);
    let mut det = Detector::new(config).ok()?;
    let frame = Frame::new(&buf, w, h, stride, f.format).ok()?;
    Some(detect_checked(&mut det, &frame, &pose))
}

proptest! {
    #![proptest_config(common::proptest_config(CASES))]

    #[test]
    fn detect_never_panics_and_detections_are_sane(c in case()) {
        run_case(&c);
    }
}

/// The generator reaches every outcome: a property whose cases all stopped at
/// validation would pass without ever checking a detection.
#[test]
fn the_property_reaches_detections() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    // Of CASES cases, at least this many get to `detect`, and this many find the
    // pattern: measured 107 and 58 of 256 with seed 0; set at about half, so that
    // other seeds pass too.
    const MIN_DETECTING: usize = CASES as usize / 5;
    const MIN_FOUND: usize = CASES as usize / 10;
    let mut runner = TestRunner::new(common::proptest_config(CASES));
    let strategy = case();
    let (mut detecting, mut found) = (0, 0);
    for _ in 0..CASES {
        let c = strategy.new_tree(&mut runner).unwrap().current();
        if let Some(hit) = run_case(&c) {
            detecting += 1;
            found += usize::from(hit);
        }
    }
    eprintln!("{detecting} of {CASES} cases reached detect, {found} found the pattern");
    assert!(
        detecting >= MIN_DETECTING && found >= MIN_FOUND,
        "{detecting} of {CASES} cases reached detect, {found} found the pattern"
    );
}

/// The paper's flight camera (Table 1) 2 km above the 3×3 pattern, looking down.
fn flight(width: u32, height: u32) -> (Detector, Pose) {
    let k = Intrinsics::from_sensor(width, height, 50.0, 0.00345).unwrap();
    let det = Detector::new(DetectorConfig::new(k, Pattern::grid3x3(2.0, 4.0).unwrap())).unwrap();
    let pose = Pose::from_euler_deg(0.0, 0.0, 0.0, [0.0, 0.0, -2000.0]).unwrap();
    (det, pose)
}

#[test]
fn grid_of_isolated_red_dots_gives_up_at_the_blob_limit() {
    let (w, h) = (1280u32, 720u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    // Every second pixel of every second row: 640 × 360 = 230,400 one-pixel blobs.
    for y in (0..h as usize).step_by(2) {
        for x in (0..w as usize).step_by(2) {
            let i = (y * w as usize + x) * 3;
            buf[i] = 255;
        }
    }
    let (_, pose) = flight(w, h);
    // The whole frame's blobs: within the pose error's reach alone there are
    // fewer than the limit.
    let k = Intrinsics::from_sensor(w, h, 50.0, 0.00345).unwrap();
    let mut cfg = DetectorConfig::new(k, Pattern::grid3x3(2.0, 4.0).unwrap());
    cfg.matching.whole_frame = true;
    let mut det = Detector::new(cfg).unwrap();
    let frame = Frame::rgb8(&buf, w, h, w as usize * 3).unwrap();
    assert!(!detect_checked(&mut det, &frame, &pose));
    let limit = MatchParams::default().max_blobs;
    match det.detect(&frame, &pose) {
        Ok(Err(r @ NotFound::TooManyBlobs { count, limit: l })) => {
            assert_eq!(l, limit);
            assert!(count > limit, "{r:?}");
            assert!(r.to_string().contains("limit"), "{r}");
        }
        other => panic!("expected TooManyBlobs, got {other:?}"),
    }
}

#[test]
fn all_red_frame_returns() {
    let (w, h) = (1280u32, 720u32);
    let buf: Vec<u8> = MARKER_RED
        .iter()
        .copied()
        .cycle()
        .take((w * h * 3) as usize)
        .collect();
    let (mut det, pose) = flight(w, h);
    detect_checked(
        &mut det,
        &Frame::rgb8(&buf, w, h, w as usize * 3).unwrap(),
        &pose,
    );
}

#[test]
fn colour_noise_returns() {
    let (w, h) = (1280u32, 720u32);
    let (mut det, pose) = flight(w, h);
    for seed in [1, 0x5EED, u64::MAX] {
        let mut buf = vec![0u8; (w * h * 3) as usize];
        noise(&mut buf, seed);
        detect_checked(
            &mut det,
            &Frame::rgb8(&buf, w, h, w as usize * 3).unwrap(),
            &pose,
        );
    }
}

#[test]
fn large_frame_with_the_pattern_is_found() {
    /// Half the crate's largest side (16384): 201 MB of RGB.
    const SIDE: u32 = 8192;
    /// Markers are painted as whole-pixel squares, so their centres are within
    /// half a pixel of the projection on each axis: √0.5 ≈ 0.71 px, rounded up.
    const SNAP_TOLERANCE_PX: f64 = 1.0;
    let (mut det, pose) = flight(SIDE, SIDE);
    let at = Layout {
        w: SIDE,
        h: SIDE,
        stride: SIDE as usize * 3,
        format: PixelFormat::Rgb8,
    };
    // Grey noise: texture everywhere, but no saturation, so no marker blobs.
    let mut buf = vec![0u8; at.stride * SIDE as usize];
    let mut grey = vec![0u8; SIDE as usize * SIDE as usize];
    noise(&mut grey, 7);
    for (px, &g) in buf.chunks_exact_mut(3).zip(&grey) {
        px.fill(g / 2 + 64);
    }
    drop(grey);
    let k = det.config().intrinsics;
    let pattern = det.config().pattern.clone();
    let spec = FrameSpec {
        size: None,
        format: PixelFormat::Rgb8,
        stride: Stride::Padded(0),
        len_delta: 0,
        background: Background::Flat([0; 3]),
        markers: vec![(true, 0, 0, None); pattern.len()],
        clutter: Vec::new(),
    };
    paint_markers(&mut buf, &at, &k, &pose, &pattern, &spec);
    let frame = Frame::rgb8(&buf, SIDE, SIDE, at.stride).unwrap();
    let d = det
        .detect(&frame, &pose)
        .unwrap()
        .unwrap_or_else(|r| panic!("not found: {r:?}"));
    check(&d, SIDE, SIDE, pattern.len(), &det.config().matching);
    let rcm = pattern.predict(&k, &pose).unwrap()[0];
    let err = (d.rcm_px[0] - rcm.x).hypot(d.rcm_px[1] - rcm.y);
    assert!(err <= SNAP_TOLERANCE_PX, "RCM {err} px from its projection");
}

/// Found by `fuzz/` target `detect`: a grid whose pitch was `f64::MAX` passed
/// validation (it is finite), and `R·(M − T)` then overflowed to ±inf and NaN
/// (0 · inf). Pitch and positions now have physical ranges, so those inputs are
/// refused where they are given; at the extremes of the ranges `detect` returns,
/// twice the same, without overflow.
#[test]
fn overflowing_marker_positions_are_rejected() {
    use colormark::Error;
    use colormark::MAX_PITCH_M;
    use colormark::MAX_POSITION_M;
    assert!(matches!(
        Pattern::grid3x3(2.0, f64::MAX),
        Err(Error::OutOfRange { field: "pitch", .. })
    ));
    assert!(matches!(
        Pose::from_euler_deg(0.0, 0.0, 0.0, [1e300, 0.0, -100.0]),
        Err(Error::OutOfRange {
            field: "position",
            ..
        })
    ));
    let k = Intrinsics::new(228, 157, 500.0, 500.0, 113.5, 78.0).unwrap();
    let pattern = Pattern::grid3x3(2.0, MAX_PITCH_M).unwrap();
    let mut det = Detector::new(DetectorConfig::new(k, pattern)).unwrap();
    let pose = Pose::from_euler_deg(0.0, 0.0, 0.0, [MAX_POSITION_M, 0.0, -MAX_POSITION_M]).unwrap();
    let buf = vec![0u8; 228 * 157 * 3];
    let frame = Frame::rgb8(&buf, 228, 157, 228 * 3).unwrap();
    assert!(!detect_checked(&mut det, &frame, &pose));
}
