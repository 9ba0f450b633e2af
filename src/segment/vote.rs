//! The shadow vote (`segment.shadow_vote_chroma_sigmas`): shadow pixels
//! whose chromaticity is a little off the background's are the person
//! where most shadow pixels around them are too.
//!
//! The per-pixel test calls a pixel a cast shadow when it is darker than
//! the background with the background's chromaticity (within
//! `chroma_sigmas` spreads). A shirt slightly darker than a wall of nearly
//! its colour is then shadow too: its distortion is 2–2.5 spreads, where a
//! shadow of pure darkening has about 1. Lowering the per-pixel threshold
//! to 1.5 would pass a third of a real camera's noise. Camera noise is
//! independent from pixel to pixel (or nearly), a shirt's colour is not:
//! over a neighbourhood, a third of the noise's shadow pixels are above
//! the vote's threshold and nearly all of a shirt's.

use opencv::core::{Mat, Point, Size, Vec2w, BORDER_CONSTANT, CV_16U, CV_8UC2};
use opencv::imgproc;
use opencv::prelude::*;

use super::background::code;
use super::cv::cv_err;
use super::SegmentError;
use crate::image::ImageGray8;

/// A vote is taken only where shadow pixels fill at least this share of
/// the window: fewer (a window mostly person or plain wall) leave too few
/// to tell a third from most.
pub const MIN_SHADOW_SHARE: f32 = 0.25;

/// Scratch planes of the vote, kept between frames.
#[derive(Debug, Default)]
pub struct Vote {
    /// Per pixel of the box: (votes, shadow) as 0 or 1, two channels so
    /// that one box filter sums both.
    marks: Mat,
    sums: Mat,
}

impl Vote {
    /// Decides every [`code::VOTE`] pixel of `codes` inside `roi`
    /// (`[x0, y0, x1, y1)`, within the image): [`code::FOREGROUND`] (and
    /// 255 in `foreground`) where at least `fraction` of the shadow pixels
    /// (vote, weak or shadow) of the `window`-pixel square around it are
    /// votes (vote or weak) and they fill at least [`MIN_SHADOW_SHARE`] of
    /// it; [`code::SHADOW`] elsewhere. Weak pixels that pass become
    /// foreground too; those that fail stay weak. Returns how many pixels
    /// became the person.
    pub fn decide(
        &mut self,
        codes: &mut ImageGray8,
        foreground: &mut ImageGray8,
        roi: [usize; 4],
        window: u32,
        fraction: f32,
    ) -> Result<usize, SegmentError> {
        let [x0, y0, x1, y1] = roi;
        let stride = codes.width as usize;
        if x0 >= x1
            || y0 >= y1
            || (codes.width, codes.height) != (foreground.width, foreground.height)
        {
            return Ok(0);
        }
        let any =
            (y0..y1).any(|y| codes.data[y * stride + x0..y * stride + x1].contains(&code::VOTE));
        if !any {
            return Ok(0);
        }
        let (w, h) = ((x1 - x0) as i32, (y1 - y0) as i32);
        if (self.marks.cols(), self.marks.rows()) != (w, h) {
            self.marks = Mat::new_rows_cols_with_default(h, w, CV_8UC2, 0.into())
                .map_err(cv_err("vote planes"))?;
        }
        {
            let marks = self.marks.data_bytes_mut().map_err(cv_err("vote planes"))?;
            for y in y0..y1 {
                let row = &codes.data[y * stride + x0..y * stride + x1];
                let out = 2 * (y - y0) * w as usize..2 * (y - y0 + 1) * w as usize;
                for (m, &c) in marks[out].chunks_exact_mut(2).zip(row) {
                    // Weak foreground is above the vote's threshold too
                    // (its chromaticity threshold is higher, or it is
                    // darker than a shadow): it votes, and a passed vote
                    // makes it the person even away from the previous
                    // silhouette.
                    let vote = (c == code::VOTE) | (c == code::WEAK);
                    m[0] = u8::from(vote);
                    m[1] = u8::from(vote | (c == code::SHADOW));
                }
            }
        }
        let side = window as i32;
        // Unnormalised integer sums (at most 31² = 961), zero beyond the box.
        imgproc::box_filter(
            &self.marks,
            &mut self.sums,
            CV_16U,
            Size::new(side, side),
            Point::new(-1, -1),
            false,
            BORDER_CONSTANT,
        )
        .map_err(cv_err("vote sums"))?;
        let sums = self
            .sums
            .data_typed::<Vec2w>()
            .map_err(cv_err("vote sums"))?;
        let min_shadow = MIN_SHADOW_SHARE * (side * side) as f32;
        let mut promoted = 0;
        for y in y0..y1 {
            for x in x0..x1 {
                let i = y * stride + x;
                let c = codes.data[i];
                if c != code::VOTE && c != code::WEAK {
                    continue;
                }
                let j = (y - y0) * w as usize + (x - x0);
                let (votes, shadows) = (f32::from(sums[j][0]), f32::from(sums[j][1]));
                if shadows >= min_shadow && votes >= fraction * shadows {
                    codes.data[i] = code::FOREGROUND;
                    promoted += usize::from(foreground.data[i] == 0);
                    foreground.data[i] = 255;
                } else if c == code::VOTE {
                    codes.data[i] = code::SHADOW;
                }
            }
        }
        Ok(promoted)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A 40×40 code image: a 16×16 "shirt" of votes in a field of shadow
    /// where `noise_share` of the pixels are votes at random.
    fn field(noise_share: f64, seed: u64) -> ImageGray8 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut codes = ImageGray8::new(40, 40);
        for (i, c) in codes.data.iter_mut().enumerate() {
            let (x, y) = (i % 40, i / 40);
            let shirt = (12..28).contains(&x) && (12..28).contains(&y);
            *c = if shirt || rng.random_bool(noise_share) {
                code::VOTE
            } else {
                code::SHADOW
            };
        }
        codes
    }

    #[test]
    fn a_patch_of_votes_is_the_person_and_scattered_noise_is_shadow() {
        let mut codes = field(0.32, 7);
        let mut fg = ImageGray8::new(40, 40);
        let mut vote = Vote::default();
        vote.decide(&mut codes, &mut fg, [0, 0, 40, 40], 9, 0.7)
            .expect("vote");
        // The shirt's inside (4 px from its edge) is all person.
        for y in 16..24 {
            for x in 16..24 {
                assert_eq!(codes.data[y * 40 + x], code::FOREGROUND, "({x}, {y})");
                assert_eq!(fg.data[y * 40 + x], 255);
            }
        }
        // Noise votes well away from the shirt are all shadow again.
        for y in (0..40).filter(|y| !(6..34).contains(y)) {
            for x in 0..40 {
                assert_eq!(codes.data[y * 40 + x], code::SHADOW, "({x}, {y})");
                assert_eq!(fg.data[y * 40 + x], 0);
            }
        }
        assert!(!codes.data.contains(&code::VOTE));
    }

    #[test]
    fn votes_outside_the_box_are_left_and_without_votes_nothing_changes() {
        let mut codes = field(0.0, 1);
        let before = codes.clone();
        let mut fg = ImageGray8::new(40, 40);
        let mut vote = Vote::default();
        // A box that holds no vote pixel.
        let n = vote
            .decide(&mut codes, &mut fg, [0, 0, 10, 40], 9, 0.7)
            .expect("vote");
        assert_eq!(n, 0);
        assert_eq!(codes, before);
        // A box over half the shirt decides only the pixels inside it.
        vote.decide(&mut codes, &mut fg, [0, 0, 20, 40], 9, 0.7)
            .expect("vote");
        assert_eq!(codes.data[20 * 40 + 18], code::FOREGROUND);
        assert_eq!(codes.data[20 * 40 + 24], code::VOTE);
    }
}
