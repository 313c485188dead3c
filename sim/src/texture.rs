//! Procedural mucosa: a tileable albedo, wetness and bump map with a vessel network.
//!
//! The tile covers the full circumference (`TW` texels around) and `TH * DS_TEX` mm along the
//! lumen, and repeats along it. It is built once per sequence from the seed.

use crate::rng::{mix64, Rng};
use crate::tube::floor_i32;

/// Texels around the circumference.
pub(crate) const TW: usize = 512;
/// Texels along the axis.
pub(crate) const TH: usize = 1024;
/// Axial size of a texel in millimetres.
pub(crate) const DS_TEX: f32 = 0.25;

/// Axial length of the tile in millimetres.
pub(crate) const TILE_MM: f64 = TH as f64 * DS_TEX as f64;

/// The mucosa texture tile.
pub(crate) struct Texture {
    /// Albedo R, G, B (linear, u8) and wetness per texel, little-endian in a u32, in 4x4 blocks.
    texels: Vec<u32>,
    /// Bump slopes around and along (`u8 - 128`, scaled by 100) on a `BW` x `BW` tile.
    bump: Vec<u32>,
}

/// Side of the bump tile in texels.
const BW: usize = 256;

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// Tileable value noise with `gx` by `gy` lattice cells over the tile, in [0, 1].
struct Noise {
    seed: u64,
    gx: usize,
    gy: usize,
    /// Tile size in texels.
    tw: usize,
    th: usize,
}

impl Noise {
    fn lattice(&self, i: usize, j: usize) -> f32 {
        let h = mix64(self.seed ^ ((i % self.gx) as u64) ^ (((j % self.gy) as u64) << 32));
        (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Noise at texel `(x, y)` of the tile.
    fn at(&self, x: f32, y: f32) -> f32 {
        let fx = x * self.gx as f32 / self.tw as f32;
        let fy = y * self.gy as f32 / self.th as f32;
        let ix = fx.floor();
        let iy = fy.floor();
        let tx = smooth(fx - ix);
        let ty = smooth(fy - iy);
        let i = (ix as i64).rem_euclid(self.gx as i64) as usize;
        let j = (iy as i64).rem_euclid(self.gy as i64) as usize;
        let a = self.lattice(i, j);
        let b = self.lattice(i + 1, j);
        let c = self.lattice(i, j + 1);
        let d = self.lattice(i + 1, j + 1);
        let top = a + (b - a) * tx;
        let bot = c + (d - c) * tx;
        top + (bot - top) * ty
    }
}

struct Vessel {
    x: f32,
    y: f32,
    heading: f32,
    width: f32,
    depth: f32,
    steps: u32,
}

impl Texture {
    /// Builds the tile for `seed`.
    pub fn new(seed: u64) -> Texture {
        let mut rng = Rng::new(seed, 0x0074_6578); // "tex"
        let n1 = Noise {
            seed: rng.next_u64(),
            gx: 8,
            gy: 16,
            tw: TW,
            th: TH,
        };
        let n2 = Noise {
            seed: rng.next_u64(),
            gx: 32,
            gy: 64,
            tw: TW,
            th: TH,
        };
        let n3 = Noise {
            seed: rng.next_u64(),
            gx: 128,
            gy: 256,
            tw: TW,
            th: TH,
        };
        let n4 = Noise {
            seed: rng.next_u64(),
            gx: 256,
            gy: 512,
            tw: TW,
            th: TH,
        };
        let nw = Noise {
            seed: rng.next_u64(),
            gx: 64,
            gy: 128,
            tw: TW,
            th: TH,
        };
        // Base hue of this patient's mucosa.
        let hue = rng.range(-1.0, 1.0) as f32;
        let base = [0.82 + 0.06 * hue, 0.15 - 0.03 * hue, 0.11 - 0.02 * hue];

        let mut albedo = vec![[0f32; 3]; TW * TH];
        for y in 0..TH {
            for x in 0..TW {
                let (xf, yf) = (x as f32, y as f32);
                let low = n1.at(xf, yf) - 0.5;
                let mid = n2.at(xf, yf) - 0.5;
                let fine = n3.at(xf, yf) - 0.5;
                let grain = n4.at(xf, yf) - 0.5;
                let bright = 1.0 + 0.35 * low + 0.15 * mid + 0.08 * fine;
                let red = 0.06 * mid;
                let a = &mut albedo[y * TW + x];
                a[0] = (base[0] + red) * bright;
                a[1] = (base[1] - 0.5 * red) * bright * (1.0 + 0.3 * grain);
                a[2] = base[2] * bright * (1.0 + 0.2 * grain);
            }
        }

        // Vessels: wandering, branching curves; deep ones wide, faint and bluish, superficial
        // ones thin and red.
        let mut todo: Vec<Vessel> = Vec::new();
        let count = 14 + rng.below(8) as usize;
        for _ in 0..count {
            todo.push(Vessel {
                x: rng.range(0.0, TW as f64) as f32,
                y: rng.range(0.0, TH as f64) as f32,
                heading: rng.range(0.0, core::f64::consts::TAU) as f32,
                width: rng.range(2.0, 4.5) as f32,
                depth: rng.range(0.0, 1.0) as f32,
                steps: 250 + rng.below(350) as u32,
            });
        }
        let mut drawn = 0usize;
        while let Some(mut v) = todo.pop() {
            drawn += 1;
            if drawn > 400 {
                break;
            }
            let mut turn = 0.0f32;
            for step in 0..v.steps {
                turn = 0.85 * turn + 0.09 * rng.sym(1.0) as f32;
                v.heading += turn;
                let (sn, cs) = (libm::sinf(v.heading), libm::cosf(v.heading));
                v.x += 0.8 * cs;
                v.y += 0.8 * sn;
                Self::stamp(&mut albedo, v.x, v.y, v.width, v.depth);
                if v.width > 0.7 && step > 20 && rng.below(70) == 0 {
                    todo.push(Vessel {
                        x: v.x,
                        y: v.y,
                        heading: v.heading + rng.sym(1.3) as f32,
                        width: v.width * rng.range(0.45, 0.8) as f32,
                        depth: (v.depth + rng.sym(0.2) as f32).clamp(0.0, 1.0),
                        steps: (v.steps as f64 * rng.range(0.3, 0.7)) as u32,
                    });
                }
                v.width *= 0.999;
            }
        }
        // Capillary meshwork: many short thin segments.
        for _ in 0..500 {
            let mut x = rng.range(0.0, TW as f64) as f32;
            let mut y = rng.range(0.0, TH as f64) as f32;
            let mut h = rng.range(0.0, core::f64::consts::TAU) as f32;
            let n = 10 + rng.below(30);
            for _ in 0..n {
                h += rng.sym(0.5) as f32;
                x += 0.7 * libm::cosf(h);
                y += 0.7 * libm::sinf(h);
                Self::stamp(&mut albedo, x, y, 0.55, 0.15);
            }
        }

        // Texel bytes: linear albedo R, G, B, wetness, bump slopes around and along (as `u8 - 128`),
        // two spare bytes.
        // Fine bumps of the wet surface on a small tile of its own (fine noise repeats unseen).
        let nb1 = Noise {
            seed: rng.next_u64(),
            gx: 64,
            gy: 64,
            tw: BW,
            th: BW,
        };
        let nb2 = Noise {
            seed: rng.next_u64(),
            gx: 128,
            gy: 128,
            tw: BW,
            th: BW,
        };
        let nb3 = Noise {
            seed: rng.next_u64(),
            gx: 16,
            gy: 16,
            tw: BW,
            th: BW,
        };
        let bh: Vec<f32> = (0..BW * BW)
            .map(|i| {
                let (x, y) = ((i % BW) as f32, (i / BW) as f32);
                0.9 * (nb1.at(x, y) - 0.5)
                    + 0.15 * (nb2.at(x, y) - 0.5)
                    + 1.2 * (nb3.at(x, y) - 0.5)
            })
            .collect();
        let sq = |v: f32| ((v * 100.0).clamp(-127.0, 127.0) + 128.0 + 0.5) as u8;
        let mut bump = vec![0u32; BW * BW];
        for y in 0..BW {
            for x in 0..BW {
                let gx = bh[y * BW + (x + 1) % BW] - bh[y * BW + (x + BW - 1) % BW];
                let gy = bh[((y + 1) % BW) * BW + x] - bh[((y + BW - 1) % BW) * BW + x];
                bump[y * BW + x] = u32::from_le_bytes([sq(gx), sq(gy), 0, 0]);
            }
        }
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
        // Store in 4x4 blocks so that the four taps of a lookup, and the lookups of neighbouring
        // pixels, share cache lines.
        let mut texels = vec![0u32; TW * TH];
        for y in 0..TH {
            for x in 0..TW {
                let a = albedo[y * TW + x];
                let wet = 0.45 + 0.55 * nw.at(x as f32, y as f32);
                texels[Self::index(x, y)] = u32::from_le_bytes([q(a[0]), q(a[1]), q(a[2]), q(wet)]);
            }
        }
        Texture { texels, bump }
    }

    fn stamp(albedo: &mut [[f32; 3]], x: f32, y: f32, width: f32, depth: f32) {
        let r = 0.5 * width + 1.0;
        let x0 = (x - r).floor() as i64;
        let x1 = (x + r).ceil() as i64;
        let y0 = (y - r).floor() as i64;
        let y1 = (y + r).ceil() as i64;
        // Colour of the vessel: superficial red-purple, deep bluish and faint.
        let col = [
            0.36 - 0.12 * depth,
            0.02 + 0.02 * depth,
            0.03 + 0.07 * depth,
        ];
        let opacity = 0.9 - 0.5 * depth;
        for yy in y0..=y1 {
            for xx in x0..=x1 {
                let dx = xx as f32 - x;
                let dy = yy as f32 - y;
                let d = (dx * dx + dy * dy).sqrt();
                let cover = (0.5 * width + 0.5 - d).clamp(0.0, 1.0) * opacity;
                if cover <= 0.0 {
                    continue;
                }
                let i = yy.rem_euclid(TH as i64) as usize * TW + xx.rem_euclid(TW as i64) as usize;
                let a = &mut albedo[i];
                // Keep the strongest coverage already drawn: overlapping stamps of one curve do
                // not darken further.
                for k in 0..3 {
                    let target = a[k] * (1.0 - cover) + col[k] * cover;
                    if target < a[k] {
                        a[k] = target;
                    }
                }
            }
        }
    }

    /// Position of texel `(x, y)` in the blocked layout.
    #[inline(always)]
    fn index(x: usize, y: usize) -> usize {
        (((y >> 2) * (TW >> 2) + (x >> 2)) << 4) | ((y & 3) << 2) | (x & 3)
    }

    /// Bilinear lookup at `(x, y)` texels (wrapping), in fixed point with 1/16-texel steps:
    /// returns albedo R, G, B in [0, 1], wetness in [0, 1] and bump slopes `(around, along)`.
    #[inline(always)]
    pub fn sample(&self, x: f32, y: f32) -> ([f32; 4], [f32; 2]) {
        let xs = floor_i32(x * 16.0);
        let ys = floor_i32(y * 16.0);
        let wx = (xs & 15) as u64;
        let wy = (ys & 15) as u64;
        let (xi, yi) = (xs >> 4, ys >> 4);
        let ix = (xi & (TW as i32 - 1)) as usize;
        let iy = (yi & (TH as i32 - 1)) as usize;
        let ix1 = (ix + 1) & (TW - 1);
        let iy1 = (iy + 1) & (TH - 1);
        let wa = (16 - wx) * (16 - wy);
        let wb = wx * (16 - wy);
        let wc = (16 - wx) * wy;
        let wd = wx * wy;
        // Bytes spread to 16-bit lanes of a u64: each lane sums to at most 255 * 256, so lanes
        // never carry into each other.
        let spread = |t: u32| {
            let t = t as u64;
            (t & 0xff) | ((t & 0xff00) << 8) | ((t & 0xff_0000) << 16) | ((t & 0xff00_0000) << 24)
        };
        let t = &self.texels;
        let acc = wa * spread(t[Self::index(ix, iy)])
            + wb * spread(t[Self::index(ix1, iy)])
            + wc * spread(t[Self::index(ix, iy1)])
            + wd * spread(t[Self::index(ix1, iy1)]);
        let bx = (xi & (BW as i32 - 1)) as usize;
        let by = (yi & (BW as i32 - 1)) as usize;
        let bx1 = (bx + 1) & (BW - 1);
        let by1 = (by + 1) & (BW - 1);
        let b = &self.bump;
        let bacc = wa * spread(b[by * BW + bx])
            + wb * spread(b[by * BW + bx1])
            + wc * spread(b[by1 * BW + bx])
            + wd * spread(b[by1 * BW + bx1]);
        let ch = |w: u64, k: u32| ((w >> (16 * k)) & 0xffff) as f32;
        let s = 1.0 / (255.0 * 256.0);
        let sb = 0.01 / 256.0;
        (
            [
                ch(acc, 0) * s,
                ch(acc, 1) * s,
                ch(acc, 2) * s,
                ch(acc, 3) * s,
            ],
            [
                (ch(bacc, 0) - 128.0 * 256.0) * sb,
                (ch(bacc, 1) - 128.0 * 256.0) * sb,
            ],
        )
    }
}
