//! The converter refuses what it cannot map, naming the node and its op, and writes nothing.

use std::path::Path;

use dsn_quantize::{convert, TargetPrecision};
use dsn_tests::onnx;
use prost::Message;
use tract_onnx::pb::ModelProto;
use tract_onnx::prelude::*;

fn edited(name: &str, edit: impl FnOnce(&mut ModelProto)) -> std::path::PathBuf {
    let mut proto = tract_onnx::onnx().proto_model_for_path(onnx("tiny")).unwrap();
    edit(&mut proto);
    let dir = std::env::temp_dir().join(format!("dsn-import-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.onnx"));
    std::fs::write(&path, proto.encode_to_vec()).unwrap();
    path
}

fn error_of(path: &Path) -> String {
    format!("{:#}", convert(path, TargetPrecision::F32, None).expect_err("conversion must fail"))
}

#[test]
fn unsupported_activation_names_node_and_op() {
    let path = edited("elu", |p| {
        let n = p.graph.as_mut().unwrap().node.iter_mut().find(|n| n.op_type == "LeakyRelu").unwrap();
        n.op_type = "Elu".into();
        n.name = "the_elu_node".into();
    });
    let e = error_of(&path);
    assert!(e.contains("the_elu_node") && e.contains("Elu"), "{e}");
}

#[test]
fn grouped_and_dilated_convs_are_refused() {
    for (attr, value) in [("group", 2i64), ("dilations", 2)] {
        let path = edited(attr, |p| {
            let n = p.graph.as_mut().unwrap().node.iter_mut().find(|n| n.op_type == "Conv").unwrap();
            n.name = "first_conv".into();
            let a = n.attribute.iter_mut().find(|a| a.name == attr).unwrap();
            if a.ints.is_empty() {
                a.i = value;
            } else {
                a.ints = vec![value, value];
            }
        });
        let e = error_of(&path);
        assert!(e.contains("first_conv") && e.contains("Conv"), "{attr}: {e}");
    }
}

#[test]
fn broken_lstm_state_pairing_is_refused() {
    let path = edited("pairing", |p| {
        let g = p.graph.as_mut().unwrap();
        let out = g.output.iter_mut().find(|o| o.name == "lstm0_c_out").unwrap();
        out.name = "renamed".into();
        for n in g.node.iter_mut() {
            for v in n.output.iter_mut().chain(n.input.iter_mut()) {
                if v == "lstm0_c_out" {
                    *v = "renamed".into();
                }
            }
        }
    });
    let e = error_of(&path);
    assert!(e.contains("lstm0_c") && e.contains("renamed"), "{e}");
}

#[test]
fn missing_and_garbage_files_are_errors() {
    let e = error_of(Path::new("/nonexistent/model.onnx"));
    assert!(e.contains("/nonexistent/model.onnx"), "{e}");
    let dir = std::env::temp_dir().join(format!("dsn-import-garbage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("garbage.onnx");
    std::fs::write(&p, b"\x08\x01not an onnx model at all").unwrap();
    assert!(convert(&p, TargetPrecision::F32, None).is_err());
}
