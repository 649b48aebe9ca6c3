//! Borrowed views of camera frames, validated once at construction.

// Bounds: `width × bpp` is at most 2^14·4 and `y × stride` is checked against the buffer
// length at construction (`checked_mul`).
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use crate::camera::MAX_SIDE;
use crate::error::{Error, Result};

/// How the bytes of a packed frame hold a pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PixelFormat {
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
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
        }
    }
    /// Byte offsets of red, green and blue within a pixel.
    pub(crate) fn rgb_offsets(self) -> [usize; 3] {
        match self {
            Self::Rgb8 | Self::Rgba8 => [0, 1, 2],
            Self::Bgr8 | Self::Bgra8 => [2, 1, 0],
        }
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
        if width == 0 || height == 0 {
            return Err(Error::ZeroSize { width, height });
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(Error::FrameTooLarge {
                width,
                height,
                max: MAX_SIDE,
            });
        }
        // Both products fit: sides are at most 2^14 and pixels at most 4 bytes.
        let min = width as usize * format.bytes_per_pixel();
        if stride < min {
            return Err(Error::StrideTooSmall {
                plane: 0,
                stride,
                min,
            });
        }
        let needed = stride
            .checked_mul(height as usize)
            .ok_or(Error::BufferTooShort {
                plane: 0,
                len: data.len(),
                needed: usize::MAX,
            })?;
        if data.len() < needed {
            return Err(Error::BufferTooShort {
                plane: 0,
                len: data.len(),
                needed,
            });
        }
        Ok(Self {
            data,
            width,
            height,
            stride,
            format,
        })
    }

    /// A view of a tightly or loosely packed RGB8 frame.
    ///
    /// # Errors
    /// As [`Frame::new`].
    pub fn rgb8(data: &'a [u8], width: u32, height: u32, stride: usize) -> Result<Self> {
        Self::new(data, width, height, stride, PixelFormat::Rgb8)
    }

    /// A view of an [`image::RgbImage`].
    ///
    /// # Errors
    /// A zero or oversized side.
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

    /// The `width × bytes per pixel` bytes of row `y`; empty past the last row.
    pub(crate) fn row(&self, y: u32) -> &'a [u8] {
        let start = y as usize * self.stride;
        let len = self.width as usize * self.format.bytes_per_pixel();
        self.data.get(start..start + len).unwrap_or(&[])
    }

    /// The RGB value at (x, y), `None` outside the frame.
    pub fn rgb_at(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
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
}
