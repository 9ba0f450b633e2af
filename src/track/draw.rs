//! Drawing of a 2D track onto a frame (for `--debug-video`): the bones as
//! lines and the 17 points as discs, the subject's left in green, right in
//! red, the spine in yellow; grey while lost.

use glam::Vec2;
use opencv::core::{Mat, Point, Scalar, Vec3b};
use opencv::imgproc;

use super::{TrackError, TrackOutput};
use crate::image::ImageBgr8;
use crate::skeleton::Joint;

/// Line width of the bones and radius of the points at 480 rows, pixels;
/// scaled with the frame's height.
const LINE_PX_AT_480: f32 = 2.0;
const POINT_PX_AT_480: f32 = 4.0;

/// BGR colours.
const LEFT: [f64; 3] = [80.0, 220.0, 80.0];
const RIGHT: [f64; 3] = [80.0, 80.0, 230.0];
const CENTRE: [f64; 3] = [40.0, 220.0, 230.0];
const LOST: [f64; 3] = [160.0, 160.0, 160.0];

fn colour(j: Joint, lost: bool) -> Scalar {
    let c = if lost {
        LOST
    } else if j.name().starts_with("Left") {
        LEFT
    } else if j.name().starts_with("Right") {
        RIGHT
    } else {
        CENTRE
    };
    Scalar::new(c[0], c[1], c[2], 0.0)
}

fn pt(p: Vec2) -> Point {
    Point::new(p.x.floor() as i32, p.y.floor() as i32)
}

/// Draws `out` onto `frame` in place.
pub fn draw_track(frame: &mut ImageBgr8, out: &TrackOutput) -> Result<(), TrackError> {
    let scale = frame.height as f32 / 480.0;
    let line = (LINE_PX_AT_480 * scale).round().max(1.0) as i32;
    let radius = (POINT_PX_AT_480 * scale).round().max(1.0) as i32;
    let (w, h) = (frame.width as i32, frame.height as i32);
    let mut view =
        Mat::new_rows_cols_with_bytes_mut::<Vec3b>(h, w, &mut frame.data).map_err(|source| {
            TrackError::OpenCv {
                op: "wrap BGR frame",
                source,
            }
        })?;
    let err = |op: &'static str| move |source| TrackError::OpenCv { op, source };
    for j in Joint::ALL {
        if let Some(parent) = j.parent() {
            imgproc::line(
                &mut view,
                pt(out.points_in_image[parent.index()]),
                pt(out.points_in_image[j.index()]),
                colour(j, out.lost),
                line,
                imgproc::LINE_AA,
                0,
            )
            .map_err(err("line"))?;
        }
    }
    for j in Joint::ALL {
        imgproc::circle(
            &mut view,
            pt(out.points_in_image[j.index()]),
            radius,
            colour(j, out.lost),
            imgproc::FILLED,
            imgproc::LINE_AA,
            0,
        )
        .map_err(err("circle"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::JOINT_COUNT;

    #[test]
    fn draws_bones_and_points_in_side_colours() {
        let mut frame = ImageBgr8::new(100, 100);
        let mut points = [Vec2::new(50.0, 50.0); JOINT_COUNT];
        points[Joint::LeftUpperArm.index()] = Vec2::new(60.0, 40.0);
        points[Joint::LeftLowerArm.index()] = Vec2::new(80.0, 40.0);
        points[Joint::LeftHand.index()] = Vec2::new(80.0, 40.0);
        let out = TrackOutput {
            points_in_image: points,
            confidence: [1.0; JOINT_COUNT],
            lost: false,
        };
        draw_track(&mut frame, &out).expect("draws");
        // Midway along the left upper arm: green dominates.
        let [b, g, r] = frame.get(70, 40);
        assert!(g > 150 && g > b && g > r, "{b} {g} {r}");
        // Far from every point and bone: untouched.
        assert_eq!(frame.get(5, 95), [0, 0, 0]);
    }
}
