//! Exact polygon coverage: the area of a polygon inside each pixel square.

/// An image point (u, v).
pub(super) type Pt = [f64; 2];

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
pub(super) fn area(poly: &[Pt]) -> f64 {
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
pub(super) fn for_each_coverage(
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
