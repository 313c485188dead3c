//! Settings of a simulated sequence: image size, intrinsics, scene, camera path, sensor.

use crate::error::SimError;
use crate::rng::mix64;
use std::fmt::Write as _;

/// Smallest accepted image side in pixels.
pub const MIN_SIDE: u32 = 32;
/// Largest accepted image side in pixels.
pub const MAX_SIDE: u32 = 2048;
/// Default horizontal field of view of the pinhole camera, in degrees.
pub const DEFAULT_HFOV_DEG: f64 = 100.0;
/// Version of the settings file format written by [`SimConfig::to_settings_text`].
pub const SETTINGS_FORMAT: u32 = 1;

/// Image size in pixels: `height` rows by `width` columns. Written and parsed as `HxW`
/// (`192x256` is 192 rows and 256 columns).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Size {
    /// Rows, in pixels.
    pub height: u32,
    /// Columns, in pixels.
    pub width: u32,
}

impl Size {
    /// A size of `height` rows by `width` columns (pixels).
    pub const fn new(height: u32, width: u32) -> Self {
        Size { height, width }
    }

    /// Number of pixels, `height * width`.
    pub fn pixels(&self) -> usize {
        self.height as usize * self.width as usize
    }

    /// Parses `HxW` (for example `192x256`). Does not check the range; see [`SimConfig::validate`].
    pub fn parse(s: &str) -> Result<Size, SimError> {
        let bad = || SimError::InvalidConfig(format!("size must be HxW, e.g. 192x256, got `{s}`"));
        let (h, w) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
        let height = h.trim().parse::<u32>().map_err(|_| bad())?;
        let width = w.trim().parse::<u32>().map_err(|_| bad())?;
        Ok(Size { height, width })
    }
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.height, self.width)
    }
}

impl std::str::FromStr for Size {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Size::parse(s)
    }
}

/// Pinhole intrinsics in pixels at the rendered size. Pixel `(u, v)` (column, row) has its centre
/// at integer coordinates; the ray through it is `((u - cx) / fx, (v - cy) / fy, 1)` in the camera
/// frame (OpenCV: x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point column, in pixels.
    pub cx: f64,
    /// Principal point row, in pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Square-pixel intrinsics with horizontal field of view `hfov_deg` (degrees, whole angle
    /// across the image width) and the principal point at the image centre, `((W-1)/2, (H-1)/2)`.
    pub fn from_hfov(size: Size, hfov_deg: f64) -> Self {
        let half = 0.5 * hfov_deg.to_radians();
        let fx = 0.5 * size.width as f64 / libm::tan(half);
        Intrinsics {
            fx,
            fy: fx,
            cx: 0.5 * (size.width as f64 - 1.0),
            cy: 0.5 * (size.height as f64 - 1.0),
        }
    }

    /// [`Intrinsics::from_hfov`] for a field of view the renderer takes: finite, above 1 and
    /// below 170 degrees; anything else is [`SimError::InvalidConfig`] naming the value.
    pub fn try_from_hfov(size: Size, hfov_deg: f64) -> Result<Self, SimError> {
        if !(hfov_deg.is_finite() && hfov_deg > 1.0 && hfov_deg < 170.0) {
            return Err(SimError::InvalidConfig(format!("hfov must be in (1, 170) degrees, got {hfov_deg}")));
        }
        Ok(Intrinsics::from_hfov(size, hfov_deg))
    }

    /// The default endoscope intrinsics for `size`: [`DEFAULT_HFOV_DEG`] horizontally.
    pub fn default_for(size: Size) -> Self {
        Intrinsics::from_hfov(size, DEFAULT_HFOV_DEG)
    }

    /// Horizontal field of view across the image width, in degrees.
    pub fn hfov_deg(&self, size: Size) -> f64 {
        2.0 * libm::atan(0.5 * size.width as f64 / self.fx).to_degrees()
    }
}

/// How the camera moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Smooth advance along the lumen with small, slow rotations.
    Smooth,
    /// An endoscopist's motion (most preset sequences): a piecewise path of segments of 0.3 to
    /// 2 s, each an advance, a withdrawal (as often as an advance, so the axial direction is
    /// balanced over a sequence) or a hold (a pause with only tremor, or a sideways sweep toward
    /// or away from the wall), often combined with a tilt (yaw/pitch look-around) and a roll
    /// about the view axis. Velocities ease between segments (smoothstep over 0.4 s), so the
    /// path has no discontinuities. Ranges:
    ///
    /// - axial speed of a moving segment: 15% to 70% of `speed_mm_s` (about 4 to 45 mm/s for the
    ///   presets' 25 to 65 mm/s, 6 to 28 mm/s at the default 40 mm/s). Basis: the tip of a
    ///   flexible endoscope moves at 0 to about 20 to 50 mm/s; colonoscopy guidelines ask for at
    ///   least 6 minutes of withdrawal, which over the 0.7 to 1.5 m from caecum to anus averages
    ///   2 to 4 mm/s including pauses and inspection, so roughly 6 to 10 mm/s while moving;
    ///   insertion is faster;
    /// - tilt: 10 to 40 degrees per second, yaw and pitch each within 30 degrees of the lumen's
    ///   axis (look-around tip deflection up to about 30 to 60 degrees per second);
    /// - roll: 10 to 45 degrees per second (shaft torque, up to about 45 degrees per second);
    /// - sideways sweep: 0.15 to 0.5 of the room to the wall per second, the offset within 0.6 of
    ///   that room along x and y (the room here is a smoothed, slope-limited version of the
    ///   other paths' room, so the offset does not swing as a fold passes); the camera keeps
    ///   3 mm from the wall as for every path;
    /// - tremor: 0.02 mm and 0.05 degrees at 5 to 10 Hz plus 0.01 mm and 0.03 degrees at 1 to
    ///   3 Hz (physiological hand tremor is 8 to 12 Hz, much damped at the tip).
    ///
    /// A frame moves at most `(0.7 * speed_mm_s + 10 mm/s) / fps` (1.85 mm at 65 mm/s and
    /// 30 fps) and turns at most `90 deg/s / fps` (3 degrees at 30 fps). About half the frames
    /// move backwards along the view axis and a quarter to a third are still (under 0.1 mm). The
    /// axial position starts at 0 and goes negative when the scope withdraws behind its start
    /// (the lumen is periodic, so any position works). Jumps are not combined with it.
    Scope,
    /// Smooth advance interrupted by sudden jumps of position (5 to 25 mm) and view (up to 35
    /// degrees), as when frames are dropped or the scope is jerked.
    Jumps,
    /// Random motion: large, uncorrelated steps of position and orientation every frame.
    Random,
}

impl Motion {
    /// The lower-case name used in settings files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Motion::Smooth => "smooth",
            Motion::Scope => "scope",
            Motion::Jumps => "jumps",
            Motion::Random => "random",
        }
    }

    /// Parses `smooth`, `scope`, `jumps` or `random`.
    pub fn parse(s: &str) -> Result<Motion, SimError> {
        match s.trim() {
            "smooth" => Ok(Motion::Smooth),
            "scope" => Ok(Motion::Scope),
            "jumps" => Ok(Motion::Jumps),
            "random" => Ok(Motion::Random),
            other => Err(SimError::InvalidConfig(format!(
                "motion must be smooth, scope, jumps or random, got `{other}`"
            ))),
        }
    }
}

/// The lumen: a tube around a smooth, bending centreline whose radius varies along and around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TubeConfig {
    /// Mean radius of the lumen in millimetres, in [5, 60].
    pub mean_radius_mm: f64,
    /// Slow variation of the radius along the tube and around it (elliptic and lobed cross
    /// sections), as a fraction of the mean radius, in [0, 0.4].
    pub radius_variation: f64,
    /// Depth of the ring folds (haustra in a colon, rings in a trachea) as a fraction of the
    /// radius, in [0, 0.5]. 0 gives a smooth tube.
    pub fold_depth: f64,
    /// Mean spacing of the folds along the tube, in millimetres, in [5, 200].
    pub fold_spacing_mm: f64,
    /// Lateral amplitude of the centreline's bends, in millimetres, in [0, 80]. 0 gives a straight
    /// tube.
    pub bend_mm: f64,
    /// Whether the tube has constrictions that close to a slit (like vocal cords); the first lies
    /// 60 to 140 mm ahead of the start.
    pub constriction: bool,
}

impl Default for TubeConfig {
    fn default() -> Self {
        TubeConfig {
            mean_radius_mm: 16.0,
            radius_variation: 0.15,
            fold_depth: 0.32,
            fold_spacing_mm: 24.0,
            bend_mm: 30.0,
            constriction: true,
        }
    }
}

/// All settings of a simulated endoscope sequence. Every field is public; call
/// [`SimConfig::validate`] (done by [`crate::Simulator::new`]) before use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Seed of everything random: the scene, its texture, the camera path and the noise.
    pub seed: u64,
    /// Image size in pixels, each side in [[`MIN_SIDE`], [`MAX_SIDE`]].
    pub size: Size,
    /// Pinhole intrinsics in pixels at `size`.
    pub intrinsics: Intrinsics,
    /// Frame rate in frames per second, in (0, 1000]; frame `i` has timestamp `i / fps` seconds.
    pub fps: f64,
    /// The lumen's shape.
    pub tube: TubeConfig,
    /// Whether the lumen deforms over time (breathing, a peristaltic wave, the constriction
    /// opening and closing), making the sequence non-rigid.
    pub deforming: bool,
    /// Amplitude of the deformation as a fraction of the radius, in [0, 0.25].
    pub deform_amplitude: f64,
    /// How the camera moves.
    pub motion: Motion,
    /// Speed of the camera along the lumen, in millimetres per second, in [0, 300]: the mean
    /// advance speed of [`Motion::Smooth`] and [`Motion::Jumps`]; for [`Motion::Scope`] the scale
    /// of the segments' axial speeds (15% to 70% of it, forward or backward).
    pub speed_mm_s: f64,
    /// Sensor noise: standard deviation in 8-bit levels at mid grey, in [0, 50] (shot noise grows
    /// with the square root of the signal, plus a read-noise floor). 0 disables noise.
    pub noise: f64,
    /// Motion blur: number of sub-frame renders averaged over half a frame interval, in [0, 16];
    /// 0 and 1 disable it.
    pub motion_blur: u32,
    /// Farthest depth rendered, in millimetres, in [20, 600]; lumen farther than this is dark
    /// and has depth 0 (invalid).
    pub max_depth_mm: f64,
    /// Brightness of the tip light, a multiplier in (0, 100] (1 exposes a wall 10 to 20 mm away
    /// at mid grey).
    pub exposure: f64,
    /// Radius of the endoscope's round field of view as a fraction of half the image width, in
    /// [0.2, 2]; pixels outside it are black with depth 0.
    pub fov_circle: f64,
}

impl SimConfig {
    /// Default settings for `seed` at `size`: a rigid, folded, bending lumen, smooth motion,
    /// [`DEFAULT_HFOV_DEG`] field of view, 30 fps, mild noise, no motion blur.
    pub fn new(seed: u64, size: Size) -> Self {
        SimConfig {
            seed,
            size,
            intrinsics: Intrinsics::default_for(size),
            fps: 30.0,
            tube: TubeConfig::default(),
            deforming: false,
            deform_amplitude: 0.08,
            motion: Motion::Smooth,
            speed_mm_s: 40.0,
            noise: 2.0,
            motion_blur: 0,
            max_depth_mm: 150.0,
            exposure: 1.0,
            fov_circle: 0.9,
        }
    }

    /// Changes the size and resets the intrinsics to the default for the new size (keeping the
    /// field of view of the current intrinsics).
    pub fn with_size(mut self, size: Size) -> Self {
        let hfov = self.intrinsics.hfov_deg(self.size);
        self.size = size;
        self.intrinsics = Intrinsics::from_hfov(size, hfov);
        self
    }

    /// Seed-based variety, deterministic in `seed`: the tube's style (colon-like with deep folds
    /// or throat-like with a constriction), radius, bends, speed and noise vary, about one sequence
    /// in three deforms; half move like an endoscopist ([`Motion::Scope`]: advance, withdraw,
    /// pause, look around), one in eight advances smoothly, one in four has jumps and one in
    /// eight moves randomly; one in six has motion blur.
    pub fn preset(seed: u64, size: Size) -> Self {
        let mut c = SimConfig::new(seed, size);
        let h = mix64(seed ^ 0x5eed_5eed_5eed_5eed);
        let u = |k: u32| ((h >> (k * 8)) & 0xff) as f64 / 255.0;
        let throat = mix64(h ^ 0x7468) & 1 == 1;
        c.tube = if throat {
            TubeConfig {
                mean_radius_mm: 10.0 + 6.0 * u(0),
                radius_variation: 0.10 + 0.10 * u(1),
                fold_depth: 0.05 + 0.10 * u(2),
                fold_spacing_mm: 8.0 + 6.0 * u(3),
                bend_mm: 10.0 + 20.0 * u(4),
                constriction: true,
            }
        } else {
            TubeConfig {
                mean_radius_mm: 14.0 + 10.0 * u(0),
                radius_variation: 0.10 + 0.15 * u(1),
                fold_depth: 0.18 + 0.20 * u(2),
                fold_spacing_mm: 18.0 + 14.0 * u(3),
                bend_mm: 20.0 + 35.0 * u(4),
                constriction: u(5) < 0.3,
            }
        };
        c.speed_mm_s = 25.0 + 40.0 * u(6);
        c.noise = 1.0 + 3.0 * u(7);
        let v = mix64(h ^ 0x6d6f);
        let third = (v & 0xff) % 3;
        c.deforming = third < 1;
        c.motion = match (v >> 8) % 8 {
            0 | 1 => Motion::Jumps,
            2 => Motion::Random,
            3 => Motion::Smooth,
            _ => Motion::Scope,
        };
        let sixth = (v >> 16) % 6;
        c.motion_blur = if sixth < 1 { 3 } else { 0 };
        c
    }

    /// Checks every setting and says which one is wrong, its allowed range and its value.
    pub fn validate(&self) -> Result<(), SimError> {
        fn range(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), SimError> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(SimError::InvalidConfig(format!(
                    "{name} must be in [{lo}, {hi}]{unit}, got {v}"
                )))
            }
        }
        let s = self.size;
        for (name, v) in [("height", s.height), ("width", s.width)] {
            if !(MIN_SIDE..=MAX_SIDE).contains(&v) {
                return Err(SimError::InvalidConfig(format!(
                    "size {s}: {name} must be in [{MIN_SIDE}, {MAX_SIDE}] pixels, got {v}"
                )));
            }
        }
        let k = self.intrinsics;
        range("intrinsics fx", k.fx, 1.0, 1e6, " pixels")?;
        range("intrinsics fy", k.fy, 1.0, 1e6, " pixels")?;
        range("intrinsics cx", k.cx, 0.0, s.width as f64 - 1.0, " pixels")?;
        range("intrinsics cy", k.cy, 0.0, s.height as f64 - 1.0, " pixels")?;
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(SimError::InvalidConfig(format!(
                "fps must be in (0, 1000] frames per second, got {}",
                self.fps
            )));
        }
        let t = &self.tube;
        range("tube radius", t.mean_radius_mm, 5.0, 60.0, " mm")?;
        range("tube radius variation", t.radius_variation, 0.0, 0.4, "")?;
        range("tube fold depth", t.fold_depth, 0.0, 0.5, "")?;
        range("tube fold spacing", t.fold_spacing_mm, 5.0, 200.0, " mm")?;
        range("tube bend", t.bend_mm, 0.0, 80.0, " mm")?;
        range("deform amplitude", self.deform_amplitude, 0.0, 0.25, "")?;
        range("speed", self.speed_mm_s, 0.0, 300.0, " mm/s")?;
        range("noise", self.noise, 0.0, 50.0, " levels")?;
        if self.motion_blur > 16 {
            return Err(SimError::InvalidConfig(format!(
                "motion blur must be in [0, 16] samples, got {}",
                self.motion_blur
            )));
        }
        range("max depth", self.max_depth_mm, 20.0, 600.0, " mm")?;
        if !(self.exposure.is_finite() && self.exposure > 0.0 && self.exposure <= 100.0) {
            return Err(SimError::InvalidConfig(format!(
                "exposure must be in (0, 100], got {}",
                self.exposure
            )));
        }
        range("fov circle", self.fov_circle, 0.2, 2.0, "")?;
        Ok(())
    }

    /// The settings as `key = value` lines (floats in shortest round-trip form), parsed back
    /// exactly by [`SimConfig::from_settings_text`].
    pub fn to_settings_text(&self) -> String {
        let mut s = String::new();
        let k = &self.intrinsics;
        let t = &self.tube;
        let _ = writeln!(s, "seed = {}", self.seed);
        let _ = writeln!(s, "size = {}", self.size);
        let _ = writeln!(s, "fx = {:?}", k.fx);
        let _ = writeln!(s, "fy = {:?}", k.fy);
        let _ = writeln!(s, "cx = {:?}", k.cx);
        let _ = writeln!(s, "cy = {:?}", k.cy);
        let _ = writeln!(s, "fps = {:?}", self.fps);
        let _ = writeln!(s, "tube.mean_radius_mm = {:?}", t.mean_radius_mm);
        let _ = writeln!(s, "tube.radius_variation = {:?}", t.radius_variation);
        let _ = writeln!(s, "tube.fold_depth = {:?}", t.fold_depth);
        let _ = writeln!(s, "tube.fold_spacing_mm = {:?}", t.fold_spacing_mm);
        let _ = writeln!(s, "tube.bend_mm = {:?}", t.bend_mm);
        let _ = writeln!(s, "tube.constriction = {}", t.constriction);
        let _ = writeln!(s, "deforming = {}", self.deforming);
        let _ = writeln!(s, "deform_amplitude = {:?}", self.deform_amplitude);
        let _ = writeln!(s, "motion = {}", self.motion.name());
        let _ = writeln!(s, "speed_mm_s = {:?}", self.speed_mm_s);
        let _ = writeln!(s, "noise = {:?}", self.noise);
        let _ = writeln!(s, "motion_blur = {}", self.motion_blur);
        let _ = writeln!(s, "max_depth_mm = {:?}", self.max_depth_mm);
        let _ = writeln!(s, "exposure = {:?}", self.exposure);
        let _ = writeln!(s, "fov_circle = {:?}", self.fov_circle);
        s
    }

    /// Parses settings written by [`SimConfig::to_settings_text`]. Lines starting with `#`, blank
    /// lines and unknown keys (such as `frames` or `format`) are skipped; every known key must be
    /// present. The result is validated.
    pub fn from_settings_text(text: &str) -> Result<SimConfig, SimError> {
        let mut map = std::collections::BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (k, v) = line.split_once('=').ok_or_else(|| {
                SimError::InvalidConfig(format!("settings line {}: expected `key = value`", n + 1))
            })?;
            map.insert(k.trim().to_string(), v.trim().to_string());
        }
        let get = |k: &str| {
            map.get(k)
                .map(String::as_str)
                .ok_or_else(|| SimError::InvalidConfig(format!("settings: missing `{k}`")))
        };
        let num = |k: &str| -> Result<f64, SimError> {
            let v = get(k)?;
            v.parse::<f64>().map_err(|_| {
                SimError::InvalidConfig(format!("settings: `{k}` = `{v}` is not a number"))
            })
        };
        let int = |k: &str| -> Result<u64, SimError> {
            let v = get(k)?;
            v.parse::<u64>().map_err(|_| {
                SimError::InvalidConfig(format!("settings: `{k}` = `{v}` is not an integer"))
            })
        };
        let boolean = |k: &str| -> Result<bool, SimError> {
            match get(k)? {
                "true" => Ok(true),
                "false" => Ok(false),
                v => Err(SimError::InvalidConfig(format!(
                    "settings: `{k}` = `{v}` is not true or false"
                ))),
            }
        };
        let cfg = SimConfig {
            seed: int("seed")?,
            size: Size::parse(get("size")?)?,
            intrinsics: Intrinsics {
                fx: num("fx")?,
                fy: num("fy")?,
                cx: num("cx")?,
                cy: num("cy")?,
            },
            fps: num("fps")?,
            tube: TubeConfig {
                mean_radius_mm: num("tube.mean_radius_mm")?,
                radius_variation: num("tube.radius_variation")?,
                fold_depth: num("tube.fold_depth")?,
                fold_spacing_mm: num("tube.fold_spacing_mm")?,
                bend_mm: num("tube.bend_mm")?,
                constriction: boolean("tube.constriction")?,
            },
            deforming: boolean("deforming")?,
            deform_amplitude: num("deform_amplitude")?,
            motion: Motion::parse(get("motion")?)?,
            speed_mm_s: num("speed_mm_s")?,
            noise: num("noise")?,
            motion_blur: u32::try_from(int("motion_blur")?)
                .map_err(|_| SimError::InvalidConfig("settings: motion_blur too large".into()))?,
            max_depth_mm: num("max_depth_mm")?,
            exposure: num("exposure")?,
            fov_circle: num("fov_circle")?,
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_parses_rows_by_columns() {
        let s = Size::parse("192x256").unwrap();
        assert_eq!((s.height, s.width), (192, 256));
        assert_eq!(s.to_string(), "192x256");
        assert!(Size::parse("192").is_err());
        assert!(Size::parse("ax3").is_err());
    }

    #[test]
    fn default_fov_is_wide() {
        let size = Size::new(192, 256);
        let k = Intrinsics::default_for(size);
        assert!((k.hfov_deg(size) - DEFAULT_HFOV_DEG).abs() < 1e-9);
        assert_eq!(k.cx, 127.5);
        assert_eq!(k.cy, 95.5);
    }

    #[test]
    fn settings_round_trip_exactly() {
        for seed in 0..20 {
            let c = SimConfig::preset(seed, Size::new(96, 128));
            let back = SimConfig::from_settings_text(&c.to_settings_text()).unwrap();
            assert_eq!(c, back);
        }
    }

    #[test]
    fn motion_names_round_trip() {
        for m in [Motion::Smooth, Motion::Scope, Motion::Jumps, Motion::Random] {
            assert_eq!(Motion::parse(m.name()).unwrap(), m);
        }
        assert!(Motion::parse("forward").is_err());
    }

    #[test]
    fn hfov_outside_the_renderers_range_is_refused() {
        let size = Size::new(48, 64);
        let k = Intrinsics::try_from_hfov(size, 90.0).unwrap();
        assert!((k.hfov_deg(size) - 90.0).abs() < 1e-9);
        for bad in [1.0, 170.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(Intrinsics::try_from_hfov(size, bad), Err(SimError::InvalidConfig(_))), "{bad}");
        }
    }

    #[test]
    fn preset_gives_variety() {
        let cs: Vec<SimConfig> = (0..48)
            .map(|s| SimConfig::preset(s, Size::new(64, 64)))
            .collect();
        assert!(cs.iter().any(|c| c.deforming));
        assert!(cs.iter().any(|c| !c.deforming));
        assert!(cs.iter().any(|c| c.motion == Motion::Jumps));
        assert!(cs.iter().any(|c| c.motion == Motion::Random));
        assert!(cs.iter().any(|c| c.motion == Motion::Smooth));
        let scope = cs.iter().filter(|c| c.motion == Motion::Scope).count();
        assert!(scope > cs.len() / 3, "only {scope} of {} scope", cs.len());
        assert!(cs.iter().all(|c| c.validate().is_ok()));
        assert_eq!(SimConfig::preset(5, Size::new(64, 64)), cs[5]);
    }
}
