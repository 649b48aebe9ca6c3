//! Every frame format gives the detection RGB8 gives on the same scene.

use colormark::synth::{render, Background, SceneSpec};
use colormark::{Detector, DetectorConfig, Frame, Pattern, PixelFormat};

/// Packed formats hold the same bytes reordered: identical results.
/// YUV 4:2:0 halves the chroma resolution and rounds twice (RGB→YUV→RGB), which
/// moves the weighted marker centres by a few hundredths of a pixel; 0.1 px is
/// five times what was seen and a fifth of the core 0.5 px tolerance.
const YUV_TOLERANCE_PX: f64 = 0.1;

/// Full-range BT.601, the inverse of the crate's conversion.
fn rgb_to_yuv(p: [u8; 3]) -> (f64, f64, f64) {
    let (r, g, b) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    (y, 128.0 + (b - y) / 1.772, 128.0 + (r - y) / 1.402)
}

fn q(x: f64) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

#[test]
fn all_formats_detect_alike() {
    for k in 0..3u64 {
        let mut spec = SceneSpec::flight(
            10.0 + 4.0 * k as f64,
            [501.0 + 40.0 * k as f64, 301.0],
            20.0 * k as f64,
            10.0,
            0.0,
        )
        .unwrap();
        spec.background = Background::Terrain { seed: k };
        spec.noise_sigma = 2.0;
        let img = render(&spec).unwrap().image;
        let (w, h) = img.dimensions();
        let cfg = DetectorConfig::new(spec.intrinsics, Pattern::grid3x3(2.0, 4.0).unwrap());
        // Detect, then track on the same frame and pose: the window's rows
        // (for YUV, only the window's columns converted) must give the whole
        // frame's detection, in the window.
        let run = |f: &Frame| {
            let mut det = Detector::new(cfg.clone()).unwrap();
            let d = det.detect(f, &spec.pose).unwrap().expect("found");
            let t = det.track(f, &spec.pose).unwrap();
            assert!(det.window_hit(), "{:?}: track fell back", f.format());
            assert_eq!(t, Ok(d), "{:?}: the window's detection differs", f.format());
            d
        };
        let rgb = run(&Frame::from_rgb_image(&img).unwrap());

        // Packed variants with padded strides.
        let pad = 7usize;
        for (fmt, bpp, order) in [
            (PixelFormat::Bgr8, 3, [2usize, 1, 0, 9]),
            (PixelFormat::Rgba8, 4, [0, 1, 2, 3]),
            (PixelFormat::Bgra8, 4, [2, 1, 0, 3]),
        ] {
            let stride = w as usize * bpp + pad;
            let mut buf = vec![0u8; stride * h as usize];
            for (x, y, p) in img.enumerate_pixels() {
                let o = y as usize * stride + x as usize * bpp;
                for c in 0..3 {
                    buf[o + order[c]] = p.0[c];
                }
                if bpp == 4 {
                    buf[o + 3] = 255;
                }
            }
            let d = run(&Frame::new(&buf, w, h, stride, fmt).unwrap());
            assert_eq!(d, rgb, "{fmt:?}");
        }

        // YUV 4:2:0: average chroma over each 2×2 block.
        let (cw, ch) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
        let ys = w as usize + 5;
        let cs = cw + 3;
        let mut yp = vec![0u8; ys * h as usize];
        let mut up = vec![0u8; cs * ch];
        let mut vp = vec![0u8; cs * ch];
        let mut uv = vec![0u8; (2 * cw + 4) * ch];
        let mut acc = vec![(0.0f64, 0.0f64, 0.0f64); cw * ch];
        for (x, y, p) in img.enumerate_pixels() {
            let (yy, u, v) = rgb_to_yuv(p.0);
            yp[y as usize * ys + x as usize] = q(yy);
            let a = &mut acc[(y as usize / 2) * cw + x as usize / 2];
            *a = (a.0 + u, a.1 + v, a.2 + 1.0);
        }
        for (i, a) in acc.iter().enumerate() {
            let (cx, cy) = (i % cw, i / cw);
            up[cy * cs + cx] = q(a.0 / a.2);
            vp[cy * cs + cx] = q(a.1 / a.2);
            uv[cy * (2 * cw + 4) + 2 * cx] = q(a.0 / a.2);
            uv[cy * (2 * cw + 4) + 2 * cx + 1] = q(a.1 / a.2);
        }
        let i420 = run(&Frame::i420(&yp, ys, &up, &vp, cs, w, h).unwrap());
        let nv12 = run(&Frame::nv12(&yp, ys, &uv, 2 * cw + 4, w, h).unwrap());
        assert_eq!(i420, nv12, "I420 and NV12 hold the same samples");
        let e = ((i420.rcm_px[0] - rgb.rcm_px[0]).powi(2)
            + (i420.rcm_px[1] - rgb.rcm_px[1]).powi(2))
        .sqrt();
        assert!(e <= YUV_TOLERANCE_PX, "scene {k}: YUV is {e} px from RGB");
        assert_eq!(i420.markers_matched, rgb.markers_matched);

        // YUV 4:2:2 (YUYV): chroma averaged over each horizontal pair, with a
        // padded stride. It keeps twice 4:2:0's chroma, so the same bound holds.
        let stride = 4 * cw + 6;
        let mut yuyv = vec![0u8; stride * h as usize];
        for y in 0..h {
            for pair in 0..cw as u32 {
                let xs: Vec<u32> = [2 * pair, 2 * pair + 1]
                    .into_iter()
                    .filter(|&x| x < w)
                    .collect();
                let yuv: Vec<_> = xs
                    .iter()
                    .map(|&x| rgb_to_yuv(img.get_pixel(x, y).0))
                    .collect();
                let n = yuv.len() as f64;
                let o = y as usize * stride + 4 * pair as usize;
                yuyv[o] = q(yuv[0].0);
                yuyv[o + 1] = q(yuv.iter().map(|c| c.1).sum::<f64>() / n);
                yuyv[o + 2] = q(yuv.last().unwrap().0);
                yuyv[o + 3] = q(yuv.iter().map(|c| c.2).sum::<f64>() / n);
            }
        }
        let d = run(&Frame::yuyv(&yuyv, stride, w, h).unwrap());
        let e =
            ((d.rcm_px[0] - rgb.rcm_px[0]).powi(2) + (d.rcm_px[1] - rgb.rcm_px[1]).powi(2)).sqrt();
        assert!(e <= YUV_TOLERANCE_PX, "scene {k}: YUYV is {e} px from RGB");
        assert_eq!(d.markers_matched, rgb.markers_matched);
    }
}

#[test]
fn yuv_planes_are_validated() {
    let y = vec![0u8; 10 * 4];
    let c = vec![0u8; 5 * 2];
    assert!(Frame::i420(&y, 10, &c, &c, 5, 10, 4).is_ok());
    assert!(matches!(
        Frame::i420(&y, 9, &c, &c, 5, 10, 4),
        Err(colormark::Error::StrideTooSmall { plane: 0, .. })
    ));
    assert!(matches!(
        Frame::i420(&y, 10, &c[..9], &c, 5, 10, 4),
        Err(colormark::Error::BufferTooShort { plane: 1, .. })
    ));
    assert!(matches!(
        Frame::i420(&y, 10, &c, &c, 4, 10, 4),
        Err(colormark::Error::StrideTooSmall { plane: 1, .. })
    ));
    assert!(matches!(
        Frame::nv12(&y, 10, &c, 5, 10, 4),
        Err(colormark::Error::StrideTooSmall {
            plane: 1,
            min: 10,
            ..
        })
    ));
    assert!(matches!(
        Frame::i420(&y, 10, &c, &c, 5, 0, 4),
        Err(colormark::Error::ZeroSize { .. })
    ));
    assert!(matches!(
        Frame::new(&y, 10, 4, 10, PixelFormat::I420),
        Err(colormark::Error::InvalidParameter { .. })
    ));
    // YUYV: a 5-pixel row is three pairs, 12 bytes.
    let packed = vec![0u8; 12 * 4];
    assert!(Frame::yuyv(&packed, 12, 5, 4).is_ok());
    assert!(matches!(
        Frame::yuyv(&packed, 11, 5, 4),
        Err(colormark::Error::StrideTooSmall {
            plane: 0,
            min: 12,
            ..
        })
    ));
    assert!(matches!(
        Frame::yuyv(&packed[..47], 12, 5, 4),
        Err(colormark::Error::BufferTooShort { plane: 0, .. })
    ));
    assert!(matches!(
        Frame::new(&packed, 5, 4, 12, PixelFormat::Yuyv),
        Err(colormark::Error::InvalidParameter { .. })
    ));
}
