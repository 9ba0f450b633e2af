//! The `--debug-video` overlay: what a user opens to see why a take went
//! wrong — class tint, silhouette outline, centroid and axis, skin blobs,
//! head top and extremities drawn over the input frame.

use glam::Vec2;
use opencv::core::{Point, Rect, Scalar, Vector};
use opencv::imgproc;

use super::cv::{bgr_view_mut, cv_err};
use super::{ExtremityLabel, PartClass, SegmentError, Segmentation, SkinLabel};
use crate::image::ImageBgr8;

/// Share of the class colour blended into a labelled pixel: enough to read
/// the classes, little enough to still see the frame.
const TINT_SHARE: u16 = 96; // of 256

/// BGR tint of each class in the overlay.
pub fn class_colour(class: PartClass) -> [u8; 3] {
    match class {
        PartClass::Background => [0, 0, 0],
        PartClass::Skin => [80, 170, 255],
        PartClass::Upper => [255, 80, 0],
        PartClass::Lower => [0, 200, 0],
        PartClass::Shoes => [200, 0, 200],
        PartClass::Unknown => [128, 128, 128],
    }
}

fn bgr(c: [u8; 3]) -> Scalar {
    Scalar::new(c[0] as f64, c[1] as f64, c[2] as f64, 0.0)
}

fn pt(p: Vec2) -> Point {
    Point::new(p.x.floor() as i32, p.y.floor() as i32)
}

/// The input frame with the segmentation drawn over it.
pub fn draw_debug(frame: &ImageBgr8, seg: &Segmentation) -> Result<ImageBgr8, SegmentError> {
    let mut out = frame.clone();
    if seg.labels.data.len() * 3 == out.data.len() {
        for (px, &l) in out.data.chunks_exact_mut(3).zip(&seg.labels.data) {
            if l == 0 {
                continue;
            }
            let tint = class_colour(PartClass::from_code(l));
            for c in 0..3 {
                px[c] =
                    ((px[c] as u16 * (256 - TINT_SHARE) + tint[c] as u16 * TINT_SHARE) >> 8) as u8;
            }
        }
    }
    let mut img = bgr_view_mut(&mut out)?;
    let line = |img: &mut _, a: Vec2, b: Vec2, colour: [u8; 3], thickness: i32| {
        imgproc::line(
            img,
            pt(a),
            pt(b),
            bgr(colour),
            thickness,
            imgproc::LINE_AA,
            0,
        )
        .map_err(cv_err("line"))
    };
    let circle = |img: &mut _, c: Vec2, r: i32, colour: [u8; 3], thickness: i32| {
        imgproc::circle(img, pt(c), r, bgr(colour), thickness, imgproc::LINE_AA, 0)
            .map_err(cv_err("circle"))
    };
    let text = |img: &mut _, s: &str, at: Vec2, colour: [u8; 3]| {
        imgproc::put_text(
            img,
            s,
            pt(at),
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.4,
            bgr(colour),
            1,
            imgproc::LINE_AA,
            false,
        )
        .map_err(cv_err("putText"))
    };
    let outline: Vector<Point> = seg.contour_in_image.iter().map(|&q| pt(q)).collect();
    if !outline.is_empty() {
        let outlines: Vector<Vector<Point>> = std::iter::once(outline).collect();
        imgproc::polylines(
            &mut img,
            &outlines,
            true,
            bgr([0, 255, 255]),
            1,
            imgproc::LINE_8,
            0,
        )
        .map_err(cv_err("polylines"))?;
    }
    if let (Some(c), Some(axis)) = (seg.centroid_in_image, seg.axis_deg) {
        let up = Vec2::new(axis.to_radians().sin(), -axis.to_radians().cos());
        let half = 0.3 * seg.body_height_px;
        line(&mut img, c - half * up, c + half * up, [255, 255, 255], 1)?;
        circle(&mut img, c, 4, [255, 255, 255], imgproc::FILLED)?;
    }
    for b in &seg.skin_blobs {
        let (colour, name) = match b.label {
            SkinLabel::Face => ([0, 255, 255], "face"),
            SkinLabel::LeftHand => ([0, 255, 0], "L hand"),
            SkinLabel::RightHand => ([255, 0, 255], "R hand"),
            SkinLabel::FaceAndHand => ([0, 0, 255], "FACE+HAND"),
            SkinLabel::Other => ([160, 160, 160], "skin"),
        };
        let [x, y, w, h] = b.bbox.map(|v| v as i32);
        imgproc::rectangle(
            &mut img,
            Rect::new(x, y, w, h),
            bgr(colour),
            1,
            imgproc::LINE_8,
            0,
        )
        .map_err(cv_err("rectangle"))?;
        text(&mut img, name, Vec2::new(x as f32, y as f32 - 3.0), colour)?;
    }
    if let Some(top) = seg.head_top_in_image {
        let d = Vec2::new(5.0, 5.0);
        line(&mut img, top - d, top + d, [0, 0, 255], 2)?;
        line(
            &mut img,
            top + Vec2::new(-5.0, 5.0),
            top + Vec2::new(5.0, -5.0),
            [0, 0, 255],
            2,
        )?;
    }
    for e in &seg.extremities {
        let colour = match e.label {
            ExtremityLabel::Hand => [0, 255, 0],
            ExtremityLabel::Foot => [255, 128, 0],
        };
        circle(&mut img, e.point_in_image, 6, colour, 2)?;
    }
    if seg.face_hand_merged {
        text(
            &mut img,
            "hand over face",
            Vec2::new(8.0, 16.0),
            [0, 0, 255],
        )?;
    }
    drop(img);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::ImageGray8;

    fn segmentation(w: u32, h: u32) -> Segmentation {
        let mut labels = ImageGray8::new(w, h);
        for y in 10..30 {
            for x in 10..30 {
                labels.set(x, y, PartClass::Upper.code());
            }
        }
        Segmentation {
            silhouette: labels.clone(),
            labels,
            area_px: 400,
            centroid_in_image: Some(Vec2::new(20.5, 20.5)),
            axis_deg: Some(0.0),
            head_top_in_image: Some(Vec2::new(20.5, 10.5)),
            skin_blobs: Vec::new(),
            extremities: vec![super::super::Extremity {
                label: ExtremityLabel::Foot,
                point_in_image: Vec2::new(45.5, 45.5),
                l_value: 50.0,
                prominence: 10.0,
            }],
            face_hand_merged: false,
            contour_in_image: vec![Vec2::new(10.5, 10.5), Vec2::new(29.5, 10.5)],
            body_height_px: 40.0,
            other_regions: Vec::new(),
        }
    }

    #[test]
    fn overlay_tints_classes_and_marks_centroid_and_extremities() {
        let (w, h) = (60, 60);
        let mut frame = ImageBgr8::new(w, h);
        frame.data.fill(100);
        let out = draw_debug(&frame, &segmentation(w, h)).expect("draw");
        assert_eq!((out.width, out.height), (w, h));
        // Untouched far from everything drawn.
        assert_eq!(out.get(2, 55), [100, 100, 100]);
        // A labelled pixel away from the drawings leans to the class tint
        // (blue for upper clothes).
        let px = out.get(13, 25);
        assert!(px[0] > 100 && px[2] < 100, "tinted {px:?}");
        // The centroid dot is white.
        assert_eq!(out.get(20, 20), [255, 255, 255]);
        // The foot circle passes 6 px left of its centre.
        assert_ne!(out.get(39, 45), [100, 100, 100]);
        // The input is not modified.
        assert!(frame.data.iter().all(|&v| v == 100));
    }
}
