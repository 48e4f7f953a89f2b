//! Rapier lift trials for the planner (shared by `examples/lift_trials.rs`
//! and `tests/lift.rs`).
//!
//! One trial: a fixture boulder dropped in a random orientation onto flat
//! ground among a few neighbouring boulders, settled; four simulated LiDARs
//! scan the scene (rays against the rapier colliders); the planner sees only
//! the scan: the object model is the convex hull of the target's scan points
//! (the hidden underside is closed by the hull), the map is every other scan
//! point, the ground is the plane z = 0. The top-ranked grasp is executed with
//! a kinematic palm and two dynamic jaws on motorised revolute hinges
//! (velocity-controlled, torque-limited, jaw friction = the gripper's μ
//! combined with `min`): approach along the planned stroke, close until the
//! jaws stall, lift 1.5 m, hold. Slip = largest displacement of the stone's
//! centre of mass in either jaw's frame after the grip was established.
//!
//! Privileged information used: the per-point segmentation label (which
//! collider a ray hit) stands in for a perfect segmentation, and the ground
//! plane is given exactly. The physics collider of every stone is the convex
//! hull of its fixture mesh (not a convex decomposition).

#![allow(dead_code)]

use grasp2jaw::{
    GraspPlan, Gripper, Jaw, ObjectModel, PlanRequest, Plane, PlannerParams, SiteInputs,
    plan_grasps,
};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d_f64::math::{Pose, Rotation, Vector};
use rapier3d_f64::prelude::{
    CoefficientCombineRule, ColliderBuilder, ColliderHandle, ImpulseJointHandle, JointAxis,
    MotorModel, PhysicsWorld, QueryFilter, Ray, RevoluteJointBuilder, RigidBodyBuilder,
    RigidBodyHandle,
};
use std::path::Path;

// ---- nalgebra <-> glam (the only conversions of this harness) ----

fn p2g(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

fn g2p(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

fn iso2g(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let v = t.translation.vector;
    Pose::from_parts(
        Vector::new(v.x, v.y, v.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn g2iso(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z));
    let t = p.translation;
    Isometry3::from_parts(Translation3::new(t.x, t.y, t.z), q)
}

// ---- fixtures ----

/// A fixture stone mesh (own frame, origin at the centre of mass).
#[derive(Debug, Clone)]
pub struct StoneMesh {
    /// Manifest id.
    pub id: String,
    /// Vertices.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Mass from the manifest, kg.
    pub mass: f64,
}

/// Vertices and triangles.
pub type Mesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Reads a binary little-endian PLY (vertex: float x, y, z [+ other float
/// properties]; face: list uchar int vertex_indices).
pub fn read_ply(bytes: &[u8]) -> Result<Mesh, String> {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or("PLY: no end_header")?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "PLY: header not UTF-8")?;
    if !header.contains("format binary_little_endian 1.0") {
        return Err("PLY: only binary_little_endian 1.0 is supported".into());
    }
    let (mut nv, mut nf, mut vprops, mut in_vertex) = (0usize, 0usize, 0usize, false);
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", n] => {
                nv = n.parse().map_err(|_| "PLY: bad vertex count")?;
                in_vertex = true;
            }
            ["element", "face", n] => {
                nf = n.parse().map_err(|_| "PLY: bad face count")?;
                in_vertex = false;
            }
            ["property", "float", _] if in_vertex => vprops += 1,
            ["property", t, _] if in_vertex => return Err(format!("PLY: vertex property {t}")),
            _ => {}
        }
    }
    if vprops < 3 {
        return Err("PLY: vertices need x, y, z".into());
    }
    let mut at = end + 11;
    let f32_at = |at: &mut usize| -> Result<f32, String> {
        let b = bytes.get(*at..*at + 4).ok_or("PLY: truncated")?;
        *at += 4;
        Ok(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let mut v = Vec::with_capacity(nv);
    for _ in 0..nv {
        let x = f32_at(&mut at)?;
        let y = f32_at(&mut at)?;
        let z = f32_at(&mut at)?;
        for _ in 3..vprops {
            f32_at(&mut at)?;
        }
        v.push(Point3::new(x as f64, y as f64, z as f64));
    }
    let mut f = Vec::with_capacity(nf);
    for _ in 0..nf {
        let n = *bytes.get(at).ok_or("PLY: truncated")?;
        at += 1;
        if n != 3 {
            return Err(format!("PLY: face with {n} vertices"));
        }
        let mut t = [0u32; 3];
        for k in &mut t {
            let b = bytes.get(at..at + 4).ok_or("PLY: truncated")?;
            at += 4;
            *k = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            if *k as usize >= nv {
                return Err("PLY: vertex index out of range".into());
            }
        }
        f.push(t);
    }
    Ok((v, f))
}

/// Loads the stones listed in `dir/manifest.json`.
pub fn load_stones(dir: &Path) -> Result<Vec<StoneMesh>, String> {
    let m = std::fs::read_to_string(dir.join("manifest.json")).map_err(|e| e.to_string())?;
    let list: serde_json::Value = serde_json::from_str(&m).map_err(|e| e.to_string())?;
    let arr = list.as_array().ok_or("manifest: not an array")?;
    let mut out = Vec::new();
    for e in arr {
        let id = e["id"].as_str().ok_or("manifest: id")?.to_string();
        let file = e["file"].as_str().ok_or("manifest: file")?;
        let mass = e["mass_kg"].as_f64().ok_or("manifest: mass_kg")?;
        let bytes = std::fs::read(dir.join(file)).map_err(|e| format!("{file}: {e}"))?;
        let (vertices, triangles) = read_ply(&bytes).map_err(|e| format!("{file}: {e}"))?;
        out.push(StoneMesh {
            id,
            vertices,
            triangles,
            mass,
        });
    }
    Ok(out)
}

/// The boulder fixture directory of the workspace.
pub fn boulder_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/stones/boulders")
}

// ---- trial ----

/// Harness parameters (invented, HEAP scale).
#[derive(Debug, Clone)]
pub struct LiftConfig {
    /// Physics step, s.
    pub dt: f64,
    /// Rapier solver iterations (fewer let the squeezed stone creep
    /// numerically: 8 iterations at 120 Hz gave 2–5 cm of creep over the
    /// lift where 16 at 240 Hz give ≈ 1 cm).
    pub solver_iterations: usize,
    /// Neighbouring stones around the target.
    pub neighbours: usize,
    /// Horizontal gap between bounding circles of target and neighbours, m.
    pub gap: f64,
    /// Settling time before the scan, s.
    pub settle_time: f64,
    /// Angular spacing of the LiDAR rays, rad.
    pub ray_spacing: f64,
    /// Palm speed along the approach stroke, m/s.
    pub approach_speed: f64,
    /// Jaw closing speed, rad/s.
    pub close_speed: f64,
    /// Hinge torque limit of each jaw motor, N m.
    pub max_jaw_torque: f64,
    /// Hinge lock: the position target lies this far past the stalled angle
    /// (stiffness = `max_jaw_torque / lock_preload`), rad.
    pub lock_preload: f64,
    /// Hinge lock damping, N m s / rad.
    pub lock_damping: f64,
    /// Mass of each jaw, kg.
    pub jaw_mass: f64,
    /// Lift height, m.
    pub lift_height: f64,
    /// Peak lift speed, m/s.
    pub lift_speed: f64,
    /// Hold at the top, s.
    pub hold_time: f64,
    /// Slip threshold (stone displacement relative to a jaw), m.
    pub slip_threshold: f64,
    /// Stone–ground and stone–stone friction.
    pub stone_friction: f64,
    /// Planner parameters.
    pub planner: PlannerParams,
}

impl Default for LiftConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 240.0,
            solver_iterations: 16,
            neighbours: 3,
            gap: 0.5,
            settle_time: 2.0,
            ray_spacing: 0.4f64.to_radians(),
            approach_speed: 0.4,
            close_speed: 0.4,
            max_jaw_torque: 60_000.0,
            lock_preload: 0.02,
            lock_damping: 5.0e4,
            jaw_mass: 150.0,
            lift_height: 1.5,
            lift_speed: 0.5,
            hold_time: 1.0,
            slip_threshold: 0.05,
            stone_friction: 0.7,
            planner: PlannerParams::default(),
        }
    }
}

/// What happened in one trial.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Lifted by the full height without slip.
    Lifted,
    /// The stone moved relative to the jaws by more than the threshold.
    Slipped,
    /// The jaws closed without gripping (stone not between them).
    Missed,
    /// The planner returned no grasp.
    NoGrasp(String),
    /// Scan / model failure.
    Failed(String),
}

/// Result of one trial.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// Target stone id.
    pub id: String,
    /// Stone mass, kg.
    pub mass: f64,
    /// Outcome.
    pub outcome: Outcome,
    /// Largest stone displacement relative to a jaw during lift and hold, m.
    pub max_slip: f64,
    /// Height gained by the stone's centre of mass, m.
    pub lifted: f64,
    /// Target scan points.
    pub target_points: usize,
    /// Ranked grasps returned.
    pub grasps: usize,
    /// Planner wall time, s.
    pub plan_time: f64,
}

fn horizontal_radius(v: &[Point3<f64>]) -> f64 {
    v.iter().map(|p| p.coords.norm()).fold(0.0, f64::max)
}

fn spawn_stone(
    world: &mut PhysicsWorld,
    s: &StoneMesh,
    xy: (f64, f64),
    rot: UnitQuaternion<f64>,
    friction: f64,
) -> Result<RigidBodyHandle, String> {
    let pts: Vec<Vector> = s.vertices.iter().map(p2g).collect();
    let col = ColliderBuilder::convex_hull(&pts)
        .ok_or_else(|| format!("{}: convex hull failed", s.id))?
        .density(2700.0)
        .friction(friction)
        .restitution(0.0);
    let zmin = s
        .vertices
        .iter()
        .map(|p| (rot * p).z)
        .fold(f64::INFINITY, f64::min);
    let pose = Isometry3::from_parts(Translation3::new(xy.0, xy.1, -zmin + 0.01), rot);
    let (h, _) = world.insert(
        RigidBodyBuilder::dynamic()
            .pose(iso2g(&pose))
            .angular_damping(1.0)
            .linear_damping(0.2),
        col,
    );
    Ok(h)
}

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let q = Quaternion::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    );
    UnitQuaternion::try_new(q, 1e-6).unwrap_or_else(UnitQuaternion::identity)
}

/// Simulated scan: four LiDARs 4 m away and 3 m up, looking at `target`.
/// Returns (point, hit collider).
fn scan(
    world: &PhysicsWorld,
    target: &Point3<f64>,
    spacing: f64,
) -> Vec<(Point3<f64>, ColliderHandle)> {
    let mut out = Vec::new();
    for k in 0..4 {
        let a = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
        let eye = Point3::new(target.x + 4.0 * a.cos(), target.y + 4.0 * a.sin(), 3.0);
        let fwd = (target - eye).normalize();
        let right = fwd.cross(&Vector3::z()).normalize();
        let up = right.cross(&fwd);
        let half_h = 40f64.to_radians();
        let half_v = 30f64.to_radians();
        let nh = (2.0 * half_h / spacing) as i64;
        let nv = (2.0 * half_v / spacing) as i64;
        for i in 0..=nh {
            let ah = -half_h + i as f64 * spacing;
            for j in 0..=nv {
                let av = -half_v + j as f64 * spacing;
                let d = (fwd + right * ah.tan() + up * av.tan()).normalize();
                let ray = Ray::new(p2g(&eye), p2g(&Point3::from(d)));
                if let Some((h, hit)) =
                    world.cast_ray_and_get_normal(&ray, 12.0, true, QueryFilter::default())
                {
                    out.push((eye + d * hit.time_of_impact, h));
                }
            }
        }
    }
    out
}

/// Object model from the target's scan only: the convex hull of the points
/// thinned to one per voxel (retrying coarser voxels if the hull has
/// degenerate faces, then with ±0.5 mm seeded jitter, which breaks the exact
/// collinearities of ray-grid points on flat faces).
fn hull_model(pts: &[Point3<f64>], seed: u64) -> Result<ObjectModel, String> {
    let mut last = String::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    for (voxel, jitter) in [(0.01, 0.0), (0.02, 0.0), (0.01, 5e-4), (0.02, 5e-4)] {
        let mut seen = std::collections::HashSet::new();
        let thin: Vec<Vector> = pts
            .iter()
            .filter(|p| {
                seen.insert((
                    (p.x / voxel).floor() as i64,
                    (p.y / voxel).floor() as i64,
                    (p.z / voxel).floor() as i64,
                ))
            })
            .map(|p| {
                let mut j = || jitter * (2.0 * rng.random::<f64>() - 1.0);
                p2g(&Point3::new(p.x + j(), p.y + j(), p.z + j()))
            })
            .collect();
        let (hv, hf) = parry3d_f64::transformation::convex_hull(&thin);
        let hv: Vec<Point3<f64>> = hv.into_iter().map(g2p).collect();
        match ObjectModel::new(hv, hf, 0.02, seed) {
            Ok(m) => return Ok(m),
            Err(e) => last = format!("hull model ({voxel} m voxels): {e}"),
        }
    }
    Err(last)
}

fn prism_points(vs: [Point3<f64>; 8], offset: &Vector3<f64>) -> Vec<Vector> {
    vs.iter().map(|p| p2g(&(p - offset))).collect()
}

/// Hinge angle of a jaw body relative to the palm (rotation about the TCP z).
fn hinge_angle(palm: &Isometry3<f64>, jaw: &Isometry3<f64>) -> f64 {
    let r = (palm.rotation.inverse() * jaw.rotation).to_rotation_matrix();
    let m = r.matrix();
    m[(1, 0)].atan2(m[(0, 0)])
}

/// Runs one trial on `stones[target]` with `seed`.
pub fn run_trial(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
) -> TrialResult {
    let mut res = TrialResult {
        id: stones[target].id.clone(),
        mass: stones[target].mass,
        outcome: Outcome::Failed(String::new()),
        max_slip: 0.0,
        lifted: 0.0,
        target_points: 0,
        grasps: 0,
        plan_time: 0.0,
    };
    match trial_inner(stones, target, gripper, cfg, seed, &mut res) {
        Ok(o) => res.outcome = o,
        Err(e) => res.outcome = Outcome::Failed(e),
    }
    res
}

fn trial_inner(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
    res: &mut TrialResult,
) -> Result<Outcome, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut world = PhysicsWorld {
        gravity: Vector::new(0.0, 0.0, -9.81),
        ..Default::default()
    };
    world.integration_parameters.dt = cfg.dt;
    world.integration_parameters.num_solver_iterations = cfg.solver_iterations;
    world.insert_collider(
        ColliderBuilder::cuboid(50.0, 50.0, 1.0)
            .translation(Vector::new(0.0, 0.0, -1.0))
            .friction(cfg.stone_friction)
            .restitution(0.0),
        None,
    );
    let ts = &stones[target];
    let stone = spawn_stone(
        &mut world,
        ts,
        (0.0, 0.0),
        random_rotation(&mut rng),
        cfg.stone_friction,
    )?;
    let rt = horizontal_radius(&ts.vertices);
    let phase = rng.random::<f64>() * std::f64::consts::TAU;
    for i in 0..cfg.neighbours.min(stones.len().saturating_sub(1)) {
        let mut k = rng.random_range(0..stones.len());
        while k == target {
            k = rng.random_range(0..stones.len());
        }
        let s = &stones[k];
        let a = phase + i as f64 * std::f64::consts::TAU / cfg.neighbours as f64;
        let d = rt + horizontal_radius(&s.vertices) + cfg.gap * (0.8 + 0.4 * rng.random::<f64>());
        spawn_stone(
            &mut world,
            s,
            (d * a.cos(), d * a.sin()),
            random_rotation(&mut rng),
            cfg.stone_friction,
        )?;
    }
    for _ in 0..(cfg.settle_time / cfg.dt).ceil() as usize {
        world.step();
    }

    // Scan and build the planner's view.
    let t_stone = g2iso(world.bodies[stone].position());
    let com0 = Point3::from(t_stone.translation.vector);
    let target_col = world.bodies[stone].colliders()[0];
    let hits = scan(&world, &com0, cfg.ray_spacing);
    let (tpts, map): (Vec<_>, Vec<_>) = hits.into_iter().partition(|(_, h)| *h == target_col);
    let tpts: Vec<Point3<f64>> = tpts.into_iter().map(|(p, _)| p).collect();
    let map: Vec<Point3<f64>> = map.into_iter().map(|(p, _)| p).collect();
    res.target_points = tpts.len();
    if tpts.len() < 20 {
        return Err(format!("only {} target scan points", tpts.len()));
    }
    let model = hull_model(&tpts, seed)?;
    let ground = Plane::new(Vector3::z(), Point3::origin()).map_err(|e| e.to_string())?;
    let site = SiteInputs {
        map: &map,
        models: &[],
        ground: Some(ground),
        t_map_object: Isometry3::identity(),
    };
    let t_plan = std::time::Instant::now();
    let plan: GraspPlan = plan_grasps(
        gripper,
        &cfg.planner,
        &PlanRequest {
            object: &model,
            pick: site,
            place: site,
        },
    )
    .map_err(|e| format!("planner: {e}"))?;
    res.plan_time = t_plan.elapsed().as_secs_f64();
    res.grasps = plan.grasps.len();
    let Some(best) = plan.grasps.first() else {
        return Ok(Outcome::NoGrasp(format!("{:?}", plan.no_grasp)));
    };

    // Gripper: kinematic palm, dynamic jaws on motorised hinges.
    let gpar = gripper.params();
    let t_grasp = best.t_map_tcp_pick;
    let t_pre = t_grasp * Translation3::new(best.travel + 0.05, 0.0, 0.0);
    let mu = gpar.friction;
    let palm = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(iso2g(&t_pre)));
    let palm_col =
        ColliderBuilder::convex_hull(&prism_points(gripper.palm().vertices(), &Vector3::zeros()))
            .ok_or("palm hull")?
            .friction(mu)
            .friction_combine_rule(CoefficientCombineRule::Min);
    world.insert_collider(palm_col, Some(palm));
    let theta = best.opening_angle;
    // Force-based velocity motor with a gain high enough to saturate at the
    // torque limit once the jaw stalls on the stone.
    let motor_gain = 10.0 * cfg.max_jaw_torque / cfg.close_speed;
    let mut jaws: Vec<(RigidBodyHandle, ImpulseJointHandle, f64)> = Vec::new();
    for jaw in [Jaw::Left, Jaw::Right] {
        let pv = gripper.pivot(jaw);
        let s = jaw.sign();
        // Body frame at the pivot; the collider is the jaw at θ = 0 and the
        // body is rotated by -s θ about the hinge (z) to open it.
        let shape = prism_points(gripper.jaw(jaw, 0.0).vertices(), &pv.coords);
        let col = ColliderBuilder::convex_hull(&shape)
            .ok_or("jaw hull")?
            .mass(cfg.jaw_mass)
            .friction(mu)
            .friction_combine_rule(CoefficientCombineRule::Min);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -s * theta);
        let pose = t_pre * Isometry3::from_parts(Translation3::from(pv.coords), rot);
        let (b, _) = world.insert(RigidBodyBuilder::dynamic().pose(iso2g(&pose)), col);
        let joint = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(p2g(&pv))
            .local_anchor2(Vector::ZERO)
            .contacts_enabled(false)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.0, motor_gain)
            .motor_max_force(cfg.max_jaw_torque);
        let j = world.insert_impulse_joint(palm, b, joint);
        jaws.push((b, j, s));
    }
    let pose_of = |w: &PhysicsWorld, h: RigidBodyHandle| g2iso(w.bodies[h].position());
    // Approach.
    let n = ((best.travel + 0.05) / cfg.approach_speed / cfg.dt)
        .ceil()
        .max(1.0) as usize;
    for i in 1..=n {
        let f = i as f64 / n as f64;
        let p = t_grasp * Translation3::new((1.0 - f) * (best.travel + 0.05), 0.0, 0.0);
        world.bodies[palm].set_next_kinematic_position(iso2g(&p));
        world.step();
    }
    // Close until both jaws stall (hinge angle rate ~ 0) or the time is up.
    // Each jaw has its own torque-limited velocity motor (not synchronised:
    // the first jaw to touch pushes the stone until the second one arrives;
    // a synchronisation that slowed the leading jaw was tried and deadlocked
    // on off-centre stones, 62 % vs 78 % lifted).
    for (_, j, s) in &jaws {
        if let Some(jt) = world.impulse_joints.get_mut(*j, true) {
            jt.data
                .set_motor_velocity(JointAxis::AngX, *s * cfg.close_speed, motor_gain);
        }
    }
    let min_angle = gripper.min_opening_angle();
    let mut last = [f64::NAN; 2];
    let mut calm = 0.0;
    let mut t = 0.0;
    let mut closed_through = false;
    while t < 6.0 {
        world.bodies[palm].set_next_kinematic_position(iso2g(&t_grasp));
        world.step();
        t += cfg.dt;
        let palm_pose = pose_of(&world, palm);
        let mut moving = false;
        for (k, (b, _, s)) in jaws.iter().enumerate() {
            let th = -s * hinge_angle(&palm_pose, &pose_of(&world, *b));
            if th < min_angle + 0.02 {
                closed_through = true;
            }
            if !last[k].is_nan() && ((th - last[k]) / cfg.dt).abs() > 0.01 {
                moving = true;
            }
            last[k] = th;
        }
        if closed_through {
            break;
        }
        calm = if moving { 0.0 } else { calm + cfg.dt };
        if calm > 0.3 && t > 0.5 {
            break;
        }
    }
    if std::env::var_os("LIFT_DEBUG").is_some() {
        let palm_pose = pose_of(&world, palm);
        let ths: Vec<f64> = jaws
            .iter()
            .map(|(b, _, s)| -s * hinge_angle(&palm_pose, &pose_of(&world, *b)))
            .collect();
        let c = g2iso(world.bodies[stone].position()).translation.vector;
        eprintln!(
            "close: t {t:.2} open {theta:.3} now {ths:?} closed_through {closed_through} stone moved {:.3} tcp-com {:.3}",
            (c - com0.coords).norm(),
            (palm_pose.translation.vector - c).norm()
        );
    }
    if closed_through {
        return Ok(Outcome::Missed);
    }
    // Grip established: the jaws are locked like a synchronised hydraulic
    // drive with closed valves: a stiff position motor per hinge, preloaded
    // `lock_preload` rad past the current angle, torque-limited as before.
    // (Two independent saturated velocity motors would let the jaw pair
    // drift sideways whenever the lever arms differ.)
    {
        let palm_pose = pose_of(&world, palm);
        let k = cfg.max_jaw_torque / cfg.lock_preload;
        for (b, j, s) in &jaws {
            let a = hinge_angle(&palm_pose, &pose_of(&world, *b));
            if let Some(jt) = world.impulse_joints.get_mut(*j, true) {
                jt.data.set_motor(
                    JointAxis::AngX,
                    a + s * cfg.lock_preload,
                    0.0,
                    k,
                    cfg.lock_damping,
                );
            }
        }
    }
    // Reference stone position in each jaw frame.
    let com_in = |w: &PhysicsWorld, b: RigidBodyHandle| {
        let c = Point3::from(g2iso(w.bodies[stone].position()).translation.vector);
        pose_of(w, b).inverse() * c
    };
    let refs: Vec<Point3<f64>> = jaws.iter().map(|(b, _, _)| com_in(&world, *b)).collect();
    let z0 = g2iso(world.bodies[stone].position()).translation.vector.z;
    // Lift with a cosine profile, then hold.
    let dur = std::f64::consts::FRAC_PI_2 * cfg.lift_height / cfg.lift_speed;
    let n_lift = (dur / cfg.dt).ceil() as usize;
    let n_hold = (cfg.hold_time / cfg.dt).ceil() as usize;
    let mut max_slip: f64 = 0.0;
    for i in 1..=(n_lift + n_hold) {
        let f = (i.min(n_lift) as f64 / n_lift as f64).min(1.0);
        let h = cfg.lift_height * 0.5 * (1.0 - (std::f64::consts::PI * f).cos());
        let p = Translation3::new(0.0, 0.0, h) * t_grasp;
        world.bodies[palm].set_next_kinematic_position(iso2g(&p));
        world.step();
        for (k, (b, _, _)) in jaws.iter().enumerate() {
            max_slip = max_slip.max((com_in(&world, *b) - refs[k]).norm());
        }
        if std::env::var_os("LIFT_DEBUG").is_some() && i % (n_lift / 6).max(1) == 0 {
            let palm_pose = pose_of(&world, palm);
            let d: Vec<String> = jaws
                .iter()
                .enumerate()
                .map(|(k, (b, _, s))| {
                    format!(
                        "{:.3}/th {:.3}",
                        (com_in(&world, *b) - refs[k]).norm(),
                        -s * hinge_angle(&palm_pose, &pose_of(&world, *b))
                    )
                })
                .collect();
            let rel = palm_pose.inverse() * g2iso(world.bodies[stone].position());
            eprintln!(
                "  lift step {i}: slip {d:?} stone in palm {:?}",
                rel.translation.vector.as_slice()
            );
        }
    }
    res.max_slip = max_slip;
    res.lifted = g2iso(world.bodies[stone].position()).translation.vector.z - z0;
    Ok(
        if max_slip <= cfg.slip_threshold && res.lifted >= cfg.lift_height - cfg.slip_threshold {
            Outcome::Lifted
        } else {
            Outcome::Slipped
        },
    )
}
