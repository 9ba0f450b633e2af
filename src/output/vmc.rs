//! The VMC sender (README, File formats: VMC): each pose as OSC messages over UDP in the
//! Virtual Motion Capture protocol, so that VSeeFace, Warudo, VMC4B or
//! EVMC4U drive a VRM character live.
//!
//! Per frame it sends, in this order:
//! - `/VMC/Ext/Root/Pos` `"root"`, position (m), rotation (quaternion x y z w);
//! - `/VMC/Ext/Bone/Pos` name, local position (m), local rotation, for each
//!   of the 17 joints (our joint names are Unity's `HumanBodyBones` names);
//! - `/VMC/Ext/OK` `1` (model loaded) and `/VMC/Ext/T` time (s), both optional.
//!
//! The messages go in OSC bundles (time tag "immediately") of at most
//! `max_datagram_bytes`; a whole frame is 1440 bytes, so with the default
//! limit it is one bundle in one datagram.
//!
//! # Frames
//!
//! Ours is right-handed, Y up, cm, the subject facing +Z with its left arm
//! along +X (README, File formats: init.json). Unity is left-handed, Y up, m, and a VRM avatar
//! faces +Z with its left arm along −X (X is Unity's "right"). Mirroring X
//! maps one onto the other: `p_unity = (−x, y, z) / 100`. A rotation
//! conjugated by that mirror keeps its angle and its axis, a pseudovector,
//! becomes `−M·a = (a.x, −a.y, −a.z)`, so a quaternion maps to
//! `(x, −y, −z, w)`. Worked example: our left arm raised sideways is
//! `Rz(+90°)`, taking the arm's +X to +Y; in Unity it becomes `Rz(−90°)`,
//! which takes the avatar's left arm direction −X to +Y: the avatar's LEFT
//! arm goes up (unit test `left_arm_raised_raises_the_avatars_left_arm`).
//!
//! # Rest pose and the root
//!
//! VRM's normalised rest pose is a T-pose with every local rotation
//! identity, like ours, so our local rotations are sent as they are. The
//! root carries the body's translation from its rest position (zero when
//! the subject stands where the rest pose stands) with an identity
//! rotation, and every bone, the Hips included, carries its rest offset
//! from its parent as position: a receiver that applies bone positions puts
//! the hips exactly where we measured them (root + Hips offset), and one
//! that only applies rotations and the root (usual when the avatar's
//! proportions differ from the subject's) still moves the avatar.

use std::io;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::ops::RangeInclusive;

use glam::{Quat, Vec3};
use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};
use serde::{Deserialize, Serialize};

use super::recorder::MotionFrame;
use crate::pipeline::{Msg, Sink, StageError};
use crate::skeleton::{Joint, Pose, Skeleton};

/// The default VMC target, the port VMC receivers (VSeeFace,
/// EVMC4U, VMC4B) listen on by default.
pub const DEFAULT_VMC_TARGET: SocketAddr =
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 39539));

/// OSC address of the root transform (VMC protocol, "Root").
pub const ROOT_ADDRESS: &str = "/VMC/Ext/Root/Pos";
/// OSC address of one bone's local transform (VMC protocol, "Bone").
pub const BONE_ADDRESS: &str = "/VMC/Ext/Bone/Pos";
/// OSC address of the availability flag (VMC protocol, "Available").
pub const OK_ADDRESS: &str = "/VMC/Ext/OK";
/// OSC address of the sender's time (VMC protocol, "Time").
pub const TIME_ADDRESS: &str = "/VMC/Ext/T";
/// Name the VMC protocol gives the root in `/VMC/Ext/Root/Pos`.
pub const ROOT_NAME: &str = "root";
/// `/VMC/Ext/OK` value meaning "model loaded" (VMC protocol: 0 = not
/// loaded, 1 = loaded).
pub const OK_LOADED: i32 = 1;

/// Our positions are cm, VMC's (Unity's) are metres.
pub const METRES_PER_CM: f32 = 0.01;

/// Largest UDP payload over IPv4 (65535 − 8 UDP − 20 IP header bytes).
pub const MAX_UDP_PAYLOAD_BYTES: usize = 65_507;
/// Smallest accepted `max_datagram_bytes`: a bundle holding the largest
/// message we send (a Bone/Pos of a 13-letter name, 76 bytes) plus the
/// bundle header (16) and element size (4), rounded up.
pub const MIN_DATAGRAM_BYTES: usize = 128;
/// Accepted `max_datagram_bytes`.
pub const DATAGRAM_BYTES_RANGE: RangeInclusive<usize> = MIN_DATAGRAM_BYTES..=MAX_UDP_PAYLOAD_BYTES;
/// Default datagram limit: Ethernet's 1500-byte MTU minus the IPv4 (20) and
/// UDP (8) headers, so that a frame crosses a LAN or Wi-Fi unfragmented
/// (a lost fragment loses the whole datagram).
pub const DEFAULT_MAX_DATAGRAM_BYTES: usize = 1472;
/// Fraction of the rate limit's period by which a frame may come early and
/// still be sent: camera timestamps jitter by a few ms, and a 30 fps source
/// under a 30 Hz limit must not lose every other frame to that jitter.
pub const RATE_JITTER_FRACTION: f64 = 0.1;

/// OSC "#bundle\0" tag plus the 8-byte time tag.
const BUNDLE_HEADER_BYTES: usize = 16;
/// Size prefix of each element of a bundle.
const BUNDLE_ELEMENT_PREFIX_BYTES: usize = 4;
/// OSC time tag meaning "immediately" (OSC 1.0 spec: 63 zero bits then 1).
const OSC_TIME_IMMEDIATELY: OscTime = OscTime {
    seconds: 0,
    fractional: 1,
};

/// `[vmc]` settings of the VMC sender.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VmcConfig {
    /// Most frames sent per second; frames in between are skipped
    /// (counted). 0 = no limit, every frame is sent.
    pub max_rate_hz: f64,
    /// Send `/VMC/Ext/OK 1` with every frame (receivers show "no data"
    /// without it).
    pub send_ok: bool,
    /// Send `/VMC/Ext/T` (the frame's media time, s) with every frame.
    pub send_time: bool,
    /// Largest UDP datagram, bytes: a frame's messages are packed into as
    /// few OSC bundles as fit. In [`DATAGRAM_BYTES_RANGE`].
    pub max_datagram_bytes: usize,
}

impl Default for VmcConfig {
    fn default() -> Self {
        VmcConfig {
            max_rate_hz: 0.0,
            send_ok: true,
            send_time: true,
            max_datagram_bytes: DEFAULT_MAX_DATAGRAM_BYTES,
        }
    }
}

/// Errors of the VMC sender. Transport errors while sending are not here:
/// they are counted ([`VmcStats::send_errors`]) and logged, never fatal.
#[derive(Debug, thiserror::Error)]
pub enum VmcError {
    /// The local UDP socket could not be opened.
    #[error("VMC: cannot open a UDP socket ({local}) to send to {target}: {source}")]
    Socket {
        local: SocketAddr,
        target: SocketAddr,
        source: io::Error,
    },
    /// `vmc.max_rate_hz` is negative or not finite.
    #[error("VMC config: vmc.max_rate_hz = {value} must be a finite number ≥ 0 (0 = no limit)")]
    BadRate { value: f64 },
    /// `vmc.max_datagram_bytes` is outside [`DATAGRAM_BYTES_RANGE`].
    #[error("VMC config: vmc.max_datagram_bytes = {value} is outside {DATAGRAM_BYTES_RANGE:?}")]
    BadDatagramSize { value: usize },
    /// A joint's local rotation has a NaN or infinite component.
    #[error("VMC: local rotation of {joint} is not finite: {rotation}")]
    NonFiniteRotation { joint: Joint, rotation: Quat },
    /// The pose's root position has a NaN or infinite component.
    #[error("VMC: root position is not finite: {position_cm} cm")]
    NonFiniteRoot { position_cm: Vec3 },
    /// The frame time is NaN or infinite.
    #[error("VMC: frame time is not finite: {time_s} s")]
    NonFiniteTime { time_s: f64 },
    /// rosc refused to encode a packet (a bug: our messages are fixed).
    #[error("VMC: cannot encode OSC packet {address}: {message}")]
    Encode { address: String, message: String },
}

/// Counters of a [`VmcSender`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VmcStats {
    /// Frames whose datagrams all left the socket.
    pub frames_sent: u64,
    /// Frames of which at least one datagram was refused by the socket.
    pub frames_failed: u64,
    /// Frames skipped by `max_rate_hz`.
    pub frames_skipped_by_rate: u64,
    /// Datagrams handed to the socket successfully.
    pub datagrams_sent: u64,
    /// Datagrams the socket refused (no route, buffer full, …).
    pub send_errors: u64,
}

/// Sends poses to one VMC receiver over UDP. The socket is non-blocking,
/// so a send never waits: a datagram the kernel cannot take is counted and
/// dropped.
#[derive(Debug)]
pub struct VmcSender {
    socket: UdpSocket,
    target: SocketAddr,
    cfg: VmcConfig,
    stats: VmcStats,
    /// Media time of the last frame sent, s.
    last_sent_time_s: Option<f64>,
    /// Errors since the last successful datagram (logged once at warn).
    failing_since_ok: u64,
}

impl VmcSender {
    /// Opens a UDP socket on an ephemeral port of the target's address
    /// family, to send to `target`.
    pub fn new(target: SocketAddr, cfg: &VmcConfig) -> Result<VmcSender, VmcError> {
        validate(cfg)?;
        let local = match target {
            SocketAddr::V4(_) => SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0)),
            SocketAddr::V6(_) => SocketAddr::from((Ipv6Addr::UNSPECIFIED, 0)),
        };
        let socket_error = |source| VmcError::Socket {
            local,
            target,
            source,
        };
        let socket = UdpSocket::bind(local).map_err(socket_error)?;
        socket.set_nonblocking(true).map_err(socket_error)?;
        Ok(VmcSender {
            socket,
            target,
            cfg: cfg.clone(),
            stats: VmcStats::default(),
            last_sent_time_s: None,
            failing_since_ok: 0,
        })
    }

    /// Where the datagrams go.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// The local address datagrams come from.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Counters so far.
    pub fn stats(&self) -> VmcStats {
        self.stats
    }

    /// Sends `pose` of `skeleton` at media time `time_s`, unless the rate
    /// limit skips it. A pose or time that is not finite is an error and
    /// nothing is sent; a transport error is counted and logged, and the
    /// call still succeeds.
    pub fn send(&mut self, skeleton: &Skeleton, pose: &Pose, time_s: f64) -> Result<(), VmcError> {
        if !time_s.is_finite() {
            return Err(VmcError::NonFiniteTime { time_s });
        }
        if !self.rate_allows(time_s) {
            self.stats.frames_skipped_by_rate += 1;
            return Ok(());
        }
        let messages = frame_messages(skeleton, pose, time_s, &self.cfg)?;
        let datagrams = pack_datagrams(messages, self.cfg.max_datagram_bytes)?;
        let mut all_sent = true;
        for datagram in &datagrams {
            all_sent &= self.send_datagram(datagram);
        }
        if all_sent {
            self.stats.frames_sent += 1;
        } else {
            self.stats.frames_failed += 1;
        }
        self.last_sent_time_s = Some(time_s);
        Ok(())
    }

    /// Whether the rate limit lets a frame at `time_s` through. Time going
    /// backwards (a looped file, a new take) restarts the limit.
    fn rate_allows(&self, time_s: f64) -> bool {
        if self.cfg.max_rate_hz <= 0.0 {
            return true;
        }
        let Some(last) = self.last_sent_time_s else {
            return true;
        };
        let period_s = 1.0 / self.cfg.max_rate_hz;
        time_s < last || time_s - last >= period_s * (1.0 - RATE_JITTER_FRACTION)
    }

    /// Sends one datagram; false (counted, logged) when the socket refuses.
    fn send_datagram(&mut self, datagram: &[u8]) -> bool {
        match self.socket.send_to(datagram, self.target) {
            Ok(_) => {
                if self.failing_since_ok > 0 {
                    tracing::info!(
                        target_addr = %self.target,
                        errors = self.failing_since_ok,
                        "VMC: sending again"
                    );
                    self.failing_since_ok = 0;
                }
                self.stats.datagrams_sent += 1;
                true
            }
            Err(error) => {
                // One warning per outage, not one per datagram at 30 fps.
                if self.failing_since_ok == 0 {
                    tracing::warn!(target_addr = %self.target, %error, "VMC: send failed, datagrams dropped until it recovers");
                } else {
                    tracing::debug!(target_addr = %self.target, %error, "VMC: send failed");
                }
                self.failing_since_ok += 1;
                self.stats.send_errors += 1;
                false
            }
        }
    }
}

impl VmcConfig {
    /// Checks the values (the same checks [`VmcSender::new`] makes).
    pub fn validate(&self) -> Result<(), VmcError> {
        validate(self)
    }
}

fn validate(cfg: &VmcConfig) -> Result<(), VmcError> {
    if !cfg.max_rate_hz.is_finite() || cfg.max_rate_hz < 0.0 {
        return Err(VmcError::BadRate {
            value: cfg.max_rate_hz,
        });
    }
    if !DATAGRAM_BYTES_RANGE.contains(&cfg.max_datagram_bytes) {
        return Err(VmcError::BadDatagramSize {
            value: cfg.max_datagram_bytes,
        });
    }
    Ok(())
}

/// A position in our frame (cm, right-handed, subject's left at +X) in
/// Unity's (m, left-handed, avatar's left at −X): X mirrored.
pub fn unity_from_mocapd_position_cm(position_cm: Vec3) -> Vec3 {
    Vec3::new(-position_cm.x, position_cm.y, position_cm.z) * METRES_PER_CM
}

/// A rotation in our frame as the same motion in Unity's: conjugation by
/// the X mirror, `(x, y, z, w) → (x, −y, −z, w)` (see the module docs).
pub fn unity_from_mocapd_rotation(rotation: Quat) -> Quat {
    Quat::from_xyzw(rotation.x, -rotation.y, -rotation.z, rotation.w)
}

/// The OSC messages of one frame, in send order (root, 17 bones, OK, T).
pub fn frame_messages(
    skeleton: &Skeleton,
    pose: &Pose,
    time_s: f64,
    cfg: &VmcConfig,
) -> Result<Vec<OscMessage>, VmcError> {
    if !pose.root_position_cm.is_finite() {
        return Err(VmcError::NonFiniteRoot {
            position_cm: pose.root_position_cm,
        });
    }
    let hips_rest_cm = skeleton.rest_offsets_cm[Joint::Hips.index()];
    let root_position = unity_from_mocapd_position_cm(pose.root_position_cm - hips_rest_cm);
    let mut messages = Vec::with_capacity(Joint::ALL.len() + 3);
    messages.push(transform_message(
        ROOT_ADDRESS,
        ROOT_NAME,
        root_position,
        Quat::IDENTITY,
    ));
    for joint in Joint::ALL {
        let local = pose.local_rotations[joint.index()];
        if !local.is_finite() {
            return Err(VmcError::NonFiniteRotation {
                joint,
                rotation: local,
            });
        }
        messages.push(transform_message(
            BONE_ADDRESS,
            joint.name(),
            unity_from_mocapd_position_cm(skeleton.rest_offsets_cm[joint.index()]),
            unity_from_mocapd_rotation(local.normalize()),
        ));
    }
    if cfg.send_ok {
        messages.push(OscMessage {
            addr: OK_ADDRESS.to_owned(),
            args: vec![OscType::Int(OK_LOADED)],
        });
    }
    if cfg.send_time {
        messages.push(OscMessage {
            addr: TIME_ADDRESS.to_owned(),
            // VMC's time is an OSC float (32-bit).
            args: vec![OscType::Float(time_s as f32)],
        });
    }
    Ok(messages)
}

/// `address name p.x p.y p.z q.x q.y q.z q.w`, the VMC transform message.
fn transform_message(address: &str, name: &str, position: Vec3, rotation: Quat) -> OscMessage {
    let mut args = Vec::with_capacity(8);
    args.push(OscType::String(name.to_owned()));
    args.extend(position.to_array().map(OscType::Float));
    args.extend(rotation.to_array().map(OscType::Float));
    OscMessage {
        addr: address.to_owned(),
        args,
    }
}

/// Packs `messages`, in order, into OSC bundles of at most
/// `max_datagram_bytes` each (a message is never split).
pub fn pack_datagrams(
    messages: Vec<OscMessage>,
    max_datagram_bytes: usize,
) -> Result<Vec<Vec<u8>>, VmcError> {
    let mut datagrams = Vec::new();
    let mut content: Vec<OscPacket> = Vec::new();
    let mut size = BUNDLE_HEADER_BYTES;
    for message in messages {
        let address = message.addr.clone();
        let packet = OscPacket::Message(message);
        let message_bytes = encode(&packet, &address)?.len() + BUNDLE_ELEMENT_PREFIX_BYTES;
        if !content.is_empty() && size + message_bytes > max_datagram_bytes {
            datagrams.push(encode_bundle(std::mem::take(&mut content))?);
            size = BUNDLE_HEADER_BYTES;
        }
        content.push(packet);
        size += message_bytes;
    }
    if !content.is_empty() {
        datagrams.push(encode_bundle(content)?);
    }
    Ok(datagrams)
}

fn encode_bundle(content: Vec<OscPacket>) -> Result<Vec<u8>, VmcError> {
    encode(
        &OscPacket::Bundle(OscBundle {
            timetag: OSC_TIME_IMMEDIATELY,
            content,
        }),
        "#bundle",
    )
}

fn encode(packet: &OscPacket, address: &str) -> Result<Vec<u8>, VmcError> {
    rosc::encoder::encode(packet).map_err(|e| VmcError::Encode {
        address: address.to_owned(),
        message: e.to_string(),
    })
}

/// The VMC sender as a pipeline sink: sends every [`MotionFrame`] at its
/// media time. A frame that cannot be sent (a non-finite pose) is skipped
/// with a frame error; nothing the sender does is fatal to the run.
#[derive(Debug)]
pub struct VmcSink {
    sender: VmcSender,
    skeleton: Skeleton,
}

impl VmcSink {
    /// A sink sending poses of `skeleton` through `sender`.
    pub fn new(sender: VmcSender, skeleton: Skeleton) -> VmcSink {
        VmcSink { sender, skeleton }
    }

    /// Counters of the sender.
    pub fn stats(&self) -> VmcStats {
        self.sender.stats()
    }

    /// Sends later poses on `skeleton` (after the subject is initialised
    /// again).
    pub fn set_skeleton(&mut self, skeleton: Skeleton) {
        self.skeleton = skeleton;
    }
}

impl Sink for VmcSink {
    type In = MotionFrame;

    fn consume(&mut self, msg: Msg<MotionFrame>) -> Result<(), StageError> {
        self.sender
            .send(&self.skeleton, &msg.payload.pose, msg.header.frame_time_s)
            .map_err(StageError::frame)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let stats = self.sender.stats();
        tracing::info!(
            target_addr = %self.sender.target(),
            frames = stats.frames_sent,
            skipped_by_rate = stats.frames_skipped_by_rate,
            send_errors = stats.send_errors,
            "VMC sender finished"
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    const EPS: f32 = 1e-6;

    #[test]
    fn left_arm_raised_raises_the_avatars_left_arm() {
        // Our left arm rests along +X; raising it sideways turns +X to +Y.
        let ours = Quat::from_rotation_z(FRAC_PI_2);
        let raised_ours = ours * Vec3::X;
        assert!(raised_ours.abs_diff_eq(Vec3::Y, EPS), "{raised_ours}");

        let unity = unity_from_mocapd_rotation(ours);
        // The avatar's left arm rests along Unity −X (X is the avatar's right).
        let left_arm_rest_unity = unity_from_mocapd_position_cm(Vec3::X * 100.0);
        assert!(left_arm_rest_unity.abs_diff_eq(-Vec3::X, EPS));
        let raised_unity = unity * left_arm_rest_unity;
        assert!(
            raised_unity.abs_diff_eq(Vec3::Y, EPS),
            "avatar's left arm should point up, got {raised_unity}"
        );
        // The explicit quaternion: Rz(−90°) in Unity's components.
        let expected = Quat::from_rotation_z(-FRAC_PI_2);
        assert!(unity.abs_diff_eq(expected, EPS), "{unity} vs {expected}");
    }

    #[test]
    fn rotation_conversion_commutes_with_the_mirror() {
        // For any rotation R and vector v: M(R v) = R' (M v).
        let mirror = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
        let rotations = [
            Quat::from_rotation_x(0.7),
            Quat::from_rotation_y(-1.2),
            Quat::from_euler(glam::EulerRot::ZXY, 0.3, -0.8, 2.1),
        ];
        let vectors = [
            Vec3::X,
            Vec3::new(0.2, -1.0, 0.5),
            Vec3::new(-3.0, 2.0, 1.0),
        ];
        for r in rotations {
            let unity = unity_from_mocapd_rotation(r);
            for v in vectors {
                let lhs = mirror(r * v);
                let rhs = unity * mirror(v);
                assert!(lhs.abs_diff_eq(rhs, 1e-5), "{r}: {lhs} vs {rhs}");
            }
        }
    }

    #[test]
    fn position_conversion_mirrors_x_and_scales_to_metres() {
        let unity = unity_from_mocapd_position_cm(Vec3::new(12.0, 95.0, -40.0));
        assert!(
            unity.abs_diff_eq(Vec3::new(-0.12, 0.95, -0.40), EPS),
            "{unity}"
        );
    }

    #[test]
    fn config_out_of_range_is_rejected_naming_the_key() {
        let target = DEFAULT_VMC_TARGET;
        let bad_rate = VmcConfig {
            max_rate_hz: -1.0,
            ..VmcConfig::default()
        };
        let error = VmcSender::new(target, &bad_rate).expect_err("negative rate");
        assert!(error.to_string().contains("vmc.max_rate_hz"), "{error}");
        let bad_size = VmcConfig {
            max_datagram_bytes: 64,
            ..VmcConfig::default()
        };
        let error = VmcSender::new(target, &bad_size).expect_err("tiny datagram");
        assert!(
            error.to_string().contains("vmc.max_datagram_bytes"),
            "{error}"
        );
    }

    #[test]
    fn config_rejects_unknown_keys() {
        let error = toml::from_str::<VmcConfig>("max_rate = 30").expect_err("unknown key");
        assert!(error.to_string().contains("max_rate"), "{error}");
        let parsed: VmcConfig = toml::from_str("max_rate_hz = 30.0").expect("valid");
        assert_eq!(parsed.max_rate_hz, 30.0);
        assert!(parsed.send_ok && parsed.send_time);
    }

    #[test]
    fn packing_respects_the_datagram_limit_and_keeps_order() {
        let messages: Vec<OscMessage> = (0..40)
            .map(|i| transform_message(BONE_ADDRESS, &format!("B{i}"), Vec3::ZERO, Quat::IDENTITY))
            .collect();
        let limit = 300;
        let datagrams = pack_datagrams(messages, limit).expect("encodes");
        assert!(datagrams.len() > 1);
        let mut names = Vec::new();
        for datagram in &datagrams {
            assert!(datagram.len() <= limit, "{} > {limit}", datagram.len());
            let (_, packet) = rosc::decoder::decode_udp(datagram).expect("decodes");
            let OscPacket::Bundle(bundle) = packet else {
                panic!("expected a bundle");
            };
            for p in bundle.content {
                let OscPacket::Message(m) = p else {
                    panic!("expected a message");
                };
                names.push(m.args[0].clone().string().expect("name"));
            }
        }
        let expected: Vec<String> = (0..40).map(|i| format!("B{i}")).collect();
        assert_eq!(names, expected);
    }

    #[test]
    fn the_largest_message_fits_the_smallest_datagram() {
        let longest = Joint::ALL
            .iter()
            .map(|j| j.name())
            .max_by_key(|n| n.len())
            .expect("17 joints");
        let message = transform_message(BONE_ADDRESS, longest, Vec3::ONE, Quat::IDENTITY);
        let datagrams = pack_datagrams(vec![message], MIN_DATAGRAM_BYTES).expect("encodes");
        assert_eq!(datagrams.len(), 1);
        assert!(
            datagrams[0].len() <= MIN_DATAGRAM_BYTES,
            "{}",
            datagrams[0].len()
        );
    }

    fn test_skeleton() -> Skeleton {
        crate::skeleton::synthetic_skeleton().expect("synthetic skeleton")
    }

    fn msg(pose: Pose, frame_time_s: f64) -> Msg<MotionFrame> {
        Msg {
            header: crate::pipeline::Header {
                seq: 0,
                source_seq: 0,
                capture_time: std::time::Instant::now(),
                frame_time_s,
            },
            payload: MotionFrame { pose, lost: false },
        }
    }

    #[test]
    fn sink_sends_at_the_media_time_and_skips_bad_frames_without_failing_the_run() {
        let receiver = UdpSocket::bind("127.0.0.1:0").expect("bind receiver");
        receiver
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .expect("timeout");
        let target = receiver.local_addr().expect("address");
        let skeleton = test_skeleton();
        let sender = VmcSender::new(target, &VmcConfig::default()).expect("sender");
        let mut sink = VmcSink::new(sender, skeleton.clone());

        let mut bad = Pose::rest(&skeleton);
        bad.root_position_cm.x = f32::NAN;
        let error = sink.consume(msg(bad, 0.0)).expect_err("NaN root");
        assert!(matches!(error, StageError::Frame(_)), "{error:?}");

        sink.consume(msg(Pose::rest(&skeleton), 2.5)).expect("sent");
        let mut buf = [0u8; 4096];
        let n = receiver.recv(&mut buf).expect("one datagram");
        let (_, packet) = rosc::decoder::decode_udp(&buf[..n]).expect("OSC");
        let OscPacket::Bundle(bundle) = packet else {
            panic!("expected a bundle");
        };
        let last = bundle.content.last().cloned();
        let Some(OscPacket::Message(time)) = last else {
            panic!("expected /VMC/Ext/T last");
        };
        assert_eq!(time.addr, TIME_ADDRESS);
        assert_eq!(time.args, vec![OscType::Float(2.5)]);
        assert_eq!(sink.stats().frames_sent, 1);
        sink.finish().expect("finish");
    }
}
