//! What quantization costs on the trained models: the committed int8 and f16 blobs against float
//! (dsn's f32 path on the same ONNX, which the float reference suite ties to tract) on dsn-sim test
//! sequences rendered here exactly as reference/make_data.sh renders them, scored with the paper
//! protocol (docs/results.md). The budgets are the product's: int8 abs-rel and sc-inv within 3 %
//! (relative) of float's, f16 within 0.5 %.
//!
//! This runs all ten test sequences, the figures `dsn-quantize verify` gives and docs/results.md
//! reports (on three of them, as it once ran, the sc-inv change of one int8 calibration of edge was
//! +3.5 % where all ten give +2.5 %: a budget is a property of the split, not of a subset).
//!
//!     cargo test --release -p dsn-tests --test quantized_accuracy -- --nocapture

use dsn_quantize::verify::{verify, FloatEngine, VerifyOptions};
use dsn_tests::{data_dir, onnx, render_split, split_seeds, temp_dir, Split};

const INT8_BUDGET: f64 = 0.03;
const F16_BUDGET: f64 = 0.005;

fn check(preset: &str) {
    let seeds = split_seeds(Split::Test);
    let dir = render_split(&temp_dir(&format!("accuracy-{preset}")), &seeds);
    let blobs = [data_dir().join(format!("{preset}-int8.dsn")), data_dir().join(format!("{preset}-f16.dsn"))];
    let opts = VerifyOptions { window: 10, sequence: false, float: FloatEngine::Dsn, progress: false, intrinsics: None };
    let v = verify(&blobs, &onnx(preset), &dir, opts).expect("verify");
    println!("{preset}, test seeds {seeds:?}, paper protocol\n{}", v.table(false));
    let _ = std::fs::remove_dir_all(&dir);
    for (b, budget) in v.blobs.iter().zip([INT8_BUDGET, F16_BUDGET]) {
        for (what, change) in [("abs-rel", b.paper_abs_rel_change), ("sc-inv", b.paper_sc_inv_change)] {
            assert!(change.abs() <= budget, "{preset} {}: {what} changes by {:+.2}% against float (budget {:.1}%)", b.path, 100.0 * change, 100.0 * budget);
        }
    }
}

#[test]
fn edge_int8_and_f16_within_budget() {
    check("edge");
}

#[test]
fn tiny_int8_and_f16_within_budget() {
    check("tiny");
}
