//! Parsing of the text files the layouts share: timestamp lists, TUM pose lists, intrinsics, a
//! depth scale, `key = value` files.

use crate::error::{file_err, io_err, line_err, DatasetError};
use crate::geometry::Intrinsics;
use crate::image::MAX_SIDE;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// Largest text file read, in bytes (a TUM list of a long sequence is a few hundred kB).
const MAX_TEXT: u64 = 256 << 20;

/// How far a quaternion's norm may be from 1.
pub(crate) const QUAT_NORM_TOL: f64 = 1e-3;

/// Reads a UTF-8 text file; `Ok(None)` if it does not exist.
pub(crate) fn read_text_opt(path: &Path) -> Result<Option<String>, DatasetError> {
    let meta = match fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io_err("read", path, e)),
    };
    if meta.len() > MAX_TEXT {
        return Err(file_err(
            path,
            format!(
                "is {} bytes, more than the {MAX_TEXT} a text file of a sequence may have; is it the right file?",
                meta.len()
            ),
        ));
    }
    let bytes = fs::read(path).map_err(|e| io_err("read", path, e))?;
    match String::from_utf8(bytes) {
        Ok(s) => Ok(Some(s)),
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            let line = 1 + e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count();
            Err(line_err(
                path,
                line,
                "is not UTF-8 text; the file must be plain text (ASCII)",
            ))
        }
    }
}

/// Reads a UTF-8 text file that must exist.
pub(crate) fn read_text(path: &Path) -> Result<String, DatasetError> {
    read_text_opt(path)?.ok_or_else(|| {
        io_err(
            "read",
            path,
            io::Error::new(io::ErrorKind::NotFound, "no such file"),
        )
    })
}

/// Data lines (not blank, not `#` comments), trimmed, with their 1-based line numbers.
pub(crate) fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// Parses a finite number; `what` names the field in the message.
pub(crate) fn parse_f64(
    path: &Path,
    line: usize,
    what: &str,
    s: &str,
) -> Result<f64, DatasetError> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(line_err(
            path,
            line,
            format!("{what} `{s}` is not a finite number; replace it with a number"),
        )),
        Err(_) => Err(line_err(
            path,
            line,
            format!("{what} `{s}` is not a number; replace it with a decimal number"),
        )),
    }
}

/// One entry of a `timestamp filename` list.
#[derive(Clone, Debug)]
pub(crate) struct ListEntry {
    /// 1-based line in the list.
    pub line: usize,
    /// Timestamp in seconds.
    pub t: f64,
    /// The file, joined to the sequence folder.
    pub path: PathBuf,
}

/// Checks that `t` (written `text`, at `line`) comes strictly after the previous timestamp.
fn check_increasing(
    path: &Path,
    line: usize,
    prev: &mut Option<(f64, String)>,
    t: f64,
    text: &str,
) -> Result<(), DatasetError> {
    if let Some((p, ptext)) = prev {
        if t <= *p {
            let what = if t == *p {
                "duplicate timestamp"
            } else {
                "timestamps not increasing"
            };
            return Err(line_err(
                path,
                line,
                format!(
                    "{what} ({text} after {ptext}); the entries must be sorted by time, each time once"
                ),
            ));
        }
    }
    *prev = Some((t, text.to_string()));
    Ok(())
}

/// Reads a TUM `timestamp filename` list (`#` comments and blank lines skipped): timestamps
/// strictly increasing, every named file present (relative to `dir`). Returns the list's path and
/// its entries.
pub(crate) fn read_list(dir: &Path, name: &str) -> Result<(PathBuf, Vec<ListEntry>), DatasetError> {
    let path = dir.join(name);
    let text = read_text(&path)?;
    let mut out = Vec::new();
    let mut prev = None;
    for (n, l) in data_lines(&text) {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 2 {
            return Err(line_err(
                &path,
                n,
                format!(
                    "expected two fields `timestamp filename`, found {}; one entry a line, \
                     timestamp in seconds then a path relative to the sequence folder",
                    f.len()
                ),
            ));
        }
        let t = parse_f64(&path, n, "timestamp", f[0])?;
        check_increasing(&path, n, &mut prev, t, f[0])?;
        let file = dir.join(f[1]);
        match fs::metadata(&file) {
            Ok(m) if m.is_file() => {}
            Ok(_) => {
                return Err(line_err(
                    &path,
                    n,
                    format!(
                        "names `{}`, but {} is not a file; fix the entry",
                        f[1],
                        file.display()
                    ),
                ))
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(line_err(
                    &path,
                    n,
                    format!(
                        "names `{}`, but {} does not exist; restore the file or remove the entry",
                        f[1],
                        file.display()
                    ),
                ))
            }
            Err(e) => return Err(io_err("read", &file, e)),
        }
        out.push(ListEntry {
            line: n,
            t,
            path: file,
        });
    }
    Ok((path, out))
}

/// One entry of a TUM pose list `timestamp tx ty tz qx qy qz qw`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PoseEntry {
    /// 1-based line.
    pub line: usize,
    /// Timestamp in seconds.
    pub t: f64,
    /// Translation in the file's unit times the scale passed to [`read_poses`] (mm).
    pub t_mm: [f64; 3],
    /// Unit quaternion `[qx, qy, qz, qw]`, normalised.
    pub q: [f64; 4],
    /// Whether a `# reset` comment line came between the previous entry and this one.
    pub reset_before: bool,
}

/// Whether a comment line is the recorder's reset mark (`# reset`).
pub(crate) fn is_reset_mark(line: &str) -> bool {
    line.trim()
        .strip_prefix('#')
        .is_some_and(|r| r.trim() == "reset")
}

/// Reads a TUM pose list at `path` (`timestamp tx ty tz qx qy qz qw`, camera-to-world),
/// multiplying translations by `to_mm`; timestamps strictly increasing, values finite, quaternions
/// of unit norm within [`QUAT_NORM_TOL`]. `# reset` comment lines set the next entry's flag.
pub(crate) fn read_poses(path: &Path, to_mm: f64) -> Result<Vec<PoseEntry>, DatasetError> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    let mut prev = None;
    let mut reset = false;
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let l = raw.trim();
        if l.is_empty() {
            continue;
        }
        if l.starts_with('#') {
            reset |= is_reset_mark(l);
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 8 {
            return Err(line_err(
                path,
                n,
                format!(
                    "expected 8 fields `timestamp tx ty tz qx qy qz qw`, found {}",
                    f.len()
                ),
            ));
        }
        const NAMES: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
        let mut x = [0f64; 8];
        for k in 0..8 {
            x[k] = parse_f64(path, n, NAMES[k], f[k])?;
        }
        check_increasing(path, n, &mut prev, x[0], f[0])?;
        let q = [x[4], x[5], x[6], x[7]];
        let norm = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
        if (norm - 1.0).abs() > QUAT_NORM_TOL {
            return Err(line_err(
                path,
                n,
                format!(
                    "the quaternion ({} {} {} {}) has norm {norm:.6}, not 1 (more than {QUAT_NORM_TOL} \
                     off); write a unit quaternion `qx qy qz qw`",
                    f[4], f[5], f[6], f[7]
                ),
            ));
        }
        let t_mm = [x[1] * to_mm, x[2] * to_mm, x[3] * to_mm];
        if t_mm.iter().any(|v| !v.is_finite()) {
            return Err(line_err(
                path,
                n,
                "the translation overflows when converted to mm; is the unit right?",
            ));
        }
        out.push(PoseEntry {
            line: n,
            t: x[0],
            t_mm,
            q: [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm],
            reset_before: reset,
        });
        reset = false;
    }
    Ok(out)
}

/// Reads `intrinsics.txt` (`width height fx fy cx cy`, pixels, one data line): width, height,
/// intrinsics and the data line's number.
pub(crate) fn read_intrinsics(path: &Path) -> Result<(u32, u32, Intrinsics, usize), DatasetError> {
    let text = read_text(path)?;
    let mut lines = data_lines(&text);
    let Some((n, l)) = lines.next() else {
        return Err(file_err(
            path,
            "has no data line; write one line `width height fx fy cx cy` (pixels)",
        ));
    };
    if let Some((m, _)) = lines.next() {
        return Err(line_err(
            path,
            m,
            "a second data line; the file holds one line `width height fx fy cx cy`",
        ));
    }
    let f: Vec<&str> = l.split_whitespace().collect();
    if f.len() != 6 {
        return Err(line_err(
            path,
            n,
            format!(
                "expected 6 fields `width height fx fy cx cy` (pixels), found {}",
                f.len()
            ),
        ));
    }
    let side = |what: &str, s: &str| -> Result<u32, DatasetError> {
        match s.parse::<u32>() {
            Ok(v) if (1..=MAX_SIDE).contains(&v) => Ok(v),
            _ => Err(line_err(
                path,
                n,
                format!("{what} `{s}` is not a whole number of pixels from 1 to {MAX_SIDE}"),
            )),
        }
    };
    let width = side("width", f[0])?;
    let height = side("height", f[1])?;
    let k = Intrinsics {
        fx: parse_f64(path, n, "fx", f[2])?,
        fy: parse_f64(path, n, "fy", f[3])?,
        cx: parse_f64(path, n, "cx", f[4])?,
        cy: parse_f64(path, n, "cy", f[5])?,
    };
    if !k.is_valid() {
        return Err(line_err(
            path,
            n,
            "the focal lengths fx and fy must be positive (pixels)",
        ));
    }
    Ok((width, height, k, n))
}

/// Reads `depth_scale.txt`: one positive number, depth PNG units per millimetre.
pub(crate) fn read_depth_scale(path: &Path) -> Result<f64, DatasetError> {
    let text = read_text(path)?;
    let Some((n, l)) = data_lines(&text).next() else {
        return Err(file_err(
            path,
            "has no data line; write the depth PNG units per millimetre (e.g. 100)",
        ));
    };
    let v = parse_f64(path, n, "depth scale", l)?;
    if v <= 0.0 {
        return Err(line_err(
            path,
            n,
            format!("the depth scale must be positive (depth PNG units per mm), got {l}"),
        ));
    }
    Ok(v)
}

/// `(line, key, value)` entries of a `key = value` file.
pub(crate) type KeyValues = Vec<(usize, String, String)>;

/// Reads a `key = value` file; lines without `=` are returned as the second list (line, text).
pub(crate) fn read_key_values(text: &str) -> (KeyValues, Vec<(usize, String)>) {
    let mut kv = Vec::new();
    let mut other = Vec::new();
    for (n, l) in data_lines(text) {
        match l.split_once('=') {
            Some((k, v)) => kv.push((n, k.trim().to_string(), v.trim().to_string())),
            None => other.push((n, l.to_string())),
        }
    }
    (kv, other)
}
