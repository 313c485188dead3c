//! Calibration data: the frames int8 ranges are measured on, read from a folder and cut into runs at
//! the state resets the runtime would make.
//!
//! A calibration folder holds any mix of:
//! - sequence folders in a layout `dsn_dataset` reads (dsn-sim, a board recording, TUM RGB-D as
//!   published, 7-Scenes; PNG or JPEG frames), their intrinsics mapped onto the model's by the
//!   runtime's crop and resize ([`crate::data`]);
//! - frame-list folders: only an `rgb.txt` listing `timestamp filename` lines of 8-bit RGB or RGBA
//!   PNGs (no depth, no poses: all calibration needs), and, when the frames are not at the model's
//!   input size, `intrinsics.txt` (`width height fx fy cx cy` in pixels, pixel-centre convention);
//! - raw `*.rgb` files: RGB8 frames at the model's input size, concatenated, one sequence per file.
//!
//! The folder may itself be one TUM sequence. Every sequence starts from a zero state and is cut
//! where the runtime's [`dsn_runtime::StatePolicy`] (default settings) would reset the state: at a
//! scene cut, or where a timestamp gap means dropped frames. Each run of frames between resets is
//! one [`crate::int8::Sequence`].

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use dsn_runtime::{CropResize, Frame, Intrinsics, PixelFormat, PolicyConfig, RuntimeError, StatePolicy, Thumbnail, ColorEncoding};

use crate::int8::Sequence;

/// What calibration data is read for: the model's input size and intrinsics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputSpec {
    /// Input height, pixels.
    pub height: usize,
    /// Input width, pixels.
    pub width: usize,
    /// The model's intrinsics `[fx, fy, cx, cy]` in pixels at the input size (pixel-centre
    /// convention); needed only for frames of another size.
    pub intrinsics: Option<[f32; 4]>,
}

/// Where the runs of a calibration folder came from, for messages and the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CalibSummary {
    /// Sequences (TUM folders and `*.rgb` files) read.
    pub sequences: usize,
    /// Frames read.
    pub frames: usize,
    /// Runs after cutting at the runtime's resets (at least `sequences`).
    pub runs: usize,
}

/// Reads every sequence under `dir` (see the module docs) at `spec`'s size, cut at the runtime's
/// resets. Errors name the folder or file: a missing or empty folder, a folder without sequences, an
/// unreadable or truncated PNG, a `*.rgb` file that is not a whole number of frames, frames of
/// another size without `intrinsics.txt`, and a sequence with no frames.
pub fn read_calibration_dir(dir: &Path, spec: InputSpec) -> Result<(Vec<Sequence>, CalibSummary)> {
    let meta = std::fs::metadata(dir).map_err(|e| anyhow!("calibration folder {}: {e}", dir.display()))?;
    if !meta.is_dir() {
        bail!("calibration folder {}: not a folder", dir.display());
    }
    let mut sources: Vec<PathBuf> = vec![];
    if dir.join("rgb.txt").is_file() || dsn_dataset::detect(dir).is_ok() {
        sources.push(dir.to_path_buf());
    } else {
        let entries = std::fs::read_dir(dir).map_err(|e| anyhow!("calibration folder {}: {e}", dir.display()))?;
        for e in entries.filter_map(|e| e.ok()) {
            let p = e.path();
            if (p.is_dir() && (p.join("rgb.txt").is_file() || dsn_dataset::detect(&p).is_ok())) || (p.is_file() && p.extension().is_some_and(|x| x == "rgb")) {
                sources.push(p);
            }
        }
    }
    sources.sort();
    if sources.is_empty() {
        bail!("calibration folder {} holds no sequences (TUM folders with rgb.txt, or *.rgb files)", dir.display());
    }
    let mut out = vec![];
    let mut summary = CalibSummary::default();
    for src in &sources {
        let frames = if !src.is_dir() {
            numbered(read_raw(src, spec)?)
        } else if dsn_dataset::detect(src).is_ok() {
            read_dataset(src, spec)?
        } else {
            read_tum_rgb(src, spec)?
        };
        summary.sequences += 1;
        summary.frames += frames.len();
        let runs = split_at_resets(frames, spec)?;
        summary.runs += runs.len();
        out.extend(runs);
    }
    Ok((out, summary))
}

/// The frames of a sequence folder in a `dsn_dataset` layout on the model's grid, numbered from
/// their timestamps (see [`sequence_numbers`]).
fn read_dataset(dir: &Path, spec: InputSpec) -> Result<Vec<(u32, Vec<u8>)>> {
    let ds = dsn_dataset::open(dir, &dsn_dataset::Options::default()).map_err(|e| anyhow!("{e}"))?;
    if ds.frames.is_empty() {
        bail!("{}: no frames", dir.display());
    }
    let frames = crate::data::view_frames(&ds, spec, false)?;
    let times: Vec<f64> = frames.iter().map(|f| f.timestamp_s).collect();
    Ok(sequence_numbers(&times).into_iter().zip(frames.into_iter().map(|f| f.rgb)).collect())
}

/// Frames numbered 0, 1, 2, ...
fn numbered(frames: Vec<Vec<u8>>) -> Vec<(u32, Vec<u8>)> {
    frames.into_iter().enumerate().map(|(i, f)| (i as u32, f)).collect()
}

/// Frame sequence numbers from timestamps: the median step is one frame, so a longer step shows as
/// a gap (dropped frames), as a camera's sequence counter would show it.
fn sequence_numbers(times: &[f64]) -> Vec<u32> {
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    steps.sort_by(f64::total_cmp);
    let Some(&step) = steps.get(steps.len() / 2) else {
        return (0..times.len() as u32).collect();
    };
    times.iter().map(|t| ((t - times[0]) / step).round().clamp(0.0, u32::MAX as f64 / 4.0) as u32).collect()
}

/// A `*.rgb` file: RGB8 frames at the input size, concatenated.
fn read_raw(path: &Path, spec: InputSpec) -> Result<Vec<Vec<u8>>> {
    let frame = spec.height * spec.width * 3;
    let bytes = std::fs::read(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    if bytes.is_empty() || bytes.len() % frame != 0 {
        bail!(
            "{}: {} bytes is not a whole number of {} x {} RGB8 frames ({frame} bytes each)",
            path.display(),
            bytes.len(),
            spec.height,
            spec.width
        );
    }
    Ok(bytes.chunks_exact(frame).map(|c| c.to_vec()).collect())
}

/// Decodes an 8-bit RGB or RGBA PNG to RGB8; returns `(width, height, rgb)`.
pub fn decode_rgb_png(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let file = std::fs::File::open(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| anyhow!("{}: not a readable PNG: {e}", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(|e| anyhow!("{}: truncated or corrupt PNG: {e}", path.display()))?;
    if info.bit_depth != png::BitDepth::Eight {
        bail!("{}: {:?}-bit PNG; calibration frames must be 8-bit", path.display(), info.bit_depth);
    }
    let (w, h) = (info.width, info.height);
    let px = (w * h) as usize;
    let data = &buf[..info.buffer_size()];
    let rgb = match info.color_type {
        png::ColorType::Rgb => data.to_vec(),
        png::ColorType::Rgba => data.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        png::ColorType::Grayscale => data.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => data.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
        png::ColorType::Indexed => bail!("{}: an indexed PNG was not expanded", path.display()),
    };
    if rgb.len() != px * 3 {
        bail!("{}: decoded {} bytes for {w} x {h} pixels", path.display(), rgb.len());
    }
    Ok((w, h, rgb))
}

/// `(timestamp, file)` lines of a TUM list file; `#` lines are comments.
pub fn read_list(path: &Path) -> Result<Vec<(f64, String)>> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let mut out = vec![];
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(t), Some(f)) = (parts.next(), parts.next()) else {
            bail!("{}:{}: expected `timestamp filename`", path.display(), n + 1);
        };
        let t: f64 = t.parse().map_err(|_| anyhow!("{}:{}: bad timestamp {t:?}", path.display(), n + 1))?;
        out.push((t, f.to_string()));
    }
    Ok(out)
}

/// Camera intrinsics of a TUM folder: `intrinsics.txt`'s `width height fx fy cx cy` line.
fn read_intrinsics(dir: &Path) -> Result<Option<(u32, u32, Intrinsics)>> {
    let path = dir.join("intrinsics.txt");
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let line = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .ok_or_else(|| anyhow!("{}: no `width height fx fy cx cy` line", path.display()))?;
    let v: Vec<f64> = line.split_whitespace().map(|s| s.parse::<f64>()).collect::<Result<_, _>>().map_err(|_| anyhow!("{}: bad number in {line:?}", path.display()))?;
    if v.len() != 6 {
        bail!("{}: expected 6 numbers `width height fx fy cx cy`, got {}", path.display(), v.len());
    }
    let k = Intrinsics { fx: v[2] as f32, fy: v[3] as f32, cx: v[4] as f32, cy: v[5] as f32 };
    Ok(Some((v[0] as u32, v[1] as u32, k)))
}

/// The frames of a TUM folder at the input size, with their timestamps folded into frame sequence
/// numbers (see [`sequence_numbers`]).
fn read_tum_rgb(dir: &Path, spec: InputSpec) -> Result<Vec<(u32, Vec<u8>)>> {
    let list = read_list(&dir.join("rgb.txt"))?;
    if list.is_empty() {
        bail!("{}: rgb.txt lists no frames", dir.display());
    }
    let camera = read_intrinsics(dir)?;
    let mut resize: Option<CropResize> = None;
    let mut frames = Vec::with_capacity(list.len());
    for (_, file) in &list {
        let path = dir.join(file);
        let (w, h, rgb) = decode_rgb_png(&path)?;
        if (w as usize, h as usize) == (spec.width, spec.height) {
            frames.push(rgb);
            continue;
        }
        if resize.is_none() {
            let Some((cw, ch, k)) = camera else {
                bail!(
                    "{}: {w} x {h} frames, the model needs {} x {}: add intrinsics.txt (`width height fx fy cx cy`) so they can be mapped",
                    path.display(),
                    spec.width,
                    spec.height
                );
            };
            if (cw, ch) != (w, h) {
                bail!("{}: frame is {w} x {h} but intrinsics.txt is for {cw} x {ch}", path.display());
            }
            let [fx, fy, cx, cy] = spec.intrinsics.ok_or_else(|| anyhow!("the model has no intrinsics to map {} onto", dir.display()))?;
            let model = Intrinsics { fx, fy, cx, cy };
            resize = Some(
                CropResize::new(k, w, h, model, spec.width as u32, spec.height as u32)
                    .map_err(|e| anyhow!("{}: cannot map the camera onto the model's intrinsics: {e:?}", dir.display()))?,
            );
        }
        let r = resize.as_ref().expect("set above");
        let frame = Frame::new(PixelFormat::Rgb24, w, h, 3 * w as usize, &rgb).map_err(|e| anyhow!("{}: {e:?}", path.display()))?;
        let mut out = vec![0u8; spec.width * spec.height * 3];
        for (y, row) in out.chunks_exact_mut(3 * spec.width).enumerate() {
            r.resize_row(&frame, ColorEncoding::FULL, y as u32, row).map_err(|e| anyhow!("{}: {e:?}", path.display()))?;
        }
        frames.push(out);
    }
    let times: Vec<f64> = list.iter().map(|(t, _)| *t).collect();
    Ok(sequence_numbers(&times).into_iter().zip(frames).collect())
}

/// Cuts a sequence where the runtime's default reset policy resets the state (scene cuts, gaps).
fn split_at_resets(frames: Vec<(u32, Vec<u8>)>, spec: InputSpec) -> Result<Vec<Sequence>> {
    let mut policy = StatePolicy::new(PolicyConfig::default()).map_err(|e| anyhow!("{e:?}"))?;
    let mut runs: Vec<Sequence> = vec![];
    for (i, (n, f)) in frames.into_iter().enumerate() {
        // Inputs smaller than the thumbnail grid get no scene-cut detection (gaps still reset).
        let thumb = match Thumbnail::from_rgb(&f, spec.width, spec.height) {
            Ok(t) => t,
            Err(RuntimeError::UnsupportedModel) => Thumbnail::default(),
            Err(e) => return Err(anyhow!("frame {i}: {e:?}")).context("scene-cut thumbnail"),
        };
        let seq = Some(n);
        if policy.decide(seq, &thumb).is_some() || runs.is_empty() {
            runs.push(vec![]);
        }
        policy.commit(seq, &thumb);
        runs.last_mut().expect("pushed").push(f);
    }
    Ok(runs)
}
