//! The synthetic webcam: a level-roll pinhole camera looking at the subject.
//!
//! World frame (subject space): cm, Y up, the floor is `y = 0`, the subject
//! stands at the origin facing +Z (towards the camera), so the subject's left
//! is +X. Camera frame (OpenCV convention): cm, origin at the optical centre,
//! x right, y down, z forward along the optical axis.

use glam::{Mat3A, Vec2, Vec3, Vec3A};

/// A pinhole camera with square pixels and no distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length in pixels (same for x and y).
    pub focal_px: f32,
    /// Principal point in pixels (x right, y down, origin at the top-left
    /// pixel corner).
    pub principal_point_px: Vec2,
    /// Optical centre in world coordinates (cm).
    pub eye_in_world: Vec3,
    /// Rows are the camera's x, y, z axes expressed in world coordinates.
    camera_from_world_rotation: Mat3A,
}

impl Camera {
    /// A camera at `eye_in_world` whose optical axis passes through
    /// `target_in_world`, with no roll (image x stays horizontal), and a
    /// vertical field of view of `vertical_fov_deg`.
    pub fn looking_at(
        width: u32,
        height: u32,
        vertical_fov_deg: f32,
        eye_in_world: Vec3,
        target_in_world: Vec3,
    ) -> Camera {
        let z_axis = (target_in_world - eye_in_world).normalize();
        let x_axis = z_axis.cross(Vec3::Y).normalize();
        let y_axis = z_axis.cross(x_axis);
        let camera_from_world_rotation =
            Mat3A::from_cols(x_axis.into(), y_axis.into(), z_axis.into()).transpose();
        let half_fov_rad = 0.5 * vertical_fov_deg.to_radians();
        Camera {
            width,
            height,
            focal_px: 0.5 * height as f32 / half_fov_rad.tan(),
            principal_point_px: Vec2::new(0.5 * width as f32, 0.5 * height as f32),
            eye_in_world,
            camera_from_world_rotation,
        }
    }

    /// A world point (cm) in camera coordinates (cm).
    pub fn camera_from_world(&self, point_in_world: Vec3) -> Vec3 {
        Vec3::from(
            self.camera_from_world_rotation * Vec3A::from(point_in_world - self.eye_in_world),
        )
    }

    /// A world direction in camera coordinates.
    pub fn camera_from_world_direction(&self, direction_in_world: Vec3) -> Vec3 {
        Vec3::from(self.camera_from_world_rotation * Vec3A::from(direction_in_world))
    }

    /// Pixel coordinates of a camera-space point, `None` behind the camera.
    pub fn project(&self, point_in_camera: Vec3) -> Option<Vec2> {
        (point_in_camera.z > 0.0).then(|| {
            self.principal_point_px
                + self.focal_px * Vec2::new(point_in_camera.x, point_in_camera.y)
                    / point_in_camera.z
        })
    }

    /// Unit direction (camera frame) of the ray through the centre of pixel
    /// (x, y).
    pub fn ray_through_pixel(&self, x: u32, y: u32) -> Vec3 {
        let pixel_centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let on_plane = (pixel_centre - self.principal_point_px) / self.focal_px;
        Vec3::new(on_plane.x, on_plane.y, 1.0).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn front_camera() -> Camera {
        Camera::looking_at(
            640,
            480,
            40.0,
            Vec3::new(0.0, 100.0, 350.0),
            Vec3::new(0.0, 100.0, 0.0),
        )
    }

    #[test]
    fn target_projects_to_the_principal_point_and_axes_follow_opencv() {
        let cam = front_camera();
        let target = cam.camera_from_world(Vec3::new(0.0, 100.0, 0.0));
        assert!(
            (target - Vec3::new(0.0, 0.0, 350.0)).length() < 1e-3,
            "{target}"
        );
        // Subject's left (+X world) is image right; up is image up.
        let left = cam.camera_from_world(Vec3::new(10.0, 100.0, 0.0));
        assert!(left.x > 9.99 && left.y.abs() < 1e-4);
        let up = cam.camera_from_world(Vec3::new(0.0, 110.0, 0.0));
        assert!(up.y < -9.99);
        let p = cam.project(target).expect("in front");
        assert!((p - Vec2::new(320.0, 240.0)).length() < 1e-3);
    }

    #[test]
    fn projection_of_a_known_point() {
        let cam = front_camera();
        // f = 240 / tan(20 deg) = 659.39 px.
        assert!((cam.focal_px - 659.385).abs() < 0.01, "{}", cam.focal_px);
        let p = cam
            .project(Vec3::new(35.0, -17.5, 350.0))
            .expect("in front");
        assert!((p.x - (320.0 + 65.9385)).abs() < 0.01, "{p}");
        assert!((p.y - (240.0 - 32.969)).abs() < 0.01, "{p}");
        assert!(cam.project(Vec3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn pixel_ray_goes_back_through_the_projection() {
        let cam = front_camera();
        let point = Vec3::new(-40.0, 25.0, 300.0);
        let p = cam.project(point).expect("in front");
        let (x, y) = (p.x.floor() as u32, p.y.floor() as u32);
        let ray = cam.ray_through_pixel(x, y);
        let back = cam.project(ray * 300.0).expect("in front");
        assert!((back - Vec2::new(x as f32 + 0.5, y as f32 + 0.5)).length() < 1e-3);
    }
}
