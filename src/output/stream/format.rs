//! What goes on the wire: the `bvh` greeting and the per-frame lines of
//! both formats (README, File formats: Live BVH stream).

use std::fmt::Write as _;

use crate::bvh::{motion_line, write_compact};

/// Axis Neuron's string BVH broadcast numbers the avatars of a scene from 0;
/// we stream one skeleton, so it is always avatar 0.
pub const NEURON_AVATAR_INDEX: u32 = 0;

/// Terminator of an Axis Neuron frame: the values end with `||`, then CRLF.
pub const NEURON_FRAME_END: &str = "||\r\n";

/// The wire format of the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StreamFormat {
    /// HIERARCHY, `MOTION`, `Frames: 0`, `Frame Time:` on connect, then one
    /// `\n`-terminated motion line per frame.
    Bvh,
    /// No header; each frame `0 <avatar name> v1 … vN ||\r\n` (Axis Neuron
    /// string BVH broadcast). The values are those of our BVH motion line:
    /// Hips position (cm) then Z, X, Y rotations (degrees) of each joint in
    /// `Joint::ALL` order, 54 values for our 17 joints. This is our
    /// skeleton, not Axis Neuron's 59-bone one: a receiver maps the values
    /// with our hierarchy (from the `bvh` format or a take).
    Neuron,
}

impl StreamFormat {
    /// The name used in configs and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            StreamFormat::Bvh => "bvh",
            StreamFormat::Neuron => "neuron",
        }
    }
}

impl std::fmt::Display for StreamFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for StreamFormat {
    type Err = String;

    fn from_str(text: &str) -> Result<StreamFormat, String> {
        match text {
            "bvh" => Ok(StreamFormat::Bvh),
            "neuron" => Ok(StreamFormat::Neuron),
            other => Err(format!(
                "unknown stream format {other:?} (expected bvh or neuron)"
            )),
        }
    }
}

/// What a client is sent on connect, before any frame: for `bvh` the
/// HIERARCHY then `MOTION`, `Frames: 0`, `Frame Time:`; nothing for `neuron`.
pub fn greeting(format: StreamFormat, hierarchy_text: &str, frame_time_s: f64) -> Vec<u8> {
    match format {
        StreamFormat::Bvh => {
            let mut text = hierarchy_text.to_owned();
            if !text.ends_with('\n') {
                text.push('\n');
            }
            let _ = write!(text, "MOTION\nFrames: 0\nFrame Time: {frame_time_s}\n");
            text.into_bytes()
        }
        StreamFormat::Neuron => Vec::new(),
    }
}

/// One frame as sent to every client of the stream.
pub fn frame_line(format: StreamFormat, avatar_name: &str, values: &[f32]) -> String {
    match format {
        StreamFormat::Bvh => motion_line(values),
        StreamFormat::Neuron => neuron_line(avatar_name, values),
    }
}

fn neuron_line(avatar_name: &str, values: &[f32]) -> String {
    let mut line = String::with_capacity(avatar_name.len() + values.len() * 8 + 8);
    let _ = write!(line, "{NEURON_AVATAR_INDEX} {avatar_name}");
    for &value in values {
        line.push(' ');
        write_compact(&mut line, value);
    }
    line.push(' ');
    line.push_str(NEURON_FRAME_END);
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_greeting_ends_with_an_empty_motion_section() {
        let text = String::from_utf8(greeting(StreamFormat::Bvh, "HIERARCHY\nROOT A\n{\n}", 0.04))
            .expect("utf8");
        assert!(
            text.ends_with("}\nMOTION\nFrames: 0\nFrame Time: 0.04\n"),
            "{text}"
        );
        assert!(greeting(StreamFormat::Neuron, "HIERARCHY\n", 0.04).is_empty());
    }

    #[test]
    fn neuron_line_has_index_name_values_and_terminator() {
        let line = frame_line(StreamFormat::Neuron, "mocapd", &[1.5, -0.0, 90.0]);
        assert_eq!(line, "0 mocapd 1.5 0 90 ||\r\n");
        assert_eq!(frame_line(StreamFormat::Bvh, "x", &[1.5, 2.0]), "1.5 2\n");
    }

    #[test]
    fn format_names_round_trip() {
        for format in [StreamFormat::Bvh, StreamFormat::Neuron] {
            assert_eq!(format.name().parse::<StreamFormat>(), Ok(format));
        }
        assert!("vmc".parse::<StreamFormat>().is_err());
    }
}
