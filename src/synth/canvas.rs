//! The working canvas (interleaved RGB in f32) and its whole-image filters.

use image::RgbImage;

use super::coverage::{for_each_coverage, Pt};
use super::rng::{hash2, Stream};
use crate::error::{Error, Result};

/// Calls `f(y, row)` for every `row_len`-long row of `data`: rows in parallel with
/// the `rayon` feature, in order without it. Every row is computed from its own
/// inputs alone, so the result does not depend on which.
pub(super) fn for_each_row(data: &mut [f32], row_len: usize, f: impl Fn(usize, &mut [f32]) + Sync) {
    if row_len == 0 {
        return;
    }
    #[cfg(feature = "rayon")]
    {
        use rayon::prelude::*;
        data.par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(y, row)| f(y, row));
    }
    #[cfg(not(feature = "rayon"))]
    data.chunks_mut(row_len)
        .enumerate()
        .for_each(|(y, row)| f(y, row));
}

/// Interleaved RGB in f32, 0-255 scale.
pub(super) struct Canvas {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) data: Vec<f32>,
}

impl Canvas {
    pub(super) fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width.saturating_mul(height).saturating_mul(3)],
        }
    }

    pub(super) fn fill(&mut self, rgb: [f32; 3]) {
        for px in self.data.chunks_exact_mut(3) {
            px.copy_from_slice(&rgb);
        }
    }

    /// Composites a convex polygon with its coverage as opacity.
    pub(super) fn paint_polygon(&mut self, poly: &[Pt], rgb: [f32; 3]) {
        let (w, h) = (self.width, self.height);
        let data = &mut self.data;
        for_each_coverage(poly, w, h, |u, v, cov| {
            let i = (v * w + u) * 3;
            if let Some(px) = data.get_mut(i..i + 3) {
                let c = cov as f32;
                for (p, m) in px.iter_mut().zip(rgb) {
                    *p += c * (m - *p);
                }
            }
        });
    }

    pub(super) fn gain_and_noise(&mut self, gain: f64, sigma: f64, seed: u64) {
        let (g, row_len) = (gain as f32, self.width * 3);
        if row_len == 0 {
            return;
        }
        for_each_row(&mut self.data, row_len, |y, row| {
            // One stream per row keeps the result independent of thread count.
            let mut rng = Stream::new(hash2(seed, y as i64, 0x6e6f697365));
            for p in row.iter_mut() {
                *p *= g;
                if sigma > 0.0 {
                    *p += (sigma * rng.normal()) as f32;
                }
            }
        });
    }

    pub(super) fn quantise(&self) -> Result<RgbImage> {
        let bytes: Vec<u8> = self
            .data
            .iter()
            .map(|&x| x.round().clamp(0.0, 255.0) as u8)
            .collect();
        let (w, h) = (self.width as u32, self.height as u32);
        RgbImage::from_raw(w, h, bytes).ok_or(Error::ZeroSize {
            width: w,
            height: h,
        })
    }

    /// Bilinear sample of channel `c` at (x, y), clamped to the frame.
    fn bilinear(&self, x: f64, y: f64, c: usize) -> f32 {
        let (wf, hf) = ((self.width - 1) as f64, (self.height - 1) as f64);
        let (x, y) = (x.clamp(0.0, wf), y.clamp(0.0, hf));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let at = |xx: usize, yy: usize| {
            self.data
                .get((yy * self.width + xx) * 3 + c)
                .copied()
                .unwrap_or(0.0)
        };
        let top = at(x0, y0) + fx * (at(x1, y0) - at(x0, y0));
        let bot = at(x0, y1) + fx * (at(x1, y1) - at(x0, y1));
        top + fy * (bot - top)
    }
}

/// Box blur along a segment of `length` px centred on each pixel, sampled at 4
/// points per pixel of length with bilinear interpolation (sub-pixel lengths
/// included), clamping at the border.
pub(super) fn motion_blur(src: &Canvas, length: f64, angle_deg: f64) -> Canvas {
    if length.is_nan() || length <= 0.0 || src.width == 0 || src.height == 0 {
        return Canvas {
            width: src.width,
            height: src.height,
            data: src.data.clone(),
        };
    }
    let n = ((4.0 * length).ceil() as usize).max(1);
    let (s, c) = angle_deg.to_radians().sin_cos();
    let offsets: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let t = -length / 2.0 + (k as f64 + 0.5) * length / n as f64;
            (t * c, t * s)
        })
        .collect();
    let inv = 1.0 / n as f32;
    let mut out = Canvas::new(src.width, src.height);
    let w = src.width;
    for_each_row(&mut out.data, w * 3, |y, row| {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            for (ch, p) in px.iter_mut().enumerate() {
                let sum: f32 = offsets
                    .iter()
                    .map(|&(dx, dy)| src.bilinear(x as f64 + dx, y as f64 + dy, ch))
                    .sum();
                *p = sum * inv;
            }
        }
    });
    out
}

/// Separable Gaussian blur, kernel radius ⌈3σ⌉, clamping at the border.
pub(super) fn gaussian_blur(src: &Canvas, sigma: f64) -> Canvas {
    let (w, h) = (src.width, src.height);
    if w == 0 || h == 0 {
        return Canvas {
            width: w,
            height: h,
            data: src.data.clone(),
        };
    }
    let r = (3.0 * sigma).ceil().max(1.0) as usize;
    let mut kernel: Vec<f32> = (0..=2 * r)
        .map(|i| {
            let d = i as f64 - r as f64;
            (-d * d / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let total: f32 = kernel.iter().sum();
    for k in &mut kernel {
        *k /= total;
    }
    let row_len = w * 3;
    let mut tmp = Canvas::new(w, h);
    for_each_row(&mut tmp.data, row_len, |y, dst| {
        let srow = src.data.get(y * row_len..(y + 1) * row_len).unwrap_or(&[]);
        for x in 0..w {
            for ch in 0..3 {
                let mut acc = 0.0;
                for (i, &kv) in kernel.iter().enumerate() {
                    let xi = (x + i).saturating_sub(r).min(w - 1);
                    acc += kv * srow.get(xi * 3 + ch).copied().unwrap_or(0.0);
                }
                if let Some(d) = dst.get_mut(x * 3 + ch) {
                    *d = acc;
                }
            }
        }
    });
    let mut out = Canvas::new(w, h);
    for_each_row(&mut out.data, row_len, |y, dst| {
        for (i, &kv) in kernel.iter().enumerate() {
            let yi = (y + i).saturating_sub(r).min(h - 1);
            if let Some(srow) = tmp.data.get(yi * row_len..(yi + 1) * row_len) {
                for (d, s) in dst.iter_mut().zip(srow) {
                    *d += kv * s;
                }
            }
        }
    });
    out
}

pub(super) fn jpeg_round_trip(image: &RgbImage, quality: u8) -> Result<RgbImage> {
    let bad = |_| Error::InvalidParameter {
        field: "jpeg_quality",
        value: f64::from(quality),
        expected: "a quality at which the frame encodes and decodes as JPEG",
    };
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .encode_image(image)
        .map_err(bad)?;
    Ok(
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
            .map_err(bad)?
            .to_rgb8(),
    )
}
