//! The quantizer's shipped test blobs (`tests/data/tiny.dsn`, `tests/data/edge.dsn` at the
//! workspace root) on dsn-sim frames. A missing or unloadable blob fails the test.

mod common;

use common::arena;
use dsn_core::{as_bytes_mut, Block64, Model};
use dsn_runtime::{Config, FovConfig, Frame, Intrinsics, Pipeline, PixelFormat, ResetReason};
use dsn_sim::{SimConfig, Simulator, Size};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data");

fn aligned(bytes: &[u8]) -> Vec<Block64> {
    let mut b = arena(bytes.len());
    as_bytes_mut(&mut b)[..bytes.len()].copy_from_slice(bytes);
    b
}

fn run_file(name: &str) {
    let path = format!("{DATA}/{name}");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    run_blob(name, &bytes);
}

fn run_blob(name: &str, bytes: &[u8]) {
    let storage = aligned(bytes);
    let blob = &dsn_core::as_bytes(&storage)[..bytes.len()];
    let model = Model::parse(blob).unwrap_or_else(|e| panic!("{name}: {e}"));
    let meta = *model.meta();
    let (fw, fh) = (320usize, 240usize);
    let mut sc = SimConfig::new(11, Size::new(fh as u32, fw as u32));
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
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let mut sim = Simulator::new(sc).unwrap();
    let mut rgb = vec![0u8; 3 * fw * fh];
    let mut depth = vec![0f32; fw * fh];
    let (near, far) = (1.0 / (meta.disp_a + meta.disp_b), 1.0 / meta.disp_b);
    for i in 0..4u32 {
        sim.render_next(&mut rgb, &mut depth).unwrap();
        let f = Frame::new(PixelFormat::Rgb24, fw as u32, fh as u32, 3 * fw, &rgb)
            .unwrap()
            .with_sequence(i);
        let out = p.process(&f).unwrap();
        assert_eq!(
            out.reset.is_some(),
            i == 0,
            "{name} frame {i}: {:?}",
            out.reset
        );
        if i == 0 {
            assert_eq!(out.reset, Some(ResetReason::Start));
        }
        assert!(out.world.is_finite() && out.relative.is_finite());
        assert!(out.depth.valid_count() > 0, "{name}: no valid depth");
        let (w, h) = (out.depth.width() as usize, out.depth.height() as usize);
        assert_eq!(
            (w, h),
            (meta.input_width as usize, meta.input_height as usize)
        );
        let depth_mm = out.depth.depth_mm().to_vec();
        let valid = out.depth.valid().to_vec();
        // Every valid depth is 1 / disparity of the core's output and inside the head's range.
        let disp = p.executor().disparity().unwrap();
        for (j, (&d, &v)) in depth_mm.iter().zip(&valid).enumerate() {
            if v == 1 {
                let q = disp.get(j).unwrap();
                assert_eq!(d, 1.0 / q);
                assert!(d >= near * 0.999 && d <= far * 1.001, "{name}: {d} mm");
            }
        }
    }
}

#[test]
fn tiny_blob_on_sim_frames() {
    run_file("tiny.dsn");
}

#[test]
fn edge_blob_on_sim_frames() {
    run_file("edge.dsn");
}

#[test]
fn reference_sized_model_on_sim_frames() {
    // The same checks, always run: a generated model at the reference's input size (192x256) and
    // training intrinsics (fx = fy = 128, principal point at the image centre, 127.5, 95.5).
    let net = common::TinyNet::new(192, 256, 1);
    assert_eq!(
        (net.intrinsics.fx, net.intrinsics.cx, net.intrinsics.cy),
        (128.0, 127.5, 95.5)
    );
    let blob = net.blob();
    run_blob("generated 192x256", common::blob_bytes(&blob));
}
