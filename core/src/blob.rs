//! Blob format v1: parsed in place from `&[u8]` and validated completely before anything is trusted.
//!
//! Layout (all integers little endian; docs/blob-format.md is the full description):
//! header (128 bytes) | metadata (128) | tensor table | layer table | strings | weights, each section
//! starting at a multiple of 64 bytes from the blob's start, the weights last. The header's CRC32 covers
//! every byte after the header.

use crate::crc32::crc32;
use crate::error::BlobError;
use crate::layer::{Activation, LayerDesc, Op, Precision, LAYER_RECORD_LEN, NO_TENSOR};
use crate::tensor::{DType, Region, TensorDesc, TENSOR_RECORD_LEN};

/// The first eight bytes of every blob.
pub const MAGIC: [u8; 8] = *b"DSNBLOB\0";
/// The format version this build reads and writes.
pub const VERSION: u32 = 1;
/// Length of the header, bytes.
pub const HEADER_LEN: usize = 128;
/// Length of the metadata section, bytes.
pub const META_LEN: usize = 128;
/// Alignment of every section and every tensor, bytes.
pub const ALIGN: usize = 64;

/// Rounds `n` up to a multiple of [`ALIGN`] (saturating).
pub const fn align_up(n: usize) -> usize {
    n.saturating_add(ALIGN - 1) / ALIGN * ALIGN
}

/// Offsets and sizes of the sections, as the header states them. All values in bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// Format version.
    pub version: u32,
    /// Length of the whole blob.
    pub total_len: u32,
    /// CRC32 of bytes `[HEADER_LEN, total_len)`.
    pub crc32: u32,
    /// Metadata section offset (its length is [`META_LEN`]).
    pub meta_offset: u32,
    /// Tensor table offset.
    pub tensors_offset: u32,
    /// Number of tensor records.
    pub tensor_count: u32,
    /// Layer table offset.
    pub layers_offset: u32,
    /// Number of layer records.
    pub layer_count: u32,
    /// String section offset.
    pub strings_offset: u32,
    /// String section length.
    pub strings_len: u32,
    /// Weight section offset.
    pub weights_offset: u32,
    /// Weight section length.
    pub weights_len: u32,
    /// Size of the arena's persistent region (ConvLSTM state).
    pub persistent_len: u32,
    /// Size of the arena's scratch region.
    pub scratch_len: u32,
}

impl Header {
    /// Writes the 128 header bytes (the CRC as stored in `self.crc32`).
    pub fn encode(&self, out: &mut [u8; HEADER_LEN]) {
        out.fill(0);
        out[0..8].copy_from_slice(&MAGIC);
        let fields = [
            self.version,
            HEADER_LEN as u32,
            self.total_len,
            self.crc32,
            self.meta_offset,
            META_LEN as u32,
            self.tensors_offset,
            self.tensor_count,
            self.layers_offset,
            self.layer_count,
            self.strings_offset,
            self.strings_len,
            self.weights_offset,
            self.weights_len,
            self.persistent_len,
            self.scratch_len,
        ];
        for (i, v) in fields.iter().enumerate() {
            out[8 + 4 * i..12 + 4 * i].copy_from_slice(&v.to_le_bytes());
        }
    }

    fn decode(bytes: &[u8]) -> Result<Header, BlobError> {
        let h = bytes.get(..HEADER_LEN).ok_or(BlobError::Truncated { what: "header" })?;
        if h[0..8] != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let f = |i: usize| u32::from_le_bytes([h[8 + 4 * i], h[9 + 4 * i], h[10 + 4 * i], h[11 + 4 * i]]);
        let version = f(0);
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion(version));
        }
        if f(1) as usize != HEADER_LEN {
            return Err(BlobError::BadSection { what: "header" });
        }
        if f(5) as usize != META_LEN {
            return Err(BlobError::BadSection { what: "metadata" });
        }
        if h[72..].iter().any(|&b| b != 0) {
            return Err(BlobError::BadSection { what: "header (reserved bytes not zero)" });
        }
        Ok(Header {
            version,
            total_len: f(2),
            crc32: f(3),
            meta_offset: f(4),
            tensors_offset: f(6),
            tensor_count: f(7),
            layers_offset: f(8),
            layer_count: f(9),
            strings_offset: f(10),
            strings_len: f(11),
            weights_offset: f(12),
            weights_len: f(13),
            persistent_len: f(14),
            scratch_len: f(15),
        })
    }
}

/// The camera the model was trained with: pinhole intrinsics at the model's input size, pixels, in the
/// OpenCV convention (pixel centres at integer coordinates: a centred principal point of a 256-wide
/// input is 127.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point x (column), pixels, 0 at the centre of the first column.
    pub cx: f32,
    /// Principal point y (row), pixels, 0 at the centre of the first row.
    pub cy: f32,
}

/// Model metadata: what the runtime needs to feed the network and read its outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Meta {
    /// Input height, pixels (rows).
    pub input_height: u16,
    /// Input width, pixels (columns).
    pub input_width: u16,
    /// Input channels (3: RGB).
    pub input_channels: u16,
    /// The training camera's intrinsics at the input size.
    pub intrinsics: Intrinsics,
    /// Disparity affine: disparity = sigmoid(x) * `disp_a` + `disp_b`, in 1/mm.
    pub disp_a: f32,
    /// See `disp_a`; 1/mm.
    pub disp_b: f32,
    /// Pose output scale: rx, ry, rz (rad per unit), tx, ty, tz (mm per unit).
    pub pose_scale: [f32; 6],
    /// Index of the input tensor (`[H, W, 3]`, RGB in [0, 1]).
    pub input_tensor: u16,
    /// Index of the disparity tensor (`[H, W, 1]`, 1/mm).
    pub disparity_tensor: u16,
    /// Index of the pose tensor (`[1, 1, 6]`).
    pub pose_tensor: u16,
    /// Number of state tensors (the persistent ones, in table order: h0, c0, h1, c1, ...).
    pub state_count: u16,
    /// The frame spacing of the training videos, microseconds (33,333 for 30 fps); 0 = not
    /// stated (read as 30 fps).
    pub frame_interval_us: u32,
    /// The largest frame stride the model was trained on: it was shown every frame, every
    /// second, ... up to every `max_stride`-th frame of those videos, so a board may decimate its
    /// camera that far; 0 = not stated (read as 1, every frame).
    pub max_stride: u16,
}

impl Meta {
    /// Writes the 128 metadata bytes.
    pub fn encode(&self, out: &mut [u8; META_LEN]) {
        out.fill(0);
        out[0..2].copy_from_slice(&self.input_height.to_le_bytes());
        out[2..4].copy_from_slice(&self.input_width.to_le_bytes());
        out[4..6].copy_from_slice(&self.input_channels.to_le_bytes());
        let i = self.intrinsics;
        let floats = [i.fx, i.fy, i.cx, i.cy, self.disp_a, self.disp_b];
        for (k, v) in floats.iter().chain(self.pose_scale.iter()).enumerate() {
            out[8 + 4 * k..12 + 4 * k].copy_from_slice(&v.to_le_bytes());
        }
        out[56..58].copy_from_slice(&self.input_tensor.to_le_bytes());
        out[58..60].copy_from_slice(&self.disparity_tensor.to_le_bytes());
        out[60..62].copy_from_slice(&self.pose_tensor.to_le_bytes());
        out[62..64].copy_from_slice(&self.state_count.to_le_bytes());
        out[64..68].copy_from_slice(&self.frame_interval_us.to_le_bytes());
        out[68..70].copy_from_slice(&self.max_stride.to_le_bytes());
    }

    /// The training videos' frame spacing in microseconds ([`Meta::frame_interval_us`], 30 fps
    /// when not stated).
    pub fn frame_interval_us_or_default(&self) -> u32 {
        if self.frame_interval_us == 0 {
            33_333
        } else {
            self.frame_interval_us
        }
    }

    /// The largest trained frame stride ([`Meta::max_stride`], 1 when not stated).
    pub fn max_stride_or_default(&self) -> u16 {
        self.max_stride.max(1)
    }

    fn decode(m: &[u8]) -> Result<Meta, BlobError> {
        let m: &[u8; META_LEN] = m.try_into().map_err(|_| BlobError::Truncated { what: "metadata" })?;
        let u16_at = |o: usize| u16::from_le_bytes([m[o], m[o + 1]]);
        let f = |k: usize| f32::from_le_bytes([m[8 + 4 * k], m[9 + 4 * k], m[10 + 4 * k], m[11 + 4 * k]]);
        if m[6..8].iter().chain(m[70..].iter()).any(|&b| b != 0) {
            return Err(BlobError::BadMeta { why: "reserved bytes not zero" });
        }
        Ok(Meta {
            input_height: u16_at(0),
            input_width: u16_at(2),
            input_channels: u16_at(4),
            intrinsics: Intrinsics { fx: f(0), fy: f(1), cx: f(2), cy: f(3) },
            disp_a: f(4),
            disp_b: f(5),
            pose_scale: [f(6), f(7), f(8), f(9), f(10), f(11)],
            input_tensor: u16_at(56),
            disparity_tensor: u16_at(58),
            pose_tensor: u16_at(60),
            state_count: u16_at(62),
            frame_interval_us: u32::from_le_bytes([m[64], m[65], m[66], m[67]]),
            max_stride: u16_at(68),
        })
    }
}

/// A parsed, validated model blob. Cheap to copy: it only holds slices into the caller's bytes.
#[derive(Clone, Copy, Debug)]
pub struct Model<'a> {
    header: Header,
    meta: Meta,
    tensors: &'a [u8],
    layers: &'a [u8],
    strings: &'a [u8],
    weights: &'a [u8],
}

/// Returns `bytes[offset .. offset + len]` or an error naming the section.
fn section<'a>(bytes: &'a [u8], offset: u32, len: usize, what: &'static str) -> Result<&'a [u8], BlobError> {
    let start = offset as usize;
    if !start.is_multiple_of(ALIGN) || start < HEADER_LEN {
        return Err(BlobError::BadSection { what });
    }
    let end = start.checked_add(len).ok_or(BlobError::BadSection { what })?;
    bytes.get(start..end).ok_or(BlobError::BadSection { what })
}

impl<'a> Model<'a> {
    /// Parses and validates a blob in place. `bytes` must start at a 64-byte aligned address (use
    /// [`crate::AlignedBytes`] or a page-aligned file mapping) and hold exactly one blob.
    ///
    /// Checks, in order: header, length, CRC32, section bounds, metadata, every tensor record, every
    /// layer record (shapes, kernels, precisions, dataflow) and that no two tensors alive at the same
    /// time share arena bytes. Never panics, whatever the bytes.
    pub fn parse(bytes: &'a [u8]) -> Result<Model<'a>, BlobError> {
        let header = Header::decode(bytes)?;
        if header.total_len as usize != bytes.len() {
            return Err(BlobError::LengthMismatch { header: header.total_len, actual: bytes.len() });
        }
        let actual = crc32(&bytes[HEADER_LEN..]);
        if actual != header.crc32 {
            return Err(BlobError::BadChecksum { expected: header.crc32, actual });
        }
        if !(bytes.as_ptr() as usize).is_multiple_of(ALIGN) {
            return Err(BlobError::Misaligned);
        }
        let tensors_len = (header.tensor_count as usize)
            .checked_mul(TENSOR_RECORD_LEN)
            .ok_or(BlobError::BadSection { what: "tensor table" })?;
        let layers_len = (header.layer_count as usize)
            .checked_mul(LAYER_RECORD_LEN)
            .ok_or(BlobError::BadSection { what: "layer table" })?;
        // Sections in their fixed order, none overlapping the next.
        let order = [
            (header.meta_offset, META_LEN, "metadata"),
            (header.tensors_offset, tensors_len, "tensor table"),
            (header.layers_offset, layers_len, "layer table"),
            (header.strings_offset, header.strings_len as usize, "strings"),
            (header.weights_offset, header.weights_len as usize, "weights"),
        ];
        let mut end_of_previous = HEADER_LEN;
        for &(offset, len, what) in &order {
            section(bytes, offset, len, what)?;
            if (offset as usize) < end_of_previous {
                return Err(BlobError::BadSection { what });
            }
            end_of_previous = offset as usize + len;
        }
        let meta = Meta::decode(section(bytes, header.meta_offset, META_LEN, "metadata")?)?;
        let model = Model {
            header,
            meta,
            tensors: section(bytes, header.tensors_offset, tensors_len, "tensor table")?,
            layers: section(bytes, header.layers_offset, layers_len, "layer table")?,
            strings: section(bytes, header.strings_offset, header.strings_len as usize, "strings")?,
            weights: section(bytes, header.weights_offset, header.weights_len as usize, "weights")?,
        };
        crate::validate::validate(&model)?;
        Ok(model)
    }

    /// The header as stored.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The model metadata.
    pub fn meta(&self) -> &Meta {
        &self.meta
    }

    /// Number of tensors in the table.
    pub fn tensor_count(&self) -> usize {
        self.header.tensor_count as usize
    }

    /// Number of layers in the table.
    pub fn layer_count(&self) -> usize {
        self.header.layer_count as usize
    }

    /// Decodes tensor record `i`.
    pub fn tensor(&self, i: usize) -> Result<TensorDesc, BlobError> {
        let start = i.checked_mul(TENSOR_RECORD_LEN).ok_or(BlobError::BadTensor { index: i, why: "index" })?;
        let rec = self
            .tensors
            .get(start..start + TENSOR_RECORD_LEN)
            .ok_or(BlobError::BadTensor { index: i, why: "no such tensor" })?;
        TensorDesc::decode(i, rec)
    }

    /// Decodes layer record `i`.
    pub fn layer(&self, i: usize) -> Result<LayerDesc, BlobError> {
        let start = i.checked_mul(LAYER_RECORD_LEN).ok_or(BlobError::BadLayer { index: i, why: "index" })?;
        let rec = self
            .layers
            .get(start..start + LAYER_RECORD_LEN)
            .ok_or(BlobError::BadLayer { index: i, why: "no such layer" })?;
        LayerDesc::decode(i, rec)
    }

    /// A name from the string section ("" if the range is not valid UTF-8 inside the section; the
    /// validator rejects such blobs, so a parsed model always has real names).
    pub fn name(&self, offset: u32, len: u16) -> &'a str {
        let start = offset as usize;
        self.strings
            .get(start..start + len as usize)
            .and_then(|b| core::str::from_utf8(b).ok())
            .unwrap_or("")
    }

    /// The name of tensor `i` (its ONNX value name).
    pub fn tensor_name(&self, i: usize) -> &'a str {
        self.tensor(i).map(|t| self.name(t.name_offset, t.name_len)).unwrap_or("")
    }

    /// The name of layer `i` (the ONNX node it came from).
    pub fn layer_name(&self, i: usize) -> &'a str {
        self.layer(i).map(|l| self.name(l.name_offset, l.name_len)).unwrap_or("")
    }

    /// The raw bytes of a weight-region tensor.
    pub fn weight_bytes(&self, t: &TensorDesc) -> Option<&'a [u8]> {
        if t.region != Region::Weights {
            return None;
        }
        let start = t.offset as usize;
        self.weights.get(start..start.checked_add(t.len as usize)?)
    }

    /// The elements of an f32 weight-region tensor.
    pub fn weight_f32(&self, t: &TensorDesc) -> Option<&'a [f32]> {
        if t.dtype != DType::F32 {
            return None;
        }
        bytemuck::try_cast_slice(self.weight_bytes(t)?).ok()
    }

    /// Bytes of the arena's persistent region (ConvLSTM state).
    pub fn persistent_len(&self) -> usize {
        self.header.persistent_len as usize
    }

    /// Bytes of the arena's scratch region.
    pub fn scratch_len(&self) -> usize {
        self.header.scratch_len as usize
    }

    /// Offset of the scratch region inside the arena: the persistent length rounded up to 64.
    pub fn scratch_base(&self) -> usize {
        align_up(self.persistent_len())
    }

    /// Bytes of the arena's tensors, as the quantizer planned them: persistent (rounded up to 64)
    /// plus scratch. The same on every target.
    pub fn tensor_arena_len(&self) -> usize {
        self.scratch_base().saturating_add(self.scratch_len())
    }

    /// Offset of the kernels' scratch inside the arena: [`Self::tensor_arena_len`] rounded up to 64.
    pub fn kernel_scratch_base(&self) -> usize {
        align_up(self.tensor_arena_len())
    }

    /// Arena bytes an [`crate::Executor`] needs to run a step on any kernel tier of this target
    /// with one part at a time ([`crate::Sequential`]): the tensors, then one kernel scratch of
    /// [`crate::kernels::tier::MAX_SCRATCH_BYTES`] (64 KiB on a Cortex-M, the portable tier's).
    pub fn arena_len(&self) -> usize {
        self.arena_len_for(1)
    }

    /// [`Self::arena_len`] for a [`crate::Parallel`] that runs up to `parts` parts of a layer at
    /// once (clamped to 1 ..= [`crate::parallel::MAX_PARTS`]): one kernel scratch per part. An
    /// executor given fewer splits layers into as many parts as its arena holds scratches for.
    pub fn arena_len_for(&self, parts: usize) -> usize {
        let parts = parts.clamp(1, crate::parallel::MAX_PARTS);
        self.kernel_scratch_base().saturating_add(parts.saturating_mul(crate::kernels::tier::MAX_SCRATCH_BYTES))
    }

    /// Parameter count of layer `i` (weights plus biases).
    pub fn layer_params(&self, i: usize) -> usize {
        let Ok(l) = self.layer(i) else { return 0 };
        let count = |t: u16| {
            if t == NO_TENSOR {
                0
            } else {
                self.tensor(t as usize).ok().and_then(|d| d.elements()).unwrap_or(0)
            }
        };
        count(l.weight) + count(l.bias)
    }

    /// Multiply-accumulates of layer `i` for one step (convolution taps; 0 for data movement).
    /// Transposed convs count input pixels x K x K x Cin x Cout, as frameworks usually do.
    pub fn layer_macs(&self, i: usize) -> u64 {
        let Ok(l) = self.layer(i) else { return 0 };
        let Ok(w) = self.tensor(l.weight as usize) else { return 0 };
        let taps = w.elements().unwrap_or(0) as u64; // K*K*Cin*Cout
        let px = |t: u16| self.tensor(t as usize).map(|d| d.dims[0] as u64 * d.dims[1] as u64).unwrap_or(0);
        match l.op {
            Op::Conv | Op::DisparityHead => taps * px(l.outputs[0]),
            Op::PoseHead => taps * px(l.inputs[0]),
            Op::ConvLstm => taps * px(l.inputs[1]),
            Op::ConvTranspose => taps * px(l.inputs[0]),
            Op::Concat | Op::Activation => 0,
        }
    }

    /// Total multiply-accumulates of one step.
    pub fn macs(&self) -> u64 {
        (0..self.layer_count()).map(|i| self.layer_macs(i)).sum()
    }

    /// Total parameters.
    pub fn params(&self) -> usize {
        (0..self.layer_count()).map(|i| self.layer_params(i)).sum()
    }

    /// Index of state tensor `k` (the k-th persistent tensor in table order).
    pub fn state_tensor(&self, k: usize) -> Option<usize> {
        (0..self.tensor_count())
            .filter(|&i| self.tensor(i).map(|t| t.region == Region::Persistent).unwrap_or(false))
            .nth(k)
    }
}

/// Checks an activation is one the conv kernels can fuse.
pub(crate) fn fusable(act: Activation) -> bool {
    match act {
        Activation::None | Activation::Relu => true,
        Activation::LeakyRelu(s) => s.is_finite(),
        Activation::Sigmoid | Activation::Tanh => false,
    }
}

/// Checks a precision is one this build runs.
pub(crate) fn supported(p: Precision) -> bool {
    matches!(p, Precision::F32 | Precision::F16 | Precision::I8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_round_trips_with_and_without_the_timing_fields() {
        let mut meta = Meta {
            input_height: 192,
            input_width: 256,
            input_channels: 3,
            intrinsics: Intrinsics { fx: 128.0, fy: 128.0, cx: 127.5, cy: 95.5 },
            disp_a: 0.3,
            disp_b: 0.005,
            pose_scale: [0.01, 0.01, 0.01, 1.0, 1.0, 1.0],
            input_tensor: 0,
            disparity_tensor: 1,
            pose_tensor: 2,
            state_count: 6,
            frame_interval_us: 0,
            max_stride: 0,
        };
        let mut out = [0u8; META_LEN];
        meta.encode(&mut out);
        assert!(out[64..].iter().all(|&b| b == 0), "unstated timing leaves the old bytes");
        assert_eq!(Meta::decode(&out).unwrap(), meta);
        assert_eq!((meta.frame_interval_us_or_default(), meta.max_stride_or_default()), (33_333, 1));
        meta.frame_interval_us = 40_000;
        meta.max_stride = 3;
        meta.encode(&mut out);
        assert_eq!(Meta::decode(&out).unwrap(), meta);
        assert_eq!((meta.frame_interval_us_or_default(), meta.max_stride_or_default()), (40_000, 3));
        out[70] = 1;
        assert!(matches!(Meta::decode(&out), Err(BlobError::BadMeta { .. })));
    }
}
