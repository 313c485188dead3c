//! Crop and resize against a floating-point oracle, and the intrinsics mapping on a synthetic
//! checkerboard.

mod common;

use common::test_image;
use dsn_runtime::{CropResize, Frame, Intrinsics, PixelFormat, RuntimeError, ColorEncoding};

/// Bilinear sampling in f64 at the mapping's exact (not fixed-point) positions, edge-clamped.
fn oracle(img: &[u8], w: usize, h: usize, x: f64, y: f64) -> [f64; 3] {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let p = |xx: usize, yy: usize, k: usize| img[3 * (yy * w + xx) + k] as f64;
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let top = p(x0, y0, k) * (1.0 - fx) + p(x1, y0, k) * fx;
        let bot = p(x0, y1, k) * (1.0 - fx) + p(x1, y1, k) * fx;
        *o = top * (1.0 - fy) + bot * fy;
    }
    out
}

#[test]
fn crop_and_resize_match_the_oracle() {
    let (w, h) = (97usize, 61usize);
    let img = test_image(w, h, 3);
    let f = Frame::new(PixelFormat::Rgb24, w as u32, h as u32, 3 * w, &img).unwrap();
    // (camera fx, fy, cx, cy), (model fx, fy, cx, cy, W, H): downscale, upscale, anisotropic,
    // off-centre.
    let cases = [
        ((60.0, 60.0, 48.0, 30.0), (20.0, 20.0, 15.5, 9.5, 32, 20)),
        ((40.0, 40.0, 48.0, 30.0), (70.0, 70.0, 40.0, 25.0, 80, 50)),
        ((55.0, 35.0, 50.3, 28.9), (30.0, 30.0, 12.0, 15.0, 25, 31)),
        ((80.0, 80.0, 30.0, 20.0), (80.0, 80.0, 10.0, 5.0, 40, 30)),
    ];
    for ((fx, fy, cx, cy), (mfx, mfy, mcx, mcy, mw, mh)) in cases {
        let cam = Intrinsics { fx, fy, cx, cy };
        let model = Intrinsics {
            fx: mfx,
            fy: mfy,
            cx: mcx,
            cy: mcy,
        };
        let m = CropResize::new(cam, w as u32, h as u32, model, mw, mh).unwrap();
        let sx = fx as f64 / mfx as f64;
        let sy = fy as f64 / mfy as f64;
        let mut row = vec![0u8; 3 * mw as usize];
        let mut worst = 0.0f64;
        for v in 0..mh {
            m.resize_row(&f, ColorEncoding::DEFAULT, v, &mut row).unwrap();
            for u in 0..mw as usize {
                let x = cx as f64 + (u as f64 - mcx as f64) * sx;
                let y = cy as f64 + (v as f64 - mcy as f64) * sy;
                let want = oracle(&img, w, h, x, y);
                for k in 0..3 {
                    worst = worst.max((row[3 * u + k] as f64 - want[k]).abs());
                }
            }
        }
        assert!(worst <= 1.0, "{cam:?} -> {model:?}: worst {worst}");
    }
}

#[test]
fn exact_crops_copy_pixels() {
    // An integer crop at scale 1 is a plain copy of the window.
    let (w, h) = (50usize, 40usize);
    let img = test_image(w, h, 8);
    let f = Frame::new(PixelFormat::Rgb24, w as u32, h as u32, 3 * w, &img).unwrap();
    let m = CropResize::from_rect(w as u32, h as u32, 7.0, 5.0, 30.0, 20.0, 30, 20).unwrap();
    let mut row = vec![0u8; 90];
    for v in 0..20usize {
        m.resize_row(&f, ColorEncoding::DEFAULT, v as u32, &mut row)
            .unwrap();
        assert_eq!(&row[..], &img[3 * ((v + 5) * w + 7)..][..90]);
    }
}

/// The checker pattern on the plane of normalised image coordinates (X/Z, Y/Z): squares of
/// `SQ` radians-ish, dark 20 and bright 230.
const SQ: f64 = 0.125;
fn checker(nx: f64, ny: f64) -> f64 {
    let a = (nx / SQ).floor() as i64 + (ny / SQ).floor() as i64;
    if a.rem_euclid(2) == 0 {
        230.0
    } else {
        20.0
    }
}

/// Distance, in pixels of a camera with focal lengths (fx, fy), from the nearest checker edge.
fn edge_distance(nx: f64, ny: f64, fx: f64, fy: f64) -> f64 {
    let d = |v: f64| {
        let r = (v / SQ).rem_euclid(1.0);
        r.min(1.0 - r) * SQ
    };
    (d(nx) * fx).min(d(ny) * fy)
}

/// Renders the checker as a camera with intrinsics `k` sees it, 8x8 supersampled per pixel.
fn render(k: Intrinsics, w: usize, h: usize) -> Vec<u8> {
    let mut out = vec![0u8; 3 * w * h];
    for v in 0..h {
        for u in 0..w {
            let mut acc = 0.0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let x = u as f64 - 0.5 + (sx as f64 + 0.5) / 8.0;
                    let y = v as f64 - 0.5 + (sy as f64 + 0.5) / 8.0;
                    acc += checker(
                        (x - k.cx as f64) / k.fx as f64,
                        (y - k.cy as f64) / k.fy as f64,
                    );
                }
            }
            let g = (acc / 64.0).round() as u8;
            out[3 * (v * w + u)..][..3].fill(g);
        }
    }
    out
}

/// Resizes a camera image onto the model and returns (pixels far from edges that are exact,
/// pixels far from edges, mean absolute difference from the model's own render).
fn check_mapping(cam: Intrinsics, mapped_as: Intrinsics, model: Intrinsics) -> (usize, usize, f64) {
    let (w, h, mw, mh) = (640usize, 480usize, 256usize, 192usize);
    let img = render(cam, w, h);
    let f = Frame::new(PixelFormat::Rgb24, w as u32, h as u32, 3 * w, &img).unwrap();
    let m = CropResize::new(mapped_as, w as u32, h as u32, model, mw as u32, mh as u32).unwrap();
    let direct = render(model, mw, mh);
    let mut row = vec![0u8; 3 * mw];
    let (mut exact, mut far, mut mad) = (0usize, 0usize, 0.0f64);
    for v in 0..mh {
        m.resize_row(&f, ColorEncoding::DEFAULT, v as u32, &mut row)
            .unwrap();
        for u in 0..mw {
            let nx = (u as f64 - model.cx as f64) / model.fx as f64;
            let ny = (v as f64 - model.cy as f64) / model.fy as f64;
            let got = row[3 * u] as f64;
            mad += (got - direct[3 * (v * mw + u)] as f64).abs();
            if edge_distance(nx, ny, model.fx as f64, model.fy as f64) > 1.5 {
                far += 1;
                exact += usize::from(got == checker(nx, ny));
            }
        }
    }
    (exact, far, mad / (mw * mh) as f64)
}

#[test]
fn intrinsics_mapping_on_a_checkerboard() {
    // The model's training camera (the reference's 256x192 intrinsics, 128 px focal length, centred)
    // in the OpenCV convention.
    let model = Intrinsics {
        fx: 128.0,
        fy: 128.0,
        cx: 127.5,
        cy: 95.5,
    };
    // A 640x480 camera with non-square pixels and an off-centre principal point.
    let cam = Intrinsics {
        fx: 310.0,
        fy: 290.0,
        cx: 322.3,
        cy: 236.8,
    };
    let (exact, far, mad) = check_mapping(cam, cam, model);
    assert!(far > 256 * 192 / 2, "{far}");
    assert_eq!(
        exact, far,
        "every pixel away from an edge must land on its own square"
    );
    assert!(
        mad < 1.0,
        "mean difference from the model's own view: {mad}"
    );

    // Controls: a mapping off by 5 camera pixels (2 model pixels) in cx misplaces squares; one off
    // by a single camera pixel (0.4 model pixels, a mixed-up half-pixel convention at the camera's
    // resolution twice over) still shows in the mean difference.
    let wrong = Intrinsics {
        cx: cam.cx + 5.0,
        ..cam
    };
    let (exact_w, far_w, _) = check_mapping(cam, wrong, model);
    assert!(
        exact_w < far_w,
        "a shifted mapping must misplace some squares"
    );
    let slightly = Intrinsics {
        cy: cam.cy + 1.0,
        ..cam
    };
    let (_, _, mad_s) = check_mapping(cam, slightly, model);
    assert!(mad_s > mad + 1.0, "{mad_s} vs {mad}");
}

#[test]
fn a_camera_that_cannot_cover_the_model_is_refused() {
    let model = Intrinsics {
        fx: 128.0,
        fy: 128.0,
        cx: 127.5,
        cy: 95.5,
    };
    // A telephoto camera: 640 px at f = 600 covers +-0.53 in x/z; the model needs +-1.0.
    let cam = Intrinsics {
        fx: 600.0,
        fy: 600.0,
        cx: 319.5,
        cy: 239.5,
    };
    assert_eq!(
        CropResize::new(cam, 640, 480, model, 256, 192),
        Err(RuntimeError::CannotCover)
    );
}
