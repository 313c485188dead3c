//! Every pixel format, with padded strides, against a plain conversion written here.

mod common;

use common::{rgb_to_yuv, test_image, yuv_to_rgb_plain};
use dsn_runtime::{CropResize, Frame, PixelFormat, ColorEncoding};

const W: usize = 38;
const H: usize = 22;

/// Encodes an RGB image into `format` with `pad` bytes at the end of every row. For YUV formats
/// the chroma of a 2x1 (4:2:2) or 2x2 (4:2:0) block is that of its top-left pixel.
fn encode(format: PixelFormat, rgb: &[u8], pad: usize) -> (Vec<u8>, usize) {
    let px = |x: usize, y: usize| -> [u8; 3] {
        let i = 3 * (y * W + x);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    match format {
        PixelFormat::Rgb24 | PixelFormat::Bgr24 => {
            let stride = 3 * W + pad;
            let mut out = vec![0xAAu8; stride * H];
            for y in 0..H {
                for x in 0..W {
                    let p = px(x, y);
                    let q = if format == PixelFormat::Bgr24 {
                        [p[2], p[1], p[0]]
                    } else {
                        p
                    };
                    out[y * stride + 3 * x..][..3].copy_from_slice(&q);
                }
            }
            (out, stride)
        }
        PixelFormat::Grey => {
            let stride = W + pad;
            let mut out = vec![0xAAu8; stride * H];
            for y in 0..H {
                for x in 0..W {
                    out[y * stride + x] = px(x, y)[0];
                }
            }
            (out, stride)
        }
        PixelFormat::Yuyv | PixelFormat::Uyvy => {
            let stride = 2 * W + pad;
            let mut out = vec![0xAAu8; stride * H];
            for y in 0..H {
                for x in (0..W).step_by(2) {
                    let a = rgb_to_yuv(px(x, y));
                    let b = rgb_to_yuv(px(x + 1, y));
                    let bytes = if format == PixelFormat::Yuyv {
                        [a[0], a[1], b[0], a[2]]
                    } else {
                        [a[1], a[0], a[2], b[0]]
                    };
                    out[y * stride + 2 * x..][..4].copy_from_slice(&bytes);
                }
            }
            (out, stride)
        }
        PixelFormat::Nv12 => {
            let stride = W + pad;
            let mut out = vec![0xAAu8; stride * H + stride * H / 2];
            for y in 0..H {
                for x in 0..W {
                    out[y * stride + x] = rgb_to_yuv(px(x, y))[0];
                }
            }
            for y in (0..H).step_by(2) {
                for x in (0..W).step_by(2) {
                    let c = rgb_to_yuv(px(x, y));
                    let o = stride * H + (y / 2) * stride + x;
                    out[o] = c[1];
                    out[o + 1] = c[2];
                }
            }
            (out, stride)
        }
    }
}

/// The plain decode of the encoded bytes: what every path must reproduce.
fn plain(format: PixelFormat, data: &[u8], stride: usize, x: usize, y: usize) -> [u8; 3] {
    match format {
        PixelFormat::Rgb24 => {
            let i = y * stride + 3 * x;
            [data[i], data[i + 1], data[i + 2]]
        }
        PixelFormat::Bgr24 => {
            let i = y * stride + 3 * x;
            [data[i + 2], data[i + 1], data[i]]
        }
        PixelFormat::Grey => {
            let g = data[y * stride + x];
            [g, g, g]
        }
        PixelFormat::Yuyv => {
            let b = y * stride + 4 * (x / 2);
            let luma = data[b + if x.is_multiple_of(2) { 0 } else { 2 }];
            yuv_to_rgb_plain(luma, data[b + 1], data[b + 3])
        }
        PixelFormat::Uyvy => {
            let b = y * stride + 4 * (x / 2);
            let luma = data[b + if x.is_multiple_of(2) { 1 } else { 3 }];
            yuv_to_rgb_plain(luma, data[b], data[b + 2])
        }
        PixelFormat::Nv12 => {
            let luma = data[y * stride + x];
            let c = stride * H + (y / 2) * stride + 2 * (x / 2);
            yuv_to_rgb_plain(luma, data[c], data[c + 1])
        }
    }
}

const ALL: [PixelFormat; 6] = PixelFormat::ALL;

#[test]
fn every_format_matches_the_plain_conversion() {
    let rgb = test_image(W, H, 5);
    for format in ALL {
        for pad in [0, 5, 64] {
            let (data, stride) = encode(format, &rgb, pad);
            let f = Frame::new(format, W as u32, H as u32, stride, &data).unwrap();
            // Per pixel.
            for y in 0..H {
                for x in 0..W {
                    assert_eq!(
                        f.rgb_at(x as u32, y as u32, ColorEncoding::DEFAULT).unwrap(),
                        plain(format, &data, stride, x, y),
                        "{format:?} pad {pad} ({x}, {y})"
                    );
                }
            }
            // Through the identity resize, row by row.
            let m = CropResize::from_rect(
                W as u32, H as u32, 0.0, 0.0, W as f32, H as f32, W as u32, H as u32,
            )
            .unwrap();
            let mut row = vec![0u8; 3 * W];
            for y in 0..H {
                m.resize_row(&f, ColorEncoding::DEFAULT, y as u32, &mut row)
                    .unwrap();
                for x in 0..W {
                    assert_eq!(
                        &row[3 * x..3 * x + 3],
                        &plain(format, &data, stride, x, y),
                        "{format:?} pad {pad} resized ({x}, {y})"
                    );
                }
            }
        }
    }
}

#[test]
fn yuv_round_trip_stays_close_to_the_source() {
    // Encoding then decoding a colour image loses at most chroma detail and rounding: check that
    // the luma-only path (Grey) is exact and that YUV formats stay near the source where the chroma
    // block is uniform.
    let mut rgb = vec![0u8; 3 * W * H];
    for y in 0..H {
        for x in 0..W {
            let c = [((x / 2) * 13 % 256) as u8, ((y / 2) * 29 % 256) as u8, 120];
            rgb[3 * (y * W + x)..][..3].copy_from_slice(&c);
        }
    }
    for format in [PixelFormat::Yuyv, PixelFormat::Uyvy, PixelFormat::Nv12] {
        let (data, stride) = encode(format, &rgb, 3);
        let f = Frame::new(format, W as u32, H as u32, stride, &data).unwrap();
        for y in 0..H {
            for x in 0..W {
                let got = f.rgb_at(x as u32, y as u32, ColorEncoding::DEFAULT).unwrap();
                let want = &rgb[3 * (y * W + x)..][..3];
                for k in 0..3 {
                    assert!(
                        (got[k] as i32 - want[k] as i32).abs() <= 3,
                        "{format:?} ({x}, {y}): {got:?} vs {want:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn nv12_in_two_planes_equals_one_buffer() {
    let rgb = test_image(W, H, 9);
    let (data, stride) = encode(PixelFormat::Nv12, &rgb, 2);
    let one = Frame::new(PixelFormat::Nv12, W as u32, H as u32, stride, &data).unwrap();
    let (y, uv) = data.split_at(stride * H);
    let two = Frame::nv12_planes(W as u32, H as u32, y, stride, uv, stride).unwrap();
    for yy in 0..H as u32 {
        for xx in 0..W as u32 {
            assert_eq!(
                one.rgb_at(xx, yy, ColorEncoding::DEFAULT),
                two.rgb_at(xx, yy, ColorEncoding::DEFAULT)
            );
        }
    }
}

#[test]
fn resizing_any_format_equals_resizing_its_plain_rgb() {
    // Conversion happens per source pixel before interpolation, so a scaled resize of a YUV frame
    // equals the same resize of its plainly decoded RGB image, bit for bit.
    let rgb = test_image(W, H, 11);
    let m = CropResize::from_rect(W as u32, H as u32, 1.5, 0.75, 33.0, 19.5, 23, 13).unwrap();
    for format in ALL {
        let (data, stride) = encode(format, &rgb, 7);
        let f = Frame::new(format, W as u32, H as u32, stride, &data).unwrap();
        let mut decoded = vec![0u8; 3 * W * H];
        for y in 0..H {
            for x in 0..W {
                decoded[3 * (y * W + x)..][..3]
                    .copy_from_slice(&plain(format, &data, stride, x, y));
            }
        }
        let g = Frame::new(PixelFormat::Rgb24, W as u32, H as u32, 3 * W, &decoded).unwrap();
        let mut a = vec![0u8; 3 * 23];
        let mut b = vec![0u8; 3 * 23];
        for y in 0..13 {
            m.resize_row(&f, ColorEncoding::DEFAULT, y, &mut a).unwrap();
            m.resize_row(&g, ColorEncoding::DEFAULT, y, &mut b).unwrap();
            assert_eq!(a, b, "{format:?} row {y}");
        }
    }
}
