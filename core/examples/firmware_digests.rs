//! The host's twin of the firmware run (firmware/src/main.rs): the same blob and baked-in frames,
//! the same steps with the state carried, and the same `frame` lines of tensor digests, printed by
//! the same code (firmware/src/report.rs). firmware/run.sh compares the two outputs.
//!
//! `cargo run -p dsn-core --example firmware_digests -- [BLOB] [FRAMES] [--tier NAME|best]`
//! (defaults: firmware/data/micro-int8.dsn, firmware/data/frames.rgb, the scalar tier: the one a
//! Cortex-M runs).

#[path = "../../firmware/src/report.rs"]
mod report;

use std::process::ExitCode;

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, Model, Tier};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("firmware_digests: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut paths = Vec::new();
    let mut tier = Tier::Scalar;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--tier" {
            let name = args.next().ok_or("--tier needs a name")?;
            tier = if name == "best" { Tier::best() } else { Tier::from_name(&name).ok_or(format!("unknown tier {name:?}"))? };
        } else {
            paths.push(a);
        }
    }
    let blob_path = paths.first().cloned().unwrap_or_else(|| format!("{root}/firmware/data/micro-int8.dsn"));
    let frames_path = paths.get(1).cloned().unwrap_or_else(|| format!("{root}/firmware/data/frames.rgb"));
    let bytes = std::fs::read(&blob_path).map_err(|e| format!("cannot read {blob_path}: {e}"))?;
    let frames = std::fs::read(&frames_path).map_err(|e| format!("cannot read {frames_path}: {e}"))?;
    let mut blob = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blob)[..bytes.len()].copy_from_slice(&bytes);
    let model = Model::parse(&as_bytes(&blob)[..bytes.len()]).map_err(|e| format!("{blob_path}: {e}"))?;
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).map_err(|e| e.to_string())?;
    exec.set_tier(tier).map_err(|e| e.to_string())?;
    let n = frames.len() / report::frame_bytes(&model);
    let mut out = String::new();
    for i in 0..n {
        report::load_frame(&mut exec, &frames, i).map_err(|e| e.to_string())?;
        exec.run().map_err(|e| e.to_string())?;
        report::write_digests(&mut out, &exec, i).map_err(|e| e.to_string())?;
    }
    print!("{out}");
    eprintln!("{blob_path}: {n} frames on tier {}", exec.tier().name());
    Ok(())
}
