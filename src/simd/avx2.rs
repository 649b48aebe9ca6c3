//! The AVX2 kernel: 32 pixels a step, channels split by byte shuffles, the exact
//! test in 16-bit lanes (hue products summed into 32 bits by `madd`, or in 16 bits
//! for one red-sector gamut with whole-degree bounds).

use super::{exact_params, gather, ChunkOut, ExactParams, Thresholds, CHUNK, K60};
use crate::gamut::{ChromaTest, MAX_GAMUTS};
use core::arch::x86_64::*;

/// Shuffles for channel c from register s of `BPP`-byte pixels (`BPP`
/// registers hold 16 pixels).
const fn gathers<const BPP: usize>() -> [[[u8; 16]; BPP]; 3] {
    let mut t = [[[0u8; 16]; BPP]; 3];
    let mut c = 0;
    while c < 3 {
        let mut s = 0;
        while s < BPP {
            t[c][s] = gather(BPP, c, s);
            s += 1;
        }
        c += 1;
    }
    t
}
/// Also the contrast cut's kernel's (`score`), for its packed RGB pixels.
pub(super) const G3: [[[u8; 16]; 3]; 3] = gathers::<3>();
const G4: [[[u8; 16]; 4]; 3] = gathers::<4>();

/// How far ahead of the block being classified the AVX2 loop prefetches.
const PREFETCH_BYTES: usize = 768;

/// 16 bytes from `b[at..at + 16]`.
#[inline(always)]
pub(super) fn load16(b: &[u8], at: usize) -> __m128i {
    let s = &b[at..at + 16];
    // SAFETY: `s` is exactly 16 readable bytes; the load is unaligned.
    unsafe { _mm_loadu_si128(s.as_ptr().cast()) }
}

/// The two 128-bit halves as one register (low: pixels 0..16 of the block).
#[inline]
#[target_feature(enable = "avx2")]
fn pair(lo: __m128i, hi: __m128i) -> __m256i {
    _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(lo), hi)
}

#[inline]
#[target_feature(enable = "avx2")]
fn table(m: &[u8; 16]) -> __m256i {
    let x = load16(m, 0);
    pair(x, x)
}

/// One gamut's exact test in 16-bit lanes, as broadcast constants: the form
/// of `ChromaTest::accepts_fast` that needs no 32-bit lane but for the hue's
/// two products. Bounds at the ends of their range are folded into the same
/// arithmetic as the others, so the test takes no branch: a branch on a
/// gamut's form made the compiler keep each partial mask as bytes and widen
/// it again.
#[derive(Clone, Copy)]
struct Gamut16 {
    /// The floor as `⌈s_lo·max / 2^16⌉ = ⌊s·max / 2^16⌋ + s_add`, one
    /// product's high half and no remainder: see [`gamut16`].
    s_lo: __m256i,
    s_lo_add: __m256i,
    /// `s_hi`, or 2^16 − 1 for no upper bound (2^16), with `s_hi_add` 1:
    /// then the bound `⌊s_hi·max / 2^16⌋ + 1` is max (or 1 for max = 0),
    /// which no pixel exceeds.
    s_hi: __m256i,
    s_hi_add: __m256i,
    h_lo: __m256i,
    h_hi: __m256i,
    /// All ones when the hue interval does not wrap through 0°.
    no_wrap: __m256i,
    /// The hue bounds as whole signed degrees in −60..=60, where
    /// [`red_hue_degrees`] gives them (0 otherwise).
    red_lo: __m256i,
    red_hi: __m256i,
}

/// A hue interval within the red sector with bounds on whole degrees, as
/// signed degrees `[lo, hi]` in −60..=60 (hues past 300° counted negative),
/// such that a pixel whose red channel is the largest passes exactly when
/// `lo·d ≤ 60·(g − b) ≤ hi·d`. In 1/16° the exact test is `960·o ≥ h_lo·d`
/// for o ≥ 0 and `960·o + 5760·d ≥ h_lo·d` for o < 0 (the same for `h_hi`):
/// with bounds divisible by 16 both divide by 16, and the signed bound
/// covers both halves of a wrapping interval. Every term is then at most
/// 60·255 in size, so the test fits 16-bit lanes without `madd`. `None` for
/// other intervals (then the 32-bit form runs), among them a non-wrapping
/// one ending at 360°, whose hue 0 the exact test counts as 0°, not 360°.
pub(super) fn red_hue_degrees(h_lo: i32, h_hi: i32, wraps: bool) -> Option<(i16, i16)> {
    let whole = crate::gamut::HUE_SCALE;
    if h_lo % whole != 0 || h_hi % whole != 0 {
        return None;
    }
    let (lo, hi) = (h_lo / whole, h_hi / whole);
    let (low, high) = (0..=60, 300..360);
    let (l, u) = if wraps {
        (high.contains(&lo) && low.contains(&hi)).then_some((lo - 360, hi))?
    } else if low.contains(&lo) && low.contains(&hi) {
        (lo, hi)
    } else {
        (high.contains(&lo) && high.contains(&hi)).then_some((lo - 360, hi - 360))?
    };
    Some((l as i16, u as i16))
}

/// The floor `d ≥ ⌈s_lo·max / 2^16⌉` (with black failing any floor above 0)
/// as `d ≥ ⌊s·max / 2^16⌋ + add`:
/// - `s_lo = 0`: `s = 0`, `add = 0`; every pixel passes.
/// - otherwise `add = 1` and `s = s_lo`, less one when `s_lo` is a multiple of
///   2^9. `s` then has at most 8 factors of 2 and max ≤ 255 at most 7, so
///   `s·max` is never a multiple of 2^16 for max ≥ 1 and the ceiling is the
///   floor plus one; for max = 0 the bound is 1, so black fails, as it must.
///   Lowering a multiple `s_lo = 2^9·j` by one lowers `s_lo·max / 2^16 =
///   j·max / 2^7` by `max / 2^16 < 2^−7`, which moves no ceiling: at an
///   integer it stays, and otherwise the value is at least 2^−7 above the
///   integer below. `s_lo = 2^16` (a floor of 1) becomes 2^16 − 1.
pub(super) fn floor_form(s_lo: i32) -> (u16, i16) {
    match s_lo {
        ..=0 => (0, 0),
        s if s % 512 == 0 => ((s - 1).min(0xFFFF) as u16, 1),
        s => (s.min(0xFFFF) as u16, 1),
    }
}

#[inline]
#[target_feature(enable = "avx2")]
fn gamut16(p: &ExactParams) -> Gamut16 {
    let narrow = |v: i32| _mm256_set1_epi16(v.clamp(0, 0xFFFF) as u16 as i16);
    let (s_lo, s_lo_add) = floor_form(p.s_lo);
    let red = red_hue_degrees(p.h_lo, p.h_hi, p.wraps).unwrap_or((0, 0));
    Gamut16 {
        s_lo: _mm256_set1_epi16(s_lo as i16),
        s_lo_add: _mm256_set1_epi16(s_lo_add),
        s_hi: narrow(p.s_hi),
        s_hi_add: _mm256_set1_epi16(i16::from(p.s_hi >= 1 << 16)),
        // Hue bounds are within 0..=360·16 (checked when the gamut is made).
        h_lo: _mm256_set1_epi16(p.h_lo.clamp(0, K60 * 6) as i16),
        h_hi: _mm256_set1_epi16(p.h_hi.clamp(0, K60 * 6) as i16),
        no_wrap: _mm256_set1_epi16(-i16::from(!p.wraps)),
        red_lo: _mm256_set1_epi16(red.0),
        red_hi: _mm256_set1_epi16(red.1),
    }
}

/// What every gamut's test shares for sixteen pixels in 16-bit lanes.
#[derive(Clone, Copy)]
struct Pixels16 {
    max: __m256i,
    d: __m256i,
    /// The hue's base in units of d: 0, 2·60°, 4·60° by the largest channel,
    /// plus 6·60° where the r sector's hue is negative (it wraps).
    base: __m256i,
    /// The hue's offset within its sector.
    o: __m256i,
    /// `(o, d)` pairs, o the hue's offset within its sector, for `madd`:
    /// pixels 0..4 and 8..12 (`lo`) and 4..8 and 12..16 (`hi`) of each half.
    od_lo: __m256i,
    od_hi: __m256i,
}

#[inline]
#[target_feature(enable = "avx2")]
fn pixels16(r: __m256i, g: __m256i, b: __m256i, max: __m256i, min: __m256i) -> Pixels16 {
    let zero = _mm256_setzero_si256();
    let is_r = _mm256_cmpeq_epi16(max, r);
    let is_g = _mm256_andnot_si256(is_r, _mm256_cmpeq_epi16(max, g));
    let o = _mm256_blendv_epi8(
        _mm256_blendv_epi8(_mm256_sub_epi16(r, g), _mm256_sub_epi16(b, r), is_g),
        _mm256_sub_epi16(g, b),
        is_r,
    );
    let sector = _mm256_blendv_epi8(
        _mm256_blendv_epi8(
            _mm256_set1_epi16((4 * K60) as i16),
            _mm256_set1_epi16((2 * K60) as i16),
            is_g,
        ),
        zero,
        is_r,
    );
    Pixels16::from_offset(max, min, o, sector, is_r)
}

/// The high halves of the unsigned 16-bit products, as one `vpmulhuw`. The
/// intrinsic is written as a widened multiply that the compiler lowered here
/// into zero-extensions, two multiplies on 32-bit lanes and a pack.
#[inline]
#[target_feature(enable = "avx2")]
fn mulhi_u16(a: __m256i, b: __m256i) -> __m256i {
    let r: __m256i;
    // SAFETY: one AVX2 instruction on registers alone (no memory, stack or
    // flags), in a function compiled for AVX2.
    unsafe {
        core::arch::asm!(
            "vpmulhuw {r}, {a}, {b}",
            r = lateout(ymm_reg) r,
            a = in(ymm_reg) a,
            b = in(ymm_reg) b,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    r
}

/// [`pixels16`] for pixels whose red channel is the largest (ties included):
/// the offset is g − b and the base 0, or 6·60° where the hue is negative.
/// The pass uses it when the prefilter lets only such pixels through.
#[inline]
#[target_feature(enable = "avx2")]
fn pixels16_red(g: __m256i, b: __m256i, max: __m256i, min: __m256i) -> Pixels16 {
    let (zero, all) = (_mm256_setzero_si256(), _mm256_set1_epi16(-1));
    Pixels16::from_offset(max, min, _mm256_sub_epi16(g, b), zero, all)
}

impl Pixels16 {
    /// The lanes from each pixel's hue offset `o` within its sector and the
    /// sector's base; where `red` is all ones (the r sector) and the offset is
    /// negative, the hue wraps to the top of the circle.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn from_offset(max: __m256i, min: __m256i, o: __m256i, sector: __m256i, red: __m256i) -> Self {
        let d = _mm256_sub_epi16(max, min);
        let wrap = _mm256_and_si256(
            _mm256_and_si256(red, _mm256_cmpgt_epi16(_mm256_setzero_si256(), o)),
            _mm256_set1_epi16((6 * K60) as i16),
        );
        Self {
            max,
            d,
            base: _mm256_add_epi16(sector, wrap),
            o,
            od_lo: _mm256_unpacklo_epi16(o, d),
            od_hi: _mm256_unpackhi_epi16(o, d),
        }
    }
}

/// One gamut's exact test on sixteen pixels: all ones in the 16-bit lanes that
/// pass. The same integers as `ChromaTest::accepts_fast`:
/// - saturation: `d·2^16 ≥ s_lo·max` is `d ≥ ⌈s_lo·max / 2^16⌉`, the high half
///   of a 16-bit product plus a constant (see [`floor_form`]); `d·2^16 ≤ s_hi·max`
///   is `d ≤ ⌊s_hi·max / 2^16⌋` (see [`Gamut16`] for no upper bound);
/// - hue: `hd ≥ h_lo·d` is `60°·o + (base − h_lo)·d ≥ 0`, with 60° = 960 and
///   `|base − h_lo| ≤ 5760`, one `madd` of 16-bit pairs into 32 bits; the
///   same for `h_hi`.
///
/// `RED16`: the pixels' red channel is the largest and the gamut's hue
/// bounds are [`red_hue_degrees`]: the hue test in 16-bit lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn exact16<const RED16: bool>(px: &Pixels16, p: &Gamut16) -> __m256i {
    let zero = _mm256_setzero_si256();
    let ceil = _mm256_add_epi16(mulhi_u16(p.s_lo, px.max), p.s_lo_add);
    let floor = _mm256_add_epi16(mulhi_u16(p.s_hi, px.max), p.s_hi_add);
    let bad = _mm256_or_si256(
        _mm256_cmpgt_epi16(ceil, px.d),
        _mm256_cmpgt_epi16(px.d, floor),
    );
    if RED16 {
        let o60 = _mm256_mullo_epi16(px.o, _mm256_set1_epi16(60));
        let hue_bad = _mm256_or_si256(
            _mm256_cmpgt_epi16(_mm256_mullo_epi16(px.d, p.red_lo), o60),
            _mm256_cmpgt_epi16(o60, _mm256_mullo_epi16(px.d, p.red_hi)),
        );
        return _mm256_andnot_si256(_mm256_or_si256(bad, hue_bad), _mm256_set1_epi16(-1));
    }
    let k = _mm256_set1_epi16(K60 as i16);
    let c_lo = _mm256_sub_epi16(px.base, p.h_lo);
    let c_hi = _mm256_sub_epi16(px.base, p.h_hi);
    let above_lo = _mm256_madd_epi16(px.od_lo, _mm256_unpacklo_epi16(k, c_lo));
    let above_hi = _mm256_madd_epi16(px.od_hi, _mm256_unpackhi_epi16(k, c_lo));
    let below_lo = _mm256_madd_epi16(px.od_lo, _mm256_unpacklo_epi16(k, c_hi));
    let below_hi = _mm256_madd_epi16(px.od_hi, _mm256_unpackhi_epi16(k, c_hi));
    // Packing the two halves back undoes the unpacking's interleave.
    let not_above = _mm256_packs_epi32(
        _mm256_cmpgt_epi32(zero, above_lo),
        _mm256_cmpgt_epi32(zero, above_hi),
    );
    let not_below = _mm256_packs_epi32(
        _mm256_cmpgt_epi32(below_lo, zero),
        _mm256_cmpgt_epi32(below_hi, zero),
    );
    // A wrapping interval fails only below both bounds' sides; another fails
    // on either.
    let hue_bad = _mm256_or_si256(
        _mm256_and_si256(not_above, not_below),
        _mm256_and_si256(p.no_wrap, _mm256_or_si256(not_above, not_below)),
    );
    _mm256_andnot_si256(_mm256_or_si256(bad, hue_bad), _mm256_set1_epi16(-1))
}

/// Least and largest of the values `v` where `sel` is all ones, for bytes 0..16
/// and 16..32 apart: `[min_lo, min_hi, max_lo, max_hi]`, with 255 and 0 for a
/// half without selected bytes. The largest value is found as the least of
/// the complements, interleaved with the least values, so that one chain of
/// folds serves both.
#[inline]
#[target_feature(enable = "avx2")]
fn value_range(v: __m256i, sel: __m256i) -> [u8; 4] {
    let ones = _mm256_set1_epi8(-1);
    let lo = _mm256_or_si256(v, _mm256_xor_si256(sel, ones));
    let hi = _mm256_xor_si256(_mm256_and_si256(v, sel), ones);
    // Even bytes: the least-value candidates, odd bytes: the complements;
    // pixels i and i + 8 of each half are folded at once.
    let mut z = _mm256_min_epu8(_mm256_unpacklo_epi8(lo, hi), _mm256_unpackhi_epi8(lo, hi));
    // Folding by whole 16-bit pairs keeps even bytes with even ones; byte
    // pairs shifted in from outside a half are never folded into its first.
    z = _mm256_min_epu8(z, _mm256_srli_si256::<8>(z));
    z = _mm256_min_epu8(z, _mm256_srli_si256::<4>(z));
    z = _mm256_min_epu8(z, _mm256_srli_si256::<2>(z));
    let [min_lo, not_max_lo] = (_mm256_extract_epi16::<0>(z) as u16).to_le_bytes();
    let [min_hi, not_max_hi] = (_mm256_extract_epi16::<8>(z) as u16).to_le_bytes();
    [min_lo, min_hi, !not_max_lo, !not_max_hi]
}

/// Shuffle tables for `BPP`-byte pixels: [channel][source register].
#[inline]
#[target_feature(enable = "avx2")]
fn tables<const BPP: usize>() -> [[__m256i; 4]; 3] {
    let mut tabs = [[_mm256_setzero_si256(); 4]; 3];
    for (c, tc) in tabs.iter_mut().enumerate() {
        for (s, ts) in tc.iter_mut().enumerate().take(BPP) {
            *ts = if BPP == 3 {
                table(&G3[c][s])
            } else {
                table(&G4[c][s])
            };
        }
    }
    tabs
}

/// The three colour channels of the 32 pixels of `px` (`BPP` bytes each), one
/// register a channel, split by the shuffles of `tabs` ([`tables`]).
#[inline]
#[target_feature(enable = "avx2")]
fn channels<const BPP: usize>(px: &[u8], tabs: &[[__m256i; 4]; 3]) -> [__m256i; 3] {
    let zero = _mm256_setzero_si256();
    // Register s holds bytes 16s.. of pixels 0..16 (low half) and of pixels
    // 16..32 (high half).
    let half = CHUNK * BPP;
    let mut src = [zero; 4];
    for (s, r) in src.iter_mut().enumerate().take(BPP) {
        *r = pair(load16(px, 16 * s), load16(px, half + 16 * s));
    }
    let mut ch = [zero; 3];
    for (out, tc) in ch.iter_mut().zip(tabs) {
        let mut acc = zero;
        for (r, t) in src.iter().zip(tc).take(BPP) {
            acc = _mm256_or_si256(acc, _mm256_shuffle_epi8(*r, *t));
        }
        *out = acc;
    }
    ch
}

/// Each pixel's value, the largest of its colour bytes, into `v` for the
/// whole 32-pixel blocks of `row`; returns the pixels done. The channels are
/// split by the classifying loop's shuffles, and nothing else is computed: the
/// value histogram's pass over the pixels no gamut test needs. Callers must
/// know that the CPU has AVX2.
#[target_feature(enable = "avx2")]
pub(super) fn values<const BPP: usize>(row: &[u8], v: &mut [u8]) -> usize {
    const BLOCK: usize = 2 * CHUNK;
    let tabs = tables::<BPP>();
    let mut done = 0;
    for (px, vo) in row.chunks_exact(BLOCK * BPP).zip(v.chunks_exact_mut(BLOCK)) {
        let [x0, x1, x2] = channels::<BPP>(px, &tabs);
        let hi = _mm256_max_epu8(_mm256_max_epu8(x0, x1), x2);
        // SAFETY: `vo` is exactly 32 writable bytes; the store is unaligned.
        unsafe { _mm256_storeu_si256(vo.as_mut_ptr().cast(), hi) };
        done += BLOCK;
    }
    done
}

/// Whole 32-pixel blocks of `row`; returns the pixels done. Callers must know
/// that the CPU has AVX2.
#[target_feature(enable = "avx2")]
pub(super) fn rows<const BPP: usize, const R: usize>(
    row: &[u8],
    t: &Thresholds,
    tests: &[ChromaTest],
    v: &mut [u8],
    exact: &mut [ChunkOut],
    busy: &mut [u64],
) -> usize {
    // One loop for each number of gamuts, so that the gamut loop unrolls and
    // each gamut's constants stay in registers; for one gamut whose hues keep
    // red the largest channel (the prefilter then flags no other pixel), one
    // that skips the other sectors' hue offsets.
    let red_only = t.allow[R] == 0xFF && t.allow[1] == 0 && t.allow[2 - R] == 0;
    let red16 = tests.first().is_some_and(|test| {
        let (h_lo, h_hi, wraps, _, _) = test.parts();
        red_hue_degrees(h_lo, h_hi, wraps).is_some()
    });
    match (tests.len(), red_only, red16) {
        (0, _, _) => rows_of::<BPP, R, 0, NO_RED>(row, t, tests, v, exact, busy),
        (1, true, true) => rows_of::<BPP, R, 1, RED_16>(row, t, tests, v, exact, busy),
        (1, true, false) => rows_of::<BPP, R, 1, RED>(row, t, tests, v, exact, busy),
        (1, false, _) => rows_of::<BPP, R, 1, NO_RED>(row, t, tests, v, exact, busy),
        (2, _, _) => rows_of::<BPP, R, 2, NO_RED>(row, t, tests, v, exact, busy),
        (3, _, _) => rows_of::<BPP, R, 3, NO_RED>(row, t, tests, v, exact, busy),
        _ => rows_of::<BPP, R, { MAX_GAMUTS }, NO_RED>(row, t, tests, v, exact, busy),
    }
}

/// `rows_of` forms: any pixels; red-largest pixels only; red-largest pixels
/// only and a hue interval [`red_hue_degrees`] takes.
const NO_RED: u8 = 0;
const RED: u8 = 1;
const RED_16: u8 = 2;

/// [`rows`] for `G` gamuts (the first `G` of `tests`); `busy` must be zero.
/// `FORM`: [`RED`] when the prefilter flags only pixels whose red channel is
/// the largest, [`RED_16`] when, besides, the one gamut's hue bounds are
/// [`red_hue_degrees`].
#[target_feature(enable = "avx2")]
fn rows_of<const BPP: usize, const R: usize, const G: usize, const FORM: u8>(
    row: &[u8],
    t: &Thresholds,
    tests: &[ChromaTest],
    v: &mut [u8],
    exact: &mut [ChunkOut],
    busy: &mut [u64],
) -> usize {
    const BLOCK: usize = 2 * CHUNK;
    // Shuffle tables for this pixel size: [channel][source register].
    let tabs = tables::<BPP>();
    let params = exact_params(tests);
    let g16: [Gamut16; G] = core::array::from_fn(|g| gamut16(&params[g % MAX_GAMUTS]));
    let s_lo = _mm256_set1_epi16(t.s_lo_256 as i16);
    let v_min = _mm256_set1_epi8(t.v_min as i8);
    let allow = t.allow.map(|a| _mm256_set1_epi8(a as i8));
    let zero = _mm256_setzero_si256();
    let mut done = 0;
    // Busy bits of the 32 blocks (64 chunks) of the current word.
    let mut word = 0u64;
    for (b, ((px, vo), eo)) in row
        .chunks_exact(BLOCK * BPP)
        .zip(v.chunks_exact_mut(BLOCK))
        .zip(exact.chunks_exact_mut(2))
        .enumerate()
    {
        // Frames come from memory, not cache: ask for the bytes a few blocks
        // ahead, as the loop's compute between loads leaves the hardware
        // prefetcher too few misses in flight.
        let ahead = px.as_ptr().wrapping_add(PREFETCH_BYTES).cast::<i8>();
        // A prefetch is a hint: it never faults, whatever the address.
        _mm_prefetch::<_MM_HINT_T0>(ahead);
        _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(64));
        let [x0, x1, x2] = channels::<BPP>(px, &tabs);
        let hi = _mm256_max_epu8(_mm256_max_epu8(x0, x1), x2);
        let lo = _mm256_min_epu8(_mm256_min_epu8(x0, x1), x2);
        let d = _mm256_sub_epi8(hi, lo);
        // d·256 ≥ s_lo·hi in unsigned 16-bit lanes (both sides ≤ 65280); d·256
        // is d unpacked into the high byte.
        let lhs_lo = _mm256_unpacklo_epi8(zero, d);
        let rhs_lo = _mm256_mullo_epi16(_mm256_unpacklo_epi8(hi, zero), s_lo);
        let lhs_hi = _mm256_unpackhi_epi8(zero, d);
        let rhs_hi = _mm256_mullo_epi16(_mm256_unpackhi_epi8(hi, zero), s_lo);
        let sat_ok = _mm256_packs_epi16(
            _mm256_cmpeq_epi16(_mm256_max_epu16(lhs_lo, rhs_lo), lhs_lo),
            _mm256_cmpeq_epi16(_mm256_max_epu16(lhs_hi, rhs_hi), lhs_hi),
        );
        let (r8, b8) = if R == 0 { (x0, x2) } else { (x2, x0) };
        let sector = if FORM != NO_RED {
            // Only red may be the largest channel (see `rows`).
            _mm256_cmpeq_epi8(r8, hi)
        } else {
            _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_and_si256(_mm256_cmpeq_epi8(x0, hi), allow[0]),
                    _mm256_and_si256(_mm256_cmpeq_epi8(x1, hi), allow[1]),
                ),
                _mm256_and_si256(_mm256_cmpeq_epi8(x2, hi), allow[2]),
            )
        };
        // hi ≥ v_min, unsigned: the pixels no value interval can take (dark
        // noise, whose hue is arbitrary) go no further.
        let bright = _mm256_cmpeq_epi8(_mm256_max_epu8(hi, v_min), hi);
        let flags = _mm256_and_si256(_mm256_and_si256(sat_ok, sector), bright);
        let flagged = _mm256_movemask_epi8(flags) as u32;
        // SAFETY: `vo` is exactly 32 writable bytes; the store is unaligned.
        unsafe { _mm256_storeu_si256(vo.as_mut_ptr().cast(), hi) };
        if flagged != 0 {
            let (mut lo_half, mut hi_half) = (ChunkOut::EMPTY, ChunkOut::EMPTY);
            // The exact stage on all 32 pixels, in two sets of sixteen 16-bit
            // lanes (bytes 0..8 of each 128-bit half, then bytes 8..16; packing
            // the results back to bytes restores the pixel order). On clutter
            // whether part of a block holds a flagged pixel is a coin toss, and
            // skipping parts cost more in mispredicted branches than it saved.
            let lo16 = |x| _mm256_unpacklo_epi8(x, zero);
            let hi16 = |x| _mm256_unpackhi_epi8(x, zero);
            let (px_lo, px_hi) = if FORM != NO_RED {
                (
                    pixels16_red(lo16(x1), lo16(b8), lo16(hi), lo16(lo)),
                    pixels16_red(hi16(x1), hi16(b8), hi16(hi), hi16(lo)),
                )
            } else {
                (
                    pixels16(lo16(r8), lo16(x1), lo16(b8), lo16(hi), lo16(lo)),
                    pixels16(hi16(r8), hi16(x1), hi16(b8), hi16(hi), hi16(lo)),
                )
            };
            let mut union = zero;
            // Each gamut's bits go into a register, 16 a gamut: written one by
            // one into an array and read back whole, they made the read wait
            // on a failed store-to-load forward (about 0.1 ms on a frame with
            // 10,000 clutter blobs).
            let (mut lo_bits, mut hi_bits) = (0u64, 0u64);
            for (g, p) in g16.iter().enumerate() {
                let pass = if FORM == RED_16 {
                    _mm256_packs_epi16(exact16::<true>(&px_lo, p), exact16::<true>(&px_hi, p))
                } else {
                    _mm256_packs_epi16(exact16::<false>(&px_lo, p), exact16::<false>(&px_hi, p))
                };
                let pass = _mm256_and_si256(pass, flags);
                let m = _mm256_movemask_epi8(pass) as u32;
                lo_bits |= u64::from(m & 0xFFFF) << (16 * g);
                hi_bits |= u64::from(m >> 16) << (16 * g);
                union = _mm256_or_si256(union, pass);
            }
            let [vmin_lo, vmin_hi, vmax_lo, vmax_hi] = value_range(hi, union);
            lo_half.exact = ChunkOut::unpack(lo_bits);
            hi_half.exact = ChunkOut::unpack(hi_bits);
            (lo_half.vmin, lo_half.vmax) = (vmin_lo, vmax_lo);
            (hi_half.vmin, hi_half.vmax) = (vmin_hi, vmax_hi);
            eo[0] = lo_half;
            eo[1] = hi_half;
            let pair = u64::from(lo_bits != 0) | u64::from(hi_bits != 0) << 1;
            word |= pair << (2 * (b % 32));
        }
        if b % 32 == 31 {
            if let Some(w) = busy.get_mut(b / 32) {
                *w = word;
            }
            word = 0;
        }
        done += BLOCK;
    }
    if let Some(w) = busy.get_mut(done / BLOCK / 32) {
        // The last, partly filled word (or the word after the last: 0).
        *w |= word;
    }
    done
}
