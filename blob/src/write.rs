//! Serialises an IR graph and its plan into a blob (format v1) and checks the result by parsing it
//! back with dsn-core.

use dsn_core::blob::{align_up, Header, Meta, HEADER_LEN, META_LEN, VERSION};
use dsn_core::kernels::packed::{pack_into, PackShape, PACK_MIN_CIN};
use dsn_core::layer::{Op, LAYER_RECORD_LEN};
use dsn_core::tensor::TENSOR_RECORD_LEN;
use dsn_core::{DType, Intrinsics, LayerDesc, Precision, Region, TensorDesc, NO_TENSOR};

use crate::ir::{Graph, TensorRole};
use crate::plan::Plan;

/// A blob held in 64-byte aligned memory, as [`dsn_core::Model::parse`] requires.
#[derive(Clone)]
pub struct AlignedBlob {
    blocks: Vec<dsn_core::Block64>,
    len: usize,
}

impl AlignedBlob {
    /// Copies `bytes` into aligned memory.
    pub fn from_bytes(bytes: &[u8]) -> AlignedBlob {
        let mut blocks = vec![dsn_core::Block64::default(); dsn_core::blocks_for(bytes.len())];
        dsn_core::as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(bytes);
        AlignedBlob { blocks, len: bytes.len() }
    }

    /// Reads a blob file into aligned memory.
    pub fn read(path: &std::path::Path) -> std::io::Result<AlignedBlob> {
        Ok(AlignedBlob::from_bytes(&std::fs::read(path)?))
    }

    /// The blob bytes (64-byte aligned).
    pub fn bytes(&self) -> &[u8] {
        &dsn_core::as_bytes(&self.blocks)[..self.len]
    }
}

/// Why writing failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The model does not fit the format's field widths.
    #[error("model does not fit blob format v1: {0}")]
    TooLarge(&'static str),
    /// The written blob did not parse back (a bug in the writer or planner).
    #[error("the written blob failed validation: {0}")]
    Invalid(dsn_core::BlobError),
}

/// The elements of one weight-region tensor.
enum Payload<'a> {
    F(&'a [f32]),
    I8(&'a [i8]),
    I32(&'a [i32]),
}

struct Strings(Vec<u8>);

impl Strings {
    fn add(&mut self, s: &str) -> Result<(u32, u16), WriteError> {
        let off = u32::try_from(self.0.len()).map_err(|_| WriteError::TooLarge("strings"))?;
        let len = u16::try_from(s.len()).map_err(|_| WriteError::TooLarge("name length"))?;
        self.0.extend_from_slice(s.as_bytes());
        Ok((off, len))
    }
}

fn dims4(d: [usize; 4]) -> Result<[u16; 4], WriteError> {
    let mut out = [0u16; 4];
    for (o, v) in out.iter_mut().zip(d) {
        *o = u16::try_from(v).map_err(|_| WriteError::TooLarge("a dimension exceeds 65535"))?;
    }
    Ok(out)
}

fn u32_of(v: usize, what: &'static str) -> Result<u32, WriteError> {
    u32::try_from(v).map_err(|_| WriteError::TooLarge(what))
}

/// Writes the f32 blob for `g` laid out by `plan`, and parses it back to prove it valid.
pub fn write_f32(g: &Graph, plan: &Plan) -> Result<Vec<u8>, WriteError> {
    write_float(g, plan, Precision::F32)
}

/// Bytes of one stored element of a float precision's arena tensors and weights.
pub fn float_elem_bytes(p: Precision) -> usize {
    if p == Precision::F16 {
        2
    } else {
        4
    }
}

/// Writes a float blob (`precision` F32 or F16; every layer in that precision) for `g` laid out by
/// `plan` (planned with [`float_elem_bytes`]), and parses it back to prove it valid. f16 blobs store
/// arena tensors and weights as f16 (rounded to nearest, ties to even) and biases as f32.
pub fn write_float(g: &Graph, plan: &Plan, precision: Precision) -> Result<Vec<u8>, WriteError> {
    if precision == Precision::I8 {
        return Err(WriteError::TooLarge("int8 is not a float precision"));
    }
    write_impl(g, plan, precision, None)
}

/// Whether an int8 layer gets packed weights (docs/kernels.md section 8), and their shape: convs,
/// transposed convs and ConvLSTM gate convs whose every source has at least
/// [`PACK_MIN_CIN`] channels (narrower layers read every weight many times per frame, and the
/// kernels' own re-layout, which merges a kernel row's taps, serves them better) and whose tile
/// count fits the tensor record's u16 dims.
pub fn packing_of(op: Op, kernel: usize, cin: usize, cout: usize) -> Option<PackShape> {
    let shape = match op {
        Op::Conv | Op::ConvTranspose => PackShape::new(kernel, cout, &[cin])?,
        Op::ConvLstm if cout.is_multiple_of(4) && cin > cout / 4 => PackShape::new(kernel, cout, &[cin - cout / 4, cout / 4])?,
        _ => return None,
    };
    let wide = shape.channels[..shape.sources].iter().all(|&c| c >= PACK_MIN_CIN);
    (wide && shape.tiles()? <= u16::MAX as usize).then_some(shape)
}

/// What an int8 blob stores beyond the graph: per IR tensor its `(dtype, scale, zero_point)`, per
/// layer its int8 weight `[K, K, Cin, Cout]` and i32 parameter table with the table's dims
/// (docs/numerics.md 4.7).
#[derive(Clone, Debug)]
pub struct Int8Parts {
    /// Per IR tensor: dtype (i8 or i16), scale, zero point.
    pub tensors: Vec<(DType, f32, i32)>,
    /// Per layer (None for layers without weights): weight, parameter table, table dims.
    pub layers: Vec<Option<Int8Layer>>,
    /// Whether to add packed weights for the fast kernels ([`packing_of`] decides which layers).
    /// `false` for targets without them (microcontrollers), where they would only cost flash.
    pub pack: bool,
}

/// One int8 layer's weight-region data: the int8 weight `[K, K, Cin, Cout]`, the i32 parameter
/// table, and the table's dims.
pub type Int8Layer = (Vec<i8>, Vec<i32>, [usize; 4]);

/// Writes the int8 blob for `g` laid out by `plan` (planned with the dtypes of `parts`), and
/// parses it back to prove it valid.
pub fn write_int8(g: &Graph, plan: &Plan, parts: &Int8Parts) -> Result<Vec<u8>, WriteError> {
    write_impl(g, plan, Precision::I8, Some(parts))
}

fn write_impl(g: &Graph, plan: &Plan, precision: Precision, int8: Option<&Int8Parts>) -> Result<Vec<u8>, WriteError> {
    let (dtype, esize) = match precision {
        Precision::F32 => (DType::F32, 4),
        Precision::F16 => (DType::F16, 2),
        Precision::I8 => (DType::I8, 1),
    };
    let mut strings = Strings(Vec::new());
    let mut tensors: Vec<TensorDesc> = Vec::new();
    let mut weights: Vec<u8> = Vec::new();
    // Arena tensors first, states in order so that the persistent ones read h0, c0, h1, c1, ...
    let mut order: Vec<usize> = g.states.clone();
    order.extend((0..g.tensors.len()).filter(|t| !g.states.contains(t)));
    let mut index_of = vec![NO_TENSOR; g.tensors.len()];
    for &t in &order {
        let it = &g.tensors[t];
        let region = if it.role == TensorRole::State { Region::Persistent } else { Region::Scratch };
        let (name_offset, name_len) = strings.add(&it.name)?;
        let [h, w, c] = it.shape;
        index_of[t] = u16::try_from(tensors.len()).map_err(|_| WriteError::TooLarge("tensor count"))?;
        let (tdtype, scale, zero_point) = match int8 {
            Some(p) => p.tensors[t],
            None => (dtype, 1.0, 0),
        };
        let tsize = if int8.is_some() { tdtype.size() } else { esize };
        tensors.push(TensorDesc {
            region,
            dtype: tdtype,
            dims: dims4([h, w, c, 1])?,
            offset: u32_of(plan.offsets[t], "arena offset")?,
            len: u32_of(h * w * c * tsize, "tensor length")?,
            scale,
            zero_point,
            name_offset,
            name_len,
        });
    }
    let mut add_weight = |tensors: &mut Vec<TensorDesc>, strings: &mut Strings, name: &str, dims: [usize; 4], data: &Payload<'_>, wdtype: DType| -> Result<u16, WriteError> {
        let offset = weights.len();
        let count = match data {
            Payload::F(v) => {
                for &v in v.iter() {
                    if wdtype == DType::F16 {
                        weights.extend_from_slice(&half::f16::from_f32(v).to_le_bytes());
                    } else {
                        weights.extend_from_slice(&v.to_le_bytes());
                    }
                }
                v.len()
            }
            Payload::I8(v) => {
                weights.extend(v.iter().map(|&q| q as u8));
                v.len()
            }
            Payload::I32(v) => {
                for q in v.iter() {
                    weights.extend_from_slice(&q.to_le_bytes());
                }
                v.len()
            }
        };
        let data_len = count;
        weights.resize(align_up(weights.len()), 0);
        let (name_offset, name_len) = strings.add(name)?;
        tensors.push(TensorDesc {
            region: Region::Weights,
            dtype: wdtype,
            dims: dims4(dims)?,
            offset: u32_of(offset, "weight offset")?,
            len: u32_of(data_len * wdtype.size(), "weight length")?,
            scale: 1.0,
            zero_point: 0,
            name_offset,
            name_len,
        });
        u16::try_from(tensors.len() - 1).map_err(|_| WriteError::TooLarge("tensor count"))
    };
    let mut layers: Vec<LayerDesc> = Vec::new();
    for (li, l) in g.layers.iter().enumerate() {
        let quant = int8.and_then(|p| p.layers[li].as_ref());
        let (weight, bias) = match (&l.weights, quant) {
            (Some(w), Some((qw, table, tdims))) => (
                add_weight(&mut tensors, &mut strings, &format!("{}.weight", l.name), [w.kernel, w.kernel, w.cin, w.cout], &Payload::I8(qw), DType::I8)?,
                add_weight(&mut tensors, &mut strings, &format!("{}.params", l.name), *tdims, &Payload::I32(table), DType::I32)?,
            ),
            (Some(w), _) => (
                add_weight(&mut tensors, &mut strings, &format!("{}.weight", l.name), [w.kernel, w.kernel, w.cin, w.cout], &Payload::F(&w.weight), dtype)?,
                add_weight(&mut tensors, &mut strings, &format!("{}.bias", l.name), [w.cout, 1, 1, 1], &Payload::F(&w.bias), DType::F32)?,
            ),
            // An int8 concat carries only its requantization table (docs/numerics.md 4.1).
            (None, Some((_, table, tdims))) => {
                (NO_TENSOR, add_weight(&mut tensors, &mut strings, &format!("{}.params", l.name), *tdims, &Payload::I32(table), DType::I32)?)
            }
            (None, None) => (NO_TENSOR, NO_TENSOR),
        };
        // The packed copy of the int8 weights for the fast kernels, where it pays (packing_of).
        let packed = match (&l.weights, quant) {
            (Some(w), Some((qw, _, _))) if int8.is_some_and(|p| p.pack) => match packing_of(l.op, w.kernel, w.cin, w.cout) {
                Some(shape) => {
                    let tiles = shape.tiles().ok_or(WriteError::TooLarge("packed weights"))?;
                    let mut buf = vec![0i8; shape.bytes().ok_or(WriteError::TooLarge("packed weights"))?];
                    pack_into(&shape, qw, &mut buf).map_err(|_| WriteError::TooLarge("packed weights (shape)"))?;
                    add_weight(&mut tensors, &mut strings, &format!("{}.packed", l.name), [64, 16, tiles, 1], &Payload::I8(&buf), DType::I8)?
                }
                None => NO_TENSOR,
            },
            _ => NO_TENSOR,
        };
        let mut inputs = [NO_TENSOR; 4];
        for (s, &t) in inputs.iter_mut().zip(&l.inputs) {
            *s = index_of[t];
        }
        let mut outputs = [NO_TENSOR; 2];
        for (s, &t) in outputs.iter_mut().zip(&l.outputs) {
            *s = index_of[t];
        }
        let (name_offset, name_len) = strings.add(&l.name)?;
        let kernel = l.weights.as_ref().map(|w| w.kernel).unwrap_or(0);
        layers.push(LayerDesc {
            op: l.op,
            precision,
            act: l.act,
            kernel: u8::try_from(kernel).map_err(|_| WriteError::TooLarge("kernel"))?,
            stride: u8::try_from(l.stride).map_err(|_| WriteError::TooLarge("stride"))?,
            pad: u8::try_from(l.pad).map_err(|_| WriteError::TooLarge("pad"))?,
            inputs,
            outputs,
            weight,
            bias,
            name_offset,
            name_len,
            packed,
        });
    }
    let meta = Meta {
        input_height: dims4([g.tensors[g.input].shape[0], 0, 0, 0])?[0],
        input_width: dims4([g.tensors[g.input].shape[1], 0, 0, 0])?[0],
        input_channels: 3,
        intrinsics: Intrinsics { fx: g.intrinsics[0], fy: g.intrinsics[1], cx: g.intrinsics[2], cy: g.intrinsics[3] },
        disp_a: g.disp_ab.0,
        disp_b: g.disp_ab.1,
        pose_scale: g.pose_scale,
        input_tensor: index_of[g.input],
        disparity_tensor: index_of[g.disparity],
        pose_tensor: index_of[g.pose],
        state_count: u16::try_from(g.states.len()).map_err(|_| WriteError::TooLarge("state count"))?,
        frame_interval_us: g.frame_interval_us,
        max_stride: g.max_stride,
    };
    // Sections.
    let meta_offset = HEADER_LEN;
    let tensors_offset = align_up(meta_offset + META_LEN);
    let layers_offset = align_up(tensors_offset + tensors.len() * TENSOR_RECORD_LEN);
    let strings_offset = align_up(layers_offset + layers.len() * LAYER_RECORD_LEN);
    let weights_offset = align_up(strings_offset + strings.0.len());
    let total = weights_offset + weights.len();
    let mut out = vec![0u8; total];
    let mut m = [0u8; META_LEN];
    meta.encode(&mut m);
    out[meta_offset..meta_offset + META_LEN].copy_from_slice(&m);
    for (i, t) in tensors.iter().enumerate() {
        let mut rec = [0u8; TENSOR_RECORD_LEN];
        t.encode(&mut rec);
        let o = tensors_offset + i * TENSOR_RECORD_LEN;
        out[o..o + TENSOR_RECORD_LEN].copy_from_slice(&rec);
    }
    for (i, l) in layers.iter().enumerate() {
        let mut rec = [0u8; LAYER_RECORD_LEN];
        l.encode(&mut rec);
        let o = layers_offset + i * LAYER_RECORD_LEN;
        out[o..o + LAYER_RECORD_LEN].copy_from_slice(&rec);
    }
    out[strings_offset..strings_offset + strings.0.len()].copy_from_slice(&strings.0);
    out[weights_offset..].copy_from_slice(&weights);
    let header = Header {
        version: VERSION,
        total_len: u32_of(total, "blob length")?,
        crc32: dsn_core::crc32::crc32(&out[HEADER_LEN..]),
        meta_offset: meta_offset as u32,
        tensors_offset: tensors_offset as u32,
        tensor_count: tensors.len() as u32,
        layers_offset: layers_offset as u32,
        layer_count: u32_of(layers.len(), "layer count")?,
        strings_offset: strings_offset as u32,
        strings_len: u32_of(strings.0.len(), "strings")?,
        weights_offset: weights_offset as u32,
        weights_len: u32_of(weights.len(), "weights")?,
        persistent_len: u32_of(plan.persistent_len, "persistent region")?,
        scratch_len: u32_of(plan.scratch_len, "scratch region")?,
    };
    let mut h = [0u8; HEADER_LEN];
    header.encode(&mut h);
    out[..HEADER_LEN].copy_from_slice(&h);
    let aligned = AlignedBlob::from_bytes(&out);
    dsn_core::Model::parse(aligned.bytes()).map_err(WriteError::Invalid)?;
    Ok(out)
}
