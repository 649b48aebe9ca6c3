//! Procedural terrain: warped fields, woods, hedges and roads.

use super::canvas::{for_each_row, Canvas};
use super::rng::{hash2, unit, Stream};
use crate::camera::Intrinsics;

/// Field colours with their relative frequencies: muted greens, browns and
/// greys, and a rare ochre (hue ≈ 32°, outside a 340°-20° red gamut even
/// with noise).
const FIELDS: [([f32; 3], u64); 8] = [
    ([98.0, 118.0, 76.0], 6),   // meadow
    ([124.0, 136.0, 96.0], 5),  // pale grass
    ([110.0, 111.0, 82.0], 4),  // olive crop
    ([150.0, 141.0, 114.0], 4), // stubble
    ([124.0, 108.0, 88.0], 3),  // bare soil
    ([132.0, 130.0, 124.0], 2), // gravel, concrete
    ([86.0, 100.0, 68.0], 3),   // dark crop
    ([160.0, 124.0, 84.0], 1),  // ochre soil
];
const WOOD: [f32; 3] = [62.0, 80.0, 56.0];
const HEDGE: [f32; 3] = [72.0, 86.0, 62.0];

/// Value noise on a coarse lattice, smoothstep-interpolated: the per-pixel
/// cost is four lookups, whatever the octave.
struct Lattice {
    nx: usize,
    ny: usize,
    inv_cell: f64,
    vals: Vec<f32>,
}

impl Lattice {
    fn new(width: usize, height: usize, cell: f64, rng: &mut Stream) -> Self {
        // One spare node each side so that warped coordinates stay on it.
        let nx = (width as f64 / cell).ceil() as usize + 3;
        let ny = (height as f64 / cell).ceil() as usize + 3;
        let vals = (0..nx * ny)
            .map(|_| (2.0 * rng.next_f64() - 1.0) as f32)
            .collect();
        Self {
            nx,
            ny,
            inv_cell: 1.0 / cell,
            vals,
        }
    }

    /// Noise in [−1, 1] at pixel (x, y).
    fn at(&self, x: f64, y: f64) -> f32 {
        let gx = (x * self.inv_cell + 1.0).clamp(0.0, (self.nx - 2) as f64);
        let gy = (y * self.inv_cell + 1.0).clamp(0.0, (self.ny - 2) as f64);
        let (i, j) = (gx.floor() as usize, gy.floor() as usize);
        let s = |t: f64| (t * t * (3.0 - 2.0 * t)) as f32;
        let (tx, ty) = (s(gx - i as f64), s(gy - j as f64));
        let v = |a: usize, b: usize| self.vals.get(b * self.nx + a).copied().unwrap_or(0.0);
        let top = v(i, j) + tx * (v(i + 1, j) - v(i, j));
        let bot = v(i, j + 1) + tx * (v(i + 1, j + 1) - v(i, j + 1));
        top + ty * (bot - top)
    }
}

/// A straight road: `|n·p − c| ≤ half_width`.
struct Road {
    n: (f64, f64),
    c: f64,
    half_width: f64,
    rgb: [f32; 3],
}

struct Terrain {
    seed: u64,
    warp: (Lattice, Lattice),
    wood: Lattice,
    tone: Lattice,
    texture: [Lattice; 3],
    grid: (f64, f64),
    cell: (f64, f64),
    roads: Vec<Road>,
}

impl Terrain {
    fn new(width: usize, height: usize, seed: u64) -> Self {
        let mut rng = Stream::new(seed ^ 0x7465_7272_6169_6e00);
        let lattice = |cell: f64, rng: &mut Stream| Lattice::new(width, height, cell, rng);
        let warp = (lattice(260.0, &mut rng), lattice(260.0, &mut rng));
        let wood = lattice(230.0, &mut rng);
        let tone = lattice(150.0, &mut rng);
        let texture = [
            lattice(19.0, &mut rng),
            lattice(11.0, &mut rng),
            lattice(4.0, &mut rng),
        ];
        let angle = rng.range(0.0, std::f64::consts::FRAC_PI_2);
        let cell = (rng.range(130.0, 260.0), rng.range(100.0, 200.0));
        let (w, h) = (width as f64, height as f64);
        let mut roads = Vec::new();
        let n_roads = 2 + (rng.next_u64() % 2) as usize;
        for k in 0..n_roads {
            let a = rng.range(0.0, std::f64::consts::PI);
            let n = (a.cos(), a.sin());
            let through = (rng.range(0.1 * w, 0.9 * w), rng.range(0.1 * h, 0.9 * h));
            let (half_width, rgb) = if k == 0 {
                (rng.range(2.5, 3.5), [150.0, 149.0, 144.0])
            } else if k == 1 {
                (rng.range(1.5, 2.5), [118.0, 118.0, 114.0])
            } else {
                (rng.range(1.0, 1.8), [140.0, 126.0, 104.0])
            };
            roads.push(Road {
                n,
                c: n.0 * through.0 + n.1 * through.1,
                half_width,
                rgb,
            });
        }
        Self {
            seed,
            warp,
            wood,
            tone,
            texture,
            grid: angle.sin_cos(),
            cell,
            roads,
        }
    }

    fn colour(&self, x: f64, y: f64) -> [f32; 3] {
        let wx = x + 8.0 * f64::from(self.warp.0.at(x, y));
        let wy = y + 8.0 * f64::from(self.warp.1.at(x, y));
        let (s, c) = self.grid;
        let (a, b) = (wx * c + wy * s, -wx * s + wy * c);
        let (cw, ch) = self.cell;
        let fa = a / cw;
        let i = fa.floor();
        // Fields in a column are offset from their neighbours', like real plots.
        let stagger = unit(hash2(self.seed, i as i64, -1));
        let fb = b / ch + stagger;
        let j = fb.floor();
        let hsh = hash2(self.seed, i as i64, j as i64);
        let total: u64 = FIELDS.iter().map(|f| f.1).sum();
        let mut pick = hsh % total.max(1);
        let mut rgb = FIELDS[0].0;
        for (col, weight) in FIELDS {
            if pick < weight {
                rgb = col;
                break;
            }
            pick -= weight;
        }
        let jitter = 0.92 + 0.16 * unit(mix_down(hsh)) as f32;
        let mut col = rgb.map(|v| v * jitter);

        // Hedges along field borders.
        let edge = ((fa - i).min(1.0 - (fa - i)) * cw).min((fb - j).min(1.0 - (fb - j)) * ch);
        if edge < 1.2 {
            blend(&mut col, HEDGE, (0.7 * (1.2 - edge) / 1.2) as f32);
        }

        // Woodland patches with a canopy texture.
        let t = &self.texture;
        let wood = self.wood.at(x, y) + 0.2 * t[0].at(x, y);
        let wmix = smoothstep(0.33, 0.36, wood);
        if wmix > 0.0 {
            // Crowns in two flat tones: clumpy like trees, and cheap to compress.
            let canopy = if t[1].at(x, y) + 0.35 * t[2].at(x, y) > 0.1 {
                1.08
            } else {
                0.9
            };
            blend(&mut col, WOOD.map(|v| v * canopy), wmix);
        }

        // Fields vary only slowly: fine texture there costs PNG size, not realism.
        let shade = 1.0 + 0.03 * self.tone.at(x, y);
        col = col.map(|v| v * shade);

        for r in &self.roads {
            let d = (r.n.0 * x + r.n.1 * y - r.c).abs();
            let cover = (r.half_width + 0.5 - d).clamp(0.0, 1.0) as f32;
            if cover > 0.0 {
                blend(&mut col, r.rgb, cover);
            }
        }
        col
    }
}

fn mix_down(h: u64) -> u64 {
    h.rotate_left(29) ^ 0x5851_F42D_4C95_7F2D
}

fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn blend(col: &mut [f32; 3], to: [f32; 3], t: f32) {
    for (c, v) in col.iter_mut().zip(to) {
        *c += t * (v - *c);
    }
}

/// Fills the canvas with terrain, laid out on the pinhole image of camera `k`:
/// through a distorting lens each pixel shows the terrain at its undistorted
/// pixel, so the ground is bent as the lens bends the markers.
pub(super) fn paint(canvas: &mut Canvas, seed: u64, k: &Intrinsics) {
    let (w, h) = (canvas.width, canvas.height);
    if w == 0 || h == 0 {
        return;
    }
    let t = Terrain::new(w, h, seed);
    let plain = k.distortion().is_none();
    for_each_row(&mut canvas.data, w * 3, |y, row| {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let (x, y) = (x as f64, y as f64);
            let [u, v] = if plain {
                [x, y]
            } else {
                // Where the model cannot be inverted (beyond a fisheye's 90°)
                // the pixel keeps its own position: background only.
                k.undistort_pixel([x, y]).unwrap_or([x, y])
            };
            px.copy_from_slice(&t.colour(u, v));
        }
    });
}
