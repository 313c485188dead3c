//! The committed models have the paper's architecture (Wang, Frahm, Pizer 2018, after DispNet): "The
//! kernel size for all convolution layers is 3, except for the first two convolution layers, which
//! are 7 and 5", an encoder of six stride-2 levels down to 1/64, a decoder of stride-2 transposed
//! convs back up, and three ConvLSTM cells, here at the encoder levels the ONNX metadata names
//! (`dsn.lstm_levels`, 0-based: level `l` runs at 1/2^(l+1)).
//!
//! Read through the importer, so what is checked is what the quantizer converts and the core runs:
//! tests/data/tiny.onnx, tests/data/edge.onnx and the firmware's firmware/data/micro.onnx.

use std::path::{Path, PathBuf};

use dsn_core::Op;
use dsn_quantize::ir::Graph;
use dsn_quantize::onnx_import::{import, metadata};

/// Encoder levels (stride-2 steps) of DispNet and the paper.
const LEVELS: usize = 6;

fn models() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    vec![dsn_tests::onnx("tiny"), dsn_tests::onnx("edge"), root.join("firmware/data/micro.onnx")]
}

fn kernel(g: &Graph, i: usize) -> usize {
    g.layers[i].weights.as_ref().map(|w| w.kernel).unwrap_or_else(|| panic!("layer {} has no weights", g.layers[i].name))
}

/// `ceil(n / 2^k)`: the size after `k` stride-2 convs with padding k / 2.
fn down(n: usize, k: usize) -> usize {
    (0..k).fold(n, |n, _| n.div_ceil(2))
}

fn lstm_levels(path: &Path) -> Vec<usize> {
    let meta = metadata(path).unwrap();
    let (_, v) = meta.iter().find(|(k, _)| k == "dsn.lstm_levels").unwrap_or_else(|| panic!("{}: no dsn.lstm_levels", path.display()));
    v.split(',').map(|s| s.trim().parse().unwrap()).collect()
}

#[test]
fn first_convs_are_7x7_and_5x5_every_other_is_3x3() {
    for path in models() {
        let g = import(&path, None).unwrap();
        let with_weights: Vec<usize> = (0..g.layers.len()).filter(|&i| g.layers[i].weights.is_some()).collect();
        // The first two layers with weights are the first two convs, in execution order.
        let (a, b) = (with_weights[0], with_weights[1]);
        assert_eq!((g.layers[a].op, g.layers[a].stride, kernel(&g, a)), (Op::Conv, 2, 7), "{}: first conv", path.display());
        assert_eq!((g.layers[b].op, g.layers[b].stride, kernel(&g, b)), (Op::Conv, 1, 5), "{}: second conv", path.display());
        assert_eq!(g.layers[a].outputs[0], g.layers[b].inputs[0], "{}: the 5x5 conv reads the 7x7 conv", path.display());
        for &i in &with_weights[2..] {
            let want = if g.layers[i].op == Op::PoseHead { 1 } else { 3 };
            assert_eq!(kernel(&g, i), want, "{}: layer {} ({:?})", path.display(), g.layers[i].name, g.layers[i].op);
        }
        assert_eq!(g.layers.iter().filter(|l| l.op == Op::PoseHead).count(), 1);
        assert_eq!(g.layers.iter().filter(|l| l.op == Op::DisparityHead).count(), 1);
    }
}

#[test]
fn six_stride_2_levels_down_to_a_64th_and_back_up() {
    for path in models() {
        let g = import(&path, None).unwrap();
        let [h, w, _] = g.tensors[g.input].shape;
        // Follow the encoder from the input: each stride-2 conv that reads the current tensor (or
        // the output of the current level's block) starts a level.
        let mut cur = g.input;
        let mut levels = 0;
        let first_up = g.layers.iter().position(|l| l.op == Op::ConvTranspose).expect("a decoder");
        for l in &g.layers[..first_up] {
            if l.inputs.first() != Some(&cur) {
                continue;
            }
            if l.op == Op::Conv && l.stride == 2 {
                levels += 1;
                let [oh, ow, _] = g.tensors[l.outputs[0]].shape;
                assert_eq!((oh, ow), (down(h, levels), down(w, levels)), "{}: level {levels}", path.display());
            }
            if matches!(l.op, Op::Conv | Op::ConvLstm) {
                cur = l.outputs[0];
            }
        }
        assert_eq!(levels, LEVELS, "{}: stride-2 encoder levels", path.display());
        let [bh, bw, _] = g.tensors[cur].shape;
        assert_eq!((bh, bw), (down(h, LEVELS), down(w, LEVELS)), "{}: the bottleneck is at 1/64", path.display());
        assert_eq!(g.layers[first_up].inputs[0], cur, "{}: the decoder starts at the bottleneck", path.display());
        // The decoder: one stride-2 transposed conv per level, the last one back at the input size.
        let ups: Vec<_> = g.layers.iter().filter(|l| l.op == Op::ConvTranspose).collect();
        assert_eq!(ups.len(), LEVELS, "{}: transposed convs", path.display());
        let [uh, uw, _] = g.tensors[ups[LEVELS - 1].outputs[0]].shape;
        assert_eq!((uh, uw), (h, w), "{}: the last transposed conv reaches full resolution", path.display());
    }
}

#[test]
fn three_cells_at_the_levels_the_metadata_names() {
    for path in models() {
        let g = import(&path, None).unwrap();
        let [h, w, _] = g.tensors[g.input].shape;
        let levels = lstm_levels(&path);
        assert_eq!(levels.len(), 3, "{}: dsn.lstm_levels", path.display());
        let cells: Vec<_> = g.layers.iter().filter(|l| l.op == Op::ConvLstm).collect();
        assert_eq!(cells.len(), 3, "{}: ConvLSTM cells", path.display());
        for (cell, &lv) in cells.iter().zip(&levels) {
            let [ch, cw, _] = g.tensors[cell.outputs[0]].shape;
            assert_eq!((ch, cw), (down(h, lv + 1), down(w, lv + 1)), "{}: cell {} at level {lv}", path.display(), cell.name);
            let wts = cell.weights.as_ref().unwrap();
            assert_eq!(wts.kernel, 3, "{}: the gate conv of {}", path.display(), cell.name);
        }
        assert_eq!(g.states.len(), 6, "{}: h and c of each cell", path.display());
    }
}
