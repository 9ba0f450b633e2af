//! The static room (a wall behind the subject and the floor), its light, and
//! the composition of one frame: shaded body, soft cast shadow, background.

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::body::{Material, Part, Texture, LOGO_SIDE_H, STRIPE_PERIOD_H};
use super::camera::Camera;
use crate::segment::PartClass;

use super::raycast::{cast_capsules, screen_bounds, Capsule, HitBuffer, PixelRect, NO_PART};

/// The look of the wall and floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Background {
    /// An evenly painted wall and a grey floor.
    #[default]
    Plain,
    /// A wall with posters, shelves and a door in many colours.
    Cluttered,
    /// Warm wooden panelling and floor, close to skin in hue (a hard case
    /// for skin-colour detection).
    Wood,
}

/// Distance of the wall behind the subject (cm): a small room, close enough
/// that the subject's shadow falls on it beside them.
pub const WALL_BEHIND_SUBJECT_CM: f32 = 130.0;
/// Unit direction towards the (directional) key light in world coordinates:
/// from the front, upper left of the camera, so the shadow falls to the
/// image right and below, partly beside the person as with a desk lamp.
pub fn light_direction_in_world() -> Vec3 {
    Vec3::new(-0.45, 0.40, 0.80).normalize()
}
/// Ambient share of the lighting (indoor rooms are mostly indirect light).
const AMBIENT: f32 = 0.38;
/// How much of the light a full shadow removes: a soft indoor shadow, since
/// the ambient part still reaches it.
const SHADOW_DARKENING: f32 = 0.42;
/// Penumbra width as a fraction of the image height (box-blur size).
const SHADOW_PENUMBRA_OF_HEIGHT: f32 = 0.025;

/// Linear RGB albedo in 0..=1 (stored BGR when drawn).
type Rgb = [f32; 3];

/// Surface seen through each pixel.
#[derive(Debug, Clone)]
pub struct Room {
    /// World point (cm) of the wall or floor seen through each pixel.
    pub surface_in_world: Vec<Vec3>,
    /// Lit background colour of each pixel, BGR 0..=255.
    pub background_bgr: Vec<[f32; 3]>,
}

/// Mixed into the seed so the room's decor and the sensor noise (seeded
/// with the plain seed) draw different random streams.
const ROOM_SEED_SALT: u64 = 0x5eed_0fb4_c6d1_a2e3;

/// Builds the room's geometry and colours as seen by `camera`.
pub fn build_room(camera: &Camera, style: Background, seed: u64) -> Room {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ROOM_SEED_SALT);
    let decor = Decor::random(style, &mut rng);
    let light = light_direction_in_world();
    let world_from_camera_dir = |d: Vec3| -> Vec3 {
        // The rotation is orthonormal: world = R^T camera.
        let x = camera.camera_from_world_direction(Vec3::X);
        let y = camera.camera_from_world_direction(Vec3::Y);
        let z = camera.camera_from_world_direction(Vec3::Z);
        Vec3::new(x.dot(d), y.dot(d), z.dot(d))
    };
    let n = camera.width as usize * camera.height as usize;
    let mut surface_in_world = Vec::with_capacity(n);
    let mut background_bgr = Vec::with_capacity(n);
    let wall_z = -WALL_BEHIND_SUBJECT_CM;
    for y in 0..camera.height {
        for x in 0..camera.width {
            let dir = world_from_camera_dir(camera.ray_through_pixel(x, y));
            let eye = camera.eye_in_world;
            let t_floor = if dir.y < 0.0 {
                -eye.y / dir.y
            } else {
                f32::INFINITY
            };
            let t_wall = if dir.z < 0.0 {
                (wall_z - eye.z) / dir.z
            } else {
                f32::INFINITY
            };
            let on_floor = t_floor < t_wall;
            let t = t_floor.min(t_wall).min(1e5);
            let p = eye + dir * t;
            let (albedo, normal) = if on_floor {
                (decor.floor_albedo(p.x, p.z), Vec3::Y)
            } else {
                (decor.wall_albedo(p.x, p.y), Vec3::Z)
            };
            let shade = AMBIENT + (1.0 - AMBIENT) * normal.dot(light).max(0.0);
            surface_in_world.push(p);
            background_bgr.push([
                255.0 * albedo[2] * shade,
                255.0 * albedo[1] * shade,
                255.0 * albedo[0] * shade,
            ]);
        }
    }
    Room {
        surface_in_world,
        background_bgr,
    }
}

/// Random but seeded decoration of the room.
#[derive(Debug, Clone)]
struct Decor {
    style: Background,
    /// Wall rectangles (x0, y0, x1, y1 in cm on the wall) and colours.
    panels: Vec<([f32; 4], Rgb)>,
    wall: Rgb,
    floor: Rgb,
    plank_phase: f32,
}

impl Decor {
    fn random(style: Background, rng: &mut ChaCha8Rng) -> Decor {
        let mut jitter = |c: Rgb, amount: f32| {
            c.map(|v| (v + rng.random_range(-amount..amount)).clamp(0.0, 1.0))
        };
        let (wall, floor) = match style {
            Background::Plain => (
                jitter([0.80, 0.80, 0.76], 0.04),
                jitter([0.48, 0.48, 0.50], 0.04),
            ),
            Background::Cluttered => (
                jitter([0.74, 0.76, 0.72], 0.05),
                jitter([0.42, 0.38, 0.34], 0.04),
            ),
            // Warm light oak: hue and saturation of fair skin.
            Background::Wood => (
                jitter([0.78, 0.56, 0.38], 0.03),
                jitter([0.62, 0.42, 0.27], 0.03),
            ),
        };
        let mut panels = Vec::new();
        if style == Background::Cluttered {
            // A door, shelves and posters spread over the visible wall.
            panels.push(([-260.0, 0.0, -170.0, 205.0], [0.45, 0.30, 0.20]));
            for _ in 0..14 {
                let x0 = rng.random_range(-320.0..300.0);
                let y0 = rng.random_range(20.0..200.0);
                let w = rng.random_range(15.0..90.0);
                let h = rng.random_range(10.0..70.0);
                let colour = [
                    rng.random_range(0.05..0.95),
                    rng.random_range(0.05..0.95),
                    rng.random_range(0.05..0.95),
                ];
                panels.push(([x0, y0, x0 + w, y0 + h], colour));
            }
        }
        Decor {
            style,
            panels,
            wall,
            floor,
            plank_phase: rng.random_range(0.0..std::f32::consts::TAU),
        }
    }

    fn wall_albedo(&self, x_cm: f32, y_cm: f32) -> Rgb {
        match self.style {
            Background::Plain => self.wall,
            Background::Cluttered => self
                .panels
                .iter()
                .rev()
                .find(|(r, _)| x_cm >= r[0] && x_cm < r[2] && y_cm >= r[1] && y_cm < r[3])
                .map_or(self.wall, |(_, c)| *c),
            Background::Wood => wood(self.wall, y_cm, x_cm, self.plank_phase),
        }
    }

    fn floor_albedo(&self, x_cm: f32, z_cm: f32) -> Rgb {
        match self.style {
            Background::Wood => wood(self.floor, x_cm, z_cm, self.plank_phase + 1.0),
            _ => self.floor,
        }
    }
}

/// Planks of 14 cm across `across_cm`, grain running along `along_cm`.
fn wood(base: Rgb, across_cm: f32, along_cm: f32, phase: f32) -> Rgb {
    const PLANK_WIDTH_CM: f32 = 14.0;
    let plank = (across_cm / PLANK_WIDTH_CM).floor();
    let in_plank = across_cm / PLANK_WIDTH_CM - plank;
    // Per-plank tone from a hash of its index; grain from a wavy stripe.
    let tone = 0.9 + 0.2 * ((plank * 12.9898 + phase).sin() * 43758.547).fract().abs();
    let grain =
        1.0 + 0.07 * ((across_cm * 2.3 + 3.0 * (along_cm * 0.05 + plank).sin()) + phase).sin();
    let seam = if in_plank < 0.04 { 0.75 } else { 1.0 };
    base.map(|v| (v * tone * grain * seam).clamp(0.0, 1.0))
}

/// One person's parts in both frames (same order).
#[derive(Debug, Clone)]
pub struct PosedParts {
    /// For the shadow.
    pub parts_in_world: Vec<Part>,
    /// For drawing.
    pub parts_in_camera: Vec<Part>,
}

/// Per-frame rendering buffers, reused between frames.
#[derive(Debug)]
pub struct FrameRenderer {
    hits: HitBuffer,
    shadow: Vec<u8>,
}

/// One rendered frame before sensor effects.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// Packed BGR, 0..=255.
    pub bgr: Vec<u8>,
    /// 255 where the person is drawn, else 0.
    pub mask: Vec<u8>,
    /// The true part class of each pixel, as [`PartClass::code`] values:
    /// 0 background, 1 skin, 2 upper garment, 3 lower garment, 4 shoes,
    /// 5 hair (a person pixel of no class the segment stage models).
    pub labels: Vec<u8>,
    /// 255 where the person's shadow falls on the room (before blurring).
    pub hard_shadow: Vec<u8>,
}

/// Material colours, RGB 0..=255.
#[derive(Debug, Clone, Copy)]
pub struct Palette {
    pub skin: [u8; 3],
    pub upper: [u8; 3],
    pub lower: [u8; 3],
    pub shoes: [u8; 3],
    pub hair: [u8; 3],
}

/// Hair covers the head where the surface normal points this close to the
/// head's up axis (cosine; about 66 degrees from the crown: the hairline) ...
const HAIR_TOP_COS: f32 = 0.4;
/// ... and where it faces backwards (cosine with the face direction below
/// this) above the nape (cosine with up above [`NAPE_COS`]).
const HAIR_BACK_COS: f32 = -0.15;
const NAPE_COS: f32 = -0.35;

/// Eye centres above the head joint, as a fraction of stature (the eyes
/// sit about half-way between the chin, 0.06 H below the head joint in
/// [`super::body`], and the vertex, 0.07 H above it) ...
const EYE_ABOVE_CENTRE_H: f32 = 0.005;
/// ... half the pupils' distance apart (6.3 cm at 170 cm, the adult mean)
/// ...
const EYE_SIDE_H: f32 = 0.0185;
/// ... and the eyes' half height and half width (an eye opening is about
/// 1.2 × 3 cm).
const EYE_HALF_HEIGHT_H: f32 = 0.0037;
const EYE_HALF_WIDTH_H: f32 = 0.009;
/// The mouth's centre below the head joint, its half height and half width
/// (a mouth is about 5 cm wide).
const MOUTH_BELOW_CENTRE_H: f32 = 0.032;
const MOUTH_HALF_HEIGHT_H: f32 = 0.0035;
const MOUTH_HALF_WIDTH_H: f32 = 0.015;
/// Eyes and mouth are drawn where the surface faces this close to the face
/// direction (cosine): the front of the head, not its sides.
const FACE_FRONT_COS: f32 = 0.5;
/// Eye and mouth colours, RGB.
const EYE_RGB: [u8; 3] = [45, 35, 35];
const MOUTH_RGB: [u8; 3] = [150, 70, 70];
/// The logo's colour, RGB: a saturated yellow, unlike any default garment.
const LOGO_RGB: [u8; 3] = [235, 200, 40];
/// Share of white mixed into the upper garment's colour for its light
/// stripes.
const STRIPE_WHITE: f32 = 0.55;

/// What a body surface point shows: a material's colour or the hair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Surface {
    Skin,
    Hair,
    Eye,
    Mouth,
    Upper,
    /// A light stripe of the upper garment.
    Stripe,
    /// The logo on the upper garment.
    Logo,
    Lower,
    Shoes,
}

impl Surface {
    /// The surface at `hit` (in the part's frame) with the outward `normal`.
    fn of(m: Material, normal: Vec3, hit: Vec3) -> Surface {
        match m {
            Material::Skin => Surface::Skin,
            Material::Head { up, forward, face } => {
                let (n_up, n_forward) = (normal.dot(up), normal.dot(forward));
                let hair = n_up > HAIR_TOP_COS || (n_forward < HAIR_BACK_COS && n_up > NAPE_COS);
                if hair {
                    return Surface::Hair;
                }
                match face {
                    Some(f) if n_forward > FACE_FRONT_COS => {
                        let h = f.stature_cm;
                        let rel = hit - f.centre;
                        let height = rel.dot(up);
                        let across = rel.dot(up.cross(forward)).abs();
                        let eye = (height - EYE_ABOVE_CENTRE_H * h).abs() < EYE_HALF_HEIGHT_H * h
                            && (across - EYE_SIDE_H * h).abs() < EYE_HALF_WIDTH_H * h;
                        let mouth = (height + MOUTH_BELOW_CENTRE_H * h).abs()
                            < MOUTH_HALF_HEIGHT_H * h
                            && across < MOUTH_HALF_WIDTH_H * h;
                        if eye {
                            Surface::Eye
                        } else if mouth {
                            Surface::Mouth
                        } else {
                            Surface::Skin
                        }
                    }
                    _ => Surface::Skin,
                }
            }
            Material::Upper(None) => Surface::Upper,
            Material::Upper(Some(g)) => {
                let rel = hit - g.origin;
                let along = rel.dot(g.up);
                match g.texture {
                    Texture::Plain => Surface::Upper,
                    Texture::Stripes => {
                        let band = (along / (STRIPE_PERIOD_H * g.stature_cm)).floor() as i64;
                        if band.rem_euclid(2) == 1 {
                            Surface::Stripe
                        } else {
                            Surface::Upper
                        }
                    }
                    Texture::Logo => {
                        let half = 0.5 * LOGO_SIDE_H * g.stature_cm;
                        let on_logo = g.logo_along_cm.is_some_and(|c| {
                            rel.dot(g.forward) > 0.0
                                && (along - c).abs() < half
                                && rel.dot(g.left).abs() < half
                        });
                        if on_logo {
                            Surface::Logo
                        } else {
                            Surface::Upper
                        }
                    }
                }
            }
            Material::Lower => Surface::Lower,
            Material::Shoes => Surface::Shoes,
        }
    }

    /// The segment stage's class code of this surface; hair and the eyes
    /// have no class model there, so they are `Unknown`; the mouth is
    /// skin, the stripes and the logo are the upper garment.
    fn class_code(self) -> u8 {
        match self {
            Surface::Skin | Surface::Mouth => PartClass::Skin,
            Surface::Hair | Surface::Eye => PartClass::Unknown,
            Surface::Upper | Surface::Stripe | Surface::Logo => PartClass::Upper,
            Surface::Lower => PartClass::Lower,
            Surface::Shoes => PartClass::Shoes,
        }
        .code()
    }
}

impl Palette {
    fn rgb(&self, s: Surface) -> [u8; 3] {
        match s {
            Surface::Skin => self.skin,
            Surface::Hair => self.hair,
            Surface::Eye => EYE_RGB,
            Surface::Mouth => MOUTH_RGB,
            Surface::Upper => self.upper,
            Surface::Stripe => self
                .upper
                .map(|c| (f32::from(c) + STRIPE_WHITE * (255.0 - f32::from(c))).round() as u8),
            Surface::Logo => LOGO_RGB,
            Surface::Lower => self.lower,
            Surface::Shoes => self.shoes,
        }
    }
}

impl FrameRenderer {
    /// Buffers for `camera`'s image size.
    pub fn new(camera: &Camera) -> FrameRenderer {
        FrameRenderer {
            hits: HitBuffer::new(camera.width, camera.height),
            shadow: vec![0; camera.width as usize * camera.height as usize],
        }
    }

    /// Draws the room, and the person with their shadow when `person` is
    /// given (parts and colours), and a bystander likewise, who is left out
    /// of the mask and labels. `shadow_blur` softens the shadow (a box blur;
    /// see [`penumbra_px`]).
    pub fn render(
        &mut self,
        camera: &Camera,
        room: &Room,
        person: Option<(&PosedParts, &Palette)>,
        bystander: Option<(&PosedParts, &Palette)>,
        cast_shadow: bool,
        shadow_blur: &mut dyn FnMut(&mut [u8]),
    ) -> RenderedFrame {
        let n = camera.width as usize * camera.height as usize;
        let mut mask = vec![0u8; n];
        self.shadow.fill(0);
        // The subject's parts first, then the bystander's: part indices
        // below `subject_parts` are the subject's (the mask and labels).
        let subject_parts = person.map_or(0, |p| p.0.parts_in_camera.len());
        let all_parts: Vec<(&Part, &Palette, bool)> = person
            .iter()
            .flat_map(|(p, pal)| p.parts_in_camera.iter().map(move |q| (q, *pal, true)))
            .chain(
                bystander
                    .iter()
                    .flat_map(|(b, pal)| b.parts_in_camera.iter().map(move |q| (q, *pal, false))),
            )
            .collect();
        if !all_parts.is_empty() {
            let capsules: Vec<Capsule> = all_parts.iter().map(|p| p.0.capsule).collect();
            cast_capsules(camera, &capsules, &mut self.hits);
            for (m, &part) in mask.iter_mut().zip(&self.hits.part) {
                if part != NO_PART && (part as usize) < subject_parts {
                    *m = 255;
                }
            }
            if cast_shadow {
                // Shadows fall on the room, not on either body.
                let bodies: Vec<u8> = if bystander.is_some() {
                    self.hits
                        .part
                        .iter()
                        .map(|&p| if p != NO_PART { 255 } else { 0 })
                        .collect()
                } else {
                    mask.clone()
                };
                for p in person.iter().chain(bystander.iter()).map(|b| b.0) {
                    self.cast_shadow(camera, room, &p.parts_in_world, &bodies);
                }
            }
        }
        let hard_shadow = self.shadow.clone();
        if !all_parts.is_empty() && cast_shadow {
            shadow_blur(&mut self.shadow);
        }
        let light_in_camera = camera.camera_from_world_direction(light_direction_in_world());
        let mut bgr = vec![0u8; n * 3];
        let mut labels = vec![PartClass::Background.code(); n];
        for i in 0..n {
            let drawn = all_parts.get(self.hits.part[i] as usize);
            let colour = if let Some(&(part, palette, is_subject)) = drawn {
                let (x, y) = (
                    (i % camera.width as usize) as u32,
                    (i / camera.width as usize) as u32,
                );
                let hit = camera.ray_through_pixel(x, y) * self.hits.ray_length_cm[i];
                let normal = part.capsule.normal_at(hit);
                let shade = AMBIENT + (1.0 - AMBIENT) * normal.dot(light_in_camera).max(0.0);
                let surface = Surface::of(part.material, normal, hit);
                if is_subject {
                    labels[i] = surface.class_code();
                }
                let rgb = palette.rgb(surface);
                [
                    rgb[2] as f32 * shade,
                    rgb[1] as f32 * shade,
                    rgb[0] as f32 * shade,
                ]
            } else {
                let dark = 1.0 - SHADOW_DARKENING * self.shadow[i] as f32 / 255.0;
                room.background_bgr[i].map(|c| c * dark)
            };
            for (k, c) in colour.iter().enumerate() {
                bgr[3 * i + k] = c.round().clamp(0.0, 255.0) as u8;
            }
        }
        RenderedFrame {
            bgr,
            mask,
            labels,
            hard_shadow,
        }
    }

    /// Marks room pixels from which the light is blocked by a body part.
    fn cast_shadow(&mut self, camera: &Camera, room: &Room, parts: &[Part], mask: &[u8]) {
        let light = light_direction_in_world();
        for part in parts {
            let Some(rect) = shadow_bounds(camera, &part.capsule, light) else {
                continue;
            };
            for y in rect.y0..rect.y1 {
                for x in rect.x0..rect.x1 {
                    let i = y as usize * camera.width as usize + x as usize;
                    if mask[i] != 0 || self.shadow[i] != 0 {
                        continue;
                    }
                    if part
                        .capsule
                        .intersect(room.surface_in_world[i], light)
                        .is_some()
                    {
                        self.shadow[i] = 255;
                    }
                }
            }
        }
    }
}

/// Screen box of a capsule's shadow on the floor and the wall: its bounding
/// corners pushed away from the light onto both planes.
fn shadow_bounds(camera: &Camera, capsule: &Capsule, light: Vec3) -> Option<PixelRect> {
    let mut on_surfaces = Vec::with_capacity(16);
    for corner in capsule.bounding_corners() {
        if light.y > 0.0 && corner.y > 0.0 {
            on_surfaces.push(corner - light * (corner.y / light.y));
        }
        let to_wall = corner.z + WALL_BEHIND_SUBJECT_CM;
        if light.z > 0.0 && to_wall > 0.0 {
            on_surfaces.push(corner - light * (to_wall / light.z));
        }
    }
    let in_camera: Vec<Vec3> = on_surfaces
        .iter()
        .map(|p| camera.camera_from_world(*p))
        .collect();
    if in_camera.is_empty() {
        return None;
    }
    screen_bounds(camera, &in_camera).or_else(|| {
        in_camera.iter().any(|p| p.z > 0.0).then_some(PixelRect {
            x0: 0,
            y0: 0,
            x1: camera.width,
            y1: camera.height,
        })
    })
}

/// Box-blur size for the shadow's penumbra at this image height (odd).
pub fn penumbra_px(height: u32) -> i32 {
    ((SHADOW_PENUMBRA_OF_HEIGHT * height as f32).round() as i32).max(1) | 1
}
