//! A row's chunk bits → its runs: which 64-pixel words hold a passing pixel, and
//! the first and one-past-last pixel of every run in them, without a branch a run.

#[cfg(target_arch = "x86_64")]
use super::Probed;

/// How [`row_runs`] counts and finds bits, chosen once from what the CPU reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BitOps {
    /// Plain integer code (every target).
    Portable,
    /// Compiled with POPCNT and BMI1, which the CPU reported.
    #[cfg(target_arch = "x86_64")]
    PopcntBmi1(Probed),
}

impl BitOps {
    /// The fastest form this CPU runs.
    pub(crate) fn best() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("popcnt")
            && std::arch::is_x86_feature_detected!("bmi1")
        {
            return BitOps::PopcntBmi1(Probed(()));
        }
        BitOps::Portable
    }
}

impl Default for BitOps {
    fn default() -> Self {
        BitOps::best()
    }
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
    ops: BitOps,
    bits: &[u16],
    words: [u64; 4],
    x_start: u32,
    starts: &mut [u32],
    ends: &mut [u32],
) -> usize {
    match ops {
        #[cfg(target_arch = "x86_64")]
        BitOps::PopcntBmi1(Probed(())) => {
            // SAFETY: `Probed` is made only by `BitOps::best` after the CPU
            // reported both features the function is compiled for.
            unsafe { bit_ops::row_runs(bits, words, x_start, starts, ends) }
        }
        BitOps::Portable => row_runs_body(bits, words, x_start, starts, ends),
    }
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

/// Codes [`range_mask16`] tests at once.
pub(crate) const RANGE_LANES: usize = 16;

/// Bit i set when `codes[i]` lies in `lo..=hi` (`lo ≤ hi`), for i below 16
/// and the slice's length. On x86-64 one unsigned compare of the codes less
/// `lo` against `hi − lo` and a byte mask, in SSE2, which every x86-64 CPU
/// has: the portable loop's sixteen compares were kept apart by the compiler,
/// 65 instructions a call.
#[inline(always)]
pub(crate) fn range_mask16(codes: &[u8], lo: u8, hi: u8) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if let Some(group) = codes.get(..RANGE_LANES) {
        use core::arch::x86_64::*;
        // SAFETY: `group` is exactly 16 readable bytes and the load is
        // unaligned; SSE2, which the other calls need, is part of the x86-64
        // baseline.
        return unsafe {
            let x = _mm_loadu_si128(group.as_ptr().cast());
            let y = _mm_sub_epi8(x, _mm_set1_epi8(lo as i8));
            let span = _mm_set1_epi8(hi.wrapping_sub(lo) as i8);
            // y ≤ span, unsigned, exactly when min(y, span) = y.
            let inside = _mm_cmpeq_epi8(_mm_min_epu8(y, span), y);
            _mm_movemask_epi8(inside) as u32 & 0xFFFF
        };
    }
    let mut m = 0u32;
    for (i, &c) in codes.iter().take(RANGE_LANES).enumerate() {
        m |= u32::from(lo <= c && c <= hi) << i;
    }
    m
}
