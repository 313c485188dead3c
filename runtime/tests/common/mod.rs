//! Shared test helpers: a small recurrent network written as a real blob by `dsn_blob` (so the
//! pipeline runs on the actual core), a float reference of that network, and plain pixel-format
//! encoders.
#![allow(dead_code)]

use dsn_blob::ir::{Graph, IrLayer, IrWeights, TensorRole};
use dsn_blob::plan::plan;
use dsn_blob::write::write_f32;
use dsn_blob::AlignedBlob;
use dsn_core::{blocks_for, Activation, Block64, Intrinsics, Op};

/// A one-cell network: `ConvLstm(1x1, C channels)` on the RGB input, then a 1x1 disparity head and
/// the pose head, both on h. Every pixel is its own little recurrent cell, so a float reference
/// per pixel is easy to write.
#[derive(Clone, Debug)]
pub struct TinyNet {
    pub height: u16,
    pub width: u16,
    pub channels: u16,
    /// `[3 + C, 4C]` row-major (input channel major), gate order i, j, f, o.
    pub lstm_w: Vec<f32>,
    pub lstm_b: Vec<f32>,
    /// `[C]`.
    pub disp_w: Vec<f32>,
    pub disp_b: f32,
    /// `[C, 6]`.
    pub pose_w: Vec<f32>,
    pub pose_b: [f32; 6],
    /// Blob intrinsics (edge convention, as the blob states them).
    pub intrinsics: Intrinsics,
    pub disp_a: f32,
    pub disp_bias: f32,
    pub pose_scale: [f32; 6],
}

impl TinyNet {
    /// A deterministic net with `c` channels whose depth follows image brightness and whose pose
    /// follows the image's mean colour, with memory through the LSTM.
    pub fn new(height: u16, width: u16, c: u16) -> Self {
        let cu = c as usize;
        let cin = 3 + cu;
        let mut lstm_w = vec![0.0f32; cin * 4 * cu];
        let mut seed = 0x1234_5678u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for v in lstm_w.iter_mut() {
            *v = 2.0 * rnd();
        }
        let mut lstm_b = vec![0.0f32; 4 * cu];
        for (k, v) in lstm_b.iter_mut().enumerate() {
            *v = 0.3 * rnd() + if k / cu == 2 { 1.0 } else { 0.0 };
        }
        let disp_w = (0..cu).map(|_| 3.0 * rnd()).collect();
        let pose_w = (0..cu * 6).map(|_| rnd()).collect();
        TinyNet {
            height,
            width,
            channels: c,
            lstm_w,
            lstm_b,
            disp_w,
            disp_b: 0.1,
            pose_w,
            pose_b: [0.01, -0.02, 0.03, 0.5, -0.25, 1.0],
            intrinsics: Intrinsics {
                fx: width as f32 / 2.0,
                fy: width as f32 / 2.0,
                // OpenCV convention: the centre of the first pixel is 0.
                cx: (width as f32 - 1.0) / 2.0,
                cy: (height as f32 - 1.0) / 2.0,
            },
            disp_a: 0.3,
            disp_bias: 0.005,
            pose_scale: [0.01, 0.01, 0.01, 1.0, 1.0, 1.0],
        }
    }

    /// The network as an IR graph: input, h and c (`C` channels), the gate workspace, disparity
    /// and pose, all `[H, W, *]` but the pose.
    pub fn graph(&self) -> Graph {
        let (h, w, c) = (self.height as usize, self.width as usize, self.channels as usize);
        let i = &self.intrinsics;
        let mut g = Graph { disp_ab: (self.disp_a, self.disp_bias), pose_scale: self.pose_scale, intrinsics: [i.fx, i.fy, i.cx, i.cy], ..Graph::default() };
        g.input = g.add_tensor("image", [h, w, 3], TensorRole::Input);
        let state_h = g.add_tensor("lstm0_h", [h, w, c], TensorRole::State);
        let state_c = g.add_tensor("lstm0_c", [h, w, c], TensorRole::State);
        g.states = vec![state_h, state_c];
        let gates = g.add_tensor("cell.gates", [h, w, 4 * c], TensorRole::Gates);
        g.disparity = g.add_tensor("disparity", [h, w, 1], TensorRole::Disparity);
        g.pose = g.add_tensor("pose", [1, 1, 6], TensorRole::Pose);
        let weights = |cin, cout, weight: &[f32], bias: &[f32]| {
            Some(IrWeights { kernel: 1, cin, cout, weight: weight.to_vec(), bias: bias.to_vec() })
        };
        let layer = |name: &str, op, inputs, outputs, weights| IrLayer {
            name: name.into(),
            op,
            act: Activation::None,
            stride: 1,
            pad: 0,
            inputs,
            outputs,
            weights,
        };
        g.layers = vec![
            layer(
                "cell",
                Op::ConvLstm,
                vec![g.input, state_h, state_c, gates],
                vec![state_h, state_c],
                weights(3 + c, 4 * c, &self.lstm_w, &self.lstm_b),
            ),
            layer(
                "disp",
                Op::DisparityHead,
                vec![state_h],
                vec![g.disparity],
                weights(c, 1, &self.disp_w, &[self.disp_b]),
            ),
            layer(
                "pose",
                Op::PoseHead,
                vec![state_h],
                vec![g.pose],
                weights(c, 6, &self.pose_w, &self.pose_b),
            ),
        ];
        g
    }

    /// The blob (written by `dsn_blob`), in 64-byte aligned storage.
    pub fn blob(&self) -> AlignedBlob {
        let g = self.graph();
        AlignedBlob::from_bytes(&write_f32(&g, &plan(&g)).expect("TinyNet is a valid network"))
    }
}

/// The blob bytes of a [`TinyNet::blob`] result.
pub fn blob_bytes(b: &AlignedBlob) -> &[u8] {
    b.bytes()
}

/// 64-byte aligned zeroed storage of at least `len` bytes.
pub fn arena(len: usize) -> Vec<Block64> {
    vec![Block64::default(); blocks_for(len)]
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Float (f64) reference of [`TinyNet`]: per-pixel state `h`, `c` `[P, C]`.
pub struct Reference<'n> {
    pub net: &'n TinyNet,
    pub h: Vec<f64>,
    pub c: Vec<f64>,
}

impl<'n> Reference<'n> {
    pub fn new(net: &'n TinyNet) -> Self {
        let n = net.height as usize * net.width as usize * net.channels as usize;
        Reference {
            net,
            h: vec![0.0; n],
            c: vec![0.0; n],
        }
    }

    pub fn reset(&mut self) {
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.c.iter_mut().for_each(|v| *v = 0.0);
    }

    /// One step on an RGB8 image `[H, W, 3]`; returns (disparity `[H, W]` 1/mm, raw pose).
    pub fn step(&mut self, rgb: &[u8]) -> (Vec<f64>, [f64; 6]) {
        let net = self.net;
        let cu = net.channels as usize;
        let px = net.height as usize * net.width as usize;
        let mut disp = vec![0.0; px];
        let mut pose_sum = [0.0f64; 6];
        for p in 0..px {
            let mut xin = vec![0.0f64; 3 + cu];
            for k in 0..3 {
                xin[k] = rgb[3 * p + k] as f64 / 255.0;
            }
            for k in 0..cu {
                xin[3 + k] = self.h[p * cu + k];
            }
            let mut g = vec![0.0f64; 4 * cu];
            for (o, gv) in g.iter_mut().enumerate() {
                *gv = net.lstm_b[o] as f64
                    + (0..3 + cu)
                        .map(|ci| xin[ci] * net.lstm_w[ci * 4 * cu + o] as f64)
                        .sum::<f64>();
            }
            for k in 0..cu {
                let (i, j, f, o) = (g[k], g[cu + k], g[2 * cu + k], g[3 * cu + k]);
                let cn = self.c[p * cu + k] * sigmoid(f) + sigmoid(i) * j.tanh();
                self.c[p * cu + k] = cn;
                self.h[p * cu + k] = cn.tanh() * sigmoid(o);
            }
            let hp = &self.h[p * cu..(p + 1) * cu];
            let v = net.disp_b as f64 + (0..cu).map(|k| hp[k] * net.disp_w[k] as f64).sum::<f64>();
            disp[p] = sigmoid(v) * net.disp_a as f64 + net.disp_bias as f64;
            for (q, s) in pose_sum.iter_mut().enumerate() {
                *s += net.pose_b[q] as f64
                    + (0..cu)
                        .map(|k| hp[k] * net.pose_w[k * 6 + q] as f64)
                        .sum::<f64>();
            }
        }
        let mut pose = [0.0; 6];
        for q in 0..6 {
            pose[q] = pose_sum[q] / px as f64 * net.pose_scale[q] as f64;
        }
        (disp, pose)
    }
}

/// BT.601 limited-range RGB to YCbCr, rounded (the encoder side of the plain conversion).
pub fn rgb_to_yuv(rgb: [u8; 3]) -> [u8; 3] {
    let (r, g, b) = (rgb[0] as f64, rgb[1] as f64, rgb[2] as f64);
    let y = 16.0 + (65.481 * r + 128.553 * g + 24.966 * b) / 255.0;
    let u = 128.0 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255.0;
    let v = 128.0 + (112.0 * r - 93.786 * g - 18.214 * b) / 255.0;
    [y, u, v].map(|c| c.round().clamp(0.0, 255.0) as u8)
}

/// Plain integer BT.601 limited-range YCbCr to RGB (the same matrix as the runtime states).
pub fn yuv_to_rgb_plain(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = y as i32 - 16;
    let d = u as i32 - 128;
    let e = v as i32 - 128;
    let cl = |x: i32| x.clamp(0, 255) as u8;
    [
        cl((298 * c + 409 * e + 128) >> 8),
        cl((298 * c - 100 * d - 208 * e + 128) >> 8),
        cl((298 * c + 516 * d + 128) >> 8),
    ]
}

/// A seeded RGB test image `[h, w, 3]` with smooth and sharp parts.
pub fn test_image(w: usize, h: usize, seed: u32) -> Vec<u8> {
    let mut img = vec![0u8; 3 * w * h];
    let mut s = seed;
    for y in 0..h {
        for x in 0..w {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let n = (s >> 27) as i32;
            let base = [
                (x * 255 / w.max(1)) as i32,
                (y * 255 / h.max(1)) as i32,
                if (x / 7 + y / 5) % 2 == 0 { 40 } else { 210 },
            ];
            for k in 0..3 {
                img[3 * (y * w + x) + k] = (base[k] + n - 16).clamp(0, 255) as u8;
            }
        }
    }
    img
}
