//! When to reset the ConvLSTM state: at start, on dropped frames, on a scene cut, on request.
//!
//! The policy is split into a pure [`StatePolicy::decide`] and a [`StatePolicy::commit`], so that a
//! frame rejected after the decision (bad bytes, a core error) leaves the policy as it was.

use crate::color::luma;
use crate::error::RuntimeError;

/// Thumbnail width in cells.
pub const THUMB_W: usize = 32;
/// Thumbnail height in cells.
pub const THUMB_H: usize = 24;

/// A `THUMB_H x THUMB_W` luma image (8 bits, BT.601 weights), each cell the rounded mean of the
/// model-input pixels it covers. Cheap to compare frame to frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Thumbnail {
    /// Cells, row-major `[THUMB_H, THUMB_W]`, luma in [0, 255].
    pub cells: [u8; THUMB_W * THUMB_H],
}

impl Default for Thumbnail {
    fn default() -> Self {
        Thumbnail {
            cells: [0; THUMB_W * THUMB_H],
        }
    }
}

impl Thumbnail {
    /// Box-averages an RGB8 image, layout `[height, width, 3]` with rows `3 * width` bytes apart,
    /// into cells. Cell (i, j) covers columns `[j*W/32, (j+1)*W/32)` and rows `[i*H/24, (i+1)*H/24)`.
    ///
    /// Errors: [`RuntimeError::UnsupportedModel`] if the image is smaller than the grid,
    /// [`RuntimeError::BufferTooShort`] if `rgb` is shorter than `3 * width * height`.
    pub fn from_rgb(rgb: &[u8], width: usize, height: usize) -> Result<Self, RuntimeError> {
        if width < THUMB_W || height < THUMB_H {
            return Err(RuntimeError::UnsupportedModel);
        }
        let need = 3 * width * height;
        if rgb.len() < need {
            return Err(RuntimeError::BufferTooShort {
                needed: need,
                got: rgb.len(),
            });
        }
        let mut t = Thumbnail::default();
        for ci in 0..THUMB_H {
            let (y0, y1) = (ci * height / THUMB_H, (ci + 1) * height / THUMB_H);
            for cj in 0..THUMB_W {
                let (x0, x1) = (cj * width / THUMB_W, (cj + 1) * width / THUMB_W);
                let mut sum = 0u32;
                for y in y0..y1 {
                    let row = &rgb[3 * width * y..3 * width * (y + 1)];
                    for px in row[3 * x0..3 * x1].chunks_exact(3) {
                        sum += u32::from(luma([px[0], px[1], px[2]]));
                    }
                }
                let n = ((y1 - y0) * (x1 - x0)) as u32;
                t.cells[ci * THUMB_W + cj] = ((sum + n / 2) / n) as u8;
            }
        }
        Ok(t)
    }

    /// Scene-change score against `other`, unitless: the mean absolute difference of the two
    /// thumbnails after each has its own mean removed, divided by their mean absolute deviation
    /// (the average of the two, floored at [`SCORE_FLOOR`] luma levels so that flat, noisy frames
    /// do not score high).
    ///
    /// 0 for the same image and for a pure brightness change; about 1.4 for two unrelated scenes of
    /// similar contrast (for independent zero-mean values E|a - b| is sqrt(2) E|a|); 2 for an
    /// inverted image.
    pub fn change_score(&self, other: &Thumbnail) -> f32 {
        let n = (THUMB_W * THUMB_H) as i64;
        let sa: i64 = self.cells.iter().map(|&v| i64::from(v)).sum();
        let sb: i64 = other.cells.iter().map(|&v| i64::from(v)).sum();
        // Work in units of 1/n luma level so everything stays integer.
        let (mut diff, mut dev_a, mut dev_b) = (0i64, 0i64, 0i64);
        for (&a, &b) in self.cells.iter().zip(other.cells.iter()) {
            let da = i64::from(a) * n - sa;
            let db = i64::from(b) * n - sb;
            diff += (da - db).abs();
            dev_a += da.abs();
            dev_b += db.abs();
        }
        let nn = (n * n) as f64;
        let dev = (0.5 * (dev_a + dev_b) as f64 / nn).max(f64::from(SCORE_FLOOR));
        (diff as f64 / nn / dev) as f32
    }
}

/// The least mean absolute deviation, luma levels, that [`Thumbnail::change_score`] divides by.
pub const SCORE_FLOOR: f32 = 4.0;

/// Why the state was reset before a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ResetReason {
    /// The first frame after construction (the core starts zeroed).
    Start,
    /// [`StatePolicy::request_reset`] (or [`crate::Pipeline::request_reset`]) was called.
    Requested,
    /// The sequence number advanced by more than [`PolicyConfig::max_sequence_gap`].
    SequenceGap {
        /// `sequence - previous sequence` (wrapping u32).
        gap: u32,
    },
    /// The sequence number repeated or went backwards (a restarted stream).
    SequenceRestart,
    /// The frame differs from the previous one by more than [`PolicyConfig::scene_cut_threshold`].
    SceneCut {
        /// The [`Thumbnail::change_score`] (unitless).
        score: f32,
    },
}

/// The reset policy's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyConfig {
    /// Largest accepted step between consecutive sequence numbers: 1 means any dropped frame resets,
    /// 3 tolerates two dropped frames. Must be >= 1.
    pub max_sequence_gap: u32,
    /// Scene-cut threshold on [`Thumbnail::change_score`] (unitless); above it the state resets.
    /// `f32::INFINITY` disables scene-cut detection. Must not be NaN or negative.
    pub scene_cut_threshold: f32,
}

impl Default for PolicyConfig {
    /// Two dropped frames are bridged; a change score above 1.0 is a cut.
    fn default() -> Self {
        PolicyConfig {
            max_sequence_gap: 3,
            scene_cut_threshold: 1.0,
        }
    }
}

impl PolicyConfig {
    /// Errors: [`RuntimeError::BadConfig`] for a zero gap bound or a NaN / negative threshold.
    pub fn validate(&self) -> Result<(), RuntimeError> {
        if self.max_sequence_gap == 0
            || self.scene_cut_threshold.is_nan()
            || self.scene_cut_threshold < 0.0
        {
            return Err(RuntimeError::BadConfig);
        }
        Ok(())
    }
}

/// What the policy remembers between frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatePolicy {
    config: PolicyConfig,
    last_sequence: Option<u32>,
    previous: Option<Thumbnail>,
    started: bool,
    requested: bool,
}

impl StatePolicy {
    /// A policy that will reset on its first frame ([`ResetReason::Start`]).
    ///
    /// Errors: [`RuntimeError::BadConfig`] (see [`PolicyConfig::validate`]).
    pub fn new(config: PolicyConfig) -> Result<Self, RuntimeError> {
        config.validate()?;
        Ok(StatePolicy {
            config,
            last_sequence: None,
            previous: None,
            started: false,
            requested: false,
        })
    }

    /// The settings.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// Asks for a reset before the next accepted frame.
    pub fn request_reset(&mut self) {
        self.requested = true;
    }

    /// Whether a requested reset is pending.
    pub fn reset_pending(&self) -> bool {
        self.requested || !self.started
    }

    /// The decision for a frame with this sequence number (if any) and thumbnail, without changing
    /// anything. Precedence: start, request, sequence, scene cut.
    pub fn decide(&self, sequence: Option<u32>, thumb: &Thumbnail) -> Option<ResetReason> {
        if !self.started {
            return Some(ResetReason::Start);
        }
        if self.requested {
            return Some(ResetReason::Requested);
        }
        if let (Some(s), Some(last)) = (sequence, self.last_sequence) {
            let gap = s.wrapping_sub(last);
            if gap == 0 || gap > u32::MAX / 2 {
                return Some(ResetReason::SequenceRestart);
            }
            if gap > self.config.max_sequence_gap {
                return Some(ResetReason::SequenceGap { gap });
            }
        }
        if let Some(prev) = &self.previous {
            let score = thumb.change_score(prev);
            if score > self.config.scene_cut_threshold {
                return Some(ResetReason::SceneCut { score });
            }
        }
        None
    }

    /// Records an accepted frame: its sequence number and thumbnail become the reference, a pending
    /// request is cleared.
    pub fn commit(&mut self, sequence: Option<u32>, thumb: &Thumbnail) {
        self.started = true;
        self.requested = false;
        if sequence.is_some() {
            self.last_sequence = sequence;
        }
        self.previous = Some(*thumb);
    }

    /// The last accepted sequence number.
    pub fn last_sequence(&self) -> Option<u32> {
        self.last_sequence
    }

    pub(crate) fn previous(&self) -> Option<&Thumbnail> {
        self.previous.as_ref()
    }

    pub(crate) fn set_memory(
        &mut self,
        started: bool,
        last_sequence: Option<u32>,
        previous: Option<Thumbnail>,
    ) {
        self.started = started;
        self.requested = false;
        self.last_sequence = last_sequence;
        self.previous = previous;
    }

    pub(crate) fn started(&self) -> bool {
        self.started
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(shift: usize, seed: u32, gain: i32) -> Thumbnail {
        // A smooth texture so that a small shift changes little and another seed changes a lot.
        let mut t = Thumbnail::default();
        for i in 0..THUMB_H {
            for j in 0..THUMB_W {
                let x = (j + shift) as f32;
                let y = i as f32;
                let s = seed as f32;
                let v = 128.0
                    + 60.0 * libm::sinf(x * 0.21 + s * 1.7) * libm::cosf(y * 0.17 + s * 0.9)
                    + 30.0 * libm::sinf((x + y) * 0.11 + s * 2.3);
                t.cells[i * THUMB_W + j] = (v as i32 + gain).clamp(0, 255) as u8;
            }
        }
        t
    }

    fn started(cfg: PolicyConfig) -> StatePolicy {
        let mut p = StatePolicy::new(cfg).unwrap();
        assert_eq!(
            p.decide(Some(10), &pattern(0, 1, 0)),
            Some(ResetReason::Start)
        );
        p.commit(Some(10), &pattern(0, 1, 0));
        p
    }

    #[test]
    fn start_then_steady() {
        let p = started(PolicyConfig::default());
        assert_eq!(p.decide(Some(11), &pattern(1, 1, 0)), None);
        // Bridged drop: sequence 13 after 10 is a gap of 3 (two lost frames).
        assert_eq!(p.decide(Some(13), &pattern(1, 1, 0)), None);
        // No sequence numbers at all: never a sequence reset.
        assert_eq!(p.decide(None, &pattern(1, 1, 0)), None);
    }

    #[test]
    fn sequence_gap_and_restart() {
        let p = started(PolicyConfig::default());
        assert_eq!(
            p.decide(Some(14), &pattern(0, 1, 0)),
            Some(ResetReason::SequenceGap { gap: 4 })
        );
        assert_eq!(
            p.decide(Some(10), &pattern(0, 1, 0)),
            Some(ResetReason::SequenceRestart)
        );
        assert_eq!(
            p.decide(Some(3), &pattern(0, 1, 0)),
            Some(ResetReason::SequenceRestart)
        );
        // Wrapping: u32::MAX then 0 is a step of 1.
        let mut q = StatePolicy::new(PolicyConfig::default()).unwrap();
        q.commit(Some(u32::MAX), &pattern(0, 1, 0));
        assert_eq!(q.decide(Some(0), &pattern(0, 1, 0)), None);
        let strict = started(PolicyConfig {
            max_sequence_gap: 1,
            ..PolicyConfig::default()
        });
        assert_eq!(
            strict.decide(Some(12), &pattern(0, 1, 0)),
            Some(ResetReason::SequenceGap { gap: 2 })
        );
    }

    #[test]
    fn scene_cut_but_not_motion_or_brightness() {
        let p = started(PolicyConfig::default());
        let small = pattern(1, 1, 0).change_score(&pattern(0, 1, 0));
        let bright = pattern(0, 1, 25).change_score(&pattern(0, 1, 0));
        let cut = pattern(0, 7, 0).change_score(&pattern(0, 1, 0));
        assert!(small < 0.3, "small motion scored {small}");
        assert!(bright < 0.1, "brightness change scored {bright}");
        assert!(cut > 1.0, "a different scene scored {cut}");
        let mut inv = pattern(0, 1, 0);
        inv.cells.iter_mut().for_each(|v| *v = 255 - *v);
        let inv = inv.change_score(&pattern(0, 1, 0));
        assert!((inv - 2.0).abs() < 0.05, "inverted scored {inv}");
        // Flat frames with sensor noise stay below a cut thanks to the floor.
        let mut flat_a = Thumbnail::default();
        let mut flat_b = Thumbnail::default();
        for (k, (a, b)) in flat_a
            .cells
            .iter_mut()
            .zip(flat_b.cells.iter_mut())
            .enumerate()
        {
            *a = 100 + (k * 7 % 5) as u8;
            *b = 100 + (k * 3 % 5) as u8;
        }
        assert!(flat_a.change_score(&flat_b) < 1.0);
        assert!(matches!(
            p.decide(Some(11), &pattern(0, 7, 0)),
            Some(ResetReason::SceneCut { .. })
        ));
        let off = started(PolicyConfig {
            scene_cut_threshold: f32::INFINITY,
            ..PolicyConfig::default()
        });
        assert_eq!(off.decide(Some(11), &pattern(0, 7, 0)), None);
    }

    #[test]
    fn request_is_one_shot_and_decide_is_pure() {
        let mut p = started(PolicyConfig::default());
        p.request_reset();
        assert!(p.reset_pending());
        assert_eq!(
            p.decide(Some(11), &pattern(0, 1, 0)),
            Some(ResetReason::Requested)
        );
        // Deciding twice changes nothing.
        assert_eq!(
            p.decide(Some(11), &pattern(0, 1, 0)),
            Some(ResetReason::Requested)
        );
        p.commit(Some(11), &pattern(0, 1, 0));
        assert!(!p.reset_pending());
        assert_eq!(p.decide(Some(12), &pattern(0, 1, 0)), None);
    }

    #[test]
    fn bad_configs_and_thumbnails() {
        assert!(StatePolicy::new(PolicyConfig {
            max_sequence_gap: 0,
            ..PolicyConfig::default()
        })
        .is_err());
        assert!(StatePolicy::new(PolicyConfig {
            scene_cut_threshold: f32::NAN,
            ..PolicyConfig::default()
        })
        .is_err());
        assert_eq!(
            Thumbnail::from_rgb(&[0; 3 * 31 * 24], 31, 24),
            Err(RuntimeError::UnsupportedModel)
        );
        assert!(Thumbnail::from_rgb(&[0; 100], 32, 24).is_err());
    }

    #[test]
    fn thumbnail_box_average() {
        // 64x48 image: left half white, right half black -> cells 0..16 are 255, 16..32 are 0.
        let mut img = [0u8; 3 * 64 * 48];
        for y in 0..48 {
            for x in 0..32 {
                img[3 * (64 * y + x)..][..3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let t = Thumbnail::from_rgb(&img, 64, 48).unwrap();
        assert!(t.cells[..16].iter().all(|&v| v == 255));
        assert!(t.cells[16..32].iter().all(|&v| v == 0));
        // Half-white cells when the grid does not divide: 48 px into 32 cells of 1 or 2 px.
        let t2 = Thumbnail::from_rgb(&img[..3 * 64 * 24], 64, 24).unwrap();
        assert_eq!(t2.cells[0], 255);
    }
}
