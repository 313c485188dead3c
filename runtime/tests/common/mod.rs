//! Shared test helpers: a small recurrent network written as a real blob (so the pipeline runs on
//! the actual core), a float reference of that network, and plain pixel-format encoders.
#![allow(dead_code)]

use dsn_core::blob::{Header, Meta, ALIGN, HEADER_LEN, META_LEN, VERSION};
use dsn_core::layer::{LAYER_RECORD_LEN, NO_TENSOR};
use dsn_core::tensor::TENSOR_RECORD_LEN;
use dsn_core::{
    as_bytes, as_bytes_mut, blocks_for, Activation, Block64, DType, Intrinsics, LayerDesc, Op,
    Precision, Region, TensorDesc,
};

fn up(n: usize) -> usize {
    n.div_ceil(ALIGN) * ALIGN
}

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

    /// The blob, in 64-byte aligned storage; the second value is its length in bytes.
    pub fn blob(&self) -> (Vec<Block64>, usize) {
        let (h, w, c) = (self.height, self.width, self.channels);
        let (hu, wu, cu) = (h as usize, w as usize, c as usize);
        let px = hu * wu;
        // Arena tensors.
        let input_len = px * 3 * 4;
        let h_len = px * cu * 4;
        let gates_len = px * 4 * cu * 4;
        let disp_len = px * 4;
        let pose_len = 6 * 4;
        let s_input = 0;
        let s_gates = up(input_len);
        let s_disp = s_gates + up(gates_len);
        let s_pose = s_disp + up(disp_len);
        let scratch_len = s_pose + up(pose_len);
        let p_h = 0;
        let p_c = up(h_len);
        let persistent_len = p_c + up(h_len);
        // Weights.
        let mut weights: Vec<u8> = Vec::new();
        let mut put = |vals: &[f32]| -> (u32, u32) {
            let off = up(weights.len());
            weights.resize(off, 0);
            for v in vals {
                weights.extend_from_slice(&v.to_le_bytes());
            }
            (off as u32, (vals.len() * 4) as u32)
        };
        let lw = put(&self.lstm_w);
        let lb = put(&self.lstm_b);
        let dw = put(&self.disp_w);
        let db = put(&[self.disp_b]);
        let pw = put(&self.pose_w);
        let pb = put(&self.pose_b);
        let weights_len = up(weights.len());
        weights.resize(weights_len, 0);

        let t = |region, dims: [u16; 4], offset: usize, len: usize| TensorDesc {
            region,
            dtype: DType::F32,
            dims,
            offset: offset as u32,
            len: len as u32,
            scale: 1.0,
            zero_point: 0,
            name_offset: 0,
            name_len: 0,
        };
        let wt = |dims: [u16; 4], (off, len): (u32, u32)| {
            t(Region::Weights, dims, off as usize, len as usize)
        };
        let tensors = [
            t(Region::Scratch, [h, w, 3, 1], s_input, input_len), // 0 input
            t(Region::Persistent, [h, w, c, 1], p_h, h_len),      // 1 h
            t(Region::Persistent, [h, w, c, 1], p_c, h_len),      // 2 c
            t(Region::Scratch, [h, w, 4 * c, 1], s_gates, gates_len), // 3 gates
            t(Region::Scratch, [h, w, 1, 1], s_disp, disp_len),   // 4 disparity
            t(Region::Scratch, [1, 1, 6, 1], s_pose, pose_len),   // 5 pose
            wt([1, 1, 3 + c, 4 * c], lw),                         // 6
            wt([4 * c, 1, 1, 1], lb),                             // 7
            wt([1, 1, c, 1], dw),                                 // 8
            wt([1, 1, 1, 1], db),                                 // 9
            wt([1, 1, c, 6], pw),                                 // 10
            wt([6, 1, 1, 1], pb),                                 // 11
        ];
        let layer = |op, inputs: [u16; 4], outputs: [u16; 2], weight, bias| LayerDesc {
            op,
            precision: Precision::F32,
            act: Activation::None,
            kernel: 1,
            stride: 1,
            pad: 0,
            inputs,
            outputs,
            weight,
            bias,
            name_offset: 0,
            name_len: 0,
            packed: NO_TENSOR,
        };
        let n = NO_TENSOR;
        let layers = [
            layer(Op::ConvLstm, [0, 1, 2, 3], [1, 2], 6, 7),
            layer(Op::DisparityHead, [1, n, n, n], [4, n], 8, 9),
            layer(Op::PoseHead, [1, n, n, n], [5, n], 10, 11),
        ];
        let meta = Meta {
            input_height: h,
            input_width: w,
            input_channels: 3,
            intrinsics: self.intrinsics,
            disp_a: self.disp_a,
            disp_b: self.disp_bias,
            pose_scale: self.pose_scale,
            input_tensor: 0,
            disparity_tensor: 4,
            pose_tensor: 5,
            state_count: 2,
            frame_interval_us: 0,
            max_stride: 0,
        };
        let meta_offset = HEADER_LEN;
        let tensors_offset = up(meta_offset + META_LEN);
        let layers_offset = up(tensors_offset + tensors.len() * TENSOR_RECORD_LEN);
        let strings_offset = up(layers_offset + layers.len() * LAYER_RECORD_LEN);
        let strings_len = 64;
        let weights_offset = up(strings_offset + strings_len);
        let total = weights_offset + weights_len;
        let mut blocks = vec![Block64::default(); blocks_for(total)];
        let bytes = &mut as_bytes_mut(&mut blocks)[..total];
        let mut m = [0u8; META_LEN];
        meta.encode(&mut m);
        bytes[meta_offset..meta_offset + META_LEN].copy_from_slice(&m);
        for (i, td) in tensors.iter().enumerate() {
            let mut r = [0u8; TENSOR_RECORD_LEN];
            td.encode(&mut r);
            let o = tensors_offset + i * TENSOR_RECORD_LEN;
            bytes[o..o + TENSOR_RECORD_LEN].copy_from_slice(&r);
        }
        for (i, l) in layers.iter().enumerate() {
            let mut r = [0u8; LAYER_RECORD_LEN];
            l.encode(&mut r);
            let o = layers_offset + i * LAYER_RECORD_LEN;
            bytes[o..o + LAYER_RECORD_LEN].copy_from_slice(&r);
        }
        bytes[weights_offset..total].copy_from_slice(&weights);
        let mut header = Header {
            version: VERSION,
            total_len: total as u32,
            crc32: 0,
            meta_offset: meta_offset as u32,
            tensors_offset: tensors_offset as u32,
            tensor_count: tensors.len() as u32,
            layers_offset: layers_offset as u32,
            layer_count: layers.len() as u32,
            strings_offset: strings_offset as u32,
            strings_len: strings_len as u32,
            weights_offset: weights_offset as u32,
            weights_len: weights_len as u32,
            persistent_len: persistent_len as u32,
            scratch_len: scratch_len as u32,
        };
        header.crc32 = dsn_core::crc32::crc32(&bytes[HEADER_LEN..]);
        let mut hb = [0u8; HEADER_LEN];
        header.encode(&mut hb);
        bytes[..HEADER_LEN].copy_from_slice(&hb);
        (blocks, total)
    }
}

/// The blob bytes of a [`TinyNet::blob`] result.
pub fn blob_bytes(b: &(Vec<Block64>, usize)) -> &[u8] {
    &as_bytes(&b.0)[..b.1]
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
