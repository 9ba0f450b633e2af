//! Camera effects applied after drawing (the truth mask is taken before
//! them): lighting flicker, optics blur, Gaussian sensor noise; and the
//! shadow's penumbra.

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::camera::Camera;
use super::scene::penumbra_px;

/// Flicker beat frequency (Hz): mains lighting at 100/120 Hz beating with
/// the camera's exposure gives slow brightness waves of about a hertz.
const FLICKER_BEAT_HZ: f64 = 1.3;
/// Share of the flicker that is random per frame rather than the beat.
const FLICKER_RANDOM_SHARE: f32 = 0.3;
/// Size of the table of standard normal samples the noise is drawn from
/// (a power of two; 4096 distinct values are plenty for 8-bit noise).
const NOISE_TABLE_BITS: u32 = 12;
const NOISE_TABLE_LEN: usize = 1 << NOISE_TABLE_BITS;

/// Per-run sensor state (seeded).
#[derive(Debug)]
pub struct Sensor {
    width: usize,
    height: usize,
    noise_sigma: f32,
    flicker: f32,
    flicker_phase: f64,
    penumbra_px: usize,
    normal_table: Vec<f32>,
    rng: ChaCha8Rng,
    scratch: Vec<u16>,
}

impl Sensor {
    /// Sensor for `camera`'s image size.
    pub fn new(camera: &Camera, noise_sigma: f32, flicker: f32, seed: u64) -> Sensor {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Box–Muller pairs for the noise table.
        let mut normal_table = Vec::with_capacity(NOISE_TABLE_LEN);
        while normal_table.len() < NOISE_TABLE_LEN {
            let u1: f64 = rng.random_range(f64::EPSILON..1.0);
            let u2: f64 = rng.random();
            let r = (-2.0 * u1.ln()).sqrt();
            let a = std::f64::consts::TAU * u2;
            normal_table.push((r * a.cos()) as f32);
            normal_table.push((r * a.sin()) as f32);
        }
        let width = camera.width as usize;
        let height = camera.height as usize;
        Sensor {
            width,
            height,
            noise_sigma,
            flicker,
            flicker_phase: rng.random_range(0.0..std::f64::consts::TAU),
            penumbra_px: penumbra_px(camera.height).max(1) as usize,
            normal_table,
            rng,
            scratch: vec![0; width * height],
        }
    }

    /// Box-blurs a 0/255 shadow map into a soft one.
    pub fn soften_shadow(&mut self, shadow: &mut [u8]) {
        let (w, h, size) = (self.width, self.height, self.penumbra_px);
        if shadow.len() != w * h || size <= 1 {
            return;
        }
        box_blur_rows(shadow, &mut self.scratch, w, h, size);
        transpose_box_blur_cols(shadow, &mut self.scratch, w, h, size);
    }

    /// Flicker, optics blur and noise on a packed BGR frame at `time_s`.
    pub fn apply(&mut self, bgr: &mut [u8], time_s: f64) -> Result<(), String> {
        if bgr.len() != self.width * self.height * 3 {
            return Err(format!(
                "frame has {} bytes, expected {}",
                bgr.len(),
                self.width * self.height * 3
            ));
        }
        let beat =
            (std::f64::consts::TAU * FLICKER_BEAT_HZ * time_s + self.flicker_phase).sin() as f32;
        let random: f32 = self.rng.random_range(-1.0..1.0);
        let gain = 1.0
            + self.flicker * ((1.0 - FLICKER_RANDOM_SHARE) * beat + FLICKER_RANDOM_SHARE * random);
        blur_121(bgr, self.width, self.height);
        let mask = (NOISE_TABLE_LEN - 1) as u64;
        let mut bits = 0u64;
        let mut left = 0u32;
        for v in bgr.iter_mut() {
            if left < NOISE_TABLE_BITS {
                bits = self.rng.next_u64();
                left = 64;
            }
            let n = self.normal_table[(bits & mask) as usize];
            bits >>= NOISE_TABLE_BITS;
            left -= NOISE_TABLE_BITS;
            *v = (*v as f32 * gain + self.noise_sigma * n)
                .round()
                .clamp(0.0, 255.0) as u8;
        }
        Ok(())
    }
}

/// Horizontal box blur of odd `size` (edges clamped), into `data`.
fn box_blur_rows(data: &mut [u8], scratch: &mut [u16], w: usize, h: usize, size: usize) {
    let r = size / 2;
    for y in 0..h {
        let row = &data[y * w..(y + 1) * w];
        let at = |x: isize| row[x.clamp(0, w as isize - 1) as usize] as u32;
        let mut sum: u32 = (-(r as isize)..=r as isize).map(at).sum();
        for x in 0..w {
            scratch[y * w + x] = (sum / size as u32) as u16;
            sum += at(x as isize + r as isize + 1);
            sum -= at(x as isize - r as isize);
        }
    }
    for (d, s) in data.iter_mut().zip(scratch.iter()) {
        *d = *s as u8;
    }
}

/// Vertical box blur of odd `size` (edges clamped), into `data`.
fn transpose_box_blur_cols(data: &mut [u8], scratch: &mut [u16], w: usize, h: usize, size: usize) {
    let r = size / 2;
    for x in 0..w {
        let at = |y: isize| data[y.clamp(0, h as isize - 1) as usize * w + x] as u32;
        let mut sum: u32 = (-(r as isize)..=r as isize).map(at).sum();
        for y in 0..h {
            scratch[y * w + x] = (sum / size as u32) as u16;
            sum += at(y as isize + r as isize + 1);
            sum -= at(y as isize - r as isize);
        }
    }
    for (d, s) in data.iter_mut().zip(scratch.iter()) {
        *d = *s as u8;
    }
}

/// Separable [1 2 1]/4 blur per channel (a Gaussian of σ ≈ 0.7 px: the
/// slight softness of a webcam lens and demosaicing).
fn blur_121(bgr: &mut [u8], w: usize, h: usize) {
    let mut tmp = vec![0u16; bgr.len()];
    let idx = |x: usize, y: usize, c: usize| (y * w + x) * 3 + c;
    for y in 0..h {
        for x in 0..w {
            let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
            for c in 0..3 {
                tmp[idx(x, y, c)] = bgr[idx(xl, y, c)] as u16
                    + 2 * bgr[idx(x, y, c)] as u16
                    + bgr[idx(xr, y, c)] as u16;
            }
        }
    }
    for y in 0..h {
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            for c in 0..3 {
                let s = tmp[idx(x, yu, c)] + 2 * tmp[idx(x, y, c)] + tmp[idx(x, yd, c)];
                bgr[idx(x, y, c)] = ((s + 8) / 16) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_blur_keeps_flat_regions_and_softens_an_edge() {
        let (w, h) = (20, 10);
        let mut img: Vec<u8> = (0..w * h)
            .map(|i| if i % w < 10 { 255 } else { 0 })
            .collect();
        let mut scratch = vec![0u16; w * h];
        box_blur_rows(&mut img, &mut scratch, w, h, 5);
        assert_eq!(img[2], 255);
        assert_eq!(img[19], 0);
        // Pixels 8..12 straddle the edge: 4/5, 3/5, 2/5, 1/5 of 255.
        assert_eq!(&img[8..12], &[204, 153, 102, 51]);
    }

    #[test]
    fn noise_has_the_requested_spread_and_flat_grey_stays_grey() {
        let camera = Camera::looking_at(64, 48, 40.0, glam::Vec3::Z * 100.0, glam::Vec3::ZERO);
        let mut sensor = Sensor::new(&camera, 3.0, 0.0, 7);
        let mut frame = vec![128u8; 64 * 48 * 3];
        sensor.apply(&mut frame, 0.0).expect("sizes match");
        let n = frame.len() as f64;
        let mean = frame.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = frame
            .iter()
            .map(|&v| (v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!((mean - 128.0).abs() < 0.3, "{mean}");
        assert!((var.sqrt() - 3.0).abs() < 0.3, "{}", var.sqrt());
    }
}
