//! BVH (Biovision Hierarchy) reading and writing.
//!
//! [`Bvh`] is a general BVH document: any joint tree, any channel order per
//! joint, translation channels on any joint, several roots. It parses every
//! clip under `../shared/data/mocap` (CMU, Bandai Namco, ACCAD) and writes
//! text that parses back to the same values.
//!
//! Conventions, chosen to match Blender's importer (`io_anim_bvh`, which
//! is what our users import into):
//! - the local transform of a joint is `translate(t) * R`, where `R` is the
//!   product of its rotation channels in file order (`Zrotation Xrotation
//!   Yrotation` → `Rz * Rx * Ry`, angles in degrees);
//! - `t` is the joint's OFFSET, unless the joint has position channels: then
//!   the position channels REPLACE the offset (a missing component is 0).
//!   Blender keys `location = channels − OFFSET` on such bones, which puts
//!   the bone head at the channel values; in Bandai files the translation
//!   channels equal the offsets, so adding them would double every bone.

mod kinematics;
mod parse;
mod repair;
#[cfg(test)]
mod tests;
mod text;
mod writer;

pub use repair::{repair, RepairReport};
pub use writer::{
    write_compact, TakeWriter, FLUSH_INTERVAL, FRAMES_FIELD_WIDTH, MOTION_DECIMALS, SYNC_INTERVAL,
};

use std::path::{Path, PathBuf};

/// One BVH channel: a translation along, or a rotation about, one axis of the
/// joint's parent frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    /// Every channel, translations first.
    pub const ALL: [Channel; 6] = [
        Channel::Xposition,
        Channel::Yposition,
        Channel::Zposition,
        Channel::Xrotation,
        Channel::Yrotation,
        Channel::Zrotation,
    ];

    /// The keyword as written in BVH files.
    pub const fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// The channel with this keyword, ignoring ASCII case (Blender's importer
    /// does too).
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(name))
    }

    /// Whether this is a rotation channel.
    pub const fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }
}

/// One joint of a BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// Joint name as in the file.
    pub name: String,
    /// Index into [`Bvh::joints`]; joints are in file (depth-first) order, so
    /// a parent always comes before its children.
    pub parent: Option<usize>,
    /// OFFSET from the parent joint, file units.
    pub offset: glam::Vec3,
    /// Channels in file order (any order, any subset).
    pub channels: Vec<Channel>,
    /// End Site OFFSET, if the joint has one (may be zero-length).
    pub end_site: Option<glam::Vec3>,
}

/// A BVH document: hierarchy plus motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints in file (depth-first) order.
    pub joints: Vec<BvhJoint>,
    /// `Frame Time:` in seconds.
    pub frame_time_s: f64,
    /// `motion[frame][channel]`, the channels of all joints concatenated in
    /// joint order.
    pub motion: Vec<Vec<f32>>,
}

/// Errors reading, parsing, writing or repairing BVH files. Every message
/// names the file (or the caller's origin string) and, where there is one,
/// the line number.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    /// The file could not be read.
    #[error("{path}: cannot read BVH file: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("{path}: cannot write BVH file: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text does not start with `HIERARCHY`.
    #[error("{origin}:{line}: not a BVH file: expected HIERARCHY, found {found:?}")]
    NotBvh {
        origin: String,
        line: usize,
        found: String,
    },
    /// A keyword or token other than the one the grammar requires.
    #[error("{origin}:{line}: expected {expected}, found {found:?}")]
    Unexpected {
        origin: String,
        line: usize,
        expected: &'static str,
        found: String,
    },
    /// The text ended inside the header.
    #[error("{origin}:{line}: file ends while expecting {expected}")]
    UnexpectedEnd {
        origin: String,
        line: usize,
        expected: &'static str,
    },
    /// A token that should be a finite number is not.
    #[error("{origin}:{line}: {what} {token:?} is not a finite number")]
    BadNumber {
        origin: String,
        line: usize,
        what: &'static str,
        token: String,
    },
    /// A CHANNELS entry that is none of the six channel keywords.
    #[error("{origin}:{line}: joint {joint:?}: unknown channel {token:?}")]
    UnknownChannel {
        origin: String,
        line: usize,
        joint: String,
        token: String,
    },
    /// Two joints with the same name (Blender would merge them).
    #[error("{origin}:{line}: duplicate joint name {name:?}")]
    DuplicateJoint {
        origin: String,
        line: usize,
        name: String,
    },
    /// A motion line whose value count differs from the channel count.
    #[error(
        "{origin}:{line}: motion frame {frame} has {found} values, the hierarchy declares {expected} channels"
    )]
    ValueCount {
        origin: String,
        line: usize,
        frame: usize,
        expected: usize,
        found: usize,
    },
    /// `Frames:` disagrees with the number of motion lines.
    #[error(
        "{origin}:{line}: Frames: {declared}, but the file holds {found} motion lines (a truncated take? `mocapd repair` fixes it)"
    )]
    FrameCount {
        origin: String,
        line: usize,
        declared: usize,
        found: usize,
    },
    /// `Frame Time:` is not a positive number of seconds.
    #[error("{origin}:{line}: Frame Time {value} must be a positive number of seconds")]
    BadFrameTime {
        origin: String,
        line: usize,
        value: f64,
    },
    /// A frame handed to a writer has the wrong number of values.
    #[error("{path}: frame {frame} has {found} values, the header declares {expected} channels")]
    FrameWidth {
        path: PathBuf,
        frame: u64,
        expected: usize,
        found: usize,
    },
    /// A frame handed to a writer holds NaN or infinity.
    #[error("{path}: frame {frame}: value {index} is not finite")]
    NonFiniteValue {
        path: PathBuf,
        frame: u64,
        index: usize,
    },
    /// A take whose damage is not a cut-off end: a bad motion line before
    /// the last one.
    #[error("{path}: cannot repair: {cause}")]
    Unrepairable {
        path: PathBuf,
        #[source]
        cause: Box<BvhError>,
    },
}

impl Bvh {
    /// Parses BVH text; `origin` (usually the path) names the text in errors.
    ///
    /// Accepts LF, CRLF, lone CR and mixed line endings, tabs, keywords in
    /// any ASCII case, several ROOTs, and blank lines among the motion lines.
    /// Rejects a motion line with the wrong number of values and a `Frames:`
    /// count that differs from the number of motion lines.
    pub fn parse(text: &str, origin: &str) -> Result<Bvh, BvhError> {
        parse::parse(text, origin)
    }

    /// Reads and parses a BVH file.
    pub fn read_file(path: &Path) -> Result<Bvh, BvhError> {
        let text = std::fs::read_to_string(path).map_err(|source| BvhError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Bvh::parse(&text, &path.display().to_string())
    }

    /// Number of motion frames.
    pub fn frame_count(&self) -> usize {
        self.motion.len()
    }

    /// Index of the joint with this exact name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Total channel count (values per motion line).
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index of the first value of `joint`'s channels in a motion line.
    pub fn channel_start(&self, joint: usize) -> usize {
        self.joints
            .iter()
            .take(joint)
            .map(|j| j.channels.len())
            .sum()
    }

    /// The full BVH text (hierarchy and motion). Values are printed in
    /// Rust's shortest round-trip form, so [`Bvh::parse`] gives back exactly
    /// the same `f32`s. Joints are written depth-first from each root; the
    /// motion columns follow the written order.
    pub fn to_text(&self) -> String {
        text::to_text(self)
    }
}
