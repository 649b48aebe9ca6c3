#![no_main]
//! A detector configuration, a pose and a frame built from arbitrary bytes, all
//! through the public API, then the stage calls in any order and `detect`.
//!
//! Property: nothing panics, and any detection is sane: a finite RCM pixel inside
//! the frame (±1 px), finite angles, no more markers matched than the pattern has.
//! Two `detect` calls on the same input give the same answer (every call starts
//! from a clean state). Then `track` over a few small camera moves, each result
//! as sane.
//!
//! Numbers are mostly "nominal ± spread" so that inputs get past validation and
//! into the pixel stages, with NaN, infinities, zero, negatives and extremes mixed
//! in; the frame is a background plus squares painted where the pose predicts the
//! markers, so that matching and the fit are reached as well.

use arbitrary::{Result, Unstructured};
use colormark::MAX_BLOBS_LIMIT;
use colormark::{
    Detector, DetectorConfig, Frame, Gamut, Intrinsics, MatchParams, Pattern, PixelFormat, Pose,
    Preset,
};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Vector3};
use sane::check;

// The property itself, shared with `tests/no_panic.rs`.
#[path = "../../tests/common/sane.rs"]
mod sane;

/// Largest fuzzed side: keeps an execution around a millisecond.
const MAX_FUZZ_SIDE: u32 = 512;
/// Painted marker squares are clamped to this side so painting stays cheap.
const MAX_PAINT_SIDE_PX: f64 = 64.0;
/// Extra bytes a buffer may have beyond stride × height (or miss, when negative).
const MAX_BUFFER_DELTA: i64 = 64;
/// Cap on the allocated buffer whatever stride and height claim: 512 rows of a
/// 4-byte 512-px row plus padding, and then some.
const MAX_BUFFER_BYTES: usize = 2 << 20;
/// Markers generated for free-form patterns: beyond the crate's 32 to hit the limit.
const MAX_FUZZ_MARKERS: u8 = 36;
/// Distinct gamuts offered for per-marker lists: beyond the crate's 4 to hit the limit.
const MAX_FUZZ_GAMUTS: u8 = 6;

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

/// Input bytes run out as zeros, so every choice below maps 0 to the nominal,
/// valid case: a short input is a clean scene the detector finds, and the fuzzer
/// mutates outwards from there.
struct Gen<'a, 'b> {
    u: &'b mut Unstructured<'a>,
    /// Whether numbers may be special (NaN, infinities, extremes): off for half
    /// the inputs, which then get past validation far more often.
    wild: bool,
}

impl Gen<'_, '_> {
    /// True `n` times in `d` on random bytes, false on exhausted input.
    fn chance(&mut self, n: u8, d: u8) -> Result<bool> {
        Ok(self.u.int_in_range(1..=d)? > d - n)
    }

    /// A number near `nominal` (within `spread`), or, when wild, now and then a
    /// special value, the nominal's negation or raw bits.
    fn num(&mut self, nominal: f64, spread: f64) -> Result<f64> {
        let pick: u8 = self.u.arbitrary()?;
        let offset = |u: &mut Unstructured| -> Result<f64> {
            Ok(spread * f64::from(u.arbitrary::<i16>()?) / 32768.0)
        };
        Ok(match pick {
            0 => nominal,
            240..=251 if self.wild => SPECIALS[usize::from(pick - 240)],
            252 if self.wild => -nominal,
            253 if self.wild => f64::from_bits(self.u.arbitrary()?),
            254 if self.wild => nominal * 1e9,
            255 if self.wild => nominal * 1e-9,
            _ => nominal + offset(self.u)?,
        })
    }

    /// An image side in 0..=MAX_FUZZ_SIDE; 96 on exhausted input.
    fn side(&mut self) -> Result<u32> {
        Ok(match self.u.arbitrary::<u16>()? {
            0 => 96,
            r => u32::from(r - 1) % (MAX_FUZZ_SIDE + 1),
        })
    }
}

fn intrinsics(g: &mut Gen) -> Result<(u32, u32, colormark::Result<Intrinsics>)> {
    let (w, h) = (g.side()?, g.side()?);
    let k = if g.chance(1, 4)? {
        Intrinsics::from_sensor(w, h, g.num(2.5, 2.0)?, g.num(0.005, 0.004)?)
    } else {
        let fx = g.num(500.0, 400.0)?;
        let fy = if g.chance(1, 2)? {
            g.num(500.0, 400.0)?
        } else {
            fx
        };
        let cx = g.num(colormark::centre(w), f64::from(w) / 4.0)?;
        let cy = g.num(colormark::centre(h), f64::from(h) / 4.0)?;
        Intrinsics::new(w, h, fx, fy, cx, cy)
    };
    Ok((w, h, k))
}

fn position(g: &mut Gen) -> Result<[f64; 3]> {
    // Camera on world −z looking along +z (R = I) at the pattern in z = 0.
    Ok([g.num(0.0, 20.0)?, g.num(0.0, 20.0)?, g.num(-100.0, 80.0)?])
}

fn pose(g: &mut Gen) -> Result<colormark::Result<Pose>> {
    Ok(match g.u.int_in_range(0..=2)? {
        0 => Pose::from_euler_deg(
            g.num(0.0, 180.0)?,
            g.num(0.0, 30.0)?,
            g.num(0.0, 30.0)?,
            position(g)?,
        ),
        1 => {
            // A proper rotation, then a few entries nudged or overwritten.
            let base = Pose::from_euler_deg(g.num(0.0, 180.0)?, g.num(0.0, 30.0)?, 0.0, [0.0; 3]);
            let mut r = base.map_or_else(|_| Matrix3::identity(), |p| *p.rotation());
            for _ in 0..g.u.int_in_range(0..=3)? {
                let (i, j) = (g.u.int_in_range(0..=2)?, g.u.int_in_range(0..=2)?);
                r[(i, j)] = g.num(r[(i, j)], 2e-6)?;
            }
            Pose::new(r, Vector3::from(position(g)?))
        }
        _ => Pose::look_at(
            position(g)?,
            [g.num(0.0, 10.0)?, g.num(0.0, 10.0)?, g.num(0.0, 1.0)?],
            [g.num(0.0, 1.0)?, g.num(-1.0, 1.0)?, g.num(0.0, 1.0)?],
            g.num(0.0, 180.0)?,
        ),
    })
}

fn pattern(g: &mut Gen) -> Result<colormark::Result<Pattern>> {
    if !g.chance(1, 2)? {
        return Ok(Pattern::grid3x3(g.num(2.0, 1.5)?, g.num(4.0, 3.0)?));
    }
    let n = g.u.int_in_range(0..=MAX_FUZZ_MARKERS)?;
    let mut markers = Vec::with_capacity(usize::from(n));
    for _ in 0..n {
        // A coarse lattice, so duplicates come up as well as distinct markers.
        let lattice = |g: &mut Gen| -> Result<f64> {
            Ok(if g.chance(1, 4)? {
                g.num(0.0, 12.0)?
            } else {
                4.0 * f64::from(g.u.int_in_range(-3i8..=3)?)
            })
        };
        let (x, y) = (lattice(g)?, lattice(g)?);
        let z = if g.chance(1, 4)? {
            g.num(0.0, 2.0)?
        } else {
            0.0
        };
        markers.push([x, y, z]);
    }
    Ok(Pattern::new(&markers, g.num(2.0, 1.5)?))
}

fn gamut(g: &mut Gen) -> Result<colormark::Result<Gamut>> {
    const PRESETS: [Preset; 5] = [
        Preset::Red,
        Preset::Yellow,
        Preset::Green,
        Preset::Blue,
        Preset::Magenta,
    ];
    if !g.chance(1, 3)? {
        return Ok(Ok(Gamut::preset(*g.u.choose(&PRESETS)?)));
    }
    Ok(Gamut::new(
        (g.num(340.0, 40.0)?, g.num(20.0, 40.0)?),
        (g.num(0.4, 0.4)?, g.num(1.0, 0.6)?),
        (g.num(0.25, 0.25)?, g.num(1.0, 0.75)?),
    ))
}

fn matching(g: &mut Gen, markers: usize) -> Result<MatchParams> {
    let d = MatchParams::for_markers(markers);
    // Each field keeps its default three times in four.
    let mut m = d;
    if g.chance(1, 4)? {
        m.gate_fraction = g.num(d.gate_fraction, 0.3)?;
    }
    if g.chance(1, 4)? {
        m.area_ratio = (g.num(d.area_ratio.0, 0.5)?, g.num(d.area_ratio.1, 4.0)?);
    }
    if g.chance(1, 4)? {
        m.max_missing = usize::from(g.u.int_in_range(0..=MAX_FUZZ_MARKERS)?);
    }
    if g.chance(1, 4)? {
        m.max_blobs = *g.u.choose(&[
            0,
            1,
            2,
            9,
            100,
            MAX_BLOBS_LIMIT,
            MAX_BLOBS_LIMIT + 1,
            usize::MAX,
        ])?;
    }
    if g.chance(1, 4)? {
        m.infer_rcm = !m.infer_rcm;
    }
    if g.chance(1, 4)? {
        m.max_residual_fraction = g.num(d.max_residual_fraction, 0.5)?;
    }
    if g.chance(1, 4)? {
        m.max_ambiguity = g.num(d.max_ambiguity, 0.5)?;
    }
    if g.chance(1, 4)? {
        m.recovery_budget = *g.u.choose(&[0, 1, 1_000, 700_000, u64::MAX])?;
    }
    // The pose error's reach: none, the default, wide, the largest allowed,
    // and values `validate` must refuse.
    if g.chance(1, 4)? {
        m.pose_error_deg = *g.u.choose(&[0.0, 0.75, 5.0, 45.0, 45.5, f64::NAN])?;
    }
    if g.chance(1, 4)? {
        m.pose_error_m = *g.u.choose(&[0.0, 4.5, 1e3, 1e300, f64::INFINITY, -1.0])?;
    }
    if g.chance(1, 4)? {
        m.whole_frame = !m.whole_frame;
    }
    Ok(m)
}

/// Where and how the frame's pixels are laid out.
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

    fn fill_rect(&self, buf: &mut [u8], x0: i64, y0: i64, x1: i64, y1: i64, rgb: [u8; 3]) {
        for y in y0.max(0)..y1.min(i64::from(self.h)) {
            for x in x0.max(0)..x1.min(i64::from(self.w)) {
                self.put(buf, x, y, rgb);
            }
        }
    }
}

/// The frame's bytes: a background, then squares where the pose predicts the
/// markers (some left out, some moved, some in another colour), then clutter.
fn paint(
    g: &mut Gen,
    buf: &mut [u8],
    at: &Layout,
    scene: Option<(&Intrinsics, &Pose, &Pattern)>,
) -> Result<()> {
    match g.u.int_in_range(0..=2)? {
        0 => {
            let rgb: [u8; 3] = g.u.arbitrary()?;
            at.fill_rect(buf, 0, 0, i64::from(at.w), i64::from(at.h), rgb);
        }
        1 => {
            // xorshift noise: cheap, and covers every colour.
            let mut s: u64 = g.u.arbitrary::<u64>()? | 1;
            for b in buf.iter_mut() {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                *b = (s >> 24) as u8;
            }
        }
        _ => buf.fill(g.u.arbitrary()?),
    }
    if let Some((k, pose, pattern)) = scene {
        if let Ok(pixels) = pattern.predict(k, pose) {
            for (p, m) in pixels.iter().zip(pattern.markers()) {
                if g.chance(1, 8)? {
                    continue;
                }
                let depth = pose.to_camera(m).z;
                let side_px =
                    (k.fx() * pattern.marker_size_m() / depth).clamp(1.0, MAX_PAINT_SIDE_PX);
                let jitter = |g: &mut Gen| -> Result<f64> {
                    Ok(if g.chance(1, 4)? {
                        f64::from(g.u.arbitrary::<i8>()?) / 8.0
                    } else {
                        0.0
                    })
                };
                let (cx, cy) = (p.x + jitter(g)?, p.y + jitter(g)?);
                let rgb = if g.chance(1, 4)? {
                    g.u.arbitrary()?
                } else {
                    colormark::synth::MARKER_RED
                };
                if !(cx.is_finite() && cy.is_finite() && side_px.is_finite()) {
                    continue;
                }
                let half = side_px / 2.0;
                at.fill_rect(
                    buf,
                    (cx - half).round() as i64,
                    (cy - half).round() as i64,
                    (cx + half).round() as i64,
                    (cy + half).round() as i64,
                    rgb,
                );
            }
        }
    }
    for _ in 0..g.u.int_in_range(0..=32)? {
        let x = i64::from(g.u.int_in_range(0..=at.w)?);
        let y = i64::from(g.u.int_in_range(0..=at.h)?);
        let s = i64::from(g.u.int_in_range(1u8..=8)?);
        let rgb: [u8; 3] = g.u.arbitrary()?;
        at.fill_rect(buf, x, y, x + s, y + s, rgb);
    }
    Ok(())
}

fn run(u: &mut Unstructured) -> Result<()> {
    let wild = u.arbitrary::<u8>()? >= 128;
    let g = &mut Gen { u, wild };
    let (cam_w, cam_h, k) = intrinsics(g)?;
    let pose = pose(g)?;
    let pattern = pattern(g)?;
    let gamut = gamut(g)?;

    // The frame: its own size (usually the camera's), format, stride and buffer.
    let (w, h) = if g.chance(1, 8)? {
        (g.side()?, g.side()?)
    } else {
        (cam_w, cam_h)
    };
    let format = *g.u.choose(&[
        PixelFormat::Rgb8,
        PixelFormat::Bgr8,
        PixelFormat::Rgba8,
        PixelFormat::Bgra8,
    ])?;
    let row = w as usize * format.bytes_per_pixel();
    let stride = match g.u.int_in_range(0..=7)? {
        5 => usize::from(g.u.arbitrary::<u16>()?),
        6 => row.saturating_sub(g.u.int_in_range(1..=4)?),
        7 => usize::MAX,
        _ => row + g.u.int_in_range(0..=16)?,
    };
    let needed = stride.saturating_mul(h as usize);
    let len = if g.chance(1, 8)? {
        let delta = g.u.int_in_range(-MAX_BUFFER_DELTA..=MAX_BUFFER_DELTA)?;
        needed.saturating_add_signed(delta as isize)
    } else {
        needed
    }
    .min(MAX_BUFFER_BYTES);
    let mut buf = vec![0u8; len];
    let at = Layout {
        w,
        h,
        stride,
        format,
    };
    let scene = match (&k, &pose, &pattern) {
        (Ok(k), Ok(p), Ok(m)) => Some((k, p, m)),
        _ => None,
    };
    paint(g, &mut buf, &at, scene)?;

    let (Ok(k), Ok(pose), Ok(pattern), Ok(gamut)) = (k, pose, pattern, gamut) else {
        return Ok(());
    };
    let n = pattern.len();
    let mut config = DetectorConfig::new(k, pattern);
    config.gamut = gamut;
    if g.chance(1, 4)? {
        // One gamut per marker (or a count one off), from a small palette.
        let count = n + usize::from(g.u.int_in_range(0..=2u8)?) - 1;
        let mut palette = Vec::new();
        for _ in 0..g.u.int_in_range(1..=MAX_FUZZ_GAMUTS)? {
            if let Ok(x) = self::gamut(g)? {
                palette.push(x);
            }
        }
        if !palette.is_empty() {
            let mut list = Vec::with_capacity(count);
            for _ in 0..count {
                list.push(*g.u.choose(&palette)?);
            }
            config.marker_gamuts = Some(list);
        }
    }
    config.matching = matching(g, n)?;
    if g.chance(1, 4)? {
        // Any floor range, reversed ones included (Detector::new refuses those).
        config.value_floor_range = (g.u.arbitrary()?, g.u.arbitrary()?);
    }
    let params = config.matching;
    let Ok(mut det) = Detector::new(config) else {
        return Ok(());
    };
    let Ok(frame) = Frame::new(&buf, w, h, stride, format) else {
        return Ok(());
    };

    // Stage and tracking calls first: `detect` must not depend on what they left.
    for _ in 0..g.u.int_in_range(0..=3)? {
        match g.u.int_in_range(0..=2)? {
            0 => {
                if let Ok(Ok(mut pass)) = det.pass(&frame, &pose) {
                    if pass.label().is_ok() {
                        if let Ok(d) = pass.locate() {
                            check(&d, w, h, n, &params);
                        }
                    }
                }
            }
            1 => {
                if let Ok(Ok(d)) = det.track(&frame, &pose) {
                    check(&d, w, h, n, &params);
                }
            }
            _ => {
                let _ = det.detect(&frame, &pose);
            }
        }
    }
    let first = det.detect(&frame, &pose);
    // A miss carries its reason by type; only a detection has more to check.
    if let Ok(Ok(d)) = &first {
        check(d, w, h, n, &params);
    }
    // Compared as Debug text: exact for every f64 (shortest round-trip form),
    // and a NaN in an error (a depth overflowing to NaN) equals itself.
    let again = det.detect(&frame, &pose);
    assert_eq!(
        format!("{first:?}"),
        format!("{again:?}"),
        "a second detect on the same input differs"
    );

    // Tracking over the same frame as the camera moves a little: the window
    // around the last detection first, then the whole frame. At least one step,
    // so that short inputs (a clean scene, found) search a window.
    for _ in 0..=g.u.int_in_range(0..=2)? {
        let step = Vector3::new(g.num(0.0, 2.0)?, g.num(0.0, 2.0)?, g.num(0.0, 2.0)?);
        let Ok(moved) = Pose::new(*pose.rotation(), pose.position() + step) else {
            continue;
        };
        let tracked = det.track(&frame, &moved);
        match &tracked {
            Ok(Ok(d)) => check(d, w, h, n, &params),
            // The reason travels with the miss; a window hit always has a detection.
            Ok(Err(_)) => assert!(!det.window_hit(), "a window hit without a detection"),
            Err(_) => {}
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});
