//! Sequences on disk in the TUM RGB-D layout, written atomically and read back.
//!
//! Layout of a sequence folder:
//!
//! ```text
//! rgb/<t>.png        8-bit RGB frames, <t> the timestamp in seconds with 6 decimals
//! depth/<t>.png      16-bit grey depth, value = depth_mm * DEPTH_UNITS_PER_MM (100), 0 = none
//! rgb.txt            TUM list: `timestamp filename`
//! depth.txt          TUM list: `timestamp filename`
//! groundtruth.txt    `timestamp tx ty tz qx qy qz qw`, camera-to-world, millimetres
//! intrinsics.txt     `width height fx fy cx cy` in pixels
//! depth_scale.txt    depth PNG units per millimetre (100)
//! settings.txt       the seed, the frame count and every setting (`key = value`)
//! jumps.txt          frame indices before which the camera jumped, one a line (header only
//!                    when there are none); training resets its state there
//! ```

use crate::config::{Intrinsics, SimConfig, Size, SETTINGS_FORMAT};
use crate::error::SimError;
use crate::pose::Pose;
use crate::render::{FrameInfo, Simulator};
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Depth PNG units per millimetre: a 16-bit value `v` means `v / 100` mm (0.01 mm resolution,
/// 100000 units per metre, up to 655.35 mm); 0 means no depth.
pub const DEPTH_UNITS_PER_MM: f64 = 100.0;
/// Largest number of frames [`write_sequence`] accepts.
pub const MAX_FRAMES: u64 = 1_000_000;

/// Options of [`write_sequence_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Replace an existing non-empty output folder (otherwise that is an error).
    pub force: bool,
}

/// One frame of a sequence read from disk.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceFrame {
    /// Timestamp in seconds, as written (6 decimals).
    pub timestamp_s: f64,
    /// Camera-to-world pose (OpenCV camera axes, translation in mm).
    pub pose: Pose,
    /// RGB8 interleaved `[H, W, 3]` row-major.
    pub rgb: Vec<u8>,
    /// Depth in millimetres `[H, W]` (z in the camera frame), 0 where invalid; quantised to
    /// 1 / [`DEPTH_UNITS_PER_MM`] mm.
    pub depth_mm: Vec<f32>,
    /// Whether the camera jumped just before this frame (listed in `jumps.txt`; a sequence
    /// without that file has no jumps): no pose continuity with the previous frame.
    pub jumped: bool,
}

/// A sequence read back by [`read_sequence`].
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// The settings it was rendered with.
    pub config: SimConfig,
    /// Image size in pixels.
    pub size: Size,
    /// Pinhole intrinsics in pixels at `size`.
    pub intrinsics: Intrinsics,
    /// Depth PNG units per millimetre (as written in `depth_scale.txt`).
    pub depth_units_per_mm: f64,
    /// The frames in order.
    pub frames: Vec<SequenceFrame>,
}

/// First line of `jumps.txt`; the frame indices follow, one a line.
const JUMPS_HEADER: &str =
    "# frames before which the camera jumped (state reset, no pose loss across)\n";

fn timestamp_name(t: f64) -> String {
    format!("{t:.6}")
}

/// Quantises a depth map in mm to 16-bit depth PNG units (see [`DEPTH_UNITS_PER_MM`]).
fn quantise_depth(depth_mm: &[f32]) -> Vec<u16> {
    depth_mm
        .iter()
        .map(|&d| {
            if d > 0.0 && d.is_finite() {
                let v = (d as f64 * DEPTH_UNITS_PER_MM).round();
                v.clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect()
}

fn png_err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Png {
        path: path.to_path_buf(),
        msg: e.to_string(),
    }
}

fn encode_png(
    path: &Path,
    size: Size,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<Vec<u8>, SimError> {
    let mut out = Vec::with_capacity(data.len() / 2 + 1024);
    {
        let mut enc = png::Encoder::new(&mut out, size.width, size.height);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().map_err(|e| png_err(path, e))?;
        w.write_image_data(data).map_err(|e| png_err(path, e))?;
        w.finish().map_err(|e| png_err(path, e))?;
    }
    Ok(out)
}

/// Encodes an RGB8 `[H, W, 3]` image as PNG bytes.
pub fn encode_rgb_png(rgb: &[u8], size: Size) -> Result<Vec<u8>, SimError> {
    if rgb.len() != 3 * size.pixels() {
        return Err(SimError::BufferSize {
            what: "rgb",
            expected: 3 * size.pixels(),
            got: rgb.len(),
        });
    }
    encode_png(
        Path::new("<memory>"),
        size,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        rgb,
    )
}

/// Encodes a depth map in mm `[H, W]` as a 16-bit grey PNG with [`DEPTH_UNITS_PER_MM`] units per
/// millimetre (0 = no depth).
pub fn encode_depth_png(depth_mm: &[f32], size: Size) -> Result<Vec<u8>, SimError> {
    if depth_mm.len() != size.pixels() {
        return Err(SimError::BufferSize {
            what: "depth_mm",
            expected: size.pixels(),
            got: depth_mm.len(),
        });
    }
    let q = quantise_depth(depth_mm);
    let mut be = Vec::with_capacity(2 * q.len());
    for v in q {
        be.extend_from_slice(&v.to_be_bytes());
    }
    encode_png(
        Path::new("<memory>"),
        size,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &be,
    )
}

fn decode_png(
    path: &Path,
    bytes: &[u8],
) -> Result<(Size, png::ColorType, png::BitDepth, Vec<u8>), SimError> {
    let mut dec = png::Decoder::new(bytes);
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| png_err(path, e))?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(|e| png_err(path, e))?;
    buf.truncate(info.buffer_size());
    Ok((
        Size::new(info.height, info.width),
        info.color_type,
        info.bit_depth,
        buf,
    ))
}

/// Decodes a 16-bit grey depth PNG (as written by [`encode_depth_png`]) to its size and depth in
/// millimetres.
pub fn decode_depth_png(bytes: &[u8]) -> Result<(Size, Vec<f32>), SimError> {
    decode_depth_at(Path::new("<memory>"), bytes, DEPTH_UNITS_PER_MM)
}

fn decode_depth_at(
    path: &Path,
    bytes: &[u8],
    units_per_mm: f64,
) -> Result<(Size, Vec<f32>), SimError> {
    let (size, ct, bd, buf) = decode_png(path, bytes)?;
    if ct != png::ColorType::Grayscale || bd != png::BitDepth::Sixteen {
        return Err(png_err(
            path,
            format!("expected 16-bit grey, got {ct:?} {bd:?}"),
        ));
    }
    let d = buf
        .chunks_exact(2)
        .map(|c| (u16::from_be_bytes([c[0], c[1]]) as f64 / units_per_mm) as f32)
        .collect();
    Ok((size, d))
}

fn decode_rgb_at(path: &Path, bytes: &[u8]) -> Result<(Size, Vec<u8>), SimError> {
    let (size, ct, bd, buf) = decode_png(path, bytes)?;
    if ct != png::ColorType::Rgb || bd != png::BitDepth::Eight {
        return Err(png_err(
            path,
            format!("expected 8-bit RGB, got {ct:?} {bd:?}"),
        ));
    }
    Ok((size, buf))
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    let mut f = fs::File::create(path).map_err(|e| SimError::io("create", path, e))?;
    f.write_all(bytes)
        .map_err(|e| SimError::io("write", path, e))?;
    Ok(())
}

/// Renders `frames` frames of `cfg` and writes them to `out_dir` in the TUM RGB-D layout (see the
/// module docs). Fails if `out_dir` exists and is not empty. Returns the frames' infos.
pub fn write_sequence(
    cfg: &SimConfig,
    frames: u64,
    out_dir: &Path,
) -> Result<Vec<FrameInfo>, SimError> {
    write_sequence_with(cfg, frames, out_dir, &WriteOptions::default())
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// [`write_sequence`] with options. Everything is rendered into a temporary folder beside
/// `out_dir` that is renamed to `out_dir` at the end; on any error it is removed, so nothing
/// half-finished is left. Settings are validated before anything touches the disk.
pub fn write_sequence_with(
    cfg: &SimConfig,
    frames: u64,
    out_dir: &Path,
    opts: &WriteOptions,
) -> Result<Vec<FrameInfo>, SimError> {
    cfg.validate()?;
    if frames == 0 || frames > MAX_FRAMES {
        return Err(SimError::InvalidConfig(format!(
            "frames must be in [1, {MAX_FRAMES}], got {frames}"
        )));
    }
    let name = out_dir
        .file_name()
        .ok_or_else(|| {
            SimError::InvalidConfig(format!("output folder {} has no name", out_dir.display()))
        })?
        .to_string_lossy()
        .into_owned();
    let mut existing = false;
    match fs::metadata(out_dir) {
        Ok(m) if !m.is_dir() => {
            return Err(SimError::io(
                "use as output folder",
                out_dir,
                std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "exists and is not a folder",
                ),
            ))
        }
        Ok(_) => {
            existing = true;
            let mut it = fs::read_dir(out_dir).map_err(|e| SimError::io("read", out_dir, e))?;
            if it.next().is_some() && !opts.force {
                return Err(SimError::OutputExists(out_dir.to_path_buf()));
            }
        }
        Err(_) => {}
    }
    let parent = match out_dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| SimError::io("create", &parent, e))?;
    let tmp = parent.join(format!(
        ".{name}.partial-{}-{}",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    fs::create_dir(&tmp).map_err(|e| SimError::io("create", &tmp, e))?;
    let result = write_into(cfg, frames, &tmp);
    let result = result.and_then(|infos| {
        if existing {
            fs::remove_dir_all(out_dir).map_err(|e| SimError::io("remove", out_dir, e))?;
        }
        fs::rename(&tmp, out_dir).map_err(|e| SimError::io("rename", &tmp, e))?;
        Ok(infos)
    });
    if result.is_err() {
        let _ = fs::remove_dir_all(&tmp);
    }
    result
}

fn write_into(cfg: &SimConfig, frames: u64, dir: &Path) -> Result<Vec<FrameInfo>, SimError> {
    let size = cfg.size;
    let rgb_dir = dir.join("rgb");
    let depth_dir = dir.join("depth");
    fs::create_dir(&rgb_dir).map_err(|e| SimError::io("create", &rgb_dir, e))?;
    fs::create_dir(&depth_dir).map_err(|e| SimError::io("create", &depth_dir, e))?;
    let mut sim = Simulator::new(*cfg)?;
    let mut rgb = vec![0u8; 3 * size.pixels()];
    let mut depth = vec![0f32; size.pixels()];
    let label = format!("dsn-sim {} seed {}", env!("CARGO_PKG_VERSION"), cfg.seed);
    let mut rgb_txt = format!("# color images\n# file: '{label}'\n# timestamp filename\n");
    let mut depth_txt = format!("# depth maps\n# file: '{label}'\n# timestamp filename\n");
    let mut gt = format!(
        "# ground truth trajectory (camera-to-world, millimetres)\n# file: '{label}'\n# timestamp tx ty tz qx qy qz qw\n"
    );
    let mut jumps = String::from(JUMPS_HEADER);
    let mut infos = Vec::with_capacity(frames as usize);
    for _ in 0..frames {
        let info = sim.render_next(&mut rgb, &mut depth)?;
        let ts = timestamp_name(info.timestamp_s);
        let rp = rgb_dir.join(format!("{ts}.png"));
        let dp = depth_dir.join(format!("{ts}.png"));
        write_file(&rp, &encode_rgb_png(&rgb, size)?)?;
        write_file(&dp, &encode_depth_png(&depth, size)?)?;
        rgb_txt.push_str(&format!("{ts} rgb/{ts}.png\n"));
        depth_txt.push_str(&format!("{ts} depth/{ts}.png\n"));
        let p = info.pose;
        gt.push_str(&format!(
            "{ts} {} {} {} {} {} {} {}\n",
            p.t[0], p.t[1], p.t[2], p.q[0], p.q[1], p.q[2], p.q[3]
        ));
        if info.jumped {
            jumps.push_str(&format!("{}\n", info.index));
        }
        infos.push(info);
    }
    write_file(&dir.join("rgb.txt"), rgb_txt.as_bytes())?;
    write_file(&dir.join("depth.txt"), depth_txt.as_bytes())?;
    write_file(&dir.join("groundtruth.txt"), gt.as_bytes())?;
    write_file(&dir.join("jumps.txt"), jumps.as_bytes())?;
    let k = cfg.intrinsics;
    write_file(
        &dir.join("intrinsics.txt"),
        format!(
            "# pinhole intrinsics in pixels at the image size; pixel centres at integer coordinates\n\
             # camera frame: x right, y down, z forward; ray of pixel (u, v) = ((u - cx) / fx, (v - cy) / fy, 1)\n\
             # width height fx fy cx cy\n{} {} {} {} {} {}\n",
            size.width, size.height, k.fx, k.fy, k.cx, k.cy
        )
        .as_bytes(),
    )?;
    write_file(
        &dir.join("depth_scale.txt"),
        format!(
            "# depth/*.png: 16-bit grey, value = depth in mm * {DEPTH_UNITS_PER_MM} \
             (0.01 mm per unit, 100000 per metre); 0 = no depth\n\
             # depth is z in the camera frame, not the length of the ray\n{DEPTH_UNITS_PER_MM}\n"
        )
        .as_bytes(),
    )?;
    write_file(
        &dir.join("settings.txt"),
        format!(
            "# dsn-sim settings, one `key = value` per line\nformat = {SETTINGS_FORMAT}\n\
             generator = dsn-sim {}\nframes = {frames}\n{}",
            env!("CARGO_PKG_VERSION"),
            cfg.to_settings_text()
        )
        .as_bytes(),
    )?;
    Ok(infos)
}

fn read_text(path: &Path) -> Result<String, SimError> {
    fs::read_to_string(path).map_err(|e| SimError::io("read", path, e))
}

fn fmt_err(path: &Path, msg: impl Into<String>) -> SimError {
    SimError::Format {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Data lines (not blank, not `#` comments) with their 1-based line numbers.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn parse_f64(path: &Path, line: usize, s: &str) -> Result<f64, SimError> {
    s.parse::<f64>()
        .map_err(|_| fmt_err(path, format!("line {line}: `{s}` is not a number")))
}

fn read_list(dir: &Path, file: &str) -> Result<Vec<(f64, String)>, SimError> {
    let path = dir.join(file);
    let text = read_text(&path)?;
    let mut out = Vec::new();
    for (n, l) in data_lines(&text) {
        let mut it = l.split_whitespace();
        let (Some(t), Some(f), None) = (it.next(), it.next(), it.next()) else {
            return Err(fmt_err(
                &path,
                format!("line {n}: expected `timestamp filename`"),
            ));
        };
        out.push((parse_f64(&path, n, t)?, f.to_string()));
    }
    Ok(out)
}

/// Reads `jumps.txt` of a sequence of `frames` frames: per frame, whether the camera jumped just
/// before it. A missing file (sequences written before it existed) means no jumps.
fn read_jumps(dir: &Path, frames: usize) -> Result<Vec<bool>, SimError> {
    let path = dir.join("jumps.txt");
    let mut jumped = vec![false; frames];
    let text = match fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(jumped),
        Err(e) => return Err(SimError::io("read", &path, e)),
    };
    for (n, l) in data_lines(&text) {
        let i = l
            .parse::<usize>()
            .map_err(|_| fmt_err(&path, format!("line {n}: `{l}` is not a frame index")))?;
        let slot = jumped.get_mut(i).ok_or_else(|| {
            fmt_err(
                &path,
                format!("line {n}: frame {i} is beyond the {frames} frames"),
            )
        })?;
        *slot = true;
    }
    Ok(jumped)
}

/// Reads a sequence written by [`write_sequence`]: settings, intrinsics, depth scale, and every
/// frame's RGB, depth (mm), pose and jump flag (`jumps.txt`, optional), checking that the files
/// agree with each other.
pub fn read_sequence(dir: &Path) -> Result<Sequence, SimError> {
    let settings_path = dir.join("settings.txt");
    let settings = read_text(&settings_path)?;
    let config = SimConfig::from_settings_text(&settings)
        .map_err(|e| fmt_err(&settings_path, e.to_string()))?;
    let frames_declared = data_lines(&settings)
        .find_map(|(_, l)| {
            let (k, v) = l.split_once('=')?;
            (k.trim() == "frames").then(|| v.trim().parse::<usize>().ok())?
        })
        .ok_or_else(|| fmt_err(&settings_path, "missing `frames`"))?;

    let kpath = dir.join("intrinsics.txt");
    let ktext = read_text(&kpath)?;
    let (kn, kline) = data_lines(&ktext)
        .next()
        .ok_or_else(|| fmt_err(&kpath, "no data line"))?;
    let kv: Vec<&str> = kline.split_whitespace().collect();
    if kv.len() != 6 {
        return Err(fmt_err(
            &kpath,
            format!("line {kn}: expected `width height fx fy cx cy`"),
        ));
    }
    let width = kv[0]
        .parse::<u32>()
        .map_err(|_| fmt_err(&kpath, format!("line {kn}: bad width")))?;
    let height = kv[1]
        .parse::<u32>()
        .map_err(|_| fmt_err(&kpath, format!("line {kn}: bad height")))?;
    let size = Size::new(height, width);
    let intrinsics = Intrinsics {
        fx: parse_f64(&kpath, kn, kv[2])?,
        fy: parse_f64(&kpath, kn, kv[3])?,
        cx: parse_f64(&kpath, kn, kv[4])?,
        cy: parse_f64(&kpath, kn, kv[5])?,
    };
    if size != config.size || intrinsics != config.intrinsics {
        return Err(fmt_err(&kpath, "disagrees with settings.txt"));
    }

    let spath = dir.join("depth_scale.txt");
    let stext = read_text(&spath)?;
    let (sn, sline) = data_lines(&stext)
        .next()
        .ok_or_else(|| fmt_err(&spath, "no data line"))?;
    let depth_units_per_mm = parse_f64(&spath, sn, sline)?;
    if !(depth_units_per_mm.is_finite() && depth_units_per_mm > 0.0) {
        return Err(fmt_err(
            &spath,
            format!("line {sn}: scale must be positive"),
        ));
    }

    let rgb_list = read_list(dir, "rgb.txt")?;
    let depth_list = read_list(dir, "depth.txt")?;
    let gpath = dir.join("groundtruth.txt");
    let gtext = read_text(&gpath)?;
    let mut poses = Vec::new();
    for (n, l) in data_lines(&gtext) {
        let v: Vec<&str> = l.split_whitespace().collect();
        if v.len() != 8 {
            return Err(fmt_err(
                &gpath,
                format!("line {n}: expected `t tx ty tz qx qy qz qw`"),
            ));
        }
        let mut x = [0f64; 8];
        for (k, s) in v.iter().enumerate() {
            x[k] = parse_f64(&gpath, n, s)?;
        }
        poses.push((
            x[0],
            Pose {
                q: [x[4], x[5], x[6], x[7]],
                t: [x[1], x[2], x[3]],
            },
        ));
    }
    if rgb_list.len() != frames_declared
        || depth_list.len() != frames_declared
        || poses.len() != frames_declared
    {
        return Err(fmt_err(
            dir,
            format!(
                "settings say {frames_declared} frames; rgb.txt has {}, depth.txt {}, groundtruth.txt {}",
                rgb_list.len(),
                depth_list.len(),
                poses.len()
            ),
        ));
    }
    let jumped = read_jumps(dir, frames_declared)?;
    let mut frames = Vec::with_capacity(frames_declared);
    for (((r, d), (t, pose)), &jumped) in rgb_list.iter().zip(&depth_list).zip(&poses).zip(&jumped)
    {
        if r.0 != *t || d.0 != *t {
            return Err(fmt_err(dir, format!("timestamps disagree at t = {t}")));
        }
        let rp = dir.join(&r.1);
        let dp = dir.join(&d.1);
        let rb = fs::read(&rp).map_err(|e| SimError::io("read", &rp, e))?;
        let db = fs::read(&dp).map_err(|e| SimError::io("read", &dp, e))?;
        let (rs, rgb) = decode_rgb_at(&rp, &rb)?;
        let (ds, depth_mm) = decode_depth_at(&dp, &db, depth_units_per_mm)?;
        if rs != size || ds != size {
            return Err(fmt_err(
                &rp,
                format!("image size {rs} / {ds}, expected {size}"),
            ));
        }
        frames.push(SequenceFrame {
            timestamp_s: *t,
            pose: *pose,
            rgb,
            depth_mm,
            jumped,
        });
    }
    Ok(Sequence {
        config,
        size,
        intrinsics,
        depth_units_per_mm,
        frames,
    })
}

/// Quantises depth in mm exactly as the depth PNG stores it (to 1 / [`DEPTH_UNITS_PER_MM`] mm),
/// so callers can compare rendered depth with depth read back.
pub fn quantised_depth_mm(depth_mm: &[f32]) -> Vec<f32> {
    quantise_depth(depth_mm)
        .into_iter()
        .map(|v| (v as f64 / DEPTH_UNITS_PER_MM) as f32)
        .collect()
}
