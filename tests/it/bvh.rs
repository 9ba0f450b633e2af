//! Integration tests: bvh.

use mocapd::bvh::{Bvh, Channel};

use crate::util::{shared_clip, shared_mocap_dir};

/// Every `.bvh` under `../shared/data/mocap/*/`, sorted.
fn shared_clips() -> Option<Vec<std::path::PathBuf>> {
    let Some(dir) = shared_mocap_dir() else {
        eprintln!("SKIPPED: ../shared/data/mocap is absent");
        return None;
    };
    let mut clips = Vec::new();
    for folder in std::fs::read_dir(&dir).expect("mocap dir lists") {
        let folder = folder.expect("dir entry").path();
        if !folder.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(&folder).expect("clip folder lists") {
            let path = file.expect("dir entry").path();
            if path.extension().is_some_and(|e| e == "bvh") {
                clips.push(path);
            }
        }
    }
    clips.sort();
    Some(clips)
}

#[test]
fn every_shared_clip_parses_and_round_trips() {
    let Some(clips) = shared_clips() else { return };
    assert_eq!(clips.len(), 20, "SOURCES.md lists 20 clips: {clips:?}");
    for path in &clips {
        let bvh = Bvh::read_file(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            bvh.joints.len() >= 17,
            "{}: {} joints",
            path.display(),
            bvh.joints.len()
        );
        assert!(bvh.frame_count() > 0, "{}", path.display());
        let width = bvh.channel_count();
        assert!(bvh.motion.iter().all(|f| f.len() == width));
        let again = Bvh::parse(&bvh.to_text(), "round trip").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again, bvh, "{} does not round-trip", path.display());
    }
}

#[test]
fn cmu_131_03_keeps_per_joint_rotation_orders() {
    let Some(path) = shared_clip("cmu/131_03_3dsmax.bvh") else {
        return;
    };
    let bvh = Bvh::read_file(&path).expect("parses");
    let orders: std::collections::HashSet<Vec<Channel>> = bvh
        .joints
        .iter()
        .map(|j| {
            j.channels
                .iter()
                .copied()
                .filter(|c| c.is_rotation())
                .collect()
        })
        .collect();
    use Channel::*;
    assert!(
        orders.contains(&vec![Zrotation, Yrotation, Xrotation]),
        "{orders:?}"
    );
    assert!(
        orders.contains(&vec![Zrotation, Xrotation, Yrotation]),
        "{orders:?}"
    );
    assert_eq!(bvh.frame_count(), 1102);
    assert!((bvh.frame_time_s - 0.0083333).abs() < 1e-9);
    // The Head End Site has zero length (SOURCES.md).
    let head = bvh.joint_index("Head").expect("Head joint");
    assert_eq!(bvh.joints[head].end_site, Some(glam::Vec3::ZERO));
}

/// Why position channels replace the offset: in Bandai files (6 channels on
/// every joint) the translation channels equal the offsets, so bone lengths
/// stay right only if the channels are used instead of the offset.
#[test]
fn bandai_translation_channels_equal_the_offsets() {
    let Some(path) = shared_clip("bandai/dataset-1_walk_normal_001.bvh") else {
        return;
    };
    let bvh = Bvh::read_file(&path).expect("parses");
    let spine = bvh.joint_index("Spine").expect("Spine joint");
    let hips = bvh.joint_index("Hips").expect("Hips joint");
    let start = bvh.channel_start(spine);
    assert_eq!(
        bvh.joints[spine].channels[..3],
        [Channel::Xposition, Channel::Yposition, Channel::Zposition]
    );
    for frame in [0, bvh.frame_count() / 2] {
        let values = &bvh.motion[frame][start..start + 3];
        let offset = bvh.joints[spine].offset;
        assert!(
            glam::Vec3::from_slice(values).abs_diff_eq(offset, 1e-3),
            "{values:?} vs {offset}"
        );
        let positions = bvh.world_positions(frame);
        let bone_cm = positions[spine].distance(positions[hips]);
        assert!(
            (bone_cm - offset.length()).abs() < 1e-3,
            "Hips-Spine {bone_cm} cm"
        );
    }
}
