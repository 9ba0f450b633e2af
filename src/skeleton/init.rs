//! `init.json`: the 17 initial points a user marks on the person (README, File formats: init.json).

use std::path::Path;

use glam::Vec2;
use serde::{Deserialize, Serialize};

use super::joint::{Joint, JOINT_COUNT};

/// Errors reading or validating an init.json file.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    #[error("cannot read init points file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("init points file {path}: {message}")]
    Invalid { path: String, message: String },
}

/// The initial points in pixels (x right, y down, origin at the top-left
/// pixel corner) at the initial frame.
#[derive(Debug, Clone, PartialEq)]
pub struct InitPoints {
    /// Index of the input frame the points were marked on.
    pub frame: u64,
    /// Indexed by [`Joint::index`].
    pub points_in_image: [Vec2; JOINT_COUNT],
}

#[derive(Serialize, Deserialize)]
struct InitFile {
    frame: u64,
    points: serde_json::Map<String, serde_json::Value>,
}

impl InitPoints {
    /// Parses and validates init.json text; `origin` names the source in errors.
    /// Every problem found is listed in the one error.
    pub fn parse(text: &str, origin: &str) -> Result<InitPoints, InitError> {
        let invalid = |message: String| InitError::Invalid {
            path: origin.to_string(),
            message,
        };
        let file: InitFile = serde_json::from_str(text).map_err(|e| invalid(e.to_string()))?;
        let mut problems = Vec::new();
        let mut points = [Vec2::NAN; JOINT_COUNT];
        for (name, value) in &file.points {
            let Some(joint) = Joint::from_name(name) else {
                problems.push(format!("unknown joint \"{name}\" in \"points\""));
                continue;
            };
            match parse_point(value) {
                Ok(p) => points[joint.index()] = p,
                Err(why) => problems.push(format!("point \"{name}\": {why}")),
            }
        }
        for joint in Joint::ALL {
            if !file.points.contains_key(joint.name()) {
                problems.push(format!("missing joint \"{}\" in \"points\"", joint.name()));
            }
        }
        if problems.is_empty() {
            Ok(InitPoints {
                frame: file.frame,
                points_in_image: points,
            })
        } else {
            Err(invalid(problems.join("; ")))
        }
    }

    /// Reads and validates an init.json file.
    pub fn read_file(path: &Path) -> Result<InitPoints, InitError> {
        let text = std::fs::read_to_string(path).map_err(|source| InitError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Checks that every point lies inside a `width` × `height` image.
    pub fn check_inside(&self, width: u32, height: u32, origin: &str) -> Result<(), InitError> {
        let outside: Vec<String> = Joint::ALL
            .iter()
            .filter(|j| {
                let p = self.points_in_image[j.index()];
                !(p.x >= 0.0 && p.y >= 0.0 && p.x <= width as f32 && p.y <= height as f32)
            })
            .map(|j| {
                let p = self.points_in_image[j.index()];
                format!("\"{}\" at [{}, {}]", j.name(), p.x, p.y)
            })
            .collect();
        if outside.is_empty() {
            Ok(())
        } else {
            Err(InitError::Invalid {
                path: origin.to_string(),
                message: format!(
                    "points outside the {width}x{height} image: {}",
                    outside.join(", ")
                ),
            })
        }
    }

    /// The JSON text of README, File formats: init.json.
    pub fn to_json(&self) -> String {
        let mut points = serde_json::Map::new();
        for j in Joint::ALL {
            let p = self.points_in_image[j.index()];
            points.insert(j.name().to_string(), serde_json::json!([p.x, p.y]));
        }
        let file = InitFile {
            frame: self.frame,
            points,
        };
        serde_json::to_string_pretty(&file).unwrap_or_default()
    }
}

fn parse_point(value: &serde_json::Value) -> Result<Vec2, String> {
    let arr = value.as_array().ok_or("expected [x, y]")?;
    if arr.len() != 2 {
        return Err(format!("expected [x, y], got {} numbers", arr.len()));
    }
    let mut xy = [0.0f32; 2];
    for (slot, v) in xy.iter_mut().zip(arr) {
        let f = v.as_f64().ok_or("coordinates must be numbers")?;
        if !f.is_finite() {
            return Err("coordinates must be finite".into());
        }
        *slot = f as f32;
    }
    Ok(Vec2::new(xy[0], xy[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> InitPoints {
        let mut points_in_image = [Vec2::ZERO; JOINT_COUNT];
        for (i, p) in points_in_image.iter_mut().enumerate() {
            *p = Vec2::new(100.0 + i as f32, 50.0 + 2.0 * i as f32);
        }
        InitPoints {
            frame: 15,
            points_in_image,
        }
    }

    #[test]
    fn round_trips_through_json() {
        let init = sample();
        let back = InitPoints::parse(&init.to_json(), "t").expect("parses");
        assert_eq!(back, init);
    }

    #[test]
    fn names_missing_and_unknown_joints() {
        let text = init_text_without("LeftFoot").replace("\"Hips\"", "\"Hipz\"");
        let err = InitPoints::parse(&text, "x.json")
            .expect_err("must fail")
            .to_string();
        assert!(err.contains("x.json"), "{err}");
        assert!(err.contains("missing joint \"LeftFoot\""), "{err}");
        assert!(err.contains("missing joint \"Hips\""), "{err}");
        assert!(err.contains("unknown joint \"Hipz\""), "{err}");
    }

    #[test]
    fn rejects_non_numbers_and_outside_points() {
        let text = sample()
            .to_json()
            .replacen("[\n      100.0,", "[\n      \"a\",", 1);
        let err = InitPoints::parse(&text, "x.json")
            .expect_err("must fail")
            .to_string();
        assert!(err.contains("\"Hips\""), "{err}");
        let err = sample()
            .check_inside(110, 480, "x.json")
            .expect_err("outside")
            .to_string();
        assert!(err.contains("\"RightFoot\""), "{err}");
        assert!(!err.contains("\"Hips\""), "{err}");
    }

    fn init_text_without(name: &str) -> String {
        let v: serde_json::Value = serde_json::from_str(&sample().to_json()).expect("json");
        let mut v = v;
        v["points"].as_object_mut().expect("obj").remove(name);
        v.to_string()
    }
}
