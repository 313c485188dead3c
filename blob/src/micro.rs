//! A micro model with every layer kind at 8 x 8 pixels and seeded weights: seeds for the blob
//! fuzzer and a fast whole-graph case for tests. Not a trained or meaningful network. (Its int8
//! blob needs calibration: `dsn_quantize::micro::micro_blob_int8`.)

use dsn_core::{Activation, Op};

use crate::ir::{Graph, IrLayer, IrWeights, TensorRole};

fn weights(seed: &mut u32, kernel: usize, cin: usize, cout: usize) -> IrWeights {
    let mut next = || {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 17;
        *seed ^= *seed << 5;
        (*seed % 2001) as f32 / 2000.0 - 0.5
    };
    let weight = (0..kernel * kernel * cin * cout).map(|_| next()).collect();
    let bias = (0..cout).map(|_| next() * 0.1).collect();
    IrWeights { kernel, cin, cout, weight, bias }
}

/// The micro graph: conv (3x3, stride 2) -> ConvLSTM -> transposed conv -> concat with the input ->
/// conv -> disparity head, and a pose head on the cell's h.
pub fn micro_graph() -> Graph {
    let mut s = 0x1234_5678u32;
    let mut g = Graph { disp_ab: (0.3, 0.005), pose_scale: [0.01, 0.01, 0.01, 1.0, 1.0, 1.0], intrinsics: [8.0, 8.0, 3.5, 3.5], ..Graph::default() };
    let h0 = g.add_tensor("lstm0_h", [4, 4, 4], TensorRole::State);
    let c0 = g.add_tensor("lstm0_c", [4, 4, 4], TensorRole::State);
    g.states = vec![h0, c0];
    g.input = g.add_tensor("image", [8, 8, 3], TensorRole::Input);
    let a = g.add_tensor("down", [4, 4, 4], TensorRole::Activation);
    let gates = g.add_tensor("cell.gates", [4, 4, 16], TensorRole::Gates);
    let up = g.add_tensor("up", [8, 8, 4], TensorRole::Activation);
    let cat = g.add_tensor("cat", [8, 8, 7], TensorRole::Activation);
    let merge = g.add_tensor("merge", [8, 8, 4], TensorRole::Activation);
    g.disparity = g.add_tensor("disparity", [8, 8, 1], TensorRole::Disparity);
    g.pose = g.add_tensor("pose", [1, 1, 6], TensorRole::Pose);
    let leaky = Activation::LeakyRelu(0.1);
    let layer = |name: &str, op, act, stride, pad, inputs: Vec<usize>, outputs: Vec<usize>, w: Option<IrWeights>| IrLayer {
        name: name.into(),
        op,
        act,
        stride,
        pad,
        inputs,
        outputs,
        weights: w,
    };
    g.layers = vec![
        layer("down", Op::Conv, leaky, 2, 1, vec![g.input], vec![a], Some(weights(&mut s, 3, 3, 4))),
        layer("cell", Op::ConvLstm, Activation::None, 1, 1, vec![a, h0, c0, gates], vec![h0, c0], Some(weights(&mut s, 3, 8, 16))),
        layer("up", Op::ConvTranspose, leaky, 2, 1, vec![h0], vec![up], Some(weights(&mut s, 3, 4, 4))),
        layer("cat", Op::Concat, Activation::None, 0, 0, vec![up, g.input], vec![cat], None),
        layer("merge", Op::Conv, Activation::Relu, 1, 1, vec![cat], vec![merge], Some(weights(&mut s, 3, 7, 4))),
        layer("disp", Op::DisparityHead, Activation::None, 1, 1, vec![merge], vec![g.disparity], Some(weights(&mut s, 3, 4, 1))),
        layer("pose", Op::PoseHead, Activation::None, 1, 0, vec![h0], vec![g.pose], Some(weights(&mut s, 1, 4, 6))),
    ];
    g
}

/// The micro graph as f32 blob bytes.
pub fn micro_blob() -> Vec<u8> {
    let g = micro_graph();
    let plan = crate::plan::plan(&g);
    crate::write::write_f32(&g, &plan).expect("the micro graph is valid by construction")
}

/// The micro graph as f16 blob bytes.
pub fn micro_blob_f16() -> Vec<u8> {
    crate::write_f16(&micro_graph()).expect("the micro graph is valid by construction")
}

#[cfg(test)]
mod tests {
    #[test]
    fn micro_blob_parses_and_runs() {
        let bytes = super::micro_blob();
        let blob = crate::AlignedBlob::from_bytes(&bytes);
        let m = dsn_core::Model::parse(blob.bytes()).unwrap();
        assert_eq!(m.layer_count(), 7);
        let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())];
        let mut exec = dsn_core::Executor::new(&m, dsn_core::as_bytes_mut(&mut arena)).unwrap();
        exec.input_f32_mut().unwrap().fill(0.5);
        exec.run().unwrap();
        let first = exec.pose().unwrap();
        exec.run().unwrap();
        // The state changed between steps, so the pose does too.
        assert_ne!(first, exec.pose().unwrap());
    }
}
