//! The BVH parser: a token cursor over the header, then one motion line per
//! frame.

use glam::Vec3;

use super::{Bvh, BvhError, BvhJoint, Channel};

/// One line of the text: 1-based number, byte offset of its start, content
/// without the line terminator.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Line<'a> {
    pub number: usize,
    pub start: usize,
    pub text: &'a str,
    /// Whether a line terminator follows (false only for an unterminated
    /// last line).
    pub terminated: bool,
}

/// Splits on `\n`, `\r\n` and lone `\r` alike (the CMU files mix them).
pub(crate) fn split_lines(text: &str) -> Vec<Line<'_>> {
    let bytes = text.as_bytes();
    let mut lines = Vec::new();
    let mut start = 0;
    let mut i = 0;
    while i < bytes.len() {
        let terminator_len = match bytes[i] {
            b'\n' => 1,
            b'\r' if bytes.get(i + 1) == Some(&b'\n') => 2,
            b'\r' => 1,
            _ => 0,
        };
        if terminator_len > 0 {
            lines.push(Line {
                number: lines.len() + 1,
                start,
                text: &text[start..i],
                terminated: true,
            });
            i += terminator_len;
            start = i;
        } else {
            i += 1;
        }
    }
    if start < bytes.len() {
        lines.push(Line {
            number: lines.len() + 1,
            start,
            text: &text[start..],
            terminated: false,
        });
    }
    lines
}

/// A token of the header with its line.
#[derive(Debug, Clone, Copy)]
struct Token<'a> {
    line: usize,
    text: &'a str,
}

/// Walks the header token by token, remembering which line each came from.
struct Cursor<'t, 'a> {
    origin: &'t str,
    lines: &'t [Line<'a>],
    /// Index into `lines` of the line being read.
    line_index: usize,
    /// Tokens of that line not yet consumed.
    pending: std::str::SplitWhitespace<'a>,
}

impl<'t, 'a> Cursor<'t, 'a> {
    fn new(origin: &'t str, lines: &'t [Line<'a>]) -> Self {
        let pending = lines.first().map_or("", |l| l.text).split_whitespace();
        Cursor {
            origin,
            lines,
            line_index: 0,
            pending,
        }
    }

    fn current_line_number(&self) -> usize {
        self.lines
            .get(self.line_index)
            .map_or(self.lines.len(), |l| l.number)
    }

    fn next(&mut self) -> Option<Token<'a>> {
        loop {
            if let Some(text) = self.pending.next() {
                return Some(Token {
                    line: self.current_line_number(),
                    text,
                });
            }
            self.line_index += 1;
            let line = self.lines.get(self.line_index)?;
            self.pending = line.text.split_whitespace();
        }
    }

    /// The remaining tokens of the current line (joint names may hold spaces).
    fn rest_of_line(&mut self) -> Vec<&'a str> {
        self.pending.by_ref().collect()
    }

    /// Byte range of a token of the current line in the whole text.
    fn byte_range(&self, token: Token<'a>) -> std::ops::Range<usize> {
        let line = self
            .lines
            .get(self.line_index)
            .map_or(("", 0), |l| (l.text, l.start));
        // The token is a sub-slice of its line; its address tells where.
        let within = (token.text.as_ptr() as usize).saturating_sub(line.0.as_ptr() as usize);
        let start = line.1 + within;
        start..start + token.text.len()
    }

    /// Index of the first line after the current one.
    fn next_line_index(&self) -> usize {
        self.line_index + 1
    }

    fn require(&mut self, expected: &'static str) -> Result<Token<'a>, BvhError> {
        self.next().ok_or_else(|| BvhError::UnexpectedEnd {
            origin: self.origin.to_owned(),
            line: self.current_line_number(),
            expected,
        })
    }

    fn unexpected(&self, token: Token<'_>, expected: &'static str) -> BvhError {
        BvhError::Unexpected {
            origin: self.origin.to_owned(),
            line: token.line,
            expected,
            found: token.text.to_owned(),
        }
    }

    /// Consumes a keyword (ASCII case ignored).
    fn keyword(&mut self, keyword: &'static str) -> Result<Token<'a>, BvhError> {
        let token = self.require(keyword)?;
        if token.text.eq_ignore_ascii_case(keyword) {
            Ok(token)
        } else {
            Err(self.unexpected(token, keyword))
        }
    }

    fn number<T: std::str::FromStr + Copy>(
        &mut self,
        what: &'static str,
        is_valid: impl Fn(T) -> bool,
    ) -> Result<(T, Token<'a>), BvhError> {
        let token = self.require(what)?;
        match token.text.parse::<T>() {
            Ok(value) if is_valid(value) => Ok((value, token)),
            _ => Err(BvhError::BadNumber {
                origin: self.origin.to_owned(),
                line: token.line,
                what,
                token: token.text.to_owned(),
            }),
        }
    }

    fn vec3(&mut self, what: &'static str) -> Result<Vec3, BvhError> {
        let finite = |v: f32| v.is_finite();
        let (x, _) = self.number(what, finite)?;
        let (y, _) = self.number(what, finite)?;
        let (z, _) = self.number(what, finite)?;
        Ok(Vec3::new(x, y, z))
    }
}

/// The header of a BVH text: everything up to and including `Frame Time:`.
#[derive(Debug)]
pub(crate) struct Header {
    pub joints: Vec<BvhJoint>,
    pub frame_time_s: f64,
    /// The `Frames:` value as written.
    pub frames_declared: usize,
    /// Line number of the `Frames:` value.
    pub frames_line: usize,
    /// Byte range of the `Frames:` value in the text.
    pub frames_value: std::ops::Range<usize>,
    /// Index into the split lines of the first line after `Frame Time:`.
    pub motion_first_line: usize,
}

/// Parses the hierarchy and the MOTION preamble.
pub(crate) fn parse_header(lines: &[Line<'_>], origin: &str) -> Result<Header, BvhError> {
    let mut cursor = Cursor::new(origin, lines);
    let first = cursor.require("HIERARCHY")?;
    if !first.text.eq_ignore_ascii_case("HIERARCHY") {
        return Err(BvhError::NotBvh {
            origin: origin.to_owned(),
            line: first.line,
            found: first.text.to_owned(),
        });
    }
    let mut joints = Vec::new();
    let mut root = cursor.keyword("ROOT")?;
    loop {
        parse_joint(&mut cursor, &mut joints, None, root.line)?;
        let token = cursor.require("ROOT or MOTION")?;
        if token.text.eq_ignore_ascii_case("MOTION") {
            break;
        }
        if !token.text.eq_ignore_ascii_case("ROOT") {
            return Err(cursor.unexpected(token, "ROOT or MOTION"));
        }
        root = token;
    }

    let frames = cursor.require("Frames:")?;
    if frames.text.eq_ignore_ascii_case("Frames") {
        cursor.keyword(":")?;
    } else if !frames.text.eq_ignore_ascii_case("Frames:") {
        return Err(cursor.unexpected(frames, "Frames:"));
    }
    let (frames_declared, frames_token) =
        cursor.number::<usize>("frame count (whole number)", |_| true)?;
    let frames_value = cursor.byte_range(frames_token);

    cursor.keyword("Frame")?;
    let time = cursor.require("Time:")?;
    if time.text.eq_ignore_ascii_case("Time") {
        cursor.keyword(":")?;
    } else if !time.text.eq_ignore_ascii_case("Time:") {
        return Err(cursor.unexpected(time, "Time:"));
    }
    let (frame_time_s, time_token) =
        cursor.number::<f64>("frame time (finite number)", f64::is_finite)?;
    if frame_time_s <= 0.0 {
        return Err(BvhError::BadFrameTime {
            origin: origin.to_owned(),
            line: time_token.line,
            value: frame_time_s,
        });
    }
    if let Some(extra) = cursor.rest_of_line().first() {
        return Err(BvhError::Unexpected {
            origin: origin.to_owned(),
            line: time_token.line,
            expected: "end of line after Frame Time",
            found: (*extra).to_owned(),
        });
    }
    Ok(Header {
        joints,
        frame_time_s,
        frames_declared,
        frames_line: frames_token.line,
        frames_value,
        motion_first_line: cursor.next_line_index(),
    })
}

/// Parses one ROOT/JOINT block after its keyword, children included.
fn parse_joint(
    cursor: &mut Cursor<'_, '_>,
    joints: &mut Vec<BvhJoint>,
    parent: Option<usize>,
    keyword_line: usize,
) -> Result<(), BvhError> {
    let mut words = cursor.rest_of_line();
    // Some exporters open the block on the name's line: `JOINT Spine {`.
    let brace_on_name_line = words.last() == Some(&"{");
    if brace_on_name_line {
        words.pop();
    }
    let name = words.join(" ");
    if name.is_empty() {
        return Err(BvhError::Unexpected {
            origin: cursor.origin.to_owned(),
            line: keyword_line,
            expected: "a joint name after ROOT/JOINT",
            found: String::new(),
        });
    }
    if joints.iter().any(|j| j.name == name) {
        return Err(BvhError::DuplicateJoint {
            origin: cursor.origin.to_owned(),
            line: keyword_line,
            name,
        });
    }
    if !brace_on_name_line {
        cursor.keyword("{")?;
    }
    cursor.keyword("OFFSET")?;
    let offset = cursor.vec3("OFFSET value (finite number)")?;
    cursor.keyword("CHANNELS")?;
    let (count, _) =
        cursor.number::<usize>("channel count (0 to 6)", |n| n <= Channel::ALL.len())?;
    let mut channels = Vec::with_capacity(count);
    for _ in 0..count {
        let token = cursor.require("a channel name")?;
        let channel = Channel::from_name(token.text).ok_or_else(|| BvhError::UnknownChannel {
            origin: cursor.origin.to_owned(),
            line: token.line,
            joint: name.clone(),
            token: token.text.to_owned(),
        })?;
        channels.push(channel);
    }
    let index = joints.len();
    joints.push(BvhJoint {
        name,
        parent,
        offset,
        channels,
        end_site: None,
    });

    const EXPECTED: &str = "JOINT, End Site or }";
    loop {
        let token = cursor.require(EXPECTED)?;
        if token.text == "}" {
            return Ok(());
        }
        if token.text.eq_ignore_ascii_case("JOINT") {
            parse_joint(cursor, joints, Some(index), token.line)?;
        } else if token.text.eq_ignore_ascii_case("End") && joints[index].end_site.is_none() {
            cursor.keyword("Site")?;
            // Some exporters name the End Site (Blender ignores the name
            // too), or open its block on the same line.
            if cursor.rest_of_line().last() != Some(&"{") {
                cursor.keyword("{")?;
            }
            cursor.keyword("OFFSET")?;
            let end_offset = cursor.vec3("End Site OFFSET value (finite number)")?;
            cursor.keyword("}")?;
            joints[index].end_site = Some(end_offset);
        } else {
            return Err(cursor.unexpected(token, EXPECTED));
        }
    }
}

/// Parses one motion line into `values`, checking the count.
pub(crate) fn parse_motion_line(
    line: &Line<'_>,
    frame: usize,
    expected: usize,
    origin: &str,
) -> Result<Vec<f32>, BvhError> {
    let mut values = Vec::with_capacity(expected);
    for token in line.text.split_whitespace() {
        match token.parse::<f32>() {
            Ok(v) if v.is_finite() => values.push(v),
            _ => {
                return Err(BvhError::BadNumber {
                    origin: origin.to_owned(),
                    line: line.number,
                    what: "motion value (finite number)",
                    token: token.to_owned(),
                })
            }
        }
    }
    if values.len() != expected {
        return Err(BvhError::ValueCount {
            origin: origin.to_owned(),
            line: line.number,
            frame,
            expected,
            found: values.len(),
        });
    }
    Ok(values)
}

/// Whether a line holds nothing but whitespace.
pub(crate) fn is_blank(line: &Line<'_>) -> bool {
    line.text.trim().is_empty()
}

pub(crate) fn parse(text: &str, origin: &str) -> Result<Bvh, BvhError> {
    let lines = split_lines(text);
    let header = parse_header(&lines, origin)?;
    let channel_count: usize = header.joints.iter().map(|j| j.channels.len()).sum();
    let mut motion = Vec::with_capacity(header.frames_declared.min(lines.len()));
    for line in lines.iter().skip(header.motion_first_line) {
        if is_blank(line) {
            continue;
        }
        motion.push(parse_motion_line(
            line,
            motion.len(),
            channel_count,
            origin,
        )?);
    }
    if motion.len() != header.frames_declared {
        return Err(BvhError::FrameCount {
            origin: origin.to_owned(),
            line: header.frames_line,
            declared: header.frames_declared,
            found: motion.len(),
        });
    }
    Ok(Bvh {
        joints: header.joints,
        frame_time_s: header.frame_time_s,
        motion,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 1 2 3\r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Spine\r\t{\n\t\tOFFSET 0 10 0\n\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 0 0\n\t\t}\n\t}\n}\nMOTION\nFrames:\t2\nFrame Time: .0083333\n1 2 3 4 5 6 7 8 9\n\n-1 -2 -3 -4 -5 -6 -7 -8 -9\n";

    #[test]
    fn parses_mixed_line_endings_tabs_and_zero_end_site() {
        let bvh = parse(SMALL, "small.bvh").expect("parses");
        assert_eq!(bvh.joints.len(), 2);
        assert_eq!(bvh.joints[0].name, "Hips");
        assert_eq!(bvh.joints[0].parent, None);
        assert_eq!(bvh.joints[0].offset, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(bvh.joints[1].parent, Some(0));
        assert_eq!(
            bvh.joints[1].channels,
            vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
        );
        assert_eq!(bvh.joints[1].end_site, Some(Vec3::ZERO));
        assert_eq!(bvh.joints[0].end_site, None);
        assert_eq!(bvh.frame_count(), 2);
        assert!((bvh.frame_time_s - 0.0083333).abs() < 1e-12);
        assert_eq!(bvh.motion[1][8], -9.0);
    }

    fn error_of(text: &str) -> BvhError {
        parse(text, "t.bvh").expect_err("must be rejected")
    }

    #[test]
    fn wrong_value_count_names_the_line() {
        let text = SMALL.replace("-7 -8 -9", "-7 -8");
        let err = error_of(&text);
        assert!(
            matches!(
                err,
                BvhError::ValueCount {
                    line: 21,
                    frame: 1,
                    expected: 9,
                    found: 8,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(err.to_string().starts_with("t.bvh:21:"), "{err}");
    }

    #[test]
    fn frames_disagreeing_with_lines_is_an_error() {
        let err = error_of(&SMALL.replace("Frames:\t2", "Frames:\t3"));
        assert!(
            matches!(
                err,
                BvhError::FrameCount {
                    line: 17,
                    declared: 3,
                    found: 2,
                    ..
                }
            ),
            "{err:?}"
        );
    }

    #[test]
    fn braces_on_the_name_line_parse_like_braces_on_their_own_line() {
        let inline = SMALL
            .replace("ROOT Hips\r\n{", "ROOT Hips {")
            .replace("JOINT Spine\r\t{", "JOINT Spine {")
            .replace("End Site\n\t\t{", "End Site {");
        assert_ne!(inline, SMALL);
        let a = Bvh::parse(SMALL, "own-line").expect("own line");
        let b = Bvh::parse(&inline, "inline").expect("inline braces");
        assert_eq!(a, b);
    }

    #[test]
    fn not_a_bvh_names_the_origin() {
        let err = error_of("{\"frame\": 3}");
        assert!(matches!(err, BvhError::NotBvh { line: 1, .. }), "{err:?}");
        assert!(err.to_string().contains("t.bvh"));
        assert!(matches!(error_of(""), BvhError::UnexpectedEnd { .. }));
    }

    #[test]
    fn bad_tokens_are_reported_with_their_line() {
        let err = error_of(&SMALL.replace("Xrotation Yrotation\n", "Xrotation Wrotation\n"));
        assert!(
            matches!(err, BvhError::UnknownChannel { line: 5, .. }),
            "{err:?}"
        );
        let err = error_of(&SMALL.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"));
        assert!(
            matches!(err, BvhError::BadNumber { line: 8, .. }),
            "{err:?}"
        );
        let err = error_of(&SMALL.replace("1 2 3 4", "1 nan 3 4"));
        assert!(
            matches!(err, BvhError::BadNumber { line: 19, .. }),
            "{err:?}"
        );
        let err = error_of(&SMALL.replace("Frame Time: .0083333", "Frame Time: 0"));
        assert!(
            matches!(err, BvhError::BadFrameTime { line: 18, .. }),
            "{err:?}"
        );
        let err = error_of(&SMALL.replace("JOINT Spine", "JOINT Hips"));
        assert!(
            matches!(err, BvhError::DuplicateJoint { line: 6, .. }),
            "{err:?}"
        );
        let truncated = &SMALL[..SMALL.find("MOTION").expect("has MOTION")];
        assert!(matches!(
            error_of(truncated),
            BvhError::UnexpectedEnd { .. }
        ));
    }

    #[test]
    fn several_roots_are_supported() {
        let text = "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nROOT B\n{\nOFFSET 1 0 0\nCHANNELS 1 Yrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.5\n3 90\n";
        let bvh = parse(text, "two.bvh").expect("parses");
        assert_eq!(bvh.joints.len(), 2);
        assert_eq!(bvh.joints[1].parent, None);
        assert_eq!(bvh.motion, vec![vec![3.0, 90.0]]);
    }

    #[test]
    fn split_lines_handles_every_terminator() {
        let lines = split_lines("a\r\nb\rc\nd");
        let texts: Vec<_> = lines.iter().map(|l| l.text).collect();
        assert_eq!(texts, ["a", "b", "c", "d"]);
        assert_eq!(lines[3].start, 7);
        assert!(!lines[3].terminated && lines[2].terminated);
    }
}
