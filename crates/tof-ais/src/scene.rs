//! Scenes of planes, boxes and spheres with materials, seen by a pinhole camera; ray casting
//! once per scene gives every pixel's distance, incidence and object.
//!
//! Camera frame: x right, y down, z forward (metres). The default camera is an OPT8241 CDK:
//! 320 × 240 pixels, 74.4° × 59.3° field of view (TI OPT8241-CDK user's guide).
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::Error;

/// Surface reflectance at 850 nm: a Lambertian part `diffuse·cos θ` plus a specular lobe
/// `specular·cosⁿθ` toward the co-located camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Diffuse albedo (0-1).
    pub diffuse: f64,
    /// Specular gain at normal incidence (may exceed 1: a mirror returns the beam into the lens).
    pub specular: f64,
    /// Specular lobe exponent n.
    pub exponent: f64,
}

/// The materials of the paper plus a mirror-like target, by name. Diffuse albedos are
/// approximate near-infrared (850 nm) reflectances of these material classes as tabulated in
/// spectral libraries (e.g. the ECOSTRESS/ASTER library: gypsum and plaster 0.8-0.9, red brick
/// 0.3-0.4, white plastics 0.5-0.7, aluminium 0.6-0.9 but mostly specular); the specular lobes
/// are our assumption, chosen so smooth surfaces image worse off-axis, as the paper reports.
pub fn material(name: &str) -> Result<Material, Error> {
    let m = |diffuse, specular, exponent| Material {
        diffuse,
        specular,
        exponent,
    };
    Ok(match name {
        "gypsum" => m(0.85, 0.0, 1.0),
        "plastic" => m(0.55, 0.3, 20.0),
        "metal" => m(0.25, 2.0, 40.0),
        "rough_brick" | "rough-brick" => m(0.30, 0.0, 1.0),
        "smooth_brick" | "smooth-brick" => m(0.33, 0.2, 10.0),
        "mirror" => m(0.02, 60.0, 40.0),
        other => {
            return Err(Error::UnknownMaterial(other.to_string()));
        }
    })
}

/// Material names accepted by [`material`].
pub const MATERIALS: [&str; 6] = [
    "gypsum",
    "plastic",
    "metal",
    "rough_brick",
    "smooth_brick",
    "mirror",
];

/// A scene object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Shape {
    /// An infinite plane through `point` with normal `normal`.
    Plane {
        /// A point on the plane.
        point: [f64; 3],
        /// Its normal.
        normal: [f64; 3],
        /// Material name.
        material: String,
    },
    /// An axis-aligned box.
    Box {
        /// Minimum corner.
        min: [f64; 3],
        /// Maximum corner.
        max: [f64; 3],
        /// Material name.
        material: String,
    },
    /// A sphere.
    Sphere {
        /// Centre.
        center: [f64; 3],
        /// Radius.
        radius: f64,
        /// Material name.
        material: String,
    },
}

impl Shape {
    fn material_name(&self) -> &str {
        match self {
            Shape::Plane { material, .. }
            | Shape::Box { material, .. }
            | Shape::Sphere { material, .. } => material,
        }
    }

    /// Nearest hit `(t, unit normal)` of the ray `o + t·d` (|d| = 1) with t > 1e-9.
    fn intersect(&self, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        match self {
            Shape::Plane { point, normal, .. } => {
                let n = Vector3::from(*normal).normalize();
                let den = n.dot(d);
                if den.abs() < 1e-12 {
                    return None;
                }
                let t = n.dot(&Vector3::from(*point)) / den;
                (t > 1e-9).then_some((t, n))
            }
            Shape::Sphere { center, radius, .. } => {
                let c = Vector3::from(*center);
                let b = d.dot(&c);
                let disc = b * b - c.norm_squared() + radius * radius;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                let t = if b - s > 1e-9 { b - s } else { b + s };
                (t > 1e-9).then(|| (t, (d * t - c) / *radius))
            }
            Shape::Box { min, max, .. } => {
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                let mut axis = 0;
                for k in 0..3 {
                    if d[k].abs() < 1e-15 {
                        if 0.0 < min[k] || 0.0 > max[k] {
                            return None;
                        }
                        continue;
                    }
                    let (a, b) = ((min[k]) / d[k], (max[k]) / d[k]);
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    if lo > t0 {
                        t0 = lo;
                        axis = k;
                    }
                    t1 = t1.min(hi);
                }
                if t0 > t1 || t0 <= 1e-9 {
                    return None;
                }
                let mut n = Vector3::zeros();
                n[axis] = -d[axis].signum();
                Some((t0, n))
            }
        }
    }
}

/// A scene: objects, ambient light and the object of interest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The objects.
    pub objects: Vec<Shape>,
    /// Ambient light offset per correlation sample, LSB (default 60).
    #[serde(default = "default_ambient")]
    pub ambient_lsb: f64,
    /// Index of the object of interest in `objects` (default 0).
    #[serde(default)]
    pub target: usize,
}

fn default_ambient() -> f64 {
    60.0
}

impl Scene {
    /// A flat target of `material` filling the view at `distance` metres, facing the camera.
    pub fn flat(material: &str, distance: f64) -> Self {
        Self {
            objects: vec![Shape::Plane {
                point: [0.0, 0.0, distance],
                normal: [0.0, 0.0, -1.0],
                material: material.to_string(),
            }],
            ambient_lsb: default_ambient(),
            target: 0,
        }
    }

    /// A scene shipped in `scenes/` by its file name without `.json`: `mirror`,
    /// `bright-near`, `desk`, `shelf`, `pillars`, `corridor`, `workshop`, `storeroom`, `hall` (compiled in; an
    /// unknown name is an error).
    pub fn shipped(name: &str) -> Result<Self, Error> {
        let text = match name {
            "mirror" => include_str!("../scenes/mirror.json"),
            "bright-near" => include_str!("../scenes/bright-near.json"),
            "desk" => include_str!("../scenes/desk.json"),
            "shelf" => include_str!("../scenes/shelf.json"),
            "pillars" => include_str!("../scenes/pillars.json"),
            "corridor" => include_str!("../scenes/corridor.json"),
            "workshop" => include_str!("../scenes/workshop.json"),
            "storeroom" => include_str!("../scenes/storeroom.json"),
            "hall" => include_str!("../scenes/hall.json"),
            _ => {
                return Err(Error::InvalidScene(format!(
                    "no shipped scene `{name}` (mirror, bright-near, desk, shelf, pillars, corridor, workshop, storeroom, hall)"
                )));
            }
        };
        serde_json::from_str(text).map_err(|e| Error::InvalidScene(format!("{name}: {e}")))
    }

    /// The shipped mirror scene (`scenes/mirror.json`): a dark rough-brick box 0.7 m away
    /// left of centre (the object of interest), a mirror-like panel at 2 m filling the right
    /// half, a gypsum wall at 2.6 m. It defeats meters that average the whole frame.
    pub fn mirror() -> Self {
        Self::shipped("mirror").expect("the shipped mirror scene parses (a unit test checks it)")
    }

    /// The shipped bright-near scene (`scenes/bright-near.json`): a white plastic sphere
    /// 0.75 m away (the object of interest) before a dark brick wall at 2.5 m.
    pub fn bright_near() -> Self {
        Self::shipped("bright-near")
            .expect("the shipped bright-near scene parses (a unit test checks it)")
    }

    /// The shipped desk scene (`scenes/desk.json`): a plastic sphere at 1.2 m (the object of
    /// interest), a metal box, a smooth-brick floor seen at a grazing angle, a gypsum wall at
    /// 2.6 m: depth edges and a slanted surface.
    pub fn desk() -> Self {
        Self::shipped("desk").expect("the shipped desk scene parses (a unit test checks it)")
    }

    /// Checks materials, geometry and the target index.
    pub fn check(&self) -> Result<(), Error> {
        if self.objects.is_empty() {
            return Err(Error::InvalidScene("no objects".into()));
        }
        if self.target >= self.objects.len() {
            return Err(Error::InvalidScene(format!(
                "target {} but only {} objects",
                self.target,
                self.objects.len()
            )));
        }
        if !(self.ambient_lsb.is_finite() && self.ambient_lsb >= 0.0) {
            return Err(Error::InvalidScene(format!(
                "ambient_lsb {} must be >= 0",
                self.ambient_lsb
            )));
        }
        for (i, o) in self.objects.iter().enumerate() {
            material(o.material_name())?;
            let ok = match o {
                Shape::Plane { normal, point, .. } => {
                    Vector3::from(*normal).norm() > 0.0 && point.iter().all(|v| v.is_finite())
                }
                Shape::Box { min, max, .. } => (0..3).all(|k| min[k] < max[k]),
                Shape::Sphere { radius, center, .. } => {
                    *radius > 0.0 && center.iter().all(|v| v.is_finite())
                }
            };
            if !ok {
                return Err(Error::InvalidScene(format!(
                    "object {i} has degenerate geometry"
                )));
            }
        }
        Ok(())
    }
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Vertical field of view, degrees.
    pub vfov_deg: f64,
}

impl Camera {
    /// An 80 × 60 camera with the default field of view: the unit tests' quick one.
    #[cfg(test)]
    pub(crate) fn small() -> Self {
        Self {
            width: 80,
            height: 60,
            ..Self::default()
        }
    }
}

impl Default for Camera {
    /// OPT8241 CDK: 320 × 240, 74.4° × 59.3°.
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            hfov_deg: 74.4,
            vfov_deg: 59.3,
        }
    }
}

impl Camera {
    /// The unit ray through pixel (x, y) (pixel centres).
    pub fn ray(&self, x: usize, y: usize) -> Vector3<f64> {
        self.ray_at(x as f64 + 0.5, y as f64 + 0.5)
    }

    /// The unit ray through image position (`px`, `py`) in pixels (pixel (x, y) spans
    /// `[x, x + 1) × [y, y + 1)`).
    pub fn ray_at(&self, px: f64, py: f64) -> Vector3<f64> {
        let fx = (self.width as f64 / 2.0) / (self.hfov_deg.to_radians() / 2.0).tan();
        let fy = (self.height as f64 / 2.0) / (self.vfov_deg.to_radians() / 2.0).tan();
        let u = (px - self.width as f64 / 2.0) / fx;
        let v = (py - self.height as f64 / 2.0) / fy;
        Vector3::new(u, v, 1.0).normalize()
    }
}

/// What the camera sees at one pixel, independent of illumination.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelGeometry {
    /// Radial distance, m (∞ for no hit).
    pub distance: f32,
    /// Depth along the optical axis, m.
    pub z: f32,
    /// Effective reflectance `diffuse·cos θ + specular·cosⁿθ`.
    pub reflectance: f32,
    /// Object index, or `u16::MAX` for none.
    pub object: u16,
}

/// Ray-casts the scene once: per-pixel geometry in row-major order.
pub fn cast(scene: &Scene, cam: &Camera) -> Result<Vec<PixelGeometry>, Error> {
    cast_grid(scene, cam, 1)
}

/// Ray-casts `k × k` rays per pixel on a regular grid over its footprint, pixel-major: pixel
/// `i`'s rays are `[i·k², (i + 1)·k²)`, row by row within the pixel. `k` is 1 to 8.
pub fn cast_supersampled(
    scene: &Scene,
    cam: &Camera,
    k: usize,
) -> Result<Vec<PixelGeometry>, Error> {
    if !(1..=8).contains(&k) {
        return Err(Error::InvalidParameter {
            name: "supersample",
            value: k as f64,
            reason: "must be 1 to 8 rays per pixel side",
        });
    }
    cast_grid(scene, cam, k)
}

fn cast_grid(scene: &Scene, cam: &Camera, k: usize) -> Result<Vec<PixelGeometry>, Error> {
    let mats = materials(scene)?;
    let mut out = Vec::with_capacity(cam.width * cam.height * k * k);
    for y in 0..cam.height {
        for x in 0..cam.width {
            for sy in 0..k {
                for sx in 0..k {
                    let d = cam.ray_at(
                        x as f64 + (sx as f64 + 0.5) / k as f64,
                        y as f64 + (sy as f64 + 0.5) / k as f64,
                    );
                    out.push(hit(scene, &mats, &d));
                }
            }
        }
    }
    Ok(out)
}

/// A surface point a pixel's central ray hits: where, its normal (facing the camera), its
/// diffuse albedo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// The hit point, camera frame, m.
    pub point: Vector3<f64>,
    /// The unit normal, turned towards the camera.
    pub normal: Vector3<f64>,
    /// The material's diffuse albedo.
    pub diffuse: f64,
}

/// Every pixel's central ray cast once: its geometry (as [`cast`] gives it) and the surface
/// point it hits (`None`: nothing), row-major.
pub fn cast_points(
    scene: &Scene,
    cam: &Camera,
) -> Result<(Vec<PixelGeometry>, Vec<Option<SurfacePoint>>), Error> {
    let mats = materials(scene)?;
    let n = cam.width * cam.height;
    let (mut geometry, mut points) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for y in 0..cam.height {
        for x in 0..cam.width {
            let d = cam.ray(x, y);
            let best = nearest(scene, &d);
            geometry.push(geometry_of(&mats, &d, best));
            points.push(best.map(|(t, n, i)| SurfacePoint {
                point: d * t,
                normal: if n.dot(&d) > 0.0 { -n } else { n },
                diffuse: mats[i].diffuse,
            }));
        }
    }
    Ok((geometry, points))
}

/// The scene checked, and its objects' materials in order.
fn materials(scene: &Scene) -> Result<Vec<Material>, Error> {
    scene.check()?;
    scene
        .objects
        .iter()
        .map(|o| material(o.material_name()))
        .collect()
}

/// The nearest hit of ray `d`: (t, normal, object).
fn nearest(scene: &Scene, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>, usize)> {
    let mut best: Option<(f64, Vector3<f64>, usize)> = None;
    for (i, o) in scene.objects.iter().enumerate() {
        if let Some((t, n)) = o.intersect(d)
            && best.is_none_or(|b| t < b.0)
        {
            best = Some((t, n, i));
        }
    }
    best
}

/// What ray `d` from the camera's centre sees first.
fn hit(scene: &Scene, mats: &[Material], d: &Vector3<f64>) -> PixelGeometry {
    geometry_of(mats, d, nearest(scene, d))
}

/// The geometry of ray `d`'s nearest hit ([`nearest`]'s answer).
fn geometry_of(
    mats: &[Material],
    d: &Vector3<f64>,
    best: Option<(f64, Vector3<f64>, usize)>,
) -> PixelGeometry {
    match best {
        Some((t, n, i)) => {
            let c = n.dot(d).abs();
            let m = mats[i];
            PixelGeometry {
                distance: t as f32,
                z: (t * d.z) as f32,
                reflectance: (m.diffuse * c + m.specular * c.powf(m.exponent)) as f32,
                object: i as u16,
            }
        }
        None => PixelGeometry {
            distance: f32::INFINITY,
            z: f32::INFINITY,
            reflectance: 0.0,
            object: u16::MAX,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_plane_depth_is_constant() {
        let g = cast(&Scene::flat("gypsum", 1.5), &Camera::default()).unwrap();
        for p in &g {
            assert!((p.z - 1.5).abs() < 1e-5);
            assert!(p.distance >= p.z);
            assert_eq!(p.object, 0);
        }
        // centre pixel: normal incidence, reflectance = albedo
        let c = &g[120 * 320 + 160];
        assert!((c.reflectance - 0.85).abs() < 1e-3);
        // corner: cos θ = z / d
        let k = &g[0];
        assert!((k.reflectance - 0.85 * k.z / k.distance).abs() < 1e-5);
    }

    #[test]
    fn sphere_and_box_hits() {
        let s = Scene {
            objects: vec![
                Shape::Sphere {
                    center: [0.0, 0.0, 2.0],
                    radius: 0.5,
                    material: "mirror".into(),
                },
                Shape::Box {
                    min: [-0.2, -0.2, 1.0],
                    max: [0.2, 0.2, 1.2],
                    material: "rough_brick".into(),
                },
            ],
            ambient_lsb: 10.0,
            target: 1,
        };
        let cam = Camera::default();
        let g = cast(&s, &cam).unwrap();
        let c = &g[120 * 320 + 160];
        assert_eq!(c.object, 1, "the box is in front");
        assert!((c.distance - 1.0).abs() < 1e-3);
        // a ray that misses the box but hits the sphere
        let hit_sphere = g.iter().filter(|p| p.object == 0).count();
        assert!(hit_sphere > 100);
        let none = g.iter().filter(|p| p.object == u16::MAX).count();
        assert!(none > 0);
    }

    #[test]
    fn the_shipped_scenes_parse_and_check() {
        for name in [
            "mirror",
            "bright-near",
            "desk",
            "shelf",
            "pillars",
            "corridor",
            "workshop",
            "storeroom",
            "hall",
        ] {
            Scene::shipped(name).unwrap().check().unwrap();
        }
        assert!(Scene::shipped("attic").is_err());
    }

    #[test]
    fn scene_errors() {
        let mut s = Scene::flat("unobtainium", 1.0);
        assert!(matches!(s.check(), Err(Error::UnknownMaterial(_))));
        s = Scene::flat("gypsum", 1.0);
        s.target = 3;
        assert!(matches!(s.check(), Err(Error::InvalidScene(_))));
        let j = r#"{"objects": [{"type": "sphere", "center": [0,0,1], "radius": -1, "material": "metal"}]}"#;
        let s: Scene = serde_json::from_str(j).unwrap();
        assert!(s.check().is_err());
        assert!(serde_json::from_str::<Scene>(r#"{"objects": [], "bogus": 1}"#).is_err());
    }
}
