//! decode_image: PNG colour types and bit depths, JPEG colour and grey, by magic bytes; no panic on
//! damaged bytes.

mod common;

use common::*;
use dsn_blob::Rng;
use dsn_dataset::{decode_image, encode_rgb_png};
use png::{BitDepth, ColorType};
use std::path::Path;

const W: u32 = 5;
const H: u32 = 4;

fn p() -> &'static Path {
    Path::new("img.bin")
}

#[test]
fn png_colour_types_and_depths() {
    let rgb = pattern(W, H, 3);
    let n = (W * H) as usize;
    // RGB8 and RGBA8 (alpha dropped).
    assert_eq!(decode_image(p(), &rgb_png(W, H, &rgb)).unwrap().rgb, rgb);
    let rgba: Vec<u8> = rgb.chunks(3).flat_map(|c| [c[0], c[1], c[2], 17]).collect();
    let img = decode_image(
        p(),
        &png_bytes(W, H, ColorType::Rgba, BitDepth::Eight, &rgba),
    )
    .unwrap();
    assert_eq!((img.width, img.height, img.rgb), (W, H, rgb.clone()));
    // Grey and grey+alpha: copied to R, G, B.
    let g: Vec<u8> = (0..n as u8).map(|v| v * 9).collect();
    let want: Vec<u8> = g.iter().flat_map(|&v| [v, v, v]).collect();
    let img = decode_image(
        p(),
        &png_bytes(W, H, ColorType::Grayscale, BitDepth::Eight, &g),
    )
    .unwrap();
    assert_eq!(img.rgb, want);
    let ga: Vec<u8> = g.iter().flat_map(|&v| [v, 200]).collect();
    let img = decode_image(
        p(),
        &png_bytes(W, H, ColorType::GrayscaleAlpha, BitDepth::Eight, &ga),
    )
    .unwrap();
    assert_eq!(img.rgb, want);
    // 16-bit RGB and grey: reduced to the high byte.
    let rgb16: Vec<u8> = rgb.iter().flat_map(|&v| [v, 0x7f]).collect();
    let img = decode_image(
        p(),
        &png_bytes(W, H, ColorType::Rgb, BitDepth::Sixteen, &rgb16),
    )
    .unwrap();
    assert_eq!(img.rgb, rgb);
    let g16: Vec<u16> = g.iter().map(|&v| (v as u16) << 8 | 0xff).collect();
    let img = decode_image(p(), &gray16_png(W, H, &g16)).unwrap();
    assert_eq!(img.rgb, want);
    // The crate's own encoder round-trips.
    assert_eq!(
        decode_image(p(), &encode_rgb_png(W, H, &rgb).unwrap())
            .unwrap()
            .rgb,
        rgb
    );
}

#[test]
fn jpeg_colour_and_grey_by_magic_bytes() {
    let (w, h) = (32u32, 24u32);
    let mut rgb = Vec::new();
    for y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(&[(60 + 3 * x) as u8, (80 + 2 * y) as u8, 150]);
        }
    }
    let jpeg = jpeg_rgb(w as u16, h as u16, &rgb, 98);
    let img = decode_image(Path::new("frame.png"), &jpeg).unwrap();
    assert_eq!((img.width, img.height), (w, h));
    let worst = img
        .rgb
        .iter()
        .zip(&rgb)
        .map(|(a, b)| (*a as i32 - *b as i32).abs())
        .max()
        .unwrap();
    assert!(worst <= 4, "{worst}");

    let grey: Vec<u8> = (0..w * h).map(|k| (40 + k % 100) as u8).collect();
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, 100)
        .encode(&grey, w as u16, h as u16, jpeg_encoder::ColorType::Luma)
        .unwrap();
    let img = decode_image(p(), &out).unwrap();
    for (k, px) in img.rgb.chunks(3).enumerate() {
        assert_eq!(px[0], px[1]);
        assert_eq!(px[1], px[2]);
        assert!((px[0] as i32 - grey[k] as i32).abs() <= 4);
    }
}

#[test]
fn unknown_formats_name_the_file() {
    for bytes in [&b""[..], b"GIF89a....", b"\x89PNX", b"BM\x00\x00"] {
        let e = decode_image(Path::new("x/odd.png"), bytes).unwrap_err();
        assert!(e.to_string().contains("odd.png"), "{e}");
    }
}

/// Damaged images (every truncation, byte flips) are errors or images, never panics.
#[test]
fn damaged_bytes_never_panic() {
    let rgb = pattern(16, 12, 5);
    let samples = [
        rgb_png(16, 12, &rgb),
        gray16_png(16, 12, &(0..192).map(|v| v * 300).collect::<Vec<u16>>()),
        jpeg_rgb(16, 12, &rgb, 80),
    ];
    let mut rng = Rng::xorshift(0x1234_5678);
    let mut next = || rng.next_u64();
    for s in &samples {
        for cut in 0..s.len() {
            let _ = decode_image(p(), &s[..cut]);
        }
        for _ in 0..600 {
            let mut b = s.clone();
            for _ in 0..1 + next() % 4 {
                let i = (next() % b.len() as u64) as usize;
                b[i] = next() as u8;
            }
            if let Ok(img) = decode_image(p(), &b) {
                assert_eq!(img.rgb.len(), 3 * (img.width * img.height) as usize);
            }
        }
    }
}
