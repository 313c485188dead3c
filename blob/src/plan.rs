//! Arena planning: persistent offsets for the ConvLSTM state, and scratch offsets reused by liveness.
//!
//! Liveness follows the core's validator exactly: a tensor is alive from the step that defines it
//! (0 for the input, `i + 1` for an output of layer `i`) to the last step that reads it; the input and
//! both outputs are pinned for the whole step so they stay readable between steps. Scratch tensors
//! are placed greedily, largest first, at the lowest 64-byte aligned offset that overlaps no placed
//! tensor alive at the same time.

use dsn_core::blob::align_up;
use dsn_core::Op;

use crate::ir::{Graph, TensorRole};

/// Where every IR tensor lives.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Byte offset of each IR tensor inside its region (persistent or scratch).
    pub offsets: Vec<usize>,
    /// Bytes of the persistent region.
    pub persistent_len: usize,
    /// Bytes of the scratch region.
    pub scratch_len: usize,
}

/// Bytes of an f32 tensor of `shape`.
pub fn f32_bytes(shape: [usize; 3]) -> usize {
    shape.iter().product::<usize>() * 4
}

/// Live interval `[def, last]` of each scratch tensor, in steps.
pub fn live_intervals(g: &Graph) -> Vec<(usize, usize)> {
    let steps = g.layers.len() + 1;
    let mut live = vec![(usize::MAX, 0usize); g.tensors.len()];
    live[g.input] = (0, steps);
    for (i, l) in g.layers.iter().enumerate() {
        let defined: &[usize] = if l.op == Op::ConvLstm { &l.inputs[3..] } else { &l.outputs };
        for &t in defined {
            live[t].0 = live[t].0.min(i + 1);
            live[t].1 = live[t].1.max(i + 1);
        }
        for &t in &l.inputs {
            live[t].1 = live[t].1.max(i + 1);
        }
    }
    for t in [g.disparity, g.pose] {
        live[t].1 = steps;
    }
    live
}

/// Plans both regions for an f32 blob.
pub fn plan(g: &Graph) -> Plan {
    plan_sized(g, &|t| f32_bytes(g.tensors[t].shape))
}

/// Plans both regions with `bytes(t)` the stored size of IR tensor `t` (it depends on the tensor's
/// dtype: 4 bytes per element for f32, 2 for f16 and i16, 1 for i8).
pub fn plan_sized(g: &Graph, bytes: &dyn Fn(usize) -> usize) -> Plan {
    let mut offsets = vec![0usize; g.tensors.len()];
    let mut persistent_len = 0;
    for &s in &g.states {
        offsets[s] = persistent_len;
        persistent_len = align_up(persistent_len + bytes(s));
    }
    let live = live_intervals(g);
    let mut scratch: Vec<usize> = (0..g.tensors.len()).filter(|&t| g.tensors[t].role != TensorRole::State && live[t].0 != usize::MAX).collect();
    scratch.sort_by_key(|&t| (std::cmp::Reverse(bytes(t)), t));
    let mut placed: Vec<(usize, usize, usize)> = vec![]; // (offset, len, tensor)
    let mut scratch_len = 0;
    for &t in &scratch {
        let len = align_up(bytes(t));
        let (d, l) = live[t];
        let mut conflicts: Vec<(usize, usize)> = placed
            .iter()
            .filter(|&&(_, _, o)| !(live[o].1 < d || l < live[o].0))
            .map(|&(off, ln, _)| (off, ln))
            .collect();
        conflicts.sort();
        let mut offset = 0;
        for (off, ln) in conflicts {
            if offset + len <= off {
                break;
            }
            offset = offset.max(off + ln);
        }
        offsets[t] = offset;
        placed.push((offset, len, t));
        scratch_len = scratch_len.max(offset + len);
    }
    Plan { offsets, persistent_len, scratch_len }
}
