//! ONNX (one time step, as `reference/export.py` writes it) to the IR, through tract-onnx's protobuf
//! model. Patterns mapped onto core layers:
//!
//! - `Conv` [+ `LeakyRelu` | `Relu`] -> conv with fused activation;
//! - `ConvTranspose` [+ activation] [+ `Slice` on H and/or W from 0] -> transposed conv with crop;
//! - `Concat(x, h) -> Conv -> Split(4) -> sigmoid/tanh/mul/add` (the ConvLSTM cell) -> ConvLSTM;
//! - `Conv -> Sigmoid -> Mul(a) -> Add(b)` producing a graph output -> disparity head;
//! - `Conv(1x1) -> ReduceMean(H, W) -> Mul(scale)` producing a graph output -> pose head;
//! - `Concat` (channels), standalone `LeakyRelu`/`Relu`/`Sigmoid`/`Tanh`, `Identity`.
//!
//! Anything else is an [`ImportError::Unmappable`] naming the node and its op.

use std::collections::HashMap;
use std::path::Path;

use dsn_core::{Activation, Op};
use tract_onnx::pb::{self, NodeProto};
use tract_onnx::prelude::*;

use crate::ir::{Graph, IrLayer, IrWeights, TensorRole};

/// Why an ONNX model could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file could not be read or is not ONNX.
    #[error("cannot load ONNX model {path}: {why}")]
    Load {
        /// The path given.
        path: String,
        /// tract's message.
        why: String,
    },
    /// A node that no core layer implements.
    #[error("node '{node}' (op {op}) cannot be mapped onto a dsn layer: {why}")]
    Unmappable {
        /// The node's name.
        node: String,
        /// Its ONNX op type.
        op: String,
        /// What does not fit.
        why: String,
    },
    /// The graph as a whole does not have DenseSLAMNet's interface.
    #[error("model interface: {0}")]
    Interface(String),
}

type R<T> = Result<T, ImportError>;

/// The ONNX node's name, or `op#index` when it has none.
fn node_name(n: &NodeProto, idx: usize) -> String {
    if n.name.is_empty() {
        format!("{}#{idx}", n.op_type)
    } else {
        n.name.clone()
    }
}

struct Importer<'a> {
    nodes: &'a [NodeProto],
    consts: HashMap<String, Tensor>,
    consumers: HashMap<String, Vec<usize>>,
    used: Vec<bool>,
    values: HashMap<String, usize>,
    graph_outputs: Vec<String>,
    state_inputs: Vec<String>,
    g: Graph,
}

fn attr<'n>(n: &'n NodeProto, name: &str) -> Option<&'n pb::AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}

fn attr_ints(n: &NodeProto, name: &str) -> Option<Vec<i64>> {
    attr(n, name).map(|a| if a.ints.is_empty() && a.r#type == 2 { vec![a.i] } else { a.ints.clone() })
}

fn attr_int(n: &NodeProto, name: &str) -> Option<i64> {
    attr(n, name).map(|a| a.i)
}

impl<'a> Importer<'a> {
    fn err<T>(&self, idx: usize, why: impl Into<String>) -> R<T> {
        let n = &self.nodes[idx];
        Err(ImportError::Unmappable { node: node_name(n, idx), op: n.op_type.clone(), why: why.into() })
    }

    /// The single node consuming value `v`, if exactly one node (and no graph output) reads it.
    fn sole_consumer(&self, v: &str) -> Option<usize> {
        if self.graph_outputs.iter().any(|o| o == v) {
            return None;
        }
        match self.consumers.get(v).map(|c| c.as_slice()) {
            Some([one]) => Some(*one),
            _ => None,
        }
    }

    fn sole_consumer_op(&self, v: &str, op: &str) -> Option<usize> {
        self.sole_consumer(v).filter(|&i| self.nodes[i].op_type == op && !self.used[i])
    }

    fn value(&self, idx: usize, name: &str) -> R<usize> {
        match self.values.get(name) {
            Some(&t) => Ok(t),
            None => self.err(idx, format!("reads '{name}', which no mapped layer produces")),
        }
    }

    fn const_f32(&self, name: &str) -> Option<(Vec<usize>, Vec<f32>)> {
        let t = self.consts.get(name)?;
        let t = t.cast_to::<f32>().ok()?;
        Some((t.shape().to_vec(), t.as_slice::<f32>().ok()?.to_vec()))
    }

    fn const_i64(&self, name: &str) -> Option<Vec<i64>> {
        let t = self.consts.get(name)?;
        let t = t.cast_to::<i64>().ok()?;
        Some(t.as_slice::<i64>().ok()?.to_vec())
    }

    /// The constant scalar operand of a binary node and the other (non-constant) operand's name.
    fn const_operand(&self, idx: usize) -> Option<(Vec<f32>, String)> {
        let n = &self.nodes[idx];
        if n.input.len() != 2 {
            return None;
        }
        for (c, other) in [(1, 0), (0, 1)] {
            if let Some((_, v)) = self.const_f32(&n.input[c]) {
                if !self.consts.contains_key(&n.input[other]) {
                    return Some((v, n.input[other].clone()));
                }
            }
        }
        None
    }

    /// Checks the conv attributes the core supports and returns (kernel, stride, pad).
    fn conv_attrs(&self, idx: usize) -> R<(usize, usize, usize)> {
        let n = &self.nodes[idx];
        let ks = attr_ints(n, "kernel_shape").unwrap_or_default();
        let strides = attr_ints(n, "strides").unwrap_or(vec![1, 1]);
        let pads = attr_ints(n, "pads").unwrap_or(vec![0, 0, 0, 0]);
        let dil = attr_ints(n, "dilations").unwrap_or(vec![1, 1]);
        if attr_int(n, "group").unwrap_or(1) != 1 {
            return self.err(idx, "grouped convolution");
        }
        if attr(n, "auto_pad").is_some_and(|a| !a.s.is_empty() && a.s != b"NOTSET") {
            return self.err(idx, "auto_pad");
        }
        if ks.len() != 2 || ks[0] != ks[1] || strides.len() != 2 || strides[0] != strides[1] || dil != [1, 1] {
            return self.err(idx, format!("needs a square kernel, equal strides, no dilation (kernel {ks:?}, strides {strides:?}, dilations {dil:?})"));
        }
        if pads.len() != 4 || pads.iter().any(|&p| p != pads[0]) {
            return self.err(idx, format!("needs equal padding on all sides (pads {pads:?})"));
        }
        Ok((ks[0] as usize, strides[0] as usize, pads[0] as usize))
    }

    /// Loads a conv weight `[Cout, Cin, K, K]` (or, transposed, `[Cin, Cout, K, K]`) and its bias,
    /// repacked to `[K, K, Cin, Cout]`.
    fn load_weights(&self, idx: usize, transposed: bool) -> R<IrWeights> {
        let n = &self.nodes[idx];
        let Some((shape, w)) = n.input.get(1).and_then(|v| self.const_f32(v)) else {
            return self.err(idx, "weights are not a constant");
        };
        if shape.len() != 4 || shape[2] != shape[3] {
            return self.err(idx, format!("weight shape {shape:?} is not [O, I, K, K]"));
        }
        let (cout, cin) = if transposed { (shape[1], shape[0]) } else { (shape[0], shape[1]) };
        let k = shape[2];
        let bias = match n.input.get(2).filter(|s| !s.is_empty()) {
            Some(b) => match self.const_f32(b) {
                Some((s, v)) if v.len() == cout && s.len() == 1 => v,
                _ => return self.err(idx, "bias is not a constant vector of Cout"),
            },
            None => vec![0.0; cout],
        };
        let mut packed = vec![0f32; w.len()];
        for a in 0..shape[0] {
            for b in 0..shape[1] {
                let (co, ci) = if transposed { (b, a) } else { (a, b) };
                for ky in 0..k {
                    for kx in 0..k {
                        packed[((ky * k + kx) * cin + ci) * cout + co] = w[((a * shape[1] + b) * k + ky) * k + kx];
                    }
                }
            }
        }
        Ok(IrWeights { kernel: k, cin, cout, weight: packed, bias })
    }

    /// If value `v`'s sole consumer is an activation the conv can fuse, marks it and returns it with
    /// its output value.
    fn fuse_act(&mut self, v: &str) -> (Activation, String) {
        if let Some(i) = self.sole_consumer(v).filter(|&i| !self.used[i]) {
            let n = &self.nodes[i];
            let act = match n.op_type.as_str() {
                "LeakyRelu" => Some(Activation::LeakyRelu(attr(n, "alpha").map(|a| a.f).unwrap_or(0.01))),
                "Relu" => Some(Activation::Relu),
                _ => None,
            };
            if let Some(act) = act {
                self.used[i] = true;
                return (act, n.output[0].clone());
            }
        }
        (Activation::None, v.to_string())
    }

    fn push(&mut self, layer: IrLayer) {
        self.g.layers.push(layer);
    }

    fn conv(&mut self, idx: usize) -> R<()> {
        let n = &self.nodes[idx];
        let (k, s, p) = self.conv_attrs(idx)?;
        let x = self.value(idx, &n.input[0])?;
        let [h, w, c] = self.g.tensors[x].shape;
        let wts = self.load_weights(idx, false)?;
        if wts.cin != c || wts.kernel != k {
            return self.err(idx, format!("weight expects {} input channels, input has {c}", wts.cin));
        }
        if p != k / 2 || ![1, 3, 5, 7].contains(&k) || ![1, 2].contains(&s) {
            return self.err(idx, format!("needs kernel 1/3/5/7, stride 1/2 and 'same' padding k/2 (k {k}, s {s}, pad {p})"));
        }
        let (ho, wo) = ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1);
        let out = n.output[0].clone();
        let name = node_name(n, idx);
        // Disparity head: Conv -> Sigmoid -> Mul(a) -> Add(b) = graph output.
        if let Some(sig) = self.sole_consumer_op(&out, "Sigmoid") {
            let sig_out = self.nodes[sig].output[0].clone();
            let mul = self.sole_consumer_op(&sig_out, "Mul");
            let add = mul.and_then(|m| self.sole_consumer_op(&self.nodes[m].output[0].clone(), "Add"));
            if let (Some(m), Some(a)) = (mul, add) {
                let (Some((av, _)), Some((bv, _))) = (self.const_operand(m), self.const_operand(a)) else {
                    return self.err(m, "disparity affine needs constant scalars");
                };
                let disp_name = self.nodes[a].output[0].clone();
                if av.len() != 1 || bv.len() != 1 || !self.graph_outputs.contains(&disp_name) || s != 1 || wts.cout != 1 {
                    return self.err(idx, "disparity head must be a stride-1 conv to one channel, scalar affine, graph output");
                }
                for i in [sig, m, a] {
                    self.used[i] = true;
                }
                self.g.disp_ab = (av[0], bv[0]);
                let t = self.g.add_tensor(&disp_name, [ho, wo, 1], TensorRole::Disparity);
                self.g.disparity = t;
                self.values.insert(disp_name, t);
                self.push(IrLayer { name, op: Op::DisparityHead, act: Activation::None, stride: 1, pad: p, inputs: vec![x], outputs: vec![t], weights: Some(wts) });
                return Ok(());
            }
        }
        // Pose head: Conv(1x1) -> ReduceMean(H, W) -> Mul(scale) = graph output.
        if let Some(rm) = self.sole_consumer_op(&out, "ReduceMean") {
            let rn = &self.nodes[rm];
            let axes = attr_ints(rn, "axes").or_else(|| rn.input.get(1).and_then(|a| self.const_i64(a))).unwrap_or_default();
            let keep = attr_int(rn, "keepdims").unwrap_or(1);
            let axes_ok = axes.len() == 2 && axes.iter().all(|&a| [2, 3, -1, -2].contains(&a)) && axes[0] != axes[1];
            let mul = self.sole_consumer_op(&rn.output[0].clone(), "Mul");
            if let Some(m) = mul {
                let Some((scale, _)) = self.const_operand(m) else { return self.err(m, "pose scale must be constant") };
                let pose_name = self.nodes[m].output[0].clone();
                if !axes_ok || keep != 0 || k != 1 || wts.cout != 6 || scale.len() != 6 || !self.graph_outputs.contains(&pose_name) {
                    return self.err(idx, "pose head must be a 1x1 conv to 6, mean over H and W (keepdims 0), 6 scales, graph output");
                }
                self.used[rm] = true;
                self.used[m] = true;
                self.g.pose_scale.copy_from_slice(&scale);
                let t = self.g.add_tensor(&pose_name, [1, 1, 6], TensorRole::Pose);
                self.g.pose = t;
                self.values.insert(pose_name, t);
                self.push(IrLayer { name, op: Op::PoseHead, act: Activation::None, stride: 1, pad: 0, inputs: vec![x], outputs: vec![t], weights: Some(wts) });
                return Ok(());
            }
        }
        let (act, out_name) = self.fuse_act(&out);
        let t = self.g.add_tensor(&out_name, [ho, wo, wts.cout], TensorRole::Activation);
        self.values.insert(out_name, t);
        self.push(IrLayer { name, op: Op::Conv, act, stride: s, pad: p, inputs: vec![x], outputs: vec![t], weights: Some(wts) });
        Ok(())
    }

    fn conv_transpose(&mut self, idx: usize) -> R<()> {
        let n = &self.nodes[idx];
        let (k, s, p) = self.conv_attrs(idx)?;
        if attr(n, "output_shape").is_some() {
            return self.err(idx, "explicit output_shape");
        }
        let op = attr_ints(n, "output_padding").unwrap_or(vec![0, 0]);
        if op.len() != 2 || op[0] != op[1] || op[0] < 0 || op[0] as usize >= s {
            return self.err(idx, format!("output_padding {op:?}"));
        }
        if k != 3 || s != 2 || p >= k {
            return self.err(idx, format!("needs kernel 3, stride 2 (k {k}, s {s}, pad {p})"));
        }
        let x = self.value(idx, &n.input[0])?;
        let [h, w, c] = self.g.tensors[x].shape;
        let wts = self.load_weights(idx, true)?;
        if wts.cin != c {
            return self.err(idx, format!("weight expects {} input channels, input has {c}", wts.cin));
        }
        let full = |n: usize| (n - 1) * s + k + op[0] as usize - 2 * p;
        let (mut ho, mut wo) = (full(h), full(w));
        let name = node_name(n, idx);
        let (act, mut out_name) = self.fuse_act(&n.output[0].clone());
        // Crops: Slice(starts 0, ends e, axes 2 or 3, steps 1).
        while let Some(sl) = self.sole_consumer_op(&out_name, "Slice") {
            let sn = &self.nodes[sl];
            let get = |i: usize| sn.input.get(i).and_then(|v| self.const_i64(v));
            let (starts, ends, axes) = (get(1), get(2), get(3));
            let steps = get(4).unwrap_or(vec![1]);
            let (Some(starts), Some(ends), Some(axes)) = (starts, ends, axes) else {
                return self.err(sl, "crop needs constant starts, ends and axes");
            };
            if starts.iter().any(|&v| v != 0) || steps.iter().any(|&v| v != 1) || ends.len() != axes.len() {
                return self.err(sl, "only crops from the top-left with step 1 are supported");
            }
            for (&a, &e) in axes.iter().zip(&ends) {
                let e = e.max(0) as usize;
                match a {
                    2 | -2 => ho = ho.min(e),
                    3 | -1 => wo = wo.min(e),
                    _ => return self.err(sl, "crop only along H and W"),
                }
            }
            self.used[sl] = true;
            out_name = sn.output[0].clone();
        }
        if ho == 0 || wo == 0 {
            return self.err(idx, "crop leaves nothing");
        }
        let t = self.g.add_tensor(&out_name, [ho, wo, wts.cout], TensorRole::Activation);
        self.values.insert(out_name, t);
        self.push(IrLayer { name, op: Op::ConvTranspose, act, stride: s, pad: p, inputs: vec![x], outputs: vec![t], weights: Some(wts) });
        Ok(())
    }

    /// Tries the ConvLSTM pattern rooted at Concat node `idx`; Ok(false) if it does not start here.
    fn conv_lstm(&mut self, idx: usize) -> R<bool> {
        let n = &self.nodes[idx];
        if n.input.len() != 2 || !self.state_inputs.contains(&n.input[1]) {
            return Ok(false);
        }
        let Some(conv) = self.sole_consumer_op(&n.output[0], "Conv") else { return Ok(false) };
        let Some(split) = self.sole_consumer_op(&self.nodes[conv].output[0].clone(), "Split") else { return Ok(false) };
        let sp = &self.nodes[split];
        if sp.output.len() != 4 || attr_int(sp, "axis").unwrap_or(0) != 1 {
            return self.err(split, "ConvLSTM gate split must be 4 ways along channels");
        }
        let h_in = n.input[1].clone();
        let x = self.value(idx, &n.input[0])?;
        let h_t = self.value(idx, &h_in)?;
        let (k, s, p) = self.conv_attrs(conv)?;
        let wts = self.load_weights(conv, false)?;
        let [hh, ww, cx] = self.g.tensors[x].shape;
        let [sh, sw, c] = self.g.tensors[h_t].shape;
        if s != 1 || p != k / 2 || (sh, sw) != (hh, ww) || wts.cin != cx + c || wts.cout != 4 * c {
            return self.err(conv, "ConvLSTM gate conv must be stride 1, 'same', [x, h] -> 4C");
        }
        let gate = |i: usize, op: &str| -> R<usize> {
            match self.sole_consumer_op(&self.nodes[split].output[i], op) {
                Some(v) => Ok(v),
                None => self.err(split, format!("gate {i} must feed exactly one {op}")),
            }
        };
        let (si, tj, sf, so) = (gate(0, "Sigmoid")?, gate(1, "Tanh")?, gate(2, "Sigmoid")?, gate(3, "Sigmoid")?);
        let out = |i: usize| self.nodes[i].output[0].clone();
        let mul_of = |a: &str, b: &str| -> Option<usize> {
            let ca = self.consumers.get(a)?;
            ca.iter().copied().find(|&m| {
                let mn = &self.nodes[m];
                mn.op_type == "Mul" && mn.input.len() == 2 && ((mn.input[0] == a && mn.input[1] == b) || (mn.input[0] == b && mn.input[1] == a))
            })
        };
        // f * c: the Mul that takes sigmoid(f) and a state input.
        let Some(m_fc) = self.consumers.get(&out(sf)).and_then(|c| c.first().copied()) else {
            return self.err(sf, "forget gate unused");
        };
        let mn = &self.nodes[m_fc];
        let c_in = mn.input.iter().find(|v| **v != out(sf)).cloned().unwrap_or_default();
        if mn.op_type != "Mul" || !self.state_inputs.contains(&c_in) {
            return self.err(m_fc, "forget gate must multiply the cell-state input");
        }
        let Some(m_ij) = mul_of(&out(si), &out(tj)) else { return self.err(si, "sigmoid(i) * tanh(j) missing") };
        let Some(add) = self.sole_consumer_op(&out(m_fc), "Add") else { return self.err(m_fc, "c' = f*c + i*j missing") };
        let an = &self.nodes[add];
        if !(an.input.contains(&out(m_ij)) && an.input.contains(&out(m_fc))) {
            return self.err(add, "c' = f*c + i*j has other operands");
        }
        let c_out = out(add);
        let Some(tc) = self.consumers.get(&c_out).and_then(|cs| cs.iter().copied().find(|&i| self.nodes[i].op_type == "Tanh")) else {
            return self.err(add, "tanh(c') missing");
        };
        let Some(m_h) = mul_of(&out(tc), &out(so)) else { return self.err(tc, "h' = tanh(c') * sigmoid(o) missing") };
        let h_out = out(m_h);
        // The old state must not be read anywhere else, since the core updates it in place.
        if self.consumers.get(&h_in).map(|v| v.len()) != Some(1) || self.consumers.get(&c_in).map(|v| v.len()) != Some(1) {
            return self.err(idx, "the previous h and c may only be read by their cell");
        }
        for (state, new) in [(&h_in, &h_out), (&c_in, &c_out)] {
            if !self.graph_outputs.contains(new) {
                return self.err(idx, format!("new state '{new}' of '{state}' is not a graph output"));
            }
            if *new != format!("{state}_out") {
                return Err(ImportError::Interface(format!("state output '{new}' does not pair with input '{state}' (expected '{state}_out')")));
            }
        }
        let c_t = self.value(idx, &c_in)?;
        if self.g.tensors[c_t].shape != [sh, sw, c] {
            return self.err(idx, "h and c shapes differ");
        }
        for i in [idx, conv, split, si, tj, sf, so, m_fc, m_ij, add, tc, m_h] {
            self.used[i] = true;
        }
        let name = node_name(&self.nodes[conv], conv);
        let gates = self.g.add_tensor(&format!("{name}.gates"), [hh, ww, 4 * c], TensorRole::Gates);
        self.values.insert(h_out, h_t);
        self.values.insert(c_out, c_t);
        self.push(IrLayer { name, op: Op::ConvLstm, act: Activation::None, stride: 1, pad: p, inputs: vec![x, h_t, c_t, gates], outputs: vec![h_t, c_t], weights: Some(wts) });
        Ok(true)
    }

    fn concat(&mut self, idx: usize) -> R<()> {
        let n = &self.nodes[idx];
        if attr_int(n, "axis") != Some(1) || n.input.len() != 2 {
            return self.err(idx, "only two-input concats along channels are supported");
        }
        let a = self.value(idx, &n.input[0])?;
        let b = self.value(idx, &n.input[1])?;
        let ([h, w, ca], [hb, wb, cb]) = (self.g.tensors[a].shape, self.g.tensors[b].shape);
        if (h, w) != (hb, wb) {
            return self.err(idx, format!("inputs of {h}x{w} and {hb}x{wb} pixels"));
        }
        let out = n.output[0].clone();
        let t = self.g.add_tensor(&out, [h, w, ca + cb], TensorRole::Activation);
        self.values.insert(out, t);
        let name = node_name(n, idx);
        self.push(IrLayer { name, op: Op::Concat, act: Activation::None, stride: 0, pad: 0, inputs: vec![a, b], outputs: vec![t], weights: None });
        Ok(())
    }

    fn activation(&mut self, idx: usize, act: Activation) -> R<()> {
        let n = &self.nodes[idx];
        let x = self.value(idx, &n.input[0])?;
        let shape = self.g.tensors[x].shape;
        let out = n.output[0].clone();
        let t = self.g.add_tensor(&out, shape, TensorRole::Activation);
        self.values.insert(out, t);
        let name = node_name(n, idx);
        self.push(IrLayer { name, op: Op::Activation, act, stride: 0, pad: 0, inputs: vec![x], outputs: vec![t], weights: None });
        Ok(())
    }

    fn run(&mut self) -> R<()> {
        for idx in 0..self.nodes.len() {
            if self.used[idx] {
                continue;
            }
            self.used[idx] = true;
            let n = &self.nodes[idx];
            match n.op_type.as_str() {
                "Constant" => {}
                "Conv" => self.conv(idx)?,
                "ConvTranspose" => self.conv_transpose(idx)?,
                "Concat" => {
                    if !self.conv_lstm(idx)? {
                        self.concat(idx)?
                    }
                }
                "LeakyRelu" => {
                    let alpha = attr(n, "alpha").map(|a| a.f).unwrap_or(0.01);
                    self.activation(idx, Activation::LeakyRelu(alpha))?
                }
                "Relu" => self.activation(idx, Activation::Relu)?,
                "Sigmoid" => self.activation(idx, Activation::Sigmoid)?,
                "Tanh" => self.activation(idx, Activation::Tanh)?,
                "Identity" => {
                    let t = self.value(idx, &n.input[0])?;
                    self.values.insert(n.output[0].clone(), t);
                }
                other => return self.err(idx, format!("no dsn layer implements {other} here")),
            }
        }
        Ok(())
    }
}

/// Reads the `[1, C, H, W]` shape of a graph input or output.
fn nchw(v: &pb::ValueInfoProto) -> Option<[usize; 4]> {
    let pb::type_proto::Value::TensorType(tt) = v.r#type.as_ref()?.value.as_ref()?;
    let dims: Vec<usize> = tt
        .shape
        .as_ref()?
        .dim
        .iter()
        .map(|d| match d.value {
            Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) if v > 0 => Some(v as usize),
            _ => None,
        })
        .collect::<Option<_>>()?;
    dims.try_into().ok()
}

/// The metadata of an ONNX file as (key, value) pairs in file order (reference/export.py writes
/// `dsn.preset`, `dsn.params`, `dsn.macs`, `dsn.intrinsics` and more).
pub fn metadata(path: &Path) -> Result<Vec<(String, String)>, ImportError> {
    let proto = tract_onnx::onnx()
        .proto_model_for_path(path)
        .map_err(|e| ImportError::Load { path: path.display().to_string(), why: format!("{e:#}") })?;
    Ok(proto.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect())
}

/// Imports an ONNX file. `intrinsics` overrides the `dsn.intrinsics` metadata (fx, fy, cx, cy pixels).
pub fn import(path: &Path, intrinsics: Option<[f32; 4]>) -> Result<Graph, ImportError> {
    let load_err = |e: TractError| ImportError::Load { path: path.display().to_string(), why: format!("{e:#}") };
    let onnx = tract_onnx::onnx();
    let proto = onnx.proto_model_for_path(path).map_err(load_err)?;
    let graph = proto.graph.as_ref().ok_or_else(|| ImportError::Interface("no graph".into()))?;
    let mut consts = HashMap::new();
    for init in &graph.initializer {
        let t = tract_onnx::tensor::load_tensor(&*onnx.provider, init, None).map_err(load_err)?;
        consts.insert(init.name.clone(), t);
    }
    for n in graph.node.iter().filter(|n| n.op_type == "Constant") {
        if let Some(t) = attr(n, "value").and_then(|a| a.t.as_ref()) {
            let t = tract_onnx::tensor::load_tensor(&*onnx.provider, t, None).map_err(load_err)?;
            consts.insert(n.output[0].clone(), t);
        }
    }
    let mut consumers: HashMap<String, Vec<usize>> = HashMap::new();
    for (i, n) in graph.node.iter().enumerate() {
        for v in n.input.iter().filter(|v| !v.is_empty()) {
            consumers.entry(v.clone()).or_default().push(i);
        }
    }
    let inputs: Vec<&pb::ValueInfoProto> = graph.input.iter().filter(|i| !consts.contains_key(&i.name)).collect();
    let Some(image) = inputs.iter().find(|i| i.name == "image").or(inputs.first()) else {
        return Err(ImportError::Interface("no graph input".into()));
    };
    let Some([1, 3, h, w]) = nchw(image) else {
        return Err(ImportError::Interface(format!("input '{}' must be [1, 3, H, W] with fixed sizes", image.name)));
    };
    // usize::MAX: not found yet (checked once the graph is read).
    let mut g = Graph { disparity: usize::MAX, pose: usize::MAX, ..Graph::default() };
    let mut values = HashMap::new();
    g.input = g.add_tensor(&image.name, [h, w, 3], TensorRole::Input);
    values.insert(image.name.clone(), g.input);
    let mut state_inputs = vec![];
    for i in inputs.iter().filter(|i| i.name != image.name) {
        let Some([1, c, sh, sw]) = nchw(i) else {
            return Err(ImportError::Interface(format!("state input '{}' must be [1, C, H, W]", i.name)));
        };
        let t = g.add_tensor(&i.name, [sh, sw, c], TensorRole::State);
        g.states.push(t);
        values.insert(i.name.clone(), t);
        state_inputs.push(i.name.clone());
    }
    let mut imp = Importer {
        nodes: &graph.node,
        consts,
        consumers,
        used: vec![false; graph.node.len()],
        values,
        graph_outputs: graph.output.iter().map(|o| o.name.clone()).collect(),
        state_inputs,
        g,
    };
    imp.run()?;
    let mut g = imp.g;
    if g.disparity == usize::MAX || g.pose == usize::MAX {
        return Err(ImportError::Interface("the graph needs a disparity head and a pose head".into()));
    }
    if g.tensors[g.disparity].shape != [h, w, 1] {
        return Err(ImportError::Interface("disparity must have the input's size".into()));
    }
    for o in &imp.graph_outputs {
        if !imp.values.contains_key(o) {
            return Err(ImportError::Interface(format!("graph output '{o}' is not produced by a mapped layer")));
        }
    }
    let cells = g.layers.iter().filter(|l| l.op == Op::ConvLstm).count();
    if cells * 2 != g.states.len() {
        return Err(ImportError::Interface(format!("{} state inputs but {cells} ConvLSTM cells", g.states.len())));
    }
    g.intrinsics = match intrinsics {
        Some(i) => i,
        None => {
            let meta = proto.metadata_props.iter().find(|p| p.key == "dsn.intrinsics").ok_or_else(|| {
                ImportError::Interface("no dsn.intrinsics metadata in the ONNX file; pass --intrinsics fx,fy,cx,cy".into())
            })?;
            parse_intrinsics(&meta.value).map_err(ImportError::Interface)?
        }
    };
    // Optional timing metadata (reference/export.py from version 3): absent means not stated.
    let prop = |key: &str| proto.metadata_props.iter().find(|p| p.key == key).map(|p| p.value.trim().to_string());
    if let Some(v) = prop("dsn.frame_interval_us") {
        g.frame_interval_us = v.parse().map_err(|_| ImportError::Interface(format!("dsn.frame_interval_us '{v}' is not a whole number of microseconds")))?;
    }
    if let Some(v) = prop("dsn.max_stride") {
        g.max_stride = v.parse().ok().filter(|&s: &u16| s >= 1).ok_or_else(|| ImportError::Interface(format!("dsn.max_stride '{v}' is not a stride from 1 to 65535")))?;
    }
    Ok(g)
}

/// Parses `fx,fy,cx,cy` (pixels).
pub fn parse_intrinsics(s: &str) -> Result<[f32; 4], String> {
    let v: Vec<f32> = s.split(',').map(|p| p.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|e| format!("intrinsics '{s}': {e}"))?;
    v.try_into().map_err(|_| format!("intrinsics '{s}' must be four numbers fx,fy,cx,cy"))
}
