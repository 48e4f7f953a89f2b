//! Seeded generator of irregular, non-convex stones and the committed fixture sets.
//!
//! A stone is a star-shaped closed surface `x(u) = r(u)·u` over the directions `u` of a
//! geodesic sphere, so the mesh is closed, manifold and outward-oriented by construction
//! (every triangle subtends a positive solid angle at the star centre). The radius function
//! stacks, in this order:
//!
//! 1. a superquadric base `(|x/a|ᵖ + |y/b|ᵖ + |z/c|ᵖ)^(-1/p)` with random axis ratios
//!    (elongated, flat) and exponent `p` (2 = ellipsoid, larger = blockier);
//! 2. low-frequency 3-D noise: a seeded sum of random plane waves in two octaves, evaluated
//!    on the base surface;
//! 3. Gaussian tips (bumps) in angle around random axes;
//! 4. fracture planes: the ray is clipped at a random plane, which leaves an exactly flat
//!    face;
//! 5. Gaussian dents (concavities) in angle around random axes, which may also hollow a
//!    fracture face.
//!
//! The mesh is then rounded to `f32` (what the PLY stores), translated so that the origin is
//! the centre of mass and scaled to the target mass at the given density; the mass
//! properties reported are those of the stored mesh.

use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};
use crate::mesh::{MassProperties, Mesh};

/// Gneiss density used for the boulders, kg/m³.
pub const GNEISS_DENSITY: f64 = 2700.0;
/// Limestone density used for the hand-sized stones, kg/m³ (mid of 2500–2700).
pub const LIMESTONE_DENSITY: f64 = 2600.0;

/// Shape and size parameters of one generated stone. Ranges are `[min, max]`, drawn uniformly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoneParams {
    /// Target mass, kg.
    pub mass_kg: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Geodesic frequency of the base sphere: `20·f²` triangles (9 → 1620).
    pub subdivision: u32,
    /// Ratio of the middle to the longest semi-axis.
    pub elongation: [f64; 2],
    /// Ratio of the shortest to the middle semi-axis.
    pub flatness: [f64; 2],
    /// Superquadric exponent (2 = ellipsoid, 3–4 = blocky).
    pub squareness: [f64; 2],
    /// Relative amplitude of the low-frequency noise displacement.
    pub noise_amplitude: f64,
    /// Number of Gaussian dents (concavities), inclusive range.
    pub dents: [u32; 2],
    /// Dent depth as a fraction of the local radius.
    pub dent_depth: [f64; 2],
    /// Dent angular half-width (standard deviation), rad.
    pub dent_width_rad: [f64; 2],
    /// Number of tips/bumps, inclusive range.
    pub tips: [u32; 2],
    /// Tip height as a fraction of the local radius.
    pub tip_height: [f64; 2],
    /// Tip angular half-width (standard deviation), rad.
    pub tip_width_rad: [f64; 2],
    /// Number of flat fracture faces, inclusive range.
    pub fracture_planes: [u32; 2],
    /// Plane distance from the centre as a fraction of the surface radius along its normal.
    pub fracture_depth: [f64; 2],
    /// Two bedding planes of a sedimentary stone (clipped last, after the fracture planes
    /// and dents: a fresh split face); `None` (the default) for the boulders and the first
    /// limestone set.
    #[serde(default)]
    pub bedding: Option<Bedding>,
}

/// Bedding planes of a sedimentary stone (limestone splits along them): two nearly
/// parallel, slightly rough planes normal to the base shape's shortest axis (z), a bed
/// thickness apart. Ranges are `[min, max]`, drawn uniformly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bedding {
    /// Bed thickness as a fraction of the base shape's full height along z (2c).
    pub thickness: [f64; 2],
    /// Offset of the bed's mid-plane from the shape centre along z, fraction of c.
    pub offset: [f64; 2],
    /// Tilt of each bedding plane from the bed normal (independently, random axis), rad:
    /// the two faces are non-parallel by up to twice this.
    pub tilt_rad: [f64; 2],
    /// Amplitude of the face undulation (three random plane waves along the face), as a
    /// fraction of the longest semi-axis of the base shape.
    pub roughness: f64,
    /// Wavelength range of the undulation, fraction of the longest semi-axis.
    pub roughness_wavelength: [f64; 2],
}

impl Default for StoneParams {
    /// A 1000 kg gneiss boulder of the wall mission's kind.
    fn default() -> Self {
        StoneParams {
            mass_kg: 1000.0,
            density_kg_m3: GNEISS_DENSITY,
            subdivision: 9,
            elongation: [0.5, 1.0],
            flatness: [0.45, 1.0],
            squareness: [2.0, 3.5],
            noise_amplitude: 0.08,
            dents: [3, 6],
            dent_depth: [0.3, 0.5],
            dent_width_rad: [0.2, 0.36],
            tips: [0, 2],
            tip_height: [0.12, 0.3],
            tip_width_rad: [0.18, 0.3],
            fracture_planes: [2, 5],
            fracture_depth: [0.65, 0.92],
            bedding: None,
        }
    }
}

impl StoneParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SimError::param(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        pos("mass_kg", self.mass_kg)?;
        pos("density_kg_m3", self.density_kg_m3)?;
        if !(2..=40).contains(&self.subdivision) {
            return Err(SimError::param(
                "subdivision",
                format!("must be in 2..=40, got {}", self.subdivision),
            ));
        }
        let range = |name: &'static str, r: [f64; 2], lo: f64, hi: f64| {
            if r.iter().all(|v| v.is_finite()) && lo <= r[0] && r[0] <= r[1] && r[1] <= hi {
                Ok(())
            } else {
                Err(SimError::param(
                    name,
                    format!("need {lo} <= min <= max <= {hi}, got {r:?}"),
                ))
            }
        };
        range("elongation", self.elongation, 0.05, 1.0)?;
        range("flatness", self.flatness, 0.05, 1.0)?;
        range("squareness", self.squareness, 1.0, 10.0)?;
        range("noise_amplitude", [self.noise_amplitude; 2], 0.0, 0.3)?;
        range("dent_depth", self.dent_depth, 0.0, 0.6)?;
        range("dent_width_rad", self.dent_width_rad, 0.01, 1.5)?;
        range("tip_height", self.tip_height, 0.0, 1.0)?;
        range("tip_width_rad", self.tip_width_rad, 0.01, 1.5)?;
        range("fracture_depth", self.fracture_depth, 0.3, 1.0)?;
        if let Some(b) = &self.bedding {
            range("bedding.thickness", b.thickness, 0.2, 1.0)?;
            range("bedding.offset", b.offset, -0.5, 0.5)?;
            range("bedding.tilt_rad", b.tilt_rad, 0.0, 0.3)?;
            range("bedding.roughness", [b.roughness; 2], 0.0, 0.05)?;
            range(
                "bedding.roughness_wavelength",
                b.roughness_wavelength,
                0.05,
                4.0,
            )?;
            if b.offset[0].abs().max(b.offset[1].abs()) >= 0.5 * b.thickness[0] {
                return Err(SimError::param(
                    "bedding.offset",
                    "the bed must contain the shape centre: |offset| < thickness / 2".to_string(),
                ));
            }
        }
        for (name, r) in [
            ("dents", self.dents),
            ("tips", self.tips),
            ("fracture_planes", self.fracture_planes),
        ] {
            if r[0] > r[1] || r[1] > 32 {
                return Err(SimError::param(
                    name,
                    format!("need min <= max <= 32, got {r:?}"),
                ));
            }
        }
        Ok(())
    }
}

/// A generated (or loaded) stone: its mesh in the stone frame (origin at the centre of mass)
/// and its mass properties.
#[derive(Debug, Clone, PartialEq)]
pub struct Stone {
    /// Closed, outward-oriented mesh; vertices are exactly representable as `f32`.
    pub mesh: Mesh,
    /// Mass properties of `mesh` at the stone's density.
    pub mass: MassProperties,
    /// Full extents along the principal axes of inertia, largest first, m.
    pub principal_extents: Vector3<f64>,
}

impl Stone {
    /// Wraps a closed mesh (e.g. read from a fixture PLY) and computes its mass properties.
    pub fn from_mesh(mesh: Mesh, density: f64) -> Result<Self> {
        let mass = mesh.mass_properties(density)?;
        let principal_extents = principal_extents(&mesh, &mass);
        Ok(Stone {
            mesh,
            mass,
            principal_extents,
        })
    }

    /// Ratio of the stone's volume to the volume of its convex hull (1 = convex).
    pub fn convexity(&self) -> Result<f64> {
        Ok(self.mass.volume / self.mesh.convex_hull_volume()?)
    }
}

fn principal_extents(mesh: &Mesh, mass: &MassProperties) -> Vector3<f64> {
    let (_, axes) = mass.principal();
    let mut m = mesh.clone();
    m.map_vertices(|p| p - mass.com.coords);
    let e = m.extents_along(&axes);
    let mut v = [e.x, e.y, e.z];
    v.sort_by(|a, b| b.total_cmp(a));
    Vector3::new(v[0], v[1], v[2])
}

fn uniform(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

fn count(rng: &mut ChaCha8Rng, r: [u32; 2]) -> u32 {
    rng.random_range(r[0]..=r[1])
}

fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..2.0 * PI);
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(s * phi.cos(), s * phi.sin(), z)
}

/// A lobe (dent or tip) around an axis.
struct Lobe {
    axis: Vector3<f64>,
    amount: f64,
    width: f64,
}

impl Lobe {
    fn weight(&self, u: &Vector3<f64>) -> f64 {
        let ang = u.dot(&self.axis).clamp(-1.0, 1.0).acos();
        (-ang * ang / (2.0 * self.width * self.width)).exp()
    }
}

/// The seeded radius function of one stone (before fracture planes).
struct Shape {
    axes: Vector3<f64>,
    p: f64,
    waves: Vec<(Vector3<f64>, f64, f64)>, // wave vector, amplitude, phase
    dents: Vec<Lobe>,
    tips: Vec<Lobe>,
    planes: Vec<(Vector3<f64>, f64)>, // unit normal, distance
    /// bedding planes: unit normal, distance, undulation waves (wave vector, amplitude, phase)
    beds: Vec<(Vector3<f64>, f64)>,
    bed_waves: Vec<(Vector3<f64>, f64, f64)>,
}

impl Shape {
    fn draw(params: &StoneParams, rng: &mut ChaCha8Rng) -> Shape {
        let b = uniform(rng, params.elongation);
        let c = b * uniform(rng, params.flatness);
        let axes = Vector3::new(1.0, b, c);
        let p = uniform(rng, params.squareness);
        // Two octaves of random plane waves; the amplitudes are normalised so that the sum
        // has a standard deviation of about `noise_amplitude`.
        let mut waves = Vec::new();
        let per_octave = 6;
        for (fr, share) in [([1.2, 2.2], 0.85), ([2.8, 4.5], 0.5)] {
            for _ in 0..per_octave {
                let k = unit_vector(rng) * uniform(rng, fr);
                let amp = params.noise_amplitude * share * (2.0 / per_octave as f64).sqrt();
                waves.push((k, amp, rng.random_range(0.0..2.0 * PI)));
            }
        }
        let lobes = |rng: &mut ChaCha8Rng, n: [u32; 2], amt: [f64; 2], w: [f64; 2]| {
            (0..count(rng, n))
                .map(|_| Lobe {
                    axis: unit_vector(rng),
                    amount: uniform(rng, amt),
                    width: uniform(rng, w),
                })
                .collect::<Vec<_>>()
        };
        let dents = lobes(rng, params.dents, params.dent_depth, params.dent_width_rad);
        let tips = lobes(rng, params.tips, params.tip_height, params.tip_width_rad);
        let mut shape = Shape {
            axes,
            p,
            waves,
            dents,
            tips,
            planes: Vec::new(),
            beds: Vec::new(),
            bed_waves: Vec::new(),
        };
        let n_planes = count(rng, params.fracture_planes);
        for _ in 0..n_planes {
            let n = unit_vector(rng);
            let d = uniform(rng, params.fracture_depth) * shape.radius_unclipped(&n);
            shape.planes.push((n, d));
        }
        // Bedding draws come after every other draw, so sets without bedding are unchanged.
        if let Some(b) = &params.bedding {
            let h = uniform(rng, b.thickness) * 2.0 * c;
            let mid = uniform(rng, b.offset) * c;
            for side in [1.0, -1.0] {
                let t = uniform(rng, b.tilt_rad);
                let az = rng.random_range(0.0..2.0 * PI);
                let axis = Vector3::new(az.cos(), az.sin(), 0.0);
                let n =
                    nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), t)
                        * Vector3::new(0.0, 0.0, side);
                shape.beds.push((n, 0.5 * h + side * mid));
            }
            for _ in 0..3 {
                let az = rng.random_range(0.0..2.0 * PI);
                let k = 2.0 * PI / uniform(rng, b.roughness_wavelength);
                shape.bed_waves.push((
                    Vector3::new(az.cos(), az.sin(), 0.0) * k,
                    b.roughness / 3f64.sqrt(),
                    rng.random_range(0.0..2.0 * PI),
                ));
            }
        }
        shape
    }

    fn base_radius(&self, u: &Vector3<f64>) -> f64 {
        let s: f64 = (0..3)
            .map(|i| (u[i] / self.axes[i]).abs().powf(self.p))
            .sum();
        s.powf(-1.0 / self.p)
    }

    fn radius_unclipped(&self, u: &Vector3<f64>) -> f64 {
        let r0 = self.base_radius(u);
        let x = u * r0;
        let noise: f64 = self
            .waves
            .iter()
            .map(|(k, a, ph)| a * (k.dot(&x) + ph).sin())
            .sum();
        let mut f = 1.0 + noise;
        for t in &self.tips {
            f *= 1.0 + t.amount * t.weight(u);
        }
        r0 * f.max(0.3)
    }

    fn radius(&self, u: &Vector3<f64>) -> f64 {
        let mut r = self.radius_unclipped(u);
        for (n, d) in &self.planes {
            let c = u.dot(n);
            if c > 1e-9 {
                r = r.min(d / c);
            }
        }
        // Dents come after the fracture planes so that they can also hollow a fracture face.
        let mut f = 1.0;
        for d in &self.dents {
            f *= 1.0 - d.amount * d.weight(u);
        }
        r *= f.max(0.3);
        // Bedding planes last: a fresh split face, undulating by the bed waves.
        for (n, d) in &self.beds {
            let c = u.dot(n);
            if c > 1e-9 {
                let x = u * (d / c);
                let dz: f64 = self
                    .bed_waves
                    .iter()
                    .map(|(k, a, ph)| a * (k.dot(&x) + ph).sin())
                    .sum();
                r = r.min((d + dz) / c);
            }
        }
        r
    }
}

/// Generates one stone from `params` and `seed`; the same inputs give the same stone.
///
/// ```
/// use mission_sim::stones::{generate, StoneParams};
/// let p = StoneParams { mass_kg: 500.0, ..StoneParams::default() };
/// let s = generate(&p, 7).unwrap();
/// assert!((s.mass.mass - 500.0).abs() < 1e-3);
/// assert!(s.mass.com.coords.norm() < 1e-6);
/// assert!(s.mesh.topology().is_closed_oriented_manifold());
/// ```
pub fn generate(params: &StoneParams, seed: u64) -> Result<Stone> {
    params.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shape = Shape::draw(params, &mut rng);
    let mut mesh = Mesh::geodesic_sphere(params.subdivision)?;
    mesh.map_vertices(|p| {
        let u = p.coords;
        Point3::from(u * shape.radius(&u))
    });
    let rho = params.density_kg_m3;
    let raw = mesh.mass_properties(rho)?;
    let target_volume = params.mass_kg / rho;
    let s = (target_volume / raw.volume).cbrt();
    let c = raw.com.coords;
    mesh.map_vertices(|p| Point3::from((p.coords - c) * s));
    mesh.round_to_f32();
    // One more centring pass on the rounded mesh removes the residual offset (≈ f32 eps).
    let mp = mesh.mass_properties(rho)?;
    let c2 = mp.com.coords;
    mesh.map_vertices(|p| p - c2);
    mesh.round_to_f32();
    Stone::from_mesh(mesh, rho)
}

/// One entry of a stone set's `manifest.json` (the shared fixture format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Stone id, e.g. `b000`.
    pub id: String,
    /// PLY file name relative to the manifest.
    pub file: String,
    /// Enclosed volume, m³.
    pub volume_m3: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Centre of mass in the mesh frame (≈ 0 by construction), m.
    pub com: [f64; 3],
    /// Full extents along the principal axes of inertia, largest first, m.
    pub principal_extents_m: [f64; 3],
    /// Inertia tensor about the centre of mass in the mesh axes, kg·m², row-major.
    pub inertia_com: [[f64; 3]; 3],
}

impl ManifestEntry {
    /// Manifest entry describing `stone` stored as `<id>.ply`.
    pub fn of(id: &str, stone: &Stone) -> Self {
        let i = stone.mass.inertia_com;
        ManifestEntry {
            id: id.to_string(),
            file: format!("{id}.ply"),
            volume_m3: stone.mass.volume,
            mass_kg: stone.mass.mass,
            density_kg_m3: stone.mass.density,
            com: [stone.mass.com.x, stone.mass.com.y, stone.mass.com.z],
            principal_extents_m: [
                stone.principal_extents.x,
                stone.principal_extents.y,
                stone.principal_extents.z,
            ],
            inertia_com: [
                [i[(0, 0)], i[(0, 1)], i[(0, 2)]],
                [i[(1, 0)], i[(1, 1)], i[(1, 2)]],
                [i[(2, 0)], i[(2, 1)], i[(2, 2)]],
            ],
        }
    }

    /// The inertia tensor as a nalgebra matrix.
    pub fn inertia(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.inertia_com[r][c])
    }
}

/// Recipe of a committed stone set: `count` stones with masses spaced geometrically over
/// `mass_range_kg` (both ends included) and seeds `base_seed + k`.
#[derive(Debug, Clone, PartialEq)]
pub struct StoneSetSpec {
    /// Folder name under `fixtures/stones/`.
    pub name: &'static str,
    /// Id prefix (`b` → `b000`).
    pub prefix: &'static str,
    /// Number of stones.
    pub count: usize,
    /// Smallest and largest mass, kg.
    pub mass_range_kg: [f64; 2],
    /// Seed of stone 0; stone k uses `base_seed + k`.
    pub base_seed: u64,
    /// Shape parameters (the mass field is overridden per stone).
    pub params: StoneParams,
}

impl StoneSetSpec {
    /// 64 gneiss boulders of 230–2425 kg for the wall missions.
    pub fn boulders() -> Self {
        StoneSetSpec {
            name: "boulders",
            prefix: "b",
            count: 64,
            mass_range_kg: [230.0, 2425.0],
            base_seed: 1000,
            params: StoneParams::default(),
        }
    }

    /// 16 hand-sized limestones of 0.2–1.5 kg for the tower mission: flatter and blockier
    /// than the boulders, with more fracture faces.
    pub fn limestones() -> Self {
        StoneSetSpec {
            name: "limestones",
            prefix: "l",
            count: 16,
            mass_range_kg: [0.2, 1.5],
            base_seed: 2000,
            params: StoneParams {
                density_kg_m3: LIMESTONE_DENSITY,
                elongation: [0.55, 0.95],
                flatness: [0.4, 0.8],
                squareness: [2.2, 3.8],
                fracture_planes: [3, 6],
                fracture_depth: [0.7, 0.93],
                ..StoneParams::default()
            },
        }
    }

    /// 16 bedded limestones of 0.2–1.5 kg (second tower set, `fixtures/stones/limestones_bedded`).
    ///
    /// Limestone is sedimentary: it is deposited in beds and hand-sized pieces split along
    /// the bedding planes, so most have two large, nearly parallel faces (the tower stones
    /// of the dissertation, Fig. 6.5, are natural limestones of this kind). The shape is
    /// that of [`limestones`](Self::limestones) (same axis ratios, squareness, noise, tips,
    /// dents and random fracture planes, which play the rough joint and fracture sides),
    /// clipped last by two bedding planes normal to the shortest axis:
    /// - bed thickness 0.60–0.85 of the rounded body's height, mid-plane within ±0.1 c of
    ///   the centre: the beds cut off the rounded top and bottom, leaving split faces over a
    ///   large part of the plan;
    /// - each plane tilted 0–2° about a random horizontal axis (beds thin out slowly: up to
    ///   4° between the faces, a few mm over a stone);
    /// - face undulation 0.4 % of the long semi-axis (≈ 0.2 mm on a 5 cm semi-axis) at
    ///   wavelengths of 0.4–1.0 of it: split bedding surfaces are smooth at the mm scale but
    ///   not planes.
    ///
    /// Chosen from the geology before any tower was run on the set; not tuned against it.
    /// Seeds 3000 + k.
    pub fn limestones_bedded() -> Self {
        let mut spec = Self::limestones();
        spec.name = "limestones_bedded";
        spec.prefix = "lb";
        spec.base_seed = 3000;
        spec.params.bedding = Some(Bedding {
            thickness: [0.6, 0.85],
            offset: [-0.1, 0.1],
            tilt_rad: [0.0, 2f64.to_radians()],
            roughness: 0.004,
            roughness_wavelength: [0.4, 1.0],
        });
        spec
    }

    /// Target mass of stone `k`.
    pub fn mass_of(&self, k: usize) -> f64 {
        let [lo, hi] = self.mass_range_kg;
        if self.count <= 1 {
            return lo;
        }
        lo * (hi / lo).powf(k as f64 / (self.count - 1) as f64)
    }

    /// Id of stone `k`.
    pub fn id_of(&self, k: usize) -> String {
        format!("{}{k:03}", self.prefix)
    }

    /// Generates every stone of the set.
    pub fn generate(&self) -> Result<Vec<(ManifestEntry, Stone)>> {
        (0..self.count)
            .map(|k| {
                let params = StoneParams {
                    mass_kg: self.mass_of(k),
                    ..self.params.clone()
                };
                let stone = generate(&params, self.base_seed + k as u64)?;
                Ok((ManifestEntry::of(&self.id_of(k), &stone), stone))
            })
            .collect()
    }

    /// Generates the set and writes `<dir>/<id>.ply` and `<dir>/manifest.json`.
    pub fn write(&self, dir: &Path) -> Result<Vec<ManifestEntry>> {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, e))?;
        let set = self.generate()?;
        for (k, (entry, stone)) in set.iter().enumerate() {
            let comment = format!(
                "drystone mission-sim stone {} seed {} set {}",
                entry.id,
                self.base_seed + k as u64,
                self.name
            );
            stone.mesh.write_ply(&dir.join(&entry.file), &comment)?;
        }
        let entries: Vec<ManifestEntry> = set.into_iter().map(|(e, _)| e).collect();
        let json = manifest_json(&entries)?;
        let path = dir.join("manifest.json");
        std::fs::write(&path, json).map_err(|e| SimError::io(&path, e))?;
        Ok(entries)
    }
}

/// Serialises a manifest as pretty JSON (with trailing newline).
pub fn manifest_json(entries: &[ManifestEntry]) -> Result<String> {
    let mut s = serde_json::to_string_pretty(entries).map_err(|e| SimError::MalformedManifest {
        context: "serialise".into(),
        reason: e.to_string(),
    })?;
    s.push('\n');
    Ok(s)
}

/// Reads `<dir>/manifest.json`.
pub fn read_manifest(dir: &Path) -> Result<Vec<ManifestEntry>> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(|e| SimError::io(&path, e))?;
    serde_json::from_str(&text).map_err(|e| SimError::MalformedManifest {
        context: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// Loads every stone of a set folder (manifest + PLY meshes), recomputing mass properties
/// from the meshes at the manifest's densities.
pub fn load_set(dir: &Path) -> Result<Vec<(ManifestEntry, Stone)>> {
    read_manifest(dir)?
        .into_iter()
        .map(|e| {
            let mesh = Mesh::read_ply(&dir.join(&e.file))?;
            let stone = Stone::from_mesh(mesh, e.density_kg_m3)?;
            Ok((e, stone))
        })
        .collect()
}

/// Path of `fixtures/stones/` in this workspace (from the crate's manifest directory).
pub fn fixtures_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/stones")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_per_seed_and_different_across_seeds() {
        let p = StoneParams::default();
        let a = generate(&p, 3).unwrap();
        let b = generate(&p, 3).unwrap();
        let c = generate(&p, 4).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.mesh.vertices, c.mesh.vertices);
    }

    #[test]
    fn mass_centre_and_topology() {
        for seed in 0..8 {
            let p = StoneParams {
                mass_kg: 230.0 + 300.0 * seed as f64,
                ..StoneParams::default()
            };
            let s = generate(&p, seed).unwrap();
            let t = s.mesh.topology();
            assert!(t.is_closed_oriented_manifold(), "seed {seed}: {t:?}");
            assert_eq!(t.euler, 2);
            assert!((s.mass.mass - p.mass_kg).abs() < 1e-5 * p.mass_kg);
            assert!(s.mass.com.coords.norm() < 1e-6);
            assert!(s.convexity().unwrap() < 0.98, "seed {seed} too convex");
        }
    }

    #[test]
    fn bad_params_are_errors() {
        let bad = [
            StoneParams {
                mass_kg: -1.0,
                ..Default::default()
            },
            StoneParams {
                density_kg_m3: f64::NAN,
                ..Default::default()
            },
            StoneParams {
                subdivision: 0,
                ..Default::default()
            },
            StoneParams {
                elongation: [0.9, 0.2],
                ..Default::default()
            },
            StoneParams {
                dents: [3, 1],
                ..Default::default()
            },
        ];
        for p in bad {
            assert!(
                matches!(generate(&p, 0), Err(SimError::InvalidParam { .. })),
                "{p:?}"
            );
        }
    }

    #[test]
    fn set_masses_cover_the_range() {
        let s = StoneSetSpec::boulders();
        assert!((s.mass_of(0) - 230.0).abs() < 1e-9);
        assert!((s.mass_of(s.count - 1) - 2425.0).abs() < 1e-9);
        assert!(s.count >= 60 && StoneSetSpec::limestones().count >= 12);
    }

    #[test]
    fn bedded_limestones_have_two_flat_faces() {
        let spec = StoneSetSpec::limestones_bedded();
        assert_eq!((spec.count, spec.mass_range_kg), (16, [0.2, 1.5]));
        let params = StoneParams {
            mass_kg: spec.mass_of(3),
            ..spec.params.clone()
        };
        let s = generate(&params, spec.base_seed + 3).unwrap();
        assert!(s.mesh.topology().is_closed_oriented_manifold());
        assert!((s.mass.mass - params.mass_kg).abs() < 1e-3);
        // the bedding planes are within 2° of ±z: many vertices lie near the top and the
        // bottom plane (tilt over the stone + undulation < 2.5 mm here)
        let zs: Vec<f64> = s.mesh.vertices.iter().map(|v| v.z).collect();
        let (lo, hi) = zs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                (a.min(z), b.max(z))
            });
        let near = |z0: f64| zs.iter().filter(|&&z| (z - z0).abs() < 2.5e-3).count();
        let n = zs.len() as f64;
        assert!(near(hi) as f64 > 0.1 * n, "top bed: {} of {n}", near(hi));
        assert!(near(lo) as f64 > 0.1 * n, "bottom bed: {} of {n}", near(lo));
        // a bed that does not contain the centre is rejected
        let mut bad = params.clone();
        if let Some(b) = bad.bedding.as_mut() {
            b.offset = [0.4, 0.45];
            b.thickness = [0.6, 0.7];
        }
        assert!(bad.validate().is_err());
    }
}
