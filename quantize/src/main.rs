//! `dsn-quantize`: convert ONNX models to dsn blobs and inspect blobs.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use dsn_quantize::{convert, inspect, onnx_import, write_atomically, AlignedBlob, TargetPrecision};

#[derive(Parser)]
#[command(name = "dsn-quantize", version, about = "Convert DenseSLAMNet ONNX models into dsn blobs")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Convert a one-time-step ONNX model into a blob.
    Convert {
        /// The ONNX model (as reference/export.py writes it).
        model: PathBuf,
        /// Output blob path.
        #[arg(short, long)]
        out: PathBuf,
        /// Precision of the blob.
        #[arg(long, value_enum, default_value = "f32")]
        precision: TargetPrecision,
        /// Training camera intrinsics at the input size, "fx,fy,cx,cy" in pixels (default: the ONNX
        /// file's dsn.intrinsics metadata).
        #[arg(long)]
        intrinsics: Option<String>,
        /// Calibration data for int8: a folder of TUM sequence folders (as dsn-sim writes them), one
        /// such folder, or raw `*.rgb` files (RGB8 frames at the model's input size).
        #[arg(long)]
        calib: Option<PathBuf>,
        /// int8 range estimator: mse, minmax, percentile (99.99) or percentile:P.
        #[arg(long, default_value = "mse")]
        estimator: dsn_quantize::int8::Estimator,
        /// int8: write the per-layer report (ranges, scales, SQNR against float) as JSON here.
        #[arg(long)]
        report: Option<PathBuf>,
        /// int8: frames the SQNR is measured on (0: every calibration frame).
        #[arg(long, default_value_t = 60)]
        report_frames: usize,
        /// int8: leave out the packed copy of the wide layers' weights that the x86 fast kernels
        /// read (docs/kernels.md section 8): for targets without them, e.g. microcontrollers, where
        /// it would only cost flash. Results are the same bits either way.
        #[arg(long)]
        no_pack: bool,
        /// Also write a Rust module of `const` sizes of the blob (its length, CRC-32, the arena's
        /// persistent and scratch regions and their planned total) here, for firmware that declares
        /// its arena as a `static` of exactly that size.
        #[arg(long, value_name = "PATH.rs")]
        rust_consts: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Compare a blob with the float ONNX model it came from on sequences with ground truth (depth
    /// and pose metrics side by side, and the per-frame error of the blob against float).
    Verify {
        /// The blobs (e.g. an int8 and an f16 blob of the same model), run side by side.
        #[arg(required = true)]
        blobs: Vec<PathBuf>,
        /// The float model.
        #[arg(long)]
        onnx: PathBuf,
        /// A sequence folder with true depth and poses (dsn-sim, a board recording, TUM RGB-D,
        /// 7-Scenes), or a folder of them.
        #[arg(long)]
        data: PathBuf,
        /// The camera's intrinsics `FX,FY,CX,CY` in pixels at the frame size, for sequences whose
        /// folder lacks them (TUM without intrinsics.txt; 7-Scenes instead of the published values).
        #[arg(long, value_name = "FX,FY,CX,CY")]
        intrinsics: Option<String>,
        /// Frames per paper-protocol window.
        #[arg(long, default_value_t = 10)]
        window: usize,
        /// What stands for float: tract running the ONNX, or dsn's f32 path on it.
        #[arg(long, value_enum, default_value = "tract")]
        float: dsn_quantize::verify::FloatEngine,
        /// Only the paper protocol (no sequence protocol, pose metrics or per-frame differences).
        #[arg(long)]
        paper_only: bool,
        /// Print every frame's difference, not only each sequence's summary.
        #[arg(long)]
        per_frame: bool,
        /// Also write the result as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Print a blob's layers, shapes, parameter counts, MACs and arena sizes.
    Inspect {
        /// The blob.
        blob: PathBuf,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Convert { model, out, precision, intrinsics, calib, estimator, report, report_frames, no_pack, rust_consts, quiet } => {
            let intrinsics = intrinsics.map(|s| onnx_import::parse_intrinsics(&s)).transpose().map_err(anyhow::Error::msg)?;
            let bytes = match (precision, calib) {
                (TargetPrecision::Int8, Some(dir)) => {
                    let graph = onnx_import::import(&model, intrinsics)?;
                    let [h, w, _] = graph.tensors[graph.input].shape;
                    let spec = dsn_quantize::calib::InputSpec { height: h, width: w, intrinsics: Some(graph.intrinsics) };
                    let (seqs, summary) = dsn_quantize::calib::read_calibration_dir(&dir, spec)?;
                    eprintln!(
                        "calibration: {} sequences, {} frames, {} runs between state resets",
                        summary.sequences, summary.frames, summary.runs
                    );
                    let q = dsn_quantize::int8::convert_int8_with(&graph, &seqs, estimator, report_frames, !no_pack, !quiet)?;
                    print!("{}", q.report.table());
                    if let Some(path) = report {
                        let json = serde_json::to_vec_pretty(&q.report)?;
                        write_atomically(&path, &json).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
                    }
                    q.blob
                }
                (TargetPrecision::Int8, None) => anyhow::bail!("--precision int8 needs --calib DIR"),
                (_, _) => convert(&model, precision, intrinsics)?,
            };
            write_atomically(&out, &bytes).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
            let blob = AlignedBlob::from_bytes(&bytes);
            let m = dsn_core::Model::parse(blob.bytes()).map_err(|e| anyhow::anyhow!("{e}"))?;
            println!(
                "{}: {} layers, {} parameters, {:.3} GMAC/frame, arena {} + {} bytes",
                out.display(),
                m.layer_count(),
                m.params(),
                m.macs() as f64 / 1e9,
                m.persistent_len(),
                m.scratch_len()
            );
            if let Some(path) = rust_consts {
                let name = out.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
                let text = inspect::rust_consts(&m, blob.bytes(), &name);
                write_atomically(&path, text.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
            }
        }
        Command::Verify { blobs, onnx, data, intrinsics, window, float, paper_only, per_frame, json, quiet } => {
            let intrinsics = intrinsics.as_deref().map(parse_intrinsics).transpose()?;
            let opts = dsn_quantize::verify::VerifyOptions { window, sequence: !paper_only, float, progress: !quiet, intrinsics };
            let v = dsn_quantize::verify::verify(&blobs, &onnx, &data, opts)?;
            print!("{}", v.table(per_frame));
            if let Some(path) = json {
                let bytes = serde_json::to_vec_pretty(&v)?;
                write_atomically(&path, &bytes).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
            }
        }
        Command::Inspect { blob } => {
            let b = AlignedBlob::read(&blob).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", blob.display()))?;
            let m = dsn_core::Model::parse(b.bytes()).map_err(|e| anyhow::anyhow!("{}: {e}", blob.display()))?;
            print!("{}", inspect::summary(&m));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dsn-quantize: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `FX,FY,CX,CY` in pixels: four finite numbers, focal lengths positive.
fn parse_intrinsics(s: &str) -> anyhow::Result<dsn_dataset::Intrinsics> {
    let bad = || anyhow::anyhow!("bad intrinsics {s:?} (want FX,FY,CX,CY in pixels, e.g. 525,525,319.5,239.5)");
    let [fx, fy, cx, cy] = onnx_import::parse_intrinsics(s).map_err(|_| bad())?.map(f64::from);
    let k = dsn_dataset::Intrinsics { fx, fy, cx, cy };
    if !k.is_valid() {
        return Err(bad());
    }
    Ok(k)
}
