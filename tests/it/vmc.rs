//! Integration tests of the VMC sender (README, File formats: VMC), loopback only: a UDP
//! receiver on 127.0.0.1:0 decodes what `VmcSender` sends with rosc.
//! Every receive has a timeout, so no test hangs.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use glam::{Quat, Vec3};
use mocapd::output::vmc::{
    BONE_ADDRESS, DEFAULT_MAX_DATAGRAM_BYTES, OK_ADDRESS, ROOT_ADDRESS, ROOT_NAME, TIME_ADDRESS,
};
use mocapd::output::{VmcConfig, VmcError, VmcSender};
use mocapd::skeleton::{Joint, Pose, Skeleton, JOINT_COUNT};
use rosc::{OscMessage, OscPacket, OscType};

/// Longest wait for a frame's datagrams on loopback.
const RECEIVE_DEADLINE: Duration = Duration::from_secs(5);
/// How long "nothing more arrives" is watched for.
const QUIET_PERIOD: Duration = Duration::from_millis(300);
const EPS: f32 = 1e-5;

/// The canonical synthetic T-pose subject (170 cm).
fn skeleton() -> Skeleton {
    mocapd::skeleton::synthetic_skeleton().expect("synthetic skeleton")
}

fn receiver() -> (UdpSocket, SocketAddr) {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("bind loopback receiver");
    let addr = socket.local_addr().expect("receiver address");
    (socket, addr)
}

fn flatten(packet: OscPacket, out: &mut Vec<OscMessage>) {
    match packet {
        OscPacket::Message(m) => out.push(m),
        OscPacket::Bundle(b) => b.content.into_iter().for_each(|p| flatten(p, out)),
    }
}

/// Datagrams received until `done` holds for the messages so far, then
/// until nothing more arrives for `QUIET_PERIOD`; panics at the deadline.
fn receive(socket: &UdpSocket, done: impl Fn(&[OscMessage]) -> bool) -> Received {
    let mut received = Received::default();
    let start = Instant::now();
    let mut buf = vec![0u8; 65_536];
    loop {
        let quiet = done(&received.messages);
        let timeout = if quiet {
            QUIET_PERIOD
        } else {
            RECEIVE_DEADLINE
                .checked_sub(start.elapsed())
                .filter(|t| !t.is_zero())
                .unwrap_or_else(|| panic!("VMC: deadline passed, got {:?}", received.messages))
        };
        socket.set_read_timeout(Some(timeout)).expect("set timeout");
        match socket.recv(&mut buf) {
            Ok(n) => {
                received.datagram_sizes.push(n);
                let (rest, packet) = rosc::decoder::decode_udp(&buf[..n]).expect("valid OSC");
                assert!(rest.is_empty(), "trailing bytes after an OSC packet");
                flatten(packet, &mut received.messages);
            }
            Err(e) if quiet && is_timeout(&e) => return received,
            Err(e) => panic!("VMC receive: {e} after {:?}", received.messages),
        }
    }
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

#[derive(Debug, Default)]
struct Received {
    messages: Vec<OscMessage>,
    datagram_sizes: Vec<usize>,
}

fn count(messages: &[OscMessage], address: &str) -> usize {
    messages.iter().filter(|m| m.addr == address).count()
}

fn floats(message: &OscMessage) -> Vec<f32> {
    message
        .args
        .iter()
        .filter_map(|a| a.clone().float())
        .collect()
}

fn name(message: &OscMessage) -> String {
    message.args[0].clone().string().expect("name argument")
}

/// Transform message `(name, p.x, p.y, p.z, q.x, q.y, q.z, q.w)` as values.
fn transform(message: &OscMessage) -> (String, Vec3, Quat) {
    assert_eq!(message.args.len(), 8, "{message:?}");
    let f = floats(message);
    assert_eq!(f.len(), 7, "{message:?}");
    (
        name(message),
        Vec3::new(f[0], f[1], f[2]),
        Quat::from_xyzw(f[3], f[4], f[5], f[6]),
    )
}

fn bone(messages: &[OscMessage], joint: Joint) -> &OscMessage {
    messages
        .iter()
        .find(|m| m.addr == BONE_ADDRESS && name(m) == joint.name())
        .unwrap_or_else(|| panic!("no Bone/Pos for {}", joint.name()))
}

#[test]
fn one_pose_decodes_into_the_vmc_messages_with_unity_frame_values() {
    let (socket, addr) = receiver();
    let skeleton = skeleton();
    let mut pose = Pose::rest(&skeleton);
    // Hips moved 12 cm to the subject's left, 5 cm down, 30 cm forward.
    let hips_rest_cm = skeleton.rest_offsets_cm[Joint::Hips.index()];
    pose.root_position_cm = hips_rest_cm + Vec3::new(12.0, -5.0, 30.0);
    // Left upper arm raised 40° sideways: Rz(+40°) in our frame.
    let raise = 40f32.to_radians();
    pose.local_rotations[Joint::LeftUpperArm.index()] = Quat::from_rotation_z(raise);
    let time_s = 1.25;

    let mut sender = VmcSender::new(addr, &VmcConfig::default()).expect("sender");
    sender.send(&skeleton, &pose, time_s).expect("send");
    let got = receive(&socket, |m| count(m, TIME_ADDRESS) == 1);
    let messages = &got.messages;

    // Addresses, order and counts: root first, 17 bones, then OK and T.
    assert_eq!(messages.len(), 1 + JOINT_COUNT + 2, "{messages:?}");
    assert_eq!(messages[0].addr, ROOT_ADDRESS);
    assert_eq!(count(messages, BONE_ADDRESS), JOINT_COUNT);
    assert_eq!(messages[JOINT_COUNT + 1].addr, OK_ADDRESS);
    assert_eq!(messages[JOINT_COUNT + 2].addr, TIME_ADDRESS);
    let bone_names: Vec<String> = messages[1..=JOINT_COUNT].iter().map(name).collect();
    let joint_names: Vec<String> = Joint::ALL.iter().map(|j| j.name().to_owned()).collect();
    assert_eq!(bone_names, joint_names);
    assert_eq!(messages[JOINT_COUNT + 1].args, vec![OscType::Int(1)]);
    assert_eq!(messages[JOINT_COUNT + 2].args, vec![OscType::Float(1.25)]);

    // Root: the translation from rest in metres, X mirrored.
    let (root_name, root_position, root_rotation) = transform(&messages[0]);
    assert_eq!(root_name, ROOT_NAME);
    assert!(
        root_position.abs_diff_eq(Vec3::new(-0.12, -0.05, 0.30), EPS),
        "{root_position}"
    );
    assert!(root_rotation.abs_diff_eq(Quat::IDENTITY, EPS));

    // LeftUpperArm: Rz(+40°) = (0, 0, sin 20°, cos 20°) comes back as
    // (0, 0, −sin 20°, cos 20°), which lifts the avatar's left arm (−X in
    // Unity) upward.
    let (_, arm_position, arm_rotation) = transform(bone(messages, Joint::LeftUpperArm));
    let half = 20f32.to_radians();
    let expected = Quat::from_xyzw(0.0, 0.0, -half.sin(), half.cos());
    assert!(
        arm_rotation.abs_diff_eq(expected, EPS),
        "{arm_rotation} vs {expected}"
    );
    let lifted = arm_rotation * Vec3::NEG_X;
    assert!(
        lifted.abs_diff_eq(Vec3::new(-raise.cos(), raise.sin(), 0.0), EPS),
        "{lifted}"
    );
    // Its position is the shoulder offset from the chest: to the avatar's
    // left, i.e. negative Unity X, in metres.
    let shoulder_cm = skeleton.rest_offsets_cm[Joint::LeftUpperArm.index()];
    assert!(shoulder_cm.x > 0.0);
    let expected_position = Vec3::new(-shoulder_cm.x, shoulder_cm.y, shoulder_cm.z) * 0.01;
    assert!(
        arm_position.abs_diff_eq(expected_position, EPS),
        "{arm_position}"
    );

    // Every other bone is at rest: identity rotation, its offset in metres.
    for joint in Joint::ALL {
        let (_, position, rotation) = transform(bone(messages, joint));
        let offset_cm = skeleton.rest_offsets_cm[joint.index()];
        let length_m = offset_cm.length() * 0.01;
        assert!(
            (position.length() - length_m).abs() < EPS,
            "{joint}: {position} vs {length_m} m"
        );
        assert!(
            (position.x + offset_cm.x * 0.01).abs() < EPS,
            "{joint}: X not mirrored"
        );
        if joint != Joint::LeftUpperArm {
            assert!(
                rotation.abs_diff_eq(Quat::IDENTITY, EPS),
                "{joint}: {rotation}"
            );
        }
    }

    // The whole frame is one bundle under the default Ethernet-sized limit,
    // so a receiver applies it atomically.
    assert_eq!(got.datagram_sizes.len(), 1, "{:?}", got.datagram_sizes);
    assert!(got.datagram_sizes[0] <= DEFAULT_MAX_DATAGRAM_BYTES);
    assert_eq!(sender.stats().frames_sent, 1);
    assert_eq!(sender.stats().send_errors, 0);
    assert_eq!(
        sender.stats().datagrams_sent,
        got.datagram_sizes.len() as u64
    );
}

#[test]
fn small_datagrams_split_the_frame_but_lose_no_message() {
    let (socket, addr) = receiver();
    let skeleton = skeleton();
    let cfg = VmcConfig {
        max_datagram_bytes: 256,
        ..VmcConfig::default()
    };
    let mut sender = VmcSender::new(addr, &cfg).expect("sender");
    sender
        .send(&skeleton, &Pose::rest(&skeleton), 0.0)
        .expect("send");
    let got = receive(&socket, |m| count(m, TIME_ADDRESS) == 1);
    assert!(got.datagram_sizes.len() > 1);
    assert!(
        got.datagram_sizes.iter().all(|&s| s <= 256),
        "{:?}",
        got.datagram_sizes
    );
    assert_eq!(count(&got.messages, BONE_ADDRESS), JOINT_COUNT);
    assert_eq!(count(&got.messages, ROOT_ADDRESS), 1);
}

#[test]
fn ok_and_time_can_be_left_out() {
    let (socket, addr) = receiver();
    let skeleton = skeleton();
    let cfg = VmcConfig {
        send_ok: false,
        send_time: false,
        ..VmcConfig::default()
    };
    let mut sender = VmcSender::new(addr, &cfg).expect("sender");
    sender
        .send(&skeleton, &Pose::rest(&skeleton), 0.0)
        .expect("send");
    let got = receive(&socket, |m| count(m, BONE_ADDRESS) == JOINT_COUNT);
    assert_eq!(got.messages.len(), 1 + JOINT_COUNT, "{:?}", got.messages);
    assert_eq!(count(&got.messages, OK_ADDRESS), 0);
    assert_eq!(count(&got.messages, TIME_ADDRESS), 0);
}

#[test]
fn rate_limit_sends_every_third_frame_of_a_30_fps_source_at_10_hz() {
    let (socket, addr) = receiver();
    let skeleton = skeleton();
    let cfg = VmcConfig {
        max_rate_hz: 10.0,
        ..VmcConfig::default()
    };
    let mut sender = VmcSender::new(addr, &cfg).expect("sender");
    let pose = Pose::rest(&skeleton);
    for i in 0..30 {
        sender
            .send(&skeleton, &pose, f64::from(i) / 30.0)
            .expect("send");
    }
    let stats = sender.stats();
    assert_eq!(stats.frames_sent, 10);
    assert_eq!(stats.frames_skipped_by_rate, 20);
    let got = receive(&socket, |m| count(m, TIME_ADDRESS) == 10);
    let times: Vec<f32> = got
        .messages
        .iter()
        .filter(|m| m.addr == TIME_ADDRESS)
        .flat_map(floats)
        .collect();
    let expected: Vec<f32> = (0..10).map(|k| (f64::from(k * 3) / 30.0) as f32).collect();
    assert_eq!(times, expected);
}

#[test]
fn a_non_finite_pose_is_an_error_naming_the_joint_and_sends_nothing() {
    let (socket, addr) = receiver();
    let skeleton = skeleton();
    let mut sender = VmcSender::new(addr, &VmcConfig::default()).expect("sender");
    let mut pose = Pose::rest(&skeleton);
    pose.local_rotations[Joint::RightLowerLeg.index()] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    let error = sender
        .send(&skeleton, &pose, 0.0)
        .expect_err("NaN rotation");
    assert!(matches!(error, VmcError::NonFiniteRotation { .. }));
    assert!(error.to_string().contains("RightLowerLeg"), "{error}");

    let mut pose = Pose::rest(&skeleton);
    pose.root_position_cm.y = f32::INFINITY;
    let error = sender
        .send(&skeleton, &pose, 0.0)
        .expect_err("infinite root");
    assert!(error.to_string().contains("root position"), "{error}");
    let error = sender
        .send(&skeleton, &Pose::rest(&skeleton), f64::NAN)
        .expect_err("NaN time");
    assert!(error.to_string().contains("time"), "{error}");

    assert_eq!(sender.stats().datagrams_sent, 0);
    socket
        .set_read_timeout(Some(QUIET_PERIOD))
        .expect("set timeout");
    let mut buf = [0u8; 2048];
    let result = socket.recv(&mut buf);
    assert!(
        matches!(&result, Err(e) if is_timeout(e)),
        "a datagram arrived: {result:?}"
    );
}

#[test]
fn no_receiver_listening_is_not_an_error() {
    // A port that was bound and released: nobody listens there now.
    let (socket, addr) = receiver();
    drop(socket);
    let skeleton = skeleton();
    let mut sender = VmcSender::new(addr, &VmcConfig::default()).expect("sender");
    for i in 0..5 {
        sender
            .send(&skeleton, &Pose::rest(&skeleton), f64::from(i) / 30.0)
            .expect("UDP to nobody still succeeds");
    }
    let stats = sender.stats();
    assert_eq!(stats.frames_sent + stats.frames_failed, 5, "{stats:?}");
}

#[test]
fn ipv6_target_gets_an_ipv6_socket() {
    let Ok(socket) = UdpSocket::bind("[::1]:0") else {
        eprintln!("SKIPPED: no IPv6 loopback on this machine");
        return;
    };
    let addr = socket.local_addr().expect("receiver address");
    let skeleton = skeleton();
    let mut sender = VmcSender::new(addr, &VmcConfig::default()).expect("sender");
    assert!(sender.local_addr().expect("local").is_ipv6());
    sender
        .send(&skeleton, &Pose::rest(&skeleton), 0.0)
        .expect("send");
    let got = receive(&socket, |m| count(m, TIME_ADDRESS) == 1);
    assert_eq!(count(&got.messages, BONE_ADDRESS), JOINT_COUNT);
}
