//! Kernel tiers: which implementation of the int8 kernels (and of the float convs) runs, chosen
//! once by CPU feature.
//!
//! A tier is a table of plain function pointers ([`Int8Kernels`], and [`FloatKernels`] for the f32
//! and f16 convs). The scalar table holds the
//! references of [`super::int8`]; the other tiers overlay optimized twins that return the same bits
//! (docs/kernels.md). [`Tier::best`] picks the fastest tier the CPU runs; a caller can force any tier
//! the CPU supports ([`Int8Kernels::for_tier`], [`crate::Executor::set_tier`]); asking for one it does
//! not support is a [`TierUnavailable`] error, never undefined behaviour.
//!
//! Names (for a `DSN_TIER` environment variable on the std side): `scalar`, `portable`, `neondot`,
//! `avx2`, `avx512vnni`, `amx`.

use core::fmt;

use super::conv::{self, ConvGeometry, Source};
use super::int8::{self, ConvLayer, DisparityLayer, GateLayer, QSource};
use super::{f16, int8_tiles, ShapeError};

/// A kernel tier. Every tier exists on every target (so names parse everywhere); only
/// [`Tier::available`] ones can be selected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Tier {
    /// The scalar reference kernels (every target).
    Scalar,
    /// Every target: the shared int8 driver with a plain-integer micro-kernel (no SIMD, safe code),
    /// the fast tier of targets without a SIMD one (a Cortex-M). Float layers run the references.
    Portable,
    /// x86-64 AVX2: 16-bit multiply-adds (`vpmaddwd`) on sign-extended int8.
    Avx2,
    /// x86-64 AVX-512 (F, BW, VL, VBMI) with VNNI: `vpdpbusd` on offset activations.
    Avx512Vnni,
    /// x86-64 AMX-INT8 tiles (`tdpbssd`) for convs, transposed convs and ConvLSTM gate convs, on
    /// top of the AVX-512 VNNI tier (which runs everything else). Needs the Linux permission for
    /// the tile data state, which detection requests (`arch_prctl(ARCH_REQ_XCOMP_PERM)`); without
    /// it, or on another OS, the tier is not available.
    Amx,
    /// aarch64 NEON with the dot-product extension (`sdot`: i8 x i8, 4-way, i32) for the convs,
    /// the ConvLSTM gate convs and the disparity head. Detected statically (`dotprod` target
    /// feature) or, on Linux, from `ID_AA64ISAR0_EL1` (read with `mrs`, emulated by the kernel).
    NeonDot,
}

impl Tier {
    /// Every tier, slowest first within an architecture.
    pub const ALL: [Tier; 6] = [Tier::Scalar, Tier::Portable, Tier::NeonDot, Tier::Avx2, Tier::Avx512Vnni, Tier::Amx];

    /// The tier's name: `scalar`, `portable`, `neondot`, `avx2`, `avx512vnni` or `amx`.
    pub const fn name(self) -> &'static str {
        match self {
            Tier::Scalar => "scalar",
            Tier::Portable => "portable",
            Tier::Avx2 => "avx2",
            Tier::Avx512Vnni => "avx512vnni",
            Tier::Amx => "amx",
            Tier::NeonDot => "neondot",
        }
    }

    /// The tier of a name from [`Tier::name`] (ASCII case-insensitive, surrounding whitespace
    /// ignored); `None` for any other string.
    pub fn from_name(name: &str) -> Option<Tier> {
        let n = name.trim();
        Tier::ALL.into_iter().find(|t| t.name().eq_ignore_ascii_case(n))
    }

    /// Whether this CPU (and its operating system, for the wider registers' state) runs the tier.
    /// Detected with `cpuid` and `xgetbv` on x86-64 and from `ID_AA64ISAR0_EL1` on aarch64 Linux;
    /// only [`Tier::Scalar`] and [`Tier::Portable`] elsewhere.
    pub fn available(self) -> bool {
        match self {
            Tier::Scalar | Tier::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Tier::Avx2 => super::x86::cpu().avx2,
            #[cfg(target_arch = "x86_64")]
            Tier::Avx512Vnni => super::x86::cpu().avx512vnni,
            #[cfg(target_arch = "x86_64")]
            Tier::Amx => super::x86::cpu().amx,
            #[cfg(target_arch = "aarch64")]
            Tier::NeonDot => super::aarch64::cpu().dotprod,
            #[cfg(not(target_arch = "aarch64"))]
            Tier::NeonDot => false,
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest available tier.
    pub fn best() -> Tier {
        Tier::ALL.into_iter().rev().find(|t| t.available()).unwrap_or(Tier::Scalar)
    }
}

impl fmt::Display for Tier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A tier was requested that this CPU cannot run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TierUnavailable(pub Tier);

impl fmt::Display for TierUnavailable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "kernel tier {} is not available on this CPU", self.0)
    }
}

/// A band of output rows of an int8 conv or transposed conv: `out` is the band `[rows, Wo, Cout]`
/// starting at output row `y0`, `scratch` at least [`Int8Kernels::scratch_bytes`] bytes, 64-byte
/// aligned, whose contents on entry do not matter. The contract and bits of
/// [`int8::conv_rows`] (which is [`int8::conv2d_i8_rows`]); a scratch too short or misaligned is a
/// [`ShapeError`].
pub type ConvRows = fn(&ConvLayer<'_>, usize, &mut [i8], &mut [u8]) -> Result<(), ShapeError>;
/// A band of rows of an int8 ConvLSTM's gate conv (`gates` the band of `[H, W, 4C]`); the contract
/// and bits of [`int8::gate_rows`]; scratch as for [`ConvRows`].
pub type GateRows = fn(&GateLayer<'_>, usize, &mut [i16], &mut [u8]) -> Result<(), ShapeError>;
/// A band of rows of the int8 disparity head; the contract and bits of [`int8::disparity_rows`];
/// scratch as for [`ConvRows`].
pub type DisparityRows = fn(&DisparityLayer<'_>, usize, &mut [i16], &mut [u8]) -> Result<(), ShapeError>;
/// int8 concat with requantization: the signature of [`int8::concat_i8`] (no scratch).
pub type ConcatI8 = fn(QSource<'_>, QSource<'_>, usize, &[i32], i32, &mut [i8]) -> Result<(), ShapeError>;
/// int8 pose head: the signature of [`int8::pose_head_i8`] (no scratch).
pub type PoseHeadI8 = fn(QSource<'_>, usize, &[i8], &[i32], &mut [i16]) -> Result<(), ShapeError>;

/// The int8 kernels of one tier: one entry per op. Each entry has the contract (arguments, shape
/// checks, outputs, bits) of the scalar reference named in its type's doc; the convs take the
/// layer's packed weights as an `Option` in their layer argument and a scratch buffer of
/// [`Int8Kernels::scratch_bytes`] bytes instead of stack buffers.
#[derive(Clone, Copy)]
pub struct Int8Kernels {
    tier: Tier,
    scratch: usize,
    /// A band of a conv's or transposed conv's output rows.
    pub conv_rows: ConvRows,
    /// A band of a ConvLSTM's gate rows (the elementwise update, [`int8::lstm_finish`], is the same on
    /// every tier).
    pub gate_rows: GateRows,
    /// A band of the disparity head's rows.
    pub disparity_rows: DisparityRows,
    /// Concat ([`int8::concat_i8`]).
    pub concat: ConcatI8,
    /// Pose head ([`int8::pose_head_i8`]).
    pub pose_head: PoseHeadI8,
}

impl fmt::Debug for Int8Kernels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Int8Kernels").field("tier", &self.tier).field("scratch", &self.scratch).finish_non_exhaustive()
    }
}

/// Scratch bytes of one call of any entry of [`Tier::Portable`], [`Tier::Avx2`],
/// [`Tier::Avx512Vnni`] and [`Tier::NeonDot`]: the shared driver's buffers
/// ([`int8_tiles::DRIVER_SCRATCH`]).
pub const SIMD_SCRATCH_BYTES: usize = int8_tiles::DRIVER_SCRATCH;

/// The most scratch bytes one call of any tier compiled for this target needs: what
/// [`crate::Model::arena_len`] reserves per part: the shared driver's on targets without AMX.
pub const MAX_SCRATCH_BYTES: usize = {
    #[cfg(target_arch = "x86_64")]
    let n = super::x86::amx::SCRATCH_BYTES;
    #[cfg(target_arch = "aarch64")]
    let n = SIMD_SCRATCH_BYTES;
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    let n = SIMD_SCRATCH_BYTES;
    n
};

impl Int8Kernels {
    /// The scalar references (no scratch).
    pub const SCALAR: Int8Kernels = Int8Kernels {
        tier: Tier::Scalar,
        scratch: 0,
        conv_rows: int8::conv_rows,
        gate_rows: int8::gate_rows,
        disparity_rows: int8::disparity_rows,
        concat: int8::concat_i8,
        pose_head: int8::pose_head_i8,
    };

    /// The table of `tier`, or [`TierUnavailable`] when this CPU cannot run it. One line per tier:
    /// the shared drivers of `int8_tiles` instantiated with the tier's engine.
    pub fn for_tier(tier: Tier) -> Result<Int8Kernels, TierUnavailable> {
        if !tier.available() {
            return Err(TierUnavailable(tier));
        }
        #[cfg(target_arch = "x86_64")]
        use super::x86::{amx::AmxCpu, int8::{Avx2, Vnni}};
        #[cfg(target_arch = "aarch64")]
        use super::aarch64::int8::Dot;
        use super::portable::{concat_i8_table, Portable};
        use int8_tiles::{conv_rows, disparity_rows, gate_rows};
        Ok(match tier {
            Tier::Scalar => Self::SCALAR,
            Tier::Portable => Int8Kernels { tier, scratch: SIMD_SCRATCH_BYTES, conv_rows: conv_rows::<Portable>, gate_rows: gate_rows::<Portable>, disparity_rows: disparity_rows::<Portable>, concat: concat_i8_table, ..Self::SCALAR },
            #[cfg(target_arch = "x86_64")]
            Tier::Avx2 => Int8Kernels { tier, scratch: SIMD_SCRATCH_BYTES, conv_rows: conv_rows::<Avx2>, gate_rows: gate_rows::<Avx2>, disparity_rows: disparity_rows::<Avx2>, concat: concat_i8_table, ..Self::SCALAR },
            #[cfg(target_arch = "x86_64")]
            Tier::Avx512Vnni => Int8Kernels { tier, scratch: SIMD_SCRATCH_BYTES, conv_rows: conv_rows::<Vnni>, gate_rows: gate_rows::<Vnni>, disparity_rows: disparity_rows::<Vnni>, concat: concat_i8_table, ..Self::SCALAR },
            #[cfg(target_arch = "x86_64")]
            Tier::Amx => Int8Kernels { tier, scratch: super::x86::amx::SCRATCH_BYTES, conv_rows: conv_rows::<AmxCpu>, gate_rows: gate_rows::<AmxCpu>, disparity_rows: disparity_rows::<Vnni>, concat: concat_i8_table, ..Self::SCALAR },
            #[cfg(target_arch = "aarch64")]
            Tier::NeonDot => Int8Kernels { tier, scratch: SIMD_SCRATCH_BYTES, conv_rows: conv_rows::<Dot>, gate_rows: gate_rows::<Dot>, disparity_rows: disparity_rows::<Dot>, concat: concat_i8_table, ..Self::SCALAR },
            #[cfg(not(target_arch = "aarch64"))]
            Tier::NeonDot => return Err(TierUnavailable(tier)),
            #[cfg(not(target_arch = "x86_64"))]
            _ => return Err(TierUnavailable(tier)),
        })
    }

    /// The table of [`Tier::best`].
    pub fn best() -> Int8Kernels {
        Self::for_tier(Tier::best()).unwrap_or(Self::SCALAR)
    }

    /// The tier this table belongs to.
    pub fn tier(&self) -> Tier {
        self.tier
    }

    /// The scratch bytes one call of any entry of this table needs (0 for the scalar tier), at most
    /// [`MAX_SCRATCH_BYTES`].
    pub fn scratch_bytes(&self) -> usize {
        self.scratch
    }
}

/// Float conv with fused activation, output rows `y0 ..` (the `usize`) into `out`, a whole number
/// of output rows: the signature of [`conv::conv2d_rows`] for storage type `T`.
pub type Conv2dF<T> = fn(&[Source<'_, T>], &ConvGeometry, &[T], &[f32], usize, &mut [T]) -> Result<(), ShapeError>;
/// Float transposed conv, output rows `y0 ..`: the signature of [`conv::conv_transpose2d_rows`] for
/// storage type `T`.
pub type ConvTranspose2dF<T> = fn(Source<'_, T>, &ConvGeometry, &[T], &[f32], usize, &mut [T]) -> Result<(), ShapeError>;

/// The float (f32 and f16) convs of one tier. Every entry has the contract and the bits of
/// [`conv::conv2d_rows`] or [`conv::conv_transpose2d_rows`] (a band of output rows, so that a
/// layer can be split across threads). The AVX-512 tiers ([`Tier::Avx512Vnni`],
/// [`Tier::Amx`]) run the AVX-512 F + F16C kernels of `x86::float` when the CPU has F16C,
/// [`Tier::Avx2`] its AVX2 + F16C kernels when the CPU has F16C, the
/// [`Tier::NeonDot`] tier the NEON kernels of `aarch64::float`; every other tier runs the
/// references. The ConvLSTM gate conv goes through `conv2d`; the heads and
/// the elementwise layers always run the references.
#[derive(Clone, Copy)]
pub struct FloatKernels {
    tier: Tier,
    reference: bool,
    /// Conv over one or more sources, f32.
    pub conv2d_f32: Conv2dF<f32>,
    /// Conv over one or more sources, f16 storage.
    pub conv2d_f16: Conv2dF<f16>,
    /// Transposed conv, f32.
    pub conv_transpose2d_f32: ConvTranspose2dF<f32>,
    /// Transposed conv, f16 storage.
    pub conv_transpose2d_f16: ConvTranspose2dF<f16>,
}

impl fmt::Debug for FloatKernels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FloatKernels").field("tier", &self.tier).field("reference", &self.reference).finish_non_exhaustive()
    }
}

impl FloatKernels {
    /// The scalar references.
    pub const SCALAR: FloatKernels = FloatKernels {
        tier: Tier::Scalar,
        reference: true,
        conv2d_f32: conv::conv2d_rows::<f32>,
        conv2d_f16: conv::conv2d_rows::<f16>,
        conv_transpose2d_f32: conv::conv_transpose2d_rows::<f32>,
        conv_transpose2d_f16: conv::conv_transpose2d_rows::<f16>,
    };

    /// The table of `tier`, or [`TierUnavailable`] when this CPU cannot run it.
    pub fn for_tier(tier: Tier) -> Result<FloatKernels, TierUnavailable> {
        if !tier.available() {
            return Err(TierUnavailable(tier));
        }
        Ok(match tier {
            #[cfg(target_arch = "x86_64")]
            Tier::Avx512Vnni | Tier::Amx if super::x86::cpu().avx512_f16c => FloatKernels {
                tier,
                reference: false,
                conv2d_f32: super::x86::float::conv2d_f32_avx512,
                conv2d_f16: super::x86::float::conv2d_f16_avx512,
                conv_transpose2d_f32: super::x86::float::conv_transpose2d_f32_avx512,
                conv_transpose2d_f16: super::x86::float::conv_transpose2d_f16_avx512,
            },
            #[cfg(target_arch = "x86_64")]
            Tier::Avx2 if super::x86::cpu().avx2_f16c => FloatKernels {
                tier,
                reference: false,
                conv2d_f32: super::x86::float::conv2d_f32_avx2,
                conv2d_f16: super::x86::float::conv2d_f16_avx2,
                conv_transpose2d_f32: super::x86::float::conv_transpose2d_f32_avx2,
                conv_transpose2d_f16: super::x86::float::conv_transpose2d_f16_avx2,
            },
            #[cfg(target_arch = "aarch64")]
            Tier::NeonDot => FloatKernels {
                tier,
                reference: false,
                conv2d_f32: super::aarch64::float::conv2d_f32_neon,
                conv2d_f16: super::aarch64::float::conv2d_f16_neon,
                conv_transpose2d_f32: super::aarch64::float::conv_transpose2d_f32_neon,
                conv_transpose2d_f16: super::aarch64::float::conv_transpose2d_f16_neon,
            },
            _ => FloatKernels { tier, ..Self::SCALAR },
        })
    }

    /// The table of [`Tier::best`].
    pub fn best() -> FloatKernels {
        Self::for_tier(Tier::best()).unwrap_or(Self::SCALAR)
    }

    /// The tier this table belongs to.
    pub fn tier(&self) -> Tier {
        self.tier
    }

    /// Whether the convs here are the references (the tier has no float kernels of its own).
    pub fn is_reference(&self) -> bool {
        self.reference
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in Tier::ALL {
            assert_eq!(Tier::from_name(t.name()), Some(t));
        }
        assert_eq!(Tier::from_name(" AVX512VNNI "), Some(Tier::Avx512Vnni));
        assert_eq!(Tier::from_name("amx"), Some(Tier::Amx));
        assert_eq!(Tier::from_name("neon"), None);
        assert!(Tier::Scalar.available());
        assert!(Tier::best().available());
    }

    #[test]
    fn unavailable_is_an_error() {
        for t in Tier::ALL {
            match Int8Kernels::for_tier(t) {
                Ok(k) => assert!(t.available() && k.tier() == t),
                Err(e) => assert!(!t.available() && e == TierUnavailable(t)),
            }
            match FloatKernels::for_tier(t) {
                Ok(k) => assert!(t.available() && k.tier() == t),
                Err(e) => assert!(!t.available() && e == TierUnavailable(t)),
            }
        }
    }
}
