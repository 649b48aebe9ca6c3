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
            // Each saturation floor with another value floor (0: none), so that
            // every floor meets every sector set without multiplying the cases.
            let v_mins = [0u8, 24, 255, 1, 128, 80, 0];
            for (s_lo_256, v_min) in [0u16, 1, 50, 102, 200, 255, 256].into_iter().zip(v_mins) {
                for a in 0..8u8 {
                    let allow = [0, 1, 2].map(|b| if a >> b & 1 == 1 { 0xFF } else { 0 });
                    let t = Thresholds {
                        s_lo_256,
                        allow,
                        v_min,
                    };
                    // The first g gamuts, and each gamut alone (so that every
                    // one-gamut form meets every prefilter).
                    let sets = (0..=tests.len())
                        .map(|g| &tests[..g])
                        .chain(tests.chunks(1).skip(1));
                    for ts in sets {
                        assert_eq!(
                            run::<BPP, R>(kernel, &row, &t, ts),
                            reference::<BPP, R>(&row, &t, ts),
                            "{kernel:?} n={n} s={s_lo_256} v={v_min} a={a} gamuts={ts:?}"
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
        // then takes its red-sector form, whatever the gamut. NEON has no
        // such form, and under emulation these passes took a minute.
        if cfg!(target_arch = "x86_64") {
            for one in tests.chunks(1) {
                every_colour(one, [0xFF, 0, 0]);
            }
        }
    }
}

fn every_colour(tests: &[ChromaTest], allow: [u8; 3]) {
    let t = Thresholds {
        s_lo_256: 0,
        allow,
        v_min: 0,
    };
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
        for ops in [BitOps::best(), BitOps::Portable] {
            let (mut starts, mut ends) = (vec![0; room], vec![0; room]);
            let n = row_runs(ops, &bits, words, 7, &mut starts, &mut ends);
            let got: Vec<_> = starts[..n]
                .iter()
                .copied()
                .zip(ends[..n].iter().copied())
                .collect();
            assert_eq!(got, want, "density {density}, {ops:?}");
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
        v_min: 0,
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

/// Every kernel's values (the histogram's pass outside the reach) are each
/// pixel's largest colour byte, on rows of 0-200 pixels of 3 and 4 bytes (a
/// 4th byte never counts), whole blocks and tails alike; a size mismatch is
/// refused.
#[test]
fn values_are_the_largest_colour_byte() {
    let kernels = Kernel::available();
    #[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
    if Kernel::best() != Kernel::Portable {
        assert!(kernels.len() > 1, "the vector kernel is among those tested");
    }
    for n in (0..=200usize).chain([1280]) {
        let row3 = bytes(3 * n, n as u64);
        let row4 = bytes(4 * n, 7 + n as u64);
        let want3: Vec<u8> = row3
            .chunks_exact(3)
            .map(|p| p[0].max(p[1]).max(p[2]))
            .collect();
        let want4: Vec<u8> = row4
            .chunks_exact(4)
            .map(|p| p[0].max(p[1]).max(p[2]))
            .collect();
        for &k in &kernels {
            let mut v = vec![0xAA; n];
            assert!(values_row::<3>(k, &row3, &mut v));
            assert_eq!(v, want3, "{k:?} 3 bytes, {n} px");
            let mut v = vec![0xAA; n];
            assert!(values_row::<4>(k, &row4, &mut v));
            assert_eq!(v, want4, "{k:?} 4 bytes, {n} px");
            let mut short = vec![0; n.saturating_sub(1)];
            assert_eq!(values_row::<3>(k, &row3, &mut short), n == 0);
        }
    }
}
