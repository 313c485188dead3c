//! The graph executor: runs a validated [`Model`] one time step at a time over a caller-provided
//! arena, keeping the ConvLSTM state in the arena's persistent region between steps.
//!
//! Arena layout: `[persistent | pad to 64 | scratch | pad to 64 | kernel scratch per part]`: the
//! tensors' sizes from the blob ([`Model::tensor_arena_len`]), then one kernel scratch of
//! [`MAX_SCRATCH_BYTES`] for each part of a layer that may run at once ([`Model::arena_len`] for
//! one part, [`Model::arena_len_for`] for more). The kernels use nothing large on the stack.

use crate::arena::split_many;
use crate::blob::Model;
use crate::error::ExecError;
use crate::kernels::int8::{self, ConvLayer, DisparityLayer, GateLayer, QSource};
use crate::kernels::tier::{FloatKernels, Int8Kernels, Tier, TierUnavailable, MAX_SCRATCH_BYTES};
use crate::kernels::{activation, concat, conv, f16, heads, lstm, FloatElem, ShapeError};
use crate::layer::{LayerDesc, Op, Precision, NO_TENSOR};
use crate::parallel::{for_bands, BandFn, Parallel, Sequential, MAX_PARTS, MIN_BAND_PIXELS, MIN_BAND_PIXELS_FLOAT, MIN_BAND_PIXELS_PACKED};
use crate::tensor::{DType, Region, TensorDesc, TensorView};

/// Runs a model. Holds the model (a cheap copy) and borrows the arena for its lifetime.
///
/// int8 layers and the float convs run on the kernel tier chosen at [`Executor::new`] ([`Tier::best`]: the fastest this
/// CPU runs); [`Executor::set_tier`] forces another. Every tier returns the same bits.
pub struct Executor<'m, 'a> {
    model: Model<'m>,
    arena: &'a mut [u8],
    cell_saturations: u64,
    int8: Int8Kernels,
    float: FloatKernels,
}

impl From<ShapeError> for ExecError {
    fn from(_: ShapeError) -> Self {
        ExecError::Internal("kernel shape check failed")
    }
}

/// The convolution geometry of a layer record between its input and output sizes.
fn layer_geometry(l: &LayerDesc, in_hw: (usize, usize), out_hw: (usize, usize), cout: usize) -> conv::ConvGeometry {
    conv::ConvGeometry { in_hw, out_hw, kernel: l.kernel as usize, stride: l.stride as usize, pad: l.pad as usize, cout, act: l.act }
}

fn cast<T: bytemuck::Pod>(bytes: &[u8]) -> Result<&[T], ExecError> {
    bytemuck::try_cast_slice(bytes).map_err(|_| ExecError::Internal("misaligned tensor"))
}

fn cast_mut<T: bytemuck::Pod>(bytes: &mut [u8]) -> Result<&mut [T], ExecError> {
    bytemuck::try_cast_slice_mut(bytes).map_err(|_| ExecError::Internal("misaligned tensor"))
}

fn f32s(bytes: &[u8]) -> Result<&[f32], ExecError> {
    cast(bytes)
}

fn f32s_mut(bytes: &mut [u8]) -> Result<&mut [f32], ExecError> {
    cast_mut(bytes)
}

impl<'m, 'a> Executor<'m, 'a> {
    /// Binds `model` to `arena` (at least [`Model::arena_len`] bytes, 64-byte aligned) and resets the
    /// state to zero.
    pub fn new(model: &Model<'m>, arena: &'a mut [u8]) -> Result<Self, ExecError> {
        let needed = model.arena_len();
        if arena.len() < needed {
            return Err(ExecError::ArenaTooSmall { needed, given: arena.len() });
        }
        if !(arena.as_ptr() as usize).is_multiple_of(64) {
            return Err(ExecError::ArenaMisaligned);
        }
        // Up to one kernel scratch per part: more would never be used.
        let used = arena.len().min(model.arena_len_for(MAX_PARTS));
        let arena = &mut arena[..used];
        let mut exec = Executor { model: *model, arena, cell_saturations: 0, int8: Int8Kernels::best(), float: FloatKernels::best() };
        exec.reset_state();
        Ok(exec)
    }

    /// The model this executor runs.
    pub fn model(&self) -> &Model<'m> {
        &self.model
    }

    /// The kernel tier int8 layers and the float convs run on.
    pub fn tier(&self) -> Tier {
        self.int8.tier()
    }

    /// Makes int8 layers and the float convs run on `tier` from the next [`Self::run`] on
    /// ([`Tier::Scalar`]: every layer on the references). A tier this CPU cannot run is
    /// refused with [`TierUnavailable`] and the current tier is kept. Outputs do not depend on the tier.
    pub fn set_tier(&mut self, tier: Tier) -> Result<(), TierUnavailable> {
        let (int8, float) = (Int8Kernels::for_tier(tier)?, FloatKernels::for_tier(tier)?);
        self.int8 = int8;
        self.float = float;
        Ok(())
    }

    /// Byte range `(start, len)` of an arena tensor inside the arena.
    fn range(&self, t: &TensorDesc) -> Result<(usize, usize), ExecError> {
        let base = match t.region {
            Region::Persistent => 0,
            Region::Scratch => self.model.scratch_base(),
            Region::Weights => return Err(ExecError::Internal("weight tensor used as activation")),
        };
        Ok((base + t.offset as usize, t.len as usize))
    }

    fn desc(&self, t: u16) -> Result<TensorDesc, ExecError> {
        self.model.tensor(t as usize).map_err(|_| ExecError::NoSuchTensor(t as usize))
    }

    /// Sets every state tensor to the encoding of 0.0 (the start of a sequence).
    pub fn reset_state(&mut self) {
        let p = self.model.persistent_len();
        self.arena[..p].fill(0);
    }

    /// Bytes of one state snapshot (the persistent region).
    pub fn state_len(&self) -> usize {
        self.model.persistent_len()
    }

    /// Copies the state into `out` (exactly [`Self::state_len`] bytes).
    pub fn snapshot_state(&self, out: &mut [u8]) -> Result<(), ExecError> {
        let n = self.state_len();
        if out.len() != n {
            return Err(ExecError::SnapshotSize { needed: n, given: out.len() });
        }
        out.copy_from_slice(&self.arena[..n]);
        Ok(())
    }

    /// Replaces the state with a snapshot taken by [`Self::snapshot_state`] of the same model.
    pub fn restore_state(&mut self, snapshot: &[u8]) -> Result<(), ExecError> {
        let n = self.state_len();
        if snapshot.len() != n {
            return Err(ExecError::SnapshotSize { needed: n, given: snapshot.len() });
        }
        self.arena[..n].copy_from_slice(snapshot);
        Ok(())
    }

    /// A view of any arena tensor (activations or state) as the last step left it.
    pub fn tensor(&self, index: usize) -> Result<TensorView<'_>, ExecError> {
        let t = self.model.tensor(index).map_err(|_| ExecError::NoSuchTensor(index))?;
        let (start, len) = self.range(&t)?;
        let bytes = self.arena.get(start..start + len).ok_or(ExecError::Internal("tensor outside arena"))?;
        let (scale, zero_point) = (t.scale, t.zero_point);
        match t.dtype {
            DType::F32 => Ok(TensorView::F32(f32s(bytes)?)),
            DType::F16 => Ok(TensorView::F16(cast(bytes)?)),
            DType::I8 => Ok(TensorView::I8 { data: cast(bytes)?, scale, zero_point }),
            DType::I16 => Ok(TensorView::I16 { data: cast(bytes)?, scale, zero_point }),
            DType::I32 => Err(ExecError::Internal("i32 arena tensor")),
        }
    }

    /// The raw little-endian bytes of any arena tensor (activations or state) as the last step left
    /// them, in its stored dtype: what the bit-exact suites compare.
    pub fn tensor_bytes(&self, index: usize) -> Result<&[u8], ExecError> {
        let t = self.model.tensor(index).map_err(|_| ExecError::NoSuchTensor(index))?;
        let (start, len) = self.range(&t)?;
        self.arena.get(start..start + len).ok_or(ExecError::Internal("tensor outside arena"))
    }

    fn tensor_f32_mut(&mut self, index: usize) -> Result<&mut [f32], ExecError> {
        let t = self.model.tensor(index).map_err(|_| ExecError::NoSuchTensor(index))?;
        if t.dtype != DType::F32 {
            return Err(ExecError::BadInput { why: "tensor is not f32" });
        }
        let (start, len) = self.range(&t)?;
        let bytes = self.arena.get_mut(start..start + len).ok_or(ExecError::Internal("tensor outside arena"))?;
        f32s_mut(bytes)
    }

    /// State tensor `k` (h0, c0, h1, c1, ... in table order), `[H, W, C]`.
    pub fn state_tensor(&self, k: usize) -> Result<TensorView<'_>, ExecError> {
        let i = self.model.state_tensor(k).ok_or(ExecError::NoSuchTensor(k))?;
        self.tensor(i)
    }

    /// Mutable f32 elements of state tensor `k`, `[H, W, C]` (for tests and state import).
    pub fn state_f32_mut(&mut self, k: usize) -> Result<&mut [f32], ExecError> {
        let i = self.model.state_tensor(k).ok_or(ExecError::NoSuchTensor(k))?;
        self.tensor_f32_mut(i)
    }

    /// The f32 input tensor `[H, W, 3]`, RGB in [0, 1], for callers that already have float pixels.
    pub fn input_f32_mut(&mut self) -> Result<&mut [f32], ExecError> {
        self.tensor_f32_mut(self.model.meta().input_tensor as usize)
    }

    /// Writes input row `y` from `W` RGB8 pixels (`rgb8.len() == 3 * W`), converting to the input
    /// tensor's dtype: f32 `v as f32 / 255.0`; f16 that f32 quotient rounded to f16 (nearest, ties to
    /// even).
    pub fn write_input_row(&mut self, y: usize, rgb8: &[u8]) -> Result<(), ExecError> {
        let meta = *self.model.meta();
        let (h, w) = (meta.input_height as usize, meta.input_width as usize);
        if y >= h {
            return Err(ExecError::BadInput { why: "row index past the input height" });
        }
        if rgb8.len() != 3 * w {
            return Err(ExecError::BadInput { why: "row length is not 3 * input width" });
        }
        let t = self.desc(meta.input_tensor)?;
        let (start, len) = self.range(&t)?;
        let bytes = self.arena.get_mut(start..start + len).ok_or(ExecError::Internal("tensor outside arena"))?;
        match t.dtype {
            DType::F32 => {
                let input = f32s_mut(bytes)?;
                for (o, &v) in input[y * 3 * w..(y + 1) * 3 * w].iter_mut().zip(rgb8) {
                    *o = v as f32 / 255.0;
                }
            }
            DType::F16 => {
                let input: &mut [f16] = cast_mut(bytes)?;
                for (o, &v) in input[y * 3 * w..(y + 1) * 3 * w].iter_mut().zip(rgb8) {
                    *o = f16::from_f32(v as f32 / 255.0);
                }
            }
            DType::I8 => {
                // docs/numerics.md 4.1: q = sat8(zp + floor(v * (1 / (255 * scale)) + 0.5)), in f32.
                let inv = 1.0f32 / (255.0f32 * t.scale);
                let zp = t.zero_point as i64;
                let input: &mut [i8] = cast_mut(bytes)?;
                for (o, &v) in input[y * 3 * w..(y + 1) * 3 * w].iter_mut().zip(rgb8) {
                    let r = v as f32 * inv + 0.5; // >= 0, so truncation is floor
                    *o = int8::sat8(zp + r as i64);
                }
            }
            _ => return Err(ExecError::BadInput { why: "input dtype without an RGB8 conversion" }),
        }
        Ok(())
    }

    /// The disparity of the last step, `[H, W]`, 1/mm (depth_mm = 1 / disparity).
    pub fn disparity(&self) -> Result<TensorView<'_>, ExecError> {
        self.tensor(self.model.meta().disparity_tensor as usize)
    }

    /// The camera motion of the last step: rx, ry, rz (rad, R = Rz * Ry * Rx) and tx, ty, tz (mm), the
    /// pose of the current camera in the previous camera's frame.
    pub fn pose(&self) -> Result<[f32; 6], ExecError> {
        let v = self.tensor(self.model.meta().pose_tensor as usize)?;
        let mut out = [0f32; 6];
        for (k, o) in out.iter_mut().enumerate() {
            *o = v.get(k).ok_or(ExecError::Internal("pose tensor"))?;
        }
        Ok(out)
    }

    /// Cell-state elements the int8 ConvLSTM cells saturated to int16 since the executor was made
    /// (docs/numerics.md 4.6); 0 for float models.
    pub fn cell_saturations(&self) -> u64 {
        self.cell_saturations
    }

    /// Runs one time step: reads the input tensor and the state, writes every activation, the outputs
    /// and the new state.
    pub fn run(&mut self) -> Result<(), ExecError> {
        self.run_with(&Sequential)
    }

    /// [`Self::run`] with the convolutions (int8 and float: convs, transposed convs, the ConvLSTM
    /// gate convs and updates, the disparity head) split into bands of output rows that `par` runs
    /// (possibly on several threads). The outputs and the state are the same bits for any
    /// [`Parallel`]; concats, standalone activations and the pose head run on the calling thread.
    pub fn run_with(&mut self, par: &dyn Parallel) -> Result<(), ExecError> {
        self.run_observed(par, &mut |_| {})
    }

    /// [`Self::run_with`], calling `after_layer(i)` on the calling thread as soon as layer `i` has
    /// finished (in layer order), for per-layer timing on the std side. The outputs are the same
    /// bits as [`Self::run_with`].
    pub fn run_observed(&mut self, par: &dyn Parallel, after_layer: &mut dyn FnMut(usize)) -> Result<(), ExecError> {
        for i in 0..self.model.layer_count() {
            let l = self.model.layer(i).map_err(|_| ExecError::Internal("layer record"))?;
            match l.precision {
                Precision::F32 => self.run_float::<f32>(&l, par)?,
                Precision::F16 => self.run_float::<f16>(&l, par)?,
                Precision::I8 => self.run_int8(i, &l, par)?,
            }
            after_layer(i);
        }
        Ok(())
    }

    /// A float layer's weights (`T`) and bias (always f32).
    fn weights<T: FloatElem>(&self, l: &LayerDesc) -> Result<(&'m [T], &'m [f32]), ExecError> {
        let w = self.desc(l.weight)?;
        let b = self.desc(l.bias)?;
        let model = self.model;
        let wb = model.weight_bytes(&w).ok_or(ExecError::Internal("weights"))?;
        Ok((cast(wb)?, model.weight_f32(&b).ok_or(ExecError::Internal("bias"))?))
    }

    /// Runs one layer of a float precision whose arena tensors are all stored as `T` (the validator
    /// guarantees it).
    /// The convs, the ConvLSTM (gate conv, then its elementwise update) and the disparity head are
    /// split into bands of output rows run through `par`, as the int8 layers; each band writes only
    /// its own rows, so the bits do not depend on the split.
    fn run_float<T: FloatElem>(&mut self, l: &LayerDesc, par: &dyn Parallel) -> Result<(), ExecError> {
        let fk = self.float;
        let x = self.desc(l.inputs[0])?;
        let (h, w, cin) = x.hwc();
        match l.op {
            Op::Conv | Op::ConvTranspose | Op::DisparityHead | Op::PoseHead => {
                let y = self.desc(l.outputs[0])?;
                let (ho, wo, cout) = y.hwc();
                let (wt, bias) = self.weights::<T>(l)?;
                let meta = *self.model.meta();
                let ranges = [self.range(&x)?, self.range(&y)?];
                let [xb, yb] = split_many(self.arena, ranges)?;
                let (xs, ys) = (cast::<T>(xb)?, cast_mut::<T>(yb)?);
                let g = layer_geometry(l, (h, w), (ho, wo), cout);
                let src = conv::Source { data: xs, channels: cin };
                if ys.len() != ho * wo * cout {
                    return Err(ExecError::Internal("float output size"));
                }
                let (conv2d, conv_t) = (T::conv2d_of(&fk), T::conv_transpose2d_of(&fk));
                let srcs = [src];
                let band = |f: &BandFn<'_, T, 1, Result<(), ShapeError>>, ys: &mut [T]| {
                    for_bands(par, ho, wo, MIN_BAND_PIXELS_FLOAT, [wo * cout], [ys], &mut [], 0, f, Ok(()), Result::and)
                };
                match l.op {
                    Op::Conv => band(&|y0, [b], _| conv2d(&srcs, &g, wt, bias, y0, b), ys)?,
                    Op::ConvTranspose => band(&|y0, [b], _| conv_t(src, &g, wt, bias, y0, b), ys)?,
                    Op::DisparityHead => {
                        let (k, a, b0) = (g.kernel, meta.disp_a, meta.disp_b);
                        band(&|y0, [b], _| heads::disparity_head(xs, cin, (h, w), k, wt, bias, a, b0, y0, b), ys)?
                    }
                    _ => heads::pose_head(xs, cin, h * w, wt, bias, &meta.pose_scale, ys)?,
                }
            }
            Op::Concat => {
                let b = self.desc(l.inputs[1])?;
                let y = self.desc(l.outputs[0])?;
                let ranges = [self.range(&x)?, self.range(&b)?, self.range(&y)?];
                let [ab, bb, yb] = split_many(self.arena, ranges)?;
                concat::concat(cast::<T>(ab)?, cin, cast::<T>(bb)?, b.dims[2] as usize, h * w, cast_mut::<T>(yb)?)?;
            }
            Op::Activation => {
                let y = self.desc(l.outputs[0])?;
                let ranges = [self.range(&x)?, self.range(&y)?];
                let [xb, yb] = split_many(self.arena, ranges)?;
                activation::activation(l.act, cast::<T>(xb)?, cast_mut::<T>(yb)?)?;
            }
            Op::ConvLstm => {
                let hs = self.desc(l.inputs[1])?;
                let cs = self.desc(l.inputs[2])?;
                let gates = self.desc(l.inputs[3])?;
                let (wt, bias) = self.weights::<T>(l)?;
                let ranges = [self.range(&x)?, self.range(&hs)?, self.range(&cs)?, self.range(&gates)?];
                let [xb, hb, cb, gb] = split_many(self.arena, ranges)?;
                let (xs, hm, cm, gm) = (cast::<T>(xb)?, cast_mut::<T>(hb)?, cast_mut::<T>(cb)?, cast_mut::<T>(gb)?);
                let ch = hs.dims[2] as usize;
                let px = h * w;
                if ch == 0 || hm.len() != px * ch || cm.len() != hm.len() || gm.len() != 4 * hm.len() {
                    return Err(ExecError::Internal("ConvLSTM sizes"));
                }
                // The gate conv in bands (every band reads all of h), then the update in bands.
                let g = lstm::gate_geometry((h, w), l.kernel as usize, ch);
                let conv2d = T::conv2d_of(&fk);
                let srcs = [conv::Source { data: xs, channels: cin }, conv::Source { data: &*hm, channels: ch }];
                let f = |y0: usize, [b]: [&mut [T]; 1], _: &mut [u8]| conv2d(&srcs, &g, wt, bias, y0, b);
                for_bands(par, h, w, MIN_BAND_PIXELS_FLOAT, [w * 4 * ch], [&mut *gm], &mut [], 0, &f, Ok(()), Result::and)?;
                let u = |_: usize, [gb, hb, cb]: [&mut [T]; 3], _: &mut [u8]| lstm::lstm_update(gb, hb, cb, ch);
                for_bands(par, h, w, MIN_BAND_PIXELS_FLOAT, [w * 4 * ch, w * ch, w * ch], [gm, hm, cm], &mut [], 0, &u, Ok(()), Result::and)?;
            }
        }
        Ok(())
    }

    /// Runs one int8 layer (docs/numerics.md section 4); the validator guarantees the dtypes. Each
    /// band of a conv gets its own kernel scratch from the arena's tail.
    fn run_int8(&mut self, index: usize, l: &LayerDesc, par: &dyn Parallel) -> Result<(), ExecError> {
        let kern = self.int8;
        let x = self.desc(l.inputs[0])?;
        let (h, w, cin) = x.hwc();
        let model = self.model;
        let table = |t: u16| -> Result<&'m [i32], ExecError> {
            let d = model.tensor(t as usize).map_err(|_| ExecError::NoSuchTensor(t as usize))?;
            cast(model.weight_bytes(&d).ok_or(ExecError::Internal("parameter table"))?)
        };
        let weights = |t: u16| -> Result<&'m [i8], ExecError> {
            let d = model.tensor(t as usize).map_err(|_| ExecError::NoSuchTensor(t as usize))?;
            cast(model.weight_bytes(&d).ok_or(ExecError::Internal("weights"))?)
        };
        let packed = if l.packed != NO_TENSOR { Some(weights(l.packed)?) } else { None };
        let min_band = if packed.is_some() { MIN_BAND_PIXELS_PACKED } else { MIN_BAND_PIXELS };
        let slot = MAX_SCRATCH_BYTES;
        let kbase = model.kernel_scratch_base().min(self.arena.len());
        match l.op {
            Op::Conv | Op::ConvTranspose | Op::DisparityHead | Op::PoseHead => {
                let y = self.desc(l.outputs[0])?;
                let (ho, wo, cout) = y.hwc();
                let (wt, params) = (weights(l.weight)?, table(l.bias)?);
                let ranges = [self.range(&x)?, self.range(&y)?];
                let (tensors, scratch) = self.arena.split_at_mut(kbase);
                let [xb, yb] = split_many(tensors, ranges)?;
                let src = QSource { data: cast::<i8>(xb)?, channels: cin, zero_point: x.zero_point };
                let g = layer_geometry(l, (h, w), (ho, wo), cout);
                match l.op {
                    Op::Conv | Op::ConvTranspose => {
                        let out = cast_mut::<i8>(yb)?;
                        if out.len() != ho * wo * cout {
                            return Err(ExecError::Internal("conv output size"));
                        }
                        let layer = ConvLayer { src, geometry: g, transposed: l.op == Op::ConvTranspose, weights: wt, packed, params, zp_out: y.zero_point };
                        let f = |y0: usize, [band]: [&mut [i8]; 1], s: &mut [u8]| (kern.conv_rows)(&layer, y0, band, s);
                        for_bands(par, ho, wo, min_band, [wo * cout], [out], scratch, slot, &f, Ok(()), Result::and)?
                    }
                    Op::DisparityHead => {
                        let out = cast_mut::<i16>(yb)?;
                        if out.len() != h * w {
                            return Err(ExecError::Internal("disparity size"));
                        }
                        let layer = DisparityLayer { x: src, hw: (h, w), kernel: g.kernel, weights: wt, params };
                        let f = |y0: usize, [band]: [&mut [i16]; 1], s: &mut [u8]| (kern.disparity_rows)(&layer, y0, band, s);
                        for_bands(par, h, w, MIN_BAND_PIXELS, [w], [out], scratch, slot, &f, Ok(()), Result::and)?
                    }
                    _ => (kern.pose_head)(src, h * w, wt, params, cast_mut::<i16>(yb)?)?,
                }
            }
            Op::Concat => {
                let b = self.desc(l.inputs[1])?;
                let y = self.desc(l.outputs[0])?;
                let params = table(l.bias)?;
                let ranges = [self.range(&x)?, self.range(&b)?, self.range(&y)?];
                // The concat needs no kernel scratch; its bands still take a slot each, so that an
                // arena with one part's scratch runs every layer in one part, as documented.
                let (tensors, scratch) = self.arena.split_at_mut(kbase);
                let [ab, bb, yb] = split_many(tensors, ranges)?;
                let (a_data, b_data, out) = (cast::<i8>(ab)?, cast::<i8>(bb)?, cast_mut::<i8>(yb)?);
                let (ca, cb) = (cin, b.dims[2] as usize);
                if a_data.len() != h * w * ca || b_data.len() != h * w * cb || out.len() != h * w * (ca + cb) {
                    return Err(ExecError::Internal("concat sizes"));
                }
                // In bands of rows: each band reads its own pixels of both inputs and writes them.
                let f = |y0: usize, [band]: [&mut [i8]; 1], _: &mut [u8]| -> Result<(), ShapeError> {
                    let (p0, n) = (y0 * w, band.len().checked_div(ca + cb).ok_or(ShapeError)?);
                    let pa = a_data.get(p0 * ca..(p0 + n) * ca).ok_or(ShapeError)?;
                    let pb = b_data.get(p0 * cb..(p0 + n) * cb).ok_or(ShapeError)?;
                    (kern.concat)(
                        QSource { data: pa, channels: ca, zero_point: x.zero_point },
                        QSource { data: pb, channels: cb, zero_point: b.zero_point },
                        n,
                        params,
                        y.zero_point,
                        band,
                    )
                };
                for_bands(par, h, w, MIN_BAND_PIXELS, [w * (ca + cb)], [out], scratch, slot, &f, Ok(()), Result::and)?;
            }
            Op::ConvLstm => {
                let hs = self.desc(l.inputs[1])?;
                let cs = self.desc(l.inputs[2])?;
                let gates = self.desc(l.inputs[3])?;
                let (wt, params) = (weights(l.weight)?, table(l.bias)?);
                let ranges = [self.range(&x)?, self.range(&hs)?, self.range(&cs)?, self.range(&gates)?];
                let (tensors, scratch) = self.arena.split_at_mut(kbase);
                let [xb, hb, cb, gb] = split_many(tensors, ranges)?;
                let xsrc = QSource { data: cast::<i8>(xb)?, channels: cin, zero_point: x.zero_point };
                let (hm, cm, gm) = (cast_mut::<i8>(&mut *hb)?, cast_mut::<i16>(&mut *cb)?, cast_mut::<i16>(&mut *gb)?);
                let (ch, kernel) = (hs.dims[2] as usize, l.kernel as usize);
                // The gate conv in bands (it reads all of h), then the elementwise update in bands.
                let px = h * w;
                if ch == 0 || hm.len() != px * ch || cm.len() != hm.len() || gm.len() != 4 * hm.len() || params.len() != (4 * ch + 1) * int8::LSTM_PARAMS {
                    return Err(ExecError::Internal("ConvLSTM sizes"));
                }
                let layer = GateLayer { x: xsrc, h: QSource { data: &*hm, channels: ch, zero_point: hs.zero_point }, hw: (h, w), kernel, weights: wt, packed, params };
                let f = |y0: usize, [band]: [&mut [i16]; 1], s: &mut [u8]| (kern.gate_rows)(&layer, y0, band, s);
                for_bands(par, h, w, min_band, [w * 4 * ch], [&mut *gm], &mut *scratch, slot, &f, Ok(()), Result::and)?;
                // The elementwise update in bands of rows too: every pixel is independent.
                let zp_h = hs.zero_point;
                // The bands cut the tensors' bytes (the gates and the cell are int16, h int8).
                let u = |_: usize, [gb, hb, cb]: [&mut [u8]; 3], _: &mut [u8]| -> Result<int8::LstmStats, ShapeError> {
                    let (g, c) = (bytemuck::try_cast_slice(gb).map_err(|_| ShapeError)?, bytemuck::try_cast_slice_mut(cb).map_err(|_| ShapeError)?);
                    int8::lstm_finish(g, bytemuck::cast_slice_mut(hb), zp_h, c, ch, params)
                };
                let merge = |a: Result<int8::LstmStats, ShapeError>, b: Result<int8::LstmStats, ShapeError>| {
                    Ok(int8::LstmStats { cell_saturations: a?.cell_saturations + b?.cell_saturations })
                };
                let stats = for_bands(par, h, w, MIN_BAND_PIXELS, [2 * w * 4 * ch, w * ch, 2 * w * ch], [gb, hb, cb], &mut *scratch, slot, &u, Ok(int8::LstmStats::default()), merge)?;
                self.cell_saturations += stats.cell_saturations as u64;
            }
            Op::Activation => return Err(ExecError::Unsupported { layer: index, why: "no standalone activation at int8" }),
        }
        Ok(())
    }
}
