//! `pool::WorkerPool` (the core's, re-exported): a pipeline run through it gives the same bits as on
//! one thread. The pool's own tests are the core's (core/tests/pool.rs).
#![cfg(feature = "std")]

mod common;

use common::arena;
use dsn_core::{as_bytes, as_bytes_mut, Block64, Model};
use dsn_runtime::pool::WorkerPool;
use dsn_runtime::{
    Config, FovConfig, Frame, Intrinsics, Parallel, Pipeline, PixelFormat, Sequential, StdClock,
};
use dsn_sim::{SimConfig, Simulator, Size};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data");

fn load(name: &str) -> (Vec<Block64>, usize) {
    let path = format!("{DATA}/{name}");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut b = arena(bytes.len());
    as_bytes_mut(&mut b)[..bytes.len()].copy_from_slice(&bytes);
    (b, bytes.len())
}

/// Everything a frame leaves for the caller, as bits: depth, validity, the network's disparity,
/// the relative and world poses, the reset decision.
fn frame_bits(p: &mut Pipeline<'_, '_>, f: &Frame<'_>, par: Option<&dyn Parallel>) -> Vec<u32> {
    let clock = StdClock::default();
    let out = match par {
        None => p.process(f),
        Some(par) => p.process_timed_with(f, &clock, par),
    }
    .unwrap();
    let mut v: Vec<u32> = out.depth.depth_mm().iter().map(|d| d.to_bits()).collect();
    v.extend(out.depth.valid().iter().map(|&b| u32::from(b)));
    for pose in [out.relative, out.world] {
        v.extend(pose.r.iter().flatten().chain(pose.t.iter()).map(|x| x.to_bits()));
    }
    v.push(u32::from(out.reset.is_some()));
    v.push(out.segment);
    let disp = p.executor().disparity().unwrap();
    v.extend((0..disp.len()).map(|i| disp.get(i).unwrap().to_bits()));
    v
}

#[test]
fn pipeline_through_worker_pools_gives_the_sequential_bits() {
    let (storage, len) = load("tiny-int8.dsn");
    let model = Model::parse(&as_bytes(&storage)[..len]).unwrap();
    let (fw, fh) = (320usize, 240usize);
    let mut sc = SimConfig::new(5, Size::new(fh as u32, fw as u32));
    sc.noise = 1.0;
    let k = sc.intrinsics;
    let camera = Intrinsics {
        fx: k.fx as f32,
        fy: k.fy as f32,
        cx: k.cx as f32,
        cy: k.cy as f32,
    };
    let mut cfg = Config::new(camera, fw as u32, fh as u32);
    cfg.fov = FovConfig::default();
    // A kernel scratch for each of the three parts the largest pool runs.
    cfg.parts = 3;
    let n = Pipeline::arena_len(&model, &cfg).unwrap();
    let mut mems = [arena(n), arena(n), arena(n), arena(n)];
    let [m0, m1, m2, m3] = &mut mems;
    let mut seq = Pipeline::new(&model, cfg, as_bytes_mut(m0)).unwrap();
    let mut one = Pipeline::new(&model, cfg, as_bytes_mut(m1)).unwrap();
    let mut two = Pipeline::new(&model, cfg, as_bytes_mut(m2)).unwrap();
    let mut three = Pipeline::new(&model, cfg, as_bytes_mut(m3)).unwrap();
    let (pool2, pool3) = (WorkerPool::new(2), WorkerPool::new(3));
    assert_eq!((pool2.parts(), pool2.workers()), (2, 1));
    assert_eq!((pool3.parts(), pool3.workers()), (3, 2));
    let mut sim = Simulator::new(sc).unwrap();
    let mut rgb = vec![0u8; 3 * fw * fh];
    let mut depth = vec![0f32; fw * fh];
    for i in 0..5u32 {
        sim.render_next(&mut rgb, &mut depth).unwrap();
        let f = Frame::new(PixelFormat::Rgb24, fw as u32, fh as u32, 3 * fw, &rgb)
            .unwrap()
            .with_sequence(i);
        let want = frame_bits(&mut seq, &f, None);
        assert!(want.len() > 3 * 192 * 256, "frame {i}: {} values", want.len());
        assert_eq!(frame_bits(&mut one, &f, Some(&Sequential)), want, "Sequential, frame {i}");
        assert_eq!(frame_bits(&mut two, &f, Some(&pool2)), want, "2 parts, frame {i}");
        assert_eq!(frame_bits(&mut three, &f, Some(&pool3)), want, "3 parts, frame {i}");
    }
    // The world pose moved: the comparison covered a carried state, not five resets.
    assert_eq!(three.frames(), 5);
    assert_eq!(three.trajectory().steps(), seq.trajectory().steps());
    assert!(seq.trajectory().steps() >= 3);
}
