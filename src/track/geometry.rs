//! Small geometric rules of the seed tracker: the rigid move of the
//! head/torso group, the bone-length clamp, the silhouette test of a
//! segment and the elbow's isolated-region search (Mizuno et al. 2009,
//! §2.3.1, Fig. 4, 6 and 7). Pure functions on points and masks.

use glam::Vec2;

use crate::image::ImageGray8;

pub use crate::image::{mask_at, steps_on_mask};

/// The difference `to - from` of two principal-axis angles in degrees,
/// wrapped into (-90, 90]: the axis has no direction, so 89° → -89° is a
/// turn of 2°, not 178°.
pub fn axis_change_deg(from: f32, to: f32) -> f32 {
    let mut d = (to - from) % 180.0;
    if d > 90.0 {
        d -= 180.0;
    } else if d <= -90.0 {
        d += 180.0;
    }
    d
}

/// `p` translated by `shift` then turned by `angle_rad` about `pivot` (the
/// moved root). Positive angles turn image +x toward image +y, which is
/// the way a positive principal-axis angle leans the body's top to +x.
pub fn move_rigid(p: Vec2, shift: Vec2, pivot: Vec2, angle_rad: f32) -> Vec2 {
    pivot + Vec2::from_angle(angle_rad).rotate(p + shift - pivot)
}

/// The point nearest `p` that is at most `reach_a` from `a` and at most
/// `reach_b` from `b` (the bone-length clamp of an elbow or knee between
/// its parent and child). When the two discs do not meet (the limb's ends
/// are farther apart than the two bones), the point on segment a–b
/// dividing the gap in the bones' ratio.
pub fn clamp_to_bones(p: Vec2, a: Vec2, reach_a: f32, b: Vec2, reach_b: f32) -> Vec2 {
    let inside = |q: Vec2| {
        q.distance(a) <= reach_a * (1.0 + 1e-5) && q.distance(b) <= reach_b * (1.0 + 1e-5)
    };
    if inside(p) {
        return p;
    }
    let d = a.distance(b);
    if d >= reach_a + reach_b || d < 1e-6 {
        let t = reach_a / (reach_a + reach_b).max(1e-6);
        return a.lerp(b, t);
    }
    let onto = |c: Vec2, r: f32| {
        let v = p - c;
        let len = v.length();
        if len <= r || len < 1e-6 {
            p
        } else {
            c + v * (r / len)
        }
    };
    for q in [onto(a, reach_a), onto(b, reach_b)] {
        if inside(q) {
            return q;
        }
    }
    // The nearest point of the lens is one of the circles' intersections.
    let dir = (b - a) / d;
    let x = (d * d + reach_a * reach_a - reach_b * reach_b) / (2.0 * d);
    let y = (reach_a * reach_a - x * x).max(0.0).sqrt();
    let base = a + dir * x;
    let n = dir.perp();
    let (q1, q2) = (base + n * y, base - n * y);
    if q1.distance_squared(p) <= q2.distance_squared(p) {
        q1
    } else {
        q2
    }
}

/// Share of the pixel-spaced samples of segment a–b outside the mask.
pub fn outside_fraction(mask: &ImageGray8, a: Vec2, b: Vec2) -> f32 {
    let steps = a.distance(b).ceil().max(1.0) as usize;
    let outside = (0..=steps)
        .filter(|&i| !mask_at(mask, a.lerp(b, i as f32 / steps as f32)))
        .count();
    outside as f32 / (steps + 1) as f32
}

/// The elbow search of the seed's Fig. 7: from the point A dividing
/// shoulder–hand in the ratio upper arm : forearm, walk along both
/// perpendiculars of shoulder–hand up to `reach` (one upper-arm length)
/// and return the centres of isolated person regions met: runs of mask
/// pixels with non-person on both sides inside the search range. A run
/// that contains A itself is not isolated from it (it is the arm or torso
/// the segment runs over) and is skipped.
pub fn isolated_regions(
    mask: &ImageGray8,
    shoulder: Vec2,
    hand: Vec2,
    upper_len: f32,
    fore_len: f32,
    reach: f32,
) -> Vec<Vec2> {
    let axis = hand - shoulder;
    let len = axis.length();
    if len < 1e-3 {
        return Vec::new();
    }
    let a = shoulder + axis * (upper_len / (upper_len + fore_len).max(1e-6));
    let n = axis.perp() / len;
    let steps = reach.floor().max(0.0) as i32;
    let mut found = Vec::new();
    for side in [n, -n] {
        let at = |t: i32| mask_at(mask, a + side * t as f32);
        let mut t = 0;
        // Leave the region A lies in.
        while t <= steps && at(t) {
            t += 1;
        }
        while t <= steps {
            if at(t) {
                let start = t;
                while t <= steps && at(t) {
                    t += 1;
                }
                if t <= steps {
                    let mid = (start + t - 1) as f32 * 0.5;
                    found.push(a + side * mid);
                }
            } else {
                t += 1;
            }
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(mask: &mut ImageGray8, x0: u32, y0: u32, x1: u32, y1: u32) {
        for y in y0..y1 {
            for x in x0..x1 {
                mask.set(x, y, 255);
            }
        }
    }

    #[test]
    fn axis_change_wraps_through_vertical_flip() {
        assert_eq!(axis_change_deg(10.0, 25.0), 15.0);
        assert!((axis_change_deg(89.0, -89.0) - 2.0).abs() < 1e-4);
        assert!((axis_change_deg(-89.0, 89.0) + 2.0).abs() < 1e-4);
    }

    #[test]
    fn rigid_move_turns_the_top_toward_plus_x_for_positive_angles() {
        let pivot = Vec2::new(100.0, 100.0);
        let head = Vec2::new(100.0, 50.0);
        let moved = move_rigid(head, Vec2::new(5.0, 0.0), pivot + Vec2::new(5.0, 0.0), 0.1);
        assert!(moved.x > 105.0, "{moved}");
        assert!((moved.distance(pivot + Vec2::new(5.0, 0.0)) - 50.0).abs() < 1e-3);
    }

    #[test]
    fn clamp_keeps_feasible_points_and_respects_both_bones() {
        let (a, b) = (Vec2::new(0.0, 0.0), Vec2::new(30.0, 0.0));
        let p = Vec2::new(15.0, 10.0);
        assert_eq!(clamp_to_bones(p, a, 20.0, b, 20.0), p);
        let q = clamp_to_bones(Vec2::new(15.0, 40.0), a, 20.0, b, 20.0);
        assert!(q.distance(a) <= 20.001 && q.distance(b) <= 20.001, "{q}");
        assert!(q.y > 0.0, "stays on the side it came from: {q}");
        // A stretched limb: the point in the bones' ratio on the segment.
        let r = clamp_to_bones(Vec2::new(5.0, 5.0), a, 10.0, Vec2::new(40.0, 0.0), 30.0);
        assert!(r.distance(Vec2::new(10.0, 0.0)) < 1e-4, "{r}");
    }

    #[test]
    fn outside_fraction_counts_samples_off_the_mask() {
        let mut m = ImageGray8::new(40, 10);
        rect(&mut m, 0, 0, 20, 10);
        let f = outside_fraction(&m, Vec2::new(0.5, 5.5), Vec2::new(39.5, 5.5));
        assert!((f - 0.5).abs() < 0.05, "{f}");
        assert_eq!(
            outside_fraction(&m, Vec2::new(1.5, 5.5), Vec2::new(10.5, 5.5)),
            0.0
        );
    }

    #[test]
    fn isolated_region_is_found_beside_the_segment_and_not_the_torso() {
        // Shoulder (20, 20) to hand (20, 60), bones 20 + 20: A = (20, 40).
        // An elbow blob at x 31..35 (bent arm out to +x); the torso strip
        // at x 0..10 reaches the search range's end and is not isolated.
        let mut m = ImageGray8::new(60, 80);
        rect(&mut m, 31, 36, 36, 44);
        rect(&mut m, 0, 0, 3, 80);
        let found = isolated_regions(
            &m,
            Vec2::new(20.5, 20.5),
            Vec2::new(20.5, 60.5),
            20.0,
            20.0,
            20.0,
        );
        assert_eq!(found.len(), 1, "{found:?}");
        assert!((found[0].x - 33.5).abs() <= 1.0, "{found:?}");
        assert!((found[0].y - 40.5).abs() < 1e-3);
    }
}
