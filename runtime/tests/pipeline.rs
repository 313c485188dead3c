//! The whole pipeline on the real core, with a small recurrent network written as a blob.

mod common;

use common::{arena, blob_bytes, test_image, Reference, TinyNet};
use dsn_core::{as_bytes_mut, Model};
use dsn_runtime::{
    Config, FovConfig, FovEllipse, Frame, Intrinsics, Pipeline, PixelFormat, Pose, ResetReason,
    RuntimeError,
};

const H: u16 = 48;
const W: u16 = 64;

/// A 128x96 camera at twice the model's focal length, centred: the model sees a 2x downscale of
/// the whole frame.
fn camera_config() -> Config {
    let mut c = Config::new(
        Intrinsics {
            fx: 64.0,
            fy: 64.0,
            cx: 63.5,
            cy: 47.5,
        },
        128,
        96,
    );
    c.fov = FovConfig::Full;
    c.max_depth_mm = f32::INFINITY;
    c.min_depth_mm = 0.0;
    c
}

/// A sequence of gently changing frames (a slow pan) so the scene-cut detector stays quiet.
fn pan(i: usize) -> Vec<u8> {
    let base = test_image(160, 96, 7);
    let mut out = vec![0u8; 3 * 128 * 96];
    for y in 0..96 {
        let src = &base[3 * (y * 160 + i)..3 * (y * 160 + i + 128)];
        out[3 * y * 128..3 * (y + 1) * 128].copy_from_slice(src);
    }
    out
}

fn rgb_frame(data: &[u8]) -> Frame<'_> {
    Frame::new(PixelFormat::Rgb24, 128, 96, 3 * 128, data).unwrap()
}

#[test]
fn matches_a_float_reference_frame_by_frame() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let mut reference = Reference::new(&net);
    let mut world = Pose::IDENTITY;
    for i in 0..8 {
        let data = pan(i);
        let f = rgb_frame(&data).with_sequence(100 + i as u32);
        let out = p.process(&f).unwrap();
        assert_eq!(out.frame, i as u32);
        if i == 0 {
            assert_eq!(out.reset, Some(ResetReason::Start));
        } else {
            assert_eq!(out.reset, None, "frame {i}");
        }
        let (disp, pose) = reference.step(out.input_rgb);
        let depth = out.depth.depth_mm();
        assert_eq!(out.depth.valid_count(), (H as usize) * (W as usize));
        for (k, (&d, &r)) in depth.iter().zip(disp.iter()).enumerate() {
            let want = 1.0 / r;
            assert!(
                ((d as f64) - want).abs() <= 1e-4 * want,
                "frame {i} pixel {k}: {d} vs {want}"
            );
        }
        let rel = if i == 0 {
            Pose::IDENTITY
        } else {
            let p6 = pose.map(|v| v as f32);
            Pose::from_network(p6)
        };
        for (a, b) in out
            .relative
            .r
            .iter()
            .flatten()
            .chain(out.relative.t.iter())
            .zip(rel.r.iter().flatten().chain(rel.t.iter()))
        {
            assert!(
                (a - b).abs() < 1e-4,
                "frame {i}: {:?} vs {:?}",
                out.relative,
                rel
            );
        }
        world = world.compose(&out.relative).orthonormalized();
        for (a, b) in out.world.t.iter().zip(world.t.iter()) {
            assert!((a - b).abs() < 1e-4);
        }
        assert_eq!(out.segment, 0);
    }
    assert_eq!(p.history().len(), 8);
    assert_eq!(p.history().latest().unwrap().sequence, Some(107));
    assert_eq!(p.frames(), 8);
}

/// Runs `frames` through a fresh pipeline, returning the depth of the last one.
fn depth_after(model: &Model<'_>, frames: &[Vec<u8>]) -> Vec<f32> {
    let cfg = camera_config();
    let mut mem = arena(Pipeline::arena_len(model, &cfg).unwrap());
    let mut p = Pipeline::new(model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let mut last = Vec::new();
    for d in frames {
        last = p.process(&rgb_frame(d)).unwrap().depth.depth_mm().to_vec();
    }
    last
}

#[test]
fn every_reset_trigger_zeroes_the_state() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    // What a fresh state gives for pan frame 5: the yardstick for "the state was reset".
    let fresh = depth_after(&model, &[pan(5)]);
    let warm = depth_after(&model, &[pan(3), pan(4), pan(5)]);
    assert_ne!(
        fresh, warm,
        "the network must have memory for this test to mean anything"
    );

    let mut seq = 10u32;
    let run = |p: &mut Pipeline<'_, '_>, data: &[u8], seq: u32| {
        let out = p.process(&rgb_frame(data).with_sequence(seq)).unwrap();
        (
            out.reset,
            out.segment,
            out.depth.depth_mm().to_vec(),
            out.world,
        )
    };
    let (r, s, _, _) = run(&mut p, &pan(3), seq);
    assert_eq!((r, s), (Some(ResetReason::Start), 0));
    seq += 1;
    let (r, _, _, _) = run(&mut p, &pan(4), seq);
    assert_eq!(r, None);

    // Requested.
    p.request_reset();
    seq += 1;
    let (r, s, d, w) = run(&mut p, &pan(5), seq);
    assert_eq!((r, s), (Some(ResetReason::Requested), 1));
    assert_eq!(d, fresh);
    assert_eq!(w, Pose::IDENTITY);

    // A sequence gap above the bound (default 3).
    run(&mut p, &pan(3), seq + 1);
    run(&mut p, &pan(4), seq + 2);
    seq += 2 + 4;
    let (r, s, d, _) = run(&mut p, &pan(5), seq);
    assert_eq!((r, s), (Some(ResetReason::SequenceGap { gap: 4 }), 2));
    assert_eq!(d, fresh);

    // A gap within the bound does not reset.
    seq += 3;
    let (r, _, _, _) = run(&mut p, &pan(6), seq);
    assert_eq!(r, None);

    // A restarted stream.
    let (r, _, d, _) = run(&mut p, &pan(5), 0);
    assert_eq!(r, Some(ResetReason::SequenceRestart));
    assert_eq!(d, fresh);

    // A scene cut: a different scene entirely.
    run(&mut p, &pan(4), 1);
    let other: Vec<u8> = pan(4).iter().map(|v| 255 - v).collect();
    let (r, s, _, _) = run(&mut p, &other, 2);
    assert!(matches!(r, Some(ResetReason::SceneCut { .. })), "{r:?}");
    // Segments: start 0, request 1, gap 2, restart 3, cut 4.
    assert_eq!(s, 4);
    assert_eq!(p.trajectory().segment(), 4);
}

#[test]
fn snapshot_and_restore_replay_exactly() {
    let net = TinyNet::new(H, W, 3);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    for i in 0..4 {
        p.process(&rgb_frame(&pan(i)).with_sequence(i as u32))
            .unwrap();
    }
    let mut snap = vec![0u8; p.snapshot_len()];
    assert!(matches!(
        p.snapshot(&mut snap[..10]),
        Err(RuntimeError::SnapshotBufferTooSmall { .. })
    ));
    assert_eq!(p.snapshot(&mut snap).unwrap(), snap.len());
    let frames_at_snap = p.frames();
    let mut first = Vec::new();
    for i in 4..7 {
        let o = p
            .process(&rgb_frame(&pan(i)).with_sequence(i as u32))
            .unwrap();
        first.push((
            o.depth.depth_mm().to_vec(),
            o.world,
            o.relative,
            o.reset,
            o.frame,
        ));
    }
    // A corrupted snapshot is refused and changes nothing.
    let mut bad = snap.clone();
    let last = bad.len() - 1;
    bad[last] ^= 1;
    let before = (p.frames(), *p.trajectory());
    assert_eq!(p.restore(&bad), Err(RuntimeError::BadSnapshot));
    assert_eq!(
        p.restore(&snap[..snap.len() - 1]),
        Err(RuntimeError::BadSnapshot)
    );
    assert_eq!((p.frames(), *p.trajectory()), before);

    p.restore(&snap).unwrap();
    assert_eq!(p.frames(), frames_at_snap);
    for (k, i) in (4..7).enumerate() {
        let o = p
            .process(&rgb_frame(&pan(i)).with_sequence(i as u32))
            .unwrap();
        let again = (
            o.depth.depth_mm().to_vec(),
            o.world,
            o.relative,
            o.reset,
            o.frame,
        );
        assert_eq!(again, first[k], "frame {i} after restore");
    }

    // A snapshot of another model is refused.
    let other = TinyNet::new(H, W, 3);
    let mut other = other.clone();
    other.disp_b = 0.7;
    let ob = other.blob();
    let om = Model::parse(blob_bytes(&ob)).unwrap();
    let mut mem2 = arena(Pipeline::arena_len(&om, &cfg).unwrap());
    let mut q = Pipeline::new(&om, cfg, as_bytes_mut(&mut mem2)).unwrap();
    assert_eq!(q.restore(&snap), Err(RuntimeError::BadSnapshot));
}

#[test]
fn a_bad_frame_is_refused_and_changes_nothing() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let mut mem_a = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut mem_b = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut a = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem_a)).unwrap();
    let mut b = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem_b)).unwrap();
    for i in 0..3 {
        a.process(&rgb_frame(&pan(i)).with_sequence(i as u32))
            .unwrap();
        b.process(&rgb_frame(&pan(i)).with_sequence(i as u32))
            .unwrap();
    }
    // A frame of the wrong size (and with a sequence number that would otherwise reset).
    let small = test_image(64, 48, 3);
    let f = Frame::new(PixelFormat::Rgb24, 64, 48, 192, &small)
        .unwrap()
        .with_sequence(1000);
    assert!(matches!(
        a.process(&f),
        Err(RuntimeError::FrameGeometry {
            expected_width: 128,
            expected_height: 96,
            width: 64,
            height: 48
        })
    ));
    // Malformed frames never become a Frame at all.
    let data = pan(3);
    assert!(Frame::new(
        PixelFormat::Rgb24,
        128,
        96,
        3 * 128,
        &data[..data.len() - 1]
    )
    .is_err());
    assert!(Frame::new(PixelFormat::Rgb24, 128, 96, 3 * 127, &data).is_err());
    assert!(Frame::new(PixelFormat::Yuyv, 127, 96, 256, &data).is_err());
    assert_eq!(a.frames(), 3);
    let oa = a.process(&rgb_frame(&pan(3)).with_sequence(3)).unwrap();
    let (da, wa, ra) = (oa.depth.depth_mm().to_vec(), oa.world, oa.reset);
    let ob = b.process(&rgb_frame(&pan(3)).with_sequence(3)).unwrap();
    assert_eq!(ra, None);
    assert_eq!(da, ob.depth.depth_mm().to_vec());
    assert_eq!(wa, ob.world);
    assert_eq!(a.history().len(), b.history().len());
}

#[test]
fn construction_errors() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let need = Pipeline::arena_len(&model, &cfg).unwrap();
    assert!(need > model.arena_len());
    let mut mem = arena(need + 128);
    let bytes = as_bytes_mut(&mut mem);
    assert!(matches!(
        Pipeline::new(&model, cfg, &mut bytes[..need - 1]),
        Err(RuntimeError::ArenaTooSmall { .. })
    ));
    assert!(matches!(
        Pipeline::new(&model, cfg, &mut bytes[1..need + 1]),
        Err(RuntimeError::ArenaMisaligned)
    ));
    // A camera that cannot cover the model's view: focal length too long for its frame.
    let mut narrow = cfg;
    narrow.camera.fx = 200.0;
    assert!(matches!(
        Pipeline::new(&model, narrow, &mut bytes[..need]),
        Err(RuntimeError::CannotCover)
    ));
    let mut bad = cfg;
    bad.max_depth_mm = 0.0;
    assert_eq!(
        Pipeline::arena_len(&model, &bad),
        Err(RuntimeError::BadConfig)
    );
    // An input smaller than the thumbnail grid cannot be served.
    let tiny = TinyNet::new(16, 16, 1);
    let tb = tiny.blob();
    let tm = Model::parse(blob_bytes(&tb)).unwrap();
    assert_eq!(
        Pipeline::arena_len(&tm, &cfg),
        Err(RuntimeError::UnsupportedModel)
    );
    assert!(Pipeline::new(&model, cfg, &mut bytes[..need]).is_ok());
}

#[test]
fn field_of_view_masks_input_and_depth() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    // A scope image: lit disc of radius 40 frame pixels centred in the 128x96 frame.
    let mut data = pan(0);
    for y in 0..96 {
        for x in 0..128 {
            let (dx, dy) = (x as f32 - 63.5, y as f32 - 47.5);
            let i = 3 * (y * 128 + x);
            if dx * dx + dy * dy > 40.0 * 40.0 {
                data[i..i + 3].fill(0);
            } else {
                for v in &mut data[i..i + 3] {
                    *v = (*v).max(60);
                }
            }
        }
    }
    for fov in [
        FovConfig::CircleInFrame {
            cx: 63.5,
            cy: 47.5,
            radius: 40.0,
        },
        FovConfig::default(),
    ] {
        let mut cfg = camera_config();
        cfg.fov = fov;
        cfg.fov_margin_px = 1.0;
        let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
        let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
        let out = p.process(&rgb_frame(&data)).unwrap();
        let e: FovEllipse = out.fov.expect("a mask");
        // Frame radius 40 at scale 1/2 is 20 input pixels, minus the 1 px margin.
        assert!(
            (e.rx - 19.0).abs() < 0.8 && (e.ry - 19.0).abs() < 0.8,
            "{fov:?}: {e:?}"
        );
        assert!(
            (e.cx - 31.5).abs() < 0.5 && (e.cy - 23.5).abs() < 0.5,
            "{fov:?}: {e:?}"
        );
        let valid = out.depth.valid();
        let depth = out.depth.depth_mm();
        for y in 0..H as usize {
            for x in 0..W as usize {
                let inside = e.contains(x as f32, y as f32);
                assert_eq!(valid[y * W as usize + x] == 1, inside, "({x}, {y})");
                if !inside {
                    assert_eq!(depth[y * W as usize + x], 0.0);
                    assert_eq!(out.depth.get(x as u32, y as u32), None);
                }
            }
        }
        let img = p.input_image();
        assert_eq!(&img[..3], &[0, 0, 0]);
    }
}

#[test]
fn depth_range_marks_pixels_invalid() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let mut cfg = camera_config();
    // The net's depth is within (1/0.305, 1/0.005) mm; a narrow window keeps only some pixels.
    let all = depth_after(&model, &[pan(0)]);
    let mut sorted = all.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let median = sorted[sorted.len() / 2];
    cfg.min_depth_mm = median;
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let out = p.process(&rgb_frame(&pan(0))).unwrap();
    for (i, (&d, &v)) in out
        .depth
        .depth_mm()
        .iter()
        .zip(out.depth.valid())
        .enumerate()
    {
        assert_eq!(v == 1, all[i] >= median, "pixel {i}");
        if v == 1 {
            assert_eq!(d, all[i]);
        }
    }
}

/// A clock that advances 7 us every time it is read.
struct Ticker(std::cell::Cell<u64>);

impl dsn_runtime::Clock for Ticker {
    fn now_us(&self) -> u64 {
        let t = self.0.get();
        self.0.set(t + 7);
        t
    }
}

#[test]
fn stage_timings_come_from_the_callers_clock() {
    let net = TinyNet::new(H, W, 2);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let cfg = camera_config();
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let clock = Ticker(std::cell::Cell::new(1000));
    let t = p
        .process_timed(&rgb_frame(&pan(0)), &clock)
        .unwrap()
        .timings;
    // One read at the start and one per stage: every stage saw exactly one tick.
    assert_eq!(
        [t.resize_us, t.mask_us, t.quantize_us, t.infer_us, t.post_us],
        [7; 5]
    );
    assert_eq!(t.total_us, 35);
    let t = p.process(&rgb_frame(&pan(1))).unwrap().timings;
    assert_eq!(t, dsn_runtime::StageTimings::default());
}
