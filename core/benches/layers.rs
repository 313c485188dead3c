//! Per-layer profile of one blob on one kernel tier: for every layer its shape, its MACs, the median
//! time over repeated steps (after a warm-up) and the MAC rate, sorted as the network runs, with each
//! layer's share of the step. The time of a layer is read on the calling thread between the
//! executor's per-layer callbacks ([`dsn_core::Executor::run_observed`]), one thread.
//!
//!     cargo bench -p dsn-core --bench layers -- BLOB [--tier NAME] [--steps N] [--top N]
//!
//! `BLOB` (relative to the repository root or the core folder) defaults to tests/data/edge-int8.dsn; `--tier` to the fastest this CPU runs; `--steps` to
//! 11; `--top N` prints only the N slowest layers (the total line always covers every layer).

use std::path::PathBuf;
use std::time::Instant;

use dsn_blob::Rng;
use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, DType, Executor, Model, Op, Sequential, Tier};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let flag_values: Vec<String> = ["--tier", "--steps", "--top"].iter().filter_map(|f| value(f)).collect();
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    let path = args
        .iter()
        .find(|a| !a.starts_with("--") && !flag_values.contains(a))
        .map(PathBuf::from)
        // cargo runs benches in the package folder; a relative path is also tried from the repo root.
        .map(|p| if p.is_relative() && !p.exists() { PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(&p) } else { p })
        .unwrap_or_else(|| data.join("edge-int8.dsn"));
    let tier = match value("--tier") {
        Some(n) => Tier::from_name(&n).unwrap_or_else(|| panic!("unknown tier {n:?}")),
        None => Tier::best(),
    };
    let steps: usize = value("--steps").and_then(|v| v.parse().ok()).unwrap_or(11).max(1);
    let top: Option<usize> = value("--top").and_then(|v| v.parse().ok());

    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut blob = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blob)[..bytes.len()].copy_from_slice(&bytes);
    let model = Model::parse(&as_bytes(&blob)[..bytes.len()]).expect("valid blob");
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len_for(dsn_core::parallel::MAX_PARTS))];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
    exec.set_tier(tier).unwrap_or_else(|e| panic!("{e}"));
    let meta = *model.meta();
    let input = model.tensor(meta.input_tensor as usize).unwrap();
    let mut rng = Rng::xorshift(0x9e37_79b9_7f4a_7c15);
    let mut next = move || rng.next_u64();
    if input.dtype == DType::F32 {
        for v in exec.input_f32_mut().unwrap() {
            *v = (next() >> 40) as f32 / (1u64 << 24) as f32;
        }
    } else {
        for y in 0..meta.input_height as usize {
            let row: Vec<u8> = (0..3 * meta.input_width as usize).map(|_| next() as u8).collect();
            exec.write_input_row(y, &row).unwrap();
        }
    }

    let n = model.layer_count();
    let mut times = vec![Vec::with_capacity(steps); n];
    exec.run().unwrap();
    for _ in 0..steps {
        let mut t = Instant::now();
        exec.run_observed(&Sequential, &mut |i| {
            let now = Instant::now();
            times[i].push((now - t).as_secs_f64() * 1e3);
            t = now;
        })
        .unwrap();
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let ms: Vec<f64> = times.iter_mut().map(median).collect();
    let total: f64 = ms.iter().sum();
    println!("blob {} tier {tier} steps {steps} (medians; one thread)", path.display());
    println!(
        "{:>3} {:<22} {:<10} {:>3} {:>2} {:>11} {:>11} {:>9} {:>9} {:>8} {:>6}",
        "#", "layer", "op", "k", "s", "in", "out", "MMAC", "ms", "GMAC/s", "share"
    );
    let mut order: Vec<usize> = (0..n).collect();
    if let Some(k) = top {
        order.sort_by(|&a, &b| ms[b].total_cmp(&ms[a]));
        order.truncate(k);
        order.sort_unstable();
    }
    let shape = |t: u16| {
        model
            .tensor(t as usize)
            .map(|d| format!("{}x{}x{}", d.dims[0], d.dims[1], d.dims[2]))
            .unwrap_or_else(|_| "-".into())
    };
    for i in order {
        let l = model.layer(i).unwrap();
        let macs = model.layer_macs(i) as f64;
        let op = match l.op {
            Op::Conv => "conv",
            Op::ConvTranspose => "deconv",
            Op::ConvLstm => "convlstm",
            Op::DisparityHead => "disp-head",
            Op::PoseHead => "pose-head",
            Op::Concat => "concat",
            Op::Activation => "act",
        };
        let rate = if ms[i] > 0.0 && macs > 0.0 { format!("{:.1}", macs / 1e6 / ms[i]) } else { "-".into() };
        println!(
            "{:>3} {:<22} {:<10} {:>3} {:>2} {:>11} {:>11} {:>9.1} {:>9.3} {:>8} {:>5.1}%",
            i,
            model.layer_name(i),
            op,
            l.kernel,
            l.stride,
            shape(l.inputs[0]),
            shape(l.outputs[0]),
            macs / 1e6,
            ms[i],
            rate,
            100.0 * ms[i] / total
        );
    }
    let macs = model.macs() as f64;
    println!("total: {:.1} MMAC in {total:.3} ms = {:.1} GMAC/s", macs / 1e6, macs / 1e6 / total);
}
