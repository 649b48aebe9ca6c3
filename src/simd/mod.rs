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
//! out (`vpmulhuw`, registers only) inside the AVX2 kernel. `codes` holds the
//! hue codes of the hue windows' re-cut: a loop compiled for AVX2 likewise, and
//! two float-to-integer conversions whose operands are shown to be in range.
//! `score` holds the local-contrast cut's test of a linear colour score against
//! a threshold of each pixel, in AVX2 and NEON likewise.

#![allow(unsafe_code)]
// Bounds: indices are chunk and lane numbers below the row's pixel count, which the
// caller sized `v` and `exact` for; u16 products are at most 255·256.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use crate::gamut::{ChromaTest, MAX_GAMUTS};

#[cfg(target_arch = "x86_64")]
mod avx2;
mod bitruns;
mod codes;
#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
mod neon;
mod scalar;
mod score;
#[cfg(test)]
mod tests;

pub(crate) use bitruns::{busy_words, range_mask16, row_runs, BitOps, FLATTEN_SPARE, RANGE_LANES};
#[cfg(test)]
pub(crate) use codes::{hue_code, HUE_OUTSIDE};
pub(crate) use codes::{push_hue_codes, FULL_TURN, HUE_CODES};
#[cfg(test)]
pub(crate) use scalar::RECIPROCAL;
pub(crate) use scalar::{exact_pixel, pixel, saturation_255};
#[cfg(test)]
pub(crate) use score::score as linear_score;
pub(crate) use score::score_masks;

/// Pixels a chunk's masks cover.
pub(crate) const CHUNK: usize = 16;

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

    /// Gamut g's bits from bits `16g..16g + 16` of `bits` (the AVX2 kernel's
    /// form of them).
    #[cfg(target_arch = "x86_64")]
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
    /// Least value (largest channel) a pixel may have: no gamut's value
    /// interval starts below it this frame (0: any value).
    pub v_min: u8,
}

/// Proof that the CPU reported the features a kernel is compiled for: only this
/// module makes one, right after asking the CPU, so a kernel that holds one may be
/// called without asking again (the question is asked once, when the detector is
/// made, not once a row).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
// Only x86-64's kernels are chosen at run time; NEON is always there on aarch64.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct Probed(());

/// Which implementation classifies rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kernel {
    /// Plain loops in `classify` (every target).
    Portable,
    /// 32 pixels at a time with AVX2 shuffles.
    #[cfg(target_arch = "x86_64")]
    Avx2(Probed),
    /// 16 pixels at a time with NEON structure loads.
    #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
    Neon,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub(crate) fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2(Probed(()));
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
        Kernel::Avx2(Probed(())) => {
            busy.fill(0);
            // SAFETY: `Probed` is made only by `Kernel::best` after the CPU reported
            // AVX2, the only feature the function is compiled for.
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

/// Each pixel's value, the largest of its three colour bytes, into `v` (one
/// byte a pixel of the packed row `row` of `BPP`-byte pixels, `BPP` 3 or 4):
/// what the pass's histogram counts, for pixels no gamut test needs. Returns
/// `false`, touching nothing, on a size mismatch.
#[inline]
pub(crate) fn values_row<const BPP: usize>(kernel: Kernel, row: &[u8], v: &mut [u8]) -> bool {
    if !(BPP == 3 || BPP == 4) || v.len() != row.len() / BPP {
        return false;
    }
    let done = match kernel {
        Kernel::Portable => 0,
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Probed` is made only by `Kernel::best` after the CPU reported
        // AVX2, the only feature the function is compiled for.
        Kernel::Avx2(Probed(())) => unsafe { avx2::values::<BPP>(row, v) },
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        // SAFETY: this variant exists only when the target enables NEON.
        Kernel::Neon => unsafe { neon::values::<BPP>(row, v) },
    };
    for (px, vo) in row.chunks_exact(BPP).zip(v.iter_mut()).skip(done) {
        *vo = px[0].max(px[1]).max(px[2]);
    }
    true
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
