//! Forward kinematics of a [`Bvh`] (conventions in the module docs of
//! [`crate::bvh`]).

use glam::{Affine3A, Quat, Vec3};

use super::{Bvh, BvhJoint, Channel};

/// Local transform of one joint from its channel values.
fn parent_from_joint(joint: &BvhJoint, values: &[f32]) -> Affine3A {
    let has_position = joint.channels.iter().any(|c| !c.is_rotation());
    // Position channels replace the offset, as in Blender's importer.
    let mut translation = if has_position {
        Vec3::ZERO
    } else {
        joint.offset
    };
    let mut rotation = Quat::IDENTITY;
    for (channel, &value) in joint.channels.iter().zip(values) {
        match channel {
            Channel::Xposition => translation.x = value,
            Channel::Yposition => translation.y = value,
            Channel::Zposition => translation.z = value,
            // File order is the order of the matrix product (intrinsic).
            Channel::Xrotation => rotation *= Quat::from_rotation_x(value.to_radians()),
            Channel::Yrotation => rotation *= Quat::from_rotation_y(value.to_radians()),
            Channel::Zrotation => rotation *= Quat::from_rotation_z(value.to_radians()),
        }
    }
    Affine3A::from_rotation_translation(rotation, translation)
}

impl Bvh {
    /// World transform of each joint for one motion line `values` (channels
    /// of all joints concatenated; missing trailing values count as 0).
    /// Joint `i`'s world transform is its parent's times its local
    /// `translate(offset or position channels) * rotation`.
    pub fn world_from_joint_for(&self, values: &[f32]) -> Vec<Affine3A> {
        let mut worlds: Vec<Affine3A> = Vec::with_capacity(self.joints.len());
        let mut start = 0;
        let mut padded = Vec::new();
        for joint in &self.joints {
            let end = start + joint.channels.len();
            let joint_values = match values.get(start..end) {
                Some(v) => v,
                None => {
                    padded.clear();
                    padded.extend((start..end).map(|i| values.get(i).copied().unwrap_or(0.0)));
                    &padded[..]
                }
            };
            let local = parent_from_joint(joint, joint_values);
            // Parents come first in a parsed Bvh; a hand-built one that breaks
            // this gets its joint placed relative to the world instead.
            let world_from_parent = joint
                .parent
                .and_then(|p| worlds.get(p))
                .copied()
                .unwrap_or(Affine3A::IDENTITY);
            worlds.push(world_from_parent * local);
            start = end;
        }
        worlds
    }

    /// World transform of each joint at `frame` (clamped to the last frame;
    /// with no motion at all, every channel counts as 0).
    pub fn world_from_joint(&self, frame: usize) -> Vec<Affine3A> {
        let values = self
            .motion
            .get(frame.min(self.motion.len().saturating_sub(1)))
            .map_or(&[][..], |v| &v[..]);
        self.world_from_joint_for(values)
    }

    /// World position of each joint at `frame` (see [`Bvh::world_from_joint`]).
    pub fn world_positions(&self, frame: usize) -> Vec<Vec3> {
        self.world_from_joint(frame)
            .iter()
            .map(|w| Vec3::from(w.translation))
            .collect()
    }

    /// World position of each joint's End Site at `frame`, `None` for joints
    /// without one.
    pub fn end_site_world_positions(&self, frame: usize) -> Vec<Option<Vec3>> {
        self.world_from_joint(frame)
            .iter()
            .zip(&self.joints)
            .map(|(w, j)| j.end_site.map(|e| w.transform_point3(e)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;

    fn two_joint_bvh(root_channels: Vec<Channel>, values: Vec<f32>) -> Bvh {
        Bvh {
            joints: vec![
                BvhJoint {
                    name: "root".into(),
                    parent: None,
                    offset: Vec3::new(1.0, 2.0, 3.0),
                    channels: root_channels,
                    end_site: None,
                },
                BvhJoint {
                    name: "child".into(),
                    parent: Some(0),
                    offset: Vec3::new(0.0, 10.0, 0.0),
                    channels: vec![],
                    end_site: Some(Vec3::new(5.0, 0.0, 0.0)),
                },
            ],
            frame_time_s: 1.0 / 30.0,
            motion: vec![values],
        }
    }

    #[test]
    fn rotation_channels_multiply_in_file_order() {
        use Channel::*;
        let bvh = two_joint_bvh(
            vec![Zrotation, Xrotation, Yrotation],
            vec![30.0, 40.0, 50.0],
        );
        let expected = Mat3::from_rotation_z(30f32.to_radians())
            * Mat3::from_rotation_x(40f32.to_radians())
            * Mat3::from_rotation_y(50f32.to_radians());
        let child = bvh.world_positions(0)[1];
        let want = Vec3::new(1.0, 2.0, 3.0) + expected * Vec3::new(0.0, 10.0, 0.0);
        assert!(child.abs_diff_eq(want, 1e-4), "{child} vs {want}");
        let end = bvh.end_site_world_positions(0)[1].expect("child has an end site");
        let want_end = want + expected * Vec3::new(5.0, 0.0, 0.0);
        assert!(end.abs_diff_eq(want_end, 1e-4), "{end} vs {want_end}");
        assert_eq!(bvh.end_site_world_positions(0)[0], None);
    }

    #[test]
    fn position_channels_replace_the_offset() {
        use Channel::*;
        let bvh = two_joint_bvh(
            vec![Xposition, Yposition, Zposition, Yrotation],
            vec![7.0, 8.0, 9.0, 90.0],
        );
        let positions = bvh.world_positions(0);
        assert!(positions[0].abs_diff_eq(Vec3::new(7.0, 8.0, 9.0), 1e-5));
        assert!(positions[1].abs_diff_eq(Vec3::new(7.0, 18.0, 9.0), 1e-4));
        // Rotation about Y turns the +X end site toward −Z.
        let end = bvh.end_site_world_positions(0)[1].expect("end site");
        assert!(end.abs_diff_eq(Vec3::new(7.0, 18.0, 4.0), 1e-4), "{end}");
    }

    #[test]
    fn frames_past_the_end_are_clamped_and_short_lines_padded() {
        use Channel::*;
        let bvh = two_joint_bvh(vec![Xposition, Yposition, Zposition], vec![4.0]);
        assert_eq!(bvh.world_positions(99), bvh.world_positions(0));
        assert!(bvh.world_positions(0)[0].abs_diff_eq(Vec3::new(4.0, 0.0, 0.0), 1e-6));
    }
}
