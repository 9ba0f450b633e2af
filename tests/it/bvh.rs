//! Integration tests: bvh.

use mocapd::bvh::{Bvh, Channel, TakeWriter};
use mocapd::skeleton::{InitPoints, Joint, Pose, Skeleton, JOINT_COUNT, ROTATION_EULER};

use crate::util::{shared_clip, shared_mocap_dir};

/// Every `.bvh` under `../shared/data/mocap/*/`, sorted.
fn shared_clips() -> Option<Vec<std::path::PathBuf>> {
    let dir = shared_mocap_dir()?;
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
    // 4 CMU, 23 Bandai, 7 ACCAD and 6 CMU (Daz conversion) clips: a clip
    // added to the data folder must be counted here, so that a folder that
    // went missing cannot pass unseen.
    let per_folder = |folder: &str| {
        clips
            .iter()
            .filter(|p| {
                p.parent()
                    .and_then(|d| d.file_name())
                    .is_some_and(|d| d == folder)
            })
            .count()
    };
    assert_eq!(
        [
            per_folder("cmu"),
            per_folder("bandai"),
            per_folder("accad"),
            per_folder("cmu-daz")
        ],
        [4, 23, 7, 6],
        "{clips:?}"
    );
    assert_eq!(clips.len(), 40, "{clips:?}");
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
}

#[test]
fn cmu_leeds_zero_length_end_sites_are_kept() {
    let Some(path) = shared_clip("cmu/02_01_leeds.bvh") else {
        return;
    };
    let bvh = Bvh::read_file(&path).expect("parses");
    let zero_ends = bvh
        .joints
        .iter()
        .filter(|j| j.end_site == Some(glam::Vec3::ZERO))
        .count();
    assert!(zero_ends >= 5, "{zero_ends} zero-length End Sites");
    let with_ends = bvh.joints.iter().filter(|j| j.end_site.is_some()).count();
    let ends = bvh.end_site_world_positions(0);
    assert_eq!(ends.iter().flatten().count(), with_ends);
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

/// A plausible initial pose in a 640×480 image: standing, arms out.
fn plausible_init_points() -> InitPoints {
    use Joint::*;
    let mut points = [glam::Vec2::ZERO; JOINT_COUNT];
    let table = [
        (Hips, 320.0, 230.0),
        (Spine, 320.5, 193.0),
        (Chest, 320.0, 157.0),
        (Neck, 320.0, 120.0),
        (Head, 321.0, 80.0),
        (LeftUpperArm, 356.0, 128.0),
        (LeftLowerArm, 410.0, 131.0),
        (LeftHand, 460.0, 133.0),
        (RightUpperArm, 285.0, 129.0),
        (RightLowerArm, 232.0, 130.0),
        (RightHand, 181.0, 132.0),
        (LeftUpperLeg, 338.0, 238.0),
        (LeftLowerLeg, 341.0, 320.0),
        (LeftFoot, 342.0, 400.0),
        (RightUpperLeg, 302.0, 238.0),
        (RightLowerLeg, 299.0, 319.0),
        (RightFoot, 298.0, 401.0),
    ];
    for (joint, x, y) in table {
        points[joint.index()] = glam::Vec2::new(x, y);
    }
    InitPoints {
        frame: 0,
        points_in_image: points,
    }
}

/// A nontrivial motion: the root wanders and every joint turns about all
/// three axes with its own phase.
fn wandering_pose(skeleton: &Skeleton, frame: usize) -> Pose {
    let t = frame as f32;
    let mut pose = Pose::rest(skeleton);
    pose.root_position_cm +=
        glam::Vec3::new(10.0 * (0.1 * t).sin(), 3.0 * (0.2 * t).cos(), 0.5 * t);
    for (j, rotation) in pose.local_rotations.iter_mut().enumerate() {
        let j = j as f32;
        let z = 25.0 * (0.15 * t + j).sin();
        let x = 20.0 * (0.11 * t + 2.0 * j).sin();
        let y = 30.0 * (0.13 * t + 0.5 * j).sin();
        *rotation = glam::Quat::from_euler(
            ROTATION_EULER,
            z.to_radians(),
            x.to_radians(),
            y.to_radians(),
        );
    }
    pose
}

/// Blender script: imports each `path::f1,f2` argument with the stock BVH
/// importer, keeping BVH axes and units, and prints frame count, bone names
/// and world bone heads at the listed frames as one JSON line.
const BLENDER_SCRIPT: &str = r#"
import builtins, json, sys
_open = builtins.open
def _open_without_u(file, mode="r", *args, **kwargs):
    # Python 3.11 rejects the importer's open(path, "rU").
    if isinstance(mode, str):
        mode = mode.replace("U", "")
    return _open(file, mode, *args, **kwargs)
builtins.open = _open_without_u
import bpy
results = []
for spec in sys.argv[sys.argv.index("--") + 1:]:
    path, frames = spec.rsplit("::", 1)
    before = set(bpy.data.objects)
    bpy.ops.import_anim.bvh(filepath=path, axis_forward="Y", axis_up="Z", global_scale=1.0,
                            use_fps_scale=False, frame_start=1, update_scene_duration=True)
    arm = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"][0]
    frame_count = len(arm.animation_data.action.fcurves[0].keyframe_points)
    heads = {}
    for f in [int(f) for f in frames.split(",")]:
        bpy.context.scene.frame_set(1 + f)
        heads[str(f)] = {pb.name: list(arm.matrix_world @ pb.head) for pb in arm.pose.bones}
    results.append({"frames": frame_count, "bones": [b.name for b in arm.data.bones], "heads": heads})
print("MOCAPD_JSON " + json.dumps(results))
"#;

/// Blender's world bone heads for `(path, frames)`; `None` when Blender is absent.
fn blender_import(specs: &[(&std::path::Path, &[usize])]) -> Option<Vec<serde_json::Value>> {
    let dir = tempfile::tempdir().expect("temp dir");
    let script = dir.path().join("import.py");
    std::fs::write(&script, BLENDER_SCRIPT).expect("write script");
    let mut command = std::process::Command::new("blender");
    command.args([
        "-b",
        "--factory-startup",
        "--python-exit-code",
        "1",
        "--python",
    ]);
    command.arg(&script).arg("--");
    for (path, frames) in specs {
        let frames: Vec<String> = frames.iter().map(|f| f.to_string()).collect();
        command.arg(format!("{}::{}", path.display(), frames.join(",")));
    }
    let output = match command.output() {
        Ok(output) => output,
        Err(e) => {
            assert!(
                !crate::util::blender_required(),
                "blender cannot run ({e}) and {} is set",
                crate::util::REQUIRE_BLENDER_VAR
            );
            eprintln!("SKIPPED: blender cannot run: {e}");
            return None;
        }
    };
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "blender failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("MOCAPD_JSON "))
        .unwrap_or_else(|| panic!("no result line in blender output:\n{stdout}"));
    Some(serde_json::from_str(line).expect("result JSON"))
}

fn head_at(result: &serde_json::Value, frame: usize, bone: &str) -> glam::Vec3 {
    let xyz = &result["heads"][frame.to_string()][bone];
    let c = |i: usize| {
        xyz[i]
            .as_f64()
            .unwrap_or_else(|| panic!("{bone} at {frame}: {xyz}")) as f32
    };
    glam::Vec3::new(c(0), c(1), c(2))
}

/// Largest accepted distance between Blender's bone heads and ours, cm
/// (the brief's bound; the values are written with 1e-4 precision).
const BLENDER_TOLERANCE_CM: f32 = 0.5;

#[test]
fn blender_imports_our_takes_and_agrees_on_positions() {
    let skeleton = Skeleton::from_init_points(&plausible_init_points(), 170.0).expect("skeleton");
    let dir = tempfile::tempdir().expect("temp dir");
    let take = dir.path().join("take.bvh");
    const FRAMES: usize = 36;
    let mut writer =
        TakeWriter::create(&take, &skeleton.to_bvh_hierarchy(1.0 / 30.0)).expect("create");
    let poses: Vec<Pose> = (0..FRAMES).map(|f| wandering_pose(&skeleton, f)).collect();
    for pose in &poses {
        writer.write_frame(&pose.to_bvh_values()).expect("write");
    }
    assert_eq!(writer.finish().expect("finish"), FRAMES as u64);
    let take_frames = [0, 17, FRAMES - 1];

    // A take killed mid-line (Frames: never patched), then repaired.
    let crashed = dir.path().join("crashed.bvh");
    const CRASHED_FRAMES: usize = 20;
    {
        let mut writer =
            TakeWriter::create(&crashed, &skeleton.to_bvh_hierarchy(1.0 / 30.0)).expect("create");
        for pose in &poses[..CRASHED_FRAMES] {
            writer.write_frame(&pose.to_bvh_values()).expect("write");
        }
        writer.flush().expect("flush");
        let mut on_disk = std::fs::read_to_string(&crashed).expect("read");
        on_disk.push_str("12.5 97.25 0.5 3.125 -4.");
        std::mem::forget(writer); // a killed process runs no Drop
        std::fs::write(&crashed, on_disk).expect("write the crash state");
    }
    let report = mocapd::bvh::repair(&crashed).expect("repairable");
    assert_eq!(
        (report.frames_declared, report.frames_kept),
        (0, CRASHED_FRAMES)
    );

    // Reference clips: Bandai has translation channels on every joint (do
    // they replace the offsets, as our forward kinematics assumes?); CMU
    // 131_03 mixes ZYX and ZXY rotation orders.
    let reference: Vec<std::path::PathBuf> = [
        "bandai/dataset-1_walk_normal_001.bvh",
        "cmu/131_03_3dsmax.bvh",
    ]
    .iter()
    .filter_map(|clip| shared_clip(clip))
    .collect();
    let reference_frames = [0, 100];
    let crashed_frames = [CRASHED_FRAMES - 1];
    let mut specs: Vec<(&std::path::Path, &[usize])> =
        vec![(&take, &take_frames), (&crashed, &crashed_frames)];
    for path in &reference {
        specs.push((path, &reference_frames));
    }
    let Some(results) = blender_import(&specs) else {
        return;
    };

    let ours = &results[0];
    assert_eq!(ours["frames"].as_u64(), Some(FRAMES as u64));
    let names: Vec<&str> = ours["bones"]
        .as_array()
        .expect("bones")
        .iter()
        .filter_map(|b| b.as_str())
        .collect();
    let want: Vec<&str> = Joint::ALL.iter().map(|j| j.name()).collect();
    assert_eq!(names, want);
    let mut worst_cm = 0.0f32;
    for frame in take_frames {
        let expected = skeleton.forward_kinematics(&poses[frame]);
        for joint in Joint::ALL {
            let got = head_at(ours, frame, joint.name());
            let error = got.distance(expected[joint.index()]);
            worst_cm = worst_cm.max(error);
            assert!(
                error < BLENDER_TOLERANCE_CM,
                "{joint} at frame {frame}: blender {got}, ours {}",
                expected[joint.index()]
            );
        }
    }
    eprintln!("take vs Blender: worst joint error {worst_cm:.5} cm");

    let repaired = &results[1];
    assert_eq!(repaired["frames"].as_u64(), Some(CRASHED_FRAMES as u64));
    let last = CRASHED_FRAMES - 1;
    let expected = skeleton.forward_kinematics(&poses[last]);
    for joint in Joint::ALL {
        let error = head_at(repaired, last, joint.name()).distance(expected[joint.index()]);
        assert!(
            error < BLENDER_TOLERANCE_CM,
            "repaired take: {joint} off by {error} cm"
        );
    }

    for (path, theirs) in reference.iter().zip(&results[2..]) {
        let bvh = Bvh::read_file(path).expect("parses");
        assert_eq!(theirs["frames"].as_u64(), Some(bvh.frame_count() as u64));
        let mut worst = 0.0f32;
        for frame in reference_frames {
            let positions = bvh.world_positions(frame);
            for (joint, position) in bvh.joints.iter().zip(&positions) {
                let error = head_at(theirs, frame, &joint.name).distance(*position);
                worst = worst.max(error);
                assert!(
                    error < BLENDER_TOLERANCE_CM,
                    "{}: {} at frame {frame}: {error} file units",
                    path.display(),
                    joint.name
                );
            }
        }
        eprintln!(
            "{} vs Blender: worst joint error {worst:.5} file units",
            path.display()
        );
    }
}

/// A take written by `mocapd convert` from a synthetic recording (solved
/// motion, not a made-up pose sequence) imports in Blender with its frame
/// count and names, and Blender's joints agree with our forward
/// kinematics of the same file.
#[test]
fn blender_imports_a_converted_take_and_agrees_with_our_fk() {
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = dir.path().join("rec");
    let rec_s = rec.to_str().expect("utf-8");
    let out = crate::util::mocapd(&[
        "synth",
        "--out",
        rec_s,
        "--size",
        "320x240",
        "--max-frames",
        "75",
    ]);
    assert!(
        out.status.success(),
        "synth: {}",
        crate::util::stderr_of(&out)
    );
    let take = dir.path().join("take.bvh");
    let out = crate::util::mocapd(&[
        "convert",
        rec.join("video.mp4").to_str().expect("utf-8"),
        "--init",
        rec.join("init.json").to_str().expect("utf-8"),
        "--out",
        take.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "convert: {}",
        crate::util::stderr_of(&out)
    );
    let parsed = mocapd::bvh::Bvh::read_file(&take).expect("take parses");
    let frames = parsed.frame_count();
    assert_eq!(frames, 60, "75 frames from the initial frame 15 on");
    let check = [0, frames / 2, frames - 1];
    let Some(results) = blender_import(&[(&take, &check)]) else {
        return;
    };
    let result = &results[0];
    assert_eq!(result["frames"].as_u64(), Some(frames as u64));
    let mut worst_cm = 0.0f32;
    for frame in check {
        let ours = parsed.world_positions(frame);
        for joint in Joint::ALL {
            let index = parsed.joint_index(joint.name()).expect("joint");
            let error = head_at(result, frame, joint.name()).distance(ours[index]);
            worst_cm = worst_cm.max(error);
            assert!(
                error < BLENDER_TOLERANCE_CM,
                "{joint} at frame {frame}: {error} cm"
            );
        }
    }
    eprintln!("converted take vs Blender: worst joint error {worst_cm:.5} cm");
}

/// The studio page's BVH reader: `src/web/tools/bvh_positions.mjs` runs
/// three.js's `BVHLoader` (from `src/web/node_modules`, `npm ci --prefix src/web`)
/// and prints world joint positions per frame. `None` (with a message) when
/// node or three.js is absent, unless [`crate::util::blender_required`]:
/// CI installs both with Blender.
fn threejs_positions(path: &std::path::Path, frames: &[usize]) -> Option<serde_json::Value> {
    let root = crate::util::repo_root();
    let three = root.join("src/web/node_modules/three/package.json");
    let skip = |why: String| {
        assert!(
            !crate::util::blender_required(),
            "{why} and {} is set (bash .ci/setup installs node and runs npm ci --prefix src/web)",
            crate::util::REQUIRE_BLENDER_VAR
        );
        eprintln!("SKIPPED: {why}");
    };
    if !three.is_file() {
        skip(format!(
            "{} is absent (npm ci --prefix src/web)",
            three.display()
        ));
        return None;
    }
    let frames: Vec<String> = frames.iter().map(|f| f.to_string()).collect();
    let output = match std::process::Command::new("node")
        .arg(root.join("src/web/tools/bvh_positions.mjs"))
        .arg(path)
        .args(["--frames", &frames.join(",")])
        .output()
    {
        Ok(output) => output,
        Err(e) => {
            skip(format!("node cannot run ({e})"));
            return None;
        }
    };
    assert!(
        output.status.success(),
        "bvh_positions.mjs failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    Some(serde_json::from_slice(&output.stdout).expect("bvh_positions.mjs prints JSON"))
}

fn threejs_position_at(result: &serde_json::Value, frame: usize, joint: &str) -> glam::Vec3 {
    let xyz = &result["positions"][frame.to_string()][joint];
    let c = |i: usize| {
        xyz[i]
            .as_f64()
            .unwrap_or_else(|| panic!("three.js: {joint} at {frame}: {xyz}")) as f32
    };
    glam::Vec3::new(c(0), c(1), c(2))
}

/// Largest accepted distance between a joint as three.js's `BVHLoader`
/// places it and as Blender's importer does (issue 17: "within 0.1 cm").
const THREEJS_BLENDER_TOLERANCE_CM: f32 = 0.1;

/// A take loads the same in a browser as in Blender: every frame's 17 joint
/// positions, the root included, agree between three.js's `BVHLoader` and
/// Blender's importer (and our forward kinematics) within 0.1 cm. A root
/// `OFFSET` other than 0 0 0 fails this: three.js adds it to the position
/// channels, Blender does not. Two takes: one converted from a synthetic
/// recording (solved motion) and one written with every joint turning about
/// all three axes while the root wanders (so that a rotation-order mismatch
/// cannot hide).
#[test]
fn threejs_and_blender_agree_on_takes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = dir.path().join("rec");
    let rec_s = rec.to_str().expect("utf-8");
    let out = crate::util::mocapd(&[
        "synth",
        "--out",
        rec_s,
        "--size",
        "320x240",
        "--max-frames",
        "75",
    ]);
    assert!(
        out.status.success(),
        "synth: {}",
        crate::util::stderr_of(&out)
    );
    let converted = dir.path().join("converted.bvh");
    let out = crate::util::mocapd(&[
        "convert",
        rec.join("video.mp4").to_str().expect("utf-8"),
        "--init",
        rec.join("init.json").to_str().expect("utf-8"),
        "--out",
        converted.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "convert: {}",
        crate::util::stderr_of(&out)
    );

    let skeleton = Skeleton::from_init_points(&plausible_init_points(), 170.0).expect("skeleton");
    let wandering = dir.path().join("wandering.bvh");
    const FRAMES: usize = 36;
    let mut writer =
        TakeWriter::create(&wandering, &skeleton.to_bvh_hierarchy(1.0 / 30.0)).expect("create");
    for frame in 0..FRAMES {
        writer
            .write_frame(&wandering_pose(&skeleton, frame).to_bvh_values())
            .expect("write");
    }
    assert_eq!(writer.finish().expect("finish"), FRAMES as u64);

    let takes = [converted, wandering];
    let parsed: Vec<Bvh> = takes
        .iter()
        .map(|t| Bvh::read_file(t).expect("take parses"))
        .collect();
    let all_frames: Vec<Vec<usize>> = parsed
        .iter()
        .map(|b| (0..b.frame_count()).collect())
        .collect();
    for (take, bvh) in takes.iter().zip(&parsed) {
        assert_eq!(
            bvh.joints[0].offset,
            glam::Vec3::ZERO,
            "{}: the root's OFFSET must be 0 0 0",
            take.display()
        );
    }
    let Some(three) = takes
        .iter()
        .zip(&all_frames)
        .map(|(take, frames)| threejs_positions(take, frames))
        .collect::<Option<Vec<_>>>()
    else {
        return;
    };
    let specs: Vec<(&std::path::Path, &[usize])> = takes
        .iter()
        .zip(&all_frames)
        .map(|(t, f)| (t.as_path(), f.as_slice()))
        .collect();
    let Some(blender) = blender_import(&specs) else {
        return;
    };

    for (((take, bvh), three), blender) in takes.iter().zip(&parsed).zip(&three).zip(&blender) {
        assert_eq!(
            three["frames"].as_u64(),
            Some(bvh.frame_count() as u64),
            "{}: three.js frame count",
            take.display()
        );
        assert_eq!(
            blender["frames"].as_u64(),
            Some(bvh.frame_count() as u64),
            "{}: Blender frame count",
            take.display()
        );
        let (mut worst_blender, mut worst_ours) = (0.0f32, 0.0f32);
        for frame in 0..bvh.frame_count() {
            let ours = bvh.world_positions(frame);
            for joint in Joint::ALL {
                let name = joint.name();
                let in_three = threejs_position_at(three, frame, name);
                let in_blender = head_at(blender, frame, name);
                let to_blender = in_three.distance(in_blender);
                let to_ours = in_three.distance(ours[bvh.joint_index(name).expect("joint")]);
                worst_blender = worst_blender.max(to_blender);
                worst_ours = worst_ours.max(to_ours);
                assert!(
                    to_blender < THREEJS_BLENDER_TOLERANCE_CM,
                    "{}: {name} at frame {frame}: three.js {in_three}, Blender {in_blender}",
                    take.display()
                );
                assert!(
                    to_ours < THREEJS_BLENDER_TOLERANCE_CM,
                    "{}: {name} at frame {frame}: three.js {in_three}, ours {}",
                    take.display(),
                    ours[bvh.joint_index(name).expect("joint")]
                );
            }
        }
        eprintln!(
            "{}: {} frames, three.js vs Blender worst joint {worst_blender:.5} cm, vs ours {worst_ours:.5} cm",
            take.file_name().and_then(|n| n.to_str()).unwrap_or("take"),
            bvh.frame_count()
        );
    }
}
