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
