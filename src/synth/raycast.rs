//! Exact ray casting of capsules, the shape every body part is drawn with.
//! Exact intersections (rather than rasterised polygons) make the truth mask
//! exactly the set of pixels where the person is drawn.

use glam::Vec3;

use super::camera::Camera;

/// A capsule: all points within `radius_cm` of the segment `a`–`b`
/// (camera frame, cm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    pub a: Vec3,
    pub b: Vec3,
    pub radius_cm: f32,
}

/// Below this squared axis length (cm²) a capsule is treated as a sphere;
/// it avoids dividing by a vanishing axis.
const MIN_AXIS_LENGTH_SQ_CM2: f32 = 1e-8;

impl Capsule {
    /// Distance along the unit ray `origin + t * dir` to the first hit of
    /// the capsule's surface in front of the origin, if any.
    pub fn intersect(&self, origin: Vec3, dir: Vec3) -> Option<f32> {
        let ba = self.b - self.a;
        let baba = ba.dot(ba);
        let r2 = self.radius_cm * self.radius_cm;
        if baba < MIN_AXIS_LENGTH_SQ_CM2 {
            return sphere_hit(origin, dir, self.a, r2);
        }
        // Infinite cylinder about the axis, kept where the hit lies between
        // the end caps (after Quilez's capsule intersection).
        let oa = origin - self.a;
        let bard = ba.dot(dir);
        let baoa = ba.dot(oa);
        let qa = baba - bard * bard;
        if qa > f32::EPSILON * baba {
            let qb = baba * dir.dot(oa) - baoa * bard;
            let qc = baba * oa.dot(oa) - baoa * baoa - r2 * baba;
            let disc = qb * qb - qa * qc;
            if disc < 0.0 {
                return None;
            }
            let t = (-qb - disc.sqrt()) / qa;
            let along = baoa + t * bard;
            if along > 0.0 && along < baba && t > 0.0 {
                return Some(t);
            }
        }
        // Otherwise the nearer end cap sphere decides.
        let hit_a = sphere_hit(origin, dir, self.a, r2);
        let hit_b = sphere_hit(origin, dir, self.b, r2);
        match (hit_a, hit_b) {
            (Some(ta), Some(tb)) => Some(ta.min(tb)),
            (a, b) => a.or(b),
        }
    }

    /// Outward unit normal at a surface point.
    pub fn normal_at(&self, point: Vec3) -> Vec3 {
        (point - self.closest_on_axis(point)).normalize_or(Vec3::Z)
    }

    /// The point of the axis segment nearest to `point`.
    pub fn closest_on_axis(&self, point: Vec3) -> Vec3 {
        let ba = self.b - self.a;
        let baba = ba.dot(ba);
        if baba < MIN_AXIS_LENGTH_SQ_CM2 {
            return self.a;
        }
        let s = ((point - self.a).dot(ba) / baba).clamp(0.0, 1.0);
        self.a + s * ba
    }

    /// Whether `point` lies inside or on the capsule.
    pub fn contains(&self, point: Vec3) -> bool {
        point.distance_squared(self.closest_on_axis(point)) <= self.radius_cm * self.radius_cm
    }

    /// Corners of an axis-aligned box that contains the capsule.
    pub fn bounding_corners(&self) -> [Vec3; 8] {
        let lo = self.a.min(self.b) - Vec3::splat(self.radius_cm);
        let hi = self.a.max(self.b) + Vec3::splat(self.radius_cm);
        std::array::from_fn(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
    }
}

fn sphere_hit(origin: Vec3, dir: Vec3, centre: Vec3, r2: f32) -> Option<f32> {
    let oc = origin - centre;
    let b = dir.dot(oc);
    let c = oc.dot(oc) - r2;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// Inclusive-exclusive pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Pixels that can show any of `points` (camera frame), padded by one pixel,
/// clipped to the image. `None` when a point is behind the camera (then the
/// whole image is searched by the caller) or the box is empty.
pub fn screen_bounds(camera: &Camera, points: &[Vec3]) -> Option<PixelRect> {
    let mut lo = glam::Vec2::splat(f32::INFINITY);
    let mut hi = glam::Vec2::splat(f32::NEG_INFINITY);
    for p in points {
        let q = camera.project(*p)?;
        lo = lo.min(q);
        hi = hi.max(q);
    }
    let clip = |v: f32, max: u32| v.clamp(0.0, max as f32) as u32;
    let rect = PixelRect {
        x0: clip(lo.x.floor() - 1.0, camera.width),
        y0: clip(lo.y.floor() - 1.0, camera.height),
        x1: clip(hi.x.ceil() + 1.0, camera.width),
        y1: clip(hi.y.ceil() + 1.0, camera.height),
    };
    (rect.x0 < rect.x1 && rect.y0 < rect.y1).then_some(rect)
}

/// Marker in [`HitBuffer::part`] for "no capsule here".
pub const NO_PART: u8 = u8::MAX;

/// Per-pixel nearest hit: depth along the ray (cm) and which capsule.
#[derive(Debug, Clone)]
pub struct HitBuffer {
    pub width: u32,
    pub height: u32,
    /// Ray length to the nearest hit, `f32::INFINITY` where nothing is hit.
    pub ray_length_cm: Vec<f32>,
    /// Index of the nearest capsule, or [`NO_PART`].
    pub part: Vec<u8>,
}

impl HitBuffer {
    /// An empty buffer.
    pub fn new(width: u32, height: u32) -> HitBuffer {
        let n = width as usize * height as usize;
        HitBuffer {
            width,
            height,
            ray_length_cm: vec![f32::INFINITY; n],
            part: vec![NO_PART; n],
        }
    }

    /// Clears every hit.
    pub fn clear(&mut self) {
        self.ray_length_cm.fill(f32::INFINITY);
        self.part.fill(NO_PART);
    }
}

/// Casts the ray of every pixel in each capsule's screen box and keeps the
/// nearest hit (a z-buffer with exact surfaces). At most 255 capsules.
pub fn cast_capsules(camera: &Camera, capsules: &[Capsule], hits: &mut HitBuffer) {
    hits.clear();
    let full = PixelRect {
        x0: 0,
        y0: 0,
        x1: camera.width,
        y1: camera.height,
    };
    for (index, capsule) in capsules.iter().enumerate().take(NO_PART as usize) {
        let rect = match screen_bounds(camera, &capsule.bounding_corners()) {
            Some(r) => r,
            None if capsule.a.z > 0.0 || capsule.b.z > 0.0 => full,
            None => continue,
        };
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                let dir = camera.ray_through_pixel(x, y);
                if let Some(t) = capsule.intersect(Vec3::ZERO, dir) {
                    let i = y as usize * camera.width as usize + x as usize;
                    if t < hits.ray_length_cm[i] {
                        hits.ray_length_cm[i] = t;
                        hits.part[i] = index as u8;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn along_z() -> Capsule {
        Capsule {
            a: Vec3::new(0.0, -10.0, 100.0),
            b: Vec3::new(0.0, 10.0, 100.0),
            radius_cm: 5.0,
        }
    }

    #[test]
    fn ray_hits_the_cylinder_side_at_the_known_point() {
        let t = along_z()
            .intersect(Vec3::ZERO, Vec3::Z)
            .expect("hits the side");
        assert!((t - 95.0).abs() < 1e-3, "{t}");
        // Off-centre by 3 cm in x: surface at z = 100 - sqrt(25 - 9) = 96.
        let origin = Vec3::new(3.0, 0.0, 0.0);
        let t = along_z().intersect(origin, Vec3::Z).expect("hits");
        assert!((t - 96.0).abs() < 1e-3, "{t}");
        let n = along_z().normal_at(origin + t * Vec3::Z);
        assert!((n - Vec3::new(0.6, 0.0, -0.8)).length() < 1e-4, "{n}");
    }

    #[test]
    fn ray_hits_the_end_cap_and_misses_beside_it() {
        // Above the axis end (y = 12 > 10): only the cap sphere at b is hit,
        // at z = 100 - sqrt(25 - 4).
        let origin = Vec3::new(0.0, 12.0, 0.0);
        let t = along_z().intersect(origin, Vec3::Z).expect("hits the cap");
        assert!((t - (100.0 - 21f32.sqrt())).abs() < 1e-3, "{t}");
        assert!(along_z()
            .intersect(Vec3::new(0.0, 15.5, 0.0), Vec3::Z)
            .is_none());
        assert!(along_z()
            .intersect(Vec3::new(5.5, 0.0, 0.0), Vec3::Z)
            .is_none());
        // Looking away from the capsule: nothing.
        assert!(along_z().intersect(Vec3::ZERO, -Vec3::Z).is_none());
    }

    #[test]
    fn ray_along_the_axis_hits_the_cap() {
        let capsule = Capsule {
            a: Vec3::new(0.0, 0.0, 100.0),
            b: Vec3::new(0.0, 0.0, 120.0),
            radius_cm: 4.0,
        };
        let t = capsule.intersect(Vec3::ZERO, Vec3::Z).expect("hits");
        assert!((t - 96.0).abs() < 1e-3, "{t}");
    }

    #[test]
    fn every_hit_pixel_lies_in_the_screen_box_and_in_the_capsule() {
        let camera = Camera::looking_at(160, 120, 40.0, Vec3::new(0.0, 0.0, 300.0), Vec3::ZERO);
        let capsule = Capsule {
            a: camera.camera_from_world(Vec3::new(-30.0, -20.0, 0.0)),
            b: camera.camera_from_world(Vec3::new(20.0, 25.0, 10.0)),
            radius_cm: 6.0,
        };
        let mut hits = HitBuffer::new(160, 120);
        cast_capsules(&camera, &[capsule], &mut hits);
        let hit_count = hits.part.iter().filter(|&&p| p == 0).count();
        assert!(hit_count > 200, "{hit_count}");
        // Brute force over the whole image agrees with the boxed cast.
        for y in 0..120 {
            for x in 0..160 {
                let dir = camera.ray_through_pixel(x, y);
                let brute = capsule.intersect(Vec3::ZERO, dir);
                let i = (y * 160 + x) as usize;
                assert_eq!(brute.is_some(), hits.part[i] == 0, "pixel {x},{y}");
                if let Some(t) = brute {
                    let hit = dir * t;
                    let off_surface = hit.distance(capsule.closest_on_axis(hit)) - 6.0;
                    assert!(off_surface.abs() < 1e-2, "pixel {x},{y}: {off_surface}");
                }
            }
        }
    }
}
