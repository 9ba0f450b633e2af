//! The owned image type that crosses stage boundaries. OpenCV's `Mat` stays
//! inside the stages that use OpenCV; between stages a frame is plain bytes.
//! Also the two mask walks that several stages share (the tracker's
//! silhouette tests, the solver's limb-thickness cue).

use glam::Vec2;

/// An 8-bit, 3-channel image in OpenCV's BGR byte order, rows packed
/// without padding (`stride = 3 * width`).
#[derive(Clone, PartialEq, Eq)]
pub struct ImageBgr8 {
    pub width: u32,
    pub height: u32,
    /// `height * width * 3` bytes, row-major, B G R per pixel.
    pub data: Vec<u8>,
}

impl ImageBgr8 {
    /// A black image.
    pub fn new(width: u32, height: u32) -> ImageBgr8 {
        ImageBgr8 {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Byte offset of pixel (x, y).
    #[inline]
    pub fn offset(&self, x: u32, y: u32) -> usize {
        (y as usize * self.width as usize + x as usize) * 3
    }

    /// Pixel (x, y) as `[b, g, r]`.
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let o = self.offset(x, y);
        [self.data[o], self.data[o + 1], self.data[o + 2]]
    }

    /// Sets pixel (x, y) to `[b, g, r]`.
    #[inline]
    pub fn set(&mut self, x: u32, y: u32, bgr: [u8; 3]) {
        let o = self.offset(x, y);
        self.data[o..o + 3].copy_from_slice(&bgr);
    }
}

impl std::fmt::Debug for ImageBgr8 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ImageBgr8({}x{})", self.width, self.height)
    }
}

/// An 8-bit single-channel image (masks: 255 = person), rows packed.
#[derive(Clone, PartialEq, Eq)]
pub struct ImageGray8 {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl ImageGray8 {
    /// An all-zero image.
    pub fn new(width: u32, height: u32) -> ImageGray8 {
        ImageGray8 {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: u32, y: u32, v: u8) {
        self.data[y as usize * self.width as usize + x as usize] = v;
    }
}

impl std::fmt::Debug for ImageGray8 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ImageGray8({}x{})", self.width, self.height)
    }
}

/// Whether a mask pixel at `p` (pixel coordinates, centres at +0.5) is set;
/// outside the image is unset.
pub fn mask_at(mask: &ImageGray8, p: Vec2) -> bool {
    if !(p.x >= 0.0 && p.y >= 0.0) {
        return false;
    }
    let (x, y) = (p.x as u32, p.y as u32);
    x < mask.width && y < mask.height && mask.get(x, y) != 0
}

/// Whole-pixel steps from `from` along `step` while the mask is set there:
/// the first step off the mask, or `None` when every step below
/// `max_steps` is on it (the walk ran out). Measures a limb's width from
/// its bone out to the background.
pub fn steps_on_mask(mask: &ImageGray8, from: Vec2, step: Vec2, max_steps: f32) -> Option<f32> {
    let mut t = 0.0;
    while t < max_steps {
        if !mask_at(mask, from + step * t) {
            return Some(t);
        }
        t += 1.0;
    }
    None
}

/// The one place where the input's pixels and the working image's meet.
///
/// Segmentation and tracking run on a working image of `work_size`,
/// decoded or scaled from an input of `input_size` (a camera's or a file's
/// frames); everything a user sees (init.json, `POST /init`, the 2D track,
/// segments, masks, the debug video) is in the input's pixels. With the
/// corner-origin pixel convention of init.json (x right, y down, origin at
/// the top-left pixel corner) the two are related by a plain per-axis
/// scale, `point_in_input = point_in_work * input_from_work()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorkScale {
    /// Width and height of the input's frames, pixels.
    pub input_size: (u32, u32),
    /// Width and height of the frames the stages see, pixels.
    pub work_size: (u32, u32),
}

impl WorkScale {
    /// The stages work on the input's own pixels.
    pub fn identity(width: u32, height: u32) -> WorkScale {
        WorkScale {
            input_size: (width, height),
            work_size: (width, height),
        }
    }

    /// The working size for an input of `input_size` and a working width
    /// of `working_width` pixels (`capture.working_width`): the input's
    /// aspect ratio at that width, the height rounded to whole pixels. An
    /// input no wider than `working_width`, or `working_width` 0, is worked
    /// on at its own size (never scaled up).
    pub fn from_working_width(input_size: (u32, u32), working_width: u32) -> WorkScale {
        let (width, height) = input_size;
        if working_width == 0 || width <= working_width {
            return WorkScale::identity(width, height);
        }
        let work_height =
            (f64::from(height) * f64::from(working_width) / f64::from(width)).round() as u32;
        WorkScale {
            input_size,
            work_size: (working_width, work_height.max(1)),
        }
    }

    /// Whether the stages see the input's own pixels.
    pub fn is_identity(&self) -> bool {
        self.input_size == self.work_size
    }

    /// Input pixels per working pixel, per axis (1, 1 when not scaled).
    pub fn input_from_work(&self) -> Vec2 {
        Vec2::new(
            self.input_size.0 as f32 / self.work_size.0.max(1) as f32,
            self.input_size.1 as f32 / self.work_size.1.max(1) as f32,
        )
    }

    /// A point in working pixels, in the input's pixels.
    pub fn to_input(&self, point_in_work: Vec2) -> Vec2 {
        point_in_work * self.input_from_work()
    }

    /// A point in the input's pixels, in working pixels.
    pub fn to_work(&self, point_in_input: Vec2) -> Vec2 {
        point_in_input / self.input_from_work()
    }

    /// An area in working pixels (a blob's), in the input's pixels.
    pub fn area_to_input(&self, area_in_work_px: u32) -> u32 {
        let s = self.input_from_work();
        (area_in_work_px as f32 * s.x * s.y).round() as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn working_width_keeps_the_aspect_and_never_scales_up() {
        let hd = WorkScale::from_working_width((1280, 720), 640);
        assert_eq!(hd.work_size, (640, 360));
        assert_eq!(hd.input_from_work(), Vec2::new(2.0, 2.0));
        let full_hd = WorkScale::from_working_width((1920, 1080), 640);
        assert_eq!(full_hd.work_size, (640, 360));
        assert_eq!(full_hd.input_from_work(), Vec2::new(3.0, 3.0));
        assert!(WorkScale::from_working_width((640, 480), 640).is_identity());
        assert!(WorkScale::from_working_width((320, 240), 640).is_identity());
        assert!(WorkScale::from_working_width((1920, 1080), 0).is_identity());
    }

    #[test]
    fn points_go_to_the_input_and_back() {
        // The pixel corner (0, 0) and the far corner map onto each other;
        // a pixel centre (0.5, 0.5) of the working image covers input
        // pixels 0..3, its centre 1.5.
        let s = WorkScale::from_working_width((1920, 1080), 640);
        assert_eq!(s.to_input(Vec2::ZERO), Vec2::ZERO);
        assert_eq!(
            s.to_input(Vec2::new(640.0, 360.0)),
            Vec2::new(1920.0, 1080.0)
        );
        assert_eq!(s.to_input(Vec2::new(0.5, 0.5)), Vec2::new(1.5, 1.5));
        let p = Vec2::new(321.25, 200.5);
        assert!(s.to_work(s.to_input(p)).distance(p) < 1e-4);
        assert_eq!(s.area_to_input(10), 90);
    }
}
