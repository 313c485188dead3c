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
        /// Calibration data for int8: a folder of `*.rgb` sequences (raw RGB8 frames at the model's
        /// input size, one sequence per file).
        #[arg(long)]
        calib: Option<PathBuf>,
    },
    /// Print a blob's layers, shapes, parameter counts, MACs and arena sizes.
    Inspect {
        /// The blob.
        blob: PathBuf,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Convert { model, out, precision, intrinsics, calib } => {
            let intrinsics = intrinsics.map(|s| onnx_import::parse_intrinsics(&s)).transpose().map_err(anyhow::Error::msg)?;
            let bytes = match (precision, calib) {
                (TargetPrecision::Int8, Some(dir)) => {
                    let graph = onnx_import::import(&model, intrinsics)?;
                    let [h, w, _] = graph.tensors[graph.input].shape;
                    let seqs = dsn_quantize::int8::read_calibration(&dir, h, w)?;
                    dsn_quantize::int8::write_int8_blob(&graph, &seqs)?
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
