//! Fixture helpers shared by the integration tests: temporary folders and small sequences written
//! byte by byte, independent of the crate's own writers.

#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A folder under the system temp dir, unique to this process and call, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let p = std::env::temp_dir().join(format!(
            "dsn-dataset-test-{tag}-{}-{}-{nanos}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A subfolder (created).
    pub fn sub(&self, name: &str) -> PathBuf {
        let p = self.0.join(name);
        fs::create_dir_all(&p).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

pub fn write(path: &Path, bytes: impl AsRef<[u8]>) {
    if let Some(p) = path.parent() {
        fs::create_dir_all(p).unwrap();
    }
    fs::write(path, bytes).unwrap();
}

/// PNG bytes of `data` with the given colour type and bit depth (16-bit samples big-endian).
pub fn png_bytes(w: u32, h: u32, ct: png::ColorType, bd: png::BitDepth, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(ct);
        enc.set_depth(bd);
        let mut wr = enc.write_header().unwrap();
        wr.write_image_data(data).unwrap();
        wr.finish().unwrap();
    }
    out
}

pub fn rgb_png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    png_bytes(w, h, png::ColorType::Rgb, png::BitDepth::Eight, rgb)
}

pub fn gray16_png(w: u32, h: u32, v: &[u16]) -> Vec<u8> {
    let be: Vec<u8> = v.iter().flat_map(|x| x.to_be_bytes()).collect();
    png_bytes(w, h, png::ColorType::Grayscale, png::BitDepth::Sixteen, &be)
}

pub fn jpeg_rgb(w: u16, h: u16, rgb: &[u8], quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    let enc = jpeg_encoder::Encoder::new(&mut out, quality);
    enc.encode(rgb, w, h, jpeg_encoder::ColorType::Rgb).unwrap();
    out
}

/// A deterministic RGB test pattern, distinct per `seed`.
pub fn pattern(w: u32, h: u32, seed: u32) -> Vec<u8> {
    let mut v = Vec::with_capacity((3 * w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            v.push(((x * 7 + y * 3 + seed * 40) % 256) as u8);
            v.push(((x * 2 + y * 11 + seed * 13) % 256) as u8);
            v.push(((x + y + seed * 90) % 256) as u8);
        }
    }
    v
}

/// Asserts that `err`'s Display names `file` and, if given, `file:line`.
pub fn assert_names(err: &dsn_dataset::DatasetError, file: &str, line: Option<usize>) {
    let s = err.to_string();
    assert!(s.contains(file), "`{s}` does not name {file}");
    if let Some(n) = line {
        assert!(
            s.contains(&format!("{file}:{n}:")),
            "`{s}` does not name {file}:{n}"
        );
        assert_eq!(err.line(), Some(n), "{s}");
    }
}

/// A minimal valid TUM sequence in `dir`: `n` rgb frames of 4x3 at 30 Hz from t = 100, a depth
/// map 5 ms after each, a ground truth at 100 Hz over the span, and an intrinsics.txt.
pub fn write_small_tum(dir: &Path, n: usize) {
    let (w, h) = (4u32, 3u32);
    let mut rgb_txt = String::from("# color images\n# timestamp filename\n");
    let mut depth_txt = String::from("# depth maps\n# timestamp filename\n");
    for i in 0..n {
        let t = 100.0 + i as f64 / 30.0;
        let rn = format!("rgb/{t:.6}.png");
        let dn = format!("depth/{:.6}.png", t + 0.005);
        write(&dir.join(&rn), rgb_png(w, h, &pattern(w, h, i as u32)));
        write(
            &dir.join(&dn),
            gray16_png(w, h, &vec![5000; (w * h) as usize]),
        );
        rgb_txt.push_str(&format!("{t:.6} {rn}\n"));
        depth_txt.push_str(&format!("{:.6} {dn}\n", t + 0.005));
    }
    write(&dir.join("rgb.txt"), rgb_txt);
    write(&dir.join("depth.txt"), depth_txt);
    let mut gt = String::from("# ground truth\n# timestamp tx ty tz qx qy qz qw\n");
    let samples = (n as f64 / 30.0 * 100.0) as usize + 3;
    for k in 0..samples {
        let t = 99.99 + k as f64 * 0.01;
        gt.push_str(&format!("{t:.4} {} 0 0 0 0 0 1\n", k as f64 * 0.001));
    }
    write(&dir.join("groundtruth.txt"), gt);
    write(&dir.join("intrinsics.txt"), "4 3 3.0 3.0 1.5 1.0\n");
}
