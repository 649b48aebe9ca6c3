//! Red clutter objects: ellipses, rectangles and polygons scattered over the scene.

use super::canvas::Canvas;
use super::coverage::Pt;
use super::rng::Stream;
use super::{equal_area_scale, ngon, to_f32, Clutter, DISC_SIDES};

/// Size of large clutter objects in pixels.
const LARGE_OBJECT_PX: (f64, f64) = (40.0, 150.0);

/// Placement attempts per clutter blob before it is dropped; keeps a keep-out
/// zone that covers the whole frame from looping forever.
const PLACEMENT_ATTEMPTS: usize = 64;

pub(super) fn paint_clutter(canvas: &mut Canvas, c: &Clutter) {
    let mut rng = Stream::new(c.seed);
    let (w, h) = (canvas.width as f64, canvas.height as f64);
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
        canvas.paint_polygon(&poly, base.map(|v| (v * shade).min(255.0)));
    }
}
