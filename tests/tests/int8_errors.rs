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
    assert!(e.contains("holds no sequences"), "{e}");
    std::fs::write(dir.join("a.rgb"), [0u8; 100]).unwrap();
    let e = read_calibration(&dir, 8, 8).unwrap_err().to_string();
    assert!(e.contains("a.rgb") && e.contains("whole number"), "{e}");
    std::fs::write(dir.join("a.rgb"), [frame(), frame()].concat()).unwrap();
    let seqs = read_calibration(&dir, 8, 8).unwrap();
    assert_eq!((seqs.len(), seqs[0].len()), (1, 2));
    assert!(write_int8_blob(&g, &seqs).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

fn png(path: &std::path::Path, w: u32, h: u32) {
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 13 % 256) as u8).collect();
    let mut out = vec![];
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&rgb).unwrap();
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn tum_calibration_folders_are_checked() {
    use dsn_quantize::calib::{read_calibration_dir, InputSpec};
    let g = micro_graph();
    let spec = InputSpec { height: 8, width: 8, intrinsics: Some(g.intrinsics) };
    let root = std::env::temp_dir().join(format!("dsn-int8-tum-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let seq = root.join("seq1");
    std::fs::create_dir_all(seq.join("rgb")).unwrap();
    std::fs::write(seq.join("rgb.txt"), "# color images\n0.000 rgb/0.png\n0.033 rgb/1.png\n").unwrap();
    // A listed frame is missing.
    png(&seq.join("rgb/0.png"), 8, 8);
    let e = read_calibration_dir(&root, spec).unwrap_err().to_string();
    assert!(e.contains("1.png"), "{e}");
    // A truncated PNG.
    let bytes = std::fs::read(seq.join("rgb/0.png")).unwrap();
    std::fs::write(seq.join("rgb/1.png"), &bytes[..bytes.len() / 2]).unwrap();
    let e = read_calibration_dir(&root, spec).unwrap_err().to_string();
    assert!(e.contains("1.png") && (e.contains("truncated") || e.contains("PNG")), "{e}");
    // Both good: one sequence of two frames.
    png(&seq.join("rgb/1.png"), 8, 8);
    let (seqs, summary) = read_calibration_dir(&root, spec).unwrap();
    assert_eq!((summary.sequences, summary.frames, seqs.len(), seqs[0].len()), (1, 2, 1, 2));
    assert_eq!(seqs[0][0].len(), 8 * 8 * 3);
    // A timestamp gap of ten frame steps resets the state: two runs.
    std::fs::write(seq.join("rgb.txt"), "0.000 rgb/0.png\n0.033 rgb/1.png\n0.066 rgb/0.png\n0.400 rgb/1.png\n").unwrap();
    let (seqs, summary) = read_calibration_dir(&seq, spec).unwrap();
    assert_eq!((summary.frames, summary.runs, seqs[0].len(), seqs[1].len()), (4, 2, 3, 1));
    // Frames of another size need intrinsics.txt, which must match them.
    std::fs::write(seq.join("rgb.txt"), "0.0 rgb/big.png\n").unwrap();
    png(&seq.join("rgb/big.png"), 16, 16);
    let e = read_calibration_dir(&root, spec).unwrap_err().to_string();
    assert!(e.contains("16 x 16") && e.contains("intrinsics.txt"), "{e}");
    std::fs::write(seq.join("intrinsics.txt"), "# width height fx fy cx cy\n12 12 8 8 5.5 5.5\n").unwrap();
    let e = read_calibration_dir(&root, spec).unwrap_err().to_string();
    assert!(e.contains("intrinsics.txt is for 12 x 12"), "{e}");
    let [fx, fy, cx, cy] = g.intrinsics;
    std::fs::write(seq.join("intrinsics.txt"), format!("16 16 {} {} {} {}\n", fx * 1.5, fy * 1.5, cx * 1.5 + 1.0, cy * 1.5 + 1.0)).unwrap();
    let (seqs, _) = read_calibration_dir(&root, spec).unwrap();
    assert_eq!(seqs[0][0].len(), 8 * 8 * 3);
    // An empty list.
    std::fs::write(seq.join("rgb.txt"), "# nothing\n").unwrap();
    let e = read_calibration_dir(&root, spec).unwrap_err().to_string();
    assert!(e.contains("lists no frames"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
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

#[test]
fn a_reduction_that_could_overflow_is_refused_by_name() {
    let mut g = micro_graph();
    // The pose head sums its 1x1 conv over every pixel: a bias near 2^29 in accumulator units,
    // times the pixels, cannot be proven to fit int32.
    let pose = g.layers.iter_mut().find(|l| l.op == Op::PoseHead).expect("pose head");
    let w = pose.weights.as_mut().unwrap();
    for k in 0..w.cout {
        let amax = (0..w.cin).map(|ci| w.weight[ci * w.cout + k].abs()).fold(0f32, f32::max);
        w.bias[k] = 3e4 * amax;
    }
    let e = write_int8_blob(&g, &[vec![frame(), frame()]]).unwrap_err().to_string();
    assert!(e.contains("pose") && e.contains("could overflow"), "{e}");
}
