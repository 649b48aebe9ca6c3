//! Vector kernels of the pixel pass: one packed row of RGB-ordered or BGR-ordered
//! pixels in; each pixel's value `max(r, g, b)`, and for each 16-pixel chunk the
//! pixels that pass each gamut's exact hue and saturation test and their value
//! range, out. Also the bit work of turning a row's chunk bits into runs.
//!
//! The portable pass in `classify` works on every byte position so that plain loops
//! vectorise, which does three times the work a pixel needs and a second, strided
//! loop for the histogram. These kernels split the channels with shuffles (AVX2 on
//! x86-64, chosen at run time) or structure loads (NEON, always present on aarch64)
//! and test 32 or 16 whole pixels at a time: first a cheap saturation and sector
//! prefilter on bytes, then, only in blocks where some pixel passes it, the exact
//! integer test of [`ChromaTest::accepts_fast`] (AVX2: in 16-bit lanes, the hue's
//! products summed into 32 bits by `madd`, or for one red-sector gamut with
//! whole-degree bounds in 16 bits; NEON: in 32-bit lanes). [`pixel`] and
//! [`exact_pixel`] are the scalar reference; the tests check every kernel against
//! them, bit for bit, and `classify`'s tests check the whole pass against the
//! portable one.
//!
//! This is the crate's only module with `unsafe`: the loads and stores of vector
//! registers from slices, whose lengths are checked right before, the calls of
//! functions compiled for AVX2 (the kernel) or POPCNT and BMI1 (row runs), made
//! only after the CPU reported those features, and one AVX2 instruction written
//! out (`vpmulhuw`, registers only) inside the AVX2 kernel.

#![allow(unsafe_code)]
// Bounds: indices are chunk and lane numbers below the row's pixel count, which the
// caller sized `v` and `exact` for; u16 products are at most 255·256.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use crate::gamut::ChromaTest;

/// Pixels a chunk's masks cover.
pub(crate) const CHUNK: usize = 16;

/// Most distinct gamuts one pattern may use (markers may each carry their own).
pub(crate) const MAX_GAMUTS: usize = 4;

/// Per chunk and gamut: bit j set when pixel j of the chunk passes that gamut.
pub(crate) type ChunkBits = [u16; MAX_GAMUTS];

/// What the pass keeps of one chunk: which pixels pass each gamut's hue and
/// saturation test, and the least and largest value among the pixels that pass
/// any of them (255 and 0 when none does), so that the value interval, known only
/// once the histogram is complete, is applied without reading the chunk again
/// unless it cuts the chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ChunkOut {
    pub exact: ChunkBits,
    pub vmin: u8,
    pub vmax: u8,
}

impl ChunkOut {
    /// No pixel passes.
    pub(crate) const EMPTY: Self = Self {
        exact: [0; MAX_GAMUTS],
        vmin: u8::MAX,
        vmax: 0,
    };

    /// Notes that pixel `lane`, of value `v`, passes the gamuts whose bits are set
    /// in `gamut_bits` (as [`exact_pixel`] gives them; nothing when 0).
    #[inline(always)]
    pub(crate) fn mark(&mut self, gamut_bits: u8, lane: usize, v: u8) {
        if gamut_bits != 0 {
            for (g, e) in self.exact.iter_mut().enumerate() {
                *e |= u16::from(gamut_bits >> g & 1) << lane;
            }
            self.vmin = self.vmin.min(v);
            self.vmax = self.vmax.max(v);
        }
    }

    /// Gamut g's bits from bits `16g..16g + 16` of `bits`.
    #[inline(always)]
    pub(crate) fn unpack(bits: u64) -> ChunkBits {
        [
            bits as u16,
            (bits >> 16) as u16,
            (bits >> 32) as u16,
            (bits >> 48) as u16,
        ]
    }

    /// The pixels that pass some gamut.
    #[inline(always)]
    pub(crate) fn union(&self) -> u16 {
        self.exact.iter().fold(0, |a, &e| a | e)
    }
}

/// The prefilter's thresholds, as the pass applies them to the colour bytes of a
/// pixel in memory order (`x0, x1, x2`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Thresholds {
    /// Saturation floor in 1/256: a pixel passes when `d·256 ≥ s_lo_256·max`.
    pub s_lo_256: u16,
    /// 0xFF where byte k of a pixel may be its largest channel, else 0.
    pub allow: [u8; 3],
}

/// Which implementation classifies rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kernel {
    /// Plain loops in `classify` (every target).
    Portable,
    /// 32 pixels at a time with AVX2 shuffles.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// 16 pixels at a time with NEON structure loads.
    #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
    Neon,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub(crate) fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2;
        }
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        return Kernel::Neon;
        #[allow(unreachable_code)]
        Kernel::Portable
    }

    /// Every kernel this CPU runs (the portable one first), for tests.
    #[cfg(test)]
    pub(crate) fn available() -> Vec<Self> {
        let mut k = vec![Kernel::Portable];
        if Kernel::best() != Kernel::Portable {
            k.push(Kernel::best());
        }
        k
    }
}

impl Default for Kernel {
    fn default() -> Self {
        Kernel::best()
    }
}

/// The scalar reference: the value of one pixel (colour bytes `x0, x1, x2`) and
/// whether it passes the prefilter: saturation at least the floor, and its largest
/// channel one the gamut's hue range may have.
#[inline(always)]
pub(crate) fn pixel(x0: u8, x1: u8, x2: u8, t: &Thresholds) -> (u8, bool) {
    let hi = x0.max(x1).max(x2);
    let lo = x0.min(x1).min(x2);
    let sat = u16::from(hi - lo) * 256 >= t.s_lo_256 * u16::from(hi);
    let sector = (x0 == hi && t.allow[0] != 0)
        || (x1 == hi && t.allow[1] != 0)
        || (x2 == hi && t.allow[2] != 0);
    (hi, sat && sector)
}

/// `⌈2^32 / v⌉` for v in 1..=255 (0 for 0): `(n · RECIPROCAL[v]) >> 32` is
/// `⌊n / v⌋` exactly for every n < 2^16, since the rounding error n·(v − 2^32 mod v)
/// / (v·2^32) stays below 1/v.
pub(crate) const RECIPROCAL: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut v = 1;
    while v < 256 {
        t[v] = (1u64 << 32).div_ceil(v as u64);
        v += 1;
    }
    t
};

/// Saturation `(max − min)/max` in 1/255, rounded down (0 for black), by
/// reciprocal rather than division.
#[inline(always)]
pub(crate) fn saturation_255(hi: u8, lo: u8) -> u8 {
    let recip = RECIPROCAL.get(usize::from(hi)).copied().unwrap_or(0);
    ((u64::from(hi - lo) * 255 * recip) >> 32) as u8
}

/// The scalar reference of the exact stage: for a pixel the prefilter let through
/// (true `r, g, b`), bit g set when gamut g accepts it.
#[inline(always)]
pub(crate) fn exact_pixel(r: u8, g: u8, b: u8, tests: &[ChromaTest]) -> u8 {
    let mut bits = 0u8;
    for (k, t) in tests.iter().enumerate().take(MAX_GAMUTS) {
        bits |= u8::from(t.accepts_fast(r, g, b)) << k;
    }
    bits
}

/// Classifies the packed row `row` of `BPP`-byte pixels (`BPP` is 3 or 4, colour in
/// the first three bytes, red at byte `R`, 0 or 2) with a vector kernel: `v[i]`
/// gets pixel i's value; bit c of `busy` is set when chunk c has a pixel passing
/// the prefilter and one of `tests` (at most [`MAX_GAMUTS`]), and then `exact[c]`
/// holds which pixels pass each test, with their value range. The entries of
/// other chunks are left as they were: nothing reads them, and a clean frame's
/// pass then writes almost nothing but values. `v` must hold one byte a pixel,
/// `exact` one entry per started chunk and `busy` one word per 64 of them.
/// Returns `false`, touching nothing, for [`Kernel::Portable`] or a size
/// mismatch.
pub(crate) fn classify_row<const BPP: usize, const R: usize>(
    kernel: Kernel,
    row: &[u8],
    t: &Thresholds,
    tests: &[ChromaTest],
    v: &mut [u8],
    exact: &mut [ChunkOut],
    busy: &mut [u64],
) -> bool {
    let n = row.len() / BPP;
    let n_chunks = n.div_ceil(CHUNK);
    if !(BPP == 3 || BPP == 4)
        || !(R == 0 || R == 2)
        || v.len() != n
        || exact.len() != n_chunks
        || busy.len() != n_chunks.div_ceil(64)
    {
        return false;
    }

    let tests = tests.get(..tests.len().min(MAX_GAMUTS)).unwrap_or(&[]);
    let done = match kernel {
        Kernel::Portable => return false,
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return false;
            }
            busy.fill(0);
            // SAFETY: the CPU has just reported AVX2, the only feature the function
            // is compiled for.
            unsafe { avx2::rows::<BPP, R>(row, t, tests, v, exact, busy) }
        }
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        Kernel::Neon => {
            busy.fill(0);
            // SAFETY: this variant exists only when the target enables NEON (every
            // aarch64 Linux target does, and the Pi 4B's Cortex-A72 has it).
            unsafe { neon::rows::<BPP, R>(row, t, tests, v, exact, busy) }
        }
    };
    // The pixels after the last whole block, one at a time.
    for c in exact.iter_mut().skip(done / CHUNK) {
        *c = ChunkOut::EMPTY;
    }
    let (ri, bi) = if R == 0 { (0, 2) } else { (2, 0) };
    for (i, (px, vo)) in row
        .chunks_exact(BPP)
        .zip(v.iter_mut())
        .enumerate()
        .skip(done)
    {
        let (hi, pass) = pixel(px[0], px[1], px[2], t);
        *vo = hi;
        if pass {
            let bits = exact_pixel(px[ri], px[1], px[bi], tests);
            if let Some(c) = exact.get_mut(i / CHUNK) {
                c.mark(bits, i % CHUNK, hi);
            }
        }
    }
    for (c, ch) in exact.iter().enumerate().skip(done / CHUNK) {
        if let Some(w) = busy.get_mut(c / 64) {
            *w |= u64::from(ch.union() != 0) << (c % 64);
        }
    }
    true
}

/// Entries past the count that [`row_runs`] may write.
pub(crate) const FLATTEN_SPARE: usize = 4;

/// Words of 64 pixels (4 chunks) that hold a busy chunk, from a row's busy bits
/// (bit c: chunk c), as bits: bit i of word k is row word `64k + i`. A row has
/// at most 2^14 pixels, so 256 words.
pub(crate) fn busy_words(busy: &[u64]) -> [u64; 4] {
    let mut words = [0u64; 4];
    for (b, &x) in busy.iter().enumerate().take(16) {
        // Bit k: any bit of nibble k (chunks 4k..4k + 4), gathered to 16 bits.
        let mut y = (x | x >> 1 | x >> 2 | x >> 3) & 0x1111_1111_1111_1111;
        y = (y | y >> 3) & 0x0303_0303_0303_0303;
        y = (y | y >> 6) & 0x000F_000F_000F_000F;
        y = (y | y >> 12) & 0x0000_00FF_0000_00FF;
        y = (y | y >> 24) & 0xFFFF;
        if let Some(w) = words.get_mut(b / 4) {
            *w |= y << (16 * (b % 4));
        }
    }
    words
}

/// The runs of one row given as each chunk's passing pixels (`bits[c]`, bit i:
/// pixel `x_start + 16c + i` passes), visiting only the 64-pixel words whose bit
/// is set in `words` (others must be 0): their first pixels into `starts` and
/// their ends into `ends`, in order. Returns the number of runs. Both outputs
/// need room for [`FLATTEN_SPARE`] entries past it (the caller sizes them for
/// one run every two pixels; with less room the runs are wrong, though nothing
/// is written out of bounds).
///
/// On x86-64 with POPCNT and BMI1 (every AVX2 CPU has both) the same code is
/// compiled with them: without, counting and finding bits take a dozen
/// instructions each.
pub(crate) fn row_runs(
    bits: &[u16],
    words: [u64; 4],
    x_start: u32,
    starts: &mut [u32],
    ends: &mut [u32],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("popcnt")
            && std::arch::is_x86_feature_detected!("bmi1")
        {
            // SAFETY: the CPU has just reported both features the function is
            // compiled for.
            return unsafe { bit_ops::row_runs(bits, words, x_start, starts, ends) };
        }
    }
    row_runs_body(bits, words, x_start, starts, ends)
}

#[cfg(target_arch = "x86_64")]
mod bit_ops {
    #[target_feature(enable = "popcnt,bmi1")]
    pub(super) fn row_runs(
        bits: &[u16],
        words: [u64; 4],
        x_start: u32,
        starts: &mut [u32],
        ends: &mut [u32],
    ) -> usize {
        super::row_runs_body(bits, words, x_start, starts, ends)
    }
}

#[inline(always)]
fn row_runs_body(
    bits: &[u16],
    words: [u64; 4],
    x_start: u32,
    starts: &mut [u32],
    ends: &mut [u32],
) -> usize {
    let chunk = |c: usize| u64::from(bits.get(c).copied().unwrap_or(0));
    let (mut n_starts, mut n_ends) = (0usize, 0usize);
    for (mi, mut m) in words.into_iter().enumerate() {
        while m != 0 {
            let i = mi * 64 + m.trailing_zeros() as usize;
            m &= m - 1;
            let c = 4 * i;
            let w = chunk(c) | chunk(c + 1) << 16 | chunk(c + 2) << 32 | chunk(c + 3) << 48;
            // The pixels either side of the word.
            let before = c.checked_sub(1).map_or(0, |p| chunk(p) >> 15);
            let after = chunk(c + 4) & 1;
            // First pixels of runs, and last ones.
            let first = w & !((w << 1) | before);
            let last = w & !((w >> 1) | (after << 63));
            let base = x_start + 64 * i as u32;
            flatten(first, base, starts, &mut n_starts);
            flatten(last, base + 1, ends, &mut n_ends);
        }
    }
    n_starts.min(n_ends).min(starts.len()).min(ends.len())
}

/// Writes `base + i` for each set bit i of `mask` to `out` from `*n` on, and adds
/// their number to `*n`. [`FLATTEN_SPARE`] positions are written unconditionally,
/// so a mask with few bits takes no branch on their number.
#[inline(always)]
fn flatten(mask: u64, base: u32, out: &mut [u32], n: &mut usize) {
    let count = mask.count_ones() as usize;
    let mut m = mask;
    if let Some(slots) = out.get_mut(*n..*n + FLATTEN_SPARE) {
        for slot in slots {
            *slot = base + m.trailing_zeros();
            m &= m.wrapping_sub(1);
        }
    }
    if count > FLATTEN_SPARE {
        for slot in out
            .iter_mut()
            .skip(*n + FLATTEN_SPARE)
            .take(count - FLATTEN_SPARE)
        {
            *slot = base + m.trailing_zeros();
            m &= m.wrapping_sub(1);
        }
    }
    *n += count;
}

/// Deterministic pseudo-random bytes (SplitMix64), for tests.
#[cfg(test)]
pub(crate) fn test_bytes(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) as u8
        })
        .collect()
}

/// One gamut's exact test in the form the vector kernels take it.
#[derive(Debug, Clone, Copy)]
#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]
struct ExactParams {
    h_lo: i32,
    h_hi: i32,
    wraps: bool,
    s_lo: i32,
    s_hi: i32,
}

#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]
fn exact_params(tests: &[ChromaTest]) -> [ExactParams; MAX_GAMUTS] {
    let mut p = [ExactParams {
        h_lo: 0,
        h_hi: 0,
        wraps: false,
        s_lo: 0,
        s_hi: 0,
    }; MAX_GAMUTS];
    for (slot, t) in p.iter_mut().zip(tests) {
        let (h_lo, h_hi, wraps, s_lo, s_hi) = t.parts();
        // Saturation bounds lie in 0..=2^16 (checked when the gamut is made).
        *slot = ExactParams {
            h_lo,
            h_hi,
            wraps,
            s_lo: s_lo.clamp(0, 1 << 16) as i32,
            s_hi: s_hi.clamp(0, 1 << 16) as i32,
        };
    }
    p
}

/// Hue step of 60° in the exact test's units (1/16°).
#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]
const K60: i32 = 60 * crate::gamut::HUE_SCALE;

/// Byte shuffles that gather channel `c` of 16 `bpp`-byte pixels from source
/// register `s` (bytes `16s .. 16s + 16` of the pixels): lanes whose byte lies in
/// another register get 0x80, which makes the shuffle write zero.
#[cfg(any(target_arch = "x86_64", test))]
const fn gather(bpp: usize, c: usize, s: usize) -> [u8; 16] {
    let mut m = [0x80u8; 16];
    let mut j = 0;
    while j < 16 {
        let byte = bpp * j + c;
        if byte >= 16 * s && byte < 16 * s + 16 {
            m[j] = (byte - 16 * s) as u8;
        }
        j += 1;
    }
    m
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{exact_params, gather, ChunkOut, ExactParams, Thresholds, CHUNK, K60};
    use crate::gamut::ChromaTest;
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
    const G3: [[[u8; 16]; 3]; 3] = gathers::<3>();
    const G4: [[[u8; 16]; 4]; 3] = gathers::<4>();

    /// How far ahead of the block being classified the AVX2 loop prefetches.
    const PREFETCH_BYTES: usize = 768;

    /// 16 bytes from `b[at..at + 16]`.
    #[inline(always)]
    fn load16(b: &[u8], at: usize) -> __m128i {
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
        fn from_offset(
            max: __m256i,
            min: __m256i,
            o: __m256i,
            sector: __m256i,
            red: __m256i,
        ) -> Self {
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
            _ => rows_of::<BPP, R, { super::MAX_GAMUTS }, NO_RED>(row, t, tests, v, exact, busy),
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
        let mut tabs = [[_mm256_setzero_si256(); 4]; 3];
        let regs = BPP;
        for (c, tc) in tabs.iter_mut().enumerate() {
            for (s, ts) in tc.iter_mut().enumerate().take(regs) {
                *ts = if BPP == 3 {
                    table(&G3[c][s])
                } else {
                    table(&G4[c][s])
                };
            }
        }
        let params = exact_params(tests);
        let g16: [Gamut16; G] = core::array::from_fn(|g| gamut16(&params[g % super::MAX_GAMUTS]));
        let s_lo = _mm256_set1_epi16(t.s_lo_256 as i16);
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
            // Register s holds bytes 16s.. of pixels 0..16 (low half) and of
            // pixels 16..32 (high half).
            let half = CHUNK * BPP;
            let mut src = [zero; 4];
            for (s, r) in src.iter_mut().enumerate().take(regs) {
                *r = pair(load16(px, 16 * s), load16(px, half + 16 * s));
            }
            let mut ch = [zero; 3];
            for (c, out) in ch.iter_mut().enumerate() {
                let mut acc = zero;
                for (s, r) in src.iter().enumerate().take(regs) {
                    acc = _mm256_or_si256(acc, _mm256_shuffle_epi8(*r, tabs[c][s]));
                }
                *out = acc;
            }
            let [x0, x1, x2] = ch;
            let hi = _mm256_max_epu8(_mm256_max_epu8(x0, x1), x2);
            let lo = _mm256_min_epu8(_mm256_min_epu8(x0, x1), x2);
            let d = _mm256_sub_epi8(hi, lo);
            // d·256 ≥ s_lo·hi in unsigned 16-bit lanes (both sides ≤ 65280).
            let lhs_lo = _mm256_slli_epi16::<8>(_mm256_unpacklo_epi8(d, zero));
            let rhs_lo = _mm256_mullo_epi16(_mm256_unpacklo_epi8(hi, zero), s_lo);
            let lhs_hi = _mm256_slli_epi16::<8>(_mm256_unpackhi_epi8(d, zero));
            let rhs_hi = _mm256_mullo_epi16(_mm256_unpackhi_epi8(hi, zero), s_lo);
            let sat_ok = _mm256_packs_epi16(
                _mm256_cmpeq_epi16(_mm256_max_epu16(lhs_lo, rhs_lo), lhs_lo),
                _mm256_cmpeq_epi16(_mm256_max_epu16(lhs_hi, rhs_hi), lhs_hi),
            );
            let sector = _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_and_si256(_mm256_cmpeq_epi8(x0, hi), allow[0]),
                    _mm256_and_si256(_mm256_cmpeq_epi8(x1, hi), allow[1]),
                ),
                _mm256_and_si256(_mm256_cmpeq_epi8(x2, hi), allow[2]),
            );
            let flagged = _mm256_movemask_epi8(_mm256_and_si256(sat_ok, sector)) as u32;
            // SAFETY: `vo` is exactly 32 writable bytes; the store is unaligned.
            unsafe { _mm256_storeu_si256(vo.as_mut_ptr().cast(), hi) };
            if flagged != 0 {
                let (mut lo_half, mut hi_half) = (ChunkOut::EMPTY, ChunkOut::EMPTY);
                // The exact stage on all 32 pixels, in two sets of sixteen 16-bit
                // lanes (bytes 0..8 of each 128-bit half, then bytes 8..16; packing
                // the results back to bytes restores the pixel order). On clutter
                // whether part of a block holds a flagged pixel is a coin toss, and
                // skipping parts cost more in mispredicted branches than it saved.
                let (r8, b8) = if R == 0 { (x0, x2) } else { (x2, x0) };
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
                let flags = _mm256_and_si256(sat_ok, sector);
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
}

#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
mod neon {
    use super::{exact_params, ChunkOut, ExactParams, Thresholds, CHUNK, K60};
    use crate::gamut::ChromaTest;
    use core::arch::aarch64::*;

    /// Lanes `4j .. 4j + 4` of `x` as 32-bit integers.
    #[inline]
    #[target_feature(enable = "neon")]
    fn widen(x: uint8x16_t, j: usize) -> int32x4_t {
        let h = if j < 2 {
            vmovl_u8(vget_low_u8(x))
        } else {
            vmovl_high_u8(x)
        };
        let q = if j.is_multiple_of(2) {
            vmovl_u16(vget_low_u16(h))
        } else {
            vmovl_high_u16(h)
        };
        vreinterpretq_s32_u32(q)
    }

    /// One gamut's exact test, the lane form of `ChromaTest::accepts_fast`.
    #[inline]
    #[target_feature(enable = "neon")]
    fn exact4(r: int32x4_t, g: int32x4_t, b: int32x4_t, p: &ExactParams) -> uint32x4_t {
        let zero = vdupq_n_s32(0);
        let max = vmaxq_s32(vmaxq_s32(r, g), b);
        let min = vminq_s32(vminq_s32(r, g), b);
        let d = vsubq_s32(max, min);
        let ds = vshlq_n_s32::<16>(d);
        let lo_s = vmulq_n_s32(max, p.s_lo);
        let hi_s = vmulq_n_s32(max, p.s_hi);
        let mut bad = vorrq_u32(vcgtq_s32(lo_s, ds), vcgtq_s32(ds, hi_s));
        if p.s_lo > 0 {
            bad = vorrq_u32(bad, vceqq_s32(max, zero));
        }
        let is_r = vceqq_s32(max, r);
        let is_g = vbicq_u32(vceqq_s32(max, g), is_r);
        let o = vbslq_s32(
            is_r,
            vsubq_s32(g, b),
            vbslq_s32(is_g, vsubq_s32(b, r), vsubq_s32(r, g)),
        );
        let kd = vmulq_n_s32(d, K60);
        let kd2 = vshlq_n_s32::<1>(kd);
        let kd4 = vshlq_n_s32::<2>(kd);
        let base = vbslq_s32(is_r, zero, vbslq_s32(is_g, kd2, kd4));
        let h = vaddq_s32(base, vmulq_n_s32(o, K60));
        let wrap = vandq_s32(
            vreinterpretq_s32_u32(vcltq_s32(h, zero)),
            vaddq_s32(kd2, kd4),
        );
        let hd = vaddq_s32(h, wrap);
        let lo = vmulq_n_s32(d, p.h_lo);
        let hi = vmulq_n_s32(d, p.h_hi);
        let not_above = vcgtq_s32(lo, hd);
        let not_below = vcgtq_s32(hd, hi);
        let hue_bad = if p.wraps {
            vandq_u32(not_above, not_below)
        } else {
            vorrq_u32(not_above, not_below)
        };
        vmvnq_u32(vorrq_u32(bad, hue_bad))
    }

    /// Whole 16-pixel blocks of `row`; returns the pixels done.
    #[target_feature(enable = "neon")]
    pub(super) fn rows<const BPP: usize, const R: usize>(
        row: &[u8],
        t: &Thresholds,
        tests: &[ChromaTest],
        v: &mut [u8],
        exact: &mut [ChunkOut],
        busy: &mut [u64],
    ) -> usize {
        let params = exact_params(tests);
        let params = params.get(..tests.len()).unwrap_or(&[]);
        let allow = t.allow.map(|a| vdupq_n_u8(a));
        let weights: [u8; 16] = [1, 2, 4, 8, 16, 32, 64, 128, 1, 2, 4, 8, 16, 32, 64, 128];
        // SAFETY: `weights` is 16 readable bytes.
        let weights = unsafe { vld1q_u8(weights.as_ptr()) };
        let lane_bits: [u32; 4] = [1, 2, 4, 8];
        // SAFETY: `lane_bits` is 4 readable u32.
        let lane_bits = unsafe { vld1q_u32(lane_bits.as_ptr()) };
        let mut done = 0;
        // Busy bits of the 64 chunks of the current word.
        let mut word = 0u64;
        for (c, ((px, vo), eo)) in row
            .chunks_exact(CHUNK * BPP)
            .zip(v.chunks_exact_mut(CHUNK))
            .zip(exact.iter_mut())
            .enumerate()
        {
            let (x0, x1, x2) = if BPP == 3 {
                // SAFETY: `px` is exactly 48 readable bytes, what vld3q reads.
                let c = unsafe { vld3q_u8(px.as_ptr()) };
                (c.0, c.1, c.2)
            } else {
                // SAFETY: `px` is exactly 64 readable bytes, what vld4q reads.
                let c = unsafe { vld4q_u8(px.as_ptr()) };
                (c.0, c.1, c.2)
            };
            let hi = vmaxq_u8(vmaxq_u8(x0, x1), x2);
            let lo = vminq_u8(vminq_u8(x0, x1), x2);
            let d = vsubq_u8(hi, lo);
            // d·256 ≥ s_lo·hi in 16-bit lanes.
            let s_lo = t.s_lo_256;
            let sat_lo = vcgeq_u16(
                vshll_n_u8::<8>(vget_low_u8(d)),
                vmulq_n_u16(vmovl_u8(vget_low_u8(hi)), s_lo),
            );
            let sat_hi = vcgeq_u16(
                vshll_high_n_u8::<8>(d),
                vmulq_n_u16(vmovl_high_u8(hi), s_lo),
            );
            let sat_ok = vcombine_u8(vmovn_u16(sat_lo), vmovn_u16(sat_hi));
            let sector = vorrq_u8(
                vorrq_u8(
                    vandq_u8(vceqq_u8(x0, hi), allow[0]),
                    vandq_u8(vceqq_u8(x1, hi), allow[1]),
                ),
                vandq_u8(vceqq_u8(x2, hi), allow[2]),
            );
            let fb = vandq_u8(vandq_u8(sat_ok, sector), weights);
            let flagged =
                u16::from(vaddv_u8(vget_low_u8(fb))) | (u16::from(vaddv_u8(vget_high_u8(fb))) << 8);
            // SAFETY: `vo` is exactly 16 writable bytes.
            unsafe { vst1q_u8(vo.as_mut_ptr(), hi) };
            if flagged != 0 {
                *eo = ChunkOut::EMPTY;
                let (r8, b8) = if R == 0 { (x0, x2) } else { (x2, x0) };
                for j in 0..4 {
                    if (flagged >> (4 * j)) & 0xF == 0 {
                        continue;
                    }
                    let (r, g, b) = (widen(r8, j), widen(x1, j), widen(b8, j));
                    for (e, p) in eo.exact.iter_mut().zip(params) {
                        let m = vaddvq_u32(vandq_u32(exact4(r, g, b, p), lane_bits)) as u16;
                        *e |= m << (4 * j);
                    }
                }
                for e in eo.exact.iter_mut() {
                    *e &= flagged;
                }
                let union = eo.union();
                if union != 0 {
                    // The value range of the passing pixels: their lanes by the
                    // same bit weights the flags were summed with.
                    let bytes = vcombine_u8(vdup_n_u8(union as u8), vdup_n_u8((union >> 8) as u8));
                    let sel = vtstq_u8(bytes, weights);
                    eo.vmin = vminvq_u8(vorrq_u8(hi, vmvnq_u8(sel)));
                    eo.vmax = vmaxvq_u8(vandq_u8(hi, sel));
                    word |= 1 << (c % 64);
                }
            }
            if c % 64 == 63 {
                if let Some(w) = busy.get_mut(c / 64) {
                    *w = word;
                }
                word = 0;
            }
            done += CHUNK;
        }
        if let Some(w) = busy.get_mut(done / CHUNK / 64) {
            // The last, partly filled word (or the word after the last: 0).
            *w |= word;
        }
        done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(n: usize, seed: u64) -> Vec<u8> {
        test_bytes(n, seed)
            .into_iter()
            // Many ties and extremes, where sector and saturation edges lie.
            .map(|b| match b % 8 {
                0 => 0,
                1 => 255,
                2 => 128,
                _ => b,
            })
            .collect()
    }

    type Out = (Vec<u8>, Vec<ChunkOut>);

    /// The scalar reference of a whole row: values and exact bits.
    fn reference<const BPP: usize, const R: usize>(
        row: &[u8],
        t: &Thresholds,
        tests: &[ChromaTest],
    ) -> Out {
        let n = row.len() / BPP;
        let (ri, bi) = if R == 0 { (0, 2) } else { (2, 0) };
        let mut v = vec![0; n];
        let mut e = vec![ChunkOut::EMPTY; n.div_ceil(CHUNK)];
        for (i, px) in row.chunks_exact(BPP).enumerate() {
            let (hi, pass) = pixel(px[0], px[1], px[2], t);
            v[i] = hi;
            if pass {
                let bits = exact_pixel(px[ri], px[1], px[bi], tests);
                let c = &mut e[i / CHUNK];
                for (g, eg) in c.exact.iter_mut().enumerate() {
                    *eg |= u16::from(bits >> g & 1) << (i % CHUNK);
                }
                if bits != 0 {
                    c.vmin = c.vmin.min(hi);
                    c.vmax = c.vmax.max(hi);
                }
            }
        }
        (v, e)
    }

    fn run<const BPP: usize, const R: usize>(
        kernel: Kernel,
        row: &[u8],
        t: &Thresholds,
        tests: &[ChromaTest],
    ) -> Out {
        let n = row.len() / BPP;
        let mut v = vec![0xAA; n];
        let junk = ChunkOut {
            exact: [0xAAAA; MAX_GAMUTS],
            vmin: 0x55,
            vmax: 0xAA,
        };
        let mut e = vec![junk; n.div_ceil(CHUNK)];
        let mut busy = vec![!0u64; n.div_ceil(CHUNK).div_ceil(64)];
        assert!(classify_row::<BPP, R>(
            kernel, row, t, tests, &mut v, &mut e, &mut busy
        ));
        // Chunks without a passing pixel are left as they were (junk here): the
        // busy bits must say which, and the rest must be what the reference says.
        for (c, ch) in e.iter_mut().enumerate() {
            let on = busy[c / 64] >> (c % 64) & 1 == 1;
            if on {
                assert_ne!(ch.union(), 0, "{kernel:?}: busy chunk {c} has no pixel");
            } else {
                *ch = ChunkOut::EMPTY;
            }
        }
        let n_chunks = e.len();
        if !n_chunks.is_multiple_of(64) {
            assert_eq!(
                busy[n_chunks / 64] >> (n_chunks % 64),
                0,
                "bits past the row"
            );
        }
        (v, e)
    }

    fn gamut_tests() -> Vec<ChromaTest> {
        use crate::gamut::{Gamut, Preset};
        vec![
            Gamut::preset(Preset::Red).chroma_test(),
            Gamut::preset(Preset::Green).chroma_test(),
            Gamut::new((0.0, 360.0), (0.0, 1.0), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
            Gamut::new((300.0, 61.0), (0.05, 0.9), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
        ]
    }

    fn check<const BPP: usize, const R: usize>() {
        let tests = gamut_tests();
        for kernel in Kernel::available() {
            if kernel == Kernel::Portable {
                continue;
            }
            for (k, n) in [0usize, 1, 15, 16, 17, 31, 32, 33, 100, 1280]
                .iter()
                .enumerate()
            {
                let row = bytes(n * BPP, k as u64 + 1);
                for s_lo_256 in [0u16, 1, 50, 102, 200, 255, 256] {
                    for a in 0..8u8 {
                        let allow = [0, 1, 2].map(|b| if a >> b & 1 == 1 { 0xFF } else { 0 });
                        let t = Thresholds { s_lo_256, allow };
                        // The first g gamuts, and each gamut alone (so that every
                        // one-gamut form meets every prefilter).
                        let sets = (0..=tests.len())
                            .map(|g| &tests[..g])
                            .chain(tests.chunks(1).skip(1));
                        for ts in sets {
                            assert_eq!(
                                run::<BPP, R>(kernel, &row, &t, ts),
                                reference::<BPP, R>(&row, &t, ts),
                                "{kernel:?} n={n} s={s_lo_256} a={a} gamuts={ts:?}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn kernels_equal_scalar_reference_rgb() {
        check::<3, 0>();
        check::<3, 2>();
    }

    #[test]
    fn kernels_equal_scalar_reference_rgba() {
        check::<4, 0>();
        check::<4, 2>();
    }

    /// Gamuts at the edges of the lane forms: a saturation floor that rounds to
    /// 1 (only pixels whose least channel is 0 pass), hue bounds just inside
    /// sector boundaries and at 0° and 360°, and a band of saturation alone.
    fn edge_gamut_tests() -> Vec<ChromaTest> {
        use crate::gamut::Gamut;
        vec![
            Gamut::new((10.0, 350.0), (1.0 - 1e-9, 1.0), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
            Gamut::new((59.9375, 180.0625), (0.0, 0.5), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
            Gamut::new((0.0, 360.0), (0.25, 0.75), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
            Gamut::new((239.0, 0.0), (1e-9, 0.999), (0.0, 1.0))
                .unwrap()
                .chroma_test(),
        ]
    }

    /// Hue intervals within the red sector: whole-degree ones that the AVX2 pass
    /// tests in 16-bit lanes (both ends of the sector, wrapping and not, bounds
    /// at 0°), and ones it must not (a half degree, a non-wrapping one ending at
    /// 360°), with floors and ceilings of saturation at their edges.
    fn red_sector_gamut_tests() -> Vec<ChromaTest> {
        use crate::gamut::Gamut;
        let g = |h: (f64, f64), s: (f64, f64)| Gamut::new(h, s, (0.0, 1.0)).unwrap().chroma_test();
        vec![
            g((300.0, 60.0), (0.0, 1.0)),
            g((0.0, 60.0), (0.5, 1.0)),
            g((300.0, 359.0), (1.0 - 1e-9, 1.0)),
            g((330.0, 0.0), (0.25, 0.75)),
            g((0.0, 1.0), (0.0, 0.5)),
            g((359.0, 1.0), (1e-9, 1.0)),
            g((300.0, 360.0), (0.1, 1.0)),
            g((345.5, 15.0), (0.3, 0.9)),
        ]
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn red_sector_forms_are_taken_where_meant() {
        let forms: Vec<bool> = red_sector_gamut_tests()
            .iter()
            .map(|t| {
                let (lo, hi, wraps, _, _) = t.parts();
                avx2::red_hue_degrees(lo, hi, wraps).is_some()
            })
            .collect();
        assert_eq!(forms, [true, true, true, true, true, true, false, false]);
    }

    /// The exact stage agrees with the reference on every colour: all 2^24 RGB
    /// triples pass through the kernels with the prefilter open.
    #[test]
    fn kernels_exact_stage_on_every_colour() {
        let first = edge_gamut_tests()[0].parts();
        assert_eq!(first.3, 1 << 16, "the first edge gamut's floor rounds to 1");
        let all = [0xFF; 3];
        for tests in [gamut_tests(), edge_gamut_tests(), red_sector_gamut_tests()] {
            every_colour(&tests, all);
            // One gamut with only red-largest pixels let through: the AVX2 pass
            // then takes its red-sector form, whatever the gamut.
            for one in tests.chunks(1) {
                every_colour(one, [0xFF, 0, 0]);
            }
        }
    }

    fn every_colour(tests: &[ChromaTest], allow: [u8; 3]) {
        let t = Thresholds { s_lo_256: 0, allow };
        let mut row = Vec::with_capacity(3 * 65536);
        for kernel in Kernel::available() {
            if kernel == Kernel::Portable {
                continue;
            }
            for r in 0..=255u8 {
                row.clear();
                for g in 0..=255u8 {
                    for b in 0..=255u8 {
                        row.extend_from_slice(&[r, g, b]);
                    }
                }
                assert_eq!(
                    run::<3, 0>(kernel, &row, &t, tests),
                    reference::<3, 0>(&row, &t, tests),
                    "{kernel:?} r={r}"
                );
            }
        }
    }

    /// Runs from chunk bits equal the runs read pixel by pixel, with and without
    /// the bit instructions, on random rows of every density, runs crossing
    /// chunks and words, and rows that end on a set bit.
    #[test]
    fn row_runs_equal_pixel_by_pixel_runs() {
        // Up to 1024 chunks: the widest row (16384 px) uses every busy word.
        let cases = [
            (3u8, 1),
            (50, 14),
            (128, 27),
            (200, 40),
            (250, 66),
            (255, 1024),
            (40, 1024),
        ];
        for (k, &(density, n_chunks)) in cases.iter().enumerate() {
            let density = &density;
            let bytes = test_bytes(n_chunks * 16, k as u64 + 40);
            let mut bits = vec![0u16; n_chunks];
            for (i, &b) in bytes.iter().enumerate() {
                bits[i / 16] |= u16::from(b < *density) << (i % 16);
            }
            let mut want = Vec::new();
            let mut open = None;
            for x in 0..=n_chunks * 16 {
                let on = x < n_chunks * 16 && bits[x / 16] >> (x % 16) & 1 == 1;
                match (on, open) {
                    (true, None) => open = Some(x as u32 + 7),
                    (false, Some(s)) => {
                        want.push((s, x as u32 + 7));
                        open = None;
                    }
                    _ => {}
                }
            }
            let mut busy = vec![0u64; n_chunks.div_ceil(64)];
            for (c, &b) in bits.iter().enumerate() {
                busy[c / 64] |= u64::from(b != 0) << (c % 64);
            }
            let words = busy_words(&busy);
            for i in 0..n_chunks.div_ceil(4) {
                let any = (4 * i..(4 * i + 4).min(n_chunks)).any(|c| bits[c] != 0);
                assert_eq!(words[i / 64] >> (i % 64) & 1 == 1, any, "word {i}");
            }
            let room = n_chunks * 8 + 1 + FLATTEN_SPARE;
            for dispatched in [true, false] {
                let (mut starts, mut ends) = (vec![0; room], vec![0; room]);
                let n = if dispatched {
                    row_runs(&bits, words, 7, &mut starts, &mut ends)
                } else {
                    row_runs_body(&bits, words, 7, &mut starts, &mut ends)
                };
                let got: Vec<_> = starts[..n]
                    .iter()
                    .copied()
                    .zip(ends[..n].iter().copied())
                    .collect();
                assert_eq!(got, want, "density {density}, dispatched {dispatched}");
            }
        }
    }

    /// The AVX2 floor form gives `⌈s_lo·max / 2^16⌉` for every floor and value,
    /// and a bound above 0 for black exactly when the floor is above 0.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn floor_form_is_the_ceiling_for_every_floor_and_value() {
        for s_lo in 0..=1i64 << 16 {
            let (s, add) = avx2::floor_form(s_lo as i32);
            for max in 0..=255i64 {
                let want = if max == 0 {
                    i64::from(s_lo > 0)
                } else {
                    (s_lo * max + 0xFFFF) >> 16
                };
                let got = ((i64::from(s) * max) >> 16) + i64::from(add);
                assert_eq!(got, want, "s_lo {s_lo} max {max}");
            }
        }
    }

    #[test]
    fn gather_tables_pick_each_byte_once() {
        for bpp in [3, 4] {
            for c in 0..3 {
                let mut seen = [0; 16];
                for s in 0..bpp {
                    for (j, &b) in gather(bpp, c, s).iter().enumerate() {
                        if b != 0x80 {
                            assert_eq!(16 * s + b as usize, bpp * j + c);
                            seen[j] += 1;
                        }
                    }
                }
                assert_eq!(seen, [1; 16], "bpp {bpp} channel {c}");
            }
        }
    }

    #[test]
    fn portable_and_mismatched_sizes_are_refused() {
        let t = Thresholds {
            s_lo_256: 0,
            allow: [0xFF; 3],
        };
        let row = [0u8; 48];
        let mut e = [ChunkOut::EMPTY; 1];
        assert!(!classify_row::<3, 0>(
            Kernel::Portable,
            &row,
            &t,
            &[],
            &mut [0; 16],
            &mut e,
            &mut [0]
        ));
        assert!(!classify_row::<3, 0>(
            Kernel::best(),
            &row,
            &t,
            &[],
            &mut [0; 15],
            &mut e,
            &mut [0]
        ));
    }
}
