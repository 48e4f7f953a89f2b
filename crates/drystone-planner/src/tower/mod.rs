//! Tower pose search (§6.3): valid pose search under an attraction force (Algorithm 1),
//! support-polygon cost (eq. 6.3, Algorithm 2, Table 6.1), gradient descent on the pose
//! (eqs. 6.4–6.8) with `n_local` random restarts, best stone and pose over the available
//! set. Physics is rapier; candidates and restarts run in parallel with rayon.
//!
//! Beyond the dissertation: analytic face-on-face seats on the stack's top face with a
//! look-ahead over the remaining stones ([`seed`]), checked by Algorithm 1 and settling
//! with placement noise.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d_f64::prelude::{
    ColliderHandle, PhysicsWorld, RigidBodyActivation, RigidBodyHandle, RigidBodyType,
};
use rayon::prelude::*;
use std::f64::consts::PI;

use crate::convert::{iso_from_glam, vec_to_glam};
use crate::error::{PlannerError, Result};
use crate::mesh::{MassProperties, StoneMesh};
use crate::physics::{PhysStone, add_ground, add_stone, contacts_between, new_world};
use crate::support::SupportPolygon;

pub mod contact;
pub mod facets;
pub mod seed;
use facets::{HullFace, hull_faces, planar_hull, signed_margin, top_face};
use seed::{Load, RestState, Seat, WorldFace, bottleneck, rest_states, seat_on_face};

/// Facets of a stone's hull within this angle (and `PLANAR_OFFSET`) are one plane.
const PLANAR_ANGLE: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// Offset tolerance of the planar faces (m).
const PLANAR_OFFSET: f64 = 5e-4;

/// Parameters of the tower pose search. `Default` = Table 6.1 where the dissertation
/// gives a value; the others are documented choices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TowerConfig {
    /// Weight of the inverse support area (Table 6.1: 0.179).
    pub w1: f64,
    /// Weight of the kinetic energy (0.472).
    pub w2: f64,
    /// Weight of the CoM distance to the previous stone's CoM (0.094).
    pub w3: f64,
    /// Weight of the normal misalignment with the thrust line (0.255).
    pub w4: f64,
    /// Minimal support area A_min (m², 1e-5).
    pub a_min: f64,
    /// Attraction force |f| (N, 100).
    pub attraction_force: f64,
    /// Kinetic energy threshold E_kin,stable (J, 20).
    pub e_kin_stable: f64,
    /// Half range of the random initial rotation θ_init (rad, π/4).
    pub theta_init: f64,
    /// Number of local optima (restarts) per stone n_local (5).
    pub n_local: usize,
    /// Simulation steps over which contacts are collected for the cost (10).
    pub cost_steps: usize,
    /// The area is divided by this reference (m²) in the w1 term; Table 6.1 does not
    /// state the unit of A; 0.01 m² (1 dm²) puts costs in the dissertation's range.
    pub area_scale: f64,
    /// Clearance between the stone and the stack at the initial pose (m).
    pub initial_offset: f64,
    /// Step cap of the valid pose search.
    pub max_search_steps: usize,
    /// Physics time step (s).
    pub dt: f64,
    /// Friction coefficient of stone contacts (the dissertation estimated 0.1 for
    /// limestone; we default to 0.5, see README).
    pub friction: f64,
    /// Contacts with a gap up to this value count as touching (m).
    pub contact_gap: f64,
    /// Contacts needed to stop the valid pose search (3).
    pub min_contacts: usize,
    /// Contact points closer than this are merged before the PCA (m).
    pub merge_tol: f64,
    /// Translation step ε_r of the gradient descent (m).
    pub eps_r: f64,
    /// Rotation step ε_q (rad).
    pub eps_q: f64,
    /// Lift z_const along the thrust-frame normal added to every new initial pose (m).
    pub z_const: f64,
    /// Finite-difference step for translations (m).
    pub fd_r: f64,
    /// Finite-difference step for rotations (rad).
    pub fd_q: f64,
    /// Stop when the cost decreases by less than γ (eq. 6.7).
    pub gamma: f64,
    /// Iteration cap of the gradient descent.
    pub max_descent_iters: usize,
    /// Require the CoM projection to lie inside the stone's own support polygon shrunk
    /// by this margin (m) (§6.3.2); negative disables.
    pub com_margin: f64,
    /// Beyond the dissertation: every local optimum is settled for this long with all
    /// stones mobile under gravity (s); 0 disables.
    pub verify_seconds: f64,
    /// Rejection threshold of the settling check (m): stack stones may move this much,
    /// the new stone 5×, and nothing more than a third of it after a restart at rest.
    pub verify_tol: f64,
    /// Reject a valid pose whose combined CoM (last stone + new stone) projects outside
    /// the last stone's support polygon S_j (Algorithm 1, line 6, which tests the new
    /// stone's CoM during the approach; here it is tested at rest, on the load S_j
    /// actually carries).
    pub check_last_support: bool,
    /// Speed cap of the stone during the valid pose search (m/s). With |f| = 100 N on a
    /// 0.2 kg stone the impact speed would be metres per second and the "contact pose"
    /// a deep, transient penetration; the cap keeps the approach quasi-static.
    pub max_search_speed: f64,
    /// Beyond Algorithm 1: after `min_contacts` contacts the search keeps stepping until
    /// the stone's fastest point moves slower than this (m/s) for `rest_steps` steps, so the
    /// contact pose is a resting pose under the attraction force, not the first touch.
    pub rest_speed: f64,
    /// Consecutive slow steps required (0 = stop at the first touch, as Algorithm 1).
    pub rest_steps: usize,
    /// rapier `length_unit` (m): scales its slop (5 mm × unit), prediction distance and
    /// sleep thresholds; 0.1 suits stones of 5–20 cm.
    pub length_unit: f64,
    /// rapier solver iterations (its default 4 is meant for games; stacks need more).
    pub solver_iterations: usize,
    /// Beyond the dissertation: restarts whose initial orientation puts one of the stone's
    /// `n_face_seeds` largest stable hull faces onto the stack's top face (random yaw), in
    /// addition to the `n_local` random ones.
    pub n_face_seeds: usize,
    /// Beyond the dissertation: weight of the look-ahead term `area_scale / A_top`, where
    /// A_top is the area of the new stone's most upward hull face (tilt ≤ `top_max_tilt`);
    /// used only while more stones remain to be stacked. 0 disables.
    pub w_top: f64,
    /// Largest tilt of a face from the vertical counted as a top face (rad).
    pub top_max_tilt: f64,
    /// Beyond the dissertation: perturbed re-placements of every verified local optimum
    /// (random translation `noise_translation`, rotation `noise_rotation` about a random
    /// axis, released 1 mm high) that must also stand — planning against the robot's
    /// placement error. 0 disables.
    pub noise_trials: usize,
    /// Translation of the perturbed re-placements (m).
    pub noise_translation: f64,
    /// Rotation of the perturbed re-placements (rad).
    pub noise_rotation: f64,
    /// Beyond the dissertation: analytic seats per stone (bottom face flat on a top face
    /// of the stack, CoM slid to the deepest point of the contact polygon, see
    /// [`seed`]), the best by look-ahead margin, each checked by Algorithm 1 and the
    /// settling tests without gradient descent. 0 disables.
    pub n_seat_seeds: usize,
    /// Height (m) above its exact seat from which a seat seed is released into Algorithm 1.
    pub seat_lift: f64,
    /// Yaw angles tried per seat.
    pub seat_yaws: usize,
    /// A top face of the stack counts only if no stack vertex rises more than this above
    /// its plane (m).
    pub top_clearance: f64,
    /// Beyond the dissertation: weight of the margin term
    /// `margin_ref / max(min(com_margin, ahead_margin), 0.1 mm)` of the cost, where
    /// `ahead_margin` is the best smallest margin of the levels still to come (see
    /// [`seed::bottleneck`]). 0 disables.
    pub w_margin: f64,
    /// Reference margin of the margin term (m).
    pub margin_ref: f64,
    /// Stones in the finished tower: the look-ahead covers
    /// `min(available − 1, tower_stones − placed − 1)` levels (0 = every available stone).
    pub tower_stones: usize,
    /// Session 5: build stone/stone and stone/ground manifolds from the largest 4-corner
    /// quad of each support face ([`contact::FaceQuadDispatcher`]) instead of parry's first
    /// four corners, which can span a sliver of a many-cornered face (a line contact under a
    /// flat seat). `false` = parry's default (for comparison).
    pub face_quads: bool,
    /// Session 5: natural frequency (Hz) of rapier's soft stone/stone contacts (stone/ground
    /// contacts get twice it, as rapier does); 30 = rapier's default. Used only when
    /// `contact_substep_matched` is false.
    pub contact_hz: f64,
    /// Session 6 (the declared rule, see README): keep rapier's default soft-contact regime
    /// per solver substep, i.e. f·h = 30 Hz · (1/60 s / 4) with the substep
    /// h = `dt / solver_iterations`, so erp and cfm equal rapier's defaults. `true` (default)
    /// uses [`TowerConfig::effective_contact_hz`] = 0.125 / h (240 Hz at dt = 1/240 s,
    /// 8 iterations); `false` uses `contact_hz`.
    pub contact_substep_matched: bool,
}

impl Default for TowerConfig {
    fn default() -> Self {
        Self {
            w1: 0.179,
            w2: 0.472,
            w3: 0.094,
            w4: 0.255,
            a_min: 1e-5,
            attraction_force: 100.0,
            e_kin_stable: 20.0,
            theta_init: std::f64::consts::FRAC_PI_4,
            n_local: 5,
            cost_steps: 10,
            area_scale: 1e-2,
            initial_offset: 0.005,
            max_search_steps: 600,
            dt: 1.0 / 240.0,
            friction: 0.5,
            contact_gap: 1e-3,
            min_contacts: 3,
            merge_tol: 2e-3,
            eps_r: 3e-3,
            eps_q: 0.04,
            z_const: 2e-3,
            fd_r: 2e-3,
            fd_q: 0.03,
            gamma: 1e-3,
            max_descent_iters: 6,
            com_margin: 0.0,
            verify_seconds: 1.0,
            verify_tol: 3e-3,
            check_last_support: true,
            max_search_speed: 0.05,
            rest_speed: 5e-3,
            rest_steps: 8,
            length_unit: 0.1,
            solver_iterations: 8,
            n_face_seeds: 3,
            w_top: 0.1,
            top_max_tilt: 20f64.to_radians(),
            noise_trials: 2,
            noise_translation: 2e-3,
            noise_rotation: 1f64.to_radians(),
            n_seat_seeds: 3,
            seat_lift: 1e-3,
            seat_yaws: 24,
            top_clearance: 1e-3,
            w_margin: 0.5,
            margin_ref: 0.01,
            tower_stones: 4,
            face_quads: true,
            contact_hz: 30.0,
            contact_substep_matched: true,
        }
    }
}

impl TowerConfig {
    /// rapier 0.36's default stone/stone contact frequency (Hz) times its default substep
    /// (1/60 s over 4 iterations): the dimensionless f·h the declared rule keeps.
    pub const RAPIER_CONTACT_HZ_TIMES_SUBSTEP: f64 = 30.0 / 240.0;

    /// Natural frequency (Hz) of the stone/stone contacts actually simulated (stone/ground
    /// gets twice it): `RAPIER_CONTACT_HZ_TIMES_SUBSTEP · solver_iterations / dt` when
    /// `contact_substep_matched`, else `contact_hz`.
    ///
    /// ```
    /// use drystone_planner::tower::TowerConfig;
    /// let cfg = TowerConfig::default();
    /// assert!((cfg.effective_contact_hz() - 240.0).abs() < 1e-9);
    /// let old = TowerConfig { contact_substep_matched: false, ..cfg };
    /// assert_eq!(old.effective_contact_hz(), 30.0);
    /// ```
    pub fn effective_contact_hz(&self) -> f64 {
        if self.contact_substep_matched {
            Self::RAPIER_CONTACT_HZ_TIMES_SUBSTEP * self.solver_iterations as f64 / self.dt
        } else {
            self.contact_hz
        }
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`PlannerError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = [
            ("a_min", self.a_min),
            ("attraction_force", self.attraction_force),
            ("e_kin_stable", self.e_kin_stable),
            ("theta_init", self.theta_init),
            ("area_scale", self.area_scale),
            ("dt", self.dt),
            ("friction", self.friction),
            ("merge_tol", self.merge_tol),
            ("eps_r", self.eps_r),
            ("eps_q", self.eps_q),
            ("fd_r", self.fd_r),
            ("fd_q", self.fd_q),
            ("max_search_speed", self.max_search_speed),
            ("rest_speed", self.rest_speed),
            ("length_unit", self.length_unit),
            ("margin_ref", self.margin_ref),
            ("contact_hz", self.contact_hz),
        ];
        crate::error::check_positive(&pos)?;
        let nonneg = [
            ("w1", self.w1),
            ("w2", self.w2),
            ("w3", self.w3),
            ("w4", self.w4),
            ("initial_offset", self.initial_offset),
            ("contact_gap", self.contact_gap),
            ("z_const", self.z_const),
            ("gamma", self.gamma),
            ("verify_seconds", self.verify_seconds),
            ("verify_tol", self.verify_tol),
            ("w_top", self.w_top),
            ("top_max_tilt", self.top_max_tilt),
            ("noise_translation", self.noise_translation),
            ("noise_rotation", self.noise_rotation),
            ("seat_lift", self.seat_lift),
            ("top_clearance", self.top_clearance),
            ("w_margin", self.w_margin),
        ];
        crate::error::check_non_negative(&nonneg)?;
        if self.n_local + self.n_face_seeds + self.n_seat_seeds == 0
            || self.cost_steps == 0
            || self.max_search_steps == 0
        {
            return Err(PlannerError::InvalidConfig {
                field: "n_local+n_face_seeds+n_seat_seeds/cost_steps/max_search_steps",
                value: format!(
                    "{}/{}/{}",
                    self.n_local + self.n_face_seeds + self.n_seat_seeds,
                    self.cost_steps,
                    self.max_search_steps
                ),
                reason: "must be >= 1",
            });
        }
        if self.seat_yaws == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "seat_yaws",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if self.solver_iterations == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "solver_iterations",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if self.min_contacts == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "min_contacts",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        Ok(())
    }
}

/// A stone of the inventory: mesh re-centred at its centre of mass, mass properties.
#[derive(Clone)]
pub struct TowerStone {
    /// Identifier (e.g. fixture id).
    pub id: String,
    /// Cleaned mesh in the centre-of-mass frame.
    pub mesh: StoneMesh,
    /// Mass properties (com = origin).
    pub mass: MassProperties,
    /// Planar faces of the collision shape (largest first), in the CoM frame: the convex
    /// hull with facets within 3° / 0.5 mm of a common plane snapped onto it.
    pub faces: Vec<HullFace>,
    /// Largest distance of a vertex from the CoM (m).
    pub reach: f64,
    phys: PhysStone,
}

impl std::fmt::Debug for TowerStone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TowerStone")
            .field("id", &self.id)
            .field("mass", &self.mass)
            .finish()
    }
}

impl TowerStone {
    /// Cleans the mesh, computes its mass properties at `density` and re-centres it at the
    /// centre of mass.
    ///
    /// # Errors
    /// Degenerate or open meshes, bad density.
    pub fn new(id: impl Into<String>, mesh: &StoneMesh, density: f64) -> Result<Self> {
        let id = id.into();
        let tag = |e: PlannerError| match e {
            PlannerError::InvalidMesh { reason, .. } => PlannerError::InvalidMesh {
                what: format!("stone {id}"),
                reason,
            },
            PlannerError::NotWatertight { open_edges, .. } => PlannerError::NotWatertight {
                what: format!("stone {id}"),
                open_edges,
            },
            other => other,
        };
        let clean = mesh.cleaned(1e-7).map_err(tag)?;
        let mp = clean.mass_properties(density).map_err(tag)?;
        let shift = Isometry3::translation(-mp.com.x, -mp.com.y, -mp.com.z);
        let centred = clean.transformed(&shift);
        let mass = MassProperties {
            com: Point3::origin(),
            ..mp
        };
        // physics shape: the convex hull with nearly coplanar facets snapped to planes
        let hull_pts: Vec<_> = planar_hull(&centred, PLANAR_ANGLE, PLANAR_OFFSET)
            .unwrap_or_else(|| centred.vertices.clone())
            .iter()
            .map(crate::convert::pt_to_glam)
            .collect();
        let (hv, ht) = rapier3d_f64::parry::transformation::convex_hull(&hull_pts);
        let shape_mesh =
            StoneMesh::new(hv.iter().map(|q| Point3::new(q.x, q.y, q.z)).collect(), ht)
                .map_err(tag)?;
        let phys = PhysStone::new(&shape_mesh, mass).map_err(tag)?;
        let faces = hull_faces(&shape_mesh, 0.5f64.to_radians(), 1e-5);
        let reach = centred
            .vertices
            .iter()
            .map(|v| v.coords.norm())
            .fold(0.0, f64::max);
        Ok(Self {
            id,
            mesh: centred,
            mass,
            faces,
            reach,
            phys,
        })
    }
}

impl TowerStone {
    /// The convex collision shape rapier simulates (CoM frame): the planarised hull.
    pub fn collision_shape(&self) -> &rapier3d_f64::prelude::SharedShape {
        &self.phys.shape
    }
}

/// A stone of the as-built tower.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedStone {
    /// Index into the inventory.
    pub stone: usize,
    /// Pose of the stone's centre-of-mass frame in the world.
    pub pose: Isometry3<f64>,
}

/// The as-built tower: ground plane height and placed stones (bottom first).
#[derive(Debug, Clone, PartialEq)]
pub struct TowerState {
    /// Height of the flat ground (m).
    pub ground_z: f64,
    /// Where the tower should stand on the ground (used for the first stone).
    pub base_point: Point3<f64>,
    /// Placed stones, bottom first.
    pub placed: Vec<PlacedStone>,
    /// Support polygon of the last placed stone S_j (None on the bare ground).
    pub last_support: Option<SupportPolygon>,
}

impl TowerState {
    /// An empty tower on flat ground at `ground_z`, based at `(x, y)`.
    pub fn new(ground_z: f64, x: f64, y: f64) -> Self {
        Self {
            ground_z,
            base_point: Point3::new(x, y, ground_z),
            placed: Vec::new(),
            last_support: None,
        }
    }
}

/// The terms of eq. 6.3 for one pose.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CostTerms {
    /// Support polygon area A_i (m²).
    pub area: f64,
    /// Kinetic energy after the cost steps (J), all mobile bodies.
    pub e_kin: f64,
    /// ‖r_c,ij‖ (m).
    pub com_distance: f64,
    /// |n_i · ν_i|.
    pub normal_alignment: f64,
    /// Distance of the CoM projection from the boundary of S_i (m, positive inside).
    pub com_margin: f64,
    /// Area of the new stone's top face A_top (m²; 0 if none within `top_max_tilt`).
    pub top_area: f64,
    /// Look-ahead: best smallest margin of the levels still to come on this pose's top
    /// face (m; `None` on the last level).
    pub ahead_margin: Option<f64>,
    /// Analytic margin of the seat this candidate was seeded from (m; `None` for random
    /// and face restarts).
    pub seat_margin: Option<f64>,
    /// Total cost f.
    pub cost: f64,
}

/// One evaluated pose.
#[derive(Debug, Clone, PartialEq)]
pub struct TowerCandidate {
    /// Inventory index.
    pub stone: usize,
    /// Pose of the stone (CoM frame) in the world: the contact pose.
    pub pose: Isometry3<f64>,
    /// Cost terms.
    pub terms: CostTerms,
    /// The stone's support polygon S_i.
    pub support: SupportPolygon,
}

/// Result of one search.
#[derive(Debug, Clone, PartialEq)]
pub struct TowerPlan {
    /// The best stone and pose, if any valid pose was found.
    pub best: Option<TowerCandidate>,
    /// The best candidate of every stone that had one, by increasing cost.
    pub per_stone: Vec<TowerCandidate>,
    /// Number of (valid pose search + cost) evaluations run.
    pub evaluations: usize,
    /// Why evaluations were rejected, counted over the whole search.
    pub rejections: RejectCounts,
    /// Analytic seats tried (see [`TowerConfig::n_seat_seeds`]).
    pub seats_tried: usize,
    /// Why seats were rejected (included in `rejections` too).
    pub seat_rejections: RejectCounts,
    /// Seats that survived every check.
    pub seats_accepted: usize,
}

/// Why evaluated poses were rejected (counts over one search).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RejectCounts {
    /// Valid pose search: fewer than `min_contacts` contacts within `max_search_steps`.
    pub no_contact: usize,
    /// Valid pose search: the CoM projection left S_j (Algorithm 1, line 6).
    pub left_support: usize,
    /// Valid pose search: kinetic energy above E_kin,stable at the contact pose.
    pub kinetic_energy: usize,
    /// Cost: support area below A_min (or no contacts during the cost steps).
    pub small_area: usize,
    /// Cost: the CoM projection is outside the stone's own support polygon S_i.
    pub com_outside: usize,
    /// Settling verification: the local optimum did not stay at rest.
    pub unsettled: usize,
    /// A perturbed re-placement of a verified optimum did not stand.
    pub noise_failed: usize,
}

impl RejectCounts {
    fn add(&mut self, o: &RejectCounts) {
        self.no_contact += o.no_contact;
        self.left_support += o.left_support;
        self.kinetic_energy += o.kinetic_energy;
        self.small_area += o.small_area;
        self.com_outside += o.com_outside;
        self.unsettled += o.unsettled;
        self.noise_failed += o.noise_failed;
    }
}

struct Scene<'a> {
    inv: &'a [TowerStone],
    state: &'a TowerState,
    cfg: &'a TowerConfig,
    thrust: Vector3<f64>,
    /// (area, normal, centroid) of the top stone's top face in the world, if any.
    top: Option<(f64, Vector3<f64>, Point3<f64>)>,
    /// More stones remain after this one: the look-ahead term applies.
    more_after: bool,
    /// Stones that may be used in this search.
    available: &'a [usize],
    /// Rest states of every inventory stone (empty for stones not available).
    rests: Vec<Vec<RestState>>,
    /// Levels the look-ahead covers after this one.
    depth: usize,
}

struct Sim {
    world: PhysicsWorld,
    stone_body: RigidBodyHandle,
    stone_coll: ColliderHandle,
    stack: Vec<(RigidBodyHandle, ColliderHandle)>,
    ground: ColliderHandle,
}

impl Scene<'_> {
    fn build(&self, stone: usize, pose: &Isometry3<f64>) -> Sim {
        let mut world = tower_world(self.cfg);
        let ground = add_ground(&mut world, self.state.ground_z, self.cfg.friction);
        let stack = self
            .state
            .placed
            .iter()
            .map(|p| {
                add_stone(
                    &mut world,
                    &self.inv[p.stone].phys,
                    &p.pose,
                    RigidBodyType::Fixed,
                    self.cfg.friction,
                )
            })
            .collect();
        let (stone_body, stone_coll) = add_stone(
            &mut world,
            &self.inv[stone].phys,
            pose,
            RigidBodyType::Dynamic,
            self.cfg.friction,
        );
        if let Some(b) = world.bodies.get_mut(stone_body) {
            b.set_gravity_scale(0.0, true);
        }
        Sim {
            world,
            stone_body,
            stone_coll,
            stack,
            ground,
        }
    }

    /// The collider the new stone should rest on: the top stone, or the ground.
    fn support_collider(&self, sim: &Sim) -> ColliderHandle {
        sim.stack.last().map(|s| s.1).unwrap_or(sim.ground)
    }

    fn contacts(&self, sim: &Sim) -> Vec<crate::physics::WorldContact> {
        let mut all =
            contacts_between(&sim.world, sim.ground, sim.stone_coll, self.cfg.contact_gap);
        for (_, c) in &sim.stack {
            all.extend(contacts_between(
                &sim.world,
                *c,
                sim.stone_coll,
                self.cfg.contact_gap,
            ));
        }
        all
    }

    fn com(&self, sim: &Sim) -> Point3<f64> {
        sim.world
            .bodies
            .get(sim.stone_body)
            .map(|b| Point3::from(crate::convert::vec_from_glam(b.translation())))
            .unwrap_or_else(Point3::origin)
    }

    /// Algorithm 1. Returns the simulation paused at the contact pose.
    fn valid_pose(
        &self,
        stone: usize,
        p_init: &Isometry3<f64>,
        rj: &mut RejectCounts,
    ) -> Option<Sim> {
        let mut sim = self.build(stone, p_init);
        let f = vec_to_glam(&(self.thrust * self.cfg.attraction_force));
        let mut touching = false;
        let mut at_rest = 0usize;
        let reach = self.inv[stone]
            .mesh
            .vertices
            .iter()
            .map(|v| v.coords.norm())
            .fold(0.0, f64::max);
        let mut contact_seen = false;
        for _ in 0..self.cfg.max_search_steps {
            if let Some(b) = sim.world.bodies.get_mut(sim.stone_body) {
                b.reset_forces(true);
                if contact_seen {
                    b.set_gravity_scale(1.0, true);
                } else {
                    b.add_force(f, true);
                }
            }
            sim.world.step();
            if let Some(b) = sim.world.bodies.get_mut(sim.stone_body) {
                let v = b.linvel();
                let speed = v.length();
                if speed > self.cfg.max_search_speed {
                    b.set_linvel(v * (self.cfg.max_search_speed / speed), true);
                }
            }
            let n = self.contacts(&sim).len();
            contact_seen |= n > 0;
            if n >= self.cfg.min_contacts {
                touching = true;
                let speed = sim
                    .world
                    .bodies
                    .get(sim.stone_body)
                    .map(|b| b.linvel().length() + b.angvel().length() * reach)
                    .unwrap_or(0.0);
                if speed < self.cfg.rest_speed {
                    at_rest += 1;
                } else {
                    at_rest = 0;
                }
                if at_rest >= self.cfg.rest_steps {
                    break;
                }
            } else {
                touching = false;
                at_rest = 0;
            }
        }
        if !touching {
            rj.no_contact += 1;
            return None;
        }
        // Algorithm 1, line 6, checked at rest (while settling the stone may briefly pass
        // outside S_j) and on the combined CoM of the last stone and the new one, which
        // is what S_j has to carry
        if let Some(sj) = self
            .state
            .last_support
            .as_ref()
            .filter(|_| self.cfg.check_last_support)
            && !sj.contains_projection(&self.carried_com(stone, &self.com(&sim)), &self.thrust, 0.0)
        {
            rj.left_support += 1;
            return None;
        }
        let e = sim.world.bodies.get(sim.stone_body)?.kinetic_energy();
        if e >= self.cfg.e_kin_stable {
            rj.kinetic_energy += 1;
        }
        (e < self.cfg.e_kin_stable).then_some(sim)
    }

    /// Algorithm 2 on a simulation paused at a contact pose.
    fn cost(&self, stone: usize, mut sim: Sim, rj: &mut RejectCounts) -> Option<TowerCandidate> {
        let contact_pose = iso_from_glam(sim.world.bodies.get(sim.stone_body)?.position());
        for (b, _) in &sim.stack {
            if let Some(body) = sim.world.bodies.get_mut(*b) {
                body.set_body_type(RigidBodyType::Dynamic, true);
            }
        }
        if let Some(b) = sim.world.bodies.get_mut(sim.stone_body) {
            b.reset_forces(true);
            b.set_gravity_scale(1.0, true);
        }
        let support_coll = self.support_collider(&sim);
        let mut pts = Vec::new();
        for _ in 0..self.cfg.cost_steps {
            sim.world.step();
            pts.extend(
                contacts_between(
                    &sim.world,
                    support_coll,
                    sim.stone_coll,
                    self.cfg.contact_gap,
                )
                .iter()
                .map(|c| c.point),
            );
        }
        let up = -self.thrust;
        let Some(s) = SupportPolygon::from_points(&pts, self.cfg.merge_tol, &up) else {
            rj.small_area += 1;
            return None;
        };
        if s.area < self.cfg.a_min {
            rj.small_area += 1;
            return None;
        }
        let e_kin: f64 = std::iter::once(sim.stone_body)
            .chain(sim.stack.iter().map(|s| s.0))
            .filter_map(|h| sim.world.bodies.get(h))
            .map(|b| b.kinetic_energy())
            .sum();
        let com = contact_pose.translation.vector;
        let com_margin = signed_margin(&s, &Point3::from(com), &self.thrust);
        if self.cfg.com_margin >= 0.0 && com_margin < self.cfg.com_margin {
            rj.com_outside += 1;
            return None;
        }
        let prev = self
            .state
            .placed
            .last()
            .map(|p| p.pose.translation.vector)
            .unwrap_or(self.state.base_point.coords);
        let com_distance = (com - prev).norm();
        let normal_alignment = s.normal.dot(&self.thrust).abs();
        let top_area = top_face(
            &self.inv[stone].faces,
            &contact_pose,
            &up,
            self.cfg.top_max_tilt,
        )
        .map(|t| t.0)
        .unwrap_or(0.0);
        let c = self.cfg;
        let mut cost = c.w1 * c.area_scale / s.area
            + c.w2 * e_kin
            + c.w3 * com_distance
            + c.w4 * (1.0 - normal_alignment);
        if self.more_after {
            cost += c.w_top * c.area_scale / top_area.max(c.area_scale * 1e-2);
        }
        let ahead_margin = self.ahead(stone, &contact_pose);
        let m_eff = ahead_margin.map_or(com_margin, |a| a.min(com_margin));
        cost += c.w_margin * c.margin_ref / m_eff.max(1e-4);
        Some(TowerCandidate {
            stone,
            pose: contact_pose,
            terms: CostTerms {
                area: s.area,
                e_kin,
                com_distance,
                normal_alignment,
                com_margin,
                top_area,
                ahead_margin,
                seat_margin: None,
                cost,
            },
            support: s,
        })
    }

    fn evaluate(
        &self,
        stone: usize,
        p_init: &Isometry3<f64>,
        rj: &mut RejectCounts,
    ) -> Option<TowerCandidate> {
        let sim = self.valid_pose(stone, p_init, rj)?;
        self.cost(stone, sim, rj)
    }

    /// Combined CoM of the last placed stone and `stone` with its CoM at `com` (just
    /// `com` on the bare ground).
    fn carried_com(&self, stone: usize, com: &Point3<f64>) -> Point3<f64> {
        match self.state.placed.last() {
            Some(p) => {
                let (m1, m2) = (self.inv[p.stone].mass.mass, self.inv[stone].mass.mass);
                Point3::from((p.pose.translation.vector * m1 + com.coords * m2) / (m1 + m2))
            }
            None => *com,
        }
    }

    /// Look-ahead margin of `stone` at `pose`: the best smallest margin of the next
    /// `depth` levels built from the other available stones on its top face.
    fn ahead(&self, stone: usize, pose: &Isometry3<f64>) -> Option<f64> {
        if self.depth == 0 {
            return None;
        }
        let up_local = pose.rotation.inverse() * (-self.thrust);
        let r = seed::top_radius(
            &self.inv[stone].faces,
            &up_local,
            self.cfg.top_max_tilt.cos(),
        );
        Some(self.lookahead(stone, r))
    }

    /// The bottleneck margin of the next `depth` levels built from the available stones
    /// other than `stone` on a top face of radius `top_radius`.
    fn lookahead(&self, stone: usize, top_radius: f64) -> f64 {
        let others: Vec<&[RestState]> = self
            .available
            .iter()
            .filter(|&&i| i != stone)
            .map(|&i| self.rests[i].as_slice())
            .collect();
        bottleneck(top_radius, &others, self.depth, self.cfg.noise_translation)
    }

    /// The analytic seats of `stone`: every bottom face with a CoM margin above
    /// `com_margin` on every top face of the stack (or on the ground), best first by
    /// the smaller of the seat margin and the look-ahead of that rest state.
    fn seats(&self, stone: usize, tops: &[WorldFace], loads: &[Load]) -> Vec<(f64, Seat)> {
        let min_margin = self.cfg.com_margin.max(0.0);
        let mut out = Vec::new();
        for rs in &self.rests[stone] {
            if rs.margin <= min_margin {
                continue;
            }
            let ahead = if self.depth == 0 {
                f64::INFINITY
            } else {
                self.lookahead(stone, rs.top_radius)
            };
            let ground = [None];
            let top_opts: Vec<Option<&WorldFace>> = if self.state.placed.is_empty() {
                ground.to_vec()
            } else {
                tops.iter().map(Some).collect()
            };
            for t in top_opts {
                if let Some(seat) = seat_on_face(
                    &self.inv[stone],
                    rs.face,
                    t,
                    &self.state.base_point,
                    loads,
                    self.cfg.seat_yaws,
                ) && seat.margin > min_margin
                {
                    out.push((seat.margin.min(ahead), seat));
                }
            }
        }
        out.sort_by(|a, b| b.0.total_cmp(&a.0));
        out
    }

    /// A seat seed: Algorithm 1 from just above the seat, the cost, and the settling
    /// checks (no gradient descent: the seat is already the geometric optimum).
    fn seat_search(
        &self,
        stone: usize,
        seat: &Seat,
        evals: &mut usize,
        rj: &mut RejectCounts,
        rng: &mut ChaCha8Rng,
    ) -> Option<TowerCandidate> {
        let lift = Translation3::from(-self.thrust * self.cfg.seat_lift);
        let p = Isometry3::from_parts(lift, UnitQuaternion::identity()) * seat.pose;
        *evals += 1;
        let mut c = self.evaluate(stone, &p, rj)?;
        c.terms.seat_margin = Some(seat.margin);
        self.verify(c, rj, rng)
    }

    /// Frame T_i: origin at r_s,j, z along −thrust.
    fn thrust_frame(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::rotation_between(&Vector3::z(), &(-self.thrust))
            .unwrap_or_else(UnitQuaternion::identity)
    }

    /// The upward normal of the surface the next stone goes on: the top face of the top
    /// stone if it has one, else −thrust.
    fn seat_normal(&self) -> Vector3<f64> {
        self.top.map(|t| t.1).unwrap_or(-self.thrust)
    }

    /// Initial orientation of restart `r`: the first `n_local` are random rotations
    /// within θ_init of the detected orientation (§6.3.1); the next `n_face_seeds` put the
    /// r-th largest stable hull face onto the seat with a random yaw. `None` if the stone
    /// has fewer stable faces.
    fn initial_orientation(
        &self,
        stone: usize,
        r: usize,
        current: &UnitQuaternion<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Option<UnitQuaternion<f64>> {
        if r < self.cfg.n_local {
            return Some(random_rotation(rng, self.cfg.theta_init) * current);
        }
        let k = r - self.cfg.n_local;
        let face = self.inv[stone]
            .faces
            .iter()
            .filter(|f| f.com_margin > self.cfg.com_margin.max(0.0))
            .nth(k)?;
        let seat = self.seat_normal();
        let down = UnitQuaternion::rotation_between(&face.normal, &(-seat))
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
        let yaw =
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(seat), rng.random_range(-PI..PI));
        Some(yaw * down)
    }

    /// Initial pose: orientation `q`, CoM on the line r_s,j + t n_j, lifted so that the
    /// stone clears the stack top by `initial_offset`.
    fn initial_pose(
        &self,
        stone: usize,
        q: UnitQuaternion<f64>,
        on_top_face: bool,
    ) -> Isometry3<f64> {
        let (mut rs, n) = match &self.state.last_support {
            Some(s) => (s.centroid, s.normal),
            None => (self.state.base_point, Vector3::z()),
        };
        // face seeds aim at the top face's centroid (beyond the dissertation)
        if let (true, Some((_, _, c))) = (on_top_face, self.top) {
            rs = c;
        }
        let up = -self.thrust;
        // highest point of the stack along `up`
        let mut top = self.state.base_point.coords.dot(&up);
        for p in &self.state.placed {
            for v in &self.inv[p.stone].mesh.vertices {
                top = top.max((p.pose * v).coords.dot(&up));
            }
        }
        // lowest point of the rotated stone along `up`, relative to its CoM
        let low = self.inv[stone]
            .mesh
            .vertices
            .iter()
            .map(|v| (q * v).coords.dot(&up))
            .fold(f64::INFINITY, f64::min);
        let t = (top + self.cfg.initial_offset - low - rs.coords.dot(&up)) / n.dot(&up).max(0.2);
        Isometry3::from_parts(Translation3::from(rs.coords + n * t.max(0.0)), q)
    }

    /// One local optimisation (gradient descent, eqs. 6.4–6.8) from initial orientation
    /// `q0`, then the settling and perturbation checks.
    fn local_search(
        &self,
        stone: usize,
        q0: UnitQuaternion<f64>,
        on_top_face: bool,
        evals: &mut usize,
        rj: &mut RejectCounts,
        rng: &mut ChaCha8Rng,
    ) -> Option<TowerCandidate> {
        let p_init = self.initial_pose(stone, q0, on_top_face);
        *evals += 1;
        let mut cur = self.evaluate(stone, &p_init, rj)?;
        let ti = self.thrust_frame();
        let up = -self.thrust;
        for _ in 0..self.cfg.max_descent_iters {
            let base = cur.pose;
            let lift = Translation3::from(up * self.cfg.z_const);
            let f0 = cur.terms.cost;
            let mut probe = |d: Isometry3<f64>| -> f64 {
                *evals += 1;
                let p = Isometry3::from_parts(lift, UnitQuaternion::identity()) * d * base;
                self.evaluate(stone, &p, rj)
                    .map(|c| c.terms.cost)
                    .unwrap_or(f0 + 1.0)
            };
            // finite differences in the thrust frame
            let dx = ti * Vector3::x() * self.cfg.fd_r;
            let dy = ti * Vector3::y() * self.cfg.fd_r;
            let gx = (probe(Isometry3::translation(dx.x, dx.y, dx.z)) - f0) / self.cfg.fd_r;
            let gy = (probe(Isometry3::translation(dy.x, dy.y, dy.z)) - f0) / self.cfg.fd_r;
            let com = Point3::from(base.translation.vector);
            let rot_about_com = |axis: Vector3<f64>, ang: f64| {
                let r = UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), ang);
                Isometry3::from_parts(Translation3::from(com.coords), r)
                    * Isometry3::translation(-com.x, -com.y, -com.z)
            };
            let mut gq = Vector3::zeros();
            for k in 0..3 {
                let axis = ti * Vector3::ith(k, 1.0);
                gq[k] = (probe(rot_about_com(axis, self.cfg.fd_q)) - f0) / self.cfg.fd_q;
            }
            let dr_xy = ti * Vector3::new(-gx, -gy, 0.0);
            let dr = match dr_xy.try_normalize(1e-12) {
                Some(u) => u * self.cfg.eps_r,
                None => Vector3::zeros(),
            };
            let axis = ti * (-gq);
            let step_rot = if axis.norm() > 1e-12 {
                rot_about_com(axis, self.cfg.eps_q)
            } else {
                Isometry3::identity()
            };
            let p_next = Isometry3::from_parts(lift, UnitQuaternion::identity())
                * Isometry3::translation(dr.x, dr.y, dr.z)
                * step_rot
                * base;
            *evals += 1;
            match self.evaluate(stone, &p_next, rj) {
                Some(next) if f0 - next.terms.cost >= self.cfg.gamma => cur = next,
                Some(next) => {
                    if next.terms.cost < f0 {
                        cur = next;
                    }
                    break;
                }
                None => break,
            }
        }
        self.verify(cur, rj, rng)
    }

    /// Beyond the dissertation: settles the candidate with every stone dynamic; rejects it
    /// if a stack stone moves more than `verify_tol`, the new stone more than 5 ×
    /// `verify_tol`, or anything still moves faster than `rest_speed` at the end; then
    /// re-places it `noise_trials` times with placement noise, each of which must pass the
    /// same test. Returns the candidate at its settled pose.
    fn verify(
        &self,
        mut cand: TowerCandidate,
        rj: &mut RejectCounts,
        rng: &mut ChaCha8Rng,
    ) -> Option<TowerCandidate> {
        if self.cfg.verify_seconds <= 0.0 {
            return Some(cand);
        }
        let mut placed = self.state.placed.clone();
        placed.push(PlacedStone {
            stone: cand.stone,
            pose: cand.pose,
        });
        let ground = self.state.ground_z;
        let secs = self.cfg.verify_seconds;
        let tol = self.cfg.verify_tol;
        let ok = |from: &[PlacedStone], to: &[Isometry3<f64>], speed: f64| {
            let n = from.len();
            let d = |i: usize| (from[i].pose.translation.vector - to[i].translation.vector).norm();
            (0..n - 1).all(|i| d(i) <= tol) && d(n - 1) <= 5.0 * tol && speed <= self.cfg.rest_speed
        };
        let (end, speed) = settle(self.inv, ground, &placed, secs, self.cfg);
        if !ok(&placed, &end, speed) {
            rj.unsettled += 1;
            return None;
        }
        let rest: Vec<PlacedStone> = placed
            .iter()
            .zip(&end)
            .map(|(p, e)| PlacedStone {
                stone: p.stone,
                pose: *e,
            })
            .collect();
        for _ in 0..self.cfg.noise_trials {
            let mut trial = rest.clone();
            let last = trial.len() - 1;
            trial[last].pose = perturb_pose(
                &trial[last].pose,
                self.cfg.noise_translation,
                self.cfg.noise_rotation,
                1e-3,
                rng,
            );
            let (e2, v2) = settle(self.inv, ground, &trial, secs, self.cfg);
            if !ok(&trial, &e2, v2) {
                rj.noise_failed += 1;
                return None;
            }
        }
        cand.pose = *end.last()?;
        Some(cand)
    }
}

/// A rapier world with the tower's integration parameters.
fn tower_world(cfg: &TowerConfig) -> PhysicsWorld {
    let mut w = new_world(cfg.dt);
    w.integration_parameters.length_unit = cfg.length_unit;
    w.integration_parameters.num_solver_iterations = cfg.solver_iterations;
    let hz = cfg.effective_contact_hz();
    w.integration_parameters.contact_softness.natural_frequency = hz;
    w.integration_parameters
        .static_contact_softness
        .natural_frequency = 2.0 * hz;
    if cfg.face_quads {
        w.narrow_phase =
            rapier3d_f64::prelude::NarrowPhase::with_query_dispatcher(contact::tower_dispatcher());
    }
    w
}

/// Random rotation about a uniformly random axis by an angle uniform in [−θ, θ].
pub fn random_rotation(rng: &mut ChaCha8Rng, theta: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&random_axis(rng), rng.random_range(-theta..=theta))
}

fn random_axis(rng: &mut ChaCha8Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return Unit::new_unchecked(v / n);
        }
    }
}

/// The placement-noise model: `pose` shifted by `translation` (m) in a uniformly random
/// direction, rotated by `rotation` (rad) about a uniformly random axis through the CoM,
/// and lifted by `lift` (m) along +z (a release just above the target).
pub fn perturb_pose(
    pose: &Isometry3<f64>,
    translation: f64,
    rotation: f64,
    lift: f64,
    rng: &mut ChaCha8Rng,
) -> Isometry3<f64> {
    let dir = random_axis(rng).into_inner();
    let axis = random_axis(rng);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + dir * translation + Vector3::z() * lift),
        UnitQuaternion::from_axis_angle(&axis, rotation) * pose.rotation,
    )
}

/// Searches the best next stone and pose on top of `state` (§6.3).
///
/// `available` lists inventory indices that may be used; `current` gives each inventory
/// stone's detected orientation (world frame), around which the initial orientations are
/// randomised. Every stone gets `n_local` random restarts plus `n_face_seeds` face-down
/// restarts, run in parallel (rayon). Deterministic for a given `seed`, independent of
/// the thread count.
///
/// # Errors
/// Invalid config, empty `available`, out-of-range indices, `current` of the wrong length.
pub fn search_tower_pose(
    inventory: &[TowerStone],
    available: &[usize],
    current: &[UnitQuaternion<f64>],
    state: &TowerState,
    cfg: &TowerConfig,
    seed: u64,
) -> Result<TowerPlan> {
    cfg.validate()?;
    if available.is_empty() {
        return Err(PlannerError::EmptyInventory);
    }
    if current.len() != inventory.len() {
        return Err(PlannerError::InvalidInput {
            what: "current orientations".into(),
            reason: format!("{} given for {} stones", current.len(), inventory.len()),
        });
    }
    if let Some(&i) = available
        .iter()
        .chain(state.placed.iter().map(|p| &p.stone))
        .find(|&&i| i >= inventory.len())
    {
        return Err(PlannerError::InvalidInput {
            what: "stone index".into(),
            reason: format!("{i} >= inventory size {}", inventory.len()),
        });
    }
    if let Some(p) = state
        .placed
        .iter()
        .find(|p| !p.pose.to_homogeneous().iter().all(|x| x.is_finite()))
    {
        return Err(PlannerError::InvalidInput {
            what: format!("pose of placed stone {}", p.stone),
            reason: "non-finite".into(),
        });
    }
    let up = Vector3::z();
    let top = state
        .placed
        .last()
        .and_then(|p| top_face(&inventory[p.stone].faces, &p.pose, &up, cfg.top_max_tilt));
    let placed_n = state.placed.len();
    let mut depth = available.len() - 1;
    if cfg.tower_stones > 0 {
        depth = depth.min(cfg.tower_stones.saturating_sub(placed_n + 1));
    }
    let mut rests = vec![Vec::new(); inventory.len()];
    for &i in available {
        rests[i] = rest_states(&inventory[i], cfg.top_max_tilt);
    }
    let scene = Scene {
        inv: inventory,
        state,
        cfg,
        thrust: -up,
        top,
        more_after: available.len() > 1,
        available,
        rests,
        depth,
    };
    let tops = seed::stack_top_faces(
        inventory,
        &state.placed,
        &up,
        cfg.top_max_tilt,
        cfg.top_clearance,
    );
    let loads = stack_loads(inventory, state, cfg);
    let per = cfg.n_local + cfg.n_face_seeds;
    let mut tasks: Vec<(usize, usize, Option<Seat>)> = Vec::new();
    for &s in available {
        tasks.extend((0..per).map(|r| (s, r, None)));
        if cfg.n_seat_seeds > 0 {
            let seats = scene.seats(s, &tops, &loads);
            tasks.extend(
                seats
                    .into_iter()
                    .take(cfg.n_seat_seeds)
                    .enumerate()
                    .map(|(k, (_, seat))| (s, per + k, Some(seat))),
            );
        }
    }
    let results: Vec<(Option<TowerCandidate>, usize, RejectCounts)> = tasks
        .par_iter()
        .map(|(s, r, seat)| {
            let (s, r) = (*s, *r);
            let mut rng = ChaCha8Rng::seed_from_u64(
                seed ^ (s as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((r as u64) << 48),
            );
            let mut evals = 0;
            let mut rj = RejectCounts::default();
            let c = match seat {
                Some(seat) => scene.seat_search(s, seat, &mut evals, &mut rj, &mut rng),
                None => scene
                    .initial_orientation(s, r, &current[s], &mut rng)
                    .and_then(|q0| {
                        let face_seed = r >= cfg.n_local;
                        scene.local_search(s, q0, face_seed, &mut evals, &mut rj, &mut rng)
                    }),
            };
            (c, evals, rj)
        })
        .collect();
    let evaluations = results.iter().map(|r| r.1).sum();
    let (mut seats_tried, mut seats_accepted) = (0, 0);
    let mut seat_rejections = RejectCounts::default();
    for (r, t) in results.iter().zip(&tasks) {
        if t.2.is_some() {
            seats_tried += 1;
            seats_accepted += usize::from(r.0.is_some());
            seat_rejections.add(&r.2);
        }
    }
    let mut rejections = RejectCounts::default();
    for r in &results {
        rejections.add(&r.2);
    }
    let mut per_stone: Vec<TowerCandidate> = Vec::new();
    for c in results.into_iter().filter_map(|r| r.0) {
        match per_stone.iter_mut().find(|p| p.stone == c.stone) {
            Some(p) if c.terms.cost < p.terms.cost => *p = c,
            Some(_) => {}
            None => per_stone.push(c),
        }
    }
    per_stone.sort_by(|a, b| {
        a.terms
            .cost
            .total_cmp(&b.terms.cost)
            .then(a.stone.cmp(&b.stone))
    });
    Ok(TowerPlan {
        best: per_stone.first().cloned(),
        per_stone,
        evaluations,
        rejections,
        seats_tried,
        seat_rejections,
        seats_accepted,
    })
}

/// The load of every placed level: its support polygon on the stone below (or the
/// ground, from the contacts of the resting configuration, see [`top_support`]) and the
/// mass and first moment of the stones from it up. Levels without a support polygon are
/// left out.
pub fn stack_loads(inventory: &[TowerStone], state: &TowerState, cfg: &TowerConfig) -> Vec<Load> {
    let n = state.placed.len();
    (0..n)
        .filter_map(|j| {
            let support = top_support(inventory, state.ground_z, &state.placed[..=j], cfg)?;
            if support.area <= 0.0 {
                return None;
            }
            let (mass, moment) =
                state.placed[j..]
                    .iter()
                    .fold((0.0, Vector3::zeros()), |(m, mo), p| {
                        let w = inventory[p.stone].mass.mass;
                        (m + w, mo + p.pose.translation.vector * w)
                    });
            Some(Load {
                support,
                mass,
                moment,
            })
        })
        .collect()
}

/// Simulates `placed` with every stone dynamic under gravity (sleeping disabled) for
/// `seconds`; returns the final poses and the largest speed of any stone's fastest point
/// (|v| + |ω|·r_max, m/s) at the end.
fn settle(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    seconds: f64,
    cfg: &TowerConfig,
) -> (Vec<Isometry3<f64>>, f64) {
    let (poses, v, _) = settle_traced(inventory, ground_z, placed, seconds, cfg, None, 0);
    (poses, v)
}

/// One sample of [`settle_trace`]: per stone (order of `placed`), the speed of its fastest
/// point (m/s, linear speed + angular speed × reach), its CoM displacement (m) and rotation
/// (rad) from the start pose.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SettleSample {
    /// Simulated time (s).
    pub t: f64,
    /// Fastest-point speed per stone (m/s).
    pub speeds: Vec<f64>,
    /// CoM displacement per stone from its start pose (m).
    pub displacements: Vec<f64>,
    /// Rotation per stone from its start pose (rad).
    pub rotations: Vec<f64>,
}

/// The same simulation as [`simulate_tower`] / [`tower_stands`] (every stone dynamic, no
/// sleeping), sampled every `sample_every` steps: what the stones do over time, e.g. to tell
/// slow creep (displacement growing steadily) from a rattle (speed without displacement).
///
/// ```
/// use drystone_planner::tower::{settle_trace, PlacedStone, TowerConfig, TowerStone};
/// use drystone_planner::mesh::StoneMesh;
/// use nalgebra::{Isometry3, Vector3};
/// let mesh = StoneMesh::cuboid(Vector3::new(0.1, 0.1, 0.1));
/// let cube = TowerStone::new("cube", &mesh, 2700.0).unwrap();
/// let placed = [PlacedStone { stone: 0, pose: Isometry3::translation(0.0, 0.0, 0.051) }];
/// let trace = settle_trace(&[cube], 0.0, &placed, 0.5, 12, &TowerConfig::default());
/// assert_eq!(trace.len(), 10);
/// let last = trace.last().unwrap();
/// assert!(last.displacements[0] < 3e-3 && last.speeds[0] < 5e-3);
/// ```
pub fn settle_trace(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    seconds: f64,
    sample_every: usize,
    cfg: &TowerConfig,
) -> Vec<SettleSample> {
    let mut out = Vec::new();
    settle_traced(
        inventory,
        ground_z,
        placed,
        seconds,
        cfg,
        Some((sample_every, &mut out)),
        0,
    );
    out
}

fn settle_traced(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    seconds: f64,
    cfg: &TowerConfig,
    mut trace: Option<(usize, &mut Vec<SettleSample>)>,
    window_steps: usize,
) -> (Vec<Isometry3<f64>>, f64, f64) {
    let mut world = tower_world(cfg);
    add_ground(&mut world, ground_z, cfg.friction);
    let handles: Vec<RigidBodyHandle> = placed
        .iter()
        .map(|p| {
            let h = add_stone(
                &mut world,
                &inventory[p.stone].phys,
                &p.pose,
                RigidBodyType::Dynamic,
                cfg.friction,
            )
            .0;
            if let Some(b) = world.bodies.get_mut(h) {
                *b.activation_mut() = RigidBodyActivation::cannot_sleep();
            }
            h
        })
        .collect();
    let steps = (seconds / cfg.dt).ceil() as usize;
    let window_start = steps.saturating_sub(window_steps);
    let mut window_poses: Vec<Isometry3<f64>> = placed.iter().map(|p| p.pose).collect();
    for step in 0..steps {
        if window_steps > 0 && step == window_start {
            for (wp, h) in window_poses.iter_mut().zip(&handles) {
                if let Some(b) = world.bodies.get(*h) {
                    *wp = iso_from_glam(b.position());
                }
            }
        }
        world.step();
        if let Some((every, out)) = trace.as_mut()
            && *every > 0
            && (step + 1) % *every == 0
        {
            let mut smp = SettleSample {
                t: (step + 1) as f64 * cfg.dt,
                speeds: Vec::with_capacity(handles.len()),
                displacements: Vec::with_capacity(handles.len()),
                rotations: Vec::with_capacity(handles.len()),
            };
            for (h, p) in handles.iter().zip(placed) {
                if let Some(b) = world.bodies.get(*h) {
                    let reach = inventory[p.stone].reach;
                    let pose = iso_from_glam(b.position());
                    smp.speeds
                        .push(b.linvel().length() + b.angvel().length() * reach);
                    smp.displacements
                        .push((pose.translation.vector - p.pose.translation.vector).norm());
                    smp.rotations.push(pose.rotation.angle_to(&p.pose.rotation));
                }
            }
            out.push(smp);
        }
    }
    let mut vmax: f64 = 0.0;
    let poses: Vec<Isometry3<f64>> = handles
        .iter()
        .zip(placed)
        .map(|(h, p)| match world.bodies.get(*h) {
            Some(b) => {
                let reach = inventory[p.stone].reach;
                vmax = vmax.max(b.linvel().length() + b.angvel().length() * reach);
                iso_from_glam(b.position())
            }
            None => p.pose,
        })
        .collect();
    // fastest-point motion over the window: CoM displacement + rotation × reach
    let window_move = poses
        .iter()
        .zip(&window_poses)
        .zip(placed)
        .map(|((e, w), p)| {
            (e.translation.vector - w.translation.vector).norm()
                + e.rotation.angle_to(&w.rotation) * inventory[p.stone].reach
        })
        .fold(0.0, f64::max);
    (poses, vmax, window_move)
}

/// Simulates the tower with every stone dynamic under gravity for `seconds` and returns
/// the final poses (same order as `placed`). Used to settle a placement and to test
/// whether the tower stands. Sleeping is disabled, so slow creep is not frozen.
pub fn simulate_tower(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    seconds: f64,
    cfg: &TowerConfig,
) -> Vec<Isometry3<f64>> {
    settle(inventory, ground_z, placed, seconds, cfg).0
}

/// When a (partial) tower "stands": the thresholds of [`tower_stands`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandCriterion {
    /// Simulated time (s), every stone dynamic, no sleeping.
    pub seconds: f64,
    /// Largest CoM displacement of any stone from its start pose (m).
    pub max_displacement: f64,
    /// Largest rotation of any stone from its start pose (rad).
    pub max_rotation: f64,
    /// Largest speed of any stone's fastest point at the end (m/s): it must be at rest.
    /// Used when `rest_window` is 0 (rapier's instantaneous velocity).
    pub max_final_speed: f64,
    /// Session 6 (fix 1, see README): when > 0, "at rest" is judged from the motion over
    /// the final `rest_window` seconds instead of the solver's end velocity, which on a
    /// resting stack can be a constant residual of several mm/s with no motion at all.
    pub rest_window: f64,
    /// Largest mean speed (m/s) of any stone's fastest point over the final
    /// `rest_window`: its CoM displacement plus rotation × reach, divided by the window.
    pub max_window_speed: f64,
}

impl Default for StandCriterion {
    /// 3 s; 10 mm, 5°: a hand-sized stone that slid or rocked further than this did not
    /// stand; at rest = its fastest point moved ≤ 0.5 mm over the last 1 s (session 6;
    /// `rest_window: 0.0` restores the old test, rapier's end velocity ≤ 5 mm/s).
    fn default() -> Self {
        Self {
            seconds: 3.0,
            max_displacement: 0.01,
            max_rotation: 5f64.to_radians(),
            max_final_speed: 5e-3,
            rest_window: 1.0,
            max_window_speed: 5e-4,
        }
    }
}

/// Outcome of [`tower_stands`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StandReport {
    /// All thresholds met.
    pub stands: bool,
    /// Largest CoM displacement (m).
    pub max_displacement: f64,
    /// Largest rotation (rad).
    pub max_rotation: f64,
    /// Largest final speed (m/s).
    pub final_speed: f64,
    /// Largest mean fastest-point speed over the final `rest_window` (m/s; 0 when the
    /// window is 0).
    pub window_speed: f64,
    /// Settled poses, same order as the input.
    #[serde(skip)]
    pub poses: Vec<Isometry3<f64>>,
}

/// Whether the stones `placed` stand: simulated with every stone dynamic for
/// `crit.seconds`, no stone may move or turn more than the thresholds from its start pose
/// and all must be at rest at the end (see [`StandCriterion::rest_window`]).
pub fn tower_stands(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    cfg: &TowerConfig,
    crit: &StandCriterion,
) -> StandReport {
    let window_steps = if crit.rest_window > 0.0 {
        ((crit.rest_window / cfg.dt).round() as usize).max(1)
    } else {
        0
    };
    let (poses, final_speed, window_move) = settle_traced(
        inventory,
        ground_z,
        placed,
        crit.seconds,
        cfg,
        None,
        window_steps,
    );
    let window_speed = if window_steps > 0 {
        window_move / (window_steps as f64 * cfg.dt)
    } else {
        0.0
    };
    let at_rest = if window_steps > 0 {
        window_speed <= crit.max_window_speed
    } else {
        final_speed <= crit.max_final_speed
    };
    let mut max_displacement: f64 = 0.0;
    let mut max_rotation: f64 = 0.0;
    for (p, e) in placed.iter().zip(&poses) {
        max_displacement =
            max_displacement.max((p.pose.translation.vector - e.translation.vector).norm());
        max_rotation = max_rotation.max(p.pose.rotation.angle_to(&e.rotation));
    }
    StandReport {
        stands: max_displacement <= crit.max_displacement
            && max_rotation <= crit.max_rotation
            && at_rest,
        max_displacement,
        max_rotation,
        final_speed,
        window_speed,
        poses,
    }
}

/// The support polygon of the top stone of `placed` on the stone below (or the ground),
/// from the contacts of the resting configuration.
pub fn top_support(
    inventory: &[TowerStone],
    ground_z: f64,
    placed: &[PlacedStone],
    cfg: &TowerConfig,
) -> Option<SupportPolygon> {
    let (top, rest) = placed.split_last()?;
    let mut world = tower_world(cfg);
    let ground = add_ground(&mut world, ground_z, cfg.friction);
    let below = rest
        .last()
        .map(|p| {
            add_stone(
                &mut world,
                &inventory[p.stone].phys,
                &p.pose,
                RigidBodyType::Dynamic,
                cfg.friction,
            )
            .1
        })
        .unwrap_or(ground);
    let (_, c) = add_stone(
        &mut world,
        &inventory[top.stone].phys,
        &top.pose,
        RigidBodyType::Dynamic,
        cfg.friction,
    );
    world.detect_collisions(&(), &());
    let pts: Vec<Point3<f64>> = contacts_between(&world, below, c, 2.0 * cfg.contact_gap)
        .iter()
        .map(|c| c.point)
        .collect();
    SupportPolygon::from_points(&pts, cfg.merge_tol, &Vector3::z())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxes() -> Vec<TowerStone> {
        [
            Vector3::new(0.12, 0.10, 0.05),
            Vector3::new(0.10, 0.08, 0.06),
        ]
        .iter()
        .enumerate()
        .map(|(i, e)| TowerStone::new(format!("box{i}"), &StoneMesh::cuboid(*e), 2700.0).unwrap())
        .collect()
    }

    #[test]
    fn box_on_ground_then_box_on_box() {
        let inv = boxes();
        let cfg = TowerConfig {
            n_local: 2,
            max_descent_iters: 2,
            ..TowerConfig::default()
        };
        let cur = vec![UnitQuaternion::identity(); inv.len()];
        let mut state = TowerState::new(0.0, 0.0, 0.0);
        let plan = search_tower_pose(&inv, &[0], &cur, &state, &cfg, 7).unwrap();
        let best = plan.best.expect("a pose on flat ground");
        // a box lands on a face: support area is one of its face areas (≥ smallest face)
        let faces = [0.12 * 0.10, 0.12 * 0.05, 0.10 * 0.05];
        assert!(
            faces.iter().any(|a| (best.terms.area - a).abs() / a < 0.1),
            "area {}",
            best.terms.area
        );
        assert!(best.terms.normal_alignment > 0.99);
        state.placed.push(PlacedStone {
            stone: 0,
            pose: best.pose,
        });
        let settled = simulate_tower(&inv, 0.0, &state.placed, 0.5, &cfg);
        assert!((settled[0].translation.vector - best.pose.translation.vector).norm() < 5e-3);
        state.placed[0].pose = settled[0];
        state.last_support = top_support(&inv, 0.0, &state.placed, &cfg);
        assert!(state.last_support.as_ref().is_some_and(|s| s.area > 1e-3));
        let plan2 = search_tower_pose(&inv, &[1], &cur, &state, &cfg, 8).unwrap();
        let b2 = plan2.best.expect("a pose on the first box");
        assert!(b2.pose.translation.z > best.pose.translation.z);
        assert!(b2.terms.area > 1e-3);
    }

    #[test]
    fn bad_inputs() {
        let inv = boxes();
        let cur = vec![UnitQuaternion::identity(); inv.len()];
        let st = TowerState::new(0.0, 0.0, 0.0);
        let cfg = TowerConfig::default();
        assert!(matches!(
            search_tower_pose(&inv, &[], &cur, &st, &cfg, 0),
            Err(PlannerError::EmptyInventory)
        ));
        assert!(search_tower_pose(&inv, &[5], &cur, &st, &cfg, 0).is_err());
        assert!(search_tower_pose(&inv, &[0], &cur[..1], &st, &cfg, 0).is_err());
        let bad = TowerConfig { dt: 0.0, ..cfg };
        assert!(search_tower_pose(&inv, &[0], &cur, &st, &bad, 0).is_err());
    }
}
