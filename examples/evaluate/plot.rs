//! PNG charts (lines with points, bars, dashed reference lines) drawn with
//! plotters into a bitmap, text in the bundled DejaVu Sans (no system fonts
//! needed): the report builds a [`Chart`], [`save`] draws and writes it.

use std::error::Error;
use std::path::Path;

use image::{Rgb, RgbImage};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::register_font as register_font_bytes;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub const BLUE: Rgb<u8> = Rgb([31, 119, 180]);
pub const ORANGE: Rgb<u8> = Rgb([230, 120, 20]);
pub const GREEN: Rgb<u8> = Rgb([44, 160, 44]);
pub const RED: Rgb<u8> = Rgb([214, 39, 40]);
pub const GREY: Rgb<u8> = Rgb([120, 120, 120]);
pub const PURPLE: Rgb<u8> = Rgb([148, 103, 189]);
pub const BLACK_ISH: Rgb<u8> = Rgb([40, 40, 40]);
const GRID: Rgb<u8> = Rgb([228, 228, 228]);

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 620;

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

/// The font every chart's text uses, registered with plotters once.
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| register_font_bytes(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the bundled font does not parse".into())
    }
}

fn rgb(c: Rgb<u8>) -> RGBColor {
    RGBColor(c.0[0], c.0[1], c.0[2])
}

type Plot<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type Root<'b> = DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>;

/// Grid lines and labels at the chart's own ticks (plotters would pick its own
/// positions): labels are drawn on the root area beside the plot's edges.
fn draw_ticks(root: &Root, plot: &mut Plot, chart: &Chart) -> Result<(), Box<dyn Error>> {
    let (x0, x1) = chart.x_range;
    let (y0, y1) = chart.y_range;
    let grid = rgb(GRID).stroke_width(1);
    let font = (FONT, 15).into_font().color(&BLACK);
    for (v, label) in &chart.x_ticks {
        plot.draw_series(LineSeries::new([(*v, y0), (*v, y1)], grid))?;
        let (px, py) = plot.backend_coord(&(*v, y0));
        let style = font.clone().pos(Pos::new(HPos::Center, VPos::Top));
        root.draw(&Text::new(label.clone(), (px, py + 8), style))?;
    }
    for (v, label) in &chart.y_ticks {
        plot.draw_series(LineSeries::new([(x0, *v), (x1, *v)], grid))?;
        let (px, py) = plot.backend_coord(&(x0, *v));
        let style = font.clone().pos(Pos::new(HPos::Right, VPos::Center));
        root.draw(&Text::new(label.clone(), (px - 8, py), style))?;
    }
    Ok(())
}

/// Bars, then dashed reference lines, then the series, each with a legend entry
/// when it has a label.
fn draw_content(plot: &mut Plot, chart: &Chart) -> Result<(), Box<dyn Error>> {
    let (y0, y1) = chart.y_range;
    let label_font = (FONT, 15).into_font().color(&BLACK);
    for bar in &chart.bars {
        let c = rgb(bar.colour);
        plot.draw_series(std::iter::once(Rectangle::new(
            [(bar.x0, y0), (bar.x1, bar.y)],
            c.filled(),
        )))?;
        if !bar.label.is_empty() {
            let style = label_font.clone().pos(Pos::new(HPos::Center, VPos::Bottom));
            plot.draw_series(std::iter::once(Text::new(
                bar.label.clone(),
                ((bar.x0 + bar.x1) / 2.0, bar.y),
                style,
            )))?;
        }
    }
    for rule in &chart.rules {
        let style = rgb(rule.colour).stroke_width(2);
        plot.draw_series(DashedLineSeries::new(
            [(rule.at, y0), (rule.at, y1)],
            10,
            6,
            style,
        ))?
        .label(rule.label.clone())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 22, y)], style));
    }
    for series in &chart.series {
        let c = rgb(series.colour);
        let line = plot.draw_series(LineSeries::new(
            series.points.iter().copied(),
            c.stroke_width(3),
        ))?;
        if !series.label.is_empty() {
            line.label(series.label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 22, y)], c.stroke_width(3)));
        }
        if series.dot_radius > 0 {
            let r = series.dot_radius;
            plot.draw_series(series.points.iter().map(|&p| Circle::new(p, r, c.filled())))?;
        }
    }
    Ok(())
}

/// Draws the chart with plotters into an RGB image.
pub fn draw(chart: &Chart) -> Result<RgbImage, Box<dyn Error>> {
    register_font()?;
    let mut buf = vec![255u8; WIDTH as usize * HEIGHT as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE)?;
        let (x0, x1) = chart.x_range;
        let (y0, y1) = chart.y_range;
        let mut plot = ChartBuilder::on(&root)
            .caption(&chart.title, (FONT, 26))
            .margin(16)
            .x_label_area_size(64)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        plot.configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(&chart.x_label)
            .y_desc(&chart.y_label)
            .axis_desc_style((FONT, 18))
            .draw()?;
        draw_ticks(&root, &mut plot, chart)?;
        draw_content(&mut plot, chart)?;
        let position = match chart.legend {
            Corner::TopRight => SeriesLabelPosition::UpperRight,
            Corner::BottomRight => SeriesLabelPosition::LowerRight,
            Corner::BottomLeft => SeriesLabelPosition::LowerLeft,
        };
        let labelled = chart.rules.iter().any(|r| !r.label.is_empty())
            || chart.series.iter().any(|s| !s.label.is_empty());
        if labelled {
            plot.configure_series_labels()
                .position(position)
                .legend_area_size(30)
                .label_font((FONT, 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        if !chart.note.is_empty() {
            let style = (FONT, 14).into_font().color(&rgb(GREY));
            root.draw_text(&chart.note, &style, (16, HEIGHT as i32 - 20))?;
        }
        root.present()?;
    }
    RgbImage::from_raw(WIDTH, HEIGHT, buf).ok_or_else(|| "chart buffer of the wrong size".into())
}

/// Draws the chart and writes it as PNG.
pub fn save(chart: &Chart, path: &Path) -> Result<(), Box<dyn Error>> {
    draw(chart)?.save(path)?;
    Ok(())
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
