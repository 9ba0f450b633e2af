//! The tuning set and the report set: the one place that says which clips
//! and scene settings anything may be chosen on, and which ones only
//! report.
//!
//! Every default of the method (thresholds, weights, filters, the
//! automatic initialisation's spacing) is chosen on [`TUNING_SET`] only.
//! [`REPORT_SET`] holds motions or performers that none of the tuning
//! clips has (checked by the tests below: each report clip differs from
//! every tuning clip in its performer or in its motion), rendered with
//! scene settings the way webcams vary (stature, distance, camera height
//! and tilt, field of view, off-centre, outfits that contrast little with
//! the wall, textured clothes, a face, motion blur, H.264 quality), none of
//! which the tuning set uses. The README's headline figures are the report
//! set's; the tuning set's table stands beside them, so the gap between the
//! two is visible.
//!
//! Clips are paths under `../shared/data/mocap` (its SOURCES.md), or
//! `builtin:NAME` for a scripted motion of `mocapd synth --builtin`.

/// What kind of motion a clip is; the targets differ by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Category {
    /// The arms move, the body mostly stands (wave, raise, drink, punch).
    Arms,
    /// The whole body moves (walk, kick, hop, jump, bow, side step).
    WholeBody,
    /// A dance: whole body, fast, with turns.
    Dance,
}

impl Category {
    /// Lower-case name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Category::Arms => "arms",
            Category::WholeBody => "whole body",
            Category::Dance => "dance",
        }
    }

    /// The 2D target for this kind of motion, % of body height.
    pub fn target_2d_pct(self) -> f32 {
        match self {
            Category::Arms => 1.0,
            Category::WholeBody => 2.0,
            Category::Dance => 3.0,
        }
    }

    /// The acceleration-error target, cm/frame² (dances' true
    /// motion itself accelerates about 1 cm/frame²).
    pub fn target_accel_cm(self) -> f32 {
        match self {
            Category::Dance => 1.0,
            _ => 0.5,
        }
    }
}

/// The foot-skate target on planted frames, cm/s.
pub const TARGET_FOOT_SKATE_CM_PER_S: f32 = 5.0;

/// One recording of a set: a clip and the scene it is rendered in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetClip {
    /// Path under `../shared/data/mocap`, or `builtin:NAME`.
    pub motion: &'static str,
    /// Short name for tables.
    pub name: &'static str,
    /// Who performed it (the mocap subject; `bandai` for all of the
    /// Bandai Namco set, whose performers per style are not published;
    /// `scripted` for the built-in motions).
    pub performer: &'static str,
    /// What is performed, so that a motion stays on one side.
    pub action: &'static str,
    pub category: Category,
    /// `mocapd synth` arguments of the scene, besides the clip, `--out`,
    /// `--duration` and `--seed`.
    pub scene: &'static [&'static str],
}

impl SetClip {
    /// The scene arguments joined for a table.
    pub fn scene_text(&self) -> String {
        if self.scene.is_empty() {
            "defaults".into()
        } else {
            self.scene.join(" ")
        }
    }
}

/// The prefix of [`SetClip::motion`] that names a built-in motion.
pub const BUILTIN_PREFIX: &str = "builtin:";

/// Seconds of each clip rendered after the held initial pose (all of a
/// built-in motion, which is shorter).
pub const SET_CLIP_SECONDS: f64 = 8.0;

/// The clips and scenes everything is tuned on: the accuracy table's
/// eleven (where the depth rule, the deadband and the filters were
/// chosen), the automatic initialisation's four (Bandai bye, byebye, walk,
/// wave both hands), all in the renderer's default scene but for the
/// backgrounds.
pub const TUNING_SET: &[SetClip] = &[
    SetClip {
        motion: "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        name: "raise both hands",
        performer: "bandai",
        action: "raise",
        category: Category::Arms,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "bandai/dataset-2_wave-right-hand_normal_018.bvh",
        name: "wave right hand",
        performer: "bandai",
        action: "wave",
        category: Category::Arms,
        scene: &["--background", "cluttered"],
    },
    SetClip {
        motion: "bandai/dataset-2_wave-both-hands_normal_012.bvh",
        name: "wave both hands",
        performer: "bandai",
        action: "wave",
        category: Category::Arms,
        scene: &["--background", "wood"],
    },
    SetClip {
        motion: "bandai/dataset-1_bye_normal_001.bvh",
        name: "bye",
        performer: "bandai",
        action: "bye",
        category: Category::Arms,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "bandai/dataset-1_byebye_normal_001.bvh",
        name: "byebye",
        performer: "bandai",
        action: "bye",
        category: Category::Arms,
        scene: &["--background", "cluttered"],
    },
    SetClip {
        motion: "accad/Male1_A3_SwingArms.bvh",
        name: "ACCAD swing arms",
        performer: "accad-male1",
        action: "swing arms",
        category: Category::Arms,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "accad/Male1_B22_SideStepLeft.bvh",
        name: "ACCAD side step",
        performer: "accad-male1",
        action: "side step",
        category: Category::WholeBody,
        scene: &["--background", "cluttered"],
    },
    SetClip {
        motion: "cmu/02_01_leeds.bvh",
        name: "CMU walk",
        performer: "cmu-02",
        action: "walk",
        category: Category::WholeBody,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "bandai/dataset-1_walk_normal_001.bvh",
        name: "Bandai walk",
        performer: "bandai",
        action: "walk",
        category: Category::WholeBody,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "builtin:jumping-jacks",
        name: "jumping jacks (scripted)",
        performer: "scripted",
        action: "jumping jacks",
        category: Category::WholeBody,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "builtin:side-twist",
        name: "side twists (scripted)",
        performer: "scripted",
        action: "side twist",
        category: Category::WholeBody,
        scene: &["--background", "cluttered"],
    },
    SetClip {
        motion: "builtin:reaching",
        name: "reaching (scripted)",
        performer: "scripted",
        action: "reaching",
        category: Category::WholeBody,
        scene: &["--background", "wood"],
    },
    SetClip {
        motion: "builtin:hands-cross-face",
        name: "hands over the face (scripted)",
        performer: "scripted",
        action: "hands over face",
        category: Category::Arms,
        scene: &["--background", "plain"],
    },
    SetClip {
        motion: "bandai/dataset-1_dance-short_normal_001.bvh",
        name: "Bandai dance",
        performer: "bandai",
        action: "dance",
        category: Category::Dance,
        scene: &["--background", "plain"],
    },
];

/// The clips and scenes that only report: performers (CMU subjects 1, 5,
/// 10, 12, 14, 131) or motions (Bandai bow, call, guide, kick, punch) that
/// no tuning clip has, each in a scene unlike the tuning set's defaults.
/// The field of view is diagonal (webcams quote it so; the default,
/// 38° vertical at 4:3, is 59.7°); a subject whose raised hands would leave
/// the image at a narrow view stands farther away.
pub const REPORT_SET: &[SetClip] = &[
    SetClip {
        motion: "cmu-daz/14_04.bvh",
        name: "CMU drink soda",
        performer: "cmu-14",
        action: "drink",
        category: Category::Arms,
        scene: &[
            "--height-cm",
            "158",
            "--camera-distance-cm",
            "300",
            "--fov-deg",
            "72",
            "--face",
            "--texture",
            "stripes",
            "--background",
            "cluttered",
        ],
    },
    SetClip {
        motion: "cmu-daz/14_12.bvh",
        name: "CMU wash windows",
        performer: "cmu-14",
        action: "wash windows",
        category: Category::Arms,
        scene: &[
            "--height-cm",
            "183",
            "--camera-distance-cm",
            "450",
            "--camera-height-cm",
            "170",
            "--tilt-deg",
            "12",
            "--face",
            "--crf",
            "30",
        ],
    },
    SetClip {
        motion: "bandai/dataset-1_punch_normal_001.bvh",
        name: "Bandai punch",
        performer: "bandai",
        action: "punch",
        category: Category::Arms,
        scene: &[
            "--height-cm",
            "175",
            "--subject-x-cm",
            "-45",
            "--face",
            "--texture",
            "logo",
            "--motion-blur",
            "0.5",
            "--background",
            "wood",
        ],
    },
    SetClip {
        motion: "bandai/dataset-1_call_normal_001.bvh",
        name: "Bandai call",
        performer: "bandai",
        action: "call",
        category: Category::Arms,
        scene: &[
            "--height-cm",
            "165",
            "--upper",
            "c8c8bc",
            "--lower",
            "9a9a90",
            "--face",
            "--camera-distance-cm",
            "400",
            "--fov-deg",
            "55",
        ],
    },
    SetClip {
        motion: "bandai/dataset-1_guide_feminine_001.bvh",
        name: "Bandai guide (feminine)",
        performer: "bandai",
        action: "guide",
        category: Category::Arms,
        scene: &[
            "--height-cm",
            "152",
            "--camera-distance-cm",
            "260",
            "--fov-deg",
            "78",
            "--camera-height-cm",
            "90",
            "--tilt-deg",
            "-8",
            "--face",
            "--sleeves",
            "short",
            "--crf",
            "28",
        ],
    },
    SetClip {
        motion: "cmu-daz/12_01.bvh",
        name: "CMU walk (subject 12)",
        performer: "cmu-12",
        action: "walk",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "190",
            "--camera-distance-cm",
            "480",
            "--face",
            "--texture",
            "stripes",
            "--motion-blur",
            "0.5",
            "--crf",
            "26",
        ],
    },
    SetClip {
        motion: "cmu-daz/10_01.bvh",
        name: "CMU soccer kick",
        performer: "cmu-10",
        action: "kick",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "178",
            "--subject-x-cm",
            "40",
            "--fov-deg",
            "68",
            "--face",
            "--background",
            "cluttered",
            "--motion-blur",
            "0.5",
        ],
    },
    SetClip {
        motion: "cmu-daz/14_07.bvh",
        name: "CMU jump, reach, tiptoe",
        performer: "cmu-14",
        action: "jump reach",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "170",
            "--camera-distance-cm",
            "420",
            "--camera-height-cm",
            "150",
            "--tilt-deg",
            "6",
            "--face",
            "--texture",
            "logo",
            "--crf",
            "30",
        ],
    },
    SetClip {
        motion: "cmu/01_01.bvh",
        name: "CMU forward hops",
        performer: "cmu-01",
        action: "hop",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "186",
            "--camera-distance-cm",
            "460",
            "--face",
            "--upper",
            "b0b0a8",
            "--background",
            "plain",
            "--motion-blur",
            "0.5",
        ],
    },
    SetClip {
        motion: "cmu/131_03_3dsmax.bvh",
        name: "CMU hop (subject 131)",
        performer: "cmu-131",
        action: "hop",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "160",
            "--camera-distance-cm",
            "330",
            "--fov-deg",
            "64",
            "--face",
            "--texture",
            "stripes",
            "--background",
            "wood",
            "--crf",
            "28",
        ],
    },
    SetClip {
        motion: "bandai/dataset-1_kick_normal_001.bvh",
        name: "Bandai kick",
        performer: "bandai",
        action: "kick",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "192",
            "--camera-distance-cm",
            "500",
            "--subject-x-cm",
            "-35",
            "--face",
            "--motion-blur",
            "0.5",
            "--crf",
            "26",
        ],
    },
    SetClip {
        motion: "bandai/dataset-1_bow_old_001.bvh",
        name: "Bandai bow (old)",
        performer: "bandai",
        action: "bow",
        category: Category::WholeBody,
        scene: &[
            "--height-cm",
            "156",
            "--camera-distance-cm",
            "280",
            "--fov-deg",
            "75",
            "--camera-height-cm",
            "130",
            "--tilt-deg",
            "5",
            "--face",
            "--texture",
            "logo",
        ],
    },
    SetClip {
        motion: "cmu/05_06_leeds.bvh",
        name: "CMU modern dance (turns)",
        performer: "cmu-05",
        action: "dance",
        category: Category::Dance,
        scene: &[
            "--height-cm",
            "168",
            "--camera-distance-cm",
            "420",
            "--face",
            "--texture",
            "stripes",
            "--motion-blur",
            "0.5",
            "--crf",
            "28",
        ],
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_clip_is_on_both_sides() {
        for r in REPORT_SET {
            assert!(
                TUNING_SET.iter().all(|t| t.motion != r.motion),
                "{} is in both sets",
                r.motion
            );
        }
    }

    #[test]
    fn every_report_clip_has_a_new_performer_or_a_new_motion() {
        for r in REPORT_SET {
            let same_performer = TUNING_SET.iter().any(|t| t.performer == r.performer);
            let same_action = TUNING_SET.iter().any(|t| t.action == r.action);
            assert!(
                !(same_performer && same_action),
                "{}: both its performer {} and its motion {} are tuned on",
                r.name,
                r.performer,
                r.action
            );
        }
    }

    #[test]
    fn the_automatic_initialisations_tuning_clips_stay_on_the_tuning_side() {
        for clip in [
            "bandai/dataset-1_bye_normal_001.bvh",
            "bandai/dataset-1_byebye_normal_001.bvh",
            "bandai/dataset-1_walk_normal_001.bvh",
            "bandai/dataset-2_wave-both-hands_normal_012.bvh",
        ] {
            assert!(TUNING_SET.iter().any(|t| t.motion == clip), "{clip}");
        }
    }

    #[test]
    fn report_scenes_vary_and_tuning_scenes_keep_the_defaults() {
        // Every report scene changes more than the background: stature,
        // distance, view or look.
        for r in REPORT_SET {
            assert!(
                r.scene
                    .iter()
                    .any(|a| a.starts_with("--") && *a != "--background"),
                "{}",
                r.name
            );
        }
        for t in TUNING_SET {
            assert!(
                t.scene
                    .iter()
                    .all(|a| !a.starts_with("--") || *a == "--background"),
                "{}",
                t.name
            );
        }
    }

    #[test]
    fn every_set_has_each_category() {
        for set in [TUNING_SET, REPORT_SET] {
            for c in [Category::Arms, Category::WholeBody, Category::Dance] {
                assert!(set.iter().any(|s| s.category == c), "{c:?}");
            }
        }
    }
}
