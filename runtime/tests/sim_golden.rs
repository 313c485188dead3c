//! End to end on dsn-sim frames: YUYV camera frames of a simulated endoscope through the whole
//! pipeline, checked against an independent float path, the sim's own ground truth, and a golden
//! record of the outputs.
//!
//! The golden record (`tests/data/sim_golden.txt`) stamps the sim settings and a hash of the frames
//! it was made from; the pipeline's per-frame outputs must match it exactly while the frames do.
//! When the sim's rendering changes (the hash differs) the test fails; after checking the sim,
//! regenerate the record with `DSN_BLESS=1 cargo test -p dsn-runtime --test sim_golden` and review
//! the diff.

mod common;

use std::fmt::Write as _;

use common::{arena, blob_bytes, rgb_to_yuv, yuv_to_rgb_plain, Reference, TinyNet};
use dsn_core::{as_bytes_mut, Intrinsics as BlobIntrinsics, Model};
use dsn_runtime::metrics::{ate, depth_metrics, rpe, Alignment};
use dsn_runtime::{
    Config, FovConfig, Frame, Intrinsics, Pipeline, PixelFormat, Pose, ResetReason, Trajectory,
};
use dsn_sim::{fnv1a64, fnv1a64_continue, SimConfig, Simulator, Size};

const FW: usize = 160;
const FH: usize = 120;
const MW: u16 = 64;
const MH: u16 = 48;
const FRAMES: usize = 12;
const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/sim_golden.txt");

struct SimRun {
    settings: String,
    rgb: Vec<Vec<u8>>,
    depth: Vec<Vec<f32>>,
    poses: Vec<dsn_sim::Pose>,
    camera: Intrinsics,
}

fn simulate() -> SimRun {
    let mut cfg = SimConfig::new(7, Size::new(FH as u32, FW as u32));
    cfg.noise = 1.0;
    let k = cfg.intrinsics;
    let mut sim = Simulator::new(cfg).unwrap();
    let mut run = SimRun {
        settings: cfg.to_settings_text(),
        rgb: Vec::new(),
        depth: Vec::new(),
        poses: Vec::new(),
        camera: Intrinsics {
            fx: k.fx as f32,
            fy: k.fy as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
        },
    };
    for _ in 0..FRAMES {
        let mut rgb = vec![0u8; 3 * FW * FH];
        let mut depth = vec![0f32; FW * FH];
        let info = sim.render_next(&mut rgb, &mut depth).unwrap();
        run.rgb.push(rgb);
        run.depth.push(depth);
        run.poses.push(info.pose);
    }
    run
}

/// YUYV encoding of an RGB frame (chroma of each pair from its left pixel), stride padded by 16.
fn to_yuyv(rgb: &[u8]) -> (Vec<u8>, usize) {
    let stride = 2 * FW + 16;
    let mut out = vec![0u8; stride * FH];
    for y in 0..FH {
        for x in (0..FW).step_by(2) {
            let i = 3 * (y * FW + x);
            let a = rgb_to_yuv([rgb[i], rgb[i + 1], rgb[i + 2]]);
            let b = rgb_to_yuv([rgb[i + 3], rgb[i + 4], rgb[i + 5]]);
            out[y * stride + 2 * x..][..4].copy_from_slice(&[a[0], a[1], b[0], a[2]]);
        }
    }
    (out, stride)
}

/// The plain path: decode YUYV per pixel, bilinear in f64 at the exact mapped positions.
fn plain_input(yuyv: &[u8], stride: usize, cam: Intrinsics, model: Intrinsics) -> Vec<f64> {
    let px = |x: usize, y: usize| {
        let b = y * stride + 4 * (x / 2);
        let l = yuyv[b + if x.is_multiple_of(2) { 0 } else { 2 }];
        yuv_to_rgb_plain(l, yuyv[b + 1], yuyv[b + 3])
    };
    let (sx, sy) = (
        cam.fx as f64 / model.fx as f64,
        cam.fy as f64 / model.fy as f64,
    );
    let mut out = vec![0.0; 3 * MW as usize * MH as usize];
    for v in 0..MH as usize {
        for u in 0..MW as usize {
            let x = (cam.cx as f64 + (u as f64 - model.cx as f64) * sx).clamp(0.0, (FW - 1) as f64);
            let y = (cam.cy as f64 + (v as f64 - model.cy as f64) * sy).clamp(0.0, (FH - 1) as f64);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(FW - 1), (y0 + 1).min(FH - 1));
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            for k in 0..3 {
                let g = |xx, yy| px(xx, yy)[k] as f64;
                let top = g(x0, y0) * (1.0 - fx) + g(x1, y0) * fx;
                let bot = g(x0, y1) * (1.0 - fx) + g(x1, y1) * fx;
                out[3 * (v * MW as usize + u) + k] = top * (1.0 - fy) + bot * fy;
            }
        }
    }
    out
}

/// The model for this run: the tiny recurrent net, with training intrinsics that see the whole
/// sim frame at 2.5x reduction.
fn model_net(cam: Intrinsics) -> TinyNet {
    let mut net = TinyNet::new(MH, MW, 2);
    let s = MW as f32 / FW as f32;
    // Scaling an image by s maps pixel-centre coordinate x to (x + 0.5) * s - 0.5.
    net.intrinsics = BlobIntrinsics {
        fx: cam.fx * s,
        fy: cam.fy * s,
        cx: (cam.cx + 0.5) * s - 0.5,
        cy: (cam.cy + 0.5) * s - 0.5,
    };
    net
}

#[test]
fn golden_end_to_end_on_sim_frames() {
    let run = simulate();
    let net = model_net(run.camera);
    let blob = net.blob();
    let model = Model::parse(blob_bytes(&blob)).unwrap();
    let mut cfg = Config::new(run.camera, FW as u32, FH as u32);
    cfg.fov = FovConfig::default();
    cfg.fov_margin_px = 1.0;
    let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
    let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
    let model_k = p.model_intrinsics();
    let mut reference = Reference::new(&net);

    let mut frames_hash = fnv1a64(run.settings.as_bytes());
    let mut record = String::new();
    for (i, rgb) in run.rgb.iter().enumerate() {
        frames_hash = fnv1a64_continue(frames_hash, rgb);
        let (yuyv, stride) = to_yuyv(rgb);
        let frame = Frame::new(PixelFormat::Yuyv, FW as u32, FH as u32, stride, &yuyv)
            .unwrap()
            .with_sequence(i as u32)
            .with_timestamp_us(i as u64 * 33_333);
        let out = p.process(&frame).unwrap();
        assert_eq!(out.reset, (i == 0).then_some(ResetReason::Start));

        // The field of view: the sim's circle (0.9 of half the width, centred) at 2.5x reduction.
        let e = out.fov.expect("the black border is found");
        let r = (0.9 * 0.5 * FW as f32) / 2.5 - 1.0;
        assert!(
            (e.rx - r).abs() < 1.0 && (e.ry - r).abs() < 1.0,
            "{e:?} vs {r}"
        );
        assert!(
            (e.cx - 31.5).abs() < 0.6 && (e.cy - 23.5).abs() < 0.6,
            "{e:?}"
        );

        // Input: within one level of the plain path inside the mask, black outside.
        let plain = plain_input(&yuyv, stride, run.camera, model_k);
        for v in 0..MH as usize {
            for u in 0..MW as usize {
                for k in 0..3 {
                    let j = 3 * (v * MW as usize + u) + k;
                    let got = out.input_rgb[j] as f64;
                    if e.contains(u as f32, v as f32) {
                        assert!(
                            (got - plain[j]).abs() <= 1.0,
                            "frame {i} ({u}, {v}): {got} vs {}",
                            plain[j]
                        );
                    } else {
                        assert_eq!(got, 0.0);
                    }
                }
            }
        }

        // Depth: 1 / disparity of the float reference on the same input, masked by the FOV.
        let (disp, _) = reference.step(out.input_rgb);
        for (j, (&d, &ok)) in out
            .depth
            .depth_mm()
            .iter()
            .zip(out.depth.valid())
            .enumerate()
        {
            let (u, v) = (j % MW as usize, j / MW as usize);
            assert_eq!(
                ok == 1,
                e.contains(u as f32, v as f32),
                "frame {i} pixel {j}"
            );
            if ok == 1 {
                let want = 1.0 / disp[j];
                assert!(((d as f64) - want).abs() <= 1e-4 * want);
            }
        }

        // The metrics run on pipeline output directly (ground truth subsampled at the model's
        // pixel centres); this net is not trained, so only sanity is checked.
        let gt: Vec<f32> = (0..MW as usize * MH as usize)
            .map(|j| {
                let (u, v) = ((j % MW as usize) as f64, (j / MW as usize) as f64);
                let (x, y) = p_source(&run.camera, &model_k, u, v);
                run.depth[i][y * FW + x]
            })
            .collect();
        let m = depth_metrics(out.depth.depth_mm(), &gt, Some(out.depth.valid())).unwrap();
        assert!(m.count > 1000 && m.sc_inv.is_finite() && m.abs_rel.is_finite());

        let d = out.depth.depth_mm();
        let valid_sum: f64 = d.iter().map(|&v| v as f64).sum();
        let _ = writeln!(
            record,
            "frame {i} reset {} valid {} depth_sum {:.3} fov {:.2} {:.2} {:.2} {:.2} t {:.4} {:.4} {:.4}",
            out.reset.is_some(),
            out.depth.valid_count(),
            valid_sum,
            e.cx,
            e.cy,
            e.rx,
            e.ry,
            out.world.t[0],
            out.world.t[1],
            out.world.t[2],
        );
    }
    let header = format!(
        "dsn-runtime sim golden v1 (dsn-runtime {})\nsim frames fnv1a64 {frames_hash:016x}\n",
        env!("CARGO_PKG_VERSION")
    );
    let text = format!(
        "{header}{}{record}",
        run.settings
            .lines()
            .map(|l| format!("# {l}\n"))
            .collect::<String>()
    );
    if std::env::var_os("DSN_BLESS").is_some() {
        std::fs::create_dir_all(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).unwrap();
        std::fs::write(GOLDEN, &text).unwrap();
        return;
    }
    let golden =
        std::fs::read_to_string(GOLDEN).expect("golden record missing: run with DSN_BLESS=1");
    let stamped = golden.lines().nth(1).unwrap_or_default();
    let now = text.lines().nth(1).unwrap_or_default();
    // The record is only meaningful for the frames it was made from: a sim change must be looked
    // at and re-blessed, never passed over.
    assert_eq!(
        stamped, now,
        "sim frames changed since the golden record was made; check the sim, then re-bless with DSN_BLESS=1"
    );
    assert_eq!(
        golden, text,
        "pipeline output differs from the golden record"
    );
}

/// The nearest source pixel of model pixel (u, v).
fn p_source(cam: &Intrinsics, model: &Intrinsics, u: f64, v: f64) -> (usize, usize) {
    let x = cam.cx as f64 + (u - model.cx as f64) * cam.fx as f64 / model.fx as f64;
    let y = cam.cy as f64 + (v - model.cy as f64) * cam.fy as f64 / model.fy as f64;
    (
        (x.round().clamp(0.0, (FW - 1) as f64)) as usize,
        (y.round().clamp(0.0, (FH - 1) as f64)) as usize,
    )
}

#[test]
fn trajectory_integration_agrees_with_the_sims_poses() {
    // Feed the sim's true relative motion, written as the network writes it (Euler angles with
    // R = Rz Ry Rx, translation in mm), through the trajectory; it must rebuild the sim's
    // camera-to-world path (relative to the first frame), and the metrics must call it perfect.
    let mut cfg = SimConfig::new(3, Size::new(48, 64));
    cfg.speed_mm_s = 60.0;
    let mut sim = Simulator::new(cfg).unwrap();
    let mut rgb = vec![0u8; 3 * 48 * 64];
    let mut depth = vec![0f32; 48 * 64];
    let poses: Vec<dsn_sim::Pose> = (0..60)
        .map(|_| sim.render_next(&mut rgb, &mut depth).unwrap().pose)
        .collect();
    let first_inv = poses[0].inverse();
    let gt: Vec<Pose> = poses
        .iter()
        .map(|p| first_inv.compose(p).to_runtime())
        .collect();
    let mut traj = Trajectory::new();
    let mut est = vec![Pose::IDENTITY];
    for w in poses.windows(2) {
        let rel = w[0].relative_to(&w[1]).to_runtime();
        let e = rel.euler();
        let net = [e[0], e[1], e[2], rel.t[0], rel.t[1], rel.t[2]];
        est.push(traj.step(&Pose::from_network(net)));
    }
    let path_mm: f64 = poses
        .windows(2)
        .map(|w| w[0].relative_to(&w[1]).translation_norm())
        .sum();
    assert!(
        path_mm > 50.0,
        "the camera must move for this to mean anything ({path_mm} mm)"
    );
    let a = ate(&est, &gt, Alignment::None).unwrap();
    assert!(
        a.rmse_mm < 1e-3 * path_mm,
        "ATE {} mm over {path_mm} mm",
        a.rmse_mm
    );
    let r = rpe(&est, &gt, 1).unwrap();
    assert!(r.trans_rmse_mm < 1e-3 && r.rot_rmse_rad < 1e-5, "{r:?}");
    // The control: composing in the wrong order is caught by the same metrics.
    let mut wrong = Pose::IDENTITY;
    let mut est_w = vec![Pose::IDENTITY];
    for w in poses.windows(2) {
        let rel = w[0].relative_to(&w[1]).to_runtime();
        wrong = rel.compose(&wrong).orthonormalized();
        est_w.push(wrong);
    }
    assert!(ate(&est_w, &gt, Alignment::None).unwrap().rmse_mm > 100.0 * a.rmse_mm.max(1e-6));
}
