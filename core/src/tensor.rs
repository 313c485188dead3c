//! Tensor descriptors: what the blob's tensor table says about each tensor, and read-only views.
//!
//! Activations are laid out `[H, W, C]` (channels last, batch 1). Weights of convolutions are laid out
//! `[KH, KW, Cin, Cout]` so that the innermost loop of every kernel runs over output channels.

use crate::error::BlobError;

/// Element type of a tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    /// IEEE-754 binary32, little endian.
    F32,
    /// Signed 8-bit integer (quantized; see `scale` and `zero_point`).
    I8,
    /// Signed 16-bit integer (quantized).
    I16,
    /// IEEE-754 binary16, little endian.
    F16,
    /// Signed 32-bit integer (biases of quantized layers).
    I32,
}

impl DType {
    /// Size of one element in bytes.
    pub const fn size(self) -> usize {
        match self {
            DType::F32 | DType::I32 => 4,
            DType::I16 | DType::F16 => 2,
            DType::I8 => 1,
        }
    }
    /// The code stored in the blob.
    pub const fn code(self) -> u8 {
        match self {
            DType::F32 => 0,
            DType::I8 => 1,
            DType::I16 => 2,
            DType::F16 => 3,
            DType::I32 => 4,
        }
    }
    /// Decodes a blob code.
    pub const fn from_code(code: u8) -> Option<DType> {
        Some(match code {
            0 => DType::F32,
            1 => DType::I8,
            2 => DType::I16,
            3 => DType::F16,
            4 => DType::I32,
            _ => return None,
        })
    }
}

/// Where a tensor's bytes live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// In the blob's weight section (read only).
    Weights,
    /// In the arena's persistent region: ConvLSTM state kept across frames.
    Persistent,
    /// In the arena's scratch region: activations, reused by liveness within one step.
    Scratch,
}

impl Region {
    /// The code stored in the blob.
    pub const fn code(self) -> u8 {
        match self {
            Region::Weights => 0,
            Region::Persistent => 1,
            Region::Scratch => 2,
        }
    }
    /// Decodes a blob code.
    pub const fn from_code(code: u8) -> Option<Region> {
        Some(match code {
            0 => Region::Weights,
            1 => Region::Persistent,
            2 => Region::Scratch,
            _ => return None,
        })
    }
}

/// Size of one tensor record in the blob, bytes.
pub const TENSOR_RECORD_LEN: usize = 40;

/// One entry of the tensor table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TensorDesc {
    /// Where the bytes are.
    pub region: Region,
    /// Element type.
    pub dtype: DType,
    /// Dimensions, outermost first. Activations: `[H, W, C, 1]`; conv weights `[KH, KW, Cin, Cout]`;
    /// vectors `[N, 1, 1, 1]`. Unused trailing dimensions are 1.
    pub dims: [u16; 4],
    /// Byte offset inside its region (a multiple of 64).
    pub offset: u32,
    /// Length in bytes: the product of `dims` times the element size.
    pub len: u32,
    /// Quantization scale (real = scale * (q - zero_point)); 1.0 for float tensors.
    pub scale: f32,
    /// Quantization zero point; 0 for float tensors.
    pub zero_point: i32,
    /// Offset of the tensor's name in the string section.
    pub name_offset: u32,
    /// Length of the name in bytes (UTF-8).
    pub name_len: u16,
}

impl TensorDesc {
    /// Number of elements (the product of `dims`), or `None` if it overflows `usize`.
    pub fn elements(&self) -> Option<usize> {
        self.dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d as usize))
    }

    /// The activation shape `(H, W, C)` (the first three dims).
    pub fn hwc(&self) -> (usize, usize, usize) {
        (self.dims[0] as usize, self.dims[1] as usize, self.dims[2] as usize)
    }

    /// Writes the record's 40 bytes.
    pub fn encode(&self, out: &mut [u8; TENSOR_RECORD_LEN]) {
        out.fill(0);
        out[0] = self.region.code();
        out[1] = self.dtype.code();
        for (i, d) in self.dims.iter().enumerate() {
            out[4 + 2 * i..6 + 2 * i].copy_from_slice(&d.to_le_bytes());
        }
        out[12..16].copy_from_slice(&self.offset.to_le_bytes());
        out[16..20].copy_from_slice(&self.len.to_le_bytes());
        out[20..24].copy_from_slice(&self.scale.to_le_bytes());
        out[24..28].copy_from_slice(&self.zero_point.to_le_bytes());
        out[28..32].copy_from_slice(&self.name_offset.to_le_bytes());
        out[32..34].copy_from_slice(&self.name_len.to_le_bytes());
    }

    /// Reads a record; `index` is only used to name the record in errors.
    pub fn decode(index: usize, rec: &[u8]) -> Result<TensorDesc, BlobError> {
        let rec: &[u8; TENSOR_RECORD_LEN] =
            rec.try_into().map_err(|_| BlobError::Truncated { what: "tensor record" })?;
        let region = Region::from_code(rec[0]).ok_or(BlobError::BadTensor { index, why: "unknown region" })?;
        let dtype = DType::from_code(rec[1]).ok_or(BlobError::BadTensor { index, why: "unknown dtype" })?;
        let u16_at = |o: usize| u16::from_le_bytes([rec[o], rec[o + 1]]);
        let u32_at = |o: usize| u32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
        Ok(TensorDesc {
            region,
            dtype,
            dims: [u16_at(4), u16_at(6), u16_at(8), u16_at(10)],
            offset: u32_at(12),
            len: u32_at(16),
            scale: f32::from_bits(u32_at(20)),
            zero_point: u32_at(24) as i32,
            name_offset: u32_at(28),
            name_len: u16_at(32),
        })
    }
}

/// A read-only view of a tensor's elements, whatever its precision. [`TensorView::get`] gives every
/// element as a real number, so callers that only read outputs need not care about the precision.
#[derive(Clone, Copy, Debug)]
pub enum TensorView<'a> {
    /// f32 elements.
    F32(&'a [f32]),
    /// f16 elements (IEEE binary16).
    F16(&'a [half::f16]),
    /// int8 elements, real = `scale * (q - zero_point)`.
    I8 {
        /// The stored integers.
        data: &'a [i8],
        /// Real units per integer step.
        scale: f32,
        /// The integer that stands for 0.0.
        zero_point: i32,
    },
    /// int16 elements, real = `scale * (q - zero_point)` (the int8 contract's cell state: scale
    /// 2^-k, zero point 0).
    I16 {
        /// The stored integers.
        data: &'a [i16],
        /// Real units per integer step.
        scale: f32,
        /// The integer that stands for 0.0.
        zero_point: i32,
    },
}

impl<'a> TensorView<'a> {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            TensorView::F32(s) => s.len(),
            TensorView::F16(s) => s.len(),
            TensorView::I8 { data, .. } => data.len(),
            TensorView::I16 { data, .. } => data.len(),
        }
    }
    /// True when the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Element `i` as a real number (widened from f16, or dequantized as
    /// `scale * (q - zero_point)` computed in f32); `None` out of range.
    pub fn get(&self, i: usize) -> Option<f32> {
        match self {
            TensorView::F32(s) => s.get(i).copied(),
            TensorView::F16(s) => s.get(i).map(|v| v.to_f32()),
            TensorView::I8 { data, scale, zero_point } => data.get(i).map(|&q| scale * (q as i32 - zero_point) as f32),
            TensorView::I16 { data, scale, zero_point } => data.get(i).map(|&q| scale * (q as i32 - zero_point) as f32),
        }
    }
    /// The f32 elements, when the tensor is stored as f32.
    pub fn as_f32(&self) -> Option<&'a [f32]> {
        match self {
            TensorView::F32(s) => Some(s),
            _ => None,
        }
    }
    /// The element type of the stored data.
    pub fn dtype(&self) -> DType {
        match self {
            TensorView::F32(_) => DType::F32,
            TensorView::F16(_) => DType::F16,
            TensorView::I8 { .. } => DType::I8,
            TensorView::I16 { .. } => DType::I16,
        }
    }
}
