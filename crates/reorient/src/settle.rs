//! Dropping an object onto the ground in rapier and stepping until it has settled.

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rapier3d_f64::prelude::{
    ColliderBuilder, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle, SharedShape,
};

use crate::bed::SolidGround;
use crate::convert::{g2iso, g2v, iso2g, p2g, v2g};
use crate::error::ReorientError;
use crate::geometry::Obstacles;
use crate::model::{Ground, ObjectModel};

/// Parameters of one settling simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleConfig {
    /// Integration time step (s).
    pub dt: f64,
    /// Simulated time limit (s).
    pub max_time: f64,
    /// Time the object must stay below all thresholds to count as settled (s).
    pub hold_time: f64,
    /// Linear speed threshold of the centre of mass (m/s).
    pub lin_vel_threshold: f64,
    /// Angular speed threshold (rad/s).
    pub ang_vel_threshold: f64,
    /// Kinetic energy threshold per kg of object mass (J/kg).
    pub energy_threshold_per_kg: f64,
    /// Coulomb friction coefficient used for object and ground.
    pub friction: f64,
    /// Distance from the ground within which a vertex counts as touching (m).
    pub support_tolerance: f64,
    /// Angular velocity damping of the object (1/s); a stand-in for the rolling resistance
    /// of real ground, which rapier does not model (rounded stones would rock for long).
    pub angular_damping: f64,
    /// Natural frequency of the contact with the fixed ground (Hz; rapier's default is 60).
    /// Softer contacts rock less on the many nearly coplanar facets of a boulder's hull.
    pub ground_contact_frequency: f64,
    /// Window over which the pose is compared to detect solver jitter at rest (s).
    pub rest_window: f64,
    /// Largest orientation change over `rest_window` that counts as resting (rad).
    pub rest_angle: f64,
    /// Largest centre-of-mass displacement over `rest_window` that counts as resting (m).
    pub rest_distance: f64,
    /// Largest number of quenches (velocities zeroed after a resting window); 0 disables.
    pub max_quenches: usize,
}

impl Default for SettleConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 60.0,
            max_time: 8.0,
            hold_time: 0.4,
            lin_vel_threshold: 1e-2,
            ang_vel_threshold: 2e-2,
            energy_threshold_per_kg: 1e-4,
            friction: 0.8,
            support_tolerance: 0.01,
            angular_damping: 5.0,
            ground_contact_frequency: 15.0,
            rest_window: 1.0,
            rest_angle: 0.035,
            rest_distance: 0.02,
            max_quenches: 3,
        }
    }
}

impl SettleConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        let pos = crate::error::check_positive;
        pos("dt", self.dt)?;
        pos("max_time", self.max_time)?;
        pos("hold_time", self.hold_time)?;
        pos("lin_vel_threshold", self.lin_vel_threshold)?;
        pos("ang_vel_threshold", self.ang_vel_threshold)?;
        pos("energy_threshold_per_kg", self.energy_threshold_per_kg)?;
        pos("friction", self.friction)?;
        pos("support_tolerance", self.support_tolerance)?;
        pos("ground_contact_frequency", self.ground_contact_frequency)?;
        pos("rest_window", self.rest_window)?;
        pos("rest_angle", self.rest_angle)?;
        pos("rest_distance", self.rest_distance)?;
        crate::error::check_non_negative("angular_damping", self.angular_damping)?;
        if self.dt > 0.1 || self.hold_time >= self.max_time {
            return Err(ReorientError::BadConfig {
                field: "dt/hold_time",
                value: self.dt,
                why: "dt must be <= 0.1 s and hold_time < max_time",
            });
        }
        Ok(())
    }
}

/// Result of one settling simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled {
    /// Final pose of the object.
    pub t_world_object: Isometry3<f64>,
    /// True if all thresholds held for `hold_time` before `max_time`.
    pub settled: bool,
    /// Simulated time (s).
    pub sim_time: f64,
    /// Final kinetic energy per kg (J/kg).
    pub energy_per_kg: f64,
    /// How often solver jitter was quenched (velocities zeroed) before settling.
    pub quenches: usize,
}

/// A rapier world with the ground and one dynamic object (z up, gravity −9.81 m/s²).
pub(crate) struct SimWorld {
    pub world: PhysicsWorld,
    pub body: RigidBodyHandle,
    local_com: Point3<f64>,
}

impl SimWorld {
    pub fn new(
        model: &ObjectModel,
        ground: &Ground,
        t_world_object: &Isometry3<f64>,
        cfg: &SettleConfig,
    ) -> Result<Self, ReorientError> {
        ground.validate()?;
        let mut world = PhysicsWorld {
            gravity: rapier3d_f64::math::Vector::new(0.0, 0.0, -9.81),
            ..Default::default()
        };
        world.integration_parameters.dt = cfg.dt;
        world
            .integration_parameters
            .static_contact_softness
            .natural_frequency = cfg.ground_contact_frequency;
        match ground {
            Ground::Flat { height } => {
                // a half-space rather than a large box: its contact manifolds with the hull
                // switch less between nearly coplanar facets (fewer resting boulders rock)
                world.insert_collider(
                    ColliderBuilder::new(SharedShape::halfspace(rapier3d_f64::math::Vector::Z))
                        .translation(rapier3d_f64::math::Vector::new(0.0, 0.0, *height))
                        .friction(cfg.friction)
                        .restitution(0.0),
                    None,
                );
            }
            Ground::Mesh {
                vertices,
                triangles,
            } => {
                let c =
                    ColliderBuilder::trimesh(vertices.iter().map(p2g).collect(), triangles.clone())
                        .map_err(|e| ReorientError::BadGround(format!("{e:?}")))?
                        .friction(cfg.friction)
                        .restitution(0.0);
                world.insert_collider(c, None);
            }
            Ground::Solid(g) => {
                for pl in &g.planes {
                    let n = pl.normal.into_inner();
                    world.insert_collider(
                        ColliderBuilder::new(SharedShape::halfspace(v2g(&n)))
                            .translation(v2g(&(n * pl.offset)))
                            .friction(cfg.friction)
                            .restitution(0.0),
                        None,
                    );
                }
                for (i, b) in g.blocks.iter().enumerate() {
                    let pts: Vec<_> = b.iter().map(p2g).collect();
                    let c = ColliderBuilder::convex_hull(&pts).ok_or_else(|| {
                        ReorientError::BadGround(format!("block {i} has no 3-D convex hull"))
                    })?;
                    world.insert_collider(c.friction(cfg.friction).restitution(0.0), None);
                }
            }
        }
        let (body, _) = world.insert(
            RigidBodyBuilder::dynamic()
                .pose(iso2g(t_world_object))
                .angular_damping(cfg.angular_damping),
            ColliderBuilder::new(model.physics_shape().clone())
                .mass_properties(model.mass_properties())
                .friction(cfg.friction)
                .restitution(0.0),
        );
        Ok(Self {
            world,
            body,
            local_com: model.com(),
        })
    }

    pub fn pose(&self) -> Isometry3<f64> {
        g2iso(self.world.bodies[self.body].position())
    }

    /// (linear speed, angular speed, kinetic energy per kg)
    pub fn motion(&self, mass: f64) -> (f64, f64, f64) {
        let b = &self.world.bodies[self.body];
        (
            g2v(b.linvel()).norm(),
            g2v(b.angvel()).norm(),
            b.kinetic_energy() / mass,
        )
    }

    /// Steps until settled or `max_time` elapsed.
    ///
    /// Settled = speeds and kinetic energy below the thresholds for `hold_time`. Rapier's
    /// contact solver keeps some resting boulders rocking between nearly coplanar hull
    /// facets (energy is injected when the contact manifold switches facets), so the
    /// thresholds alone are never met although the pose no longer changes. To tell this
    /// jitter from real motion, the pose is compared over `rest_window`: if the orientation
    /// changed less than `rest_angle` and the centre of mass moved less than
    /// `rest_distance`, the velocities are set to zero ("quench", at most `max_quenches`
    /// times) and the thresholds must then hold for `hold_time` as usual — a statically
    /// unstable pose starts moving again and is not accepted.
    pub fn run_until_settled(&mut self, mass: f64, cfg: &SettleConfig) -> Settled {
        let steps = (cfg.max_time / cfg.dt).ceil() as usize;
        let window = ((cfg.rest_window / cfg.dt).round() as usize).max(2);
        let mut history: std::collections::VecDeque<Isometry3<f64>> =
            std::collections::VecDeque::with_capacity(window + 1);
        let mut calm = 0.0;
        let mut t = 0.0;
        let mut e = 0.0;
        let mut quenches = 0usize;
        for _ in 0..steps {
            self.world.step();
            t += cfg.dt;
            let (v, w, ke) = self.motion(mass);
            e = ke;
            if v < cfg.lin_vel_threshold
                && w < cfg.ang_vel_threshold
                && ke < cfg.energy_threshold_per_kg
            {
                calm += cfg.dt;
                if calm >= cfg.hold_time {
                    return Settled {
                        t_world_object: self.pose(),
                        settled: true,
                        sim_time: t,
                        energy_per_kg: ke,
                        quenches,
                    };
                }
                continue;
            }
            calm = 0.0;
            let pose = self.pose();
            history.push_back(pose);
            if history.len() > window {
                history.pop_front();
            }
            if quenches < cfg.max_quenches && history.len() == window {
                let com = model_com_world(&pose, &self.local_com);
                let still = history.iter().all(|h| {
                    h.rotation.angle_to(&pose.rotation) < cfg.rest_angle
                        && (model_com_world(h, &self.local_com) - com).norm() < cfg.rest_distance
                });
                if still {
                    let b = &mut self.world.bodies[self.body];
                    b.set_linvel(rapier3d_f64::math::Vector::ZERO, true);
                    b.set_angvel(rapier3d_f64::math::AngVector::ZERO, true);
                    quenches += 1;
                    history.clear();
                }
            }
        }
        Settled {
            t_world_object: self.pose(),
            settled: false,
            sim_time: t,
            energy_per_kg: e,
            quenches,
        }
    }
}

fn model_com_world(t: &Isometry3<f64>, local_com: &Point3<f64>) -> Point3<f64> {
    t * local_com
}

/// Simulates the object released at `t_world_object_start` until it settles on `ground`.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use reorient::{settle, synthetic, CollisionApprox, Ground, ObjectModel, SettleConfig};
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.3, 0.2));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
/// let start = Isometry3::translation(0.0, 0.0, 0.25);
/// let s = settle(&m, &Ground::default(), &start, &SettleConfig::default()).unwrap();
/// assert!(s.settled);
/// assert!(m.lowest_height(&s.t_world_object).abs() < 0.01);
/// ```
pub fn settle(
    model: &ObjectModel,
    ground: &Ground,
    t_world_object_start: &Isometry3<f64>,
    cfg: &SettleConfig,
) -> Result<Settled, ReorientError> {
    cfg.validate()?;
    if !all_finite(t_world_object_start) {
        return Err(ReorientError::NonFinite("t_world_object_start"));
    }
    let mut sim = SimWorld::new(model, ground, t_world_object_start, cfg)?;
    Ok(sim.run_until_settled(model.mass(), cfg))
}

pub(crate) fn all_finite(t: &Isometry3<f64>) -> bool {
    t.translation.vector.iter().all(|c| c.is_finite())
        && t.rotation.coords.iter().all(|c| c.is_finite())
}

/// Static support of an object resting on flat ground at height `ground_height`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// Lowest vertex height minus the ground height (m); ≈ 0 when resting.
    pub gap: f64,
    /// Number of vertices within the tolerance band above the lowest vertex.
    pub contact_vertices: usize,
    /// Signed distance of the centre of mass's ground projection to the boundary of the
    /// support polygon (positive inside, m). `-inf` with fewer than 3 contacts.
    pub margin: f64,
}

impl Support {
    /// True if the object touches the ground (|gap| ≤ tol) and its centre of mass projects
    /// inside the support polygon.
    pub fn is_supported(&self, tol: f64) -> bool {
        self.gap.abs() <= tol && self.margin > 0.0
    }
}

/// Computes [`Support`] from the mesh vertices (flat ground).
pub fn support_on_flat(
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    ground_height: f64,
    tol: f64,
) -> Support {
    let pts: Vec<Point3<f64>> = model
        .vertices()
        .iter()
        .map(|p| t_world_object * p)
        .collect();
    let low = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let contact: Vec<Point2<f64>> = pts
        .iter()
        .filter(|p| p.z <= low + tol)
        .map(|p| Point2::new(p.x, p.y))
        .collect();
    let com = t_world_object * model.com();
    let margin = polygon_margin(&convex_hull_2d(contact.clone()), &Point2::new(com.x, com.y));
    Support {
        gap: low - ground_height,
        contact_vertices: contact.len(),
        margin,
    }
}

/// [`support_on_flat`] for a solid ground (e.g. a flipping bed, world frame): gap = the
/// smallest signed distance of a mesh vertex to the solid, contacts = the vertices within
/// `tol` of that, margin = distance of the centre of mass's vertical projection to the
/// boundary of the contacts' horizontal convex hull (the stone in a groove rests on both
/// flanks: their contacts span the support polygon).
pub fn support_on_ground(
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    ground: &SolidGround,
    tol: f64,
) -> Result<Support, ReorientError> {
    ground.validate()?;
    let obs = Obstacles::new(ground)
        .ok_or_else(|| ReorientError::BadGround("a block has no 3-D convex hull".into()))?;
    // the solid lies below the highest block vertex / horizontal plane: vertices more than
    // 5 cm above that cannot be within the tolerance band of a resting object (and if the
    // object is not resting, the gap says so anyway)
    let z_top = g_top(ground);
    let pts: Vec<(Point3<f64>, f64)> = model
        .vertices()
        .iter()
        .map(|p| t_world_object * p)
        .filter(|q| q.z <= z_top + 0.05 + tol)
        .map(|q| (q, obs.point_distance(&q)))
        .collect();
    if pts.is_empty() {
        let low = model.lowest_height(t_world_object) - z_top;
        return Ok(Support {
            gap: low,
            contact_vertices: 0,
            margin: f64::NEG_INFINITY,
        });
    }
    let mut pts = pts;
    // a stone resting on a block's edge (a flank's rim, a slot edge) touches it between
    // its vertices: add the closest point of the object's hull to each block
    if !obs.blocks.is_empty() {
        let hull_w: Vec<_> = model
            .hull_points()
            .iter()
            .map(|p| p2g(&(t_world_object * p)))
            .collect();
        if let Some(hull) = parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&hull_w) {
            let id = parry3d_f64::math::Pose::IDENTITY;
            for b in &obs.blocks {
                if let Ok(Some(c)) = parry3d_f64::query::contact(&id, &hull, &id, b, tol + 0.05) {
                    let q = c.point2;
                    pts.push((Point3::new(q.x, q.y, q.z), c.dist));
                }
            }
        }
    }
    let low = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    // touching: within `tol` of the deepest contact or of the surface (contacts on
    // different pieces can penetrate by different amounts)
    let contact: Vec<Point2<f64>> = pts
        .iter()
        .filter(|p| p.1 <= (low + tol).max(tol))
        .map(|p| Point2::new(p.0.x, p.0.y))
        .collect();
    let com = t_world_object * model.com();
    let margin = polygon_margin(&convex_hull_2d(contact.clone()), &Point2::new(com.x, com.y));
    Ok(Support {
        gap: low,
        contact_vertices: contact.len(),
        margin,
    })
}

/// True if the object at `t_world_object` (a settled pose) rests on the solid `ground`:
/// it touches it (lowest contact within `cfg.support_tolerance`; penetration allowed) and
/// either its centre of mass projects inside the horizontal hull of its contacts, or — for
/// a stone wedged by friction between sloped walls, whose centre of mass may lie outside
/// that hull — it stays put when nudged: re-simulated for 0.5 s from rest with a 0.1 rad/s
/// angular kick about the horizontal world axis (1, 1, 0)/√2 (a statically unstable stone
/// tips away within that time), it turns < 3° and its centre of mass moves < 3 cm.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use reorient::*;
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.3, 0.2));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull)?;
/// let ground = SolidGround::flat(0.0);
/// let cfg = SettleConfig::default();
/// assert!(is_resting_on_ground(&m, &Isometry3::translation(0.0, 0.0, 0.2), &ground, &cfg)?);
/// assert!(!is_resting_on_ground(&m, &Isometry3::translation(0.0, 0.0, 0.5), &ground, &cfg)?);
/// # Ok::<(), ReorientError>(())
/// ```
pub fn is_resting_on_ground(
    model: &ObjectModel,
    t_world_object: &Isometry3<f64>,
    ground: &SolidGround,
    cfg: &SettleConfig,
) -> Result<bool, ReorientError> {
    cfg.validate()?;
    let tol = cfg.support_tolerance;
    let sup = support_on_ground(model, t_world_object, ground, tol)?;
    if sup.gap > tol {
        return Ok(false);
    }
    if sup.margin > 0.0 {
        return Ok(true);
    }
    let solid = Ground::Solid(ground.clone());
    let mut sim = SimWorld::new(model, &solid, t_world_object, cfg)?;
    let axis = rapier3d_f64::math::Vector::new(1.0, 1.0, 0.0) * std::f64::consts::FRAC_1_SQRT_2;
    sim.world.bodies[sim.body].set_angvel(axis * 0.1, true);
    let steps = (0.5 / cfg.dt).ceil() as usize;
    for _ in 0..steps {
        sim.world.step();
    }
    Ok(near_pose(
        model,
        &sim.pose(),
        t_world_object,
        3f64.to_radians(),
        0.03,
    ))
}

/// Whether the object at pose `a` is turned less than `max_angle` (rad) from pose `b` and
/// its centre of mass lies less than `max_dist` (m) from where it is at `b`.
pub(crate) fn near_pose(
    model: &ObjectModel,
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    max_angle: f64,
    max_dist: f64,
) -> bool {
    a.rotation.angle_to(&b.rotation) < max_angle
        && (a * model.com() - b * model.com()).norm() < max_dist
}

/// Highest point of the solid: block vertices and horizontal half-spaces (a tilted
/// half-space has no top: +inf).
fn g_top(g: &SolidGround) -> f64 {
    let mut top = f64::NEG_INFINITY;
    for pl in &g.planes {
        top = top.max(if pl.normal.z > 1.0 - 1e-9 {
            pl.offset
        } else {
            f64::INFINITY
        });
    }
    for b in &g.blocks {
        for p in b {
            top = top.max(p.z);
        }
    }
    top
}

fn convex_hull_2d(mut p: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut h: Vec<Point2<f64>> = Vec::with_capacity(2 * p.len());
    for q in p.iter() {
        while h.len() >= 2 && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(*q);
    }
    let lower = h.len() + 1;
    for q in p.iter().rev().skip(1) {
        while h.len() >= lower && cross(&h[h.len() - 2], &h[h.len() - 1], q) <= 0.0 {
            h.pop();
        }
        h.push(*q);
    }
    h.pop();
    h
}

/// Signed distance of `c` to the boundary of counter-clockwise convex polygon `h`.
fn polygon_margin(h: &[Point2<f64>], c: &Point2<f64>) -> f64 {
    if h.len() < 3 {
        return f64::NEG_INFINITY;
    }
    let mut m = f64::INFINITY;
    for i in 0..h.len() {
        let a = h[i];
        let b = h[(i + 1) % h.len()];
        let e = b - a;
        let len = e.norm();
        if len < 1e-12 {
            continue;
        }
        let n = Vector3::new(-e.y, e.x, 0.0) / len; // inward for ccw
        m = m.min(n.x * (c.x - a.x) + n.y * (c.y - a.y));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::synthetic;

    #[test]
    fn box_settles_flat_on_largest_face() {
        let (v, t) = synthetic::cuboid(Vector3::new(0.6, 0.4, 0.15));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        // slightly tilted drop onto the largest face
        let start = Isometry3::new(Vector3::new(0.0, 0.0, 0.3), Vector3::new(0.15, 0.0, 0.0));
        let s = settle(&m, &Ground::default(), &start, &SettleConfig::default()).unwrap();
        assert!(s.settled, "{s:?}");
        let up = s.t_world_object.rotation * Vector3::z();
        assert!(up.z > 0.99, "box z axis should be vertical, got {up:?}");
        let sup = support_on_flat(&m, &s.t_world_object, 0.0, 0.01);
        assert!(sup.is_supported(0.01), "{sup:?}");
        assert_eq!(sup.contact_vertices, 4);
        assert!((sup.margin - 0.4).abs() < 0.02, "{sup:?}");
    }

    #[test]
    fn hull_margin() {
        let h = convex_hull_2d(vec![
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 1.0),
            Point2::new(0.0, 1.0),
            Point2::new(1.0, 0.5),
        ]);
        assert_eq!(h.len(), 4);
        assert!((polygon_margin(&h, &Point2::new(1.0, 0.5)) - 0.5).abs() < 1e-12);
        assert!(polygon_margin(&h, &Point2::new(3.0, 0.5)) < 0.0);
    }
}
