//! One-step latency of tract on a DenseSLAMNet ONNX model, the LSTM state fed back.
//!
//!     tract_bench MODEL.onnx [STEPS] [WARMUP]
//!
//! Prints `tract median_ms=.. min_ms=.. steps=..` on the last line. tract runs single-threaded.

use std::time::Instant;
use tract_onnx::prelude::*;

fn main() -> TractResult<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().expect("usage: tract_bench MODEL.onnx [STEPS] [WARMUP]");
    let steps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(21);
    let warmup: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);

    let model = tract_onnx::onnx().model_for_path(path)?;
    let n_in = model.input_outlets()?.len();
    let names_in: Vec<String> = (0..n_in).map(|i| model.node(model.input_outlets().unwrap()[i].node).name.clone()).collect();
    // Output names: the ONNX graph output names are tract's outlet labels (node names as a fallback).
    let names_out: Vec<String> = model
        .output_outlets()?
        .iter()
        .map(|o| model.outlet_label(*o).map(str::to_owned).unwrap_or_else(|| model.node(o.node).name.clone()))
        .collect();
    let plan = model.into_optimized()?.into_runnable()?;

    // Inputs: image in [0, 1) from a fixed pattern, states zero; state outputs fed back by name.
    let mut inputs: TVec<TValue> = TVec::new();
    let typed = plan.model();
    for (i, outlet) in typed.input_outlets()?.iter().enumerate() {
        let fact = typed.outlet_fact(*outlet)?;
        let shape: Vec<usize> = fact.shape.as_concrete().expect("concrete input shape").to_vec();
        let n: usize = shape.iter().product();
        let data: Vec<f32> = if names_in[i] == "image" {
            (0..n).map(|k| ((k * 2654435761usize) % 1000) as f32 / 1000.0).collect()
        } else {
            vec![0.0; n]
        };
        inputs.push(tract_ndarray::ArrayD::from_shape_vec(shape, data)?.into_tensor().into());
    }
    // For each output, the input it feeds (lstm{k}_h_out -> lstm{k}_h).
    let feed: Vec<Option<usize>> = names_out
        .iter()
        .map(|o| o.strip_suffix("_out").and_then(|base| names_in.iter().position(|n| n == base)))
        .collect();

    let fed = feed.iter().filter(|f| f.is_some()).count();
    assert_eq!(fed, n_in - 1, "every state input must be fed by an output: outputs {names_out:?}, inputs {names_in:?}");
    let step = |inputs: &mut TVec<TValue>| -> TractResult<f64> {
        let t = Instant::now();
        let outs = plan.run(inputs.clone())?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        for (o, f) in outs.into_iter().zip(&feed) {
            if let Some(i) = f {
                inputs[*i] = o;
            }
        }
        Ok(ms)
    };
    for _ in 0..warmup {
        step(&mut inputs)?;
    }
    let mut times: Vec<f64> = (0..steps).map(|_| step(&mut inputs)).collect::<TractResult<_>>()?;
    times.sort_by(f64::total_cmp);
    println!("tract median_ms={:.3} min_ms={:.3} steps={} states_fed_back={}", times[times.len() / 2], times[0], steps, fed);
    Ok(())
}
