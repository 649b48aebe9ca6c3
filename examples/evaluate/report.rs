//! The Markdown report, its PNG plots and the per-scene CSV.

use std::error::Error;
use std::fmt::Write as _;
use std::path::Path;

use colormark::{DetectorConfig, Pattern};

use super::plot::{self, Bar, Chart, Corner, Rule, Series};
use super::scenes::{self, Camera, Outcome, Res, Verdict};
use super::stats::{histogram, pct, percentile, Stats};
use super::{
    Plan, RunInfo, MOTION_R, OPERATING_PX, SET_ACCURACY, SET_CLUTTER, SET_HIDE_ONE, SET_HIDE_RCM,
    SET_MOTION, SET_SIZE, SIZES_PX,
};

/// Paper's Table 4 and the brief's targets.
const PAPER_SMALLEST_PX: f64 = 10.2;
const ARUCO_SMALLEST_PX: f64 = 20.0;
const REQ_SMALLEST_PX: f64 = 14.5;
const PAPER_ACCURACY_DEG: f64 = 0.12;
const ARUCO_ACCURACY_DEG: f64 = 0.06;
const REQ_ACCURACY_DEG: f64 = 0.14;
const PAPER_MOTION_R: f64 = 0.0175;
const ARUCO_MOTION_R: f64 = 0.0011;
const REQ_MOTION_R: f64 = 0.012;
/// The paper's Eq. (13) scale from the Pi camera's FOV to the flight camera's.
const FOV_FLIGHT_DEG: f64 = 5.1;
const FOV_PI_DEG: f64 = 26.5;

const T_SIZE6: f64 = 95.0;
const T_SIZE8: f64 = 99.0;
const T_MEDIAN_PX: f64 = 0.05;
const T_P95_PX: f64 = 0.25;
const T_FLIGHT_DEG: f64 = 0.001;
const T_MOTION_0175: f64 = 95.0;
const T_MOTION_025: f64 = 50.0;
const T_CLUTTER: f64 = 99.0;
const T_HIDE_ONE: f64 = 95.0;
const T_HIDE_RCM: f64 = 90.0;
const T_WRONG: f64 = 0.5;
/// Most wrong detections listed one by one in the report.
const MAX_LISTED: usize = 30;
/// Rate defining "detectable" in the Table 4 comparison, %.
const DETECTABLE: f64 = 95.0;

fn group(outcomes: &[Outcome], set: usize, point: usize) -> Vec<&Outcome> {
    outcomes
        .iter()
        .filter(|o| o.job.set == set && o.job.point == point)
        .collect()
}

fn set_of(outcomes: &[Outcome], set: usize) -> Vec<&Outcome> {
    outcomes.iter().filter(|o| o.job.set == set).collect()
}

fn f_pct(x: f64) -> String {
    if x.is_nan() {
        "n/a".into()
    } else {
        format!("{x:.1} %")
    }
}

fn f_num(x: f64, decimals: usize) -> String {
    if x.is_nan() {
        "n/a".into()
    } else {
        format!("{x:.decimals$}")
    }
}

/// A small number in degrees or pixels with 2 significant digits beyond zeros.
fn f_small(x: f64) -> String {
    if x.is_nan() {
        return "n/a".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let digits = (1 - x.abs().log10().floor() as i32).clamp(1, 9) as usize;
    format!("{x:.digits$}")
}

fn met(ok: Option<bool>) -> &'static str {
    match ok {
        Some(true) => "yes",
        Some(false) => "**NO**",
        None => "**n/a**",
    }
}

struct Row {
    metric: String,
    target: String,
    measured: String,
    ok: Option<bool>,
}

/// Smallest size at which the rate is ≥ `level` there and at every larger size.
fn smallest_detectable(sizes: &[f64], rates: &[f64], level: f64) -> Option<f64> {
    let mut best = None;
    for (s, r) in sizes.iter().zip(rates).rev() {
        if *r >= level {
            best = Some(*s);
        } else {
            break;
        }
    }
    best
}

/// Largest R at which the rate is ≥ `level` there and at every smaller R.
fn largest_tolerated(rs: &[f64], rates: &[f64], level: f64) -> Option<f64> {
    let mut best = None;
    for (r, rate) in rs.iter().zip(rates) {
        if *rate >= level {
            best = Some(*r);
        } else {
            break;
        }
    }
    best
}

fn rate(s: &Stats) -> f64 {
    pct(s.correct, s.n)
}

/// The cells the per-point tables of sets 1 and 3 share: scenes, correct with the
/// true and the perturbed pose, wrong, missed, errors, RCM inferred, median RCM
/// error and not-found reasons (`n` perturbed, `x` true pose).
fn outcome_cells(n: &Stats, x: &Stats) -> String {
    format!(
        "{} | {} | {} | {} | {} | {} | {} | {} | {}",
        n.n,
        f_pct(rate(x)),
        f_pct(rate(n)),
        n.wrong,
        n.missed,
        n.errors,
        n.inferred,
        f_small(percentile(&n.px_err, 0.5)),
        reasons(n)
    )
}

fn reasons(s: &Stats) -> String {
    if s.reasons.is_empty() {
        return "-".into();
    }
    s.reasons
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The figures' file names.
const FIG_SIZE: &str = "fig1_detection_vs_marker_size.png";
const FIG_ANGLE_FLIGHT: &str = "fig2_angle_error_flight.png";
const FIG_ANGLE_PI: &str = "fig3_angle_error_pi.png";
const FIG_MOTION: &str = "fig4_detection_vs_motion_blur.png";
const FIG_OCCLUSION: &str = "fig5_clutter_and_occlusion.png";

/// Every statistic the figures and the report read, computed once from the outcomes
/// (`_exact`: detected with the true pose; otherwise the perturbed pose).
struct Tally {
    size_noisy: Vec<Stats>,
    size_exact: Vec<Stats>,
    acc_exact: Vec<Stats>,
    motion: Vec<Stats>,
    motion_exact: Vec<Stats>,
    clutter: Stats,
    clutter_exact: Stats,
    hide_one: Stats,
    hide_one_exact: Stats,
    hide_rcm: Stats,
    hide_rcm_exact: Stats,
    all: Stats,
    all_exact: Stats,
    size_rates: Vec<f64>,
    size_rates_exact: Vec<f64>,
    motion_rates: Vec<f64>,
    motion_rates_exact: Vec<f64>,
    flight: Stats,
    pi: Stats,
    min_from_8: f64,
    worst_from_8: f64,
    clutter_none: f64,
    rcm_inferred_rate: f64,
}

impl Tally {
    fn new(outcomes: &[Outcome]) -> Self {
        let size_noisy: Vec<Stats> = (0..SIZES_PX.len())
            .map(|i| Stats::of(group(outcomes, SET_SIZE, i), true))
            .collect();
        let size_exact: Vec<Stats> = (0..SIZES_PX.len())
            .map(|i| Stats::of(group(outcomes, SET_SIZE, i), false))
            .collect();
        let acc: Vec<Stats> = (0..2)
            .map(|i| Stats::of(group(outcomes, SET_ACCURACY, i), true))
            .collect();
        let acc_exact: Vec<Stats> = (0..2)
            .map(|i| Stats::of(group(outcomes, SET_ACCURACY, i), false))
            .collect();
        let motion: Vec<Stats> = (0..MOTION_R.len())
            .map(|i| Stats::of(group(outcomes, SET_MOTION, i), true))
            .collect();
        let motion_exact: Vec<Stats> = (0..MOTION_R.len())
            .map(|i| Stats::of(group(outcomes, SET_MOTION, i), false))
            .collect();
        let clutter = Stats::of(set_of(outcomes, SET_CLUTTER), true);
        let clutter_exact = Stats::of(set_of(outcomes, SET_CLUTTER), false);
        let hide_one = Stats::of(set_of(outcomes, SET_HIDE_ONE), true);
        let hide_one_exact = Stats::of(set_of(outcomes, SET_HIDE_ONE), false);
        let hide_rcm = Stats::of(set_of(outcomes, SET_HIDE_RCM), true);
        let hide_rcm_exact = Stats::of(set_of(outcomes, SET_HIDE_RCM), false);
        let all = Stats::of(outcomes.iter(), true);
        let all_exact = Stats::of(outcomes.iter(), false);

        let size_rates: Vec<f64> = size_noisy.iter().map(rate).collect();
        let size_rates_exact: Vec<f64> = size_exact.iter().map(rate).collect();
        let motion_rates: Vec<f64> = motion.iter().map(rate).collect();
        let motion_rates_exact: Vec<f64> = motion_exact.iter().map(rate).collect();
        let min_from_8 = SIZES_PX
            .iter()
            .zip(&size_rates)
            .filter(|(s, _)| **s >= 8.0)
            .map(|(_, r)| *r)
            .fold(f64::INFINITY, f64::min);
        let worst_from_8 = SIZES_PX
            .iter()
            .zip(&size_rates)
            .filter(|(s, _)| **s >= 8.0)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(f64::NAN, |(s, _)| *s);
        let flight = acc.first().cloned().unwrap_or_default();
        let pi = acc.get(1).cloned().unwrap_or_default();
        let clutter_none = pct(clutter.missed, clutter.n);
        let rcm_inferred_rate = pct(hide_rcm.correct_inferred, hide_rcm.n);

        Self {
            size_noisy,
            size_exact,
            acc_exact,
            motion,
            motion_exact,
            clutter,
            clutter_exact,
            hide_one,
            hide_one_exact,
            hide_rcm,
            hide_rcm_exact,
            all,
            all_exact,
            size_rates,
            size_rates_exact,
            motion_rates,
            motion_rates_exact,
            flight,
            pi,
            min_from_8,
            worst_from_8,
            clutter_none,
            rcm_inferred_rate,
        }
    }
}

fn med(v: &[f64]) -> f64 {
    percentile(v, 0.5)
}

fn p95(v: &[f64]) -> f64 {
    percentile(v, 0.95)
}

/// Whether set 3 renders a window of the flight camera rather than its full frame.
fn motion_window(plan: &Plan) -> bool {
    plan.sets
        .get(SET_MOTION)
        .and_then(|s| s.points.first())
        .is_some_and(|p| p.2.camera == Camera::FlightWindow)
}

/// The summary table: each target of the evaluation with what this run measured.
fn summary_rows(t: &Tally) -> Vec<Row> {
    let Tally {
        clutter,
        hide_one,
        hide_rcm,
        all,
        size_rates,
        motion_rates,
        flight,
        pi,
        ..
    } = t;
    let min_from_8 = t.min_from_8;
    let worst_from_8 = t.worst_from_8;
    let at_size = |px: f64| {
        SIZES_PX
            .iter()
            .position(|&s| s == px)
            .and_then(|i| size_rates.get(i).copied())
            .unwrap_or(f64::NAN)
    };
    let at_r = |r: f64| {
        MOTION_R
            .iter()
            .position(|&x| x == r)
            .and_then(|i| motion_rates.get(i).copied())
            .unwrap_or(f64::NAN)
    };
    let le = |x: f64, t: f64| (!x.is_nan()).then_some(x <= t);
    let ge = |x: f64, t: f64| (!x.is_nan()).then_some(x >= t);
    let mut rows = vec![
        Row {
            metric: "Correct detections at 6 px markers (perturbed pose)".into(),
            target: format!("≥ {T_SIZE6} %"),
            measured: f_pct(at_size(6.0)),
            ok: ge(at_size(6.0), T_SIZE6),
        },
        Row {
            metric: "Correct detections at every size 8-20 px (lowest point)".into(),
            target: format!("≥ {T_SIZE8} %"),
            measured: if min_from_8.is_finite() {
                format!("{} (at {worst_from_8} px)", f_pct(min_from_8))
            } else {
                "n/a".into()
            },
            ok: ge(min_from_8, T_SIZE8),
        },
    ];
    for (name, s) in [("flight", flight), ("Pi V2", pi)] {
        rows.push(Row {
            metric: format!("RCM error at 15 px, {name} camera: median"),
            target: format!("≤ {T_MEDIAN_PX} px"),
            measured: format!("{} px", f_small(med(&s.px_err))),
            ok: le(med(&s.px_err), T_MEDIAN_PX),
        });
        rows.push(Row {
            metric: format!("RCM error at 15 px, {name} camera: p95"),
            target: format!("≤ {T_P95_PX} px"),
            measured: format!("{} px", f_small(p95(&s.px_err))),
            ok: le(p95(&s.px_err), T_P95_PX),
        });
    }
    rows.push(Row {
        metric: "Angle error at 15 px, flight camera: p95".into(),
        target: format!("≤ {T_FLIGHT_DEG}°"),
        measured: format!("{}°", f_small(p95(&flight.ang_err))),
        ok: le(p95(&flight.ang_err), T_FLIGHT_DEG),
    });
    rows.push(Row {
        metric: "Correct detections at motion blur R = 0.0175".into(),
        target: format!("≥ {T_MOTION_0175} %"),
        measured: f_pct(at_r(0.0175)),
        ok: ge(at_r(0.0175), T_MOTION_0175),
    });
    rows.push(Row {
        metric: "Correct detections at motion blur R = 0.025".into(),
        target: format!("≥ {T_MOTION_025} %"),
        measured: f_pct(at_r(0.025)),
        ok: ge(at_r(0.025), T_MOTION_025),
    });
    let clutter_none = pct(clutter.missed, clutter.n);
    rows.push(Row {
        metric: "Clutter only (no marker drawn): not found".into(),
        target: format!("≥ {T_CLUTTER} %"),
        measured: f_pct(clutter_none),
        ok: ge(clutter_none, T_CLUTTER),
    });
    rows.push(Row {
        metric: "One non-RCM marker hidden: correct".into(),
        target: format!("≥ {T_HIDE_ONE} %"),
        measured: f_pct(rate(hide_one)),
        ok: ge(rate(hide_one), T_HIDE_ONE),
    });
    let rcm_inferred_rate = pct(hide_rcm.correct_inferred, hide_rcm.n);
    rows.push(Row {
        metric: "RCM hidden: RCM reported within 3 px and flagged `rcm_inferred`".into(),
        target: format!("≥ {T_HIDE_RCM} %"),
        measured: format!(
            "{} (within 3 px, flagged or not: {})",
            f_pct(rcm_inferred_rate),
            f_pct(rate(hide_rcm))
        ),
        ok: ge(rcm_inferred_rate, T_HIDE_RCM),
    });
    let wrong_rate = pct(all.wrong, all.n);
    rows.push(Row {
        metric: "Wrong detections over all sets (perturbed pose)".into(),
        target: format!("≤ {T_WRONG} %"),
        measured: format!("{} ({} of {})", f_pct(wrong_rate), all.wrong, all.n),
        ok: le(wrong_rate, T_WRONG),
    });
    let error_count = all.errors;
    rows.push(Row {
        metric: "Render or detect errors over all sets".into(),
        target: "0".into(),
        measured: format!("{error_count}"),
        ok: Some(error_count == 0),
    });

    rows
}

/// Figure 1: correct detections against marker size.
fn figure_size(plan: &Plan, t: &Tally, out: &Path) -> Result<(), Box<dyn Error>> {
    let Tally {
        size_noisy,
        size_rates,
        size_rates_exact,
        ..
    } = t;
    let mut c = Chart::new(
        "Correct RCM detections vs marker size (Figs. 11-12)",
        "marker drawing size (px)",
        "correct detections (%)",
    );
    c.x_range = (2.5, 20.5);
    c.y_range = (0.0, 105.0);
    c.x_ticks = SIZES_PX.iter().map(|s| (*s, format!("{s}"))).collect();
    c.y_ticks = plot::nice_ticks(0.0, 100.0, 5);
    c.series = vec![
        Series {
            label: "true pose".into(),
            colour: plot::BLUE,

            points: SIZES_PX
                .iter()
                .copied()
                .zip(size_rates_exact.iter().copied())
                .collect(),
            dot_radius: 8,
        },
        Series {
            label: "pose perturbed (0.5 deg, 3 m)".into(),
            colour: plot::ORANGE,
            points: SIZES_PX
                .iter()
                .copied()
                .zip(size_rates.iter().copied())
                .collect(),
            dot_radius: 5,
        },
        Series {
            label: "wrong (perturbed pose)".into(),
            colour: plot::RED,
            points: SIZES_PX
                .iter()
                .zip(size_noisy)
                .map(|(s, st)| (*s, pct(st.wrong, st.n)))
                .collect(),
            dot_radius: 5,
        },
    ];
    c.rules = vec![
        Rule {
            at: PAPER_SMALLEST_PX,
            label: "paper 10.2 px".into(),
            colour: plot::GREY,
        },
        Rule {
            at: REQ_SMALLEST_PX,
            label: "requirement 14.5 px".into(),
            colour: plot::PURPLE,
        },
    ];
    c.legend = Corner::BottomRight;
    c.note = format!(
        "{} scenes per size; flight camera 1280x720, fx 14493 px",
        plan.sets.get(SET_SIZE).map_or(0, |s| s.per_point)
    );
    plot::save(&c, &out.join(FIG_SIZE))?;
    Ok(())
}

/// Figures 2 and 3: histograms of the angle error with each camera.
fn figures_angle(t: &Tally, out: &Path) -> Result<(), Box<dyn Error>> {
    let Tally { flight, pi, .. } = t;
    for (i, (s, cam, file)) in [
        (flight, "flight camera", FIG_ANGLE_FLIGHT),
        (pi, "Pi V2 camera", FIG_ANGLE_PI),
    ]
    .into_iter()
    .enumerate()
    {
        let d = &s.ang_err;
        let top = percentile(d, 0.99).max(percentile(d, 0.5) * 3.0);
        let ticks = plot::nice_ticks(0.0, if top > 0.0 { top * 1.15 } else { 1e-4 }, 6);
        let hi = ticks
            .last()
            .map_or(1e-4, |t| t.0)
            .max(if top > 0.0 { top * 1.15 } else { 1e-4 });
        let bins = 30;
        let (counts, over) = histogram(d, hi, bins);
        let ymax = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
        let mut c = Chart::new(
            &format!("Angle error, {cam}, 15 px markers"),
            "angle error |(az, el) - truth| (deg)",
            "scenes",
        );
        c.x_range = (0.0, hi);
        c.x_ticks = ticks;
        c.y_range = (0.0, (ymax * 1.15).ceil());
        c.y_ticks = plot::count_ticks(c.y_range.1, 6);
        c.bars = counts
            .iter()
            .enumerate()
            .map(|(b, &n)| Bar {
                x0: hi * b as f64 / bins as f64,
                x1: hi * (b + 1) as f64 / bins as f64,
                y: n as f64,
                colour: if i == 0 { plot::BLUE } else { plot::ORANGE },
                label: String::new(),
            })
            .collect();
        c.rules = vec![
            Rule {
                at: med(d),
                label: format!("median {} deg", f_small(med(d))),
                colour: plot::GREEN,
            },
            Rule {
                at: p95(d),
                label: format!("p95 {} deg", f_small(p95(d))),
                colour: plot::RED,
            },
        ];
        c.legend = Corner::TopRight;
        c.note = format!(
            "{} correct detections of {} scenes; {} beyond the axis",
            d.len(),
            s.n,
            over
        );
        plot::save(&c, &out.join(file))?;
    }

    Ok(())
}

/// Figure 4: correct detections against motion blur.
fn figure_motion(plan: &Plan, t: &Tally, out: &Path) -> Result<(), Box<dyn Error>> {
    let Tally {
        motion,
        motion_rates,
        motion_rates_exact,
        ..
    } = t;
    let mut c = Chart::new(
        "Correct RCM detections vs motion blur (Fig. 17)",
        "motion blur strength R = w E / theta (blur = R x 1280 px)",
        "correct detections (%)",
    );
    c.x_range = (-0.001, 0.031);
    c.y_range = (0.0, 105.0);
    c.x_ticks = plot::nice_ticks(0.0, 0.03, 6);
    c.y_ticks = plot::nice_ticks(0.0, 100.0, 5);
    c.series = vec![
        Series {
            label: "true pose".into(),
            colour: plot::BLUE,

            points: MOTION_R
                .iter()
                .copied()
                .zip(motion_rates_exact.iter().copied())
                .collect(),
            dot_radius: 8,
        },
        Series {
            label: "pose perturbed (0.5 deg, 3 m)".into(),
            colour: plot::ORANGE,
            points: MOTION_R
                .iter()
                .copied()
                .zip(motion_rates.iter().copied())
                .collect(),
            dot_radius: 5,
        },
        Series {
            label: "wrong (perturbed pose)".into(),
            colour: plot::RED,
            points: MOTION_R
                .iter()
                .zip(motion)
                .map(|(r, st)| (*r, pct(st.wrong, st.n)))
                .collect(),
            dot_radius: 5,
        },
    ];
    c.rules = vec![
        Rule {
            at: REQ_MOTION_R,
            label: "requirement 0.012".into(),
            colour: plot::PURPLE,
        },
        Rule {
            at: PAPER_MOTION_R,
            label: "paper 0.0175".into(),
            colour: plot::GREY,
        },
    ];
    c.legend = Corner::BottomLeft;
    c.note = format!(
        "{} scenes per point; 15 px markers; {}",
        plan.sets.get(SET_MOTION).map_or(0, |s| s.per_point),
        if motion_window(plan) {
            "384x288 window of the flight camera"
        } else {
            "flight camera 1280x720"
        }
    );
    plot::save(&c, &out.join(FIG_MOTION))?;
    Ok(())
}

/// Figure 5: the clutter-only and occlusion sets against their targets.
fn figure_occlusion(t: &Tally, out: &Path) -> Result<(), Box<dyn Error>> {
    let Tally { hide_one, .. } = t;
    let clutter_none = t.clutter_none;
    let rcm_inferred_rate = t.rcm_inferred_rate;
    let cats: Vec<(&str, f64, f64)> = vec![
        ("clutter: none found", clutter_none, T_CLUTTER),
        ("1 hidden: correct", rate(hide_one), T_HIDE_ONE),
        ("RCM hidden: inferred", rcm_inferred_rate, T_HIDE_RCM),
    ];
    let mut c = Chart::new("Clutter-only and occlusion sets", "set", "success (%)");
    c.x_range = (-0.5, cats.len() as f64 - 0.5);
    c.y_range = (0.0, 105.0);
    c.y_ticks = plot::nice_ticks(0.0, 100.0, 5);
    c.x_ticks = cats
        .iter()
        .enumerate()
        .map(|(i, (l, _, _))| (i as f64, (*l).to_string()))
        .collect();
    for (i, (_, v, t)) in cats.iter().enumerate() {
        let x = i as f64;
        c.bars.push(Bar {
            x0: x - 0.3,
            x1: x + 0.3,
            y: if v.is_nan() { 0.0 } else { *v },
            colour: if *v >= *t { plot::GREEN } else { plot::RED },
            label: f_pct(*v),
        });
        c.series.push(Series {
            label: String::new(),
            colour: plot::BLACK_ISH,
            points: vec![(x - 0.35, *t), (x + 0.35, *t)],
            dot_radius: 0,
        });
    }
    c.legend = Corner::BottomRight;
    c.note = "bars: success, green = target met, red = not met; black lines: targets".into();
    plot::save(&c, &out.join(FIG_OCCLUSION))?;
    Ok(())
}

/// The figures, `scenes.csv` and `report.md` under `out`; returns the file names.
pub fn write(
    plan: &Plan,
    outcomes: &[Outcome],
    info: &RunInfo,
    out: &Path,
) -> Result<Vec<String>, Box<dyn Error>> {
    let t = Tally::new(outcomes);
    let rows = summary_rows(&t);
    figure_size(plan, &t, out)?;
    figures_angle(&t, out)?;
    figure_motion(plan, &t, out)?;
    figure_occlusion(&t, out)?;
    let csv = "scenes.csv";
    write_csv(outcomes, &out.join(csv))?;
    let mut files: Vec<String> = [
        FIG_SIZE,
        FIG_ANGLE_FLIGHT,
        FIG_ANGLE_PI,
        FIG_MOTION,
        FIG_OCCLUSION,
        csv,
    ]
    .map(String::from)
    .to_vec();

    let mut r = String::new();
    let r = &mut r;
    section_run(r, plan, outcomes, info);
    section_summary(r, &rows);
    section_table4(r, &t);
    section_conditions(r)?;
    section_size(r, &t);
    section_accuracy(r, &t)?;
    section_motion(r, plan, &t);
    section_occlusion(r, &t);
    section_overall(r, plan, outcomes, &t);
    section_frames(r, plan, outcomes);
    let _ = writeln!(r, "## Files\n");
    for f in &files {
        let _ = writeln!(r, "- [`{f}`]({f})");
    }
    std::fs::write(out.join("report.md"), r.as_str())?;
    files.insert(0, "report.md".to_string());
    Ok(files)
}

/// The title, how the run was made and how long it took.
fn section_run(r: &mut String, plan: &Plan, outcomes: &[Outcome], info: &RunInfo) {
    let n_total = outcomes.len();
    let _ = writeln!(
        r,
        "# colormark evaluation: the paper's Section 5 under flight-like conditions\n"
    );
    if plan.quick {
        let _ = writeln!(
            r,
            "> **Quick run** ({} scenes per point): the numbers are indicative only; the \
             targets are judged on the full run (≥ 100 scenes per point).\n",
            plan.per_point
        );
    }
    let _ = writeln!(
        r,
        "Reproduces Hirai & Ueba (2025), *Aerospace* 12(3) 216, Section 5 (Figs. 11-12, 14-15, 17 \
         and Table 4) with frames rendered by `colormark::synth` and detected by \
         `colormark::Detector`.\n"
    );
    let args: Vec<String> = std::env::args().skip(1).collect();
    let _ = writeln!(
        r,
        "- Command (from the crate root): `cargo run --release --example evaluate -- {}`",
        args.join(" ")
    );
    let wall_s = info.wall_s;
    let _ = writeln!(
        r,
        "- Wall time: **{wall_s:.0} s** ({:.1} min) for **{n_total} scenes** on {} rayon threads \
         (render + detect; the detector runs twice per scene, with the true and the perturbed pose)",
        wall_s / 60.0,
        rayon::current_num_threads()
    );
    if let Some(cpu) = info.cpu_s {
        let threads = rayon::current_num_threads().max(1) as f64;
        let _ = writeln!(
            r,
            "- CPU time of the process: {cpu:.0} s, i.e. {:.0} % of {} threads' capacity; 1-minute load \
             average {} at the start, {} at the end (other work on the machine slows the run; \
             with the machine to itself it would take about {:.0} s)",
            100.0 * cpu / (wall_s * threads).max(1e-9),
            threads,
            info.load.0.map_or("n/a".into(), |l| format!("{l:.2}")),
            info.load.1.map_or("n/a".into(), |l| format!("{l:.2}")),
            cpu / threads
        );
    }
    let _ = writeln!(
        r,
        "- Run seed: {} (every scene has its own seed, listed in `scenes.csv`)",
        plan.seed
    );
    let _ = writeln!(r, "- Scenes per set:");
    for (si, set) in plan.sets.iter().enumerate() {
        let os = set_of(outcomes, si);
        let secs: f64 = os.iter().map(|o| o.render_s).sum();
        if !plan.runs(si) {
            let _ = writeln!(r, "  - {}: not run (`--only`)", set.name);
            continue;
        }
        let _ = writeln!(
            r,
            "  - {}: {} × {} = {} scenes (summed per-scene render time {:.0} s)",
            set.name,
            match set.points.len() {
                1 => "1 point".to_string(),
                n => format!("{n} points"),
            },
            set.per_point,
            os.len(),
            secs
        );
    }
    let det_ms: Vec<f64> = {
        let mut v: Vec<f64> = outcomes
            .iter()
            .filter(|o| o.truth.is_some())
            .map(|o| o.detect_ms)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let _ = writeln!(
        r,
        "- `Detector::detect` time per frame (perturbed pose, while other scenes render): median {} ms, p95 {} ms\n",
        f_num(percentile(&det_ms, 0.5), 2),
        f_num(percentile(&det_ms, 0.95), 2)
    );
    section_tracking(r, outcomes);
}

/// `track` on the frame and pose of every `detect` that found the pattern: how
/// often it stayed in its window, whether it gave the same result, its time.
fn section_tracking(r: &mut String, outcomes: &[Outcome]) {
    let checks: Vec<_> = outcomes.iter().filter_map(|o| o.track).collect();
    let n = checks.len();
    let hits = checks.iter().filter(|t| t.window_hit).count();
    let identical = checks.iter().filter(|t| t.identical).count();
    let max_diff = checks
        .iter()
        .filter_map(|t| t.rcm_diff_px)
        .fold(0.0, f64::max);
    let mut hit_ms: Vec<f64> = checks
        .iter()
        .filter(|t| t.window_hit)
        .map(|t| t.track_ms)
        .collect();
    hit_ms.sort_by(f64::total_cmp);
    let _ = writeln!(
        r,
        "- `Detector::track` on the same frame and perturbed pose after each of the {n} found \
         detections: window hits **{hits} of {n}** ({}), identical to detect's result in \
         {identical} of {n} (largest RCM difference {max_diff:.2e} px); a window hit takes median \
         {} ms, p95 {} ms\n",
        f_pct(100.0 * hits as f64 / n.max(1) as f64),
        f_num(percentile(&hit_ms, 0.5), 3),
        f_num(percentile(&hit_ms, 0.95), 3)
    );
}

/// The summary table and the targets not met.
fn section_summary(r: &mut String, rows: &[Row]) {
    let _ = writeln!(r, "## Summary\n");
    let _ = writeln!(r, "| Metric | Target | Measured | Met? |");
    let _ = writeln!(r, "|---|---|---|---|");
    for row in rows {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} |",
            row.metric,
            row.target,
            row.measured,
            met(row.ok)
        );
    }
    let not_met: Vec<&Row> = rows.iter().filter(|x| x.ok != Some(true)).collect();
    if not_met.is_empty() {
        let _ = writeln!(r, "\nEvery target is met.\n");
    } else {
        let _ = writeln!(r, "\n**Targets not met:**\n");
        for row in not_met {
            let _ = writeln!(
                r,
                "- {}: measured {}, target {}{}",
                row.metric,
                row.measured,
                row.target,
                if row.ok.is_none() {
                    " (not measurable in this build)"
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(r);
    }
}

/// This run beside the paper's Table 4.
fn section_table4(r: &mut String, t: &Tally) {
    let Tally {
        size_rates,
        motion_rates,
        flight,
        pi,
        ..
    } = t;
    let smallest = smallest_detectable(&SIZES_PX, size_rates, DETECTABLE);
    let smallest_50 = smallest_detectable(&SIZES_PX, size_rates, 50.0);
    let largest_r = largest_tolerated(&MOTION_R, motion_rates, DETECTABLE);
    let largest_r_50 = largest_tolerated(&MOTION_R, motion_rates, 50.0);
    let pi_converted = p95(&pi.ang_err) * FOV_FLIGHT_DEG / FOV_PI_DEG;

    let _ = writeln!(r, "## Beside the paper's Table 4\n");
    let _ = writeln!(
        r,
        "| Item | Requirement (Table 2) | Paper, colour markers | Paper, ArUco | This run |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|");
    let _ = writeln!(
        r,
        "| Smallest detectable marker | < {REQ_SMALLEST_PX} px | {PAPER_SMALLEST_PX} px | {ARUCO_SMALLEST_PX} px | {} (≥ {DETECTABLE} % correct there and at every larger size; ≥ 50 %: {}) |",
        smallest.map_or("none".into(), |s| if Some(&s) == SIZES_PX.first() {
            format!("**≤ {s} px** (the smallest size tested)")
        } else {
            format!("**{s} px**")
        }),
        smallest_50.map_or("none".into(), |s| format!("{s} px")),
    );
    let _ = writeln!(
        r,
        "| Direction accuracy | < {REQ_ACCURACY_DEG}° | {PAPER_ACCURACY_DEG}° (Pi camera 0.62°, scaled by 5.1/26.5) | {ARUCO_ACCURACY_DEG}° | flight camera p95 **{}°** (max {}°); Pi camera p95 {}° → scaled by 5.1/26.5 as Eq. (13): {}° |",
        f_small(p95(&flight.ang_err)),
        f_small(flight.ang_err.last().copied().unwrap_or(f64::NAN)),
        f_small(p95(&pi.ang_err)),
        f_small(pi_converted),
    );
    let _ = writeln!(
        r,
        "| Motion blur tolerated | > {REQ_MOTION_R} | {PAPER_MOTION_R} | {ARUCO_MOTION_R} | {} (≥ {DETECTABLE} % correct there and at every smaller R; ≥ 50 %: {}) |\n",
        largest_r.map_or("none".into(), |x| if Some(&x) == MOTION_R.last() {
            format!("**≥ {x}** (the largest R tested)")
        } else {
            format!("**{x}**")
        }),
        largest_r_50.map_or("none".into(), |x| format!("{x}")),
    );
    let _ = writeln!(
        r,
        "The paper measured on real images with a Pi V2 camera, 26 mm markers indoors and ArUco poses; \
         these are synthetic frames whose truth is exact and which have no Bayer demosaicing, lens \
         aberration or lighting change, so the accuracy row compares a render-exact error with a \
         rotary-table measurement and the size and blur rows are upper bounds on what real frames give. \"Smallest detectable\" in the paper is where the rate \
         \"declines markedly\"; here it is the ≥ {DETECTABLE} % point.\n"
    );
}

/// The conditions every set shares.
fn section_conditions(r: &mut String) -> Result<(), Box<dyn Error>> {
    let k = Camera::Flight.intrinsics()?;
    let pattern = Pattern::grid3x3(scenes::MARKER_M, scenes::PITCH_M)?;
    let cfg = DetectorConfig::new(k, pattern);
    let _ = writeln!(r, "## Conditions\n");
    let _ = writeln!(r, "All sets unless stated:\n");
    let _ = writeln!(
        r,
        "- Flight camera (paper Table 1): 1280×720, f = 50 mm, 3.45 µm pixels, fx = fy = {:.2} px, \
         {:.2}° horizontal FOV (`SceneSpec::flight`).",
        k.fx(),
        2.0 * (640.0 / k.fx()).atan().to_degrees()
    );
    let _ = writeln!(
        r,
        "- Pattern: 3×3 grid of {} m square markers at {} m pitch (`Pattern::grid3x3`), colour `MARKER_RED`; \
         the RCM is the centre marker.",
        scenes::MARKER_M,
        scenes::PITCH_M
    );
    let _ = writeln!(
        r,
        "- Camera roll uniform in ±{}°, pattern plane tilted uniform in ±{}° about a random in-plane axis.",
        scenes::ROLL_DEG,
        scenes::TILT_DEG
    );
    let _ = writeln!(
        r,
        "- RCM position uniform over every position where the whole pattern (each marker's extent, \
         0.75 × marker size + 1 px, plus half the motion blur) stays in the frame."
    );
    let _ = writeln!(
        r,
        "- Background: `Background::Terrain` with a random seed. Red clutter (`MARKER_RED`, the markers' \
         own colour): {}-{} blobs of {}-{} × the marker size (decoys of marker size), {}-{} large objects \
         (40-150 px), kept out of a disc around the RCM whose radius is the farthest marker centre + \
         0.75 × marker size + 1 px (+ half the blur length), i.e. just outside the pattern (≈ 3.6 × marker size).",
        scenes::CLUTTER_COUNT.0,
        scenes::CLUTTER_COUNT.1,
        scenes::CLUTTER_SIZE_REL.0,
        scenes::CLUTTER_SIZE_REL.1,
        scenes::CLUTTER_LARGE.0,
        scenes::CLUTTER_LARGE.1
    );
    let _ = writeln!(
        r,
        "- Lens blur σ uniform {}-{} px, sensor noise σ uniform {}-{} (0-255 scale), gain uniform {}-{}, \
         JPEG quality uniform {}-{}.",
        scenes::LENS_BLUR_PX.0,
        scenes::LENS_BLUR_PX.1,
        scenes::NOISE_SIGMA.0,
        scenes::NOISE_SIGMA.1,
        scenes::GAIN.0,
        scenes::GAIN.1,
        scenes::JPEG_Q.0,
        scenes::JPEG_Q.1
    );
    let _ = writeln!(
        r,
        "- Pose given to the detector: the true pose with its attitude turned by an angle uniform in \
         [0, {}°] about a random axis and its position moved by a distance uniform in [0, {} m] in a \
         random direction (the paper's Fig. 12 test at flight scale). Each frame is also detected with \
         the true pose; the perturbed pose is the primary condition of every number unless a column \
         says \"true pose\".",
        scenes::POSE_ERR_DEG,
        scenes::POSE_ERR_M
    );
    let _ = writeln!(
        r,
        "- A detection is **correct** if found with the reported RCM within {} px of the truth, \
         **wrong** if found farther away (any detection in a clutter-only frame is wrong), \
         **missed** if not found.",
        scenes::CORRECT_PX
    );
    let _ = writeln!(
        r,
        "- Detector: `DetectorConfig::new(intrinsics, Pattern::grid3x3(2, 4))` with its defaults \
         (red preset), plain `detect`. Matching parameters this run: `{:?}`.\n",
        cfg.matching
    );

    Ok(())
}

/// Set 1: detection rate against marker size.
fn section_size(r: &mut String, t: &Tally) {
    let Tally {
        size_noisy,
        size_exact,
        ..
    } = t;
    let _ = writeln!(r, "## Set 1: detection rate vs marker size (Figs. 11-12)\n");
    let _ = writeln!(r, "![detection vs marker size]({FIG_SIZE})\n");
    let _ = writeln!(
        r,
        "| Marker (px) | Scenes | Correct, true pose | Correct, perturbed | Wrong, perturbed | Missed, perturbed | Errors | RCM inferred | Median RCM error (px) | Not-found reasons (perturbed) |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|");
    for (i, s) in SIZES_PX.iter().enumerate() {
        let (Some(n), Some(x)) = (size_noisy.get(i), size_exact.get(i)) else {
            continue;
        };
        let _ = writeln!(r, "| {s} | {} |", outcome_cells(n, x));
    }
    let _ = writeln!(r);
}

/// Set 2: direction accuracy with each camera.
fn section_accuracy(r: &mut String, t: &Tally) -> Result<(), Box<dyn Error>> {
    let kp = Camera::PiV2.intrinsics()?;
    let Tally {
        acc_exact,
        flight,
        pi,
        ..
    } = t;
    let _ = writeln!(
        r,
        "## Set 2: direction accuracy at 15 px markers (Figs. 14-15)\n"
    );
    let _ = writeln!(
        r,
        "Flight camera as above; Pi V2 camera of the experiment (Table 3): \
         `Intrinsics::from_sensor(1280, 720, 3.04, 0.00112)`, fx = {:.1} px, {:.1}° horizontal FOV, the \
         camera placed with the same construction as `SceneSpec::flight` (checked identical for the \
         flight camera at start-up) so the markers are 15 px (the RCM {:.0} m away). Errors are over \
         correct detections. Angle error = |(azimuth, elevation) − truth| as a 2-D norm.\n",
        kp.fx(),
        2.0 * (640.0 / kp.fx()).atan().to_degrees(),
        kp.fx() * scenes::MARKER_M / OPERATING_PX
    );
    let _ = writeln!(r, "![angle error, flight camera]({FIG_ANGLE_FLIGHT})\n");
    let _ = writeln!(r, "![angle error, Pi camera]({FIG_ANGLE_PI})\n");
    let _ = writeln!(
        r,
        "| Camera | Scenes | Correct (perturbed) | Correct (true pose) | Wrong | RCM error median / p95 / max (px) | Angle error median / p95 / max (deg) | p95 scaled to 5.1° FOV (deg) |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
    for (i, (s, cam)) in [(flight, Camera::Flight), (pi, Camera::PiV2)]
        .into_iter()
        .enumerate()
    {
        let scale = if cam == Camera::PiV2 {
            FOV_FLIGHT_DEG / FOV_PI_DEG
        } else {
            1.0
        };
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} / {} / {} | {} / {} / {} | {} |",
            cam.name(),
            s.n,
            f_pct(rate(s)),
            f_pct(acc_exact.get(i).map_or(f64::NAN, rate)),
            s.wrong,
            f_small(med(&s.px_err)),
            f_small(p95(&s.px_err)),
            f_small(s.px_err.last().copied().unwrap_or(f64::NAN)),
            f_small(med(&s.ang_err)),
            f_small(p95(&s.ang_err)),
            f_small(s.ang_err.last().copied().unwrap_or(f64::NAN)),
            f_small(p95(&s.ang_err) * scale),
        );
    }
    let _ = writeln!(r);

    Ok(())
}

/// Set 3: detection rate against motion blur.
fn section_motion(r: &mut String, plan: &Plan, t: &Tally) {
    let Tally {
        motion,
        motion_exact,
        ..
    } = t;
    let _ = writeln!(r, "## Set 3: detection rate vs motion blur (Fig. 17)\n");
    let _ = writeln!(
        r,
        "15 px markers. Linear motion blur (`MotionBlur`) of length R × 1280 px (Eq. 10 with the \
         flight camera's width) in a uniformly random direction, on top of every other condition. \
         Plain `detect` (no angular-rate hint).\n"
    );
    if motion_window(plan) {
        let _ = writeln!(
            r,
            "**Deviation:** these frames are a {}×{} px window of the flight camera's frame (same fx, \
             principal point at the window centre; the detector is configured with those \
             intrinsics), not the full 1280×720, because the renderer's motion blur costs ~2-6 s per \
             1280×720 frame at these lengths on this machine (about an hour for the set). Clutter in \
             the window has {}× the full frame's density (and at least one large object). \
             `--motion-full-frame` renders the set at 1280×720.\n",
            scenes::WINDOW.0,
            scenes::WINDOW.1,
            scenes::WINDOW_CLUTTER_DENSITY
        );
    }
    let _ = writeln!(r, "![detection vs motion blur]({FIG_MOTION})\n");
    let _ = writeln!(
        r,
        "| R | Blur (px) | Scenes | Correct, true pose | Correct, perturbed | Wrong | Missed | Errors | RCM inferred | Median RCM error (px) | Not-found reasons |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (i, rr) in MOTION_R.iter().enumerate() {
        let (Some(n), Some(x)) = (motion.get(i), motion_exact.get(i)) else {
            continue;
        };
        let _ = writeln!(
            r,
            "| {rr} | {:.1} | {} |",
            rr * f64::from(scenes::WIDTH),
            outcome_cells(n, x)
        );
    }
    let _ = writeln!(r);
}

/// Set 4: clutter only and occlusion.
fn section_occlusion(r: &mut String, t: &Tally) {
    let Tally {
        clutter,
        clutter_exact,
        hide_one,
        hide_one_exact,
        hide_rcm,
        hide_rcm_exact,
        ..
    } = t;
    let rcm_inferred_rate = t.rcm_inferred_rate;
    let _ = writeln!(r, "## Set 4: clutter only and occlusion\n");
    let _ = writeln!(
        r,
        "Flight camera, marker size uniform {}-{} px. Clutter only: every marker invisible, heavy clutter \
         of {}-{} marker-sized blobs ({}-{} × the marker size, anywhere, no keep-out) and {}-{} large \
         objects. Occlusion: one non-RCM marker (uniformly chosen) or the RCM not drawn, normal clutter.\n",
        scenes::SET4_MARKER_PX.0,
        scenes::SET4_MARKER_PX.1,
        scenes::HEAVY_COUNT.0,
        scenes::HEAVY_COUNT.1,
        scenes::HEAVY_SIZE_REL.0,
        scenes::HEAVY_SIZE_REL.1,
        scenes::HEAVY_LARGE.0,
        scenes::HEAVY_LARGE.1
    );
    let _ = writeln!(r, "![clutter and occlusion]({FIG_OCCLUSION})\n");
    let _ = writeln!(
        r,
        "| Set | Scenes | Not found | Correct (≤ 3 px) | Wrong | Flagged `rcm_inferred` | Errors | Same, true pose: correct / wrong | Not-found reasons |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
    for (name, s, x) in [
        ("Clutter only", clutter, clutter_exact),
        ("One non-RCM marker hidden", hide_one, hide_one_exact),
        ("RCM hidden", hide_rcm, hide_rcm_exact),
    ] {
        let _ = writeln!(
            r,
            "| {name} | {} | {} ({}) | {} ({}) | {} | {} | {} | {} / {} | {} |",
            s.n,
            s.missed,
            f_pct(pct(s.missed, s.n)),
            s.correct,
            f_pct(rate(s)),
            s.wrong,
            s.inferred,
            s.errors,
            x.correct,
            x.wrong,
            reasons(s)
        );
    }
    let _ = writeln!(r);
    let _ = writeln!(
        r,
        "For the RCM-hidden set the target counts detections within 3 px of the hidden RCM that are \
         flagged `Detection::rcm_inferred`: {} of {} ({}).\n",
        hide_rcm.correct_inferred,
        hide_rcm.n,
        f_pct(rcm_inferred_rate)
    );
}

/// Wrong detections and errors over every set.
fn section_overall(r: &mut String, plan: &Plan, outcomes: &[Outcome], t: &Tally) {
    let Tally { all, all_exact, .. } = t;
    let _ = writeln!(r, "## Wrong detections and errors over all sets\n");
    let _ = writeln!(
        r,
        "| Pose given | Scenes | Correct | Wrong | Missed | Errors | Wrong rate |"
    );
    let _ = writeln!(r, "|---|---|---|---|---|---|---|");
    for (name, s) in [("perturbed", all), ("true", all_exact)] {
        let _ = writeln!(
            r,
            "| {name} | {} | {} | {} | {} | {} | {} |",
            s.n,
            s.correct,
            s.wrong,
            s.missed,
            s.errors,
            f_pct(pct(s.wrong, s.n))
        );
    }
    let _ = writeln!(r);
    let wrong: Vec<&Outcome> = outcomes
        .iter()
        .filter(|o| o.verdict(&o.noisy) == Verdict::Wrong)
        .collect();
    if !wrong.is_empty() {
        let _ = writeln!(
            r,
            "Wrong detections (perturbed pose; a clutter-only false positive is measured from the \
             invisible pattern's RCM){}:\n",
            if wrong.len() > MAX_LISTED {
                format!(", the first {MAX_LISTED} of {}", wrong.len())
            } else {
                String::new()
            }
        );
        let _ = writeln!(
            r,
            "| Set | Point | Scene | Seed | Marker (px) | Hidden | Error (px) | Markers matched | Inferred | Residual (px) | Ambiguity |"
        );
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|---|---|");
        for o in wrong.iter().take(MAX_LISTED) {
            let Res::Found(f) = &o.noisy else { continue };
            let set = plan.sets.get(o.job.set);
            let _ = writeln!(
                r,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                set.map_or("?", |s| s.name),
                set.and_then(|s| s.points.get(o.job.point))
                    .map_or("?", |p| p.0.as_str()),
                o.job.index,
                o.job.seed,
                o.truth
                    .map_or("?".into(), |t| format!("{:.1}", t.marker_px)),
                o.hidden.map_or("-".into(), |h| h.to_string()),
                f_num(o.px_error(f).unwrap_or(f64::NAN), 1),
                f.markers_matched,
                f.rcm_inferred,
                f_num(f.residual_px, 2),
                f_num(f.ambiguity, 2),
            );
        }
        let _ = writeln!(r);
    }

    let mut texts = all.error_texts.clone();
    for (k, v) in &all_exact.error_texts {
        if k.starts_with("detect") {
            *texts.entry(format!("{k} (true pose)")).or_default() += v;
        }
    }
    if texts.is_empty() {
        let _ = writeln!(r, "No render or detect errors.\n");
    } else {
        let _ = writeln!(r, "Errors (counted, not fatal):\n");
        for (k, v) in texts {
            let _ = writeln!(r, "- {v} × {k}");
        }
        let _ = writeln!(r);
    }
}

/// Links to the first frame of every point, when `--frames` saved them.
fn section_frames(r: &mut String, plan: &Plan, outcomes: &[Outcome]) {
    if !plan.frames {
        return;
    }
    {
        let _ = writeln!(r, "## Example frames\n");
        let _ = writeln!(
            r,
            "The first scene of every point, as given to the detector (`--frames`):\n"
        );
        for (si, set) in plan.sets.iter().enumerate() {
            if !plan.runs(si) {
                continue;
            }
            let links: Vec<String> = set
                .points
                .iter()
                .enumerate()
                .filter_map(|(pi, (label, _, _))| {
                    let o = group(outcomes, si, pi)
                        .into_iter()
                        .find(|o| o.job.index == 0)?;
                    let name = scenes::frame_name(&o.job);
                    Some(format!("[{label}](frames/{name})"))
                })
                .collect();
            let _ = writeln!(r, "- {}: {}", set.name, links.join(", "));
        }
        let _ = writeln!(r);
    }
}

/// The columns of `scenes.csv`, one row per scene.
const CSV_HEADER: [&str; 31] = [
    "set",
    "point",
    "index",
    "seed",
    "camera",
    "marker_px",
    "truth_u",
    "truth_v",
    "motion_r",
    "blur_px",
    "hide",
    "hidden",
    "pose_err_deg",
    "pose_err_m",
    "render_s",
    "detect_ms",
    "verdict",
    "px_err",
    "angle_err_deg",
    "markers_matched",
    "rcm_inferred",
    "residual_px",
    "ambiguity",
    "reason",
    "verdict_true_pose",
    "px_err_true_pose",
    "render_error",
    "track_window_hit",
    "track_rcm_diff_px",
    "track_identical",
    "track_ms",
];

/// Every scene's conditions and outcomes (perturbed pose, and the verdict and error
/// with the true pose) as `scenes.csv`. Free text loses its commas and line breaks
/// so that the file also splits on plain commas.
fn write_csv(outcomes: &[Outcome], path: &Path) -> Result<(), Box<dyn Error>> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record(CSV_HEADER)?;
    let opt4 = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.4}"));
    for o in outcomes {
        let (v, e, a, m, inf, res, amb, reason) = describe(o, &o.noisy);
        let (vx, ex, ..) = describe(o, &o.exact);
        let record: [String; 31] = [
            o.job.set.to_string(),
            o.job.point.to_string(),
            o.job.index.to_string(),
            o.job.seed.to_string(),
            format!("{:?}", o.job.cond.camera),
            opt4(o.truth.map(|t| t.marker_px)),
            opt4(o.truth.map(|t| t.rcm_px[0])),
            opt4(o.truth.map(|t| t.rcm_px[1])),
            o.job.cond.motion_r.to_string(),
            o.blur_px.to_string(),
            format!("{:?}", o.job.cond.hide),
            o.hidden.map_or(String::new(), |h| h.to_string()),
            o.pose_err_deg.to_string(),
            o.pose_err_m.to_string(),
            format!("{:.3}", o.render_s),
            format!("{:.3}", o.detect_ms),
            v.to_string(),
            e,
            a,
            m,
            inf,
            res,
            amb,
            reason,
            vx.to_string(),
            ex,
            o.render_error
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n'], ";"),
            o.track.map_or(String::new(), |t| t.window_hit.to_string()),
            o.track
                .and_then(|t| t.rcm_diff_px)
                .map_or(String::new(), |x| format!("{x:.3e}")),
            o.track.map_or(String::new(), |t| t.identical.to_string()),
            o.track
                .map_or(String::new(), |t| format!("{:.3}", t.track_ms)),
        ];
        w.write_record(&record)?;
    }
    w.flush()?;
    Ok(())
}

type Described = (
    &'static str,
    String,
    String,
    String,
    String,
    String,
    String,
    String,
);

fn describe(o: &Outcome, r: &Res) -> Described {
    let v = match o.verdict(r) {
        Verdict::Correct => "correct",
        Verdict::Wrong => "wrong",
        Verdict::Missed => "missed",
        Verdict::Error => "error",
    };
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.6}"));
    match r {
        Res::Found(f) => (
            v,
            opt(o.px_error(f)),
            opt(o.angle_error(f)),
            f.markers_matched.to_string(),
            f.rcm_inferred.to_string(),
            opt(Some(f.residual_px)),
            opt(Some(f.ambiguity)),
            String::new(),
        ),
        Res::NotFound(why) => (
            v,
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            why.clone(),
        ),
        Res::Error(e) => (
            v,
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            e.replace([',', '\n'], ";"),
        ),
        Res::Skipped => (
            v,
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            "not rendered".into(),
        ),
    }
}
