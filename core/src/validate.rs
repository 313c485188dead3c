//! Blob validation: after [`validate`] accepts a model, every slice the executor takes is in bounds,
//! every shape agrees with its layer, and no two tensors alive at once share arena bytes.

use crate::blob::{fusable, supported, Model, ALIGN};
use crate::error::BlobError;
use crate::kernels::packed::PackShape;
use crate::layer::{Activation, LayerDesc, Op, Precision, NO_TENSOR};
use crate::tensor::{DType, Region, TensorDesc};

/// Runs every check. Called by [`Model::parse`].
pub(crate) fn validate(m: &Model<'_>) -> Result<(), BlobError> {
    let n_tensors = m.tensor_count();
    if n_tensors >= NO_TENSOR as usize {
        return Err(BlobError::BadSection { what: "tensor table (too many tensors)" });
    }
    for i in 0..n_tensors {
        check_tensor(m, i)?;
    }
    check_meta(m)?;
    for i in 0..m.layer_count() {
        check_layer(m, i)?;
    }
    check_dataflow(m)?;
    check_aliasing(m)
}

fn check_tensor(m: &Model<'_>, index: usize) -> Result<(), BlobError> {
    let t = m.tensor(index)?;
    let bad = |why| BlobError::BadTensor { index, why };
    if t.dims.contains(&0) {
        return Err(bad("a dimension is zero"));
    }
    let bytes = t
        .elements()
        .and_then(|e| e.checked_mul(t.dtype.size()))
        .ok_or(bad("size overflows"))?;
    if bytes != t.len as usize {
        return Err(bad("byte length disagrees with dims and dtype"));
    }
    if !(t.offset as usize).is_multiple_of(ALIGN) {
        return Err(bad("offset not 64-byte aligned"));
    }
    let region_len = match t.region {
        Region::Weights => m.header().weights_len,
        Region::Persistent => m.header().persistent_len,
        Region::Scratch => m.header().scratch_len,
    } as usize;
    let end = (t.offset as usize).checked_add(bytes).ok_or(bad("offset overflows"))?;
    if end > region_len {
        return Err(bad("extends past its region"));
    }
    let name_end = (t.name_offset as usize) + t.name_len as usize;
    let name = m.name(t.name_offset, t.name_len);
    if name_end > m.header().strings_len as usize || name.len() != t.name_len as usize {
        return Err(bad("name outside the string section or not UTF-8"));
    }
    if matches!(t.dtype, DType::F32 | DType::F16) && (t.scale.to_bits() != 1.0f32.to_bits() || t.zero_point != 0) {
        return Err(bad("float tensor with quantization parameters"));
    }
    match (t.region, t.dtype) {
        (_, DType::F32 | DType::F16) => {}
        (Region::Weights, DType::I8 | DType::I32) => {
            if t.scale.to_bits() != 1.0f32.to_bits() || t.zero_point != 0 {
                return Err(bad("int8 weights and parameter tables have scale 1.0 and zero point 0"));
            }
        }
        (Region::Persistent | Region::Scratch, DType::I8 | DType::I16) => {
            let zp_ok = if t.dtype == DType::I8 { (-128..=127).contains(&t.zero_point) } else { (-32768..=32767).contains(&t.zero_point) };
            if !(t.scale.is_finite() && t.scale > 0.0 && zp_ok) {
                return Err(bad("quantized tensor needs a finite positive scale and a zero point in range"));
            }
        }
        _ => return Err(bad("a dtype this region cannot hold")),
    }
    Ok(())
}

fn check_meta(m: &Model<'_>) -> Result<(), BlobError> {
    let meta = m.meta();
    let bad = |why| BlobError::BadMeta { why };
    let (h, w) = (meta.input_height, meta.input_width);
    if h == 0 || w == 0 || meta.input_channels != 3 {
        return Err(bad("input must be H x W x 3 with H, W > 0"));
    }
    let i = meta.intrinsics;
    if ![i.fx, i.fy].iter().all(|v| v.is_finite() && *v > 0.0) || !i.cx.is_finite() || !i.cy.is_finite() {
        return Err(bad("intrinsics must be finite with positive focal lengths"));
    }
    if !meta.disp_a.is_finite() || !meta.disp_b.is_finite() || meta.disp_a <= 0.0 || meta.disp_b <= 0.0 {
        return Err(bad("disparity affine must be finite and positive"));
    }
    if !meta.pose_scale.iter().all(|v| v.is_finite()) {
        return Err(bad("pose scale must be finite"));
    }
    let get = |idx: u16, why| m.tensor(idx as usize).map_err(|_| bad(why));
    let input = get(meta.input_tensor, "input tensor index")?;
    if input.region != Region::Scratch || input.dims != [h, w, 3, 1] {
        return Err(bad("input tensor must be a scratch [H, W, 3]"));
    }
    let disp = get(meta.disparity_tensor, "disparity tensor index")?;
    if disp.region != Region::Scratch || disp.dims != [h, w, 1, 1] {
        return Err(bad("disparity tensor must be a scratch [H, W, 1]"));
    }
    let pose = get(meta.pose_tensor, "pose tensor index")?;
    if pose.region != Region::Scratch || pose.dims != [1, 1, 6, 1] {
        return Err(bad("pose tensor must be a scratch [1, 1, 6]"));
    }
    let distinct = meta.input_tensor != meta.disparity_tensor
        && meta.input_tensor != meta.pose_tensor
        && meta.disparity_tensor != meta.pose_tensor;
    if !distinct {
        return Err(bad("input, disparity and pose must be distinct tensors"));
    }
    let persistent = (0..m.tensor_count())
        .filter(|&i| m.tensor(i).map(|t| t.region == Region::Persistent).unwrap_or(false))
        .count();
    if persistent != meta.state_count as usize {
        return Err(bad("state count disagrees with the persistent tensors"));
    }
    Ok(())
}

/// The dtype of every arena tensor a float layer of `p` reads and writes, and of its weights.
fn activation_dtype(p: Precision) -> DType {
    match p {
        Precision::F32 => DType::F32,
        Precision::F16 => DType::F16,
        Precision::I8 => DType::I8,
    }
}

/// Looks up a tensor slot of a layer, requiring it to be present.
fn slot(m: &Model<'_>, index: usize, t: u16) -> Result<TensorDesc, BlobError> {
    if t == NO_TENSOR {
        return Err(BlobError::BadLayer { index, why: "a required tensor slot is empty" });
    }
    m.tensor(t as usize).map_err(|_| BlobError::BadLayer { index, why: "tensor index out of range" })
}

/// Output size of a "same"-style conv: floor((n + 2p - k) / s) + 1.
fn conv_out(n: usize, k: usize, s: usize, p: usize) -> Option<usize> {
    (n + 2 * p).checked_sub(k).map(|v| v / s + 1)
}

fn check_layer(m: &Model<'_>, index: usize) -> Result<(), BlobError> {
    let l = m.layer(index)?;
    let bad = |why| BlobError::BadLayer { index, why };
    if !supported(l.precision) {
        return Err(bad("precision not supported by this build"));
    }
    let name_end = l.name_offset as usize + l.name_len as usize;
    if name_end > m.header().strings_len as usize || m.name(l.name_offset, l.name_len).len() != l.name_len as usize {
        return Err(bad("name outside the string section or not UTF-8"));
    }
    // Slot usage per op: (inputs used, outputs used, weight+bias used).
    let (n_in, n_out, weighted) = match l.op {
        Op::Conv | Op::ConvTranspose | Op::DisparityHead | Op::PoseHead => (1, 1, true),
        Op::Concat => (2, 1, false),
        Op::Activation => (1, 1, false),
        Op::ConvLstm => (4, 2, true),
    };
    for (k, &t) in l.inputs.iter().enumerate() {
        if (k < n_in) == (t == NO_TENSOR) {
            return Err(bad("input slots disagree with the op"));
        }
    }
    for (k, &t) in l.outputs.iter().enumerate() {
        if (k < n_out) == (t == NO_TENSOR) {
            return Err(bad("output slots disagree with the op"));
        }
    }
    // An int8 concat has a requantization table in the bias slot and no weight.
    let table_only = l.op == Op::Concat && l.precision == Precision::I8;
    if weighted == (l.weight == NO_TENSOR) || (weighted || table_only) == (l.bias == NO_TENSOR) {
        return Err(bad("weight slots disagree with the op"));
    }
    // Every activation tensor of the layer is an arena tensor of the layer's dtype (f32 layers: f32,
    // f16 layers: f16); distinct tensors except the in-place ConvLSTM state.
    let act_dtype = activation_dtype(l.precision);
    let used = used_tensors(&l);
    for (a, &ta) in used.iter().enumerate() {
        if ta == NO_TENSOR {
            continue;
        }
        let d = slot(m, index, ta)?;
        let dtype_ok = d.dtype == act_dtype || (l.precision == Precision::I8 && d.dtype == DType::I16);
        if d.region == Region::Weights || !dtype_ok {
            return Err(bad("activations must be arena tensors of the layer's precision"));
        }
        if used[a + 1..].contains(&ta) {
            return Err(bad("a tensor appears twice in one layer"));
        }
    }
    let x = slot(m, index, l.inputs[0])?;
    let (h, w, cin) = x.hwc();
    if x.dims[3] != 1 {
        return Err(bad("activations are [H, W, C, 1]"));
    }
    let out = slot(m, index, l.outputs[0])?;
    let (ho, wo, cout) = out.hwc();
    if out.dims[3] != 1 {
        return Err(bad("activations are [H, W, C, 1]"));
    }
    if l.packed != NO_TENSOR {
        check_packed(m, index, &l, cin, cout)?;
    }
    let check_weights = |k: usize, cin_w: usize, cout_w: usize| -> Result<(), BlobError> {
        let wt = slot(m, index, l.weight)?;
        let bs = slot(m, index, l.bias)?;
        if wt.region != Region::Weights || bs.region != Region::Weights {
            return Err(bad("weights must live in the weight section"));
        }
        let bias_dtype = if l.precision == Precision::I8 { DType::I32 } else { DType::F32 };
        if wt.dtype != act_dtype || bs.dtype != bias_dtype {
            return Err(bad("weights must have the layer's dtype and biases f32 (int8: an i32 parameter table)"));
        }
        if wt.dims != [k as u16, k as u16, cin_w as u16, cout_w as u16] || cin_w > u16::MAX as usize {
            return Err(bad("weight shape disagrees with the layer"));
        }
        if l.precision == Precision::I8 {
            return check_int8_params(m, index, &l, &bs, cout_w);
        }
        if bs.dims != [cout_w as u16, 1, 1, 1] {
            return Err(bad("bias shape disagrees with the layer"));
        }
        Ok(())
    };
    let (k, s, p) = (l.kernel as usize, l.stride as usize, l.pad as usize);
    let conv_geometry = |strides: &[usize]| -> Result<(), BlobError> {
        if ![1, 3, 5, 7].contains(&k) || !strides.contains(&s) || p != k / 2 {
            return Err(bad("conv needs kernel 1/3/5/7, a supported stride and pad = kernel / 2"));
        }
        Ok(())
    };
    match l.op {
        Op::Conv | Op::DisparityHead => {
            conv_geometry(if l.op == Op::Conv { &[1, 2] } else { &[1] })?;
            if conv_out(h, k, s, p) != Some(ho) || conv_out(w, k, s, p) != Some(wo) {
                return Err(bad("output size disagrees with kernel, stride and padding"));
            }
            if l.op == Op::DisparityHead && (cout != 1 || l.act != Activation::None) {
                return Err(bad("disparity head gives one channel, no fused activation"));
            }
            if l.op == Op::Conv && !fusable(l.act) {
                return Err(bad("activation cannot be fused into a conv"));
            }
            check_weights(k, cin, cout)
        }
        Op::PoseHead => {
            if k != 1 || s != 1 || p != 0 || out.dims != [1, 1, 6, 1] || l.act != Activation::None {
                return Err(bad("pose head is a 1x1 conv to [1, 1, 6]"));
            }
            check_weights(1, cin, 6)
        }
        Op::ConvTranspose => {
            if k != 3 || s != 2 || p >= k || !fusable(l.act) {
                return Err(bad("transposed conv needs kernel 3, stride 2, pad < 3 and a fusable activation"));
            }
            // Full output with output_padding = stride - 1; the output tensor may crop it.
            let full = |n: usize| ((n - 1) * s + k + s - 1).checked_sub(2 * p);
            if full(h).is_none_or(|f| ho > f) || full(w).is_none_or(|f| wo > f) {
                return Err(bad("cropped output larger than the transposed conv's output"));
            }
            check_weights(k, cin, cout)
        }
        Op::Concat => {
            let b = slot(m, index, l.inputs[1])?;
            let (hb, wb, cb) = b.hwc();
            if hb != h || wb != w || b.dims[3] != 1 || ho != h || wo != w || cout != cin + cb {
                return Err(bad("concat shapes disagree"));
            }
            if l.act != Activation::None {
                return Err(bad("concat has no activation"));
            }
            if table_only {
                let bs = slot(m, index, l.bias)?;
                if bs.region != Region::Weights || bs.dtype != DType::I32 {
                    return Err(bad("an int8 concat's table is an i32 weight tensor"));
                }
                return check_int8_params(m, index, &l, &bs, cout);
            }
            Ok(())
        }
        Op::Activation => {
            if l.precision == Precision::I8 {
                return Err(bad("no standalone activation at int8 (fuse it into the layer before)"));
            }
            if out.dims != x.dims {
                return Err(bad("activation output shape differs from its input"));
            }
            if let Activation::LeakyRelu(sl) = l.act {
                if !sl.is_finite() {
                    return Err(bad("leaky slope not finite"));
                }
            }
            Ok(())
        }
        Op::ConvLstm => {
            conv_geometry(&[1])?;
            let hs = slot(m, index, l.inputs[1])?;
            let cs = slot(m, index, l.inputs[2])?;
            let gates = slot(m, index, l.inputs[3])?;
            if l.outputs != [l.inputs[1], l.inputs[2]] {
                return Err(bad("ConvLSTM outputs must be its h and c inputs (updated in place)"));
            }
            if hs.region != Region::Persistent || cs.region != Region::Persistent || gates.region != Region::Scratch {
                return Err(bad("ConvLSTM h and c must be persistent and gates scratch"));
            }
            let c = hs.dims[2] as usize;
            if hs.dims != cs.dims || hs.dims[0] as usize != h || hs.dims[1] as usize != w || hs.dims[3] != 1 {
                return Err(bad("ConvLSTM state shape disagrees with its input"));
            }
            if gates.dims != [h as u16, w as u16, (4 * c).min(u16::MAX as usize + 1) as u16, 1] || 4 * c > u16::MAX as usize {
                return Err(bad("ConvLSTM gates must be [H, W, 4C]"));
            }
            if l.act != Activation::None {
                return Err(bad("ConvLSTM has no fused activation"));
            }
            check_weights(k, cin + c, 4 * c)
        }
    }
}

/// Every arena tensor a layer touches: inputs then outputs (ConvLSTM's outputs repeat its inputs and are
/// left out).
fn used_tensors(l: &LayerDesc) -> [u16; 6] {
    let mut used = [NO_TENSOR; 6];
    used[..4].copy_from_slice(&l.inputs);
    if l.op != Op::ConvLstm {
        used[4..].copy_from_slice(&l.outputs);
    }
    used
}

/// Whether layer `l` defines scratch tensor `t` (its outputs; a ConvLSTM's gate workspace).
fn writes(l: &LayerDesc, t: u16) -> bool {
    if l.op == Op::ConvLstm {
        l.inputs[3] == t
    } else {
        l.outputs.contains(&t)
    }
}

/// Step at which tensor `t` is defined: 0 for the input and state (before the first layer), `i + 1` for
/// an output of layer `i`, `None` if nothing defines it.
fn defined_at(m: &Model<'_>, t: usize) -> Option<usize> {
    if t == m.meta().input_tensor as usize {
        return Some(0);
    }
    if m.tensor(t).ok()?.region == Region::Persistent {
        return Some(0);
    }
    (0..m.layer_count())
        .find(|&i| m.layer(i).map(|l| writes(&l, t as u16)).unwrap_or(false))
        .map(|i| i + 1)
}

/// Last step at which tensor `t` is read; the input and outputs are pinned to the whole step
/// (`layers + 1`) so that they stay readable between steps.
fn last_use(m: &Model<'_>, t: usize, def: usize) -> usize {
    let meta = m.meta();
    let pinned = [meta.input_tensor, meta.disparity_tensor, meta.pose_tensor];
    if pinned.contains(&(t as u16)) {
        return m.layer_count() + 1;
    }
    (0..m.layer_count())
        .rev()
        .find(|&i| m.layer(i).map(|l| l.inputs.contains(&(t as u16))).unwrap_or(false))
        .map(|i| i + 1)
        .unwrap_or(def)
        .max(def)
}

fn check_dataflow(m: &Model<'_>) -> Result<(), BlobError> {
    for i in 0..m.layer_count() {
        let l = m.layer(i)?;
        let reads = if l.op == Op::ConvLstm { &l.inputs[..3] } else { &l.inputs[..] };
        for &t in reads.iter().filter(|&&t| t != NO_TENSOR) {
            match defined_at(m, t as usize) {
                Some(d) if d <= i => {}
                _ => return Err(BlobError::BadLayer { index: i, why: "reads a tensor no earlier layer wrote" }),
            }
        }
        let defines = if l.op == Op::ConvLstm { &l.inputs[3..] } else { &l.outputs[..] };
        {
            for &t in defines.iter().filter(|&&t| t != NO_TENSOR) {
                let td = m.tensor(t as usize)?;
                if td.region != Region::Scratch || t == m.meta().input_tensor {
                    return Err(BlobError::BadLayer { index: i, why: "writes outside scratch or over the input" });
                }
                if defined_at(m, t as usize) != Some(i + 1) {
                    return Err(BlobError::BadLayer { index: i, why: "a tensor is written by two layers" });
                }
            }
        }
    }
    // Each state tensor is updated by at most one cell.
    for i in 0..m.layer_count() {
        let l = m.layer(i)?;
        if l.op == Op::ConvLstm {
            for j in i + 1..m.layer_count() {
                let o = m.layer(j)?;
                if o.op == Op::ConvLstm && (o.outputs.contains(&l.outputs[0]) || o.outputs.contains(&l.outputs[1])) {
                    return Err(BlobError::BadLayer { index: j, why: "a state tensor is updated by two cells" });
                }
            }
        }
    }
    let meta = m.meta();
    for (t, why) in [(meta.disparity_tensor, "no layer writes the disparity"), (meta.pose_tensor, "no layer writes the pose")] {
        if defined_at(m, t as usize).is_none_or(|d| d == 0) {
            return Err(BlobError::BadMeta { why });
        }
    }
    Ok(())
}

fn check_aliasing(m: &Model<'_>) -> Result<(), BlobError> {
    let n = m.tensor_count();
    for a in 0..n {
        let ta = m.tensor(a)?;
        if ta.region == Region::Weights {
            continue;
        }
        let live_a = defined_at(m, a).map(|d| (d, last_use(m, a, d)));
        for b in a + 1..n {
            let tb = m.tensor(b)?;
            if tb.region != ta.region {
                continue;
            }
            let overlap = ta.offset < tb.offset + tb.len && tb.offset < ta.offset + ta.len;
            if !overlap {
                continue;
            }
            if ta.region == Region::Persistent {
                return Err(BlobError::Aliasing { a, b });
            }
            let live_b = defined_at(m, b).map(|d| (d, last_use(m, b, d)));
            // Tensors nothing defines are never touched; any two defined ones must not be alive together.
            if let (Some((da, la)), Some((db, lb))) = (live_a, live_b) {
                if !(la < db || lb < da) {
                    return Err(BlobError::Aliasing { a, b });
                }
            }
        }
    }
    Ok(())
}

/// A layer's packed weights (docs/blob-format.md, "Packed weights"): an int8 conv, transposed conv
/// or ConvLSTM, an i8 weight-region tensor `[64, 16, tiles, 1]` with the tile count of the layer's
/// kernel, sources and output channels.
fn check_packed(m: &Model<'_>, index: usize, l: &LayerDesc, cin: usize, cout: usize) -> Result<(), BlobError> {
    let bad = |why| BlobError::BadLayer { index, why };
    if l.precision != Precision::I8 || !matches!(l.op, Op::Conv | Op::ConvTranspose | Op::ConvLstm) {
        return Err(bad("packed weights only on int8 convs, transposed convs and ConvLSTMs"));
    }
    let k = l.kernel as usize;
    let shape = if l.op == Op::ConvLstm {
        let ch = slot(m, index, l.inputs[1])?.dims[2] as usize;
        PackShape::new(k, 4 * ch, &[cin, ch])
    } else {
        PackShape::new(k, cout, &[cin])
    };
    let t = slot(m, index, l.packed)?;
    let tiles = shape.and_then(|s| s.tiles()).filter(|&n| n <= u16::MAX as usize).ok_or(bad("packed weights of this shape cannot exist"))?;
    if t.region != Region::Weights || t.dtype != DType::I8 || t.dims != [64, 16, tiles as u16, 1] {
        return Err(bad("packed weights must be an i8 weight tensor [64, 16, tiles, 1] of the layer's shape"));
    }
    Ok(())
}

/// The i32 at element `i` of a weight-region tensor (0 when out of range; callers check lengths first).
fn table_at(bytes: &[u8], i: usize) -> i32 {
    bytes.get(4 * i..4 * i + 4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]])).unwrap_or(0)
}

/// The int8 rules of one layer (docs/blob-format.md, "int8 layers"; docs/numerics.md section 4):
/// the dtype and quantization of every slot, the parameter table's dims, every multiplier, and the
/// cell state's exponent.
fn check_int8_params(m: &Model<'_>, index: usize, l: &LayerDesc, table: &TensorDesc, cout: usize) -> Result<(), BlobError> {
    use crate::kernels::int8::Multiplier;
    let bad = |why| BlobError::BadLayer { index, why };
    let t = |slot_t: u16| slot(m, index, slot_t);
    let (x, y) = (t(l.inputs[0])?, t(l.outputs[0])?);
    let bytes = m.weight_bytes(table).ok_or(bad("parameter table outside the weights"))?;
    let (rows, cols) = match l.op {
        Op::Conv | Op::ConvTranspose => (cout, 5),
        Op::DisparityHead => (1, 3),
        Op::PoseHead => (6, 3),
        Op::ConvLstm => (cout + 1, 6),
        Op::Concat => (2, 2),
        Op::Activation => return Err(bad("no parameter table for this op")),
    };
    if table.dims != [rows as u16, cols as u16, 1, 1] || rows > u16::MAX as usize {
        return Err(bad("int8 parameter table has the wrong dims"));
    }
    let mult = |r: usize, c: usize| Multiplier::from_pair(table_at(bytes, r * cols + c), table_at(bytes, r * cols + c + 1));
    let pairs: &[usize] = match l.op {
        Op::Conv | Op::ConvTranspose => &[1, 3],
        Op::DisparityHead | Op::PoseHead => &[1],
        Op::Concat => &[0],
        _ => &[1, 4],
    };
    for r in 0..if l.op == Op::ConvLstm { cout } else { rows } {
        if pairs.iter().any(|&c| !mult(r, c).is_valid()) {
            return Err(bad("int8 multiplier outside [2^30, 2^31) or shift outside [-31, 30]"));
        }
    }
    if x.dtype != DType::I8 {
        return Err(bad("int8 layers read int8 activations"));
    }
    match l.op {
        Op::Conv | Op::ConvTranspose => {
            if y.dtype != DType::I8 {
                return Err(bad("int8 convs write int8 activations"));
            }
        }
        Op::Concat => {
            if y.dtype != DType::I8 || t(l.inputs[1])?.dtype != DType::I8 {
                return Err(bad("an int8 concat reads and writes int8"));
            }
        }
        Op::DisparityHead => {
            let meta = m.meta();
            let scale = meta.disp_a / 32768.0;
            let zp = -(meta.disp_b / scale);
            if y.dtype != DType::I16 || y.scale.to_bits() != scale.to_bits() || !((y.zero_point as f32) - zp).abs().le(&1.0) {
                return Err(bad("int8 disparity is int16 at scale disp_a / 32768 with zero point -disp_b / scale"));
            }
        }
        Op::PoseHead => {
            if y.dtype != DType::I16 || y.zero_point != 0 {
                return Err(bad("int8 pose is int16 with zero point 0"));
            }
        }
        _ => {
            let (hs, cs, gates) = (t(l.inputs[1])?, t(l.inputs[2])?, t(l.inputs[3])?);
            let last = cout;
            if !mult(last, 0).is_valid() {
                return Err(bad("int8 ConvLSTM output multiplier invalid"));
            }
            let k = table_at(bytes, last * cols + 2);
            if !(9..=14).contains(&k) || (3..6).any(|c| table_at(bytes, last * cols + c) != 0) {
                return Err(bad("int8 ConvLSTM cell exponent outside [9, 14] or reserved entries not zero"));
            }
            let pow2 = |e: i32| f32::from_bits(((127 - e) as u32) << 23);
            if hs.dtype != DType::I8 || cs.dtype != DType::I16 || cs.zero_point != 0 || cs.scale.to_bits() != pow2(k).to_bits() {
                return Err(bad("int8 ConvLSTM: h int8, c int16 at 2^-k with zero point 0"));
            }
            if gates.dtype != DType::I16 || gates.zero_point != 0 || gates.scale.to_bits() != pow2(12).to_bits() {
                return Err(bad("int8 ConvLSTM gates are int16 Q3.12"));
            }
        }
    }
    Ok(())
}
