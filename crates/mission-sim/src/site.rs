//! The simulated site: seeded rough terrain (a height grid) and stones as rapier rigid bodies.
//!
//! Physics uses a convex decomposition of each stone ([`Decomposition`]). Sensing
//! ([`Site::raycast`] and its variants, so every simulated sensor) casts against each
//! stone's exact triangle mesh at its body's current pose, never against the dynamics
//! collider: a concavity that the convex hull fills is seen as the concavity. The exact
//! meshes are also the as-built scene ([`Site::as_built`]). z is up, gravity −z, SI units.

use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d_f64::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d_f64::parry::math::{Matrix, Pose, Vector};
use rapier3d_f64::parry::query::RayCast;
use rapier3d_f64::parry::shape::{SharedShape, TriMeshFlags};
use rapier3d_f64::parry::transformation::vhacd::{VHACD, VHACDParameters};
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, MassProperties as RapierMass, PhysicsWorld, Ray,
    RigidBodyBuilder, RigidBodyHandle,
};

use crate::convert::{g2iso, g2v, iso2g, p2g, v2g};
use crate::error::{Result, SimError};
use crate::mesh::{MassProperties, Mesh};
use crate::stones::Stone;

/// Parameters of the seeded rough terrain.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainParams {
    /// Extent along x, m (the grid is centred on the origin).
    pub size_x: f64,
    /// Extent along y, m.
    pub size_y: f64,
    /// Grid spacing, m.
    pub cell: f64,
    /// Amplitude of the undulation (standard deviation of height), m.
    pub amplitude: f64,
    /// Shortest wavelength of the undulation, m.
    pub wavelength: f64,
    /// Per-node random roughness (uniform ±), m.
    pub roughness: f64,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for TerrainParams {
    fn default() -> Self {
        TerrainParams {
            size_x: 12.0,
            size_y: 12.0,
            cell: 0.25,
            amplitude: 0.12,
            wavelength: 3.0,
            roughness: 0.02,
            seed: 0,
        }
    }
}

impl TerrainParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        for (n, v) in [
            ("size_x", self.size_x),
            ("size_y", self.size_y),
            ("cell", self.cell),
            ("wavelength", self.wavelength),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::param(
                    n,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        for (n, v) in [("amplitude", self.amplitude), ("roughness", self.roughness)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::param(
                    n,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        let nodes = (self.size_x / self.cell + 1.0) * (self.size_y / self.cell + 1.0);
        if !(4.0..=4.0e6).contains(&nodes) {
            return Err(SimError::param(
                "cell",
                format!("grid would have {nodes} nodes"),
            ));
        }
        Ok(())
    }
}

/// Terrain as a regular height grid (nodes `nx × ny`, row-major in y), triangulated with the
/// diagonal from node (i, j) to (i+1, j+1) in every cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// Nodes along x.
    pub nx: usize,
    /// Nodes along y.
    pub ny: usize,
    /// Grid spacing, m.
    pub cell: f64,
    /// World (x, y) of node (0, 0), m.
    pub origin: [f64; 2],
    /// Heights z of the nodes, `heights[j * nx + i]`, m.
    pub heights: Vec<f64>,
}

impl Terrain {
    /// Seeded terrain: a sum of random plane waves plus per-node roughness.
    pub fn generate(p: &TerrainParams) -> Result<Self> {
        p.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        let nx = (p.size_x / p.cell).round() as usize + 1;
        let ny = (p.size_y / p.cell).round() as usize + 1;
        let (waves, norm) = Self::waves(p, &mut rng);
        let origin = [
            -((nx - 1) as f64) * p.cell / 2.0,
            -((ny - 1) as f64) * p.cell / 2.0,
        ];
        let mut heights = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = origin[0] + i as f64 * p.cell;
                let y = origin[1] + j as f64 * p.cell;
                let h = Self::wave_height(&waves, norm, p.amplitude, x, y);
                let r = if p.roughness > 0.0 {
                    rng.random_range(-p.roughness..p.roughness)
                } else {
                    0.0
                };
                heights.push(h + r);
            }
        }
        Ok(Terrain {
            nx,
            ny,
            cell: p.cell,
            origin,
            heights,
        })
    }

    /// (session 22) This grid continued by `cells` nodes on every side (the apron of
    /// [`SiteParams::terrain_margin`]): the grid's own nodes keep their heights exactly
    /// (`self` must be [`Terrain::generate`]`(p)`), the new ones follow the same plane
    /// waves plus roughness drawn per node from a stream keyed on the seed and the node's
    /// position (so an apron node's height does not depend on the grid's size or the
    /// order the nodes are made in).
    pub fn with_apron(&self, p: &TerrainParams, cells: usize) -> Terrain {
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        let (waves, norm) = Self::waves(p, &mut rng);
        let (nx, ny) = (self.nx + 2 * cells, self.ny + 2 * cells);
        let origin = [
            self.origin[0] - cells as f64 * self.cell,
            self.origin[1] - cells as f64 * self.cell,
        ];
        let mut heights = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let inside =
                    (cells..cells + self.nx).contains(&i) && (cells..cells + self.ny).contains(&j);
                if inside {
                    heights.push(self.heights[(j - cells) * self.nx + (i - cells)]);
                    continue;
                }
                let x = origin[0] + i as f64 * self.cell;
                let y = origin[1] + j as f64 * self.cell;
                let h = Self::wave_height(&waves, norm, p.amplitude, x, y);
                let r = if p.roughness > 0.0 {
                    // the node's integer position in the grid's spacing, centred on the origin
                    let (gi, gj) = (
                        (x / self.cell).round() as i64,
                        (y / self.cell).round() as i64,
                    );
                    let key = (gi as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        ^ (gj as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                        ^ p.seed.wrapping_mul(0x1656_67B1_9E37_79F9)
                        ^ APRON_STREAM;
                    ChaCha8Rng::seed_from_u64(key).random_range(-p.roughness..p.roughness)
                } else {
                    0.0
                };
                heights.push(h + r);
            }
        }
        Terrain {
            nx,
            ny,
            cell: self.cell,
            origin,
            heights,
        }
    }

    /// The plane waves of [`Terrain::generate`] (the first draws of its stream) and their
    /// normalisation.
    #[allow(clippy::type_complexity)]
    fn waves(p: &TerrainParams, rng: &mut ChaCha8Rng) -> (Vec<(f64, f64, f64, f64)>, f64) {
        let n_waves = 10;
        let waves: Vec<(f64, f64, f64, f64)> = (0..n_waves)
            .map(|_| {
                let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let lambda = p.wavelength * rng.random_range(1.0..3.0);
                let k = std::f64::consts::TAU / lambda;
                (
                    k * ang.cos(),
                    k * ang.sin(),
                    rng.random_range(0.0..std::f64::consts::TAU),
                    lambda,
                )
            })
            .collect();
        // amplitude ∝ wavelength (smoother at large scale), normalised to `amplitude` std.
        let norm: f64 = waves.iter().map(|w| w.3 * w.3 / 2.0).sum::<f64>().sqrt();
        (waves, norm)
    }

    /// The waves' height at (x, y) (the terrain without roughness).
    fn wave_height(
        waves: &[(f64, f64, f64, f64)],
        norm: f64,
        amplitude: f64,
        x: f64,
        y: f64,
    ) -> f64 {
        waves
            .iter()
            .map(|(kx, ky, ph, l)| l * (kx * x + ky * y + ph).sin())
            .sum::<f64>()
            * (amplitude / norm.max(1e-12))
    }

    /// Whether (x, y) is within `d` of the grid's edge or outside it.
    pub fn near_edge(&self, x: f64, y: f64, d: f64) -> bool {
        let x1 = self.origin[0] + (self.nx - 1) as f64 * self.cell;
        let y1 = self.origin[1] + (self.ny - 1) as f64 * self.cell;
        x < self.origin[0] + d || x > x1 - d || y < self.origin[1] + d || y > y1 - d
    }

    /// The triangulated sub-grid of nodes `i0..=i1` × `j0..=j1` (normals up).
    fn mesh_part(&self, i0: usize, i1: usize, j0: usize, j1: usize) -> Mesh {
        let w = i1 - i0 + 1;
        let mut vertices = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                vertices.push(Point3::new(
                    self.origin[0] + i as f64 * self.cell,
                    self.origin[1] + j as f64 * self.cell,
                    self.heights[j * self.nx + i],
                ));
            }
        }
        let id = |i: usize, j: usize| ((j - j0) * w + (i - i0)) as u32;
        let mut triangles = Vec::new();
        for j in j0..j1 {
            for i in i0..i1 {
                triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        Mesh {
            vertices,
            triangles,
        }
    }

    /// Height of the triangulated surface at (x, y), or `None` outside the grid.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let fx = (x - self.origin[0]) / self.cell;
        let fy = (y - self.origin[1]) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0 && fx <= (self.nx - 1) as f64 && fy <= (self.ny - 1) as f64) {
            return None;
        }
        let i = (fx.floor() as usize).min(self.nx - 2);
        let j = (fy.floor() as usize).min(self.ny - 2);
        let (u, v) = (fx - i as f64, fy - j as f64);
        let h = |a: usize, b: usize| self.heights[(j + b) * self.nx + i + a];
        let (h00, h10, h01, h11) = (h(0, 0), h(1, 0), h(0, 1), h(1, 1));
        Some(if u >= v {
            h00 + u * (h10 - h00) + v * (h11 - h10)
        } else {
            h00 + v * (h01 - h00) + u * (h11 - h01)
        })
    }

    /// Whether a point (a stone's centre of mass) has left the site: outside the grid's
    /// (x, y) rectangle, or more than [`LEFT_SITE_DEPTH`] below the surface.
    pub fn left_site(&self, x: f64, y: f64, z: f64) -> Option<LeftSite> {
        match self.height_at(x, y) {
            Some(h) if z < h - LEFT_SITE_DEPTH => Some(LeftSite::BelowTerrain { depth: h - z }),
            Some(_) => None,
            None => {
                let x1 = self.origin[0] + (self.nx - 1) as f64 * self.cell;
                let y1 = self.origin[1] + (self.ny - 1) as f64 * self.cell;
                let dx = (self.origin[0] - x).max(x - x1).max(0.0);
                let dy = (self.origin[1] - y).max(y - y1).max(0.0);
                Some(LeftSite::BeyondEdge {
                    distance: dx.hypot(dy),
                })
            }
        }
    }

    /// The triangulated surface (normals up).
    pub fn mesh(&self) -> Mesh {
        self.mesh_part(0, self.nx - 1, 0, self.ny - 1)
    }
}

/// How a stone's collider is built from its mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decomposition {
    /// One convex hull (cheapest; fills every concavity).
    ConvexHull,
    /// parry's V-HACD: voxelise at `resolution`, split until `concavity` or `max_hulls`.
    Vhacd {
        /// Voxel grid resolution along the longest axis.
        resolution: u32,
        /// Maximum concavity of a part (relative).
        concavity: f64,
        /// Upper bound on the number of parts.
        max_hulls: u32,
    },
}

impl Default for Decomposition {
    fn default() -> Self {
        Decomposition::Vhacd {
            resolution: 32,
            concavity: 0.01,
            max_hulls: 12,
        }
    }
}

/// Parameters of the site's physics.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteParams {
    /// The terrain.
    pub terrain: TerrainParams,
    /// Physics time step, s.
    pub dt: f64,
    /// Coulomb friction coefficient of stones (rock on rock ≈ 0.6–0.8).
    pub stone_friction: f64,
    /// Friction coefficient of the terrain.
    pub terrain_friction: f64,
    /// Restitution of all contacts.
    pub restitution: f64,
    /// Collider construction for stones.
    pub decomposition: Decomposition,
    /// Linear velocity damping of stones, 1/s. rapier has no rolling resistance, and a
    /// stone on the terrain trimesh otherwise keeps rocking for tens of seconds; a small
    /// damping stands in for the energy real rock contacts dissipate.
    pub stone_linear_damping: f64,
    /// Angular velocity damping of stones, 1/s (see `stone_linear_damping`).
    pub stone_angular_damping: f64,
    /// (session 19) rapier's contact clustering (`IntegrationParameters::contact_clustering`,
    /// on by default in rapier 0.36): it merges a manifold's contacts into at most 4 points;
    /// on a trimesh the drystone planner found it makes resting stones creep ~1 mm/s
    /// (session 13). Default on (the sessions before 19).
    pub contact_clustering: bool,
    /// (session 19) rapier's contact recycling (`IntegrationParameters::contact_recycling`,
    /// on by default in rapier 0.36): a pair that moved less than 5 cm since its last full
    /// contact update keeps its old contact points. Default on (the sessions before 19).
    pub contact_recycling: bool,
    /// (session 22) How far the terrain continues beyond its grid on every side, m (whole
    /// cells, [`Terrain::with_apron`]). The apron is added to the physics only when a free
    /// stone first comes within [`APRON_TRIGGER`] of the grid's edge, so a site is the same
    /// as without it until then; from then on a stone leaves the site only beyond the apron.
    /// `0`: no apron (the sessions before 22: the grid's edge is the site's). Default 4 m.
    pub terrain_margin: f64,
}

impl Default for SiteParams {
    fn default() -> Self {
        SiteParams {
            terrain: TerrainParams::default(),
            dt: 1.0 / 60.0,
            stone_friction: 0.7,
            terrain_friction: 0.8,
            restitution: 0.05,
            decomposition: Decomposition::default(),
            stone_linear_damping: 0.2,
            stone_angular_damping: 0.5,
            contact_clustering: true,
            contact_recycling: true,
            terrain_margin: 4.0,
        }
    }
}

impl SiteParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.terrain.validate()?;
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.1) {
            return Err(SimError::param(
                "dt",
                format!("must be in (0, 0.1] s, got {}", self.dt),
            ));
        }
        for (n, v) in [
            ("stone_friction", self.stone_friction),
            ("terrain_friction", self.terrain_friction),
            ("restitution", self.restitution),
            ("stone_linear_damping", self.stone_linear_damping),
            ("stone_angular_damping", self.stone_angular_damping),
            ("terrain_margin", self.terrain_margin),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::param(
                    n,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        if let Decomposition::Vhacd {
            resolution,
            concavity,
            max_hulls,
        } = self.decomposition
            && !((4..=256).contains(&resolution)
                && concavity.is_finite()
                && concavity > 0.0
                && max_hulls > 0)
        {
            return Err(SimError::param(
                "decomposition",
                format!(
                    "V-HACD needs resolution 4..=256, concavity > 0, max_hulls >= 1, got {:?}",
                    self.decomposition
                ),
            ));
        }
        Ok(())
    }
}

/// Thresholds of the settled check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleParams {
    /// Every stone's linear speed must be below this, m/s.
    pub max_linear_speed: f64,
    /// Every stone's angular speed must be below this, rad/s.
    pub max_angular_speed: f64,
    /// ... for this many consecutive steps.
    pub consecutive_steps: usize,
    /// Give up after this many steps (the report then says `settled: false`).
    pub max_steps: usize,
}

impl Default for SettleParams {
    fn default() -> Self {
        SettleParams {
            max_linear_speed: 0.01,
            max_angular_speed: 0.02,
            consecutive_steps: 10,
            max_steps: 1200,
        }
    }
}

/// Thresholds of the windowed "still" check of [`Site::settle_still`]: every stone has
/// moved less than `max_move` and turned less than `max_turn` over the last `window_steps`
/// steps. Unlike [`SettleParams`] (instantaneous speeds), a stone that jitters or rocks in
/// place on the terrain mesh (rapier has no rolling resistance) counts as still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillParams {
    /// Length of the window, steps.
    pub window_steps: usize,
    /// Largest displacement of any stone over the window, m.
    pub max_move: f64,
    /// Largest rotation of any stone over the window, rad.
    pub max_turn: f64,
    /// Give up after this many steps (the report then says `settled: false`).
    pub max_steps: usize,
}

impl Default for StillParams {
    fn default() -> Self {
        StillParams {
            window_steps: 60,
            max_move: 0.01,
            max_turn: 0.02,
            max_steps: 1200,
        }
    }
}

/// Outcome of [`Site::settle`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleReport {
    /// The thresholds were met within the step budget.
    pub settled: bool,
    /// Steps taken.
    pub steps: usize,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Largest linear speed at the end, m/s.
    pub max_linear_speed: f64,
    /// Largest angular speed at the end, rad/s.
    pub max_angular_speed: f64,
    /// Total kinetic energy at the end, J.
    pub kinetic_energy: f64,
}

/// Handle of a stone in a [`Site`] (its index in insertion order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StoneId(pub usize);

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HitTarget {
    /// The terrain.
    Terrain,
    /// A stone.
    Stone(StoneId),
    /// A body added by other modules (e.g. a gripper), with its tag.
    Other(u64),
}

/// A ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the (unit) ray direction, m.
    pub distance: f64,
    /// Hit point in the world frame.
    pub point: Point3<f64>,
    /// Surface normal at the hit, world frame.
    pub normal: Vector3<f64>,
    /// What was hit.
    pub target: HitTarget,
}

/// A stone in the site.
#[derive(Debug, Clone)]
pub struct SiteStone {
    /// Caller's name for it (e.g. the fixture id).
    pub name: String,
    /// Exact mesh in the stone frame (origin at the CoM).
    pub mesh: Mesh,
    /// Exact mass properties (used for the rigid body).
    pub mass: MassProperties,
    /// Number of convex parts of its collider.
    pub convex_parts: usize,
    /// Wall time spent building the collider, s.
    pub decomposition_seconds: f64,
    /// The exact mesh as a parry trimesh (stone frame): what the ray casts hit.
    sensing: SharedShape,
    body: RigidBodyHandle,
    collider: ColliderHandle,
}

/// How a stone has left the site (simulator truth; [`Site::stone_left`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LeftSite {
    /// Its centre of mass is more than [`LEFT_SITE_DEPTH`] below the terrain surface under
    /// it: it went through the terrain mesh. `depth` is how far below, m.
    BelowTerrain {
        /// Height of the terrain surface minus the centre of mass, m.
        depth: f64,
    },
    /// Its centre of mass is outside the terrain grid's (x, y) extent: it was pushed or
    /// flung off the edge. `distance` is how far outside, m.
    BeyondEdge {
        /// Horizontal distance of the centre of mass from the grid's rectangle, m.
        distance: f64,
    },
}

impl LeftSite {
    /// One line for reports.
    pub fn describe(&self) -> String {
        match self {
            LeftSite::BelowTerrain { depth } => {
                format!("below the terrain (centre {depth:.2} m under its surface)")
            }
            LeftSite::BeyondEdge { distance } => {
                format!("beyond the terrain's edge ({distance:.2} m outside the grid)")
            }
        }
    }
}

/// (session 22) The terrain's apron ([`SiteParams::terrain_margin`]) is added to the
/// physics when a free stone's centre of mass first comes this close to the grid's edge, m.
pub const APRON_TRIGGER: f64 = 1.0;

/// Key of the apron's roughness stream ([`Terrain::with_apron`]).
const APRON_STREAM: u64 = 0x00A9_2053_7A1E_0022;

/// A centre of mass this far below the terrain surface counts as through it, m. A stone
/// resting on the terrain has its centre of mass above the surface under it.
pub const LEFT_SITE_DEPTH: f64 = 0.1;

/// A free stone faster than this is logged as launched ([`StoneEvent`]), m/s: faster than
/// a free fall of 5 m; the carry guard's limit ([`crate::carry::CarryCheck`]).
pub const LAUNCH_SPEED: f64 = 10.0;

/// What [`StoneEvent`] saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StoneEventKind {
    /// The free stone moved faster than [`LAUNCH_SPEED`].
    Launched,
    /// The free stone left the site ([`LeftSite`]).
    Left(LeftSite),
}

/// The first step at which a free (dynamic) stone was seen launched or leaving the site,
/// logged by [`Site::step`] once per stone and kind ([`Site::stone_events`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StoneEvent {
    /// The stone.
    pub stone: StoneId,
    /// What was seen.
    pub kind: StoneEventKind,
    /// Site time of the step, s ([`Site::time`]).
    pub time: f64,
    /// Its centre of mass then, world frame, m.
    pub position: Vector3<f64>,
    /// Its linear velocity then, m/s.
    pub velocity: Vector3<f64>,
    /// The carried (kinematic) stones at that step and their centres of mass.
    pub carried: Vec<(StoneId, Vector3<f64>)>,
}

impl StoneEvent {
    /// One line for reports and traces (the stone by its site name).
    pub fn describe(&self, site: &Site) -> String {
        let name = |id: StoneId| {
            site.stones()
                .get(id.0)
                .map(|s| s.name.clone())
                .unwrap_or_else(|| id.0.to_string())
        };
        let what = match self.kind {
            StoneEventKind::Launched => "launched".to_string(),
            StoneEventKind::Left(l) => format!("left the site, {}", l.describe()),
        };
        let (p, v) = (self.position, self.velocity);
        let carried: Vec<String> = self
            .carried
            .iter()
            .map(|(id, c)| {
                format!(
                    "{} at x {:.2} y {:.2} z {:.2} ({:.2} m away)",
                    name(*id),
                    c.x,
                    c.y,
                    c.z,
                    (c - p).norm()
                )
            })
            .collect();
        format!(
            "stone {} {what} at site time {:.2} s: centre x {:.2} y {:.2} z {:.2}, velocity {:.1} m/s ({:.1}, {:.1}, {:.1}); carried: {}",
            name(self.stone),
            self.time,
            p.x,
            p.y,
            p.z,
            v.norm(),
            v.x,
            v.y,
            v.z,
            if carried.is_empty() {
                "none".to_string()
            } else {
                carried.join(", ")
            }
        )
    }
}

const TAG_TERRAIN: u128 = 1;
const TAG_STONE: u128 = 2 << 64;
const TAG_OTHER: u128 = 3 << 64;

/// What a query entry's tag names (see the `TAG_*` constants).
fn hit_target(tag: u128) -> HitTarget {
    match tag >> 64 {
        2 => HitTarget::Stone(StoneId((tag & u64::MAX as u128) as usize)),
        3 => HitTarget::Other((tag & u64::MAX as u128) as u64),
        _ => HitTarget::Terrain,
    }
}

/// Adds `mesh` (the terrain grid, or a strip of its apron) to `world` as a fixed trimesh
/// collider with fixed internal edges and the terrain's friction, restitution and tag.
fn insert_terrain_mesh(
    world: &mut PhysicsWorld,
    mesh: &Mesh,
    params: &SiteParams,
    what: &str,
) -> Result<()> {
    let shape = SharedShape::trimesh_with_flags(
        mesh.vertices.iter().map(p2g).collect(),
        mesh.triangles.clone(),
        TriMeshFlags::FIX_INTERNAL_EDGES,
    )
    .map_err(|e| SimError::mesh(what, format!("{e:?}")))?;
    world.insert(
        RigidBodyBuilder::fixed(),
        ColliderBuilder::new(shape)
            .friction(params.terrain_friction)
            .restitution(params.restitution)
            .user_data(TAG_TERRAIN),
    );
    Ok(())
}

/// The simulated site: terrain + stones in a rapier world.
pub struct Site {
    params: SiteParams,
    world: PhysicsWorld,
    terrain: Terrain,
    terrain_mesh: Mesh,
    stones: Vec<SiteStone>,
    steps: u64,
    /// First launch / leaving of each stone ([`Site::stone_events`]).
    events: Vec<StoneEvent>,
    /// (session 22) The grid with its apron ([`SiteParams::terrain_margin`]; `None`: no
    /// margin) and whether its colliders are in the physics yet.
    apron: Option<Terrain>,
    apron_added: bool,
    /// Collider poses and bounds for ray queries (see [`Site::refresh_queries`]).
    queries: Vec<QueryEntry>,
}

/// One collider as seen by the queries: world pose and bounds at the last refresh. `shape`
/// and `aabb` are the dynamics collider (contact queries); `ray_shape` and `ray_aabb` what
/// rays hit — for a stone its exact mesh, for anything else the collider itself.
struct QueryEntry {
    shape: SharedShape,
    pose: Pose,
    aabb: Aabb,
    ray_shape: SharedShape,
    ray_aabb: Aabb,
    tag: u128,
    sensor: bool,
}

/// The exact mesh of a stone as a ray-castable trimesh (stone frame).
fn sensing_shape(mesh: &Mesh) -> Result<SharedShape> {
    SharedShape::trimesh(
        mesh.vertices.iter().map(p2g).collect(),
        mesh.triangles.clone(),
    )
    .map_err(|e| SimError::mesh("sensing mesh", format!("{e:?}")))
}

/// Builds the compound collider shape of a stone mesh.
pub fn stone_shape(mesh: &Mesh, decomposition: Decomposition) -> Result<(SharedShape, usize)> {
    let pts: Vec<Vector> = mesh.vertices.iter().map(p2g).collect();
    let hull = || {
        SharedShape::convex_hull(&pts)
            .ok_or_else(|| SimError::mesh("stone_shape", "convex hull failed (flat or degenerate)"))
    };
    match decomposition {
        Decomposition::ConvexHull => Ok((hull()?, 1)),
        Decomposition::Vhacd {
            resolution,
            concavity,
            max_hulls,
        } => {
            let params = VHACDParameters {
                resolution,
                concavity,
                max_convex_hulls: max_hulls,
                ..VHACDParameters::default()
            };
            let decomp = VHACD::decompose(&params, &pts, &mesh.triangles, true);
            let parts: Vec<(Pose, SharedShape)> = decomp
                .compute_exact_convex_hulls(&pts, &mesh.triangles)
                .into_iter()
                .filter_map(|(v, i)| SharedShape::convex_mesh(v, &i))
                .map(|s| (Pose::IDENTITY, s))
                .collect();
            if parts.is_empty() {
                Ok((hull()?, 1))
            } else {
                let n = parts.len();
                Ok((SharedShape::compound(parts), n))
            }
        }
    }
}

fn check_iso(iso: &Isometry3<f64>, what: &str) -> Result<()> {
    let ok = iso.translation.vector.iter().all(|c| c.is_finite())
        && iso.rotation.coords.iter().all(|c| c.is_finite())
        && (iso.rotation.coords.norm() - 1.0).abs() < 1e-6;
    if ok {
        Ok(())
    } else {
        Err(SimError::InvalidPose {
            context: what.into(),
            reason: format!("non-finite or non-unit pose {iso:?}"),
        })
    }
}

/// A sensor body's parts: at least one, each with a finite unit pose.
fn check_sensor_parts(parts: &[(Isometry3<f64>, SharedShape)]) -> Result<()> {
    if parts.is_empty() {
        return Err(SimError::param(
            "parts",
            "a body needs at least one collider",
        ));
    }
    parts
        .iter()
        .try_for_each(|(t, _)| check_iso(t, "kinematic body part"))
}

impl Site {
    /// Creates the world with gravity −z and the seeded terrain as a fixed trimesh collider.
    pub fn new(params: SiteParams) -> Result<Self> {
        params.validate()?;
        let terrain = Terrain::generate(&params.terrain)?;
        let terrain_mesh = terrain.mesh();
        let mut world = PhysicsWorld {
            gravity: Vector::new(0.0, 0.0, -9.81),
            ..Default::default()
        };
        world.integration_parameters.dt = params.dt;
        world.integration_parameters.contact_clustering = params.contact_clustering;
        world.integration_parameters.contact_recycling = params.contact_recycling;
        insert_terrain_mesh(&mut world, &terrain_mesh, &params, "terrain")?;
        world.detect_collisions(&(), &());
        let cells = (params.terrain_margin / params.terrain.cell).round() as usize;
        let apron = (cells > 0).then(|| terrain.with_apron(&params.terrain, cells));
        let mut site = Site {
            params,
            world,
            terrain,
            terrain_mesh,
            stones: Vec::new(),
            steps: 0,
            events: Vec::new(),
            apron,
            apron_added: false,
            queries: Vec::new(),
        };
        site.refresh_queries();
        Ok(site)
    }

    /// Updates the ray-query structures from the current body poses. Called by this module's
    /// own mutators and after every step; call it after changing bodies through
    /// [`Site::world_mut`].
    ///
    /// Ray queries deliberately do not use rapier's query pipeline: keeping that current
    /// between steps needs rapier's query-only update (`detect_collisions`), which consumes
    /// the list of modified bodies and creates contact pairs without telling the island
    /// manager — in rapier 0.36 the next step then runs on stale islands and solver caches
    /// (debug builds assert: "stale cached body qualification table", "touching pair not
    /// linked in the persistent islands"; release builds have panicked in `island.rs`).
    /// The site has a few dozen colliders, so a linear pass over their bounds per ray is cheap.
    pub fn refresh_queries(&mut self) {
        self.queries.clear();
        for (_, co) in self.world.colliders.iter() {
            if !co.is_enabled() {
                continue;
            }
            let pose = match co.parent().and_then(|h| self.world.bodies.get(h)) {
                Some(b) => *b.position() * co.position_wrt_parent().copied().unwrap_or_default(),
                None => *co.position(),
            };
            let aabb = co.shape().compute_aabb(&pose);
            // a stone's rays hit its exact mesh (stone frame = body frame, no offset)
            let exact = if co.user_data >> 64 == TAG_STONE >> 64 {
                self.stones
                    .get((co.user_data & u64::MAX as u128) as usize)
                    .map(|s| s.sensing.clone())
            } else {
                None
            };
            let (ray_shape, ray_aabb) = match exact {
                Some(m) => {
                    let a = m.compute_aabb(&pose);
                    (m, a)
                }
                None => (co.shared_shape().clone(), aabb),
            };
            self.queries.push(QueryEntry {
                shape: co.shared_shape().clone(),
                aabb,
                pose,
                ray_shape,
                ray_aabb,
                tag: co.user_data,
                sensor: co.is_sensor(),
            });
        }
    }

    /// The parameters the site was built with.
    pub fn params(&self) -> &SiteParams {
        &self.params
    }

    /// The terrain height grid.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// (session 22) The terrain the physics has now: the grid with its apron once that was
    /// added ([`SiteParams::terrain_margin`], [`Site::apron_added`]), else the grid.
    pub fn physics_terrain(&self) -> &Terrain {
        match &self.apron {
            Some(a) if self.apron_added => a,
            _ => &self.terrain,
        }
    }

    /// (session 22) Whether the terrain's apron is in the physics (a free stone came within
    /// [`APRON_TRIGGER`] of the grid's edge).
    pub fn apron_added(&self) -> bool {
        self.apron_added
    }

    /// Adds the apron's four strips (N, S over the whole width; W, E between them) as fixed
    /// trimesh colliders with the terrain's tag and friction; their edge nodes are the grid's.
    fn add_apron(&mut self) -> Result<()> {
        let Some(a) = &self.apron else {
            return Ok(());
        };
        let cells = (a.nx - self.terrain.nx) / 2;
        let (i1, j1) = (a.nx - 1, a.ny - 1);
        let (ia, ib) = (cells, cells + self.terrain.nx - 1);
        let (ja, jb) = (cells, cells + self.terrain.ny - 1);
        let parts = [
            a.mesh_part(0, i1, 0, ja),
            a.mesh_part(0, i1, jb, j1),
            a.mesh_part(0, ia, ja, jb),
            a.mesh_part(ib, i1, ja, jb),
        ];
        for m in &parts {
            insert_terrain_mesh(&mut self.world, m, &self.params, "terrain apron")?;
        }
        self.apron_added = true;
        self.refresh_queries();
        Ok(())
    }

    /// The stones, indexed by [`StoneId`].
    pub fn stones(&self) -> &[SiteStone] {
        &self.stones
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.params.dt
    }

    /// Direct access to the rapier world (for bodies other modules add, e.g. a gripper).
    /// Call [`Site::refresh_queries`] after changing bodies through it.
    pub fn world_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.world
    }

    /// Read access to the rapier world.
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// User-data tag for colliders added by other modules; rays report it as
    /// [`HitTarget::Other`].
    pub fn other_tag(tag: u64) -> u128 {
        TAG_OTHER | tag as u128
    }

    /// Adds `stone` at `(x, y)` in its own frame's orientation turned by `yaw` about z,
    /// its centre of mass 0.55 × its smallest principal extent + 5 cm above the terrain,
    /// so that it drops a little and settles there; see [`Site::add_stone`].
    pub fn lay_stone(
        &mut self,
        name: &str,
        stone: &Stone,
        x: f64,
        y: f64,
        yaw: f64,
    ) -> Result<StoneId> {
        let z = self.terrain().height_at(x, y).unwrap_or(0.0);
        let t = Isometry3::from_parts(
            nalgebra::Translation3::new(x, y, z + 0.55 * stone.principal_extents.min() + 0.05),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        self.add_stone(name, stone, &t)
    }

    /// Adds a dynamic stone with pose `t_world_stone` (stone frame = CoM frame), with its
    /// exact mass and inertia and a collider per [`SiteParams::decomposition`].
    pub fn add_stone(
        &mut self,
        name: &str,
        stone: &Stone,
        t_world_stone: &Isometry3<f64>,
    ) -> Result<StoneId> {
        check_iso(t_world_stone, "add_stone t_world_stone")?;
        let t0 = Instant::now();
        let (shape, parts) = stone_shape(&stone.mesh, self.params.decomposition)?;
        let secs = t0.elapsed().as_secs_f64();
        let sensing = sensing_shape(&stone.mesh)?;
        let k = self.stones.len();
        let body = self
            .stone_body_builder(k, &stone.mass, false)
            .pose(iso2g(t_world_stone));
        let collider = self.stone_collider_builder(k, shape);
        let (body, collider) = self.world.insert(body, collider);
        self.stones.push(SiteStone {
            name: name.to_string(),
            mesh: stone.mesh.clone(),
            mass: stone.mass,
            convex_parts: parts,
            decomposition_seconds: secs,
            sensing,
            body,
            collider,
        });
        self.refresh_queries();
        Ok(StoneId(k))
    }

    fn stone(&self, id: StoneId) -> Result<&SiteStone> {
        self.stones.get(id.0).ok_or_else(|| SimError::UnknownId {
            kind: "stone",
            id: id.0.to_string(),
        })
    }

    /// Rapier body handle of a stone.
    pub fn stone_body(&self, id: StoneId) -> Result<RigidBodyHandle> {
        Ok(self.stone(id)?.body)
    }

    /// Rapier collider handle of a stone.
    pub fn stone_collider(&self, id: StoneId) -> Result<ColliderHandle> {
        Ok(self.stone(id)?.collider)
    }

    /// Pose of the stone frame in the world.
    pub fn stone_pose(&self, id: StoneId) -> Result<Isometry3<f64>> {
        let h = self.stone(id)?.body;
        let b = self
            .world
            .bodies
            .get(h)
            .ok_or_else(|| SimError::UnknownId {
                kind: "rigid body",
                id: format!("{h:?}"),
            })?;
        Ok(g2iso(b.position()))
    }

    /// Sets a stone's pose and zeroes its velocity (e.g. for resets in tests).
    pub fn set_stone_pose(&mut self, id: StoneId, t_world_stone: &Isometry3<f64>) -> Result<()> {
        check_iso(t_world_stone, "set_stone_pose")?;
        let h = self.stone(id)?.body;
        if let Some(b) = self.world.bodies.get_mut(h) {
            b.set_position(iso2g(t_world_stone), true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
        self.refresh_queries();
        Ok(())
    }

    /// Switches a stone between carried (kinematic, moved by [`Site::move_carried_stone`]) and
    /// free (dynamic). Pose, linear and angular velocity, mass properties and the collider
    /// shape are preserved.
    ///
    /// rapier 0.36 keeps per-body caches (solver-graph qualification, island membership)
    /// that `set_body_type` does not always invalidate — in the debug profile this trips the
    /// assertion "stale cached body qualification table", and sleeping bodies have crashed
    /// its island manager — so the switch removes the body (with its collider) and inserts
    /// a fresh body of the other type. The stone's [`StoneId`] stays the same; its rapier
    /// handles ([`Site::stone_body`], [`Site::stone_collider`]) change.
    pub fn set_stone_carried(&mut self, id: StoneId, carried: bool) -> Result<()> {
        let (h, ch) = {
            let s = self.stone(id)?;
            (s.body, s.collider)
        };
        let missing = |what: &'static str, h: String| SimError::UnknownId { kind: what, id: h };
        let b = self
            .world
            .bodies
            .get(h)
            .ok_or_else(|| missing("rigid body", format!("{h:?}")))?;
        let is_carried = !b.is_dynamic();
        if is_carried == carried {
            return Ok(());
        }
        let mut pose = *b.position();
        let (linvel, angvel) = (b.linvel(), b.angvel());
        let shape = self
            .world
            .colliders
            .get(ch)
            .ok_or_else(|| missing("collider", format!("{ch:?}")))?
            .shared_shape()
            .clone();
        if !carried {
            // a kinematic stone can be driven into the ground, which a real one cannot: lift
            // it out of the terrain before it becomes dynamic (a deeply penetrating body can
            // otherwise be pushed through the one-sided terrain mesh)
            let terrain = self
                .world
                .colliders
                .iter()
                .find(|(_, c)| c.user_data == TAG_TERRAIN)
                .map(|(_, c)| (*c.position(), c.shared_shape().clone()));
            if let Some((t_pose, t_shape)) = terrain {
                for _ in 0..20 {
                    match rapier3d_f64::parry::query::contact(
                        &pose,
                        shape.as_ref(),
                        &t_pose,
                        t_shape.as_ref(),
                        0.0,
                    ) {
                        Ok(Some(c)) if c.dist < -0.002 => {
                            pose.translation.z += -c.dist + 0.003;
                        }
                        _ => break,
                    }
                }
            }
        }
        self.world.remove_body(h);
        let stone = &self.stones[id.0];
        let (body, collider) = self.world.insert(
            self.stone_body_builder(id.0, &stone.mass, carried)
                .pose(pose)
                .linvel(linvel)
                .angvel(angvel),
            self.stone_collider_builder(id.0, shape),
        );
        let s = &mut self.stones[id.0];
        s.body = body;
        s.collider = collider;
        self.refresh_queries();
        Ok(())
    }

    fn stone_body_builder(
        &self,
        k: usize,
        mass: &MassProperties,
        carried: bool,
    ) -> RigidBodyBuilder {
        let com = v2g(&mass.com.coords);
        let i: Matrix3<f64> = mass.inertia_com;
        let inertia = Matrix::from_cols_array(&[
            i[(0, 0)],
            i[(1, 0)],
            i[(2, 0)],
            i[(0, 1)],
            i[(1, 1)],
            i[(2, 1)],
            i[(0, 2)],
            i[(1, 2)],
            i[(2, 2)],
        ]);
        let b = if carried {
            RigidBodyBuilder::kinematic_position_based()
        } else {
            RigidBodyBuilder::dynamic()
        };
        // no sleeping: a settled stone must respond at once to a neighbour being placed
        // (the settle check looks at speeds, not at sleep states)
        b.can_sleep(false)
            .linear_damping(self.params.stone_linear_damping)
            .angular_damping(self.params.stone_angular_damping)
            .additional_mass_properties(RapierMass::with_inertia_matrix(com, mass.mass, inertia))
            .user_data(k as u128)
    }

    fn stone_collider_builder(&self, k: usize, shape: SharedShape) -> ColliderBuilder {
        ColliderBuilder::new(shape)
            .density(0.0)
            .friction(self.params.stone_friction)
            .restitution(self.params.restitution)
            .user_data(TAG_STONE | k as u128)
    }

    /// Sets the pose a carried (kinematic) stone reaches at the next step.
    pub fn move_carried_stone(
        &mut self,
        id: StoneId,
        t_world_stone: &Isometry3<f64>,
    ) -> Result<()> {
        check_iso(t_world_stone, "move_carried_stone")?;
        let h = self.stone(id)?.body;
        if let Some(b) = self.world.bodies.get_mut(h) {
            b.set_next_kinematic_position(iso2g(t_world_stone));
        }
        Ok(())
    }

    /// Adds a kinematic body made of sensor colliders (seen by [`Site::raycast`], tagged
    /// [`HitTarget::Other`]`(tag)`, but never pushing stones), e.g. the gripper.
    pub fn add_kinematic_sensor_body(
        &mut self,
        tag: u64,
        parts: Vec<(Isometry3<f64>, SharedShape)>,
        t_world_body: &Isometry3<f64>,
    ) -> Result<RigidBodyHandle> {
        check_iso(t_world_body, "add_kinematic_sensor_body")?;
        check_sensor_parts(&parts)?;
        let body = self
            .world
            .insert_body(RigidBodyBuilder::kinematic_position_based().pose(iso2g(t_world_body)));
        self.insert_sensor_parts(body, tag, parts);
        Ok(body)
    }

    /// Attaches checked sensor `parts` (tagged `tag`) to `body` and refreshes the queries.
    fn insert_sensor_parts(
        &mut self,
        body: RigidBodyHandle,
        tag: u64,
        parts: Vec<(Isometry3<f64>, SharedShape)>,
    ) {
        for (t, shape) in parts {
            let c = ColliderBuilder::new(shape)
                .position(iso2g(&t))
                .sensor(true)
                .user_data(Site::other_tag(tag));
            self.world.insert_collider(c, Some(body));
        }
        self.refresh_queries();
    }

    /// Replaces the sensor colliders of a body made by [`Site::add_kinematic_sensor_body`]
    /// with `parts` (e.g. the gripper's jaws at a new hinge angle); the body keeps its pose.
    ///
    /// # Errors
    /// An unknown body, no parts, or a non-finite part pose.
    pub fn set_sensor_body_parts(
        &mut self,
        body: RigidBodyHandle,
        tag: u64,
        parts: Vec<(Isometry3<f64>, SharedShape)>,
    ) -> Result<()> {
        check_sensor_parts(&parts)?;
        let old: Vec<_> = self
            .world
            .bodies
            .get(body)
            .ok_or_else(|| SimError::UnknownId {
                kind: "rigid body",
                id: format!("{body:?}"),
            })?
            .colliders()
            .to_vec();
        for h in old {
            self.world.remove_collider(h);
        }
        self.insert_sensor_parts(body, tag, parts);
        Ok(())
    }

    /// Moves a kinematic body: sets its pose now (for queries) and as its next kinematic target.
    pub fn set_kinematic_pose(
        &mut self,
        body: RigidBodyHandle,
        t_world_body: &Isometry3<f64>,
    ) -> Result<()> {
        check_iso(t_world_body, "set_kinematic_pose")?;
        let b = self
            .world
            .bodies
            .get_mut(body)
            .ok_or_else(|| SimError::UnknownId {
                kind: "rigid body",
                id: format!("{body:?}"),
            })?;
        b.set_position(iso2g(t_world_body), true);
        b.set_next_kinematic_position(iso2g(t_world_body));
        Ok(())
    }

    /// Linear (of the CoM) and angular velocity of a stone, world frame.
    pub fn stone_velocity(&self, id: StoneId) -> Result<(Vector3<f64>, Vector3<f64>)> {
        let h = self.stone(id)?.body;
        let b = self
            .world
            .bodies
            .get(h)
            .ok_or_else(|| SimError::UnknownId {
                kind: "rigid body",
                id: format!("{h:?}"),
            })?;
        Ok((g2v(b.linvel()), g2v(b.angvel())))
    }

    /// Advances the simulation by one step.
    pub fn step(&mut self) {
        self.world.step();
        self.steps += 1;
        self.refresh_queries();
        self.log_stone_events();
    }

    /// Where a stone is relative to the terrain: `Some` when it has left the site (its
    /// centre of mass more than [`LEFT_SITE_DEPTH`] below the terrain surface under it, or
    /// outside the terrain grid), `None` while it is over the terrain.
    ///
    /// # Errors
    /// An unknown stone.
    pub fn stone_left(&self, id: StoneId) -> Result<Option<LeftSite>> {
        let c = self.stone_pose(id)?.translation.vector;
        Ok(self.physics_terrain().left_site(c.x, c.y, c.z))
    }

    /// Every stone's first launch ([`LAUNCH_SPEED`]) and first leaving of the site
    /// ([`Site::stone_left`]) while free, in the order [`Site::step`] saw them.
    pub fn stone_events(&self) -> &[StoneEvent] {
        &self.events
    }

    /// Logs the free stones seen launched or leaving the site for the first time; adds the
    /// terrain's apron when a free stone first comes near the grid's edge, and freezes a
    /// stone that left the site (session 22: [`Site::freeze_left`]).
    fn log_stone_events(&mut self) {
        if self.apron.is_some() && !self.apron_added {
            let near: Vec<usize> = (0..self.stones.len())
                .filter(|&k| {
                    self.world.bodies.get(self.stones[k].body).is_some_and(|b| {
                        let c = b.translation();
                        b.is_dynamic() && self.terrain.near_edge(c.x, c.y, APRON_TRIGGER)
                    })
                })
                .collect();
            if crate::field::trace_enabled() {
                // (trace only) which stone brought the apron in, where and how fast
                for &k in &near {
                    let s = &self.stones[k];
                    if let Some(b) = self.world.bodies.get(s.body) {
                        let (c, v) = (b.translation(), b.linvel());
                        eprintln!(
                            "[trace] terrain apron added at site time {:.2} s: stone {k} ({}) at x {:.2} y {:.2} z {:.2}, velocity {:.2} m/s ({:.2}, {:.2}, {:.2})",
                            self.time(),
                            s.name,
                            c.x,
                            c.y,
                            c.z,
                            v.length(),
                            v.x,
                            v.y,
                            v.z
                        );
                    }
                }
            }
            if !near.is_empty() && self.add_apron().is_err() {
                // a strip that cannot be built: the site goes on without the apron
                self.apron = None;
            }
        }
        let time = self.time();
        let mut carried = Vec::new();
        let mut seen = Vec::new();
        for (k, s) in self.stones.iter().enumerate() {
            let Some(b) = self.world.bodies.get(s.body) else {
                continue;
            };
            let c = g2v(b.translation());
            if !b.is_dynamic() {
                carried.push((StoneId(k), c));
                continue;
            }
            let v = g2v(b.linvel());
            if v.norm() > LAUNCH_SPEED {
                seen.push((StoneId(k), StoneEventKind::Launched, c, v));
            }
            if let Some(l) = self.physics_terrain().left_site(c.x, c.y, c.z) {
                seen.push((StoneId(k), StoneEventKind::Left(l), c, v));
            }
        }
        let left: Vec<StoneId> = seen
            .iter()
            .filter(|(_, kind, _, _)| matches!(kind, StoneEventKind::Left(_)))
            .map(|(id, _, _, _)| *id)
            .collect();
        for (stone, kind, position, velocity) in seen {
            let same = |e: &StoneEvent| {
                e.stone == stone
                    && matches!(
                        (e.kind, kind),
                        (StoneEventKind::Launched, StoneEventKind::Launched)
                            | (StoneEventKind::Left(_), StoneEventKind::Left(_))
                    )
            };
            if !self.events.iter().any(same) {
                if crate::field::trace_enabled() {
                    eprintln!(
                        "[trace] site event at site time {time:.2} s: stone {} {:?} at x {:.2} y {:.2} z {:.2}, {:.1} m/s",
                        stone.0,
                        kind,
                        position.x,
                        position.y,
                        position.z,
                        velocity.norm()
                    );
                }
                self.events.push(StoneEvent {
                    stone,
                    kind,
                    time,
                    position,
                    velocity,
                    carried: carried.clone(),
                });
            }
        }
        if !left.is_empty() {
            for id in left {
                self.freeze_left(id);
            }
            self.refresh_queries();
        }
    }

    /// (session 22) Takes a stone that left the site out of the physics: its body and
    /// colliders are disabled and its velocity zeroed, so it costs no solver time, no longer
    /// keeps [`Site::settle`] from settling, and no ray or contact query sees it. Its pose
    /// stays where it left ([`Site::stone_pose`], [`Site::stone_left`], the event log).
    fn freeze_left(&mut self, id: StoneId) {
        let Some(s) = self.stones.get(id.0) else {
            return;
        };
        let (bh, ch) = (s.body, s.collider);
        if let Some(b) = self.world.bodies.get_mut(bh) {
            b.set_linvel(Vector::ZERO, false);
            b.set_angvel(Vector::ZERO, false);
            b.set_enabled(false);
        }
        if let Some(c) = self.world.colliders.get_mut(ch) {
            c.set_enabled(false);
        }
    }

    /// Total kinetic energy of the stones, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.stones
            .iter()
            .filter_map(|s| self.world.bodies.get(s.body))
            .map(|b| b.kinetic_energy())
            .sum()
    }

    fn max_speeds(&self) -> (f64, f64) {
        self.stones
            .iter()
            .filter_map(|s| self.world.bodies.get(s.body))
            .fold((0.0, 0.0), |(l, a), b| {
                (l.max(b.linvel().length()), a.max(b.angvel().length()))
            })
    }

    /// Whether every stone moves slower than the thresholds right now.
    pub fn is_settled(&self, p: &SettleParams) -> bool {
        let (l, a) = self.max_speeds();
        l < p.max_linear_speed && a < p.max_angular_speed
    }

    /// Steps until [`Site::is_settled`] holds for `consecutive_steps` steps or the budget ends.
    pub fn settle(&mut self, p: &SettleParams) -> SettleReport {
        let mut calm = 0;
        let mut steps = 0;
        let start = self.time();
        while steps < p.max_steps {
            self.step();
            steps += 1;
            if self.is_settled(p) {
                calm += 1;
                if calm >= p.consecutive_steps {
                    break;
                }
            } else {
                calm = 0;
            }
        }
        let (l, a) = self.max_speeds();
        SettleReport {
            settled: calm >= p.consecutive_steps,
            steps,
            sim_time_s: self.time() - start,
            max_linear_speed: l,
            max_angular_speed: a,
            kinetic_energy: self.kinetic_energy(),
        }
    }

    /// Steps until every stone is still over a window ([`StillParams`]) or the budget
    /// ends; checked every `window_steps` steps against the poses at the window's start.
    pub fn settle_still(&mut self, p: &StillParams) -> SettleReport {
        let all: Vec<StoneId> = (0..self.stones.len()).map(StoneId).collect();
        self.settle_still_of(p, &all)
    }

    /// [`Site::settle_still`] judged on the stones `ids` only (every stone is stepped; a
    /// stone moving elsewhere does not keep the settle going). The report's speeds and
    /// energy are the whole site's.
    pub fn settle_still_of(&mut self, p: &StillParams, ids: &[StoneId]) -> SettleReport {
        let start = self.time();
        let window = p.window_steps.max(1);
        let poses = |site: &Site| -> Vec<Option<Isometry3<f64>>> {
            ids.iter().map(|&id| site.stone_pose(id).ok()).collect()
        };
        let mut before = poses(self);
        let mut steps = 0;
        let mut settled = false;
        while steps < p.max_steps {
            let n = window.min(p.max_steps - steps);
            for _ in 0..n {
                self.step();
            }
            steps += n;
            let now = poses(self);
            settled = n == window
                && now.iter().zip(&before).all(|(a, b)| match (a, b) {
                    (Some(a), Some(b)) => {
                        (a.translation.vector - b.translation.vector).norm() < p.max_move
                            && a.rotation.angle_to(&b.rotation) < p.max_turn
                    }
                    _ => true,
                });
            if settled {
                break;
            }
            before = now;
        }
        let (l, a) = self.max_speeds();
        SettleReport {
            settled,
            steps,
            sim_time_s: self.time() - start,
            max_linear_speed: l,
            max_angular_speed: a,
            kinetic_energy: self.kinetic_energy(),
        }
    }

    /// First hit of the ray `origin + t·dir` (`dir` is normalised), `0 ≤ t ≤ max_range`,
    /// against terrain, stones and other bodies. Stones are hit on their exact meshes at
    /// their current body poses, not on their dynamics colliders (see the module docs).
    pub fn raycast(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
    ) -> Result<Option<RayHit>> {
        self.raycast_inner(origin, dir, max_range, false, None)
    }

    /// Like [`Site::raycast`] but ignores sensor colliders (e.g. the kinematic gripper body,
    /// which is a sensor so that it never pushes stones): what a jaw touching the scene hits.
    pub fn raycast_solids(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
    ) -> Result<Option<RayHit>> {
        self.raycast_inner(origin, dir, max_range, true, None)
    }

    /// Like [`Site::raycast_solids`], but with stone `id` translated by `shift` (world frame)
    /// from its current pose — what a jaw sees while it pushes that stone along the ground
    /// before the pose is committed with [`Site::set_stone_pose`].
    ///
    /// # Errors
    /// Non-finite ray or shift, unknown stone.
    pub fn raycast_solids_shifted(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        id: StoneId,
        shift: &Vector3<f64>,
    ) -> Result<Option<RayHit>> {
        self.stone(id)?;
        if !shift.iter().all(|c| c.is_finite()) {
            return Err(SimError::InvalidPose {
                context: "raycast_solids_shifted".into(),
                reason: format!("shift {shift:?}"),
            });
        }
        self.raycast_inner(origin, dir, max_range, true, Some((id, *shift)))
    }

    /// Deepest penetration (m, ≥ 0) of stone `id`, translated by `shift` from its current
    /// pose, into any other stone (the terrain is not counted: a stone pushed along the
    /// ground slides over its bumps). Used to stop a push when the stone runs into a
    /// neighbour.
    ///
    /// # Errors
    /// Non-finite shift, unknown stone.
    pub fn stone_penetration_shifted(&self, id: StoneId, shift: &Vector3<f64>) -> Result<f64> {
        self.penetration_shifted_inner(id, shift, false)
    }

    /// Like [`Site::stone_penetration_shifted`], but the terrain and the other solid bodies
    /// (not sensors) count too: the deepest penetration of stone `id`, translated by
    /// `shift`, into anything that would bear on it. Used to lower a carried stone until
    /// it is supported (HEAP feels the load leave its cylinders, §4.5.3).
    ///
    /// # Errors
    /// Non-finite shift, unknown stone.
    pub fn stone_contact_shifted(&self, id: StoneId, shift: &Vector3<f64>) -> Result<f64> {
        self.penetration_shifted_inner(id, shift, true)
    }

    /// (session 21, diagnostics) Every solid (terrain, stone, other non-sensor body) that
    /// stone `id`, translated by `shift`, overlaps: what it is, how deep, and the contact
    /// point on it (world frame), deepest first.
    ///
    /// # Errors
    /// Non-finite shift, unknown stone.
    pub fn stone_contacts_shifted(
        &self,
        id: StoneId,
        shift: &Vector3<f64>,
    ) -> Result<Vec<(HitTarget, f64, Point3<f64>)>> {
        let mut out = Vec::new();
        self.overlaps_shifted(
            id,
            shift,
            "stone_contacts_shifted",
            |_| true,
            |tag, depth, p| out.push((hit_target(tag), depth, p)),
        )?;
        out.sort_by(|a, b| b.1.total_cmp(&a.1));
        Ok(out)
    }

    fn penetration_shifted_inner(
        &self,
        id: StoneId,
        shift: &Vector3<f64>,
        everything: bool,
    ) -> Result<f64> {
        let mut deepest = 0.0f64;
        self.overlaps_shifted(
            id,
            shift,
            "stone_penetration_shifted",
            |tag| everything || tag >> 64 == TAG_STONE >> 64,
            |_, depth, _| deepest = deepest.max(depth),
        )?;
        Ok(deepest)
    }

    /// Every solid (not a sensor, not the stone itself, kept by `keep` on its query tag)
    /// that stone `id` translated by `shift` overlaps, handed to `found` as (tag, depth,
    /// contact point on the solid, world frame).
    fn overlaps_shifted(
        &self,
        id: StoneId,
        shift: &Vector3<f64>,
        context: &str,
        keep: impl Fn(u128) -> bool,
        mut found: impl FnMut(u128, f64, Point3<f64>),
    ) -> Result<()> {
        self.stone(id)?;
        if !shift.iter().all(|c| c.is_finite()) {
            return Err(SimError::InvalidPose {
                context: context.into(),
                reason: format!("shift {shift:?}"),
            });
        }
        let tag = TAG_STONE | id.0 as u128;
        let Some(me) = self.queries.iter().find(|q| q.tag == tag) else {
            return Ok(());
        };
        let mut pose = me.pose;
        pose.translation += v2g(shift);
        let aabb = me.shape.compute_aabb(&pose);
        for q in &self.queries {
            if q.sensor || q.tag == tag || !keep(q.tag) || !aabb.intersects(&q.aabb) {
                continue;
            }
            if let Ok(Some(c)) = rapier3d_f64::parry::query::contact(
                &pose,
                me.shape.as_ref(),
                &q.pose,
                q.shape.as_ref(),
                0.0,
            ) && c.dist < 0.0
            {
                let p = c.point2;
                found(q.tag, -c.dist, Point3::new(p.x, p.y, p.z));
            }
        }
        Ok(())
    }

    fn raycast_inner(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_range: f64,
        solids_only: bool,
        shifted: Option<(StoneId, Vector3<f64>)>,
    ) -> Result<Option<RayHit>> {
        let n = dir.norm();
        if !(origin.coords.iter().all(|c| c.is_finite()) && n.is_finite() && n > 1e-12)
            || max_range.is_nan()
            || max_range < 0.0
        {
            return Err(SimError::InvalidPose {
                context: "raycast".into(),
                reason: format!("origin {origin:?}, dir {dir:?}, max_range {max_range}"),
            });
        }
        let d = dir / n;
        let ray0 = Ray::new(p2g(origin), v2g(&d));
        // the shifted stone: cast the ray moved by −shift against its unmoved collider
        let shifted = shifted.map(|(id, v)| {
            (
                TAG_STONE | id.0 as u128,
                Ray::new(p2g(&(origin - v)), v2g(&d)),
            )
        });
        let mut best: Option<(f64, Vector, u128)> = None;
        for q in &self.queries {
            if solids_only && q.sensor {
                continue;
            }
            let ray = match &shifted {
                Some((tag, r)) if *tag == q.tag => r,
                _ => &ray0,
            };
            let limit = best.map_or(max_range, |b| b.0);
            if q.ray_aabb.cast_local_ray(ray, limit, true).is_none() {
                continue;
            }
            if let Some(hit) = q
                .ray_shape
                .cast_ray_and_get_normal(&q.pose, ray, limit, true)
                && best.is_none_or(|b| hit.time_of_impact < b.0)
            {
                best = Some((hit.time_of_impact, hit.normal, q.tag));
            }
        }
        Ok(best.map(|(toi, normal, tag)| RayHit {
            distance: toi,
            point: origin + d * toi,
            normal: g2v(normal),
            target: hit_target(tag),
        }))
    }

    /// The as-built scene: terrain mesh and every stone's exact mesh in the world frame.
    pub fn as_built(&self) -> Result<Vec<(String, Mesh)>> {
        let mut out = vec![("terrain".to_string(), self.terrain_mesh.clone())];
        for (k, s) in self.stones.iter().enumerate() {
            let t = self.stone_pose(StoneId(k))?;
            let mut m = s.mesh.clone();
            m.map_vertices(|p| t * p);
            out.push((s.name.clone(), m));
        }
        Ok(out)
    }

    /// Writes the as-built scene as Wavefront OBJ (one object per part) or, for a `.ply`
    /// path, as one merged binary PLY.
    pub fn export(&self, path: &Path) -> Result<()> {
        let parts = self.as_built()?;
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ply"))
        {
            let merged = Mesh::merged(&parts.into_iter().map(|p| p.1).collect::<Vec<_>>());
            merged.write_ply(path, "drystone mission-sim as-built scene")
        } else {
            let mut buf = Vec::new();
            let refs: Vec<(&str, &Mesh)> = parts.iter().map(|(n, m)| (n.as_str(), m)).collect();
            Mesh::write_obj(&mut buf, &refs).map_err(|e| SimError::io(path, e))?;
            std::fs::write(path, buf).map_err(|e| SimError::io(path, e))
        }
    }
}
