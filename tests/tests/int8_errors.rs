//! int8 conversion refuses what the contract cannot hold with an error that names the problem (and,
//! since the blob is only returned on success, nothing is written): missing, empty or wrongly sized
//! calibration data, and a standalone activation.

use dsn_core::{Activation, Op};
use dsn_quantize::int8::{read_calibration, write_int8_blob};
use dsn_quantize::ir::{IrLayer, TensorRole};
use dsn_quantize::micro::micro_graph;

fn frame() -> Vec<u8> {
    (0..8 * 8 * 3).map(|i| (i * 7 % 256) as u8).collect()
}

#[test]
fn calibration_data_errors_are_clear() {
    let g = micro_graph();
    let e = write_int8_blob(&g, &[]).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
    let e = write_int8_blob(&g, &[vec![]]).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
    let e = write_int8_blob(&g, &[vec![frame(), vec![0; 10]]]).unwrap_err().to_string();
    assert!(e.contains("sequence 0, frame 1") && e.contains("192"), "{e}");

    let dir = std::env::temp_dir().join(format!("dsn-int8-calib-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let e = read_calibration(&dir, 8, 8).unwrap_err().to_string();
    assert!(e.contains("calibration folder"), "{e}");
    std::fs::create_dir_all(&dir).unwrap();
    let e = read_calibration(&dir, 8, 8).unwrap_err().to_string();
    assert!(e.contains("no *.rgb"), "{e}");
    std::fs::write(dir.join("a.rgb"), [0u8; 100]).unwrap();
    let e = read_calibration(&dir, 8, 8).unwrap_err().to_string();
    assert!(e.contains("a.rgb") && e.contains("whole number"), "{e}");
    std::fs::write(dir.join("a.rgb"), [frame(), frame()].concat()).unwrap();
    let seqs = read_calibration(&dir, 8, 8).unwrap();
    assert_eq!((seqs.len(), seqs[0].len()), (1, 2));
    assert!(write_int8_blob(&g, &seqs).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn standalone_activation_is_refused_by_name() {
    let mut g = micro_graph();
    // Insert a standalone tanh between the merge conv and the disparity head.
    let merge_out = g.layers[4].outputs[0];
    let shape = g.tensors[merge_out].shape;
    let t = g.add_tensor("merge.tanh", shape, TensorRole::Activation);
    g.layers[5].inputs[0] = t;
    g.layers.insert(5, IrLayer { name: "odd_tanh".into(), op: Op::Activation, act: Activation::Tanh, stride: 0, pad: 0, inputs: vec![merge_out], outputs: vec![t], weights: None });
    let e = write_int8_blob(&g, &[vec![frame()]]).unwrap_err().to_string();
    assert!(e.contains("odd_tanh") && e.contains("outside the int8 contract"), "{e}");
}
