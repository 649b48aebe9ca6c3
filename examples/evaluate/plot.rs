//! Small PNG charts (lines with points, bars) drawn with `image`/`imageproc` and
//! the built-in bitmap font: axes with ticks and labels, a title and a legend.

use std::path::Path;

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_filled_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;

use super::font::{self, Direction};

pub const BLUE: Rgb<u8> = Rgb([31, 119, 180]);
pub const ORANGE: Rgb<u8> = Rgb([230, 120, 20]);
pub const GREEN: Rgb<u8> = Rgb([44, 160, 44]);
pub const RED: Rgb<u8> = Rgb([214, 39, 40]);
pub const GREY: Rgb<u8> = Rgb([120, 120, 120]);
pub const PURPLE: Rgb<u8> = Rgb([148, 103, 189]);
pub const BLACK_ISH: Rgb<u8> = Rgb([40, 40, 40]);
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const GRID: Rgb<u8> = Rgb([228, 228, 228]);

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 620;
const LEFT: i64 = 110;
const RIGHT: i64 = 30;
const TOP: i64 = 76;
const BOTTOM: i64 = 92;
const TEXT: u32 = 2;
const TITLE: u32 = 3;

/// A line through points, drawn with a dot at each.
pub struct Series {
    pub label: String,
    pub colour: Rgb<u8>,
    pub points: Vec<(f64, f64)>,
    /// Radius of the dot at each point, pixels (0 for none).
    pub dot_radius: i32,
}

/// A bar from `x0` to `x1`, of height `y`.
pub struct Bar {
    pub x0: f64,
    pub x1: f64,
    pub y: f64,
    pub colour: Rgb<u8>,
    /// Text drawn above the bar (empty for none).
    pub label: String,
}

/// A dashed vertical reference line at x = `at`, labelled above the plot.
pub struct Rule {
    pub at: f64,
    pub label: String,
    pub colour: Rgb<u8>,
}

/// Where the legend goes inside the plot area.
#[derive(Clone, Copy)]
pub enum Corner {
    TopRight,
    BottomRight,
    BottomLeft,
}

/// One chart.
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Tick positions and labels; empty means automatic.
    pub x_ticks: Vec<(f64, String)>,
    pub y_ticks: Vec<(f64, String)>,
    pub series: Vec<Series>,
    pub bars: Vec<Bar>,
    /// Bar legend entries (colour, text).
    pub bar_legend: Vec<(Rgb<u8>, String)>,
    pub rules: Vec<Rule>,
    pub legend: Corner,
    /// A line of small text under the x-axis label (e.g. sample counts).
    pub note: String,
}

impl Chart {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            x_ticks: Vec::new(),
            y_ticks: Vec::new(),
            series: Vec::new(),
            bars: Vec::new(),
            bar_legend: Vec::new(),
            rules: Vec::new(),
            legend: Corner::BottomRight,
            note: String::new(),
        }
    }
}

/// Tick positions at 1, 2 or 5 × 10^k, about `n` of them, with labels.
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<(f64, String)> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) || n == 0 {
        return vec![(lo, fmt_tick(lo, 1.0))];
    }
    let raw = span / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last)
        .map(|k| {
            let v = k as f64 * step;
            (v, fmt_tick(v, step))
        })
        .collect()
}

/// Ticks for counts: like [`nice_ticks`] but with a step of at least 1.
pub fn count_ticks(hi: f64, n: usize) -> Vec<(f64, String)> {
    let t = nice_ticks(0.0, hi.max(1.0), n);
    let step = match (t.first(), t.get(1)) {
        (Some(a), Some(b)) => b.0 - a.0,
        _ => 1.0,
    };
    let step = step.ceil().max(1.0) as i64;
    (0..=hi.max(1.0).floor() as i64)
        .step_by(step as usize)
        .map(|k| (k as f64, k.to_string()))
        .collect()
}

/// The largest text scale, at most `max`, at which `s` fits in `width` pixels.
fn fit_scale(s: &str, max: u32, width: i64) -> u32 {
    (1..=max)
        .rev()
        .find(|&k| i64::from(font::text_width(s, k)) <= width)
        .unwrap_or(1)
}

/// A tick label with as many decimals as the step needs.
fn fmt_tick(v: f64, step: f64) -> String {
    let mut decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 12.0) as usize
    } else {
        0
    };
    let scaled = step * 10f64.powi(decimals as i32);
    if (scaled - scaled.round()).abs() > 1e-6 {
        decimals += 1;
    }
    let v = if v.abs() < step.abs() * 1e-9 { 0.0 } else { v };
    format!("{v:.decimals$}")
}

struct Frame {
    x0: i64,
    y0: i64,
    w: i64,
    h: i64,
    xr: (f64, f64),
    yr: (f64, f64),
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        self.x0 as f64 + (x - self.xr.0) / (self.xr.1 - self.xr.0) * self.w as f64
    }
    fn py(&self, y: f64) -> f64 {
        (self.y0 + self.h) as f64 - (y - self.yr.0) / (self.yr.1 - self.yr.0) * self.h as f64
    }
    fn clamp_x(&self, x: f64) -> f64 {
        x.clamp(self.x0 as f64, (self.x0 + self.w) as f64)
    }
    fn clamp_y(&self, y: f64) -> f64 {
        y.clamp(self.y0 as f64, (self.y0 + self.h) as f64)
    }
}

fn thick_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>, width: i32) {
    let half = width / 2;
    for d in -half..=half {
        for e in -half..=half {
            draw_line_segment_mut(
                img,
                (a.0 as f32 + d as f32, a.1 as f32 + e as f32),
                (b.0 as f32 + d as f32, b.1 as f32 + e as f32),
                colour,
            );
        }
    }
}

fn dashed_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    if len <= 0.0 {
        return;
    }
    let (dash, gap) = (10.0, 6.0);
    let mut t = 0.0;
    while t < len {
        let t1 = (t + dash).min(len);
        let p = |s: f64| (a.0 + (b.0 - a.0) * s / len, a.1 + (b.1 - a.1) * s / len);
        thick_line(img, p(t), p(t1), colour, 2);
        t += dash + gap;
    }
}

fn fill_rect(img: &mut RgbImage, x: i64, y: i64, w: i64, h: i64, colour: Rgb<u8>) {
    if w > 0 && h > 0 {
        draw_filled_rect_mut(
            img,
            Rect::at(x as i32, y as i32).of_size(w as u32, h as u32),
            colour,
        );
    }
}

fn text(img: &mut RgbImage, x: i64, y: i64, scale: u32, s: &str, colour: Rgb<u8>) {
    font::draw_text(img, x, y, scale, s, colour, Direction::Horizontal);
}

fn text_centred(img: &mut RgbImage, cx: i64, y: i64, scale: u32, s: &str, colour: Rgb<u8>) {
    let w = i64::from(font::text_width(s, scale));
    text(img, cx - w / 2, y, scale, s, colour);
}

/// Draws the chart.
pub fn draw(chart: &Chart) -> RgbImage {
    let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, WHITE);
    let f = Frame {
        x0: LEFT,
        y0: TOP,
        w: i64::from(WIDTH) - LEFT - RIGHT,
        h: i64::from(HEIGHT) - TOP - BOTTOM,
        xr: chart.x_range,
        yr: chart.y_range,
    };
    let x_ticks = if chart.x_ticks.is_empty() {
        nice_ticks(chart.x_range.0, chart.x_range.1, 8)
    } else {
        chart.x_ticks.clone()
    };
    let y_ticks = if chart.y_ticks.is_empty() {
        nice_ticks(chart.y_range.0, chart.y_range.1, 6)
    } else {
        chart.y_ticks.clone()
    };

    // Grid.
    let (left, right) = (f.x0 as f64, (f.x0 + f.w) as f64);
    let (top, bottom) = (f.y0 as f64, (f.y0 + f.h) as f64);
    for (v, _) in &y_ticks {
        let y = f.py(*v);
        if y >= top - 0.5 && y <= bottom + 0.5 {
            thick_line(&mut img, (left, y), (right, y), GRID, 1);
        }
    }
    for (v, _) in &x_ticks {
        let x = f.px(*v);
        if x >= left - 0.5 && x <= right + 0.5 {
            thick_line(&mut img, (x, top), (x, bottom), GRID, 1);
        }
    }

    // Bars.
    for b in &chart.bars {
        let xa = f.clamp_x(f.px(b.x0)).round() as i64;
        let xb = f.clamp_x(f.px(b.x1)).round() as i64;
        let yt = f.clamp_y(f.py(b.y)).round() as i64;
        let yb = f.clamp_y(f.py(chart.y_range.0.max(0.0))).round() as i64;
        fill_rect(&mut img, xa + 1, yt, xb - xa - 1, yb - yt, b.colour);
        if !b.label.is_empty() {
            let y = (yt - 22).max(f.y0 + 4);
            text_centred(&mut img, (xa + xb) / 2, y, TEXT, &b.label, BLACK);
        }
    }

    // Reference rules, labelled above the plot: the first to the left of its
    // rule, the next to the right, and so on, so that two close rules stay legible.
    for (i, r) in chart.rules.iter().enumerate() {
        let x = f.px(r.at);
        if !(left..=right).contains(&x) {
            continue;
        }
        dashed_line(&mut img, (x, top), (x, bottom), r.colour);
        let w = i64::from(font::text_width(&r.label, TEXT));
        let lx = if i % 2 == 0 {
            x as i64 - 4 - w
        } else {
            x as i64 + 4
        };
        let lx = lx.clamp(f.x0, f.x0 + f.w - w);
        text(&mut img, lx, f.y0 - 20, TEXT, &r.label, r.colour);
    }

    // Series.
    for s in &chart.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (f.px(x), f.clamp_y(f.py(y))))
            .collect();
        for w in pts.windows(2) {
            thick_line(&mut img, w[0], w[1], s.colour, 3);
        }
        for p in pts.iter().filter(|_| s.dot_radius > 0) {
            draw_filled_circle_mut(
                &mut img,
                (p.0.round() as i32, p.1.round() as i32),
                s.dot_radius,
                s.colour,
            );
        }
    }

    // Axes box.
    thick_line(&mut img, (left, bottom), (right, bottom), BLACK, 1);
    thick_line(&mut img, (left, top), (left, bottom), BLACK, 1);
    thick_line(&mut img, (left, top), (right, top), BLACK, 0);
    thick_line(&mut img, (right, top), (right, bottom), BLACK, 0);

    // Ticks and their labels.
    let glyph_h = i64::from(font::CAP_H * TEXT);
    for (v, label) in &x_ticks {
        let x = f.px(*v);
        if x < left - 0.5 || x > right + 0.5 {
            continue;
        }
        thick_line(&mut img, (x, bottom), (x, bottom + 7.0), BLACK, 1);
        text_centred(&mut img, x as i64, f.y0 + f.h + 14, TEXT, label, BLACK);
    }
    for (v, label) in &y_ticks {
        let y = f.py(*v);
        if y < top - 0.5 || y > bottom + 0.5 {
            continue;
        }
        thick_line(&mut img, (left - 7.0, y), (left, y), BLACK, 1);
        let w = i64::from(font::text_width(label, TEXT));
        text(
            &mut img,
            f.x0 - 12 - w,
            y as i64 - glyph_h / 2,
            TEXT,
            label,
            BLACK,
        );
    }

    // Labels and title.
    text_centred(
        &mut img,
        f.x0 + f.w / 2,
        f.y0 + f.h + 42,
        TEXT,
        &chart.x_label,
        BLACK,
    );
    if !chart.note.is_empty() {
        let k = fit_scale(&chart.note, TEXT, i64::from(WIDTH) - 20);
        text_centred(
            &mut img,
            i64::from(WIDTH) / 2,
            f.y0 + f.h + 68,
            k,
            &chart.note,
            GREY,
        );
    }
    let yl = i64::from(font::text_width(&chart.y_label, TEXT));
    font::draw_text(
        &mut img,
        18,
        f.y0 + f.h / 2 + yl / 2,
        TEXT,
        &chart.y_label,
        BLACK,
        Direction::Up,
    );
    let k = fit_scale(&chart.title, TITLE, i64::from(WIDTH) - 20);
    text_centred(
        &mut img,
        i64::from(WIDTH) / 2,
        if k == TITLE { 20 } else { 26 },
        k,
        &chart.title,
        BLACK,
    );

    // Legend.
    let mut entries: Vec<(Rgb<u8>, &str, bool)> = chart
        .series
        .iter()
        .map(|s| (s.colour, s.label.as_str(), true))
        .collect();
    entries.extend(
        chart
            .bar_legend
            .iter()
            .map(|(c, l)| (*c, l.as_str(), false)),
    );
    entries.retain(|e| !e.1.is_empty());
    if !entries.is_empty() {
        let row_h = 24i64;
        let lw = entries
            .iter()
            .map(|e| i64::from(font::text_width(e.1, TEXT)))
            .max()
            .unwrap_or(0)
            + 56;
        let lh = entries.len() as i64 * row_h + 10;
        let (lx, ly) = match chart.legend {
            Corner::TopRight => (f.x0 + f.w - lw - 10, f.y0 + 10),
            Corner::BottomRight => (f.x0 + f.w - lw - 10, f.y0 + f.h - lh - 10),
            Corner::BottomLeft => (f.x0 + 10, f.y0 + f.h - lh - 10),
        };
        fill_rect(&mut img, lx, ly, lw, lh, WHITE);
        let (a, b) = ((lx as f64, ly as f64), ((lx + lw) as f64, (ly + lh) as f64));
        thick_line(&mut img, a, (b.0, a.1), GREY, 0);
        thick_line(&mut img, (a.0, b.1), b, GREY, 0);
        thick_line(&mut img, a, (a.0, b.1), GREY, 0);
        thick_line(&mut img, (b.0, a.1), b, GREY, 0);
        for (i, (colour, label, line)) in entries.iter().enumerate() {
            let y = ly + 8 + i as i64 * row_h;
            let mid = (y + glyph_h / 2) as f64;
            if *line {
                thick_line(
                    &mut img,
                    ((lx + 8) as f64, mid),
                    ((lx + 40) as f64, mid),
                    *colour,
                    3,
                );
                draw_filled_circle_mut(&mut img, (lx as i32 + 24, mid as i32), 5, *colour);
            } else {
                fill_rect(&mut img, lx + 12, y, 24, glyph_h, *colour);
            }
            text(&mut img, lx + 48, y, TEXT, label, BLACK);
        }
    }
    img
}

/// Draws the chart and writes it as PNG.
pub fn save(chart: &Chart, path: &Path) -> Result<(), image::ImageError> {
    draw(chart).save(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks() {
        let t = nice_ticks(0.0, 100.0, 5);
        assert_eq!(t.first().map(|x| x.1.as_str()), Some("0"));
        assert_eq!(t.last().map(|x| x.1.as_str()), Some("100"));
        let t = nice_ticks(0.0, 0.001, 5);
        assert!(t.iter().any(|x| x.1 == "0.0004"), "{:?}", t);
        let t = nice_ticks(0.0, 0.03, 6);
        assert!(t.iter().any(|x| x.1 == "0.005"), "{:?}", t);
    }
}
