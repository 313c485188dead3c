//! Layer descriptors: what the blob's layer table says about each step of the graph.

use crate::error::BlobError;

/// "No tensor" in a tensor slot of a layer record.
pub const NO_TENSOR: u16 = 0xFFFF;

/// Size of one layer record in the blob, bytes.
pub const LAYER_RECORD_LEN: usize = 40;
/// Layer record byte 6, bit 0: the record's bytes 34..36 name a packed weight tensor.
pub const FLAG_PACKED: u8 = 1;

/// What a layer computes. Slots: `inputs[..]`, `outputs[..]`, `weight`, `bias` of [`LayerDesc`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// 2-D convolution, "same" padding `pad` = kernel / 2, stride 1 or 2, fused activation.
    /// inputs: `[x]`; outputs: `[y]`; weight `[K, K, Cin, Cout]`, bias `[Cout]`.
    Conv,
    /// Transposed convolution (kernel 3, stride 2, padding `pad`), the output cropped to the output
    /// tensor's size (the skip it is concatenated with), fused activation.
    /// inputs: `[x]`; outputs: `[y]`; weight `[K, K, Cin, Cout]`, bias `[Cout]`.
    ConvTranspose,
    /// Channel concat of two tensors of the same height and width. inputs: `[a, b]`; outputs: `[y]`.
    Concat,
    /// Elementwise activation (ReLU, LeakyReLU, sigmoid, tanh). inputs: `[x]`; outputs: `[y]`.
    Activation,
    /// ConvLSTM cell, gate order i, j, f, o: `g = conv([x, h])`, `c' = c*sigmoid(f) + sigmoid(i)*tanh(j)`,
    /// `h' = tanh(c')*sigmoid(o)`. inputs: `[x, h, c, gates]` (h and c persistent, updated in place;
    /// gates a scratch `[H, W, 4C]`); outputs: `[h, c]`; weight `[K, K, Cx + C, 4C]`, bias `[4C]`.
    ConvLstm,
    /// Disparity head: conv, then `sigmoid(v) * a + b` with a, b from the model metadata (1/mm).
    /// inputs: `[x]`; outputs: `[disparity [H, W, 1]]`; weight `[K, K, Cin, 1]`, bias `[1]`.
    DisparityHead,
    /// Pose head: 1x1 conv to 6 channels, spatial mean, times the metadata's pose scale.
    /// inputs: `[x]`; outputs: `[pose [1, 1, 6]]`; weight `[1, 1, Cin, 6]`, bias `[6]`.
    PoseHead,
}

impl Op {
    /// The code stored in the blob.
    pub const fn code(self) -> u8 {
        match self {
            Op::Conv => 1,
            Op::ConvTranspose => 2,
            Op::Concat => 3,
            Op::Activation => 4,
            Op::ConvLstm => 5,
            Op::DisparityHead => 6,
            Op::PoseHead => 7,
        }
    }
    /// Decodes a blob code.
    pub const fn from_code(code: u8) -> Option<Op> {
        Some(match code {
            1 => Op::Conv,
            2 => Op::ConvTranspose,
            3 => Op::Concat,
            4 => Op::Activation,
            5 => Op::ConvLstm,
            6 => Op::DisparityHead,
            7 => Op::PoseHead,
            _ => return None,
        })
    }
    /// A short lowercase name, as `inspect` prints it.
    pub const fn name(self) -> &'static str {
        match self {
            Op::Conv => "conv",
            Op::ConvTranspose => "conv_transpose",
            Op::Concat => "concat",
            Op::Activation => "activation",
            Op::ConvLstm => "conv_lstm",
            Op::DisparityHead => "disparity_head",
            Op::PoseHead => "pose_head",
        }
    }
}

/// The arithmetic a layer runs in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// f32 reference arithmetic.
    F32,
    /// int8 weights and activations (the numeric contract's int8 rules).
    I8,
    /// f16 storage with f32 accumulation.
    F16,
}

impl Precision {
    /// The code stored in the blob.
    pub const fn code(self) -> u8 {
        match self {
            Precision::F32 => 0,
            Precision::I8 => 1,
            Precision::F16 => 2,
        }
    }
    /// Decodes a blob code.
    pub const fn from_code(code: u8) -> Option<Precision> {
        Some(match code {
            0 => Precision::F32,
            1 => Precision::I8,
            2 => Precision::F16,
            _ => return None,
        })
    }
    /// A short lowercase name.
    pub const fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::I8 => "int8",
            Precision::F16 => "f16",
        }
    }
}

/// An activation function, fused into a layer's output or run by [`Op::Activation`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    /// Identity.
    None,
    /// max(x, 0).
    Relu,
    /// x for x >= 0, slope * x below.
    LeakyRelu(f32),
    /// 1 / (1 + e^-x).
    Sigmoid,
    /// tanh(x).
    Tanh,
}

impl Activation {
    fn code(self) -> u8 {
        match self {
            Activation::None => 0,
            Activation::Relu => 1,
            Activation::LeakyRelu(_) => 2,
            Activation::Sigmoid => 3,
            Activation::Tanh => 4,
        }
    }
    fn slope(self) -> f32 {
        match self {
            Activation::LeakyRelu(s) => s,
            _ => 0.0,
        }
    }
    fn from_code(code: u8, slope: f32) -> Option<Activation> {
        Some(match code {
            0 => Activation::None,
            1 => Activation::Relu,
            2 => Activation::LeakyRelu(slope),
            3 => Activation::Sigmoid,
            4 => Activation::Tanh,
            _ => return None,
        })
    }
    /// A short lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Activation::None => "none",
            Activation::Relu => "relu",
            Activation::LeakyRelu(_) => "leaky_relu",
            Activation::Sigmoid => "sigmoid",
            Activation::Tanh => "tanh",
        }
    }
}

/// One entry of the layer table. Layers run in table order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerDesc {
    /// What it computes.
    pub op: Op,
    /// Its arithmetic.
    pub precision: Precision,
    /// Fused output activation (or the function of an [`Op::Activation`] layer).
    pub act: Activation,
    /// Kernel size (1, 3, 5 or 7); 0 for ops without one.
    pub kernel: u8,
    /// Stride (1 or 2); 0 for ops without one.
    pub stride: u8,
    /// Padding on the top and left, pixels.
    pub pad: u8,
    /// Input tensor indices; unused slots hold [`NO_TENSOR`].
    pub inputs: [u16; 4],
    /// Output tensor indices; unused slots hold [`NO_TENSOR`].
    pub outputs: [u16; 2],
    /// Weight tensor index or [`NO_TENSOR`].
    pub weight: u16,
    /// Bias tensor index or [`NO_TENSOR`].
    pub bias: u16,
    /// Offset of the layer's name in the string section.
    pub name_offset: u32,
    /// Length of the name in bytes (UTF-8).
    pub name_len: u16,
    /// The int8 weights again in the packed tile layout ([`crate::kernels::packed`]), a tensor
    /// index, or [`NO_TENSOR`] when the layer has none (record byte 6 bit 0 says it is present; the
    /// index is at byte 34).
    pub packed: u16,
}

impl LayerDesc {
    /// Writes the record's 40 bytes.
    pub fn encode(&self, out: &mut [u8; LAYER_RECORD_LEN]) {
        out.fill(0);
        out[0] = self.op.code();
        out[1] = self.precision.code();
        out[2] = self.act.code();
        out[3] = self.kernel;
        out[4] = self.stride;
        out[5] = self.pad;
        for (i, t) in self.inputs.iter().enumerate() {
            out[8 + 2 * i..10 + 2 * i].copy_from_slice(&t.to_le_bytes());
        }
        for (i, t) in self.outputs.iter().enumerate() {
            out[16 + 2 * i..18 + 2 * i].copy_from_slice(&t.to_le_bytes());
        }
        out[20..22].copy_from_slice(&self.weight.to_le_bytes());
        out[22..24].copy_from_slice(&self.bias.to_le_bytes());
        out[24..28].copy_from_slice(&self.act.slope().to_le_bytes());
        out[28..32].copy_from_slice(&self.name_offset.to_le_bytes());
        out[32..34].copy_from_slice(&self.name_len.to_le_bytes());
        if self.packed != NO_TENSOR {
            out[6] = FLAG_PACKED;
            out[34..36].copy_from_slice(&self.packed.to_le_bytes());
        }
    }

    /// Reads a record; `index` is only used to name the record in errors.
    pub fn decode(index: usize, rec: &[u8]) -> Result<LayerDesc, BlobError> {
        let rec: &[u8; LAYER_RECORD_LEN] =
            rec.try_into().map_err(|_| BlobError::Truncated { what: "layer record" })?;
        let u16_at = |o: usize| u16::from_le_bytes([rec[o], rec[o + 1]]);
        let u32_at = |o: usize| u32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
        let op = Op::from_code(rec[0]).ok_or(BlobError::BadLayer { index, why: "unknown op" })?;
        let precision =
            Precision::from_code(rec[1]).ok_or(BlobError::BadLayer { index, why: "unknown precision" })?;
        let slope = f32::from_bits(u32_at(24));
        let act = Activation::from_code(rec[2], slope)
            .ok_or(BlobError::BadLayer { index, why: "unknown activation" })?;
        if rec[6] & !FLAG_PACKED != 0 || rec[7] != 0 {
            return Err(BlobError::BadLayer { index, why: "unknown flags" });
        }
        let packed = if rec[6] & FLAG_PACKED != 0 { u16_at(34) } else { NO_TENSOR };
        Ok(LayerDesc {
            op,
            precision,
            act,
            kernel: rec[3],
            stride: rec[4],
            pad: rec[5],
            inputs: [u16_at(8), u16_at(10), u16_at(12), u16_at(14)],
            outputs: [u16_at(16), u16_at(18)],
            weight: u16_at(20),
            bias: u16_at(22),
            name_offset: u32_at(28),
            name_len: u16_at(32),
            packed,
        })
    }
}
