//! HSV colour gamuts, their presets, and histogram equalisation of the value
//! channel reduced to a threshold (Section 3.1.1).
//!
//! Hue is OpenCV's hexcone hue in degrees, saturation `(max − min)/max`, value
//! `max(r, g, b)`. The value range applies to the *equalised* value: equalisation is
//! monotonic, so "equalised V in range" is the same as "raw V in an interval" that
//! one histogram per frame determines. No equalised image is ever written.

// Bounds: Hue·d is at most 5760·255 and d·65536 at most 2^24 (i32/i64); LUT indices are
// u8 values or loop counters below 256 into 256-entry arrays.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use crate::error::{Error, Result};

/// Hue thresholds are kept in 1/16 degree: fine enough that no 8-bit RGB hue
/// (whose spacing near a boundary is ≥ 60°/255 ≈ 0.24°) falls between a
/// threshold and its quantised form except exactly on it.
pub(crate) const HUE_SCALE: i32 = 16;
/// Saturation thresholds are kept in 1/65536.
pub(crate) const SAT_SCALE: i64 = 1 << 16;

/// Most distinct gamuts one pattern may use (markers may each carry their own):
/// the pass keeps one 16-bit mask a gamut and chunk.
pub const MAX_GAMUTS: usize = 4;

/// A colour gamut: hue range (wraps through 0° when `hue_deg.0 > hue_deg.1`),
/// saturation range and equalised-value range, all inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gamut {
    hue_deg: (f64, f64),
    saturation: (f64, f64),
    value: (f64, f64),
}

/// Named gamuts. Each has saturation [0.4, 1] and equalised value [0.25, 1]; hue:
///
/// | preset  | hue (degrees) |
/// |---------|---------------|
/// | red     | 340 – 20 (wraps through 0) |
/// | yellow  | 45 – 70       |
/// | green   | 90 – 150      |
/// | blue    | 200 – 260     |
/// | magenta | 285 – 330     |
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Preset {
    /// Hue 340°–20°.
    Red,
    /// Hue 45°–70°.
    Yellow,
    /// Hue 90°–150°.
    Green,
    /// Hue 200°–260°.
    Blue,
    /// Hue 285°–330°.
    Magenta,
}

impl Preset {
    /// The preset of a lower-case name (`"red"`, …).
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "red" => Self::Red,
            "yellow" => Self::Yellow,
            "green" => Self::Green,
            "blue" => Self::Blue,
            "magenta" => Self::Magenta,
            _ => return None,
        })
    }
    /// Every preset's name, for messages.
    pub const NAMES: &'static [&'static str] = &["red", "yellow", "green", "blue", "magenta"];
}

impl Default for Gamut {
    fn default() -> Self {
        Self::preset(Preset::Red)
    }
}

fn unit_range(field: &'static str, (low, high): (f64, f64)) -> Result<()> {
    let bad = |problem| {
        Err(Error::InvalidGamut {
            field,
            low,
            high,
            problem,
        })
    };
    if !low.is_finite() || !high.is_finite() {
        return bad("not finite");
    }
    if low < 0.0 || high > 1.0 {
        return bad("outside [0, 1]");
    }
    if low > high {
        return bad("inverted");
    }
    if low == high {
        return bad("empty");
    }
    Ok(())
}

impl Gamut {
    /// A gamut from inclusive ranges: hue in degrees in [0, 360] (wrapping when the
    /// first bound is larger), saturation and equalised value in [0, 1].
    ///
    /// # Errors
    /// Non-finite or out-of-range bounds, an empty range (equal bounds), or an
    /// inverted saturation or value range.
    pub fn new(hue_deg: (f64, f64), saturation: (f64, f64), value: (f64, f64)) -> Result<Self> {
        let (h0, h1) = hue_deg;
        let bad = |problem| {
            Err(Error::InvalidGamut {
                field: "hue_deg",
                low: h0,
                high: h1,
                problem,
            })
        };
        if !h0.is_finite() || !h1.is_finite() {
            return bad("not finite");
        }
        if !(0.0..=360.0).contains(&h0) || !(0.0..=360.0).contains(&h1) {
            return bad("outside [0, 360]");
        }
        if h0 == h1 {
            return bad("empty");
        }
        unit_range("saturation", saturation)?;
        unit_range("value", value)?;
        Ok(Self {
            hue_deg,
            saturation,
            value,
        })
    }

    /// A named gamut (see [`Preset`]).
    pub fn preset(p: Preset) -> Self {
        let hue_deg = match p {
            Preset::Red => (340.0, 20.0),
            Preset::Yellow => (45.0, 70.0),
            Preset::Green => (90.0, 150.0),
            Preset::Blue => (200.0, 260.0),
            Preset::Magenta => (285.0, 330.0),
        };
        Self {
            hue_deg,
            saturation: (0.4, 1.0),
            value: (0.25, 1.0),
        }
    }

    /// Whether a hue (degrees, in [0, 360)) is in the hue range.
    pub fn contains_hue(&self, h: f64) -> bool {
        let (lo, hi) = self.hue_deg;
        if lo > hi {
            h >= lo || h <= hi
        } else {
            h >= lo && h <= hi
        }
    }

    /// Hue range in degrees.
    pub fn hue_deg(&self) -> (f64, f64) {
        self.hue_deg
    }
    /// Saturation range.
    pub fn saturation(&self) -> (f64, f64) {
        self.saturation
    }
    /// Equalised value range.
    pub fn value(&self) -> (f64, f64) {
        self.value
    }

    /// The gamut's hue and saturation test in integer form.
    pub(crate) fn chroma_test(&self) -> ChromaTest {
        let q = |h: f64| (h * f64::from(HUE_SCALE)).round() as i32;
        let (h0, h1) = self.hue_deg;
        ChromaTest {
            h_lo: q(h0),
            h_hi: q(h1),
            wraps: h0 > h1,
            s_lo: (self.saturation.0 * SAT_SCALE as f64).ceil() as i64,
            s_hi: (self.saturation.1 * SAT_SCALE as f64).floor() as i64,
        }
    }

    /// The raw-value interval `[lo, hi]` whose equalised value lies in the gamut's
    /// value range, from a 256-bin histogram of `max(r, g, b)`; `None` when no raw
    /// value qualifies. Raw values absent from the histogram get the equalised value
    /// of the populated bin below them, as in OpenCV's lookup table.
    pub fn value_interval(&self, hist: &[u32; 256]) -> Option<(u8, u8)> {
        let lut = equalisation_lut(hist);
        let lo = (self.value.0 * 255.0 - 1e-9).ceil().max(0.0) as u32;
        let hi = (self.value.1 * 255.0 + 1e-9).floor().min(255.0) as u32;
        let mut first = None;
        let mut last = None;
        for (v, &e) in lut.iter().enumerate() {
            if (lo..=hi).contains(&u32::from(e)) {
                first.get_or_insert(v);
                last = Some(v);
            }
        }
        // The LUT is monotonic, so the qualifying raw values form one interval.
        Some((u8::try_from(first?).ok()?, u8::try_from(last?).ok()?))
    }
}

/// Histogram equalisation as OpenCV's `equalizeHist` defines it: the first populated
/// bin maps to 0 and the cumulative count is spread linearly over 0..=255.
pub fn equalisation_lut(hist: &[u32; 256]) -> [u8; 256] {
    let mut lut = [0u8; 256];
    let total: u64 = hist.iter().map(|&c| u64::from(c)).sum();
    let Some(i0) = hist.iter().position(|&c| c > 0) else {
        return lut;
    };
    let first = u64::from(hist[i0]);
    if first == total {
        // One grey level only: the flattened image is that level unchanged.
        lut.iter_mut().enumerate().for_each(|(i, l)| *l = i as u8);
        return lut;
    }
    let scale = 255.0 / (total - first) as f64;
    let mut sum = 0u64;
    for i in i0 + 1..256 {
        sum += u64::from(hist[i]);
        lut[i] = (sum as f64 * scale).round().clamp(0.0, 255.0) as u8;
    }
    lut
}

/// Hue and saturation thresholds in integers: hue in 1/[`HUE_SCALE`] degree,
/// saturation in 1/[`SAT_SCALE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ChromaTest {
    h_lo: i32,
    h_hi: i32,
    wraps: bool,
    s_lo: i64,
    s_hi: i64,
}

impl ChromaTest {
    /// `(h_lo, h_hi, wraps, s_lo, s_hi)` for the lane implementation.
    pub(crate) fn parts(&self) -> (i32, i32, bool, i64, i64) {
        (self.h_lo, self.h_hi, self.wraps, self.s_lo, self.s_hi)
    }

    /// Whether a pixel's hue and saturation are in the gamut. Written without
    /// division: hue·d is compared with the thresholds·d, where d = max − min.
    /// The reference that [`ChromaTest::accepts_fast`], which the pass uses, is
    /// tested against.
    #[cfg(test)]
    pub(crate) fn accepts(&self, r: u8, g: u8, b: u8) -> bool {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        let d = max - min;
        // Saturation: s_lo ≤ d/max·SCALE ≤ s_hi (max = 0 means s = 0).
        let ds = i64::from(d) * SAT_SCALE;
        let m = i64::from(max);
        if ds < self.s_lo * m || ds > self.s_hi * m || (max == 0 && self.s_lo > 0) {
            return false;
        }
        // Hexcone hue times d, in 1/16 degree (OpenCV's sector order: r, then g).
        let k = 60 * HUE_SCALE;
        let hd = if d == 0 {
            0
        } else if max == r {
            let h = k * (g - b);
            if h < 0 {
                h + 6 * k * d
            } else {
                h
            }
        } else if max == g {
            2 * k * d + k * (b - r)
        } else {
            4 * k * d + k * (r - g)
        };
        let (lo, hi) = (self.h_lo * d, self.h_hi * d);
        if self.wraps {
            hd >= lo || hd <= hi
        } else {
            hd >= lo && hd <= hi
        }
    }
}

impl ChromaTest {
    /// [`ChromaTest::accepts`] without branches, in 32-bit integers, for the pass's
    /// hot loop (mispredicted branches cost most of the branchy form on noisy
    /// pixels). Every product fits: `d·2^16`, `s·max` ≤ 2^16·255, and hue·d ≤
    /// 5760·255. Tested equal to `accepts` on every RGB triple.
    #[inline(always)]
    pub(crate) fn accepts_fast(&self, r: u8, g: u8, b: u8) -> bool {
        let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        let d = max - min;
        let ds = d << 16;
        // Saturation bounds are within 0..=2^16 (checked when the gamut is made).
        let (s_lo, s_hi) = (self.s_lo as i32, self.s_hi as i32);
        let sat = (ds >= s_lo * max) & (ds <= s_hi * max) & !((max == 0) & (s_lo > 0));
        let k = 60 * HUE_SCALE;
        let is_r = max == r;
        let is_g = !is_r & (max == g);
        let (o, base) = if is_r {
            (g - b, 0)
        } else if is_g {
            (b - r, 2 * k * d)
        } else {
            (r - g, 4 * k * d)
        };
        let h = base + k * o;
        // Only the r sector can go negative; it wraps to 300°..360°.
        let hd = h + i32::from(h < 0) * 6 * k * d;
        let (lo, hi) = (self.h_lo * d, self.h_hi * d);
        let above = hd >= lo;
        let below = hd <= hi;
        let hue = if self.wraps {
            above | below
        } else {
            above & below
        };
        sat & hue
    }
}

/// Float HSV of an RGB pixel (hue degrees, saturation, value in 0..=255): the
/// reference the integer test is checked against.
pub fn rgb_to_hsv(r: u8, g: u8, b: u8) -> (f64, f64, f64) {
    let (rf, gf, bf) = (f64::from(r), f64::from(g), f64::from(b));
    let max = rf.max(gf).max(bf);
    let min = rf.min(gf).min(bf);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d == 0.0 {
        0.0
    } else if max == rf {
        let h = 60.0 * (gf - bf) / d;
        if h < 0.0 {
            h + 360.0
        } else {
            h
        }
    } else if max == gf {
        120.0 + 60.0 * (bf - rf) / d
    } else {
        240.0 + 60.0 * (rf - gf) / d
    };
    (h, s, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels whose float hue or saturation lies this close to a threshold may fall
    /// either side after quantising the thresholds; they are not compared.
    const BOUNDARY_MARGIN_HUE_DEG: f64 = 1.0 / 16.0;
    const BOUNDARY_MARGIN_SAT: f64 = 2.0 / 65536.0;

    #[test]
    fn integer_test_matches_float_hsv() {
        for preset in [
            Preset::Red,
            Preset::Green,
            Preset::Blue,
            Preset::Yellow,
            Preset::Magenta,
        ] {
            let g = Gamut::preset(preset);
            let t = g.chroma_test();
            let (h0, h1) = g.hue_deg();
            let (s0, s1) = g.saturation();
            let mut compared = 0u32;
            for r in (0..=255u8).step_by(3) {
                for gg in (0..=255u8).step_by(5) {
                    for b in (0..=255u8).step_by(7) {
                        let (h, s, _) = rgb_to_hsv(r, gg, b);
                        let near = |x: f64, y: f64, m: f64| (x - y).abs() <= m;
                        if near(h, h0, BOUNDARY_MARGIN_HUE_DEG)
                            || near(h, h1, BOUNDARY_MARGIN_HUE_DEG)
                            || near(s, s0, BOUNDARY_MARGIN_SAT)
                            || near(s, s1, BOUNDARY_MARGIN_SAT)
                        {
                            continue;
                        }
                        let hue_in = if h0 > h1 {
                            h >= h0 || h <= h1
                        } else {
                            h >= h0 && h <= h1
                        };
                        let want = hue_in && s >= s0 && s <= s1;
                        assert_eq!(
                            t.accepts(r, gg, b),
                            want,
                            "{preset:?} rgb {r} {gg} {b}: h {h} s {s}"
                        );
                        compared += 1;
                    }
                }
            }
            assert!(compared > 50_000);
        }
    }

    #[test]
    fn equalisation_matches_opencv_definition() {
        let mut hist = [0u32; 256];
        hist[10] = 5;
        hist[20] = 5;
        hist[30] = 10;
        let lut = equalisation_lut(&hist);
        assert_eq!((lut[10], lut[20], lut[30]), (0, 85, 255));
        // value >= 0.25 -> equalised >= 64 -> raw 20 and above
        let g = Gamut::new((340.0, 20.0), (0.4, 1.0), (0.25, 1.0)).unwrap();
        assert_eq!(g.value_interval(&hist), Some((20, 255)));
        let g = Gamut::new((340.0, 20.0), (0.4, 1.0), (0.5, 0.9)).unwrap();
        assert_eq!(g.value_interval(&hist), None);
    }

    #[test]
    fn rejects_bad_gamuts() {
        let e = |r: Result<Gamut>| matches!(r, Err(Error::InvalidGamut { .. }));
        assert!(e(Gamut::new((10.0, 10.0), (0.4, 1.0), (0.2, 1.0))));
        assert!(e(Gamut::new((10.0, 20.0), (0.6, 0.4), (0.2, 1.0))));
        assert!(e(Gamut::new((10.0, 20.0), (0.4, 1.0), (0.9, 0.1))));
        assert!(e(Gamut::new((10.0, 400.0), (0.4, 1.0), (0.2, 1.0))));
        assert!(e(Gamut::new((f64::NAN, 20.0), (0.4, 1.0), (0.2, 1.0))));
        assert!(e(Gamut::new((10.0, 20.0), (0.4, 1.5), (0.2, 1.0))));
        assert!(Gamut::new((350.0, 10.0), (0.4, 1.0), (0.2, 1.0)).is_ok());
    }

    /// The branch-free form agrees with the reference on all 2^24 colours, for
    /// every preset and for gamuts at the edges (full circle, zero saturation).
    #[test]
    fn fast_chroma_test_equals_reference_everywhere() {
        let mut gamuts: Vec<Gamut> = [
            Preset::Red,
            Preset::Yellow,
            Preset::Green,
            Preset::Blue,
            Preset::Magenta,
        ]
        .iter()
        .map(|&p| Gamut::preset(p))
        .collect();
        gamuts.push(Gamut::new((0.0, 360.0), (0.0, 1.0), (0.0, 1.0)).unwrap());
        gamuts.push(Gamut::new((300.0, 61.0), (0.05, 0.9), (0.0, 1.0)).unwrap());
        for g in &gamuts {
            let t = g.chroma_test();
            for r in 0..=255u8 {
                for gg in 0..=255u8 {
                    for b in 0..=255u8 {
                        assert_eq!(
                            t.accepts_fast(r, gg, b),
                            t.accepts(r, gg, b),
                            "{g:?} at {r},{gg},{b}"
                        );
                    }
                }
            }
        }
    }
}
