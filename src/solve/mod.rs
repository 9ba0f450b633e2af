//! The solve stage (the seed paper's steps 2e and 3): tracked 2D points → 3D
//! points → a [`Pose`] of the mocapd skeleton (BVH motion).
//!
//! Per frame:
//! 1. the 2D points are optionally smoothed ([`FilterConfig`]);
//! 2. torso: Hips, Spine, Chest and Neck rotate in the image plane to follow
//!    the tracked torso points (head and torso at depth 0); the Hips roll
//!    comes from the Hips→Neck direction or the silhouette's principal axis
//!    ([`RootRotation`]);
//! 3. limbs: each bone's depth difference is sqrt(l² − d²) with the sign
//!    chosen by [`DepthSignRule`]; then Tolani–Goswami–Badler IK
//!    ([`ik::solve_limb`]) puts the hand (foot) on its lifted point, with
//!    the swivel angle of the lifted elbow (knee) by the seed's rule;
//! 4. root translation from the Hips point or the silhouette centroid
//!    ([`RootTranslation`]), pixels → cm through the skeleton's scale;
//! 5. foot contact ([`contact`]): a foot the image shows planted is held
//!    where it locked and its leg re-solved to reach it (the root sinks by
//!    millimetres when a straight leg falls short).
//!
//! A lost frame repeats the last pose.
//!
//! ## The depth sign rule ([`DepthSignRule::Plausible`], the default)
//!
//! Per limb and frame, each of the four sign pairs (upper bone, lower bone)
//! is scored and the cheapest kept ([`SignCosts`]):
//! - temporal continuity: distance of each bone's depth from its
//!   constant-velocity prediction (a bone sweeping through the image plane
//!   keeps going; the initial pose is taken to lie in the plane);
//! - joint limits: knees bend one way, so a knee on the back side of the
//!   hip–foot axis is penalised; elbows likewise, but only while the hand is
//!   below the shoulder (a raised arm's elbow may point anywhere);
//! - a weak prior for limbs in front of the body (shoulders and hips flex
//!   forward far more than they extend);
//! - evidence when the tracker supplies it (occlusion order, apparent
//!   thickness), in [`SolveInput::depth_evidence`].
//!
//! Measured from the TRUE 2D points of the shared real clips through the
//! synthetic webcam (`cargo test --test it solve::real -- --nocapture`):
//! MPJPE on 8 arm motions 3.71 cm (true sign 3.32, depth 0 5.47, toward
//! the camera 4.60); on 10 whole-body motions 7.66 cm (true sign 5.84,
//! depth 0 9.35, toward the camera 10.43). With 1.5 px of point noise:
//! 4.24 and 7.75 cm (`solve::real_clips_filter_effect`). The weights were tuned on these
//! clips (`solve::sweep_sign_costs`); on independent smooth random motion
//! (`solve::plausible_sign_beats_depth_zero_and_toward_camera`) the rule
//! also beats depth 0 by 2× or more.

pub mod contact;
pub mod depth;
pub mod filter;
pub mod ik;
#[cfg(test)]
mod tests;
pub mod thickness;
pub mod trunk;

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

pub use contact::FootLockConfig;
pub use depth::{DepthModel, DepthSignRule, SignCosts};
pub use filter::{FilterConfig, OneEuro, OneEuroConfig};
pub use ik::{Limb, LimbRest, LimbSolution};
pub use trunk::TrunkRule;

use crate::skeleton::{InitPoints, Joint, Pose, Skeleton, JOINT_COUNT};
use contact::{FloorLine, FootContact};
use depth::{LimbDepthState, LimbImage};
use trunk::YawSign;

/// Errors of the solve stage.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// A tracked point of a frame that is not lost is NaN or infinite.
    #[error("solve input at time {time_s} s: point of {joint} is not finite: {point}")]
    NonFinitePoint {
        time_s: f64,
        joint: Joint,
        point: Vec2,
    },
    /// The centroid or principal axis of a frame is NaN or infinite.
    #[error("solve input at time {time_s} s: {field} is not finite")]
    NonFiniteEvidence { time_s: f64, field: &'static str },
    /// A configuration value is out of its range.
    #[error("solve config: {key} = {value} is invalid: {expected}")]
    BadConfig {
        key: &'static str,
        value: f32,
        expected: &'static str,
    },
}

/// Where the root translation comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RootTranslation {
    /// The tracked Hips point. The default: the silhouette centroid moves
    /// with the arms (raising both arms lifts it by several cm), while the
    /// tracked Hips point follows the pelvis.
    HipsPoint,
    /// The silhouette centroid's displacement since the first frame (the
    /// seed's rule); falls back to the Hips point when a frame has none.
    Centroid,
}

/// Where the root (Hips) rotation about the camera axis comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RootRotation {
    /// The direction Hips → Neck of the tracked points (default: the points
    /// are what the limbs hang from, so the torso stays consistent with
    /// them).
    HipsToNeck,
    /// The change of the silhouette's principal-axis angle since the first
    /// frame (the seed's rule); falls back to Hips → Neck when a frame has
    /// none.
    PrincipalAxis,
}

/// Configuration of the solve stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolveConfig {
    /// Sign rule of the limb depths.
    pub depth_sign: DepthSignRule,
    /// How [`DepthSignRule::Plausible`] finds the depths it signs for the
    /// arms. Per bone measures best: with `limb` for the arms too, an
    /// earlier run of `accuracy::depth_model_sweep` (9 real clips, `fit`
    /// points) gave a mean MPJPE of 5.55 cm against 5.42.
    pub depth_model_arms: DepthModel,
    /// The same for the legs: `limb` (mean 5.29 cm against 5.53 with
    /// `per_bone` everywhere, the seed's rule): the segmentation shows no
    /// knee inside a trouser leg, so the tracked knee slides along a
    /// straight leg, which per bone reads as depth.
    pub depth_model_legs: DepthModel,
    /// Weights of [`DepthSignRule::Plausible`].
    pub sign_costs: SignCosts,
    /// Temporal filter of the 2D points.
    pub filter: FilterConfig,
    /// Temporal filter of the limb points' depths after the sign choice
    /// (sqrt(l² − d²) amplifies 2D noise where the bone is nearly in the
    /// image plane, and a sign change is a jump).
    pub depth_filter: FilterConfig,
    /// Apply step 3 of the seed's swivel rule (fold the swivel angle into
    /// (−90°, 90°)).
    pub fold_swivel: bool,
    /// Lean the trunk toward the camera by the foreshortening of Hips→Neck
    /// (sqrt(l² − d²) as for the limbs, with l its initial image length
    /// times `TRUNK_LEAN_DEADBAND`):
    /// the trunk flexes forward 80° or more but extends only 20–30°, so a
    /// shortened trunk leans forward. Off (the default), the trunk stays at
    /// depth 0 (the seed's rule): over synth seeds 1–4 of the accuracy
    /// table's 11 clips (44 runs) the lean made the `fit` takes' MPJPE
    /// worse by 0.03 cm (standard error 0.011, better in 2 of 44): tracked
    /// trunks come out short too (jumping jacks 2.43 → 2.65 cm), and the
    /// one clip that bends forward (the scripted reaching) gained nothing
    /// (6.14 → 6.12 cm).
    pub torso_lean: bool,
    /// How the trunk turns ([`trunk`]): `plane` (the seed's: in the image
    /// plane only) or `yaw` (also about its long axis, by the shoulders'
    /// and hips' foreshortening, signed by the face).
    pub trunk: TrunkRule,
    /// Occlusion order as depth evidence: a hand drawn over the trunk or
    /// the face is in front of the body, so its upper arm points forward
    /// (a hand cannot reach there behind the body and stay visible).
    /// Weighed by [`SignCosts::evidence`].
    pub hand_over_body_evidence: bool,
    /// Apparent thickness as depth evidence ([`thickness::ThicknessCue`]):
    /// a forearm wider than its in-plane reference is nearer the camera
    /// (a pinhole camera), a narrower one farther. Weighed by
    /// [`SignCosts::evidence`]; the solve stage measures it on the
    /// segmentation's silhouette. Measured with `fit` (`accuracy::table`):
    /// MPJPE on the scripted side twists 7.74 → 6.21 cm (depth 0: 6.57),
    /// reaching 5.65 → 5.15, hands over the face 3.06 → 2.21, the 7 real
    /// clips within 0.01 cm.
    pub thickness_evidence: bool,
    /// A limb bone takes depth only once its image is shorter than this
    /// fraction of its length (1: the seed's sqrt(l² − d²) as written).
    /// Tracked bones come out a few per cent short of their length even
    /// when they lie in the image plane, and sqrt(l² − d²) turns 4 %
    /// of shortening into 28 % of the bone's length in depth. Over synth
    /// seeds 1–4 of the accuracy table's 11 clips (44 runs), 0.98 takes
    /// the `fit` takes' MPJPE down by 0.26 cm against 1.0 (standard error
    /// 0.046; better on every clip's mean), 0.99 by 0.18 and 0.96 by 0.23;
    /// the `seed` takes' by 0.09. On the true 2D points it costs about
    /// 0.2 cm (`accuracy::deadband_sweep`): it hides tracker error, and the
    /// takes come from tracked points.
    pub limb_deadband: f32,
    /// The same for the legs (their depth is the largest error left on
    /// footage we did not make: feet tracked within a pixel, tens of cm
    /// off in depth).
    pub limb_deadband_legs: f32,
    /// Depth that never hurts: the sign-cost margin at which an arm's
    /// chosen depth counts in full; below it the depth shrinks in
    /// proportion toward the image plane ([`depth::sign_confidence`]).
    /// 0: always in full (the seed's rule). 1 is the smallest of 0, 0.01,
    /// 0.03, 0.1, 0.3, 1 with which no recording of the tuning set
    /// (`eval::sets::TUNING_SET`) loses to depth 0 from the same 2D
    /// (`accuracy::depth_confidence_sweep`: 2 of 14 lose below it, jumping
    /// jacks and reaching); it costs 0.26 cm of the tuning set's mean MPJPE
    /// (4.51 → 4.77 cm: raise both hands 4.02 → 5.33, hands over the face
    /// 2.50 → 3.60).
    pub depth_sign_margin_arms: f32,
    /// The same for the legs: 0, since no margin of the sweep moved the
    /// tuning set's mean by more than 0.01 cm (the legs' whole-limb sign is
    /// seldom close; their error is depth magnitude, not sign).
    pub depth_sign_margin_legs: f32,
    /// Planted feet held where they stand ([`contact`]).
    pub foot_lock: FootLockConfig,
    /// Source of the root translation.
    pub root_translation: RootTranslation,
    /// Source of the root rotation.
    pub root_rotation: RootRotation,
}

/// The trunk leans only once its image is shorter than this fraction of its
/// initial length (a lean beyond acos(0.93) ≈ 22°): below it, 1–2 px of
/// point noise on a ~100 px trunk would read as a wobbling lean of up to
/// 10°. Best of 1.0, 0.97, 0.93, 0.90 on the real clips with 1.5 px noise
/// (`solve::real_clips_filter_effect`).
const TRUNK_LEAN_DEADBAND: f32 = 0.93;

/// One Euro setting of both filters, chosen on the tuning set
/// (`eval::sets::TUNING_SET`) with `accuracy::motion_sweep`: the least
/// acceleration error (jitter) among the settings that add at most one
/// frame of lag to the unfiltered takes (0.52 frames, the tracker's own),
/// keeping 0.1 frame of margin. Tuning-set means: accel 0.389 cm/frame²,
/// lag 1.38 frames, MPJPE 4.76 cm, against 0.417, 1.14 and 4.73 for the
/// setting before (1 Hz, 0.03, chosen on 1.5 px of synthetic noise) and
/// 1.348, 0.52 and 4.79 unfiltered; 0.5 Hz with β 0.02 (accel 0.355) lags
/// 1.51 frames, on the limit.
pub const DEFAULT_ONE_EURO: OneEuroConfig = OneEuroConfig {
    min_cutoff_hz: 0.3,
    beta: 0.03,
    d_cutoff_hz: 1.0,
};

impl Default for SolveConfig {
    /// The configuration that measures best in `tests/it/solve.rs`.
    fn default() -> SolveConfig {
        SolveConfig {
            depth_sign: DepthSignRule::Plausible,
            depth_model_arms: DepthModel::PerBone,
            depth_model_legs: DepthModel::Limb,
            sign_costs: SignCosts::default(),
            filter: FilterConfig::OneEuro(DEFAULT_ONE_EURO),
            depth_filter: FilterConfig::OneEuro(DEFAULT_ONE_EURO),
            fold_swivel: false,
            torso_lean: false,
            trunk: TrunkRule::Plane,
            hand_over_body_evidence: true,
            thickness_evidence: true,
            limb_deadband: 0.98,
            limb_deadband_legs: 0.98,
            depth_sign_margin_arms: 1.0,
            depth_sign_margin_legs: 0.0,
            foot_lock: FootLockConfig::default(),
            root_translation: RootTranslation::HipsPoint,
            root_rotation: RootRotation::HipsToNeck,
        }
    }
}

impl SolveConfig {
    /// Whether the forearms' apparent widths should be measured: only the
    /// plausible depth rule's sign costs read them
    /// ([`SolveInput::lower_middle_forward`]).
    pub fn reads_thickness(&self) -> bool {
        self.thickness_evidence && self.depth_sign == DepthSignRule::Plausible
    }

    /// Checks every numeric value; the error names the key.
    pub fn validate(&self) -> Result<(), SolveError> {
        let check = |key: &'static str, value: f32, ok: bool, expected: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SolveError::BadConfig {
                    key,
                    value,
                    expected,
                })
            }
        };
        let c = &self.sign_costs;
        for (key, value) in [
            ("sign_costs.continuity", c.continuity),
            ("sign_costs.bend_limit_arms", c.bend_limit_arms),
            ("sign_costs.bend_limit_legs", c.bend_limit_legs),
            ("sign_costs.front_prior_arms", c.front_prior_arms),
            ("sign_costs.front_prior_legs", c.front_prior_legs),
            ("sign_costs.evidence", c.evidence),
            ("sign_costs.middle_fit", c.middle_fit),
        ] {
            check(key, value, value >= 0.0, "a finite weight ≥ 0")?;
        }
        check(
            "sign_costs.velocity_carry",
            c.velocity_carry,
            (0.0..=1.0).contains(&c.velocity_carry),
            "a fraction in [0, 1]",
        )?;
        for (key, value) in [
            ("depth_sign_margin_arms", self.depth_sign_margin_arms),
            ("depth_sign_margin_legs", self.depth_sign_margin_legs),
        ] {
            check(
                key,
                value,
                value >= 0.0,
                "a cost margin ≥ 0 (0: depth in full)",
            )?;
        }
        let lock = &self.foot_lock;
        for (key, value) in [
            ("foot_lock.lock_speed_cm_s", lock.lock_speed_cm_s),
            ("foot_lock.floor_cm", lock.floor_cm),
            ("foot_lock.release_cm", lock.release_cm),
        ] {
            check(key, value, value > 0.0, "a finite value > 0")?;
        }
        check(
            "foot_lock.still_s",
            lock.still_s,
            lock.still_s >= 0.0,
            "a duration ≥ 0 s",
        )?;
        for (key, value) in [
            ("limb_deadband", self.limb_deadband),
            ("limb_deadband_legs", self.limb_deadband_legs),
        ] {
            check(
                key,
                value,
                value > 0.5 && value <= 1.0,
                "a fraction in (0.5, 1]",
            )?;
        }
        let filters = [
            (
                self.filter,
                ["filter.min_cutoff_hz", "filter.beta", "filter.d_cutoff_hz"],
            ),
            (
                self.depth_filter,
                [
                    "depth_filter.min_cutoff_hz",
                    "depth_filter.beta",
                    "depth_filter.d_cutoff_hz",
                ],
            ),
        ];
        for (filter, [min_cutoff_key, beta_key, d_cutoff_key]) in filters {
            if let FilterConfig::OneEuro(f) = filter {
                check(
                    min_cutoff_key,
                    f.min_cutoff_hz,
                    f.min_cutoff_hz > 0.0,
                    "a cutoff > 0 Hz",
                )?;
                check(beta_key, f.beta, f.beta >= 0.0, "a finite value ≥ 0")?;
                check(
                    d_cutoff_key,
                    f.d_cutoff_hz,
                    f.d_cutoff_hz > 0.0,
                    "a cutoff > 0 Hz",
                )?;
            }
        }
        Ok(())
    }
}

/// One frame of the tracking stage's output, as the solver needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInput {
    /// Capture time of the frame, s (drives the filter).
    pub time_s: f64,
    /// Tracked 2D points, pixels (init.json's coordinates).
    pub points_in_image: [Vec2; JOINT_COUNT],
    /// Tracking confidence per point in [0, 1] (carried; not used yet).
    pub confidence: [f32; JOINT_COUNT],
    /// Tracking is lost at this frame: the last pose is repeated.
    pub lost: bool,
    /// Silhouette centroid, pixels.
    pub centroid_in_image: Option<Vec2>,
    /// Silhouette principal-axis angle from the image's up direction,
    /// degrees, positive when the upper end leans to image +x.
    pub axis_deg: Option<f32>,
    /// Evidence per joint that it is nearer the camera than its parent, in
    /// [−1, 1] (e.g. occlusion order from the label image); used for
    /// elbows, hands, knees and feet. The solver adds its own "hand over
    /// the body" evidence ([`SolveConfig::hand_over_body_evidence`]); the
    /// forearms' apparent thickness comes in `lower_middle_forward`.
    pub depth_evidence: [Option<f32>; JOINT_COUNT],
    /// Evidence per limb ([`Limb::ALL`] order) that the middle of its lower
    /// bone is nearer the camera than the limb's root, in [−1, 1]
    /// (apparent thickness, [`thickness::ThicknessCue`]).
    pub lower_middle_forward: [Option<f32>; 4],
    /// Where the face sits across the head, in [−1, 1], positive toward
    /// image +x ([`trunk::face_turn`]): the sign of the trunk's yaw.
    pub face_turn: Option<f32>,
}

impl SolveInput {
    /// A tracked frame with the given points and no extra evidence.
    pub fn from_points(time_s: f64, points_in_image: [Vec2; JOINT_COUNT]) -> SolveInput {
        SolveInput {
            time_s,
            points_in_image,
            confidence: [1.0; JOINT_COUNT],
            lost: false,
            centroid_in_image: None,
            axis_deg: None,
            depth_evidence: [None; JOINT_COUNT],
            lower_middle_forward: [None; 4],
            face_turn: None,
        }
    }
}

/// The solver's result for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOutput {
    /// The pose (BVH motion line).
    pub pose: Pose,
    /// The lifted 3D points the pose was solved from, world cm (torso at
    /// the root's depth).
    pub points_cm: [Vec3; JOINT_COUNT],
    /// Whether each limb's target was reachable ([`Limb::ALL`] order).
    pub limbs_reached: [bool; 4],
    /// The frame repeats the last pose (lost).
    pub repeated: bool,
}

/// The solve stage: one [`Solver::process`] call per frame from the
/// initial frame on.
#[derive(Debug, Clone)]
pub struct Solver {
    skeleton: Skeleton,
    cfg: SolveConfig,
    limbs: [LimbRest; 4],
    init_points: [Vec2; JOINT_COUNT],
    rest_trunk_cm: f32,
    /// Signed widths of the shoulders and of the hips across the trunk at
    /// the initial frame, cm ([`trunk::width_across`]).
    rest_widths_cm: [f32; 2],
    yaw_sign: YawSign,
    first_centroid: Option<Vec2>,
    first_axis_deg: Option<f32>,
    depth_states: [LimbDepthState; 4],
    filters: Option<Vec<[OneEuro; 2]>>,
    depth_filters: Option<[OneEuro; JOINT_COUNT]>,
    floor: FloorLine,
    feet: [FootContact; 2],
    last_time_s: Option<f64>,
    last_dt_s: f32,
    last: Option<SolveOutput>,
}

impl Solver {
    /// A solver for `skeleton` measured from `init`.
    pub fn new(skeleton: Skeleton, init: &InitPoints, cfg: &SolveConfig) -> Solver {
        let limbs = Limb::ALL.map(|limb| limb.rest(&skeleton));
        let filters = match cfg.filter {
            FilterConfig::None => None,
            FilterConfig::OneEuro(c) => Some(vec![[OneEuro::new(c); 2]; JOINT_COUNT]),
        };
        let depth_filters = match cfg.depth_filter {
            FilterConfig::None => None,
            FilterConfig::OneEuro(c) => Some([OneEuro::new(c); JOINT_COUNT]),
        };
        let rest_trunk_cm = init.points_in_image[Joint::Neck.index()]
            .distance(init.points_in_image[Joint::Hips.index()])
            * skeleton.cm_per_px;
        let rest_widths_cm = trunk_widths_cm(&init.points_in_image.map(|p| {
            let from_hips = p - init.points_in_image[Joint::Hips.index()];
            Vec2::new(from_hips.x, -from_hips.y) * skeleton.cm_per_px
        }));
        Solver {
            skeleton,
            cfg: *cfg,
            limbs,
            init_points: init.points_in_image,
            rest_trunk_cm,
            rest_widths_cm,
            yaw_sign: YawSign::default(),
            first_centroid: None,
            first_axis_deg: None,
            depth_states: [LimbDepthState::default(); 4],
            filters,
            depth_filters,
            floor: FloorLine::default(),
            feet: [FootContact::default(); 2],
            last_time_s: None,
            last_dt_s: 0.0,
            last: None,
        }
    }

    /// The skeleton poses are solved for.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// Solves one frame. A lost frame repeats the last pose (or solves the
    /// initial points when no frame came before).
    pub fn process(&mut self, input: &SolveInput) -> Result<SolveOutput, SolveError> {
        if input.lost {
            let mut out = match self.last {
                Some(last) => last,
                None => self.solve_points(&self.init_points.clone(), input, false),
            };
            out.repeated = true;
            self.last = Some(out);
            return Ok(out);
        }
        validate(input)?;
        if self.first_centroid.is_none() {
            self.first_centroid = input.centroid_in_image;
        }
        if self.first_axis_deg.is_none() {
            self.first_axis_deg = input.axis_deg;
        }
        let points = self.filtered(input);
        let out = self.solve_points(&points, input, true);
        self.last = Some(out);
        Ok(out)
    }

    fn filtered(&mut self, input: &SolveInput) -> [Vec2; JOINT_COUNT] {
        let dt_s = self.last_time_s.map_or(0.0, |t| (input.time_s - t) as f32);
        self.last_time_s = Some(input.time_s);
        self.last_dt_s = dt_s;
        let Some(filters) = self.filters.as_mut() else {
            return input.points_in_image;
        };
        let mut points = input.points_in_image;
        for (point, filter) in points.iter_mut().zip(filters.iter_mut()) {
            *point = Vec2::new(
                filter[0].filter(point.x, dt_s),
                filter[1].filter(point.y, dt_s),
            );
        }
        points
    }

    /// Frontal-plane position (X right, Y up, cm) of an image point relative
    /// to the initial Hips point.
    fn frontal_cm(&self, point: Vec2) -> Vec2 {
        let from_hips = point - self.init_points[Joint::Hips.index()];
        Vec2::new(from_hips.x, -from_hips.y) * self.skeleton.cm_per_px
    }

    /// Yaw of the chest (shoulders) and of the pelvis (hips), radians
    /// ([`trunk`]); both 0 with [`TrunkRule::Plane`] or while no face has
    /// given the turn's sign.
    fn trunk_yaws(
        &mut self,
        frontal: &[Vec2; JOINT_COUNT],
        face_turn: Option<f32>,
        update: bool,
    ) -> [f32; 2] {
        if self.cfg.trunk != TrunkRule::Yaw {
            return [0.0; 2];
        }
        let widths = trunk_widths_cm(frontal);
        let magnitudes = [0, 1]
            .map(|k| trunk::yaw_magnitude(widths[k], self.rest_widths_cm[k], trunk::YAW_DEADBAND));
        let mut sign = self.yaw_sign;
        let turned = magnitudes.iter().any(|&m| m > 0.0);
        let signed = sign.update(turned, face_turn);
        if update {
            self.yaw_sign = sign;
        }
        match signed {
            Some(s) => magnitudes.map(|m| s * m),
            None => [0.0; 2],
        }
    }

    fn solve_points(
        &mut self,
        points: &[Vec2; JOINT_COUNT],
        input: &SolveInput,
        update_depth: bool,
    ) -> SolveOutput {
        use Joint::*;
        let frontal = points.map(|p| self.frontal_cm(p));
        let at = |j: Joint| frontal[j.index()];
        let mut pose = Pose::rest(&self.skeleton);

        // Root translation: the rest hips height at the initial frame, moved
        // with the tracked point.
        let rest_hips = self.skeleton.rest_offsets_cm[Hips.index()];
        let root_shift = match (
            self.cfg.root_translation,
            input.centroid_in_image,
            self.first_centroid,
        ) {
            (RootTranslation::Centroid, Some(now), Some(first)) => {
                let d = (now - first) * self.skeleton.cm_per_px;
                Vec2::new(d.x, -d.y)
            }
            _ => at(Hips),
        };
        pose.root_position_cm = rest_hips + Vec3::new(root_shift.x, root_shift.y, 0.0);

        // Torso in the image plane: each joint's world roll points its bone
        // at the next tracked torso point.
        let hips_roll = match (self.cfg.root_rotation, input.axis_deg, self.first_axis_deg) {
            // Image angles lean toward +x for positive values, a negative
            // roll about +Z (toward the camera).
            (RootRotation::PrincipalAxis, Some(now), Some(first)) => -(now - first).to_radians(),
            _ => roll_of(at(Neck) - at(Hips)),
        };
        let world_rolls = [
            (Hips, hips_roll),
            (Spine, roll_of(at(Chest) - at(Spine))),
            (Chest, roll_of(at(Neck) - at(Chest))),
            (Neck, roll_of(at(Head) - at(Neck))),
        ];
        let lean = if self.cfg.torso_lean {
            let span_cm = at(Neck).distance(at(Hips));
            Quat::from_rotation_x(
                depth::depth_magnitude_cm(TRUNK_LEAN_DEADBAND * self.rest_trunk_cm, span_cm)
                    .atan2(span_cm),
            )
        } else {
            Quat::IDENTITY
        };
        let [chest_yaw, hips_yaw] = self.trunk_yaws(&frontal, input.face_turn, update_depth);
        let yaws = [hips_yaw, 0.5 * (hips_yaw + chest_yaw), chest_yaw, chest_yaw];
        let mut parent_world = Quat::IDENTITY;
        for ((joint, roll), yaw) in world_rolls.into_iter().zip(yaws) {
            // Lean toward the camera first, then roll in the image plane: the
            // bone's image then has the tracked angle and the foreshortened
            // length. The yaw turns the bone about itself, so it changes
            // only where the shoulders and hips sit, not the bone's image.
            let world = Quat::from_rotation_z(roll) * lean * Quat::from_rotation_y(yaw);
            pose.local_rotations[joint.index()] = parent_world.inverse() * world;
            parent_world = world;
        }

        let mut evidence = input.depth_evidence;
        if self.cfg.hand_over_body_evidence {
            for (hand, elbow) in [(LeftHand, LeftLowerArm), (RightHand, RightLowerArm)] {
                if evidence[elbow.index()].is_none() && depth::over_body(points, hand) {
                    evidence[elbow.index()] = Some(1.0);
                }
            }
        }
        let world_rotations = self.skeleton.world_rotations(&pose);
        let floor_cm = if self.cfg.foot_lock.enabled && update_depth {
            let lower_foot_cm = at(LeftFoot).y.min(at(RightFoot).y);
            Some(self.floor.update(lower_foot_cm, self.last_dt_s))
        } else {
            None
        };
        let mut points_cm = frontal.map(|p| rest_hips + Vec3::new(p.x, p.y, 0.0));
        let mut limbs_reached = [true; 4];
        // Planted feet ([`contact`]): where each is held, with its leg's
        // swivel, solved once the root is known.
        let mut held: [Option<(Vec3, f32)>; 2] = [None; 2];
        for (k, limb) in Limb::ALL.into_iter().enumerate() {
            let [root, middle, end] = limb.joints();
            let parent = root.parent().unwrap_or(Hips);
            let parent_world = world_rotations[parent.index()];
            let image = LimbImage {
                rest: &self.limbs[k],
                is_arm: limb.is_arm(),
                deadband: if limb.is_arm() {
                    self.cfg.limb_deadband
                } else {
                    self.cfg.limb_deadband_legs
                },
                model: if limb.is_arm() {
                    self.cfg.depth_model_arms
                } else {
                    self.cfg.depth_model_legs
                },
                parent_world,
                points_cm: [at(root), at(middle), at(end)],
                evidence: [evidence[middle.index()], evidence[end.index()]],
                lower_middle_forward: input.lower_middle_forward[k],
                sign_margin_full: if limb.is_arm() {
                    self.cfg.depth_sign_margin_arms
                } else {
                    self.cfg.depth_sign_margin_legs
                },
            };
            let mut state = self.depth_states[k];
            let chosen = depth::limb_depths(
                self.cfg.depth_sign,
                &self.cfg.sign_costs,
                &image,
                &mut state,
            );
            if update_depth {
                self.depth_states[k] = state;
            }
            let depths = chosen.depths_cm;
            let middle_xy = rest_hips.truncate() + chosen.middle_cm;
            points_cm[middle.index()].x = middle_xy.x;
            points_cm[middle.index()].y = middle_xy.y;
            points_cm[middle.index()].z = depths[0];
            points_cm[end.index()].z = depths[0] + depths[1];
            if let (true, Some(filters)) = (update_depth, self.depth_filters.as_mut()) {
                for j in [middle, end] {
                    let z = &mut points_cm[j.index()].z;
                    *z = filters[j.index()].filter(*z, self.last_dt_s);
                }
            }

            let to_parent = parent_world.inverse();
            let middle_from_root =
                to_parent * (points_cm[middle.index()] - points_cm[root.index()]);
            let end_from_root = to_parent * (points_cm[end.index()] - points_cm[root.index()]);
            let swivel = ik::swivel_from_middle(
                &self.limbs[k],
                end_from_root,
                middle_from_root,
                self.cfg.fold_swivel,
            );
            let solution = ik::solve_limb(&self.limbs[k], end_from_root, swivel);
            if let (false, Some(floor_cm)) = (limb.is_arm(), floor_cm) {
                let root_world = self.limb_root_world(&pose, k, parent_world);
                let end_world = root_world + parent_world * self.limbs[k].reach_of(&solution);
                let foot = &mut self.feet[k - 2];
                let planted = foot.observe(&self.cfg.foot_lock, at(end), floor_cm, self.last_dt_s);
                if let Some(held_world) = foot.hold(&self.cfg.foot_lock, end_world, planted) {
                    held[k - 2] = Some((held_world, swivel));
                }
            }
            pose.local_rotations[root.index()] = solution.root_local;
            pose.local_rotations[middle.index()] = solution.middle_local;
            limbs_reached[k] = solution.reached;
        }
        if held.iter().any(Option::is_some) {
            self.reach_held_feet(&mut pose, &held, &mut points_cm, &mut limbs_reached);
        }
        SolveOutput {
            pose,
            points_cm,
            limbs_reached,
            repeated: false,
        }
    }

    /// World position of limb `k`'s root joint in `pose`: its parent's
    /// position plus the rotated rest offset (the legs' parent is the
    /// root, at the root position).
    fn limb_root_world(&self, pose: &Pose, k: usize, parent_world: Quat) -> Vec3 {
        debug_assert!(!Limb::ALL[k].is_arm(), "only the legs hang from the root");
        pose.root_position_cm + parent_world * self.limbs[k].root_offset_cm
    }

    /// Re-solves the legs whose feet are held so that they reach the held
    /// points. A held foot beyond its straight leg's reach (the tracked
    /// hips rise by a few pixels of noise while the legs stand straight)
    /// lowers the root until it is reached, by at most
    /// [`MAX_ROOT_DROP_CM`]: the foot then stays on the floor and the
    /// body sinks by millimetres instead.
    fn reach_held_feet(
        &self,
        pose: &mut Pose,
        held: &[Option<(Vec3, f32)>; 2],
        points_cm: &mut [Vec3; JOINT_COUNT],
        limbs_reached: &mut [bool; 4],
    ) {
        let hips_world = pose.local_rotations[Joint::Hips.index()].normalize();
        let mut drop_cm = 0.0f32;
        for (leg, target) in held.iter().enumerate() {
            let Some((held_world, _)) = target else {
                continue;
            };
            let k = leg + 2;
            let (upper_cm, lower_cm) = self.limbs[k].lengths_cm();
            let reach_cm = (upper_cm + lower_cm) * FULL_REACH_FRACTION;
            let d = *held_world - self.limb_root_world(pose, k, hips_world);
            let across_sq = d.x * d.x + d.z * d.z;
            if d.length() > reach_cm && across_sq < reach_cm * reach_cm {
                // Lower the root by dy so that |d + (0, dy, 0)| = reach.
                let dy = -(reach_cm * reach_cm - across_sq).sqrt() - d.y;
                drop_cm = drop_cm.max(dy.min(MAX_ROOT_DROP_CM));
            }
        }
        pose.root_position_cm.y -= drop_cm;
        let to_hips = hips_world.inverse();
        for (leg, target) in held.iter().enumerate() {
            let Some((held_world, swivel)) = *target else {
                continue;
            };
            let k = leg + 2;
            let [root, middle, end] = Limb::ALL[k].joints();
            let root_world = self.limb_root_world(pose, k, hips_world);
            let solution =
                ik::solve_limb(&self.limbs[k], to_hips * (held_world - root_world), swivel);
            pose.local_rotations[root.index()] = solution.root_local;
            pose.local_rotations[middle.index()] = solution.middle_local;
            limbs_reached[k] = solution.reached;
            points_cm[end.index()] = points_cm[root.index()] + (held_world - root_world);
        }
    }
}

/// A held foot counts as reached at this fraction of its leg's full
/// length: a hair short of straight, where the IK's knee flexion has no
/// slope and f32 rounding would leave the foot a few µm short.
const FULL_REACH_FRACTION: f32 = 0.9999;

/// The most a held foot lowers the root in one frame, cm: a few pixels of
/// hips noise at webcam scale (1–2 px ≈ 0.5–1 cm) with room to spare; a
/// larger shortfall is the foot leaving, which the lock's release handles.
const MAX_ROOT_DROP_CM: f32 = 3.0;

/// Signed widths of the shoulders and of the hips across the trunk axis
/// (Hips → Neck), from frontal-plane points ([`trunk::width_across`]).
fn trunk_widths_cm(frontal: &[Vec2; JOINT_COUNT]) -> [f32; 2] {
    let at = |j: Joint| frontal[j.index()];
    let up = at(Joint::Neck) - at(Joint::Hips);
    [
        trunk::width_across(at(Joint::LeftUpperArm), at(Joint::RightUpperArm), up),
        trunk::width_across(at(Joint::LeftUpperLeg), at(Joint::RightUpperLeg), up),
    ]
}

/// World roll about +Z (toward the camera) that turns +Y (up) onto the
/// frontal-plane direction `up` (X right, Y up).
fn roll_of(up: Vec2) -> f32 {
    if up.length_squared() == 0.0 {
        0.0
    } else {
        (-up.x).atan2(up.y)
    }
}

fn validate(input: &SolveInput) -> Result<(), SolveError> {
    for joint in Joint::ALL {
        let point = input.points_in_image[joint.index()];
        if !point.is_finite() {
            return Err(SolveError::NonFinitePoint {
                time_s: input.time_s,
                joint,
                point,
            });
        }
    }
    if input.centroid_in_image.is_some_and(|c| !c.is_finite()) {
        return Err(SolveError::NonFiniteEvidence {
            time_s: input.time_s,
            field: "centroid_in_image",
        });
    }
    if input.axis_deg.is_some_and(|a| !a.is_finite()) {
        return Err(SolveError::NonFiniteEvidence {
            time_s: input.time_s,
            field: "axis_deg",
        });
    }
    Ok(())
}
