//! Sequences for calibration and `verify`, in any layout `dsn_dataset` reads (dsn-sim, a board
//! recording, TUM RGB-D, 7-Scenes), brought onto the model's view.
//!
//! Frames at the model's input size are used as they are (dsn-sim renders at the model's
//! intrinsics; a recording holds the network view). Frames of another size are mapped with the
//! runtime's own crop and resize ([`dsn_runtime::CropResize`], bilinear, the same bytes the board
//! feeds the network), from the sequence's intrinsics onto the model's; true depth takes the
//! nearest source pixel (depths are not blended across edges). A camera whose field of view is
//! narrower than the model's is refused, as the runtime refuses it: nothing is padded.

use anyhow::{anyhow, bail, Result};
use dsn_dataset::Dataset;
use dsn_runtime::{CropResize, Frame, Intrinsics, PixelFormat, Pose, RuntimeError, ColorEncoding};

use crate::calib::InputSpec;

/// One frame on the model's grid.
#[derive(Clone, Debug)]
pub struct ViewFrame {
    /// Timestamp, seconds.
    pub timestamp_s: f64,
    /// RGB8 `[h, w, 3]` at the model's input size.
    pub rgb: Vec<u8>,
    /// True depth in mm `[h, w]` on the same grid, 0 where none; `None` without true depth (or
    /// when not asked for).
    pub depth_mm: Option<Vec<f32>>,
    /// The true camera-to-world pose (mm), when known.
    pub pose: Option<Pose>,
    /// No pose continuity with the previous frame (the sequence's first frame, a jump, a
    /// recording's reset): the state is reset before it and no motion is scored across it.
    pub cut: bool,
}

/// The mapping of one sequence onto the model's grid.
enum Mapping {
    Identity,
    Resize(CropResize),
}

fn mapping(ds: &Dataset, spec: InputSpec) -> Result<Mapping> {
    if (ds.width as usize, ds.height as usize) == (spec.width, spec.height) {
        return Ok(Mapping::Identity);
    }
    let Some([fx, fy, cx, cy]) = spec.intrinsics else {
        bail!("{}: {} x {} frames, the model needs {} x {} and states no intrinsics to map them onto", ds.dir.display(), ds.width, ds.height, spec.width, spec.height);
    };
    let k = ds.intrinsics;
    let camera = Intrinsics { fx: k.fx as f32, fy: k.fy as f32, cx: k.cx as f32, cy: k.cy as f32 };
    let model = Intrinsics { fx, fy, cx, cy };
    match CropResize::new(camera, ds.width, ds.height, model, spec.width as u32, spec.height as u32) {
        Ok(r) => Ok(Mapping::Resize(r)),
        Err(RuntimeError::CannotCover) => {
            let model_k = dsn_dataset::Intrinsics { fx: f64::from(fx), fy: f64::from(fy), cx: f64::from(cx), cy: f64::from(cy) };
            bail!(
                "{}: the camera sees {:.1} x {:.1} degrees, less than the model's {:.1} x {:.1}: refused (the model's view would reach outside the frame, and nothing is padded; pass the camera's true intrinsics if these are wrong)",
                ds.dir.display(),
                k.hfov_deg(ds.width),
                k.vfov_deg(ds.height),
                model_k.hfov_deg(spec.width as u32),
                model_k.vfov_deg(spec.height as u32)
            )
        }
        Err(e) => bail!("{}: cannot map the camera onto the model's intrinsics: {e:?}", ds.dir.display()),
    }
}

/// Every frame of `ds` on the model's grid; true depth only when `with_depth`. Errors name the
/// file at fault, or say why the camera cannot be mapped.
pub fn view_frames(ds: &Dataset, spec: InputSpec, with_depth: bool) -> Result<Vec<ViewFrame>> {
    let map = mapping(ds, spec)?;
    let mut out = Vec::with_capacity(ds.frames.len());
    for (i, f) in ds.frames.iter().enumerate() {
        let img = ds.load_rgb(i).map_err(|e| anyhow!("{e}"))?;
        let depth = if with_depth { ds.load_depth_mm(i).map_err(|e| anyhow!("{e}"))? } else { None };
        let (rgb, depth_mm) = match &map {
            Mapping::Identity => (img.rgb, depth),
            Mapping::Resize(r) => {
                let (w, h) = (img.width, img.height);
                let frame = Frame::new(PixelFormat::Rgb24, w, h, 3 * w as usize, &img.rgb).map_err(|e| anyhow!("{}: {e:?}", f.rgb.display()))?;
                let mut rgb = vec![0u8; spec.width * spec.height * 3];
                for (y, row) in rgb.chunks_exact_mut(3 * spec.width).enumerate() {
                    r.resize_row(&frame, ColorEncoding::FULL, y as u32, row).map_err(|e| anyhow!("{}: {e:?}", f.rgb.display()))?;
                }
                let depth_mm = depth.map(|d| {
                    let mut m = vec![0f32; spec.width * spec.height];
                    for v in 0..spec.height {
                        for u in 0..spec.width {
                            let (x, y) = r.source_of(u as f64, v as f64);
                            let (x, y) = (x.round(), y.round());
                            if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                                m[v * spec.width + u] = d[y as usize * w as usize + x as usize];
                            }
                        }
                    }
                    m
                });
                (rgb, depth_mm)
            }
        };
        out.push(ViewFrame { timestamp_s: f.timestamp_s, rgb, depth_mm, pose: f.pose.map(|p| Pose::from_f64(p.r, p.t_mm)), cut: f.reset_before || i == 0 });
    }
    Ok(out)
}
