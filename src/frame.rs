//! Borrowed views of camera frames, validated once at construction.

// Bounds: `width × bpp` is at most 2^14·4 and `y × stride` is checked against the buffer
// length at construction (`checked_mul`).
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use crate::camera::check_side;
use crate::error::{Error, Result};

/// How a frame's bytes hold its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PixelFormat {
    /// Planar YUV 4:2:0: a Y plane and quarter-size U and V planes (the Pi camera
    /// stack's YUV420). Full-range BT.601 (JFIF / sYCC).
    I420,
    /// Semi-planar YUV 4:2:0: a Y plane and a quarter-size plane of interleaved
    /// U, V pairs. Full-range BT.601.
    Nv12,
    /// Packed YUV 4:2:2 (YUYV, YUY2): each pair of pixels is 4 bytes, Y0 U Y1 V,
    /// the two sharing one chroma sample (what UVC webcams send by default);
    /// an odd width's last pair holds one pixel and a Y1 that is not read.
    /// Full-range BT.601.
    Yuyv,
    /// 3 bytes a pixel: red, green, blue.
    Rgb8,
    /// 3 bytes a pixel: blue, green, red.
    Bgr8,
    /// 4 bytes a pixel: red, green, blue, alpha (ignored).
    Rgba8,
    /// 4 bytes a pixel: blue, green, red, alpha (ignored).
    Bgra8,
}

impl PixelFormat {
    /// Bytes per pixel of a packed format (1 for the Y plane of 4:2:0 ones, 2
    /// for YUYV, whose rows are whole pairs: see [`PixelFormat::row_bytes`]).
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
            Self::Yuyv => 2,
            Self::I420 | Self::Nv12 => 1,
        }
    }

    /// The bytes a row of `width` pixels takes (of the Y plane for 4:2:0): the
    /// smallest stride.
    pub fn row_bytes(self, width: u32) -> usize {
        match self {
            Self::Yuyv => 4 * width.div_ceil(2) as usize,
            _ => width as usize * self.bytes_per_pixel(),
        }
    }
    /// Byte offsets of red, green and blue within a pixel.
    pub(crate) fn rgb_offsets(self) -> [usize; 3] {
        match self {
            Self::Rgb8 | Self::Rgba8 | Self::I420 | Self::Nv12 | Self::Yuyv => [0, 1, 2],
            Self::Bgr8 | Self::Bgra8 => [2, 1, 0],
        }
    }

    /// Whether the format is YUV (converted to RGB row by row as it is read).
    pub fn is_yuv(self) -> bool {
        matches!(self, Self::I420 | Self::Nv12 | Self::Yuyv)
    }
}

/// A borrowed, validated view of one packed camera frame: every row of `width`
/// pixels lies inside the buffer, so the hot loops can take rows without checks
/// failing.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    data: &'a [u8],
    width: u32,
    height: u32,
    stride: usize,
    format: PixelFormat,
    /// Chroma planes of YUV formats (U and V; NV12 has both in `u`) and their
    /// stride; empty for packed formats.
    u: &'a [u8],
    v: &'a [u8],
    uv_stride: usize,
}

impl<'a> Frame<'a> {
    /// A frame whose pixels are all in `data` (packed RGB, YUYV): no chroma
    /// planes. The caller has checked the sizes.
    fn single_plane(
        data: &'a [u8],
        width: u32,
        height: u32,
        stride: usize,
        format: PixelFormat,
    ) -> Self {
        Self {
            data,
            width,
            height,
            stride,
            format,
            u: &[],
            v: &[],
            uv_stride: 0,
        }
    }
}

/// One plane's stride and length check.
fn check_plane(
    plane: usize,
    data: &[u8],
    min_stride: usize,
    stride: usize,
    rows: usize,
) -> Result<()> {
    if stride < min_stride {
        return Err(Error::StrideTooSmall {
            plane,
            stride,
            min: min_stride,
        });
    }
    let needed = stride.checked_mul(rows).ok_or(Error::BufferTooShort {
        plane,
        len: data.len(),
        needed: usize::MAX,
    })?;
    if data.len() < needed {
        return Err(Error::BufferTooShort {
            plane,
            len: data.len(),
            needed,
        });
    }
    Ok(())
}

/// Full-range BT.601 YUV to RGB in 16.16 fixed point, rounded and clamped.
#[inline]
fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let (y, u, v) = (i32::from(y) << 16, i32::from(u) - 128, i32::from(v) - 128);
    let c = |x: i32| ((x + (1 << 15)) >> 16).clamp(0, 255) as u8;
    // 1.402, 0.344136, 0.714136, 1.772 in 1/65536.
    [
        c(y + 91_881 * v),
        c(y - 22_554 * u - 46_802 * v),
        c(y + 116_130 * u),
    ]
}

/// One row of a 4:2:0 frame's chroma, a U, V sample a pair of pixels: I420's
/// two planes' rows, or NV12's row of interleaved pairs.
#[derive(Debug, Clone, Copy)]
enum ChromaRow<'a> {
    Planar(&'a [u8], &'a [u8]),
    Paired(&'a [[u8; 2]]),
}

impl ChromaRow<'_> {
    /// The sample of pair `k` (pixels 2k and 2k + 1).
    #[inline]
    fn pair(&self, k: usize) -> Option<(u8, u8)> {
        match *self {
            Self::Planar(u, v) => Some((*u.get(k)?, *v.get(k)?)),
            Self::Paired(uv) => uv.get(k).map(|&[u, v]| (u, v)),
        }
    }
}

/// A 4:2:0 luma row to RGB8 into `out`, each pair of pixels with the next
/// chroma sample.
#[inline]
fn convert_420<'c>(luma: &[u8], chroma: impl Iterator<Item = (&'c u8, &'c u8)>, out: &mut Vec<u8>) {
    for (ys, (&u, &v)) in luma.chunks(2).zip(chroma) {
        for &l in ys {
            out.extend_from_slice(&yuv_to_rgb(l, u, v));
        }
    }
}

/// Writes `out` from packed pixels `px` by `rgb`, in order; black past the
/// row's end (the rest of `out`), as [`Frame::rgb_span`] documents.
#[inline]
fn fill_span<const BPP: usize>(
    out: &mut [[u8; 3]],
    px: &[[u8; BPP]],
    rgb: impl Fn(&[u8; BPP]) -> [u8; 3],
) {
    for (o, p) in out.iter_mut().zip(px) {
        *o = rgb(p);
    }
    // `None`: the row reaches past `out`'s end.
    if let Some(past) = out.get_mut(px.len()..) {
        past.fill([0; 3]);
    }
}

impl<'a> Frame<'a> {
    /// A view of a packed frame with rows `stride` bytes apart.
    ///
    /// # Errors
    /// A zero or oversized side, a stride smaller than `width × bytes per pixel`, or
    /// a buffer shorter than `stride × height`.
    pub fn new(
        data: &'a [u8],
        width: u32,
        height: u32,
        stride: usize,
        format: PixelFormat,
    ) -> Result<Self> {
        check_side(width, height)?;
        // The product fits: sides are at most 2^14 and pixels at most 4 bytes.
        check_plane(
            0,
            data,
            width as usize * format.bytes_per_pixel(),
            stride,
            height as usize,
        )?;
        if format.is_yuv() {
            return Err(Error::InvalidParameter {
                field: "format",
                value: 0.0,
                expected:
                    "a packed RGB format; use Frame::i420, Frame::nv12 or Frame::yuyv for YUV",
            });
        }
        Ok(Self::single_plane(data, width, height, stride, format))
    }

    /// A view of a planar YUV 4:2:0 (I420) frame: Y plane with rows `y_stride`
    /// apart, U and V planes of ⌈w/2⌉ × ⌈h/2⌉ with rows `uv_stride` apart.
    ///
    /// # Errors
    /// A zero or oversized side, a stride too small for its plane (plane 0 Y,
    /// 1 U, 2 V), or a plane shorter than stride × rows.
    pub fn i420(
        y: &'a [u8],
        y_stride: usize,
        u: &'a [u8],
        v: &'a [u8],
        uv_stride: usize,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        check_side(width, height)?;
        let (cw, ch) = (width.div_ceil(2) as usize, height.div_ceil(2) as usize);
        check_plane(0, y, width as usize, y_stride, height as usize)?;
        check_plane(1, u, cw, uv_stride, ch)?;
        check_plane(2, v, cw, uv_stride, ch)?;
        Ok(Self {
            data: y,
            width,
            height,
            stride: y_stride,
            format: PixelFormat::I420,
            u,
            v,
            uv_stride,
        })
    }

    /// A view of a semi-planar YUV 4:2:0 (NV12) frame: Y plane with rows
    /// `y_stride` apart, interleaved U, V plane of ⌈h/2⌉ rows of ⌈w/2⌉ pairs,
    /// `uv_stride` apart.
    ///
    /// # Errors
    /// As [`Frame::i420`] (plane 1 is the UV plane).
    pub fn nv12(
        y: &'a [u8],
        y_stride: usize,
        uv: &'a [u8],
        uv_stride: usize,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        check_side(width, height)?;
        let (cw, ch) = (width.div_ceil(2) as usize, height.div_ceil(2) as usize);
        check_plane(0, y, width as usize, y_stride, height as usize)?;
        check_plane(1, uv, 2 * cw, uv_stride, ch)?;
        Ok(Self {
            data: y,
            width,
            height,
            stride: y_stride,
            format: PixelFormat::Nv12,
            u: uv,
            v: &[],
            uv_stride,
        })
    }

    /// A view of a packed YUV 4:2:2 (YUYV) frame: rows of ⌈w/2⌉ pairs of pixels,
    /// 4 bytes each (Y0 U Y1 V), `stride` bytes apart.
    ///
    /// # Errors
    /// A zero or oversized side, a stride smaller than 4·⌈w/2⌉, or a buffer
    /// shorter than `stride × height`.
    pub fn yuyv(data: &'a [u8], stride: usize, width: u32, height: u32) -> Result<Self> {
        check_side(width, height)?;
        let format = PixelFormat::Yuyv;
        check_plane(0, data, format.row_bytes(width), stride, height as usize)?;
        Ok(Self::single_plane(data, width, height, stride, format))
    }

    /// Row `y` as packed bytes: packed formats return their row as it is; YUV rows
    /// are converted to RGB8 into `scratch` (one row at a time, never the frame).
    pub(crate) fn row_packed<'s>(&'s self, y: u32, scratch: &'s mut Vec<u8>) -> &'s [u8] {
        if !self.format.is_yuv() {
            return self.row(y);
        }
        scratch.clear();
        let w = self.width as usize;
        if self.format == PixelFormat::Yuyv {
            // Y0 U Y1 V: both pixels of a pair take its one chroma sample, as the
            // 4:2:0 formats' pairs do below; an odd width's last Y1 is padding.
            // The row is ⌈w/2⌉ whole pairs.
            for (k, &[y0, u, y1, v]) in self.row(y).as_chunks::<4>().0.iter().enumerate() {
                scratch.extend_from_slice(&yuv_to_rgb(y0, u, v));
                if 2 * k + 1 < w {
                    scratch.extend_from_slice(&yuv_to_rgb(y1, u, v));
                }
            }
            return scratch;
        }
        let luma = self.row(y);
        // Two pixels share a chroma sample: convert in pairs (the chroma row has
        // one sample a pair, ⌈w/2⌉).
        match self.chroma_row(y) {
            ChromaRow::Planar(u, v) => convert_420(luma, u.iter().zip(v), scratch),
            ChromaRow::Paired(uv) => {
                convert_420(luma, uv.iter().map(|[u, v]| (u, v)), scratch);
            }
        }
        scratch
    }

    /// The chroma samples of row `y` of a 4:2:0 frame (I420 or NV12), one a
    /// pair of pixels: each 2×2 block of pixels shares one. Empty past the last
    /// row (the constructors' plane checks rule out a shorter plane).
    fn chroma_row(&self, y: u32) -> ChromaRow<'a> {
        let cw = self.width.div_ceil(2) as usize;
        let row = (y / 2) as usize * self.uv_stride;
        let got = match self.format {
            PixelFormat::Nv12 => self
                .u
                .get(row..row + 2 * cw)
                .map(|uv| ChromaRow::Paired(uv.as_chunks().0)),
            _ => (self.u.get(row..row + cw))
                .zip(self.v.get(row..row + cw))
                .map(|(u, v)| ChromaRow::Planar(u, v)),
        };
        let Some(chroma) = got else {
            debug_assert!(y >= self.height, "chroma of row {y} past its plane");
            return ChromaRow::Planar(&[], &[]);
        };
        chroma
    }

    /// Pixels `cols` of row `y` as packed bytes, as [`Frame::row_packed`] gives
    /// them (columns past the frame's edge are left out). YUV rows convert only
    /// those pixels: a window's rows do not pay for the whole width.
    pub(crate) fn row_packed_cols<'s>(
        &'s self,
        y: u32,
        cols: core::ops::Range<u32>,
        scratch: &'s mut Vec<u8>,
    ) -> &'s [u8] {
        let end = cols.end.min(self.width) as usize;
        let start = (cols.start as usize).min(end);
        let row = self.row(y);
        if !self.format.is_yuv() {
            let bpp = self.format.bytes_per_pixel();
            // A row holds `width` pixels, and none past the last row.
            let Some(px) = row.get(start * bpp..end * bpp) else {
                debug_assert!(row.is_empty(), "columns {start}..{end} of row {y}");
                return &[];
            };
            return px;
        }
        if start == 0 && end == self.width as usize {
            return self.row_packed(y, scratch);
        }
        scratch.clear();
        if self.format == PixelFormat::Yuyv {
            // Y0 U Y1 V, as in `row_packed`: pixel x is in pair x / 2, and the
            // row holds ⌈w/2⌉ pairs.
            let pairs = row.as_chunks::<4>().0;
            for x in start..end {
                let Some(&[y0, u, y1, v]) = pairs.get(x / 2) else {
                    debug_assert!(row.is_empty(), "pixel {x} of row {y}");
                    break;
                };
                let l = if x % 2 == 0 { y0 } else { y1 };
                scratch.extend_from_slice(&yuv_to_rgb(l, u, v));
            }
            return scratch;
        }
        // The Y row holds `width` bytes (none past the last row) and the chroma
        // row a sample a pair.
        let Some(luma) = row.get(start..end) else {
            debug_assert!(row.is_empty(), "columns {start}..{end} of row {y}");
            return scratch;
        };
        let chroma = self.chroma_row(y);
        for (x, &l) in (start..end).zip(luma) {
            let Some((u, v)) = chroma.pair(x / 2) else {
                debug_assert!(false, "chroma of pixel {x} of row {y}");
                break;
            };
            scratch.extend_from_slice(&yuv_to_rgb(l, u, v));
        }
        scratch
    }

    /// A view of a tightly or loosely packed RGB8 frame.
    ///
    /// # Errors
    /// As [`Frame::new`].
    pub fn rgb8(data: &'a [u8], width: u32, height: u32, stride: usize) -> Result<Self> {
        Self::new(data, width, height, stride, PixelFormat::Rgb8)
    }

    /// A view of an [`image::RgbImage`] (feature `image`).
    ///
    /// # Errors
    /// A zero or oversized side.
    #[cfg(feature = "image")]
    pub fn from_rgb_image(img: &'a image::RgbImage) -> Result<Self> {
        let (w, h) = img.dimensions();
        Self::rgb8(img.as_raw(), w, h, w as usize * 3)
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Bytes from one row to the next.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// The pixel layout.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The [`PixelFormat::row_bytes`] of row `y` (the Y row of YUV frames);
    /// empty past the last row.
    pub(crate) fn row(&self, y: u32) -> &'a [u8] {
        // Past the last row there are no pixels: that answer is the contract.
        if y >= self.height {
            return &[];
        }
        let start = y as usize * self.stride;
        let len = self.format.row_bytes(self.width);
        // The constructor checked `stride >= len` and `stride × height` against
        // the buffer's length.
        let Some(row) = self.data.get(start..start + len) else {
            debug_assert!(false, "row {y} past the checked buffer");
            return &[];
        };
        row
    }

    /// Calls `f` with the colours of pixels `x0 .. x0 + len` of row `y`, in order,
    /// a piece of at most 64 at a time (as [`Frame::rgb_span`] reads them), so that
    /// a span of any length is read without a buffer of its size.
    pub(crate) fn for_rgb_pieces(
        &self,
        y: u32,
        x0: u32,
        len: usize,
        mut f: impl FnMut(&[[u8; 3]]),
    ) {
        let mut part = [[0u8; 3]; 64];
        let mut done = 0usize;
        while done < len {
            let n = (len - done).min(part.len());
            // `n` is at most the buffer's length.
            let Some(piece) = part.get_mut(..n) else {
                debug_assert!(false, "piece of {n}");
                return;
            };
            // Saturating: a coordinate past the frame's edge reads black anyway.
            self.rgb_span(y, x0.saturating_add(done as u32), piece);
            f(piece);
            done += n;
        }
    }

    /// The colours of pixels `x0 .. x0 + out.len()` of row `y`, in r, g, b order
    /// (black past the frame's edge): packed rows are sliced once rather than
    /// looked up pixel by pixel.
    pub(crate) fn rgb_span(&self, y: u32, x0: u32, out: &mut [[u8; 3]]) {
        let row = self.row(y);
        // The row's pixels from `x0` on: none when `x0` is past its end.
        let from = |bpp: usize| row.get(x0 as usize * bpp..).unwrap_or(&[]);
        match self.format {
            PixelFormat::Rgb8 => fill_span(out, from(3).as_chunks().0, |&[r, g, b]| [r, g, b]),
            PixelFormat::Bgr8 => fill_span(out, from(3).as_chunks().0, |&[b, g, r]| [r, g, b]),
            PixelFormat::Rgba8 => {
                fill_span(out, from(4).as_chunks().0, |&[r, g, b, _]| [r, g, b]);
            }
            PixelFormat::Bgra8 => {
                fill_span(out, from(4).as_chunks().0, |&[b, g, r, _]| [r, g, b]);
            }
            PixelFormat::I420 | PixelFormat::Nv12 | PixelFormat::Yuyv => {
                for (i, o) in out.iter_mut().enumerate() {
                    // `None` only outside the frame: black there, as documented.
                    *o = self.rgb_at(x0 + i as u32, y).unwrap_or([0; 3]);
                }
            }
        }
    }

    /// The RGB value at (x, y), `None` outside the frame.
    pub fn rgb_at(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        if self.format == PixelFormat::Yuyv {
            let pair = y as usize * self.stride + 4 * (x / 2) as usize;
            let luma = *self.data.get(pair + 2 * (x % 2) as usize)?;
            let (u, v) = (*self.data.get(pair + 1)?, *self.data.get(pair + 3)?);
            return Some(yuv_to_rgb(luma, u, v));
        }
        if self.format.is_yuv() {
            let luma = *self.data.get(y as usize * self.stride + x as usize)?;
            let (cx, cy) = ((x / 2) as usize, (y / 2) as usize);
            let (u, v) = match self.format {
                PixelFormat::Nv12 => {
                    let i = cy * self.uv_stride + 2 * cx;
                    (*self.u.get(i)?, *self.u.get(i + 1)?)
                }
                _ => {
                    let i = cy * self.uv_stride + cx;
                    (*self.u.get(i)?, *self.v.get(i)?)
                }
            };
            return Some(yuv_to_rgb(luma, u, v));
        }
        let bpp = self.format.bytes_per_pixel();
        let [ro, go, bo] = self.format.rgb_offsets();
        let row = self.row(y);
        let p = row.get(x as usize * bpp..x as usize * bpp + bpp)?;
        Some([*p.get(ro)?, *p.get(go)?, *p.get(bo)?])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validates() {
        let buf = vec![0u8; 30];
        assert!(Frame::rgb8(&buf, 5, 2, 15).is_ok());
        assert_eq!(
            Frame::rgb8(&buf, 0, 2, 15).unwrap_err(),
            Error::ZeroSize {
                width: 0,
                height: 2
            }
        );
        assert_eq!(
            Frame::rgb8(&buf, 5, 2, 14).unwrap_err(),
            Error::StrideTooSmall {
                plane: 0,
                stride: 14,
                min: 15
            }
        );
        assert_eq!(
            Frame::rgb8(&buf, 5, 3, 15).unwrap_err(),
            Error::BufferTooShort {
                plane: 0,
                len: 30,
                needed: 45
            }
        );
        assert!(matches!(
            Frame::rgb8(&buf, 5, 2, usize::MAX),
            Err(Error::BufferTooShort { .. })
        ));
    }

    #[test]
    fn formats_read_the_same_pixel() {
        let rgb = [10u8, 20, 30];
        let f = Frame::new(&rgb, 1, 1, 3, PixelFormat::Rgb8).unwrap();
        assert_eq!(f.rgb_at(0, 0), Some([10, 20, 30]));
        let bgra = [30u8, 20, 10, 255];
        let f = Frame::new(&bgra, 1, 1, 4, PixelFormat::Bgra8).unwrap();
        assert_eq!(f.rgb_at(0, 0), Some([10, 20, 30]));
        assert_eq!(f.rgb_at(1, 0), None);
    }

    #[test]
    fn window_columns_convert_as_the_whole_row() {
        // Odd width and odd window edges, so that windows start and end inside
        // a chroma pair; every format, every row.
        let (w, h) = (13u32, 5u32);
        let bytes = |n: usize, salt: usize| -> Vec<u8> {
            (0..n).map(|i| ((i * 37 + salt * 11) % 251) as u8).collect()
        };
        let (cw, ch) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
        let y = bytes(w as usize * h as usize, 1);
        let (u, v) = (bytes(cw * ch, 2), bytes(cw * ch, 3));
        let uv = bytes(2 * cw * ch, 4);
        let yuyv = bytes(4 * cw * h as usize, 5);
        let rgb = bytes(3 * w as usize * h as usize, 6);
        let frames = [
            Frame::i420(&y, w as usize, &u, &v, cw, w, h).unwrap(),
            Frame::nv12(&y, w as usize, &uv, 2 * cw, w, h).unwrap(),
            Frame::yuyv(&yuyv, 4 * cw, w, h).unwrap(),
            Frame::rgb8(&rgb, w, h, 3 * w as usize).unwrap(),
        ];
        let bpp = |f: &Frame| {
            if f.format().is_yuv() {
                3
            } else {
                f.format().bytes_per_pixel()
            }
        };
        for f in &frames {
            for row in 0..h {
                let mut scratch = Vec::new();
                let whole = f.row_packed(row, &mut scratch).to_vec();
                for (a, b) in [(0, w), (1, 4), (2, 9), (3, 3), (5, 13), (12, 20), (0, 1)] {
                    let mut s = Vec::new();
                    let part = f.row_packed_cols(row, a..b, &mut s);
                    let b = b.min(w);
                    let n = bpp(f);
                    assert_eq!(
                        part,
                        &whole[a as usize * n..b as usize * n],
                        "{:?} row {row} cols {a}..{b}",
                        f.format()
                    );
                }
            }
        }
    }

    #[test]
    fn yuyv_pairs_share_chroma() {
        // Three pixels: one whole pair and half of another (its Y1 is padding).
        let (u, v) = (90u8, 200u8);
        let row = [10u8, u, 20, v, 30, 128, 99, 128];
        let f = Frame::yuyv(&row, 8, 3, 1).unwrap();
        assert_eq!(f.rgb_at(0, 0), Some(yuv_to_rgb(10, u, v)));
        assert_eq!(f.rgb_at(1, 0), Some(yuv_to_rgb(20, u, v)));
        assert_eq!(f.rgb_at(2, 0), Some(yuv_to_rgb(30, 128, 128)));
        assert_eq!(f.rgb_at(3, 0), None);
        let mut scratch = Vec::new();
        let packed = f.row_packed(0, &mut scratch).to_vec();
        let at: Vec<u8> = (0..3).flat_map(|x| f.rgb_at(x, 0).unwrap()).collect();
        assert_eq!(packed, at);
        assert_eq!(
            Frame::yuyv(&row, 7, 3, 1).unwrap_err(),
            Error::StrideTooSmall {
                plane: 0,
                stride: 7,
                min: 8
            }
        );
        assert!(matches!(
            Frame::yuyv(&row, 8, 3, 2),
            Err(Error::BufferTooShort { .. })
        ));
        assert!(Frame::new(&row, 3, 1, 8, PixelFormat::Yuyv).is_err());
    }
}
