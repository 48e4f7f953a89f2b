//! Rapier lift trials for the planner (shared by `examples/lift_trials.rs`
//! and `tests/lift.rs`).
//!
//! One trial: a fixture boulder dropped in a random orientation onto flat
//! ground among a few neighbouring boulders, settled; four simulated LiDARs
//! scan the scene (rays against the rapier colliders); the planner sees only
//! the scan: the object model is the convex hull of the target's scan points
//! (the hidden underside is closed by the hull), the map is every other scan
//! point, the ground is the plane z = 0. The top-ranked grasp is executed with
//! a kinematic palm and two dynamic jaws on revolute hinges driven by ONE
//! closing DoF (the dissertation's jaws share one hydraulic actuator): both
//! hinges follow one commanded angle through stiff spring-damper motors, and
//! the command advances while the total closing torque is below the
//! actuator's limit, so the pair stalls and keeps squeezing at that limit
//! (jaw friction = the gripper's μ combined with `min`): approach along the
//! planned stroke, close until the actuator stalls, lift 1.5 m, hold. Slip = largest displacement of the stone's
//! centre of mass in either jaw's frame after the grip was established.
//!
//! Privileged information used: the per-point segmentation label (which
//! collider a ray hit) stands in for a perfect segmentation, and the ground
//! plane is given exactly. The physics collider of every stone is the convex
//! hull of its fixture mesh (not a convex decomposition).

#![allow(dead_code)]

use grasp2jaw::force_closure::{load_capacity, primitive_wrenches, weight_wrench};
use grasp2jaw::{
    Contact, FrictionModel, GraspPlan, Gripper, Jaw, ObjectModel, PlanRequest, Plane,
    PlannerParams, SiteInputs, plan_grasps, turn_indicators,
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

// ---- diagnostics ----

fn v3(v: &Vector3<f64>) -> String {
    format!("({:+.3}, {:+.3}, {:+.3})", v.x, v.y, v.z)
}

/// Planned contacts relative to the true centre of mass, and the load
/// capacity of the top grasp and of the other ranks.
fn plan_diag(
    out: &mut Vec<String>,
    g: &Gripper,
    p: &PlannerParams,
    model: &ObjectModel,
    plan: &GraspPlan,
    com: &Point3<f64>,
    true_mass: f64,
) {
    let fm = FrictionModel {
        mu: g.params().friction,
        torsional_length: g.params().torsional_friction_length,
        cone_edges: p.cone_edges,
    };
    let lc = model.char_length();
    let cen = model.centroid();
    let cap = |c: &[Contact; 2], at: &Point3<f64>| -> f64 {
        let w = primitive_wrenches(c, &cen, lc, &fm).ok();
        let we = weight_wrench(&-Vector3::z(), at, &cen, lc).ok();
        match (w, we) {
            (Some(w), Some(we)) => load_capacity(&w, &we).unwrap_or(f64::NAN),
            _ => f64::NAN,
        }
    };
    let b = &plan.grasps[0];
    let c = &b.contacts_place;
    let u = (c[1].point - c[0].point).normalize();
    let ang = |n: &Vector3<f64>, d: &Vector3<f64>| n.dot(d).clamp(-1.0, 1.0).acos().to_degrees();
    // Distance of the CoM from the contact line, and its height below the
    // contact midpoint.
    let rel = com - c[0].point;
    let off = rel - u * rel.dot(&u);
    let mid = Point3::from((c[0].point.coords + c[1].point.coords) * 0.5);
    out.push(format!(
        "plan: stage {} costs align {:.1} deg enc {:.3} dist {:.3}; open {:.1} deg aperture {:.2} m; approach {}; scan-hull centroid - true CoM {}",
        b.stage,
        b.costs.align.to_degrees(),
        b.costs.enclosing,
        b.costs.distance,
        b.opening_angle.to_degrees(),
        b.aperture,
        v3(&b.approach_place),
        v3(&(cen - com))
    ));
    for (k, ci) in c.iter().enumerate() {
        let d = if k == 0 { u } else { -u };
        out.push(format!(
            "plan contact {k}: at CoM + {}, normal {} (tilt below horizontal {:.1} deg), normal-to-segment {:.1} deg",
            v3(&(ci.point - com)),
            v3(&ci.normal),
            (-ci.normal.z).asin().to_degrees(),
            ang(&ci.normal, &d)
        ));
    }
    let ks: Vec<f64> = plan
        .grasps
        .iter()
        .take(20)
        .map(|g| cap(&g.contacts_place, com))
        .collect();
    out.push(format!(
        "plan: CoM off contact line {:.3} m, contact midpoint {:.3} m above CoM; load capacity (weight per unit squeeze) top {:.3} (at planned centroid {:.3}); ranks 1-20: {:.2?}",
        off.norm(),
        mid.z - com.z,
        ks[0],
        cap(c, &cen),
        ks
    ));
    let w_true = true_mass * 9.81;
    out.push(format!(
        "plan: weight est {:.0} N (model volume {:.3} m^3), true {:.0} N; hold check {} checked, {} failed; top closing push {:.3} m; hold capacity ranks 1-10 (N): {:.0?}",
        plan.stats.weight,
        model.volume(),
        w_true,
        plan.stats.hold_checked,
        plan.stats.hold_failed,
        b.closing_push,
        plan.grasps.iter().take(10).map(|g| g.hold_capacity).collect::<Vec<_>>()
    ));
    out.push(format!(
        "plan push: distance {:.3} m, slide force {:.0} N, tip force {:.0} N, slides {}, accepted {}; {} of {} grasps rejected by the push check",
        b.push.distance,
        b.push.slide_force,
        b.push.tip_force,
        b.push.slides,
        b.push.accepted,
        plan.stats.push_rejected,
        plan.grasps.len()
    ));
    // Quasi-static turn indicators from the planner's own view (model
    // centroid, ground z = 0), for the top grasp and ranks 1-10.
    let gp = Plane::new(Vector3::z(), Point3::origin()).ok();
    let ti = |g: &grasp2jaw::RankedGrasp| {
        turn_indicators(
            &g.contacts_place,
            &g.t_map_tcp_pick,
            g.closing_shift,
            &cen,
            gp.as_ref(),
        )
        .unwrap_or_default()
    };
    let t0 = ti(b);
    out.push(format!(
        "feat: seg {:.2} tilt {:.2} lift_arm {:.4} yaw_arm {:.4} roll_arm {:.4} shift {:.4} mid_h {:.4} gap_deg {:.3}",
        t0.segment_angle.to_degrees(),
        t0.axis_tilt.to_degrees(),
        t0.lift_arm,
        t0.push_yaw_arm,
        t0.push_roll_arm,
        t0.shift,
        t0.mid_height,
        b.closing_angle_gap.to_degrees()
    ));
    let alt: Vec<String> = plan
        .grasps
        .iter()
        .take(10)
        .map(|g| {
            let t = ti(g);
            format!(
                "{:.1}/{:.1}/{:.3}/{:.3}",
                t.segment_angle.to_degrees(),
                t.axis_tilt.to_degrees(),
                t.lift_arm,
                t.push_yaw_arm
            )
        })
        .collect();
    out.push(format!("feat ranks: {}", alt.join(" ")));
    out.push(format!(
        "plan turn risk: top {:.4} m^2 (planner's own {:.4}); {} checked, {} rejected",
        t0.roll_risk(),
        b.turn.roll_risk(),
        plan.stats.turn_risk_checked,
        plan.stats.turn_risk_rejected
    ));
    let cs = &b.closing_sim;
    out.push(format!(
        "plan turn: checked {}, predicted turn {:.1} deg, shift {:+.3} m, settle turn {:.1} deg, support {:.3} m, closed through {}, stalled {}, sim {:.2} s, accepted {}; {} checked, {} rejected; turn check {:.2} s",
        cs.checked,
        cs.turn.to_degrees(),
        cs.shift,
        cs.settle_turn.to_degrees(),
        cs.support_height,
        cs.closed_through,
        cs.stalled,
        cs.time,
        cs.accepted,
        plan.stats.turn_checked,
        plan.stats.turn_rejected,
        plan.timings.turn_check
    ));
}

/// Component along `axis` of the summed normal contact forces that the rest
/// of the world exerts on the colliders `cols` in the last step, N (contacts
/// among `cols` themselves cancel and are skipped).
fn lateral_force(world: &PhysicsWorld, cols: &[ColliderHandle], axis: &Vector3<f64>) -> f64 {
    let dt = world.integration_parameters.dt;
    let mut f = 0.0;
    for c in cols {
        for pair in world.contact_pairs_with(*c) {
            let (other, sgn) = if pair.collider1 == *c {
                (pair.collider2, -1.0)
            } else {
                (pair.collider1, 1.0)
            };
            if cols.contains(&other) {
                continue;
            }
            for m in pair.solver_manifolds() {
                // The manifold normal points from collider 1 to collider 2;
                // the normal impulse pushes collider 2 along it.
                let n = Vector3::new(m.data.normal.x, m.data.normal.y, m.data.normal.z);
                let lam: f64 = m.points.iter().map(|p| p.data.impulse.max(0.0)).sum();
                f += sgn * n.dot(axis) * lam / dt;
            }
        }
    }
    f
}

/// Normal force per jaw above which `TrialResult::turn_touch` counts the
/// jaw as touching the stone, N.
const TOUCH_FORCE: f64 = 1000.0;

/// Summed normal contact force between colliders `a` and `b` in the last
/// step, N (0 without a contact pair).
fn stone_force(world: &PhysicsWorld, a: ColliderHandle, b: ColliderHandle) -> f64 {
    let dt = world.integration_parameters.dt;
    world.contact_pair(a, b).map_or(0.0, |p| {
        p.solver_manifolds()
            .iter()
            .flat_map(|m| m.points.iter())
            .map(|q| q.data.impulse.max(0.0))
            .sum::<f64>()
            / dt
    })
}

/// Summed normal contact force on collider `c` in the last step, N.
fn normal_force(world: &PhysicsWorld, c: ColliderHandle) -> f64 {
    let dt = world.integration_parameters.dt;
    world
        .contact_pairs_with(c)
        .flat_map(|p| p.solver_manifolds().iter())
        .flat_map(|m| m.points.iter())
        .map(|p| p.data.impulse.max(0.0))
        .sum::<f64>()
        / dt
}

/// Rapier contacts between each jaw and the stone: points, normal, total
/// normal force, and the distance to the planned contact.
#[allow(clippy::too_many_arguments)]
fn contact_diag(
    out: &mut Vec<String>,
    world: &PhysicsWorld,
    jaw_cols: &[ColliderHandle],
    stone: ColliderHandle,
    planned: &[Contact; 2],
    tag: &str,
    com: &Point3<f64>,
    fm: &FrictionModel,
    lc: f64,
) -> f64 {
    let dt = world.integration_parameters.dt;
    let mut realized: Vec<Contact> = Vec::new();
    let mut offset = f64::NAN;
    for (k, jc) in jaw_cols.iter().enumerate() {
        let Some(pair) = world.contact_pair(*jc, stone) else {
            out.push(format!("{tag} jaw {k}: no contact pair"));
            continue;
        };
        let (mut n_pts, mut fnorm, mut ftan) = (0usize, 0.0, 0.0);
        let mut centroid = Vector3::zeros();
        let mut normal = Vector3::zeros();
        for m in pair.solver_manifolds() {
            let c1 = &world.colliders[pair.collider1];
            let pose1 = g2iso(c1.position());
            // Manifold normal points from collider 1 to collider 2; report it
            // as the push of the jaw on the stone.
            let n = Vector3::new(m.data.normal.x, m.data.normal.y, m.data.normal.z);
            let sgn = if pair.collider1 == *jc { 1.0 } else { -1.0 };
            for pt in &m.points {
                if pt.data.impulse <= 0.0 {
                    continue;
                }
                n_pts += 1;
                fnorm += pt.data.impulse / dt;
                let t = pt.data.tangent_impulse;
                ftan += (t[0] * t[0] + t[1] * t[1]).sqrt() / dt;
                centroid += (pose1 * g2p(pt.local_p1)).coords * pt.data.impulse;
                normal += sgn * n * pt.data.impulse;
            }
        }
        if n_pts == 0 {
            out.push(format!("{tag} jaw {k}: pair but no loaded contact"));
            continue;
        }
        let w: f64 = fnorm * dt;
        let cpt = Point3::from(centroid / w);
        let nrm = normal.normalize();
        realized.push(Contact {
            point: cpt,
            normal: nrm,
        });
        let off = (cpt - planned[k].point).norm();
        offset = if offset.is_nan() {
            off
        } else {
            offset.max(off)
        };
        out.push(format!(
            "{tag} jaw {k}: {n_pts} pts, normal force {:.1} kN, friction {:.1} kN (ratio {:.2}), at CoM + {} ({:.3} m from plan), push {} ({:.1} deg from plan)",
            fnorm / 1e3,
            ftan / 1e3,
            ftan / fnorm,
            v3(&(cpt - com)),
            (cpt - planned[k].point).norm(),
            v3(&nrm),
            nrm.dot(&planned[k].normal).clamp(-1.0, 1.0).acos().to_degrees()
        ));
    }
    // Anything else the jaws press on (ground, neighbours, each other).
    for (k, jc) in jaw_cols.iter().enumerate() {
        for pair in world.contact_pairs_with(*jc) {
            let other = if pair.collider1 == *jc {
                pair.collider2
            } else {
                pair.collider1
            };
            if other == stone {
                continue;
            }
            let f: f64 = pair
                .solver_manifolds()
                .iter()
                .flat_map(|m| m.points.iter())
                .map(|p| p.data.impulse.max(0.0))
                .sum::<f64>()
                / dt;
            if f > 1.0 {
                let what = match world.colliders[other].parent() {
                    None => "ground".to_string(),
                    Some(b) if world.bodies[b].is_dynamic() && jaw_cols.contains(&other) => {
                        "other jaw".into()
                    }
                    Some(_) => "a neighbouring stone".into(),
                };
                out.push(format!(
                    "{tag} jaw {k} also presses on {what}: {:.1} kN",
                    f / 1e3
                ));
            }
        }
    }
    if let [a, b] = realized[..] {
        let u = (b.point - a.point).normalize();
        let ang =
            |n: &Vector3<f64>, d: &Vector3<f64>| n.dot(d).clamp(-1.0, 1.0).acos().to_degrees();
        let w = primitive_wrenches(&[a, b], com, lc, fm).ok();
        let we = weight_wrench(&-Vector3::z(), com, com, lc).ok();
        let k = match (w, we) {
            (Some(w), Some(we)) => load_capacity(&w, &we).unwrap_or(f64::NAN),
            _ => f64::NAN,
        };
        let rel = com - a.point;
        let off = rel - u * rel.dot(&u);
        out.push(format!(
            "{tag} realized: normal-to-segment {:.1}/{:.1} deg (friction angle {:.1}), CoM off contact line {:.3} m, load capacity {:.3}",
            ang(&a.normal, &u),
            ang(&b.normal, &-u),
            fm.mu.atan().to_degrees(),
            off.norm(),
            k
        ));
    }
    offset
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
    /// Torque limit of the one closing actuator: the largest sum of the two
    /// hinges' closing torques, N m.
    pub max_closing_torque: f64,
    /// Stiffness of the jaw linkage: hinge torque per radian of deviation
    /// from the commanded common angle, N m / rad.
    pub link_stiffness: f64,
    /// Damping of the jaw linkage, N m s / rad.
    pub link_damping: f64,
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
    /// Rapier's per-point Coulomb friction instead of its default
    /// "simplified" model (one friction constraint per manifold + twist).
    pub coulomb_friction: bool,
    /// Execution-phase physics (approach, closing, lift, hold) for the
    /// convergence study; the settle and the scan always use `dt` and
    /// `solver_iterations`, so the scene and the plan do not depend on it.
    pub exec: ExecPhysics,
    /// Scan only once the target is at rest (default since session 12;
    /// `None` = the old harness: scan right after `settle_time`, when most
    /// targets are still moving).
    pub scan_at_rest: Option<ScanAtRest>,
    /// Lateral arm compliance while the jaws close (default since session
    /// 12; `None` = the palm stays at the planned TCP pose).
    pub follow_closing: Option<FollowClosing>,
    /// Planner parameters.
    pub planner: PlannerParams,
}

/// Wait for the target to come to rest before the scan (session 12): after
/// `LiftConfig::settle_time` the same simulation steps on in windows of
/// `hold` seconds until the target moved less than `max_shift` and turned
/// less than `max_turn` over one window, or until `max_time` more seconds
/// have passed. With the 2 s settle alone most targets still move when
/// scanned (on dev seeds 4-6 they turn a median 5 deg during the approach
/// without any gripper contact), so the planned pose is stale by the time
/// the gripper arrives. A robot does the same by scanning twice and
/// comparing.
#[derive(Debug, Clone)]
pub struct ScanAtRest {
    /// Largest extra settling time, s.
    pub max_time: f64,
    /// Largest displacement over one window for the target to count as
    /// still, m.
    pub max_shift: f64,
    /// Largest turn over one window for the target to count as still, rad.
    pub max_turn: f64,
    /// Window length, s.
    pub hold: f64,
}

impl Default for ScanAtRest {
    fn default() -> Self {
        Self {
            max_time: 20.0,
            max_shift: 0.002,
            max_turn: 0.2f64.to_radians(),
            hold: 0.5,
        }
    }
}

/// The arm follows the closing (session 12): during the closing phase only,
/// the palm is moved along its closing axis y by an admittance law on the
/// sensed lateral force `F_y` (the palm-frame y-component of all normal
/// contact forces the world exerts on the jaws and the palm, which the arm's
/// cylinder forces give at the flange):
/// `v_y = sign(F_y) · min(max_speed, max(0, |F_y| − deadband) / damping)`.
/// The first jaw to touch is pushed back by the stone instead of pushing it,
/// so the TCP ends up centred between the real contacts. Once both jaws
/// press with more than `freeze_force` each (the gripper piston pressure
/// rises), the palm is held where it is for the rest of the
/// closing and the lift (the squeeze forces are far larger than the
/// deadband, and their small imbalance is not a push to yield to).
#[derive(Debug, Clone)]
pub struct FollowClosing {
    /// Lateral force below which the arm does not move, N.
    pub deadband: f64,
    /// Admittance damping: lateral force per lateral palm speed, N s / m.
    pub damping: f64,
    /// Largest lateral palm speed, m/s.
    pub max_speed: f64,
    /// Normal contact force that each of the two jaws must exceed for the
    /// palm to stop following (latched), N.
    pub freeze_force: f64,
}

impl Default for FollowClosing {
    fn default() -> Self {
        Self {
            deadband: 500.0,
            damping: 2000.0,
            max_speed: 1.5,
            freeze_force: 5000.0,
        }
    }
}

/// Physics of the execution phase of a trial (session 11's convergence
/// study). `None` / the default keeps the harness's (and rapier's) setting.
#[derive(Debug, Clone)]
pub struct ExecPhysics {
    /// Time step, s (`None`: `LiftConfig::dt`).
    pub dt: Option<f64>,
    /// Solver iterations (`None`: `LiftConfig::solver_iterations`).
    pub solver_iterations: Option<usize>,
    /// Internal PGS iterations per solver iteration (`None`: rapier's 1).
    pub pgs_iterations: Option<usize>,
    /// Contact spring natural frequency, Hz, for dynamic–dynamic contacts
    /// (`None`: rapier's 30 Hz); contacts with fixed bodies get twice it.
    pub contact_frequency: Option<f64>,
    /// Contact spring damping ratio (`None`: rapier's 10).
    pub contact_damping: Option<f64>,
    /// Rapier's contact recycling (reuses a pair's contacts while it moved
    /// less than 5 cm; default on, as in rapier).
    pub contact_recycling: bool,
}

impl Default for ExecPhysics {
    fn default() -> Self {
        Self {
            dt: None,
            solver_iterations: None,
            pgs_iterations: None,
            contact_frequency: None,
            contact_damping: None,
            contact_recycling: true,
        }
    }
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
            max_closing_torque: 120_000.0,
            link_stiffness: 1.0e7,
            link_damping: 1.0e5,
            jaw_mass: 150.0,
            lift_height: 1.5,
            lift_speed: 0.5,
            hold_time: 1.0,
            slip_threshold: 0.05,
            stone_friction: 0.7,
            coulomb_friction: false,
            exec: ExecPhysics::default(),
            follow_closing: Some(FollowClosing::default()),
            scan_at_rest: Some(ScanAtRest::default()),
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
    /// The same, up to the end of the lift (before the hold), m.
    pub slip_lift_end: f64,
    /// Height gained by the stone's centre of mass, m.
    pub lifted: f64,
    /// Target scan points.
    pub target_points: usize,
    /// Ranked grasps returned.
    pub grasps: usize,
    /// Planner wall time, s.
    pub plan_time: f64,
    /// Failure-analysis lines (planned contacts relative to the true centre
    /// of mass, load capacity, simulated jaw contacts and squeeze forces).
    pub diag: Vec<String>,
    /// Rank of the executed grasp (0 = the planner's top grasp).
    pub rank: usize,
    /// Turn of the stone while the jaws closed, rad (NaN before closing).
    pub turn_closing: f64,
    /// Largest distance of a simulated jaw contact (after closing) from the
    /// planned one, m (NaN if a jaw has no loaded contact).
    pub contact_offset: f64,
    /// Planner-side features of the executed grasp (name, value), for the
    /// per-rank comparison of `lift_trials --ranks K`.
    pub features: Vec<(&'static str, f64)>,
    /// Displacement of the stone's centre of mass along the planned TCP's
    /// closing axis `y` while the jaws closed, m (NaN before closing).
    pub shift_closing: f64,
    /// Turn of the stone at the end of the approach stroke, before the jaws
    /// close, rad (NaN if not reached).
    pub turn_approach: f64,
    /// Largest summed normal force between the gripper (jaws and palm) and
    /// the stone during the approach stroke, N.
    pub approach_force: f64,
    /// Angular speed of the stone when it was scanned (after settling),
    /// rad/s.
    pub angvel_scan: f64,
    /// Turn of the stone when both jaws first press on it with more than
    /// 1 kN each, rad (NaN if they never do): the part of `turn_closing`
    /// that happened before the squeeze.
    pub turn_touch: f64,
    /// Closing time at that moment, s (NaN if never).
    pub t_touch: f64,
    /// Lateral palm offset at the end of the closing with `follow_closing`,
    /// m along the closing axis (0 when off).
    pub follow_shift: f64,
    /// Largest lateral palm offset during the closing, m (0 when off).
    pub follow_max: f64,
}

impl TrialResult {
    /// The record of a trial on `stone` before anything has run: failed with
    /// an empty reason, rank 0, nothing measured yet.
    fn untried(stone: &StoneMesh) -> Self {
        TrialResult {
            id: stone.id.clone(),
            mass: stone.mass,
            outcome: Outcome::Failed(String::new()),
            max_slip: 0.0,
            slip_lift_end: 0.0,
            lifted: 0.0,
            target_points: 0,
            grasps: 0,
            plan_time: 0.0,
            diag: Vec::new(),
            rank: 0,
            turn_closing: f64::NAN,
            contact_offset: f64::NAN,
            features: Vec::new(),
            follow_shift: 0.0,
            follow_max: 0.0,
            turn_touch: f64::NAN,
            t_touch: f64::NAN,
            shift_closing: f64::NAN,
            turn_approach: f64::NAN,
            approach_force: 0.0,
            angvel_scan: f64::NAN,
        }
    }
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
    let mut res = TrialResult::untried(&stones[target]);
    match trial_inner(stones, target, gripper, cfg, seed, &mut res) {
        Ok(o) => res.outcome = o,
        Err(e) => res.outcome = Outcome::Failed(e),
    }
    res
}

/// The plan of the trial [`run_trial`] would execute (same settled scene,
/// scan and planner call), and the scan-hull object model it was made on.
pub fn plan_trial(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
) -> Result<(GraspPlan, ObjectModel), String> {
    let mut res = TrialResult::untried(&stones[target]);
    match prepare(stones, target, gripper, cfg, seed, &mut res)? {
        Ok(p) => Ok((p.plan, p.model)),
        Err(o) => Err(format!("no plan: {o:?}")),
    }
}

/// Runs the same trial as [`run_trial`] but executes each of the best
/// `ranks` grasps of the one plan, each on a freshly rebuilt (identical,
/// deterministic) settled scene. Element `r` is the trial of rank `r`; fewer
/// elements if the plan has fewer grasps (one element if planning failed).
pub fn run_trial_ranks(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
    ranks: usize,
) -> Vec<TrialResult> {
    let mut first = TrialResult::untried(&stones[target]);
    let prep = match prepare(stones, target, gripper, cfg, seed, &mut first) {
        Ok(Ok(p)) => p,
        Ok(Err(o)) => {
            first.outcome = o;
            return vec![first];
        }
        Err(e) => {
            first.outcome = Outcome::Failed(e);
            return vec![first];
        }
    };
    let n = ranks.max(1).min(prep.plan.grasps.len());
    let mut out = Vec::with_capacity(n);
    let mut prep = Some(prep);
    let mut plan_only: Option<(GraspPlan, ObjectModel)> = None;
    for r in 0..n {
        let mut res = TrialResult {
            diag: Vec::new(),
            rank: r,
            features: Vec::new(),
            ..first.clone()
        };
        let o = match prep.take() {
            Some(p) => {
                plan_only = Some((p.plan.clone(), p.model.clone()));
                execute(p, gripper, cfg, r, &mut res)
            }
            None => match (&plan_only, build_scene(stones, target, cfg, seed)) {
                (Some((plan, model)), Ok((world, stone))) => {
                    let p = Prepared::new(world, stone, plan.clone(), model.clone());
                    execute(p, gripper, cfg, r, &mut res)
                }
                (_, Err(e)) => Err(e),
                (None, _) => Err("no plan".into()),
            },
        };
        res.outcome = match o {
            Ok(o) => o,
            Err(e) => Outcome::Failed(e),
        };
        out.push(res);
    }
    out
}

fn trial_inner(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
    res: &mut TrialResult,
) -> Result<Outcome, String> {
    match prepare(stones, target, gripper, cfg, seed, res)? {
        Ok(p) => execute(p, gripper, cfg, 0, res),
        Err(o) => Ok(o),
    }
}

/// The settled scene (deterministic for a seed).
fn build_scene(
    stones: &[StoneMesh],
    target: usize,
    cfg: &LiftConfig,
    seed: u64,
) -> Result<(PhysicsWorld, RigidBodyHandle), String> {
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
    if let Some(rw) = &cfg.scan_at_rest {
        // Same physics, only more time: step on in windows of `rw.hold`
        // until the target moved less than `max_shift` and turned less than
        // `max_turn` over one window, or `rw.max_time` has passed. (The
        // solver's contact jitter keeps the instantaneous velocities of a
        // resting stone noisy, so the pose change is what counts.)
        let n = (rw.hold / cfg.dt).ceil().max(1.0) as usize;
        let mut t = 0.0;
        while t < rw.max_time {
            let before = g2iso(world.bodies[stone].position());
            for _ in 0..n {
                world.step();
            }
            t += n as f64 * cfg.dt;
            let after = g2iso(world.bodies[stone].position());
            if (after.translation.vector - before.translation.vector).norm() < rw.max_shift
                && after.rotation.angle_to(&before.rotation) < rw.max_turn
            {
                break;
            }
        }
    }
    Ok((world, stone))
}

/// A settled scene with the plan made on its scan.
struct Prepared {
    world: PhysicsWorld,
    stone: RigidBodyHandle,
    target_col: ColliderHandle,
    t_stone: Isometry3<f64>,
    com0: Point3<f64>,
    com_true: Point3<f64>,
    plan: GraspPlan,
    model: ObjectModel,
}

impl Prepared {
    fn new(
        world: PhysicsWorld,
        stone: RigidBodyHandle,
        plan: GraspPlan,
        model: ObjectModel,
    ) -> Self {
        let t_stone = g2iso(world.bodies[stone].position());
        let com0 = Point3::from(t_stone.translation.vector);
        let target_col = world.bodies[stone].colliders()[0];
        let com_true = g2p(world.bodies[stone].center_of_mass());
        Self {
            world,
            stone,
            target_col,
            t_stone,
            com0,
            com_true,
            plan,
            model,
        }
    }
}

/// Builds and settles the scene, scans it and plans. `Ok(Err(o))`: no grasp
/// to execute, with the outcome `o`.
fn prepare(
    stones: &[StoneMesh],
    target: usize,
    gripper: &Gripper,
    cfg: &LiftConfig,
    seed: u64,
    res: &mut TrialResult,
) -> Result<Result<Prepared, Outcome>, String> {
    let (world, stone) = build_scene(stones, target, cfg, seed)?;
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
    if plan.grasps.is_empty() {
        return Ok(Err(Outcome::NoGrasp(format!("{:?}", plan.no_grasp))));
    }
    Ok(Ok(Prepared::new(world, stone, plan, model)))
}

/// Planner-side features of grasp `g` (nothing from the harness's truth):
/// see `lift_trials --ranks`.
fn grasp_features(
    gripper: &Gripper,
    g: &grasp2jaw::RankedGrasp,
    model: &ObjectModel,
    weight: f64,
) -> Vec<(&'static str, f64)> {
    let c = &g.contacts_place;
    let d = c[1].point - c[0].point;
    let u = d.try_normalize(1e-12).unwrap_or_else(Vector3::zeros);
    let ang = |n: &Vector3<f64>, d: &Vector3<f64>| n.dot(d).clamp(-1.0, 1.0).acos().to_degrees();
    let a0 = ang(&c[0].normal, &u);
    let a1 = ang(&c[1].normal, &-u);
    let cen = model.centroid();
    let t = &g.t_map_tcp_pick;
    // Lowest point of each body at the approach opening and at contact.
    let low = |p: grasp2jaw::Prism| {
        p.vertices()
            .iter()
            .map(|v| (t * v).z)
            .fold(f64::INFINITY, f64::min)
    };
    let jaw_low_open = low(gripper.jaw(Jaw::Left, g.opening_angle))
        .min(low(gripper.jaw(Jaw::Right, g.opening_angle)));
    let jaw_low_contact = low(gripper.jaw(Jaw::Left, g.contact_angles[0]))
        .min(low(gripper.jaw(Jaw::Right, g.contact_angles[1])));
    let ti = &g.turn;
    let approach_z = g.approach_place.z;
    // Distance of each contact from the nearest model vertex: on a scan
    // hull, a contact far from every vertex lies on a facet that spans
    // unseen surface.
    let vdist = |q: &Point3<f64>| {
        model
            .vertices()
            .iter()
            .map(|v| (v - q).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let vd = vdist(&c[0].point).max(vdist(&c[1].point));
    let closing = t.rotation * Vector3::y();
    vec![
        ("open_deg", g.opening_angle.to_degrees()),
        ("aperture", g.aperture),
        ("width", d.norm()),
        ("phi0_deg", g.contact_angles[0].to_degrees()),
        ("phi1_deg", g.contact_angles[1].to_degrees()),
        ("antip_max_deg", a0.max(a1)),
        ("antip_sum_deg", a0 + a1),
        ("eps", g.epsilon),
        ("load_cap", g.load_capacity),
        ("hold_ratio", g.hold_capacity / weight),
        ("shift", g.closing_shift),
        ("push", g.closing_push),
        ("angle_gap_deg", g.closing_angle_gap.to_degrees()),
        ("align_deg", g.costs.align.to_degrees()),
        ("enc", g.costs.enclosing),
        ("dist", g.costs.distance),
        ("travel", g.travel),
        ("approach_z", approach_z),
        ("closing_z", closing.z.abs()),
        ("contact_min_z", c[0].point.z.min(c[1].point.z)),
        (
            "mid_minus_cen_z",
            0.5 * (c[0].point.z + c[1].point.z) - cen.z,
        ),
        ("cen_z", cen.z),
        ("jaw_low_open", jaw_low_open),
        ("jaw_low_contact", jaw_low_contact),
        ("n0_z", c[0].normal.z),
        ("n1_z", c[1].normal.z),
        ("seg_deg", ti.segment_angle.to_degrees()),
        ("tilt_deg", ti.axis_tilt.to_degrees()),
        ("lift_arm", ti.lift_arm),
        ("yaw_arm", ti.push_yaw_arm),
        ("roll_arm", ti.push_roll_arm),
        ("roll_risk", ti.roll_risk()),
        ("weight_kn", weight / 1e3),
        ("vertex_dist", vd),
    ]
}

/// Harness truth at the planned contacts (diagnostic only, never given to
/// the planner): a ray from 0.4 m outside each planned contact along its
/// planned push direction against the true stone collider. `t_bulgeK` is
/// how far before the planned point the true surface is hit (> 0: the true
/// stone sticks out of the model there; NaN if missed), `t_nangK` the angle
/// (deg) between the true inward surface normal at the hit and the planned
/// push.
fn truth_at_contacts(
    world: &PhysicsWorld,
    target_col: ColliderHandle,
    planned: &[Contact; 2],
) -> Vec<(&'static str, f64)> {
    let col = &world.colliders[target_col];
    let names = [("t_bulge0", "t_nang0"), ("t_bulge1", "t_nang1")];
    let mut out = Vec::new();
    for (c, (nb, na)) in planned.iter().zip(names) {
        let back = 0.4;
        let o = c.point - c.normal * back;
        let ray = Ray::new(p2g(&o), p2g(&Point3::from(c.normal)));
        match col
            .shape()
            .cast_ray_and_get_normal(col.position(), &ray, 2.0, false)
        {
            Some(h) => {
                let n = -Vector3::new(h.normal.x, h.normal.y, h.normal.z);
                out.push((nb, back - h.time_of_impact));
                out.push((na, n.dot(&c.normal).clamp(-1.0, 1.0).acos().to_degrees()));
            }
            None => {
                out.push((nb, f64::NAN));
                out.push((na, f64::NAN));
            }
        }
    }
    out
}

/// Executes rank `rank` of the prepared plan.
fn execute(
    prep: Prepared,
    gripper: &Gripper,
    cfg: &LiftConfig,
    rank: usize,
    res: &mut TrialResult,
) -> Result<Outcome, String> {
    let Prepared {
        mut world,
        stone,
        target_col,
        t_stone,
        com0,
        com_true,
        plan,
        model,
    } = prep;
    let ts_mass = res.mass;
    res.angvel_scan = world.bodies[stone].angvel().length();
    let best = plan.grasps.get(rank).ok_or("rank out of range")?;
    res.rank = rank;
    res.features = grasp_features(gripper, best, &model, plan.stats.weight);
    res.features
        .extend(truth_at_contacts(&world, target_col, &best.contacts_place));
    let fmodel = FrictionModel {
        mu: gripper.params().friction,
        torsional_length: gripper.params().torsional_friction_length,
        cone_edges: cfg.planner.cone_edges,
    };
    if rank == 0 {
        plan_diag(
            &mut res.diag,
            gripper,
            &cfg.planner,
            &model,
            &plan,
            &com_true,
            ts_mass,
        );
    }

    // Gripper: kinematic palm, dynamic jaws on motorised hinges. (The
    // friction model is switched only now so that the settled scene and the
    // scan do not depend on it.)
    if cfg.coulomb_friction {
        world.integration_parameters.friction_model =
            rapier3d_f64::dynamics::FrictionModel::Coulomb;
    }
    // Execution-phase physics (convergence study; defaults change nothing).
    let dt = cfg.exec.dt.unwrap_or(cfg.dt);
    {
        let ip = &mut world.integration_parameters;
        ip.dt = dt;
        ip.num_solver_iterations = cfg.exec.solver_iterations.unwrap_or(cfg.solver_iterations);
        if let Some(k) = cfg.exec.pgs_iterations {
            ip.num_internal_pgs_iterations = k;
        }
        if let Some(f) = cfg.exec.contact_frequency {
            ip.contact_softness.natural_frequency = f;
            ip.static_contact_softness.natural_frequency = 2.0 * f;
        }
        if let Some(z) = cfg.exec.contact_damping {
            ip.contact_softness.damping_ratio = z;
            ip.static_contact_softness.damping_ratio = z;
        }
        ip.contact_recycling = cfg.exec.contact_recycling;
    }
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
    let palm_handle = world.insert_collider(palm_col, Some(palm));
    let theta = best.opening_angle;
    // One closing DoF (§4.4: both jaws are linked and moved by one hydraulic
    // actuator): each hinge has a stiff spring-damper position motor towards
    // the same commanded angle `cmd` (so the two angles differ by at most
    // `τ / link_stiffness`), and `cmd` is the actuator: it advances at
    // `close_speed` while the total closing torque of both springs is below
    // `max_closing_torque`, and never leads the mean jaw angle by more than
    // that torque allows, so once the stone is held the pair stalls and keeps
    // squeezing with the actuator's limit (through the closing and the lift).
    let k_link = cfg.link_stiffness;
    let mut jaws: Vec<(RigidBodyHandle, ImpulseJointHandle, f64)> = Vec::new();
    let mut jaw_cols: Vec<ColliderHandle> = Vec::new();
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
        let (b, jc) = world.insert(RigidBodyBuilder::dynamic().pose(iso2g(&pose)), col);
        jaw_cols.push(jc);
        let joint = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(p2g(&pv))
            .local_anchor2(Vector::ZERO)
            .contacts_enabled(false)
            .motor_model(MotorModel::ForceBased)
            .motor_position(-s * theta, k_link, cfg.link_damping)
            .motor_max_force(2.0 * cfg.max_closing_torque);
        let j = world.insert_impulse_joint(palm, b, joint);
        jaws.push((b, j, s));
    }
    let pose_of = |w: &PhysicsWorld, h: RigidBodyHandle| g2iso(w.bodies[h].position());
    // Jaw opening angles θ (left, right) relative to the palm.
    let angles = |w: &PhysicsWorld| -> [f64; 2] {
        let palm_pose = pose_of(w, palm);
        let mut out = [0.0; 2];
        for (k, (b, _, s)) in jaws.iter().enumerate() {
            out[k] = -s * hinge_angle(&palm_pose, &pose_of(w, *b));
        }
        out
    };
    // The actuator: one commanded angle for both hinges. Returns whether it
    // is at its torque limit.
    let drive = |w: &mut PhysicsWorld, cmd: &mut f64| -> bool {
        let th = angles(w);
        let mean = 0.5 * (th[0] + th[1]);
        let floor = mean - cfg.max_closing_torque / (2.0 * k_link);
        let next = *cmd - cfg.close_speed * dt;
        let at_limit = next <= floor;
        *cmd = next.max(floor);
        for (_, j, s) in &jaws {
            if let Some(jt) = w.impulse_joints.get_mut(*j, true) {
                jt.data
                    .set_motor_position(JointAxis::AngX, -s * *cmd, k_link, cfg.link_damping);
            }
        }
        at_limit
    };
    let mut cmd = theta;
    // Approach (jaws held open at θ).
    let n = ((best.travel + 0.05) / cfg.approach_speed / dt)
        .ceil()
        .max(1.0) as usize;
    for i in 1..=n {
        let f = i as f64 / n as f64;
        let p = t_grasp * Translation3::new((1.0 - f) * (best.travel + 0.05), 0.0, 0.0);
        world.bodies[palm].set_next_kinematic_position(iso2g(&p));
        world.step();
        let f_touch = jaw_cols
            .iter()
            .chain(std::iter::once(&palm_handle))
            .map(|c| stone_force(&world, *c, target_col))
            .sum::<f64>();
        res.approach_force = res.approach_force.max(f_touch);
    }
    res.turn_approach = g2iso(world.bodies[stone].position())
        .rotation
        .angle_to(&t_stone.rotation);
    // Close until the actuator stalls at its torque limit with the jaws at
    // rest, or the jaws close through (missed), or the time is up.
    let min_angle = gripper.min_opening_angle();
    let mut last = [f64::NAN; 2];
    let mut calm = 0.0;
    let mut t = 0.0;
    let mut closed_through = false;
    // Lateral palm offset along the closing axis (only with `follow_closing`).
    let mut follow_y = 0.0;
    let mut follow_max: f64 = 0.0;
    let mut frozen = false;
    let y_axis = t_grasp.rotation * Vector3::y();
    while t < 6.0 {
        let at_limit = drive(&mut world, &mut cmd);
        if let Some(fc) = cfg.follow_closing.as_ref().filter(|_| !frozen) {
            let fy = lateral_force(&world, &[jaw_cols[0], jaw_cols[1], palm_handle], &y_axis);
            let v =
                fy.signum() * ((fy.abs() - fc.deadband).max(0.0) / fc.damping).min(fc.max_speed);
            follow_y += v * dt;
            follow_max = follow_max.max(follow_y.abs());
        }
        world.bodies[palm]
            .set_next_kinematic_position(iso2g(&(t_grasp * Translation3::new(0.0, follow_y, 0.0))));
        world.step();
        t += dt;
        let th = angles(&world);
        if let Some(fc) = cfg.follow_closing.as_ref().filter(|_| !frozen) {
            // Both jaws squeeze: the smaller of the two jaws' summed normal
            // contact forces exceeds `freeze_force` (with one jaw touching,
            // the admittance keeps its force near the deadband). The harness
            // reads it from the contacts; on HEAP the rise of the gripper
            // piston pressure shows it.
            let squeeze = jaw_cols
                .iter()
                .map(|c| normal_force(&world, *c))
                .fold(f64::INFINITY, f64::min);
            if squeeze > fc.freeze_force {
                frozen = true;
            }
        }
        if res.turn_touch.is_nan()
            && jaw_cols
                .iter()
                .all(|c| stone_force(&world, *c, target_col) > TOUCH_FORCE)
        {
            res.turn_touch = g2iso(world.bodies[stone].position())
                .rotation
                .angle_to(&t_stone.rotation);
            res.t_touch = t;
        }
        let mut moving = false;
        for k in 0..2 {
            if th[k] < min_angle + 0.02 {
                closed_through = true;
            }
            if !last[k].is_nan() && ((th[k] - last[k]) / dt).abs() > 0.01 {
                moving = true;
            }
            last[k] = th[k];
        }
        if closed_through {
            break;
        }
        calm = if moving || !at_limit { 0.0 } else { calm + dt };
        if calm > 0.3 && t > 0.5 {
            break;
        }
    }
    if std::env::var_os("LIFT_DEBUG").is_some() {
        let th = angles(&world);
        let c = g2iso(world.bodies[stone].position()).translation.vector;
        eprintln!(
            "close: t {t:.2} open {theta:.3} now {th:?} cmd {cmd:.3} closed_through {closed_through} stone moved {:.3} tcp-com {:.3}",
            (c - com0.coords).norm(),
            (pose_of(&world, palm).translation.vector - c).norm()
        );
    }
    {
        let th = angles(&world);
        let c = g2p(world.bodies[stone].center_of_mass());
        res.turn_closing = g2iso(world.bodies[stone].position())
            .rotation
            .angle_to(&t_stone.rotation);
        res.shift_closing = (t_grasp.rotation * Vector3::y()).dot(&(c - com_true));
        res.diag.push(format!(
            "closed: t {t:.2} s, jaw angles {:.1}/{:.1} deg (open {:.1}, command {:.1}), stone CoM moved {:.3} m while closing (along the closing axis {:+.3} m, planned shift {:+.3} m), turned {:.1} deg",
            th[0].to_degrees(),
            th[1].to_degrees(),
            theta.to_degrees(),
            cmd.to_degrees(),
            (c - com_true).norm(),
            (t_grasp.rotation * Vector3::y()).dot(&(c - com_true)),
            best.closing_shift,
            g2iso(world.bodies[stone].position())
                .rotation
                .angle_to(&t_stone.rotation)
                .to_degrees()
        ));
        res.contact_offset = contact_diag(
            &mut res.diag,
            &world,
            &jaw_cols,
            target_col,
            &best.contacts_place,
            "closed",
            &c,
            &fmodel,
            model.char_length(),
        );
    }
    res.follow_shift = follow_y;
    res.follow_max = follow_max;
    if cfg.follow_closing.is_some() {
        res.diag.push(format!(
            "arm followed the closing: palm shifted {follow_y:+.3} m along the closing axis (largest {follow_max:.3} m)"
        ));
    }
    let t_grasp = t_grasp * Translation3::new(0.0, follow_y, 0.0);
    if closed_through {
        return Ok(Outcome::Missed);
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
    let n_lift = (dur / dt).ceil() as usize;
    let n_hold = (cfg.hold_time / dt).ceil() as usize;
    let mut max_slip: f64 = 0.0;
    let mut reported = false;
    for i in 1..=(n_lift + n_hold) {
        let f = (i.min(n_lift) as f64 / n_lift as f64).min(1.0);
        let h = cfg.lift_height * 0.5 * (1.0 - (std::f64::consts::PI * f).cos());
        let p = Translation3::new(0.0, 0.0, h) * t_grasp;
        drive(&mut world, &mut cmd);
        world.bodies[palm].set_next_kinematic_position(iso2g(&p));
        world.step();
        for (k, (b, _, _)) in jaws.iter().enumerate() {
            max_slip = max_slip.max((com_in(&world, *b) - refs[k]).norm());
        }
        if i == n_lift {
            res.slip_lift_end = max_slip;
        }
        if !reported && (max_slip > 0.5 * cfg.slip_threshold || i == n_lift / 4) {
            reported = true;
            let c = g2p(world.bodies[stone].center_of_mass());
            let rel = pose_of(&world, palm).inverse() * c;
            res.diag.push(format!(
                "lift step {i}/{n_lift}: slip {max_slip:.3} m, palm height {:.3} m, CoM in palm {:.3?}",
                pose_of(&world, palm).translation.vector.z - t_grasp.translation.vector.z,
                rel.coords.as_slice()
            ));
            let _ = contact_diag(
                &mut res.diag,
                &world,
                &jaw_cols,
                target_col,
                &best.contacts_place,
                "lift",
                &c,
                &fmodel,
                model.char_length(),
            );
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
