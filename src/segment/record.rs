//! What `--segments-out` and `--masks-out` write: one JSON object per frame
//! and one 8-bit PNG silhouette per frame.

use std::path::Path;

use opencv::core::Vector;
use opencv::imgcodecs;
use serde::{Deserialize, Serialize};

use super::cv::gray_view;
use super::{ExtremityLabel, SegmentError, Segmentation, SkinLabel};
use crate::image::{ImageGray8, WorkScale};

/// One `--segments-out` line (issue 3): `{frame, centroid, axis_deg,
/// head_top, skin: [{label, center, area}], extremities: [{label, point,
/// l_value}]}`, plus whether a hand is over the face. Absent quantities
/// (no person) are `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentRecord {
    pub frame: u64,
    pub centroid: Option<[f32; 2]>,
    pub axis_deg: Option<f32>,
    pub head_top: Option<[f32; 2]>,
    pub skin: Vec<SkinRecord>,
    pub extremities: Vec<ExtremityRecord>,
    pub face_hand_merged: bool,
}

/// A skin blob in a [`SegmentRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkinRecord {
    pub label: SkinLabel,
    pub center: [f32; 2],
    pub area: u32,
}

/// An extremity in a [`SegmentRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtremityRecord {
    pub label: ExtremityLabel,
    pub point: [f32; 2],
    pub l_value: f32,
}

impl Segmentation {
    /// The `--segments-out` record of this frame (input frame index `frame`).
    pub fn record(&self, frame: u64) -> SegmentRecord {
        SegmentRecord {
            frame,
            centroid: self.centroid_in_image.map(|p| p.to_array()),
            axis_deg: self.axis_deg,
            head_top: self.head_top_in_image.map(|p| p.to_array()),
            skin: self
                .skin_blobs
                .iter()
                .map(|b| SkinRecord {
                    label: b.label,
                    center: b.position_in_image().to_array(),
                    area: b.area_px,
                })
                .collect(),
            extremities: self
                .extremities
                .iter()
                .map(|e| ExtremityRecord {
                    label: e.label,
                    point: e.point_in_image.to_array(),
                    l_value: e.l_value,
                })
                .collect(),
            face_hand_merged: self.face_hand_merged,
        }
    }
}

impl SegmentRecord {
    /// The record of a working image in the input's pixels: points scaled
    /// per axis, blob areas by both scales, L by their geometric mean, and
    /// the axis angle turned as the per-axis scale turns its direction.
    pub fn to_input(mut self, scale: &WorkScale) -> SegmentRecord {
        if scale.is_identity() {
            return self;
        }
        let s = scale.input_from_work();
        let point = |p: [f32; 2]| [p[0] * s.x, p[1] * s.y];
        self.centroid = self.centroid.map(point);
        self.head_top = self.head_top.map(point);
        // The axis is (sin a, -cos a) from the image's up direction.
        self.axis_deg = self.axis_deg.map(|a| {
            let a = a.to_radians();
            (s.x * a.sin()).atan2(s.y * a.cos()).to_degrees()
        });
        for blob in &mut self.skin {
            blob.center = point(blob.center);
            blob.area = scale.area_to_input(blob.area);
        }
        let length = (s.x * s.y).sqrt();
        for e in &mut self.extremities {
            e.point = point(e.point);
            e.l_value *= length;
        }
        self
    }
}

/// The `--masks-out` file name of input frame `frame`: five digits, `.png`.
pub fn mask_file_name(frame: u64) -> String {
    format!("{frame:05}.png")
}

/// Writes a mask as an 8-bit single-channel PNG.
pub fn write_mask_png(path: &Path, mask: &ImageGray8) -> Result<(), SegmentError> {
    let write_err = |message: String| SegmentError::Write {
        path: path.display().to_string(),
        message,
    };
    let view = gray_view(mask)?;
    let name = path
        .to_str()
        .ok_or_else(|| write_err("path is not valid UTF-8".into()))?;
    let ok =
        imgcodecs::imwrite(name, &view, &Vector::new()).map_err(|e| write_err(e.to_string()))?;
    if ok {
        Ok(())
    } else {
        Err(write_err("OpenCV could not write the PNG".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn a_record_goes_to_the_input_pixels() {
        let record = SegmentRecord {
            frame: 3,
            centroid: Some([10.0, 20.0]),
            axis_deg: Some(30.0),
            head_top: Some([10.0, 2.0]),
            skin: vec![SkinRecord {
                label: SkinLabel::Face,
                center: [4.0, 5.0],
                area: 7,
            }],
            extremities: vec![ExtremityRecord {
                label: ExtremityLabel::Hand,
                point: [1.0, 2.0],
                l_value: 10.0,
            }],
            face_hand_merged: false,
        };
        let same = record.clone().to_input(&WorkScale::identity(640, 480));
        assert_eq!(same, record);
        let scale = WorkScale::from_working_width((1920, 1080), 640);
        let big = record.to_input(&scale);
        assert_eq!(big.centroid, Some([30.0, 60.0]));
        assert_eq!(big.head_top, Some([30.0, 6.0]));
        assert_eq!(big.skin[0].center, [12.0, 15.0]);
        assert_eq!(big.skin[0].area, 63);
        assert_eq!(big.extremities[0].point, [3.0, 6.0]);
        assert!((big.extremities[0].l_value - 30.0).abs() < 1e-4);
        // A uniform scale keeps the angle.
        assert!((big.axis_deg.expect("axis") - 30.0).abs() < 1e-4);
    }

    #[test]
    fn file_name_has_five_digits() {
        assert_eq!(mask_file_name(17), "00017.png");
        assert_eq!(mask_file_name(123456), "123456.png");
    }

    #[test]
    fn record_serialises_with_the_issue_keys() {
        let seg = Segmentation {
            silhouette: ImageGray8::new(2, 2),
            labels: ImageGray8::new(2, 2),
            area_px: 3,
            centroid_in_image: Some(Vec2::new(1.0, 2.0)),
            axis_deg: Some(-3.5),
            head_top_in_image: None,
            skin_blobs: vec![super::super::SkinBlob {
                label: SkinLabel::LeftHand,
                center_in_image: Vec2::new(5.0, 6.0),
                distal_in_image: Vec2::new(5.0, 6.0),
                area_px: 40,
                bbox: [0; 4],
            }],
            extremities: vec![super::super::Extremity {
                label: ExtremityLabel::Foot,
                point_in_image: Vec2::new(7.0, 8.0),
                l_value: 99.0,
                prominence: 10.0,
            }],
            face_hand_merged: false,
            contour_in_image: Vec::new(),
            body_height_px: 100.0,
            other_regions: Vec::new(),
        };
        let json = serde_json::to_value(seg.record(17)).expect("json");
        assert_eq!(
            json,
            serde_json::json!({
                "frame": 17, "centroid": [1.0, 2.0], "axis_deg": -3.5, "head_top": null,
                "skin": [{"label": "left_hand", "center": [5.0, 6.0], "area": 40}],
                "extremities": [{"label": "foot", "point": [7.0, 8.0], "l_value": 99.0}],
                "face_hand_merged": false
            })
        );
    }

    #[test]
    fn mask_png_round_trips() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(mask_file_name(3));
        let mut m = ImageGray8::new(7, 5);
        m.set(2, 3, 255);
        write_mask_png(&path, &m).expect("write");
        let back = imgcodecs::imread(path.to_str().expect("utf8"), imgcodecs::IMREAD_UNCHANGED)
            .expect("read");
        use opencv::prelude::*;
        assert_eq!((back.cols(), back.rows(), back.channels()), (7, 5, 1));
        assert_eq!(*back.at_2d::<u8>(3, 2).expect("px"), 255);
        assert_eq!(*back.at_2d::<u8>(0, 0).expect("px"), 0);
        let bad = write_mask_png(Path::new("/nonexistent-dir/x.png"), &m).expect_err("no dir");
        assert!(bad.to_string().contains("/nonexistent-dir/x.png"), "{bad}");
    }
}
