//! `dsn-sim`: render synthetic endoscope sequences in the TUM RGB-D layout.

use clap::{Parser, Subcommand, ValueEnum};
use dsn_sim::{
    contact_sheet, default_contact_configs, write_sequence_with, Intrinsics, Motion, SimConfig,
    SimError, Size, WriteOptions,
};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dsn-sim",
    version,
    about = "Synthetic endoscope video with true depth and camera pose"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum MotionArg {
    Smooth,
    Scope,
    Jumps,
    Random,
}

#[derive(Subcommand)]
enum Cmd {
    /// Render a sequence into a folder (TUM RGB-D layout).
    Render {
        /// Seed of the scene, texture, path and noise.
        #[arg(long)]
        seed: u64,
        /// Number of frames.
        #[arg(long)]
        frames: u64,
        /// Image size as HxW (rows x columns), e.g. 192x256.
        #[arg(long, default_value = "192x256")]
        size: String,
        /// Output folder; must not exist or be empty unless --force.
        #[arg(long)]
        out: PathBuf,
        /// Replace a non-empty output folder.
        #[arg(long)]
        force: bool,
        /// Start from the seed-based variety preset instead of the plain defaults.
        #[arg(long)]
        preset: bool,
        /// Camera motion.
        #[arg(long, value_enum)]
        motion: Option<MotionArg>,
        /// Make the lumen deform over time (non-rigid sequence).
        #[arg(long)]
        deforming: bool,
        /// Frame rate, frames per second.
        #[arg(long)]
        fps: Option<f64>,
        /// Mean lumen radius in millimetres.
        #[arg(long)]
        radius: Option<f64>,
        /// Horizontal field of view in degrees (sets square-pixel intrinsics).
        #[arg(long)]
        hfov: Option<f64>,
        /// Sensor noise, standard deviation in 8-bit levels at mid grey.
        #[arg(long)]
        noise: Option<f64>,
        /// Motion blur samples (0 or 1 = off).
        #[arg(long)]
        motion_blur: Option<u32>,
        /// Camera advance speed in millimetres per second.
        #[arg(long)]
        speed: Option<f64>,
    },
    /// Render the contact sheet: frames and depth maps of five sequences.
    ContactSheet {
        /// Output PNG file.
        #[arg(long, default_value = "docs/sim-contact-sheet.png")]
        out: PathBuf,
        /// Tile size as HxW.
        #[arg(long, default_value = "192x256")]
        size: String,
    },
}

fn run(cli: Cli) -> Result<String, SimError> {
    match cli.cmd {
        Cmd::Render {
            seed,
            frames,
            size,
            out,
            force,
            preset,
            motion,
            deforming,
            fps,
            radius,
            hfov,
            noise,
            motion_blur,
            speed,
        } => {
            let size = Size::parse(&size)?;
            let mut cfg = if preset {
                SimConfig::preset(seed, size)
            } else {
                SimConfig::new(seed, size)
            };
            if let Some(m) = motion {
                cfg.motion = match m {
                    MotionArg::Smooth => Motion::Smooth,
                    MotionArg::Scope => Motion::Scope,
                    MotionArg::Jumps => Motion::Jumps,
                    MotionArg::Random => Motion::Random,
                };
            }
            cfg.deforming |= deforming;
            if let Some(v) = fps {
                cfg.fps = v;
            }
            if let Some(v) = radius {
                cfg.tube.mean_radius_mm = v;
            }
            if let Some(v) = hfov {
                cfg.intrinsics = Intrinsics::try_from_hfov(size, v)?;
            }
            if let Some(v) = noise {
                cfg.noise = v;
            }
            if let Some(v) = motion_blur {
                cfg.motion_blur = v;
            }
            if let Some(v) = speed {
                cfg.speed_mm_s = v;
            }
            let infos = write_sequence_with(&cfg, frames, &out, &WriteOptions { force })?;
            Ok(format!(
                "wrote {} frames ({size}, seed {seed}, {}{}) to {}",
                infos.len(),
                cfg.motion.name(),
                if cfg.deforming { ", deforming" } else { "" },
                out.display()
            ))
        }
        Cmd::ContactSheet { out, size } => {
            let size = Size::parse(&size)?;
            let sheet = contact_sheet(&default_contact_configs(size), &[0, 30, 60])?;
            let png = sheet.to_png()?;
            if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| SimError::Io {
                    op: "create",
                    path: dir.to_path_buf(),
                    source: e,
                })?;
            }
            // Write beside the target, then rename, so a failed run leaves no partial file.
            let tmp = out.with_extension("png.partial");
            std::fs::write(&tmp, &png).map_err(|e| SimError::Io {
                op: "write",
                path: tmp.clone(),
                source: e,
            })?;
            std::fs::rename(&tmp, &out).map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                SimError::Io {
                    op: "rename",
                    path: tmp.clone(),
                    source: e,
                }
            })?;
            Ok(format!("wrote {} ({})", out.display(), sheet.size))
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(msg) => {
            println!("{msg}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("dsn-sim: error: {e}");
            ExitCode::FAILURE
        }
    }
}
