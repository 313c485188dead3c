//! Whole-network step time of the core on the committed blobs (and `tests/data/paper.dsn` when
//! `reference/make_paper.sh` has made it): median over repeated steps after a warm-up, one thread.
//! int8 blobs (`tests/data/{tiny,edge}-int8.dsn` and, when made, `paper-int8.dsn`; or `--int8-dir DIR`)
//! run on every kernel tier given by `--tier` (a name, or `all`, the default: every tier this CPU
//! runs); the bench also checks that every tier leaves the same output and state bytes. f32 blobs
//! run on the float reference (row `-`) and on the best of those tiers with float kernels (the
//! AVX-512 convs of `x86/float.rs`), when one is asked for; their bytes are compared too.
//! `--threads N` splits the convolutions (int8 and float) into N bands on a pool of N threads (the
//! calling thread and N - 1 workers started once: `dsn_core::pool::WorkerPool`; `Executor::run_with`).
//!
//!     cargo bench -p dsn-core --bench network [-- FRAMES] [--tier NAME|best|all] [--int8-dir DIR] [--int8-only] [--threads N]

use std::path::{Path, PathBuf};
use std::time::Instant;

use dsn_blob::Rng;
use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, DType, Executor, FloatKernels, Model, Parallel, Tier};
use dsn_core::pool::WorkerPool;

/// Reads a file into 64-byte aligned blocks; returns them with the file's length.
fn read_aligned(path: &Path) -> std::io::Result<(Vec<Block64>, usize)> {
    let bytes = std::fs::read(path)?;
    let mut blocks = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(&bytes);
    Ok((blocks, bytes.len()))
}

/// Fills the input with seeded pixels: f32 in [0, 1), or RGB8 rows for the other dtypes.
fn fill_input(exec: &mut Executor<'_, '_>, seed: u64) {
    let mut rng = Rng::xorshift(seed);
    let meta = *exec.model().meta();
    let input = exec.model().tensor(meta.input_tensor as usize).expect("input tensor");
    if input.dtype == DType::F32 {
        for v in exec.input_f32_mut().unwrap() {
            *v = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        }
    } else {
        let w = meta.input_width as usize;
        for y in 0..meta.input_height as usize {
            let row: Vec<u8> = (0..3 * w).map(|_| rng.next_u64() as u8).collect();
            exec.write_input_row(y, &row).unwrap();
        }
    }
}

/// Median and minimum of `frames` steps after one warm-up step, ms.
fn time_steps(exec: &mut Executor<'_, '_>, par: &dyn Parallel, frames: usize) -> (f64, f64) {
    exec.run_with(par).unwrap();
    let mut times: Vec<f64> = (0..frames)
        .map(|_| {
            let t = Instant::now();
            exec.run_with(par).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], times[0])
}

/// The bytes every step leaves for the caller: disparity, pose and the state.
fn outputs(exec: &Executor<'_, '_>) -> Vec<u8> {
    let meta = *exec.model().meta();
    let mut out = exec.tensor_bytes(meta.disparity_tensor as usize).unwrap().to_vec();
    out.extend_from_slice(exec.tensor_bytes(meta.pose_tensor as usize).unwrap());
    let mut state = vec![0u8; exec.state_len()];
    exec.snapshot_state(&mut state).unwrap();
    out.extend_from_slice(&state);
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let frames: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(10);
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let tiers: Vec<Tier> = match value("--tier").as_deref() {
        None | Some("all") => Tier::ALL.into_iter().filter(|t| t.available()).collect(),
        Some("best") => vec![Tier::best()],
        Some(name) => {
            let t = Tier::from_name(name).unwrap_or_else(|| panic!("unknown tier {name:?} (scalar, portable, neondot, avx2, avx512vnni, amx, best, all)"));
            assert!(t.available(), "tier {t} is not available on this CPU");
            vec![t]
        }
    };
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    let int8_dir = value("--int8-dir").map(PathBuf::from).unwrap_or_else(|| data.clone());
    let int8_only = args.iter().any(|a| a == "--int8-only");
    let threads: usize = value("--threads").and_then(|v| v.parse().ok()).unwrap_or(1).max(1);
    let pool = WorkerPool::new(threads);
    let threads = pool.parts();
    println!("threads: {threads}");

    println!("{:<12} {:<11} {:>8} {:>10} {:>10} {:>8}", "blob", "tier", "GMAC", "median ms", "min ms", "GMAC/s");
    let mut blobs: Vec<(String, PathBuf, bool)> = Vec::new();
    if !int8_only {
        for preset in ["tiny", "edge", "paper"] {
            blobs.push((preset.to_owned(), data.join(format!("{preset}.dsn")), false));
        }
    }
    for preset in ["tiny", "edge", "paper"] {
        let path = int8_dir.join(format!("{preset}-int8.dsn"));
        // The paper int8 blob is made on demand (never committed), like the paper f32 blob.
        if preset != "paper" || path.is_file() {
            blobs.push((format!("{preset}-int8"), path, true));
        }
    }
    for (name, path, int8) in blobs {
        let Ok((blob, len)) = read_aligned(&path) else {
            let why = if int8 { "the int8 blobs come from dsn-quantize convert --precision int8" } else { "see reference/make_paper.sh" };
            println!("{name:<12} (no {}; {why})", path.display());
            continue;
        };
        let model = Model::parse(&as_bytes(&blob)[..len]).expect("valid blob");
        let mut arena = vec![Block64::default(); blocks_for(model.arena_len_for(dsn_core::parallel::MAX_PARTS))];
        let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
        let gmac = model.macs() as f64 / 1e9;
        // Float blobs: the reference (a tier without float kernels, row "-") and the last tier asked
        // for that has float kernels (row named by it); the other tiers run one of those two.
        let run_tiers = if int8 {
            tiers.clone()
        } else {
            let float_fast = |t: &Tier| FloatKernels::for_tier(*t).is_ok_and(|k| !k.is_reference());
            let mut v: Vec<Tier> = tiers.iter().copied().filter(|t| !float_fast(t)).take(1).collect();
            v.extend(tiers.iter().rev().copied().find(float_fast));
            v
        };
        let mut first: Option<(Tier, Vec<u8>)> = None;
        let n_run = run_tiers.len();
        for t in run_tiers {
            exec.set_tier(t).unwrap();
            // Bits: three steps from a reset state on the same inputs, for every tier.
            exec.reset_state();
            for f in 0..3 {
                fill_input(&mut exec, 7 + f);
                exec.run_with(&pool).unwrap();
            }
            let bytes = outputs(&exec);
            match &first {
                None => first = Some((t, bytes)),
                Some((t0, b0)) => assert!(b0 == &bytes, "{name}: tier {t} leaves other bytes than tier {t0}"),
            }
            let (median, min) = time_steps(&mut exec, &pool, frames);
            let label = if int8 || FloatKernels::for_tier(t).is_ok_and(|k| !k.is_reference()) { t.name() } else { "-" };
            println!("{name:<12} {label:<11} {gmac:>8.3} {median:>10.2} {min:>10.2} {:>8.2}", gmac / (median / 1e3));
        }
        if n_run > 1 {
            println!("{name:<12} output, pose and state bytes identical on every tier above (3 steps)");
        }
    }
}
