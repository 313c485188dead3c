//! Damaged text and image files of every layout: errors (or a dataset), never a panic.

mod common;

use common::*;
use dsn_blob::Rng;
use dsn_dataset::{open, Intrinsics, Options};
use std::fs;
use std::path::{Path, PathBuf};

const TOKENS: [&str; 12] = [
    "nan",
    "-inf",
    "1e309",
    "-0",
    "0",
    "#",
    "# reset",
    "=",
    "\t",
    "18446744073709551616",
    "x",
    " ",
];

fn mutate(rng: &mut Rng, bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(6) {
        0 if !b.is_empty() => {
            let i = rng.below(b.len());
            b[i] = rng.next_u64() as u8;
        }
        1 => {
            let i = rng.below(b.len() + 1);
            let t = TOKENS[rng.below(TOKENS.len())];
            b.splice(i..i, t.bytes());
        }
        2 if !b.is_empty() => {
            let i = rng.below(b.len());
            let j = (i + rng.below(40)).min(b.len());
            b.drain(i..j);
        }
        3 => {
            let lines: Vec<&[u8]> = bytes.split(|&c| c == b'\n').collect();
            let k = rng.below(lines.len());
            let mut out = Vec::new();
            for (n, l) in lines.iter().enumerate() {
                out.extend_from_slice(l);
                out.push(b'\n');
                if n == k {
                    out.extend_from_slice(lines[rng.below(lines.len())]);
                    out.push(b'\n');
                }
            }
            b = out;
        }
        4 => b.truncate(rng.below(b.len() + 1)),
        _ => {
            let t = TOKENS[rng.below(TOKENS.len())];
            let s = String::from_utf8_lossy(&b).replacen(' ', &format!(" {t} "), 1);
            b = s.into_bytes();
        }
    }
    b
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Mutates one file of `dir` at a time, `rounds` times, opening and loading every frame.
fn hammer(dir: &Path, rounds: usize, seed: u64) {
    let opts = Options {
        intrinsics: Some(Intrinsics {
            fx: 3.0,
            fy: 3.0,
            cx: 1.5,
            cy: 1.0,
        }),
        ..Options::default()
    };
    let all = files(dir);
    let mut rng = Rng::xorshift(seed);
    for _ in 0..rounds {
        let f = &all[rng.below(all.len())];
        let orig = fs::read(f).unwrap();
        fs::write(f, mutate(&mut rng, &orig)).unwrap();
        if let Ok(ds) = open(dir, &opts) {
            for i in 0..ds.frames.len() {
                let _ = ds.load_rgb(i);
                let _ = ds.load_depth_mm(i);
                let _ = ds.load_predicted_depth_mm(i);
            }
        }
        fs::write(f, orig).unwrap();
    }
}

#[test]
fn damaged_tum_and_recording() {
    let tmp = TempDir::new("garbage-tum");
    let dir = tmp.sub("tum");
    write_small_tum(&dir, 3);
    hammer(&dir, 400, 0x9e37_79b9_7f4a_7c15);

    let rec = tmp.sub("rec");
    write_small_tum(&rec, 3);
    fs::remove_file(rec.join("groundtruth.txt")).unwrap();
    write(&rec.join("recording.txt"), "a = b\n");
    write(&rec.join("depth_scale.txt"), "5\n");
    let rgb = fs::read_to_string(rec.join("rgb.txt")).unwrap();
    let mut traj = String::new();
    let mut depth = String::new();
    for l in rgb.lines().filter(|l| !l.starts_with('#')) {
        let (t, f) = l.split_once(' ').unwrap();
        traj.push_str(&format!("# reset\n{t} 1 2 3 0 0 0 1\n"));
        let d = f.replace("rgb/", "depth/");
        depth.push_str(&format!("{t} {d}\n"));
        write(&rec.join(&d), gray16_png(4, 3, &[5; 12]));
    }
    write(&rec.join("trajectory.txt"), traj);
    write(&rec.join("depth.txt"), depth);
    open(&rec, &Options::default()).unwrap();
    hammer(&rec, 400, 0x1234_5678_9abc_def1);
}

#[test]
fn damaged_seven_scenes_and_sim() {
    let tmp = TempDir::new("garbage-7s");
    let dir = tmp.sub("seq-01");
    for i in 0..2 {
        write(
            &dir.join(format!("frame-{i:06}.pose.txt")),
            "1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        );
        write(
            &dir.join(format!("frame-{i:06}.color.png")),
            rgb_png(4, 3, &pattern(4, 3, i)),
        );
        write(
            &dir.join(format!("frame-{i:06}.depth.png")),
            gray16_png(4, 3, &[65535; 12]),
        );
    }
    hammer(&dir, 300, 0x0bad_cafe_f00d_1234);

    let sim = tmp.path().join("sim");
    let cfg = dsn_sim::SimConfig::new(1, dsn_sim::Size::new(32, 32));
    dsn_sim::write_sequence(&cfg, 2, &sim).unwrap();
    hammer(&sim, 300, 0x5eed_0000_0000_0001);
}
