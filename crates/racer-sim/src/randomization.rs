//! Per-episode domain randomisation: the `[randomization]` table of the env config.
//!
//! A policy trained in one exact simulator learns its quirks: the camera's exact pose, the
//! floor's exact shades, a noiseless LiDAR, an actuator that always lags the same. Drawing
//! these anew every episode makes it learn what holds across them: Tobin et al. 2017
//! ("Domain randomization for transferring deep neural networks from simulation to the
//! real world": textures, lighting, camera pose and field of view, pixel noise) and Peng et
//! al. 2018 ("Sim-to-real transfer of robotic control with dynamics randomization":
//! actuator and latency parameters). The DeepRacer simapp itself randomises only the start
//! position, and its paper (Balaji et al. 2020) narrows the perception gap with greyscale
//! images and a shallow network instead.
//!
//! Every key is off (0) by default, and an option that is off does no work and draws nothing
//! from the env's RNG, so a config without the table runs bit for bit as before.
//!
//! What is drawn when, all from the env's own seeded RNG (so a seed gives the same episodes
//! whatever the thread count):
//! - at each reset: which camera rig and which floor variant (below), the brightness offset,
//!   the contrast factor and the extra actuator lag;
//! - at each step: the pixel noise, the LiDAR noise and dropped beams, the speed noise.
//!
//! **Variants.** A camera pose or field of view changes every pixel's precomputed floor ray,
//! and a road width or floor paint changes the floor texture and the on-road grid. Measured
//! on reInvent2019_wide at 160×120 (release build, a loaded 2-core machine, so upper
//! bounds): 1.4 ms per rig's ray tables, 34 ms per floor texture, 8 ms per widened track in
//! both directions. Rebuilt every episode that would rival a short episode's steps, so the
//! env builds `variants` camera rigs and `variants` floors once (from fixed seeds: the same
//! config always gets the same variants), sharing textures and ray tables between them, and
//! each episode picks a rig and a floor independently: `variants²` combinations for the
//! memory of `2 × variants`. The pose, width and paint values are therefore a fixed sample
//! of the configured ranges, not a fresh draw per episode.

use crate::camera::{CameraConfig, FloorColours};
use crate::error::ConfigError;
use rand::Rng;
use rand::SeedableRng;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// Most pre-built variants (each floor variant holds a floor texture: 4 bytes per 1 cm
/// texel over the track's bounds and margin, a third more for the mip levels).
pub const MAX_VARIANTS: usize = 32;

/// `[randomization]`: what to vary between episodes and steps. All ranges are half-ranges
/// of uniform draws about the configured value (`camera_pitch_deg = 3` draws the pitch from
/// `[camera] pitch_deg` ± 3°) unless the key says otherwise; 0 turns a key off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizationConfig {
    /// Camera rigs and floors pre-built for the keys that need them (see the module docs);
    /// default 8, at most [`MAX_VARIANTS`].
    pub variants: usize,
    /// Camera mount height jitter, m (nominal height 0.130 m), per rig.
    pub camera_height: f64,
    /// Camera pitch jitter, degrees, per rig.
    pub camera_pitch_deg: f64,
    /// Camera yaw jitter, degrees (nominal straight ahead), per rig.
    pub camera_yaw_deg: f64,
    /// Horizontal field-of-view jitter, degrees (nominal `[camera] hfov`), per rig.
    pub camera_hfov_deg: f64,
    /// Brightness offset jitter, grey levels of 255, per episode: added to every pixel.
    pub brightness: f64,
    /// Contrast jitter, relative, per episode: every pixel's distance from mid-grey (128) is
    /// scaled by a factor in [1 − contrast, 1 + contrast].
    pub contrast: f64,
    /// Per-pixel noise σ, grey levels of 255, drawn anew every step for every pixel and
    /// channel (after brightness and contrast; the result is rounded and clamped to 0–255).
    pub pixel_noise: f64,
    /// Floor paint jitter, relative, per floor variant: each paint (carpet, asphalt, border
    /// lines, centre dashes) is scaled by its own factor in [1 − s, 1 + s], and each of its
    /// R, G, B channels by a further factor in [1 − s/2, 1 + s/2] (a tint).
    pub floor_shade: f64,
    /// Road width jitter, relative, per floor variant: both borders move along each
    /// waypoint row's centre-to-border segment by a factor in [1 − w, 1 + w], for the
    /// on-road test, the lanes (start positions, obstacles, bots), `track_width` and what the
    /// camera draws alike. Every track racer reads has both borders (rows of centre, inner
    /// and outer points), so this always applies. A widened inner border can fold over
    /// itself in a tight bend (measured on the built-in tracks: from 1.008× on LGSWide and
    /// 1.045× on Vegas_track to 1.14× on reInvent2019_wide and 1.37× on reInvent2019_track;
    /// narrowing is fine to about 0.3×), and a narrowed road can fall below the 0.3 m
    /// minimum: building the env then fails with an error naming this key (and, for
    /// widening, the track's limit).
    pub track_width: f64,
    /// LiDAR range noise σ, m, per beam per step, on beams that see something (on top of
    /// `[lidar] noise_std`; a no-return stays exactly the max range).
    pub lidar_noise: f64,
    /// Probability that a beam is dropped, per beam per step: it reads the max range, as a
    /// real sensor's missing return does.
    pub lidar_dropout: f64,
    /// Extra speed lag, s, per episode: the speed time constant is `[car]
    /// speed_time_constant` plus a draw from [0, speed_lag].
    pub speed_lag: f64,
    /// Extra steering lag, s, per episode, as `speed_lag`.
    pub steering_lag: f64,
    /// Speed command noise σ, relative, per step: the car is sent speed × (1 + σ·z), z a
    /// standard normal, clipped to the car's speed limits. The reward parameters keep the
    /// commanded speed, as the simapp reports the action's speed.
    pub speed_noise: f64,
}

impl Default for RandomizationConfig {
    fn default() -> Self {
        RandomizationConfig {
            variants: 8,
            camera_height: 0.0,
            camera_pitch_deg: 0.0,
            camera_yaw_deg: 0.0,
            camera_hfov_deg: 0.0,
            brightness: 0.0,
            contrast: 0.0,
            pixel_noise: 0.0,
            floor_shade: 0.0,
            track_width: 0.0,
            lidar_noise: 0.0,
            lidar_dropout: 0.0,
            speed_lag: 0.0,
            steering_lag: 0.0,
            speed_noise: 0.0,
        }
    }
}

fn bad(key: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: format!("randomization.{key}"),
        message: message.into(),
    }
}

impl RandomizationConfig {
    /// Each range key with its largest accepted value and unit. The bounds keep every draw
    /// physical (a camera above the floor, a factor above 0) and well past any sim-to-real
    /// gap worth training for.
    fn ranges(&self) -> [(&'static str, f64, f64, &'static str); 14] {
        [
            ("camera_height", self.camera_height, 0.1, "m"),
            ("camera_pitch_deg", self.camera_pitch_deg, 20.0, "degrees"),
            ("camera_yaw_deg", self.camera_yaw_deg, 20.0, "degrees"),
            ("camera_hfov_deg", self.camera_hfov_deg, 20.0, "degrees"),
            ("brightness", self.brightness, 128.0, "grey levels"),
            ("contrast", self.contrast, 0.9, "(relative)"),
            ("pixel_noise", self.pixel_noise, 64.0, "grey levels"),
            ("floor_shade", self.floor_shade, 0.9, "(relative)"),
            ("track_width", self.track_width, 0.5, "(relative)"),
            ("lidar_noise", self.lidar_noise, 1.0, "m"),
            ("lidar_dropout", self.lidar_dropout, 1.0, "(a probability)"),
            ("speed_lag", self.speed_lag, 1.0, "s"),
            ("steering_lag", self.steering_lag, 1.0, "s"),
            ("speed_noise", self.speed_noise, 0.5, "(relative)"),
        ]
    }

    /// Whether any key is on.
    pub fn is_active(&self) -> bool {
        self.ranges().iter().any(|r| r.1 != 0.0)
    }

    fn camera_pose_on(&self) -> bool {
        self.camera_height > 0.0
            || self.camera_pitch_deg > 0.0
            || self.camera_yaw_deg > 0.0
            || self.camera_hfov_deg > 0.0
    }

    fn floors_on(&self) -> bool {
        self.floor_shade > 0.0 || self.track_width > 0.0
    }

    /// Whether the camera image needs post-processing.
    pub(crate) fn image_on(&self) -> bool {
        self.brightness > 0.0 || self.contrast > 0.0 || self.pixel_noise > 0.0
    }

    pub(crate) fn lidar_on(&self) -> bool {
        self.lidar_noise > 0.0 || self.lidar_dropout > 0.0
    }

    /// Checks every key, and that the camera `camera` (if any) stays valid at the extremes
    /// of its jitter. The road width is checked when the env is built (it needs the track).
    pub fn validate(&self, camera: Option<&CameraConfig>) -> Result<(), ConfigError> {
        if !(1..=MAX_VARIANTS).contains(&self.variants) {
            return Err(bad(
                "variants",
                format!("{} must be in 1..={MAX_VARIANTS}", self.variants),
            ));
        }
        for (key, v, max, unit) in self.ranges() {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(bad(key, format!("{v} must be a number in [0, {max}] {unit}")));
            }
        }
        let Some(base) = camera else {
            return Ok(());
        };
        let deg = f64::to_radians;
        let extremes = [
            ("camera_height", self.camera_height, base.mount_z, "mount height (m)"),
            (
                "camera_pitch_deg",
                deg(self.camera_pitch_deg),
                base.pitch,
                "pitch (rad)",
            ),
            ("camera_yaw_deg", deg(self.camera_yaw_deg), base.yaw, "yaw (rad)"),
            ("camera_hfov_deg", deg(self.camera_hfov_deg), base.hfov, "hfov (rad)"),
        ];
        for (key, half, nominal, what) in extremes {
            for v in [nominal - half, nominal + half] {
                let mut c = base.clone();
                match key {
                    "camera_height" => c.mount_z = v,
                    "camera_pitch_deg" => c.pitch = v,
                    "camera_yaw_deg" => c.yaw = v,
                    _ => c.hfov = v,
                }
                if let Err(m) = c.validate() {
                    return Err(bad(key, format!("the jitter reaches a camera {what} of {v:.4}: {m}")));
                }
            }
        }
        Ok(())
    }

    /// The camera rigs to pre-build around `base`, or none when the pose is not randomised.
    pub(crate) fn camera_rigs(&self, base: &CameraConfig) -> Vec<CameraConfig> {
        if !self.camera_pose_on() {
            return Vec::new();
        }
        let mut rng = Pcg64::seed_from_u64(RIG_SEED);
        (0..self.variants)
            .map(|_| CameraConfig {
                mount_z: base.mount_z + symmetric(&mut rng, self.camera_height),
                pitch: base.pitch + symmetric(&mut rng, self.camera_pitch_deg).to_radians(),
                yaw: base.yaw + symmetric(&mut rng, self.camera_yaw_deg).to_radians(),
                hfov: base.hfov + symmetric(&mut rng, self.camera_hfov_deg).to_radians(),
                ..base.clone()
            })
            .collect()
    }

    /// The floors to pre-build (road width scale, paint), or none when neither is
    /// randomised.
    pub(crate) fn floors(&self) -> Vec<(f64, FloorColours)> {
        if !self.floors_on() {
            return Vec::new();
        }
        let mut rng = Pcg64::seed_from_u64(FLOOR_SEED);
        let s = self.floor_shade;
        let paint = |c: [u8; 3], rng: &mut Pcg64| -> [u8; 3] {
            let k = 1.0 + symmetric(rng, s);
            c.map(|x| {
                (x as f64 * k * (1.0 + symmetric(rng, 0.5 * s)))
                    .round()
                    .clamp(0.0, 255.0) as u8
            })
        };
        let base = FloorColours::default();
        (0..self.variants)
            .map(|_| {
                let scale = 1.0 + symmetric(&mut rng, self.track_width);
                let colours = FloorColours {
                    floor: paint(base.floor, &mut rng),
                    road: paint(base.road, &mut rng),
                    border: paint(base.border, &mut rng),
                    dash: paint(base.dash, &mut rng),
                };
                (scale, colours)
            })
            .collect()
    }
}

/// Seeds of the pre-built variants: fixed, so a config always means the same variants.
const RIG_SEED: u64 = 0x7261_6365_722d_7269; // "racer-ri"
const FLOOR_SEED: u64 = 0x7261_6365_722d_666c; // "racer-fl"

/// A uniform draw from [−half, half]; 0 without a draw when `half` is 0.
fn symmetric(rng: &mut impl Rng, half: f64) -> f64 {
    if half > 0.0 {
        rng.gen_range(-half..=half)
    } else {
        0.0
    }
}

/// A uniform draw from [0, `max`]; 0 without a draw when `max` is 0.
fn up_to(rng: &mut impl Rng, max: f64) -> f64 {
    if max > 0.0 {
        rng.gen_range(0.0..=max)
    } else {
        0.0
    }
}

/// What `RacerEnv::reset` drew for the current episode; the neutral values
/// (index 0, scale 1, offset 0, factor 1, the `[car]` lags) for keys that are off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRandomization {
    /// The pre-built camera rig this episode sees through
    /// (`RacerEnv::camera_config` gives its pose).
    pub camera_rig: usize,
    /// The pre-built floor (road width and paint) this episode drives on.
    pub floor: usize,
    /// That floor's road width relative to the track file's.
    pub track_width_scale: f64,
    /// Grey levels added to every pixel.
    pub brightness: f64,
    /// Factor on every pixel's distance from mid-grey.
    pub contrast: f64,
    /// The car's speed and steering time constants this episode, s.
    pub speed_time_constant: f64,
    pub steering_time_constant: f64,
}

/// The pre-built variants of a config's `[randomization]`, which each episode picks from:
/// the per-episode and per-step keys are read from the config itself.
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub(crate) rigs: usize,
    /// The floors' road width scales (empty: floors not randomised).
    pub(crate) floor_scales: Vec<f64>,
}

impl Plan {
    /// This episode's draws of `keys` (the config the variants were built from), for a car
    /// whose `[car]` lags are `speed_tau`, `steer_tau`.
    pub(crate) fn draw(
        &self,
        keys: &RandomizationConfig,
        rng: &mut impl Rng,
        speed_tau: f64,
        steer_tau: f64,
    ) -> EpisodeRandomization {
        let camera_rig = if self.rigs > 1 { rng.gen_range(0..self.rigs) } else { 0 };
        let floor = if self.floor_scales.len() > 1 {
            rng.gen_range(0..self.floor_scales.len())
        } else {
            0
        };
        EpisodeRandomization {
            camera_rig,
            floor,
            track_width_scale: self.floor_scales.get(floor).copied().unwrap_or(1.0),
            brightness: symmetric(rng, keys.brightness),
            contrast: 1.0 + symmetric(rng, keys.contrast),
            speed_time_constant: speed_tau + up_to(rng, keys.speed_lag),
            steering_time_constant: steer_tau + up_to(rng, keys.steering_lag),
        }
    }
}

/// The brightness/contrast map of an episode, grey level → unrounded shade.
pub(crate) fn image_lut(r: &EpisodeRandomization) -> [f32; 256] {
    std::array::from_fn(|v| (128.0 + r.contrast * (v as f64 - 128.0) + r.brightness) as f32)
}

/// Standard deviation of the sum of four independent uniform bytes: √(4·(256² − 1)/12).
const SUM4_STD: f32 = 147.801_22;

/// Applies an episode's brightness/contrast map `lut` and, with `sigma` > 0, per-pixel
/// noise of that σ, to `img`, rounding and clamping to bytes.
///
/// A Pcg draw and a Box–Muller transform per pixel would cost more than rendering the
/// frame, so the noise is the standardised sum of four uniform bytes (a Gaussian to within
/// its tails, which end at ±3.5σ) from a counter-based hash (SplitMix64) keyed by `key`,
/// one draw of the env's RNG per step.
pub(crate) fn jitter_image(img: &mut [u8], lut: &[f32; 256], sigma: f32, key: u64) {
    let byte = |x: f32| x.round().clamp(0.0, 255.0) as u8;
    if sigma <= 0.0 {
        let table: [u8; 256] = std::array::from_fn(|v| byte(lut[v]));
        img.iter_mut().for_each(|p| *p = table[*p as usize]);
        return;
    }
    let k = sigma / SUM4_STD;
    for (n, pair) in img.chunks_mut(2).enumerate() {
        let bits = splitmix64(key.wrapping_add((n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        for (j, p) in pair.iter_mut().enumerate() {
            let b = (bits >> (32 * j)) as u32;
            let sum = (b & 0xff) + ((b >> 8) & 0xff) + ((b >> 16) & 0xff) + (b >> 24);
            *p = byte(lut[*p as usize] + (sum as f32 - 510.0) * k);
        }
    }
}

/// The SplitMix64 finaliser: a well-mixed 64-bit hash of `z`.
fn splitmix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Drops each beam of `ranges` with probability `dropout` (it reads `max`) and adds
/// Gaussian noise of σ `noise` to the beams that see something (below `max`), then clips
/// to [`min`, `max`]. Draws only for the keys that are on.
pub(crate) fn perturb_lidar(ranges: &mut [f32], noise: f64, dropout: f64, min: f32, max: f32, rng: &mut impl Rng) {
    for r in ranges.iter_mut() {
        if dropout > 0.0 && rng.gen_bool(dropout) {
            *r = max;
            continue;
        }
        if noise > 0.0 && *r < max {
            let z: f64 = rng.sample(StandardNormal);
            *r = (*r + (z * noise) as f32).max(min).min(max);
        }
    }
}

/// A speed command with relative noise σ `noise`, clipped to [`min`, `max`].
pub(crate) fn noisy_speed(speed: f64, noise: f64, min: f64, max: f64, rng: &mut impl Rng) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    (speed * (1.0 + noise * z)).clamp(min, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lidar_dropout_rate_and_noise() {
        let mut rng = Pcg64::seed_from_u64(3);
        let mut dropped = 0usize;
        let n = 64 * 500;
        for _ in 0..500 {
            let mut r = [0.5f32; 64];
            perturb_lidar(&mut r, 0.0, 0.25, 0.15, 1.0, &mut rng);
            assert!(r.iter().all(|&v| v == 0.5 || v == 1.0), "{r:?}");
            dropped += r.iter().filter(|&&v| v == 1.0).count();
        }
        let rate = dropped as f64 / n as f64;
        // 32 000 beams: the rate's standard error is 0.0024.
        assert!((rate - 0.25).abs() < 0.01, "{rate}");

        let mut r = [0.5f32; 4096];
        r[0] = 1.0;
        perturb_lidar(&mut r, 0.05, 0.0, 0.15, 1.0, &mut rng);
        assert_eq!(r[0], 1.0, "a no-return stays the max range");
        let (mean, sd) = mean_sd(r[1..].iter().map(|&v| v as f64));
        assert!((mean - 0.5).abs() < 0.005 && (sd - 0.05).abs() < 0.004, "{mean} {sd}");
    }

    fn mean_sd(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
        let n = xs.clone().count() as f64;
        let mean = xs.clone().sum::<f64>() / n;
        let var = xs.map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
    }

    #[test]
    fn pixel_noise_has_the_configured_sigma() {
        let identity: [f32; 256] = std::array::from_fn(|v| v as f32);
        let mut img = vec![128u8; 160 * 120 * 2];
        jitter_image(&mut img, &identity, 8.0, 99);
        let (mean, sd) = mean_sd(img.iter().map(|&v| v as f64));
        assert!((mean - 128.0).abs() < 0.2 && (sd - 8.0).abs() < 0.2, "{mean} {sd}");
        // Another key, another pattern; the same key, the same one.
        let mut again = vec![128u8; img.len()];
        jitter_image(&mut again, &identity, 8.0, 99);
        assert_eq!(again, img);
        let mut other = vec![128u8; img.len()];
        jitter_image(&mut other, &identity, 8.0, 100);
        assert_ne!(other, img);
        // Neighbouring pixels are not correlated.
        let pairs = img.windows(2).map(|w| (w[0] as f64 - 128.0) * (w[1] as f64 - 128.0));
        let corr = pairs.sum::<f64>() / (img.len() as f64 * 64.0);
        assert!(corr.abs() < 0.02, "{corr}");
    }

    #[test]
    fn brightness_and_contrast_map() {
        let r = EpisodeRandomization {
            camera_rig: 0,
            floor: 0,
            track_width_scale: 1.0,
            brightness: 20.0,
            contrast: 0.5,
            speed_time_constant: 0.0,
            steering_time_constant: 0.0,
        };
        let lut = image_lut(&r);
        let mut img = vec![0u8, 100, 128, 200, 255];
        jitter_image(&mut img, &lut, 0.0, 0);
        assert_eq!(img, vec![84, 134, 148, 184, 212]);
        let bright = EpisodeRandomization {
            brightness: 100.0,
            contrast: 1.0,
            ..r
        };
        let mut img = vec![0u8, 200];
        jitter_image(&mut img, &image_lut(&bright), 0.0, 0);
        assert_eq!(img, vec![100, 255], "clamped");
    }
}
