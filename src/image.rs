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

/// The least working size asked for (`capture.working_width` and
/// `capture.working_height`; see [`WorkScale::for_input`]). A width of 0:
/// the input's own size (the default); a height of 0: the width alone
/// decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WorkingSize {
    pub width: u32,
    pub height: u32,
}

impl WorkingSize {
    /// The input's own size.
    pub const INPUT: WorkingSize = WorkingSize {
        width: 0,
        height: 0,
    };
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
    /// of `working_width` pixels alone (no floor on the height): see
    /// [`WorkScale::for_input`].
    pub fn from_working_width(input_size: (u32, u32), working_width: u32) -> WorkScale {
        WorkScale::for_input(
            input_size,
            WorkingSize {
                width: working_width,
                height: 0,
            },
        )
    }

    /// The working size for an input of `input_size` (`capture.working_width`
    /// and `capture.working_height`): the input's aspect ratio at the
    /// smallest scale that is at least `working.width` wide and
    /// `working.height` tall, the other side rounded to whole pixels (to an
    /// even number when the height sets the scale, as 4:2:0 planes need).
    /// An input that is no larger, or `working.width` 0, is worked on at
    /// its own size (never scaled up).
    pub fn for_input(input_size: (u32, u32), working: WorkingSize) -> WorkScale {
        let (width, height) = input_size;
        if working.width == 0 || width <= working.width || height <= working.height {
            return WorkScale::identity(width, height);
        }
        let by_width = f64::from(working.width) / f64::from(width);
        let by_height = f64::from(working.height) / f64::from(height);
        let work_size = if by_width >= by_height {
            let work_height = (f64::from(height) * by_width).round() as u32;
            (working.width, work_height.max(1))
        } else {
            let work_width = (f64::from(width) * by_height).round() as u32;
            (work_width + work_width % 2, working.height)
        };
        if work_size.0 >= width || work_size.1 >= height {
            return WorkScale::identity(width, height);
        }
        WorkScale {
            input_size,
            work_size,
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
    fn a_working_height_sets_the_scale_of_wide_inputs_only() {
        let at_480 = |input| {
            WorkScale::for_input(
                input,
                WorkingSize {
                    width: 640,
                    height: 480,
                },
            )
            .work_size
        };
        // 16:9: the height decides, the width rounded to an even number.
        assert_eq!(at_480((1280, 720)), (854, 480));
        assert_eq!(at_480((1920, 1080)), (854, 480));
        // 4:3: both agree.
        assert_eq!(at_480((1280, 960)), (640, 480));
        // Portrait: the width decides.
        assert_eq!(at_480((1080, 1920)), (640, 1138));
        // Never scaled up, nor when one side is already within the floor.
        assert_eq!(at_480((640, 480)), (640, 480));
        assert_eq!(at_480((900, 400)), (900, 400));
        // A little larger on both sides: down to the side that binds.
        assert_eq!(at_480((700, 500)), (672, 480));
        // Height 0 is the width alone, as before.
        let by_width = WorkScale::for_input(
            (1280, 720),
            WorkingSize {
                width: 640,
                height: 0,
            },
        );
        assert_eq!(by_width, WorkScale::from_working_width((1280, 720), 640));
        assert_eq!(by_width.work_size, (640, 360));
        // Width 0 is the input's own size whatever the height.
        assert!(WorkScale::for_input(
            (1920, 1080),
            WorkingSize {
                width: 0,
                height: 480,
            },
        )
        .is_identity());
    }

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
