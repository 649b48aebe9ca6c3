//! Reading an image file into an RGB frame buffer, with a truncated file an error.
//!
//! Decoders differ on data that ends early: the PNG decoder refuses a file cut
//! inside its image data, while the JPEG decoder returns the rows it got and
//! fills the rest, so that a frame cut in half by a camera or a log would be
//! searched as if whole and reported "not found". Both formats mark their end
//! (JPEG with the end-of-image marker, PNG with the IEND chunk), so a file is
//! walked to that mark before it is decoded.

// Bounds: Offsets advance through a byte slice, each step checked against its
// length with `get`, and segment lengths are at most 2^16 (JPEG) or 2^31 (PNG).
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]

use std::io::Cursor;
use std::path::Path;

use image::{ImageFormat, ImageReader, Limits, RgbImage};

use crate::camera::MAX_SIDE;
use crate::error::{Error, Result};

/// Largest image file read, bytes. A frame of [`MAX_SIDE`]² pixels is 805 MB as
/// raw RGB and far less compressed; a larger file is not a camera frame, and
/// reading it whole would be an unbounded allocation.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Reads a PNG or JPEG file (format from its content) as 8-bit RGB.
///
/// # Errors
/// [`Error::Image`] for an unreadable or oversized file, an unknown format, a
/// file whose data ends before the format's end mark (JPEG end-of-image marker,
/// PNG IEND chunk), a side beyond [`MAX_SIDE`], or a decoding failure.
pub fn open_rgb8(path: &Path) -> Result<RgbImage> {
    let fail = |message: String| Error::Image { message };
    let len = std::fs::metadata(path)
        .map_err(|e| fail(e.to_string()))?
        .len();
    if len > MAX_FILE_BYTES {
        return Err(fail(format!(
            "file of {len} bytes exceeds the limit of {MAX_FILE_BYTES}"
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    decode_rgb8(&bytes)
}

/// Decodes PNG or JPEG bytes (format from the content) as 8-bit RGB; see
/// [`open_rgb8`].
///
/// # Errors
/// As [`open_rgb8`], but for the file.
pub fn decode_rgb8(bytes: &[u8]) -> Result<RgbImage> {
    let fail = |message: String| Error::Image { message };
    let mut reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| fail(e.to_string()))?;
    match reader.format() {
        Some(ImageFormat::Jpeg) => jpeg_complete(bytes)?,
        Some(ImageFormat::Png) => png_complete(bytes)?,
        Some(other) => {
            return Err(fail(format!(
                "unsupported image format {other:?} (PNG and JPEG are read)"
            )))
        }
        None => return Err(fail("not a PNG or JPEG image".to_string())),
    }
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    reader.limits(limits);
    reader
        .decode()
        .map(|img| img.to_rgb8())
        .map_err(|e| fail(e.to_string()))
}

fn truncated(what: &str) -> Error {
    Error::Image {
        message: format!("image data ends early: {what}"),
    }
}

/// Checks that JPEG data reaches its end-of-image marker (ITU-T T.81, B.1.1).
///
/// Walks the marker segments by their lengths and each entropy-coded scan to the
/// marker that ends it, so an EOI inside an embedded thumbnail (an APP1 segment)
/// or a stray 0xFFD9 in a segment does not count. Bytes after the EOI are allowed.
fn jpeg_complete(b: &[u8]) -> Result<()> {
    const EOI: &str = "JPEG has no end-of-image marker";
    if b.get(..2) != Some(&[0xFF, 0xD8]) {
        return Err(truncated(EOI));
    }
    let mut i = 2;
    loop {
        // A marker: 0xFF, any fill 0xFF bytes, then the code.
        if b.get(i) != Some(&0xFF) {
            return Err(truncated(EOI));
        }
        while b.get(i) == Some(&0xFF) {
            i += 1;
        }
        let Some(&code) = b.get(i) else {
            return Err(truncated(EOI));
        };
        i += 1;
        match code {
            0xD9 => return Ok(()),
            // Markers without a segment: TEM, RSTn (and SOI, repeated).
            0x01 | 0xD0..=0xD8 => continue,
            _ => {}
        }
        let (Some(&hi), Some(&lo)) = (b.get(i), b.get(i + 1)) else {
            return Err(truncated(EOI));
        };
        // The length counts its own two bytes.
        let seg = usize::from(u16::from_be_bytes([hi, lo]));
        if seg < 2 || i + seg > b.len() {
            return Err(truncated(EOI));
        }
        i += seg;
        if code == 0xDA {
            // Entropy-coded data after a start-of-scan header runs to the next
            // marker other than a stuffed 0xFF00 or a restart marker.
            loop {
                match (b.get(i), b.get(i + 1)) {
                    (Some(0xFF), Some(0x00 | 0xD0..=0xD7)) => i += 2,
                    (Some(0xFF), Some(_)) => break,
                    (Some(_), _) => i += 1,
                    (None, _) => return Err(truncated(EOI)),
                }
            }
        }
    }
}

/// Checks that PNG data reaches its IEND chunk (PNG specification, 5.3, 11.2.5),
/// walking the chunks by their lengths.
fn png_complete(b: &[u8]) -> Result<()> {
    const IEND: &str = "PNG has no IEND chunk";
    const SIGNATURE: usize = 8;
    // Length, type, then data and a CRC.
    const HEAD: usize = 8;
    const CRC: usize = 4;
    let mut i = SIGNATURE;
    loop {
        let Some(&[l0, l1, l2, l3, ref kind @ ..]) = b.get(i..i + HEAD) else {
            return Err(truncated(IEND));
        };
        let len = u32::from_be_bytes([l0, l1, l2, l3]);
        let end = i + HEAD + len as usize + CRC;
        if end > b.len() {
            return Err(truncated(IEND));
        }
        if kind == b"IEND" {
            return Ok(());
        }
        i = end;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::codecs::jpeg::JpegEncoder;
    use image::codecs::png::PngEncoder;
    use image::ImageEncoder;

    fn gradient() -> RgbImage {
        RgbImage::from_fn(40, 30, |x, y| {
            image::Rgb([(x * 6) as u8, (y * 8) as u8, 90])
        })
    }

    fn png() -> Vec<u8> {
        let img = gradient();
        let mut out = Vec::new();
        PngEncoder::new(&mut out)
            .write_image(img.as_raw(), 40, 30, image::ExtendedColorType::Rgb8)
            .unwrap();
        out
    }

    fn jpeg() -> Vec<u8> {
        let img = gradient();
        let mut out = Vec::new();
        JpegEncoder::new_with_quality(&mut out, 90)
            .write_image(img.as_raw(), 40, 30, image::ExtendedColorType::Rgb8)
            .unwrap();
        out
    }

    fn is_truncated(r: Result<RgbImage>) -> bool {
        matches!(r, Err(Error::Image { message }) if message.contains("ends early"))
    }

    #[test]
    fn whole_files_decode() {
        for bytes in [png(), jpeg()] {
            let img = decode_rgb8(&bytes).unwrap();
            assert_eq!(img.dimensions(), (40, 30));
        }
        // Trailing bytes after the end mark are tolerated.
        let mut j = jpeg();
        j.extend_from_slice(&[0u8; 16]);
        decode_rgb8(&j).unwrap();
    }

    #[test]
    fn every_cut_is_an_error() {
        for bytes in [png(), jpeg()] {
            // Cutting anywhere after the format is recognisable (a few bytes in)
            // leaves the end mark out.
            for cut in 8..bytes.len() {
                let r = decode_rgb8(&bytes[..cut]);
                assert!(r.is_err(), "cut at {cut} of {} decoded", bytes.len());
            }
            assert!(is_truncated(decode_rgb8(&bytes[..bytes.len() / 2])));
            assert!(is_truncated(decode_rgb8(&bytes[..bytes.len() - 1])));
        }
    }

    #[test]
    fn jpeg_without_eoi_is_truncated_though_it_would_decode() {
        let j = jpeg();
        let cut = &j[..j.len() - 2];
        // The decoder alone takes it: the check is what refuses it.
        assert!(image::load_from_memory_with_format(cut, ImageFormat::Jpeg).is_ok());
        assert!(is_truncated(decode_rgb8(cut)));
    }

    #[test]
    fn not_an_image() {
        assert!(matches!(
            decode_rgb8(b"plain text, no image here"),
            Err(Error::Image { .. })
        ));
        assert!(matches!(decode_rgb8(&[]), Err(Error::Image { .. })));
    }
}
