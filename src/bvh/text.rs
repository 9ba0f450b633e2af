//! Writing a [`Bvh`] as text.

use std::fmt::Write as _;

use glam::Vec3;

use super::{Bvh, BvhJoint};

/// Joint indices depth-first from each root, children in index order: the
/// order in which a BVH file lists them (and so the motion column order).
/// Joints on a parent cycle are unreachable from any root and left out.
pub(crate) fn depth_first_order(joints: &[BvhJoint]) -> Vec<usize> {
    let mut order = Vec::with_capacity(joints.len());
    let mut stack: Vec<usize> = (0..joints.len())
        .rev()
        .filter(|&i| joints[i].parent.is_none())
        .collect();
    while let Some(index) = stack.pop() {
        order.push(index);
        stack.extend(
            (0..joints.len())
                .rev()
                .filter(|&c| joints[c].parent == Some(index) && c != index),
        );
    }
    order
}

fn write_vec3(out: &mut String, v: Vec3) {
    // `{}` on f32 is the shortest text that parses back to the same value.
    let _ = write!(out, "{} {} {}", v.x, v.y, v.z);
}

/// Writes the HIERARCHY section, the MOTION keyword excluded.
pub(crate) fn write_hierarchy(out: &mut String, joints: &[BvhJoint]) {
    out.push_str("HIERARCHY\n");
    let order = depth_first_order(joints);
    // Depth of each joint in the written order, to close blocks on the way up.
    let mut open: Vec<usize> = Vec::new();
    for &index in &order {
        let joint = &joints[index];
        while let Some(&top) = open.last() {
            if Some(top) == joint.parent {
                break;
            }
            open.pop();
            close_joint(out, joints, top, open.len());
        }
        let indent = "\t".repeat(open.len());
        let keyword = if joint.parent.is_none() {
            "ROOT"
        } else {
            "JOINT"
        };
        let _ = writeln!(out, "{indent}{keyword} {}", joint.name);
        let _ = writeln!(out, "{indent}{{");
        let _ = write!(out, "{indent}\tOFFSET ");
        write_vec3(out, joint.offset);
        let _ = write!(out, "\n{indent}\tCHANNELS {}", joint.channels.len());
        for channel in &joint.channels {
            out.push(' ');
            out.push_str(channel.name());
        }
        out.push('\n');
        open.push(index);
    }
    while let Some(top) = open.pop() {
        close_joint(out, joints, top, open.len());
    }
}

/// Writes the End Site (if any) and the closing brace of a joint at `depth`.
fn close_joint(out: &mut String, joints: &[BvhJoint], index: usize, depth: usize) {
    let indent = "\t".repeat(depth);
    if let Some(end) = joints[index].end_site {
        let _ = write!(out, "{indent}\tEnd Site\n{indent}\t{{\n{indent}\t\tOFFSET ");
        write_vec3(out, end);
        let _ = write!(out, "\n{indent}\t}}\n");
    }
    let _ = writeln!(out, "{indent}}}");
}

pub(crate) fn to_text(bvh: &Bvh) -> String {
    let mut out = String::new();
    write_hierarchy(&mut out, &bvh.joints);
    let _ = write!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}\n",
        bvh.frame_count(),
        bvh.frame_time_s
    );
    let order = depth_first_order(&bvh.joints);
    let starts: Vec<usize> = (0..bvh.joints.len())
        .map(|i| bvh.channel_start(i))
        .collect();
    for frame in &bvh.motion {
        let mut first = true;
        for &index in &order {
            let start = starts[index];
            for c in 0..bvh.joints[index].channels.len() {
                // A short hand-built frame is padded with zeros so the line
                // stays parseable.
                let value = frame.get(start + c).copied().unwrap_or(0.0);
                if !first {
                    out.push(' ');
                }
                first = false;
                let _ = write!(out, "{value}");
            }
        }
        out.push('\n');
    }
    out
}
