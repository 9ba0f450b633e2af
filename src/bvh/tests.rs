//! Property and file tests of BVH text, the take writer and repair.

use glam::Vec3;
use proptest::prelude::*;

use super::*;

/// A random joint tree in depth-first order: each new joint hangs below a
/// joint on the path from the root to the previous joint, or starts a new
/// root (`None` choices).
fn tree_parents(choices: &[Option<u8>]) -> Vec<Option<usize>> {
    let mut parents: Vec<Option<usize>> = vec![None];
    for (i, choice) in choices.iter().enumerate() {
        let previous = i; // index of the previous joint
        let mut path = vec![previous];
        while let Some(p) = parents[*path.last().unwrap_or(&0)] {
            path.push(p);
        }
        parents.push(choice.map(|c| path[c as usize % path.len()]));
    }
    parents
}

fn finite() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1.0e4f32..1.0e4,
        -1.0f32..1.0,
        Just(0.0),
        Just(-0.0),
        Just(1.0e-7)
    ]
}

fn vec3() -> impl Strategy<Value = Vec3> {
    (finite(), finite(), finite()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn channels() -> impl Strategy<Value = Vec<Channel>> {
    proptest::sample::subsequence(Channel::ALL.to_vec(), 0..=6).prop_shuffle()
}

/// Random documents: random trees, channel orders (translations included),
/// end sites and motions.
fn any_bvh() -> impl Strategy<Value = Bvh> {
    let joints = proptest::collection::vec(
        (
            proptest::option::weighted(0.9, any::<u8>()),
            vec3(),
            channels(),
            proptest::option::of(vec3()),
        ),
        1..9,
    );
    (joints, 0.001f64..1.0)
        .prop_flat_map(|(joints, frame_time_s)| {
            let choices: Vec<Option<u8>> = joints.iter().skip(1).map(|j| j.0).collect();
            let parents = tree_parents(&choices);
            let joints: Vec<BvhJoint> = joints
                .into_iter()
                .zip(parents)
                .enumerate()
                .map(|(i, ((_, offset, channels, end_site), parent))| BvhJoint {
                    name: format!("joint_{i}"),
                    parent,
                    offset,
                    channels,
                    end_site,
                })
                .collect();
            let width: usize = joints.iter().map(|j| j.channels.len()).sum();
            // Without channels a motion line is blank, and blank lines hold
            // no frame (as in Blender), so such documents have no motion.
            let max_frames = if width == 0 { 0 } else { 5 };
            let motion = proptest::collection::vec(
                proptest::collection::vec(finite(), width),
                0..=max_frames,
            );
            (Just(joints), Just(frame_time_s), motion)
        })
        .prop_map(|(joints, frame_time_s, motion)| Bvh {
            joints,
            frame_time_s,
            motion,
        })
}

proptest! {
    #![proptest_config(crate::test_support::property_config(256))]

    #[test]
    fn to_text_parses_back_to_the_same_document(bvh in any_bvh()) {
        let text = bvh.to_text();
        let parsed = Bvh::parse(&text, "generated").map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(parsed, bvh);
    }

    #[test]
    fn take_writer_output_parses_back_within_the_printed_precision(bvh in any_bvh()) {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("take.bvh");
        let mut writer = TakeWriter::create(&path, &bvh).expect("create");
        for frame in &bvh.motion {
            writer.write_frame(frame).expect("write");
        }
        prop_assert_eq!(writer.finish().expect("finish"), bvh.frame_count() as u64);
        let parsed = Bvh::read_file(&path).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(&parsed.joints, &bvh.joints);
        prop_assert_eq!(parsed.frame_time_s, bvh.frame_time_s);
        prop_assert_eq!(parsed.frame_count(), bvh.frame_count());
        for (got, want) in parsed.motion.iter().flatten().zip(bvh.motion.iter().flatten()) {
            // Half the last printed decimal, plus f32 rounding of large values.
            let tolerance = 0.5e-4 + want.abs() * 2.0e-7;
            prop_assert!((got - want).abs() <= tolerance, "{} vs {}", got, want);
        }
    }
}

#[test]
fn compact_numbers_trim_zeros_and_negative_zero() {
    let cases = [
        (90.0, "90"),
        (-0.0, "0"),
        (-0.00001, "0"),
        (1.5, "1.5"),
        (-12.34567, "-12.3457"),
        (0.0001, "0.0001"),
    ];
    for (value, want) in cases {
        let mut out = String::new();
        write_compact(&mut out, value);
        assert_eq!(out, want, "{value}");
    }
}

/// A two-joint header at 10 fps (5 frames per flush).
fn header() -> Bvh {
    Bvh {
        joints: vec![
            BvhJoint {
                name: "Hips".into(),
                parent: None,
                offset: Vec3::new(0.0, 90.0, 0.0),
                channels: vec![
                    Channel::Xposition,
                    Channel::Yposition,
                    Channel::Zposition,
                    Channel::Zrotation,
                    Channel::Xrotation,
                    Channel::Yrotation,
                ],
                end_site: None,
            },
            BvhJoint {
                name: "Spine".into(),
                parent: Some(0),
                offset: Vec3::new(0.0, 10.0, 0.0),
                channels: vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation],
                end_site: Some(Vec3::new(0.0, 20.0, 0.0)),
            },
        ],
        frame_time_s: 0.1,
        motion: Vec::new(),
    }
}

fn frame(i: usize) -> Vec<f32> {
    (0..9).map(|c| (i * 10 + c) as f32 + 0.25).collect()
}

#[test]
fn writer_flushes_within_the_interval_and_a_killed_take_is_repaired() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("take.bvh");
    let mut writer = TakeWriter::create(&path, &header()).expect("create");
    let frames_per_flush = (FLUSH_INTERVAL.as_secs_f64() / 0.1).ceil() as usize;
    for i in 0..frames_per_flush {
        writer.write_frame(&frame(i)).expect("write");
    }
    // What a crash right now would leave on disk.
    let on_disk = std::fs::read_to_string(&path).expect("read");
    let crashed = dir.path().join("crashed.bvh");
    // Cut in the middle of a line the process was writing.
    std::fs::write(&crashed, format!("{on_disk}1.25 2.5 3")).expect("write crash copy");
    assert!(matches!(
        Bvh::read_file(&crashed),
        Err(BvhError::ValueCount { .. })
    ));

    let report = repair(&crashed).expect("repairable");
    assert_eq!(report.frames_declared, 0);
    assert_eq!(report.frames_kept, frames_per_flush);
    assert!(report.dropped_partial_line && report.changed());
    let repaired = Bvh::read_file(&crashed).expect("repaired take parses");
    assert_eq!(repaired.frame_count(), frames_per_flush);
    assert_eq!(
        repaired.motion[frames_per_flush - 1],
        frame(frames_per_flush - 1)
    );
    let backup = report.backup.expect("backup kept");
    assert!(std::fs::read_to_string(&backup)
        .expect("backup")
        .ends_with("1.25 2.5 3"));

    // Repairing a consistent file changes nothing.
    let again = repair(&crashed).expect("consistent");
    assert!(!again.changed() && !again.dropped_partial_line);

    // The live writer still finishes with the exact count.
    writer.write_frame(&frame(99)).expect("write");
    assert_eq!(
        writer.finish().expect("finish"),
        frames_per_flush as u64 + 1
    );
    let finished = Bvh::read_file(&path).expect("parses");
    assert_eq!(finished.frame_count(), frames_per_flush + 1);
    assert!(!repair(&path).expect("consistent").changed());
}

#[test]
fn dropping_a_writer_finishes_the_take() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dropped.bvh");
    {
        let mut writer = TakeWriter::create(&path, &header()).expect("create");
        for i in 0..3 {
            writer.write_frame(&frame(i)).expect("write");
        }
    }
    let bvh = Bvh::read_file(&path).expect("parses");
    assert_eq!(bvh.frame_count(), 3);
    let text = std::fs::read_to_string(&path).expect("read");
    assert!(text.contains(&format!("Frames: {:<FRAMES_FIELD_WIDTH$}\n", 3)));
}

#[test]
fn writer_rejects_frames_of_the_wrong_shape() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("take.bvh");
    let mut writer = TakeWriter::create(&path, &header()).expect("create");
    let err = writer.write_frame(&[1.0; 8]).expect_err("8 values");
    assert!(matches!(
        err,
        BvhError::FrameWidth {
            expected: 9,
            found: 8,
            ..
        }
    ));
    assert!(err.to_string().contains("take.bvh"), "{err}");
    let mut values = frame(0);
    values[4] = f32::NAN;
    assert!(matches!(
        writer.write_frame(&values),
        Err(BvhError::NonFiniteValue { index: 4, .. })
    ));
    assert_eq!(writer.finish().expect("finish"), 0);

    let mut bad_rate = header();
    bad_rate.frame_time_s = 0.0;
    let bad = dir.path().join("bad.bvh");
    let err = TakeWriter::create(&bad, &bad_rate).expect_err("zero frame time");
    assert!(
        matches!(err, BvhError::BadFrameTime { line: 18, .. }),
        "{err:?}"
    );
    assert!(!bad.exists());
}

#[test]
fn hierarchy_text_and_motion_lines_make_the_stream_format() {
    let mut bvh = header();
    bvh.motion = vec![frame(0), frame(1)];
    let mut text = bvh.hierarchy_text();
    text.push_str("MOTION\nFrames: 2\nFrame Time: 0.1\n");
    for values in &bvh.motion {
        text.push_str(&motion_line(values));
    }
    assert_eq!(text, bvh.to_text());
    assert!(motion_line(&[1.0, -0.5]) == "1 -0.5\n");
}

#[test]
fn repair_drops_power_cut_zeros_and_refuses_other_damage() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut bvh = header();
    bvh.motion = (0..4).map(frame).collect();
    let text = bvh.to_text();

    let zeros = dir.path().join("zeros.bvh");
    let mut bytes = text.replace("Frames: 4", "Frames: 0").into_bytes();
    bytes.extend([0u8; 64]);
    std::fs::write(&zeros, &bytes).expect("write");
    let report = repair(&zeros).expect("repairable");
    assert_eq!((report.frames_kept, report.dropped_partial_line), (4, true));
    assert_eq!(Bvh::read_file(&zeros).expect("parses").motion, bvh.motion);

    let middle = dir.path().join("middle.bvh");
    let damaged = text.replacen("10.25 11.25", "10.25 x", 1);
    std::fs::write(&middle, damaged).expect("write");
    let err = repair(&middle).expect_err("damage in the middle");
    assert!(matches!(err, BvhError::Unrepairable { .. }), "{err:?}");
    assert!(err.to_string().contains("middle.bvh"), "{err}");

    let json = dir.path().join("init.json");
    std::fs::write(&json, "{\"frame\": 1}").expect("write");
    let err = repair(&json).expect_err("not a BVH");
    assert!(matches!(err, BvhError::NotBvh { .. }));
    assert!(err.to_string().contains("init.json"), "{err}");
    assert!(!dir.path().join("init.json.bak").exists());
}
