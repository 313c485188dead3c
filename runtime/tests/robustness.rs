//! Arbitrary frame descriptors, bytes and snapshots: errors, never panics, and the state holds.

mod common;

use common::{arena, blob_bytes, TinyNet};
use dsn_blob::Rng;
use dsn_core::{as_bytes_mut, Model};
use dsn_runtime::{Config, FovConfig, Frame, Intrinsics, Pipeline, PixelFormat, RuntimeError};

const FORMATS: [PixelFormat; 6] = PixelFormat::ALL;

#[test]
fn random_frames_never_panic_and_never_change_state_when_refused() {
    let net = TinyNet::new(48, 64, 1);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let camera = Intrinsics {
        fx: 64.0,
        fy: 64.0,
        cx: 63.5,
        cy: 47.5,
    };
    let mut cfg = Config::new(camera, 128, 96);
    cfg.fov = FovConfig::default();
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let mut rng = Rng::xorshift(0x9E37_79B9_7F4A_7C15);
    let buf: Vec<u8> = (0..128 * 96 * 3 + 4096)
        .map(|i| (i * 31 % 251) as u8)
        .collect();
    let mut accepted = 0;
    for _ in 0..3000 {
        let format = FORMATS[rng.below(6)];
        // Mostly near the configured size, sometimes anything.
        let (w, h) = if rng.below(3) == 0 {
            (rng.below(300) as u32, rng.below(300) as u32)
        } else {
            (128 + rng.below(3) as u32 - 1, 96 + rng.below(3) as u32 - 1)
        };
        let stride = (w as usize * format.bytes_per_pixel())
            .saturating_add(rng.below(9))
            .saturating_sub(rng.below(2));
        let len = rng.below(buf.len() + 1);
        let Ok(frame) = Frame::new(format, w, h, stride, &buf[..len]) else {
            continue;
        };
        let frame = frame.with_sequence(rng.below(8) as u32);
        let before = (p.frames(), *p.trajectory(), p.history().len());
        match p.process(&frame) {
            Ok(out) => {
                accepted += 1;
                assert!(out.world.is_finite());
                assert!(out
                    .depth
                    .depth_mm()
                    .iter()
                    .all(|d| d.is_finite() && *d >= 0.0));
            }
            Err(e) => {
                assert!(matches!(e, RuntimeError::FrameGeometry { .. }), "{e:?}");
                assert_eq!((p.frames(), *p.trajectory(), p.history().len()), before);
            }
        }
    }
    assert!(accepted > 50, "only {accepted} frames accepted");
}

#[test]
fn random_snapshots_are_refused_without_change() {
    let net = TinyNet::new(48, 64, 1);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = Config::new(
        Intrinsics {
            fx: 64.0,
            fy: 64.0,
            cx: 63.5,
            cy: 47.5,
        },
        128,
        96,
    );
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let img = vec![90u8; 128 * 96 * 3];
    p.process(&Frame::new(PixelFormat::Rgb24, 128, 96, 384, &img).unwrap())
        .unwrap();
    let mut good = vec![0u8; p.snapshot_len()];
    p.snapshot(&mut good).unwrap();
    let mut rng = Rng::xorshift(42);
    for i in 0..500 {
        let mut s = good.clone();
        // Flip one to four bytes anywhere, or truncate.
        if i % 10 == 0 {
            s.truncate(rng.below(s.len()));
        } else {
            for _ in 0..1 + rng.below(4) {
                let k = rng.below(s.len());
                s[k] ^= 1 + rng.below(255) as u8;
            }
        }
        let before = (p.frames(), *p.trajectory());
        assert_eq!(p.restore(&s), Err(RuntimeError::BadSnapshot));
        assert_eq!((p.frames(), *p.trajectory()), before);
    }
    p.restore(&good).unwrap();
}
