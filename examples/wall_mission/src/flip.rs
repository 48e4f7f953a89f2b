//! Reorientation in the flipping zone (§5.3) for a stone whose placement grasp collides at
//! the pick (`AllCollideAtPick`): plan with reorient (intermediate pose, reorientation grasp,
//! flip sequence) through mission-sim's port adapters, then execute it in the site — pick
//! with an ordinary grasp, set the stone down in the zone, re-localise it, grasp it with the
//! reorientation grasp, lift, rotate, place, release, settle, re-localise.

use grasp2jaw::{PlanRequest, Plane, SiteInputs};
use mission_sim::adapters::{HeapReach, ReorientGraspCheck, ReplanGraspGenerator, t_reorient_tcp};
use mission_sim::carry::{CarryCheck, move_guarded};
use mission_sim::field::{Ctx, DENSITY, PickEnd, set_down_guarded, settle_traced};
use mission_sim::report::{StageTimer, StoneRecord};
use mission_sim::sensors::crop_sphere;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use reorient::{
    CollisionApprox, FlipZoneConfig, FrictionCone, GripperGeometry, IntermediateConfig,
    RegraspConfig, ReorientConfig, StepKind,
};

use crate::InventoryStone;

/// Where and how the wall mission flips stones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlipParams {
    /// Flipping-zone centre (x, y) in the site frame (HEAP's chassis at the origin), m.
    pub zone: [f64; 2],
    /// Desired (placement) grasps handed to reorient, best first.
    pub desired_grasps: usize,
    /// Seed of reorient's intermediate-pose search.
    pub seed: u64,
    /// Supply reorient's grasp-generator port ([`ReplanGraspGenerator`]: grasp2jaw asked
    /// again at the settled intermediate pose); off = only the desired grasps.
    pub grasp_port: bool,
    /// Most grasp plans the generator makes per flip.
    pub generator_calls: usize,
    /// Plan the pick that carries the stone to the zone with the zone as its place (the
    /// stone's planned zone pose, the zone's mapped points and ground), falling back to a
    /// plain pick (place = pick) when that finds no grasp; off = the plain pick only.
    pub zone_place: bool,
    /// Execute reorient's two-flip plans (its fallback through a settled via pose in the
    /// zone): the second flip starts where the first left the stone; off = single flips
    /// only (sessions 6–15).
    pub two_flips: bool,
    /// Re-localise the stone in the zone (after the set-down and after the flip) by ICP
    /// from the guess and from the 23 turns of the model's principal box (mission-sim's
    /// `relocalize_multistart`); off = ICP from the guess only (sessions 6–15).
    pub zone_multistart: bool,
    /// (session 17) Let reorient turn the stone's zone pose about the vertical when the
    /// outward zone yaw gives no reachable flip sequence (reorient's
    /// `FlipZoneConfig::zone_yaw_search`); off = the outward yaw only (sessions 6–16).
    pub zone_yaw_search: bool,
    /// (session 17) Re-localise in the zone from two more viewpoints: besides the local
    /// rescan facing the stone, the cabin sweeps with the stone 35° to either side of its
    /// forward direction (the arm, which turns with the cabin, then shades less of it), and
    /// the fit uses all three sweeps; off = the facing rescan only (sessions 6–16).
    pub zone_side_views: bool,
    /// (session 17) Before the zone's ICP, drop the rescan's points less than
    /// [`ZONE_GROUND_CUT`] above the zone's ground (the fit keeps scan points within 0.2 m
    /// of the model, which near the ground are mostly ground points) and accept no fit whose
    /// lowest model point is more than 5 cm below the ground (10 cm without it); off = the
    /// whole rescan (sessions 6–16).
    pub zone_ground_cut: bool,
    /// (session 17) In the zone's multi-start re-localisation, take the fit of the single
    /// ICP from the expected pose when it is accepted (RMSE < 5 cm, inliers > 50 %, not deep
    /// in the ground, < 1 m away) and turned less than [`ZONE_PRIOR_TURN`] from it, before
    /// the other 23 starts are tried (a partial view lets a wrong turn fit with a lower
    /// RMSE); off = the lowest RMSE of all 24 starts (session 16).
    pub zone_prior_first: bool,
    /// (session 17) After the flip's release and retreat, raise the TCP straight up by
    /// [`ZONE_CLEAR_LIFT`] before the rescan, so the gripper and stick stand clear of the
    /// stone the cabin LiDARs look at (a failed raise is ignored); off = scan from the
    /// retreat pose (sessions 6–16).
    pub zone_clear_lift: bool,
    /// (session 18) reorient's two-flip fallback tries the stone's stable hull faces as via
    /// poses before its random ones, the pair of flips with the smaller larger angle first
    /// (reorient's `ReorientConfig::two_flip_rest_faces`): a flip of more than about 120°
    /// has a middle-plane approach flatter than 30° below the horizontal, which HEAP does
    /// not reach in the zone; off = random via poses only (sessions 16–17).
    pub two_flip_faces: bool,
    /// (session 18) The zone's re-localisation accepts only fits whose lowest model point is
    /// less than [`ZONE_REST_GAP`] above the zone's ground (a stone set down or flipped there
    /// rests on it; a wrong turn fitted to a partial view often floats); off = only the
    /// depth limit below the ground (sessions 16–17).
    pub zone_rest_fit: bool,
    /// (session 18) When [`FlipParams::zone_prior_first`]'s fit from the expected pose is
    /// not taken, try the expected pose moved vertically until its lowest model point is on
    /// the zone's ground, and that moved horizontally by [`ZONE_PRIOR_SHIFT`] in 8
    /// directions (same rotation), and take the accepted fit with the lowest RMSE that turned
    /// less than [`ZONE_PRIOR_TURN`], before the 23 turned starts; off = the expected pose
    /// only (session 17).
    pub zone_prior_shifts: bool,
    /// (session 19) The transfer to the reorientation grasp's pre-grasp carries the tool
    /// straight down at the point above the pre-grasp (mission-sim's
    /// `MotionParams::level_above_goal`) and tilts it in the final descent: the pre-grasp
    /// of a flip's grasp approaches 5–30° below the horizontal, and that tilt held 0.5 m
    /// higher put HEAP at its tool / boom limits; off = the tilt kept above it (sessions
    /// 6–18).
    pub zone_level_approach: bool,
    /// (session 20) Plan the reorientation grasp with the mission's own jaws
    /// ([`reorient_gripper`]: grasp2jaw's HEAP gripper, 1.0 m straight jaws on pivots
    /// 0.35 m off the centre, as the simulated gripper body) instead of reorient's
    /// illustrative `GripperGeometry::heap_like` (1.3 m jaws with inward-bent tips): with
    /// the latter the planned contacts lie up to 0.3 m beyond the real jaws' tips and the
    /// jaws close above the stone; off = `heap_like` (sessions 6–19).
    pub sim_gripper: bool,
    /// (session 20) When HEAP does not reach one of the flip's carry poses (lift, rotation,
    /// place, retreat) moved with the stone's re-localised zone pose, carry it along the
    /// planned poses (where reorient checked the reach) if HEAP reaches all of those: the
    /// stone, held the same way, is then placed at the planned rest pose; off = the moved
    /// poses only (sessions 6–19).
    pub planned_carry: bool,
    /// (session 20) Aim the zone set-down (and the re-localisation's guess) with the stone
    /// as grasp2jaw predicts it is held: moved by the zone pick's closing shift along the
    /// TCP's closing axis (the coupled jaws push it until both touch), so it lands at the
    /// planned zone pose; off = the planned grasp's object pose (sessions 6–19: the stone
    /// landed up to 0.35 m off, about the closing shift).
    pub setdown_shift: bool,
    /// (session 21) reorient's friction-cone test of the reorientation grasp
    /// (`RegraspConfig::friction_cone`, μ = the mission gripper's friction): the squeeze line
    /// between the two planned jaw contacts must lean less than `atan μ` minus this margin
    /// (degrees) from each contact normal of the stone's model; `None` = off (sessions 6–20).
    pub cone_margin_deg: Option<f64>,
    /// (session 21) When [`FlipParams::cone_margin_deg`]'s test rejects every reorientation
    /// grasp (reorient's `NoReorientationGrasp(OutsideFrictionCone)`), plan once more with
    /// `GripperGeometry::heap_like` and no cone test (as with both options off); off = that
    /// stone is not flipped.
    pub cone_fallback: bool,
    /// (session 23) After a flip that failed with the stone lying in the zone (not held),
    /// carry it out of the zone ([`clear_zone`]): to the first free, even spot (cabin
    /// LiDAR check, as [`free_zone_spot`]) of [`clear_spots`] that HEAP reaches, where it
    /// stays in the inventory at its re-localised pose; off = the stone stays in the zone
    /// (sessions 6–22), where it can block later flips.
    pub clear_zone: bool,
}

impl FlipParams {
    /// The mission's flip settings from its configuration, with reorient's search seeded
    /// by `seed` (8 desired grasps, at most 6 generator plans per flip).
    pub fn from_config(cfg: &crate::WallMissionConfig, seed: u64) -> Self {
        FlipParams {
            zone: cfg.flip_zone,
            desired_grasps: 8,
            seed,
            grasp_port: cfg.flip_grasp_port,
            generator_calls: 6,
            zone_place: cfg.flip_zone_place,
            two_flips: cfg.flip_two_flips,
            zone_multistart: cfg.flip_zone_multistart,
            zone_yaw_search: cfg.flip_zone_yaw_search,
            zone_side_views: cfg.flip_zone_side_views,
            zone_ground_cut: cfg.flip_zone_ground_cut,
            zone_prior_first: cfg.flip_zone_prior_first,
            zone_clear_lift: cfg.flip_zone_clear_lift,
            two_flip_faces: cfg.flip_two_flip_faces,
            zone_rest_fit: cfg.flip_zone_rest_fit,
            zone_prior_shifts: cfg.flip_zone_prior_shifts,
            zone_level_approach: cfg.flip_zone_level_approach,
            sim_gripper: cfg.flip_sim_gripper,
            planned_carry: cfg.flip_planned_carry,
            setdown_shift: cfg.flip_setdown_shift,
            cone_margin_deg: cfg.flip_cone_test,
            cone_fallback: cfg.flip_cone_fallback,
            clear_zone: cfg.flip_clear_zone,
        }
    }
}

/// What a flip attempt did.
pub struct FlipResult {
    /// The stone was flipped and re-localised (`inv.t_map_model` updated).
    pub flipped: bool,
    /// What happened, for the record and the terminal.
    pub note: String,
    /// The pose (model frame in the map) the last executed flip planned the stone to rest
    /// in, moved with the stone's re-localised zone pose; `None` when no flip ran to its
    /// release.
    pub planned_rest: Option<Isometry3<f64>>,
}

fn failed(note: String) -> FlipResult {
    FlipResult {
        flipped: false,
        note,
        planned_rest: None,
    }
}

/// Plans and executes one reorientation of `inv` so that one of its placement grasps at
/// `t_target` becomes feasible at the pick.
#[allow(clippy::too_many_arguments)]
pub fn flip_stone(
    ctx: &mut Ctx<'_>,
    inv: &mut InventoryStone,
    t_target: &Isometry3<f64>,
    place_map: &[Point3<f64>],
    models: &[Vec<Point3<f64>>],
    wall_ground: Plane,
    p: &FlipParams,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> FlipResult {
    // ---- desired grasps: feasible at the placement pose (pick = place = the wall site)
    let place_site = SiteInputs {
        map: place_map,
        models,
        ground: Some(wall_ground),
        t_map_object: *t_target,
    };
    let plan = timer.time("grasp_planning", || {
        grasp2jaw::plan_grasps(
            &ctx.robot.gripper,
            &ctx.robot.grasp_params,
            &PlanRequest {
                object: &inv.object,
                pick: place_site,
                place: place_site,
            },
        )
    });
    let plan = match plan {
        Ok(p) => p,
        Err(e) => return failed(format!("placement grasps: {e}")),
    };
    let t_g2j_reo = t_reorient_tcp().inverse();
    // HEAP's reach at the wall (heap-model IK with the tool_tilt / tool_pitch limits;
    // no tilt pre-filter)
    let reached: Vec<bool> = plan
        .grasps
        .iter()
        .map(|g| {
            let pre = g.t_map_tcp_place * Translation3::new(0.5, 0.0, 0.0);
            ctx.robot.rig.reachable(&g.t_map_tcp_place) && ctx.robot.rig.reachable(&pre)
        })
        .collect();
    let desired: Vec<reorient::Grasp> = plan
        .grasps
        .iter()
        .zip(&reached)
        .filter(|(_, r)| **r)
        .map(|(g, _)| g)
        .take(p.desired_grasps)
        .map(|g| reorient::Grasp {
            t_object_tcp: t_target.inverse() * g.t_map_tcp_pick * t_g2j_reo,
            opening: g.opening_angle,
        })
        .collect();
    if desired.is_empty() {
        return failed(format!(
            "no placement grasp to reorient for ({} planned, none reachable by HEAP at the wall)",
            plan.grasps.len()
        ));
    }
    // ---- reorient's plan through the ports
    let model = match reorient::ObjectModel::new(
        inv.mesh.vertices.clone(),
        inv.mesh.triangles.clone(),
        DENSITY,
        CollisionApprox::ConvexHull,
    ) {
        Ok(m) => m,
        Err(e) => return failed(format!("reorient model: {e}")),
    };
    let ground_z = ctx.robot.ground.offset / ctx.robot.ground.normal.z.max(0.1);
    // (session 22, always on) HEAP looks at the flipping zone before it uses it: a stone
    // lying at the zone spot (one an earlier flip left there) is never set down onto
    // where the stone lay before the flip ([`FlipParams::clear_zone`] clears only a stone the
    // flip carried into the zone)
    let start_c = footprint(inv).0;
    let zone_xy = match free_zone_spot(ctx, inv, p.zone, ground_z) {
        Ok(z) => z,
        Err(why) => return failed(why),
    };
    let zone_c = Point3::new(zone_xy[0], zone_xy[1], ground_z);
    let scene = crop_sphere(&ctx.robot.map, &zone_c, 3.0);
    // the ground under the zone is added by the check itself
    let scene: Vec<Point3<f64>> = scene
        .into_iter()
        .filter(|q| q.z > ground_z + 0.08)
        .collect();
    let reach = HeapReach::new(ctx.robot.rig.clone());
    let check = ReorientGraspCheck {
        gripper: &ctx.robot.gripper,
        scene: &scene,
        ground_z,
        reach: Some(&reach),
    };
    let rcfg = ReorientConfig {
        intermediate: IntermediateConfig {
            rerelease_height: 0.02,
            seed: p.seed,
            ..IntermediateConfig::default()
        },
        flip: FlipZoneConfig {
            t_world_base: Isometry3::identity(),
            zone_in_base: zone_xy,
            ground_height: ground_z,
            zone_yaw_search: p.zone_yaw_search,
            ..FlipZoneConfig::default()
        },
        two_flip_rest_faces: p.two_flip_faces,
        regrasp: RegraspConfig {
            friction_cone: p.cone_margin_deg.map(|m| FrictionCone {
                friction: ctx.robot.gripper.params().friction,
                margin: m.to_radians(),
            }),
            ..RegraspConfig::default()
        },
        ..ReorientConfig::default()
    };
    let gripper_geo = if p.sim_gripper {
        match reorient_gripper(&ctx.robot.gripper) {
            Ok(g) => g,
            Err(e) => return failed(format!("reorient gripper: {e}")),
        }
    } else {
        GripperGeometry::heap_like()
    };
    // the grasp-generator port (§5.3.3): grasp2jaw asked again at the settled pose
    let zone_ground = match Plane::new(Vector3::z(), Point3::new(0.0, 0.0, ground_z)) {
        Ok(g) => g,
        Err(e) => return failed(format!("flip zone ground: {e}")),
    };
    let generator = p.grasp_port.then(|| {
        ReplanGraspGenerator::new(
            &ctx.robot.gripper,
            ctx.robot.grasp_params.clone(),
            &inv.object,
            &scene,
            zone_ground,
            place_site,
            Some(&reach),
            4,
            p.generator_calls,
        )
    });
    let plan_with = |timer: &mut StageTimer, geo: &GripperGeometry, cfg: &ReorientConfig| {
        timer.time("reorient_planning", || match &generator {
            Some(g) => reorient::plan_reorientation_generating(
                &model,
                &inv.t_map_model,
                ground_z,
                &desired,
                geo,
                &check,
                g,
                &reach,
                cfg,
            ),
            None => reorient::plan_reorientation_ranked(
                &model,
                &inv.t_map_model,
                ground_z,
                &desired,
                geo,
                &check,
                &reach,
                cfg,
            ),
        })
    };
    let mut rplan = plan_with(timer, &gripper_geo, &rcfg);
    // (session 21) the cone test rejected every reorientation grasp of the mission's jaws:
    // plan again as without both options
    if p.cone_fallback
        && rcfg.regrasp.friction_cone.is_some()
        && rplan.as_ref().is_ok_and(|r| {
            !r.is_feasible()
                && r.failure
                    == Some(reorient::PlanFailure::NoReorientationGrasp(
                        reorient::RegraspFailure::OutsideFrictionCone,
                    ))
        })
    {
        if mission_sim::field::trace_enabled() {
            eprintln!(
                "[trace] reorient: no reorientation grasp inside the friction cone; planning again with heap_like and no cone test"
            );
        }
        let plain = ReorientConfig {
            regrasp: RegraspConfig {
                friction_cone: None,
                ..rcfg.regrasp
            },
            ..rcfg
        };
        rplan = plan_with(timer, &GripperGeometry::heap_like(), &plain);
    }
    let port_note = generator.as_ref().map_or_else(String::new, |g| {
        format!(
            "; grasp port: {} plans, {} grasps returned",
            g.calls(),
            g.returned()
        )
    });
    if let Some(g) = &generator
        && mission_sim::field::trace_enabled()
    {
        eprintln!(
            "[trace] reorient grasp port: {} plans, {} grasps returned; regenerated grasp used: {}",
            g.calls(),
            g.returned(),
            rplan
                .as_ref()
                .ok()
                .and_then(|r| r.after_flip.as_ref())
                .is_some_and(|a| a.source == reorient::GraspSource::Regenerated)
        );
    }
    drop(generator);
    let rplan = match rplan {
        Ok(r) => r,
        Err(e) => return failed(format!("reorient: {e}{port_note}")),
    };
    let n_flips = rplan.flips.len();
    if mission_sim::field::trace_enabled()
        && let Some(seq) = &rplan.sequence
    {
        let tcp = |k: StepKind| {
            seq.steps
                .iter()
                .find(|s| s.kind == k)
                .map(|s| s.t_world_tcp * t_reorient_tcp())
        };
        let show = |t: Option<Isometry3<f64>>| {
            t.map_or_else(
                || "-".into(),
                |t| {
                    let v = t.translation.vector;
                    format!(
                        "r {:.2} z {:.2} approach z {:.2}",
                        v.xy().norm(),
                        v.z,
                        (t.rotation * -Vector3::x()).z
                    )
                },
            )
        };
        eprintln!(
            "[trace] flip sequence: zone yaw {:.0}°, approach tilt {:.0}°, first unreachable {:?}; pre-grasp {}, grasp {}",
            seq.zone_yaw.to_degrees(),
            seq.approach_tilt.to_degrees(),
            seq.first_unreachable,
            show(tcp(StepKind::PreGrasp)),
            show(tcp(StepKind::Grasp))
        );
    }
    if !rplan.is_feasible() || n_flips == 0 || (n_flips > 1 && !p.two_flips) {
        return failed(format!(
            "reorient found no executable single flip ({}{port_note})",
            rplan
                .failure
                .map(|f| f.name())
                .unwrap_or_else(|| format!("{n_flips} flips"))
        ));
    }
    let angles: Vec<String> = rplan
        .flips
        .iter()
        .map(|f| format!("{:.0}°", f.regrasp.flip_angle.to_degrees()))
        .collect();
    ctx.progress.note(&format!(
        "reorient: flip of {} planned in {:.1} s{port_note}",
        angles.join(" + "),
        rplan.seconds
    ));
    if mission_sim::field::trace_enabled() {
        // (session 21) the planned squeeze line against the model's contact normals
        for (k, f) in rplan.flips.iter().enumerate() {
            if let Some([a, b]) = f.regrasp.squeeze_off {
                eprintln!(
                    "[trace] flip {}: reorientation grasp's squeeze line {:.1}/{:.1}° off the model's contact normals",
                    k + 1,
                    a.to_degrees(),
                    b.to_degrees()
                );
            }
        }
    }
    let zone = ZoneScene {
        scene: &scene,
        ground: zone_ground,
    };
    let mut notes = Vec::new();
    let mut template = None;
    let mut planned_rest = None;
    for (k, flip) in rplan.flips.iter().enumerate() {
        let label = if n_flips > 1 {
            format!("flip {} of {n_flips}: ", k + 1)
        } else {
            String::new()
        };
        match execute_flip(
            ctx,
            inv,
            flip,
            k,
            &zone,
            &mut template,
            &mut planned_rest,
            p,
            rec,
            timer,
        ) {
            Ok(note) => notes.push(note),
            Err(why) => {
                let mut note = format!("{label}{why}");
                if p.clear_zone {
                    note +=
                        &clear_after_failure(ctx, inv, start_c, zone_xy, ground_z, p, rec, timer);
                }
                return FlipResult {
                    planned_rest,
                    ..failed(note)
                };
            }
        }
    }
    FlipResult {
        flipped: true,
        note: notes.join("; then "),
        planned_rest,
    }
}

/// Margin around a stone's horizontal extent that must be free of other stones at a zone
/// spot ([`free_zone_spot`]), m.
pub const ZONE_FREE_MARGIN: f64 = 0.3;
/// A zone-check scan point this far above the spot's fitted ground counts as a stone, m.
pub const ZONE_FREE_HEIGHT: f64 = 0.15;
/// A zone spot with this many stone points ([`ZONE_FREE_HEIGHT`]) is occupied.
pub const ZONE_FREE_POINTS: usize = 10;
/// Most height difference of another zone spot's fitted ground from the mapped ground
/// plane that [`free_zone_spot`] accepts (reorient plans on that plane), m.
pub const ZONE_SPOT_STEP: f64 = 0.1;
/// Other zone spots [`free_zone_spot`] tries when the configured one is occupied: turns of
/// the zone about the chassis (degrees, same distance) and radial shifts (m, same turn).
pub const ZONE_SPOT_TURNS: [f64; 6] = [12.0, -12.0, 24.0, -24.0, 36.0, -36.0];
/// See [`ZONE_SPOT_TURNS`].
pub const ZONE_SPOT_SHIFTS: [f64; 2] = [-0.8, 0.8];
/// Offset of the zone check scan's noise stream from the robot's scan counter, so that the
/// check draws no noise from the stream every other scan of the mission uses.
const ZONE_SCAN_STREAM: u64 = 1 << 40;

/// How a zone spot looks in the zone check's scan: the points of other stones on it and
/// its fitted ground height at the spot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpotView {
    /// Scan points higher than [`ZONE_FREE_HEIGHT`] over the fitted ground within the
    /// stone's radius plus [`ZONE_FREE_MARGIN`] of the spot.
    pub stone_points: usize,
    /// The fitted ground's height at the spot, m (`None`: too few points to fit).
    pub ground_z: Option<f64>,
}

/// Looks at one zone spot `(x, y)` in `scan` (robot's points, the flipped stone's own
/// points removed): fits the ground (least squares z = a x + b y + c over the points within
/// `radius + 0.5` m, three times keeping the points less than 5 cm over the fit) and counts
/// the points within `radius` that stand more than [`ZONE_FREE_HEIGHT`] over it.
pub fn view_spot(scan: &[Point3<f64>], spot: [f64; 2], radius: f64) -> SpotView {
    let d = |q: &Point3<f64>| (q.x - spot[0]).hypot(q.y - spot[1]);
    let mut ground: Vec<Point3<f64>> = scan
        .iter()
        .filter(|q| d(q) <= radius + 0.5)
        .copied()
        .collect();
    let mut plane = None;
    for _ in 0..3 {
        if ground.len() < 10 {
            break;
        }
        let (mut m, mut r) = (nalgebra::Matrix3::<f64>::zeros(), Vector3::zeros());
        for q in &ground {
            let a = Vector3::new(q.x - spot[0], q.y - spot[1], 1.0);
            m += a * a.transpose();
            r += a * q.z;
        }
        let Some(c) = m.lu().solve(&r) else {
            break;
        };
        plane = Some(c);
        let above = |q: &Point3<f64>| q.z - (c.x * (q.x - spot[0]) + c.y * (q.y - spot[1]) + c.z);
        ground.retain(|q| above(q) < 0.05);
    }
    let Some(c) = plane else {
        return SpotView {
            stone_points: 0,
            ground_z: None,
        };
    };
    let stone_points = scan
        .iter()
        .filter(|q| d(q) <= radius)
        .filter(|q| q.z - (c.x * (q.x - spot[0]) + c.y * (q.y - spot[1]) + c.z) > ZONE_FREE_HEIGHT)
        .count();
    SpotView {
        stone_points,
        ground_z: Some(c.z),
    }
}

/// The zone spots [`free_zone_spot`] tries, in order: `zone`, then `zone` turned about the
/// site origin (HEAP's chassis) by [`ZONE_SPOT_TURNS`], then shifted along its radius by
/// [`ZONE_SPOT_SHIFTS`].
pub fn zone_spots(zone: [f64; 2]) -> Vec<[f64; 2]> {
    let r = zone[0].hypot(zone[1]);
    let a = zone[1].atan2(zone[0]);
    let mut out = vec![zone];
    for t in ZONE_SPOT_TURNS {
        let b = a + t.to_radians();
        out.push([r * b.cos(), r * b.sin()]);
    }
    for s in ZONE_SPOT_SHIFTS {
        out.push([(r + s) * a.cos(), (r + s) * a.sin()]);
    }
    out
}

/// (session 22) The flipping-zone spot to use for `inv`: HEAP scans the zone with its cabin
/// LiDARs (what the machine sees, not the simulator's truth; the scan is not merged into the
/// map, and its noise is drawn from a stream of its own), removes the stone's own points
/// (it may lie in the zone after an earlier try), and takes the configured `zone` when no
/// other stone lies within the stone's horizontal radius plus [`ZONE_FREE_MARGIN`];
/// otherwise the first free spot of [`zone_spots`] whose ground is within
/// [`ZONE_SPOT_STEP`] of `ground_z` and that HEAP reaches ([`zone_reach_score`] > 0).
///
/// # Errors
/// The scan failed, or every spot is occupied, uneven or out of reach (the reason names
/// the configured spot's stone points).
pub fn free_zone_spot(
    ctx: &mut Ctx<'_>,
    inv: &InventoryStone,
    zone: [f64; 2],
    ground_z: f64,
) -> Result<[f64; 2], String> {
    let own: Vec<Point3<f64>> = inv.samples.iter().map(|q| inv.t_map_model * q).collect();
    let radius = footprint(inv).1 + ZONE_FREE_MARGIN;
    let centre = Point3::new(zone[0], zone[1], ground_z);
    let scans = ctx.robot.scans;
    ctx.robot.scans = scans.wrapping_add(ZONE_SCAN_STREAM);
    let scan = ctx.robot.local_scan(ctx.world, &centre, 3.5);
    ctx.robot.scans = scans;
    let scan = scan.map_err(|e| format!("flip zone check: scan: {e}"))?;
    let scan: Vec<Point3<f64>> = match icp_slam::PointTree::new(&own) {
        Ok(t) => scan
            .into_iter()
            .filter(|q| t.nearest(q).1.sqrt() > 0.15)
            .collect(),
        Err(_) => scan,
    };
    let first = view_spot(&scan, zone, radius);
    let trace = mission_sim::field::trace_enabled();
    if first.stone_points < ZONE_FREE_POINTS {
        return Ok(zone);
    }
    let mut tried = Vec::new();
    for spot in zone_spots(zone).into_iter().skip(1) {
        let v = view_spot(&scan, spot, radius);
        let even = v
            .ground_z
            .is_some_and(|z| (z - ground_z).abs() <= ZONE_SPOT_STEP);
        let free = v.stone_points < ZONE_FREE_POINTS;
        let reach = free && even && zone_reach_score(&mut ctx.robot.rig, spot, ground_z, 0.5) > 0;
        tried.push(format!(
            "({:.2}, {:.2}) {} points{}",
            spot[0],
            spot[1],
            v.stone_points,
            if !even {
                ", uneven"
            } else if free && !reach {
                ", out of reach"
            } else {
                ""
            }
        ));
        if free && even && reach {
            if trace {
                eprintln!(
                    "[trace] flip zone check: ({:.2}, {:.2}) occupied ({} stone points within {radius:.2} m); using {}",
                    zone[0],
                    zone[1],
                    first.stone_points,
                    tried.join("; ")
                );
            }
            ctx.progress.note(&format!(
                "flip zone ({:.2}, {:.2}) occupied ({} stone points): set down at ({:.2}, {:.2})",
                zone[0], zone[1], first.stone_points, spot[0], spot[1]
            ));
            return Ok(spot);
        }
    }
    Err(format!(
        "flipping zone occupied: ({:.2}, {:.2}) has {} stone points within {radius:.2} m, and no other spot is free, even and reachable ({})",
        zone[0],
        zone[1],
        first.stone_points,
        tried.join("; ")
    ))
}

/// The stone's believed footprint: the horizontal centre of its model samples at
/// `inv.t_map_model`, and their largest horizontal distance from it.
fn footprint(inv: &InventoryStone) -> (Point3<f64>, f64) {
    let own: Vec<Point3<f64>> = inv.samples.iter().map(|q| inv.t_map_model * q).collect();
    let n = own.len().max(1) as f64;
    let c = Point3::from(own.iter().fold(Vector3::zeros(), |a, q| a + q.coords) / n);
    let r = own
        .iter()
        .map(|q| (q.x - c.x).hypot(q.y - c.y))
        .fold(0.0, f64::max);
    (c, r)
}

/// A failed flip's stone counts as lying in the zone ([`FlipParams::clear_zone`]) when its
/// believed centre is this close to the zone spot the flip used (horizontally), m.
pub const CLEAR_NEAR: f64 = 1.5;
/// (session 23, after the dev runs) A failed flip's stone counts as carried into the zone
/// when its believed centre moved more than this from where it lay before the flip, m.
pub const CLEAR_MOVED: f64 = 0.5;
/// Least horizontal distance of a [`clear_spots`] spot from the zone spot beyond the
/// stone's own footprint radius, m: the zone check ([`free_zone_spot`]) looks within the
/// next stone's radius (up to about 1 m) plus [`ZONE_FREE_MARGIN`].
pub const CLEAR_GAP: f64 = 1.5;
/// Turns about the chassis (degrees from the zone's direction) of the [`clear_spots`]:
/// on the zone's side of the machine only, the wall lies on the other side.
pub const CLEAR_TURNS: [f64; 12] = [
    20.0, -20.0, 30.0, -30.0, 40.0, -40.0, 50.0, -50.0, 60.0, -60.0, 70.0, -70.0,
];
/// Radial offsets (m) from the zone's distance of the [`clear_spots`].
pub const CLEAR_SHIFTS: [f64; 3] = [0.0, 0.9, -0.6];
/// Nearest and farthest distance from the chassis of a [`clear_spots`] spot, m.
pub const CLEAR_RADII: [f64; 2] = [3.4, 7.0];
/// Most [`clear_spots`] spots [`clear_zone`] looks at (each a cabin scan).
pub const CLEAR_LOOKS: usize = 12;
/// Most picks [`clear_zone`] plans towards different spots when a pick fails at planning
/// (no grasp, or none reachable at the spot).
pub const CLEAR_PICKS: usize = 3;

/// (session 23) Where [`clear_zone`] may put a stone of footprint radius `radius` that lies
/// in the zone spot `zone`: the zone turned about the chassis by [`CLEAR_TURNS`] and moved
/// along its radius by [`CLEAR_SHIFTS`], within [`CLEAR_RADII`] of the chassis and at least
/// `radius +` [`CLEAR_GAP`] from `zone`. Spots as far from every other zone spot
/// ([`zone_spots`]) come first, then by distance from `zone` (the shortest carry).
pub fn clear_spots(zone: [f64; 2], radius: f64) -> Vec<[f64; 2]> {
    let r = zone[0].hypot(zone[1]);
    let a = zone[1].atan2(zone[0]);
    let others = zone_spots(zone);
    let dist = |p: &[f64; 2], q: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let mut out: Vec<(bool, f64, [f64; 2])> = Vec::new();
    for t in CLEAR_TURNS {
        for s in CLEAR_SHIFTS {
            let (rr, b) = (r + s, a + t.to_radians());
            if !(CLEAR_RADII[0]..=CLEAR_RADII[1]).contains(&rr) {
                continue;
            }
            let q = [rr * b.cos(), rr * b.sin()];
            let d = dist(&q, &zone);
            if d < radius + CLEAR_GAP {
                continue;
            }
            let blocks = others[1..].iter().any(|o| dist(&q, o) < radius + CLEAR_GAP);
            out.push((blocks, d, q));
        }
    }
    out.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
    out.into_iter().map(|(_, _, q)| q).collect()
}

/// [`clear_zone`] when the failed flip left the stone lying in the zone: not held, its
/// believed centre within [`CLEAR_NEAR`] of `zone` and more than [`CLEAR_MOVED`] from
/// `start` (where it lay before the flip: a stock stone near a turned zone spot whose pick
/// for the zone failed is left alone). Returns the note to append to the flip's reason
/// (empty when the stone is not in the zone).
#[allow(clippy::too_many_arguments)]
fn clear_after_failure(
    ctx: &mut Ctx<'_>,
    inv: &mut InventoryStone,
    start: Point3<f64>,
    zone: [f64; 2],
    ground_z: f64,
    p: &FlipParams,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> String {
    let (c, _) = footprint(inv);
    if ctx.world.carried.is_some()
        || (c.x - zone[0]).hypot(c.y - zone[1]) > CLEAR_NEAR
        || (c.x - start.x).hypot(c.y - start.y) <= CLEAR_MOVED
    {
        return String::new();
    }
    let note = match clear_zone(ctx, inv, zone, ground_z, p, rec, timer) {
        Ok(n) => format!("; zone cleared: {n}"),
        Err(e) => format!("; zone not cleared: {e}"),
    };
    if mission_sim::field::trace_enabled() {
        eprintln!("[trace] flip{note}");
    }
    ctx.progress.note(note.trim_start_matches("; "));
    note
}

/// (session 23, [`FlipParams::clear_zone`]) Carries a stone that a failed flip left in the
/// flipping zone spot `zone` out of it: looks at the [`clear_spots`] with the cabin LiDARs
/// (the zone check's own noise stream, the stone's own points removed; free, and even as in
/// [`free_zone_spot`]), picks the stone with the spot as the pick's place (grasp2jaw's
/// grasps checked there, HEAP's reach at both ends), sets it down guarded at its present
/// orientation moved onto the spot, re-localises it there and rescans both places into the
/// map. `inv.t_map_model` follows the stone (the re-localised pose, else the best guess).
/// Returns where it went.
///
/// # Errors
/// No spot is free, even and reachable, the pick failed, or the set-down failed; the
/// reason says which (the stone is then where the robot last believed it).
#[allow(clippy::too_many_arguments)]
pub fn clear_zone(
    ctx: &mut Ctx<'_>,
    inv: &mut InventoryStone,
    zone: [f64; 2],
    ground_z: f64,
    p: &FlipParams,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<String, String> {
    let (c0, radius) = footprint(inv);
    let own: Vec<Point3<f64>> = inv.samples.iter().map(|q| inv.t_map_model * q).collect();
    let own_tree = icp_slam::PointTree::new(&own).ok();
    let look = radius + ZONE_FREE_MARGIN;
    let mut looked = Vec::new();
    let mut picks = 0;
    let samples = inv.samples.clone();
    for spot in clear_spots(zone, radius).into_iter().take(CLEAR_LOOKS) {
        let centre = Point3::new(spot[0], spot[1], ground_z);
        let scans = ctx.robot.scans;
        ctx.robot.scans = scans.wrapping_add(ZONE_SCAN_STREAM);
        let scan = ctx.robot.local_scan(ctx.world, &centre, look + 0.6);
        ctx.robot.scans = scans;
        let scan = scan.map_err(|e| format!("scan: {e}"))?;
        let scan: Vec<Point3<f64>> = match &own_tree {
            Some(t) => scan
                .into_iter()
                .filter(|q| t.nearest(q).1.sqrt() > 0.15)
                .collect(),
            None => scan,
        };
        let v = view_spot(&scan, spot, look);
        let Some(g) = v
            .ground_z
            .filter(|z| (z - ground_z).abs() <= ZONE_SPOT_STEP)
        else {
            looked.push(format!("({:.2}, {:.2}) uneven", spot[0], spot[1]));
            continue;
        };
        if v.stone_points >= ZONE_FREE_POINTS {
            looked.push(format!(
                "({:.2}, {:.2}) {} points",
                spot[0], spot[1], v.stone_points
            ));
            continue;
        }
        // the stone as it rests now, moved onto the spot's ground
        let t_dest =
            Translation3::new(spot[0] - c0.x, spot[1] - c0.y, g - ground_z) * inv.t_map_model;
        let dest_c = Point3::new(spot[0], spot[1], g);
        let scene: Vec<Point3<f64>> = crop_sphere(&ctx.robot.map, &dest_c, 3.0)
            .into_iter()
            .filter(|q| q.z > g + 0.08)
            .collect();
        let dest_ground = Plane::new(Vector3::z(), dest_c).map_err(|e| e.to_string())?;
        let mut object = inv.object.clone();
        let mut t_pick = inv.t_map_model;
        let (end, grasp) = ctx
            .pick(
                &mut object,
                &mut t_pick,
                &samples,
                Some((&t_dest, &scene, &[][..], dest_ground)),
                inv.mass,
                rec,
                timer,
            )
            .map_err(|e| format!("pick: {e}"))?;
        inv.t_map_model = t_pick;
        picks += 1;
        let g0 = match (end, grasp) {
            (_, Some(g0)) => g0,
            (PickEnd::Failed(why), None) if planning_failure(&why) && picks < CLEAR_PICKS => {
                looked.push(format!("({:.2}, {:.2}) pick: {why}", spot[0], spot[1]));
                continue;
            }
            (PickEnd::Failed(why), None) => {
                return Err(format!(
                    "pick towards ({:.2}, {:.2}): {why}",
                    spot[0], spot[1]
                ));
            }
            (PickEnd::Held, None) => return Err("pick: no grasp".into()),
        };
        let (t_release, held, guess) = held_set_down(p, &g0, &t_pick, &t_dest, &samples);
        let put = timer.time("flip", || set_down_guarded(ctx, &t_release, &held));
        inv.t_map_model = guess;
        let stopped = match put {
            Ok(s) => s,
            Err(e) => return Err(format!("set-down at ({:.2}, {:.2}): {e}", spot[0], spot[1])),
        };
        // re-localise where it was set down: ground points cut, the fit must rest on the
        // spot's ground and lie within 1 m of the guess
        let gc = Point3::from(guess.translation.vector);
        let found = ctx
            .robot
            .local_scan(ctx.world, &gc, 1.5)
            .ok()
            .and_then(|mut scan| {
                scan.retain(|q| q.z > g + ZONE_GROUND_CUT);
                let accept = |t: &Isometry3<f64>| {
                    let low = samples
                        .iter()
                        .map(|q| (t * q).z)
                        .fold(f64::INFINITY, f64::min);
                    low < g + ZONE_REST_GAP
                        && low > g - 0.05
                        && (t.translation.vector - guess.translation.vector).norm() < 1.0
                };
                ctx.robot
                    .relocalize(&samples, &scan, &guess)
                    .filter(|(t, _)| accept(t))
                    .or_else(|| {
                        ctx.robot
                            .relocalize_multistart(&samples, &scan, &guess, accept)
                    })
                    .map(|r| r.0)
            });
        if let Some(t) = found {
            inv.t_map_model = t;
        }
        // the map: the stone's old place and its new one rescanned
        let (c1, _) = footprint(inv);
        for at in [c0, c1] {
            ctx.robot.map.retain(|q| (q - at).norm() > 1.2);
            if let Ok(scan) = ctx.robot.local_scan(ctx.world, &at, 1.5) {
                ctx.robot.map.extend(scan);
            }
        }
        return Ok(format!(
            "carried to ({:.2}, {:.2}){}{}{}",
            c1.x,
            c1.y,
            if found.is_some() {
                ", re-localised"
            } else {
                ", not re-localised (the guess kept)"
            },
            stopped
                .map(|s| format!(", set-down stopped early: {s}"))
                .unwrap_or_default(),
            if looked.is_empty() {
                String::new()
            } else {
                format!(" (passed over {})", looked.join("; "))
            }
        ));
    }
    Err(format!(
        "no free, even, reachable spot outside the zone ({})",
        looked.join("; ")
    ))
}

/// The flipping zone's mapped points (ground removed) and ground plane.
struct ZoneScene<'a> {
    scene: &'a [Point3<f64>],
    ground: Plane,
}

/// How far the cabin turns to either side of the stone for the zone's side views
/// ([`FlipParams::zone_side_views`]), degrees.
const ZONE_SIDE_VIEW: f64 = 35.0;

/// Height above the zone's ground below which [`FlipParams::zone_ground_cut`] drops rescan
/// points, m.
pub const ZONE_GROUND_CUT: f64 = 0.05;

/// Most turn from the expected pose of a single-start zone fit that
/// [`FlipParams::zone_prior_first`] takes, degrees.
pub const ZONE_PRIOR_TURN: f64 = 30.0;

/// Most height of a zone fit's lowest model point above the zone's ground that
/// [`FlipParams::zone_rest_fit`] accepts, m.
pub const ZONE_REST_GAP: f64 = 0.06;

/// Horizontal shift of the extra starts of [`FlipParams::zone_prior_shifts`], m.
pub const ZONE_PRIOR_SHIFT: f64 = 0.12;

/// How far [`FlipParams::zone_clear_lift`] raises the TCP before the rescan, m.
pub const ZONE_CLEAR_LIFT: f64 = 1.0;

/// Most rotation (about any axis) by which a stone may rest off the planned pose after
/// the first of two flips for the second flip's plan still to be executed, rad. A yaw about
/// the vertical is taken up by moving the second flip's sequence with the stone.
const SECOND_FLIP_TILT: f64 = 0.17;

/// A zone set-down with the zone pick's grasp `g0` of the stone believed at `t_pick`, its
/// model to end at `t_dest`: the release TCP pose (5 cm above the destination), the model
/// `samples` in the TCP frame (for the guarded motion's checks) and the model pose the
/// release leaves as the best guess. With [`FlipParams::setdown_shift`] the stone is taken
/// as held (session 20): grasp2jaw's coupled-closing model pushes it by the grasp's closing
/// shift along the TCP's y axis before both jaws touch.
fn held_set_down(
    p: &FlipParams,
    g0: &grasp2jaw::RankedGrasp,
    t_pick: &Isometry3<f64>,
    t_dest: &Isometry3<f64>,
    samples: &[Point3<f64>],
) -> (Isometry3<f64>, Vec<Point3<f64>>, Isometry3<f64>) {
    let t_object_tcp0 = t_pick.inverse() * g0.t_map_tcp_pick;
    let t_object_tcp0 = if p.setdown_shift {
        t_object_tcp0 * Translation3::new(0.0, -g0.closing_shift, 0.0)
    } else {
        t_object_tcp0
    };
    let t_dest_tcp = t_dest * t_object_tcp0;
    let t_release = Isometry3::from_parts(
        Translation3::from(t_dest_tcp.translation.vector + Vector3::z() * 0.05),
        t_dest_tcp.rotation,
    );
    let held = samples
        .iter()
        .map(|q| t_object_tcp0.inverse() * q)
        .collect();
    let guess = Isometry3::from_parts(
        Translation3::from((t_release * t_object_tcp0.inverse()).translation.vector),
        t_dest.rotation,
    );
    (t_release, held, guess)
}

/// Executes flip `k` of a plan on the stone `inv`: for the first flip (or a later one whose
/// moved sequence HEAP cannot reach) an ordinary pick and set-down at the sequence's zone
/// pose and a re-localisation; then the reorientation grasp, lift, rotate, place, release,
/// settle and re-localisation (`inv.t_map_model` updated). `template`: the zone pick's
/// grasp, whose parameters the reorientation grasp takes (set by the first zone pick).
/// `planned_rest`: set to the planned rest pose once the stone is released. Returns a note,
/// or why it failed.
#[allow(clippy::too_many_arguments)]
fn execute_flip(
    ctx: &mut Ctx<'_>,
    inv: &mut InventoryStone,
    flip: &reorient::PlannedFlip,
    k: usize,
    zone: &ZoneScene<'_>,
    template: &mut Option<grasp2jaw::RankedGrasp>,
    planned_rest: &mut Option<Isometry3<f64>>,
    p: &FlipParams,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<String, String> {
    let seq = &flip.sequence;
    let samples = inv.samples.clone();
    let ground_z = zone.ground.offset / zone.ground.normal.z.max(0.1);
    // scoring and tracing only, never the robot's input: the stone's true model pose
    let truth_id = crate::find_stone(&ctx.world.site, &rec.name).zip(inv.truth_stone_model);
    let relocate_fit = |ctx: &mut Ctx<'_>, guess: &Isometry3<f64>, timer: &mut StageTimer| {
        let c = Point3::from(guess.translation.vector);
        let mut scan = timer
            .time("rescan", || ctx.robot.local_scan(ctx.world, &c, 1.5))
            .ok()?;
        if p.zone_side_views {
            let y0 = ctx.robot.yaw_of(&c);
            let side = ZONE_SIDE_VIEW.to_radians();
            let yaws: Vec<f64> = [-side, side]
                .iter()
                .flat_map(|s| (-2..=2).map(move |k| y0 + s + k as f64 * 2.5f64.to_radians()))
                .collect();
            if let Ok(more) = timer.time("rescan", || {
                ctx.robot.swing(ctx.world, &yaws, Some((c, 1.5)))
            }) {
                scan.extend(crop_sphere(&more, &c, 1.5));
            }
        }
        if p.zone_ground_cut {
            scan.retain(|q| q.z > ground_z + ZONE_GROUND_CUT);
        }
        if !p.zone_multistart {
            return ctx.robot.relocalize(&samples, &scan, guess).map(|r| r.0);
        }
        // a stone set down or flipped in the zone may have rolled: ICP from the guess and
        // from the 23 turns of the model's principal box; a fit deep in the zone's ground or
        // more than 1 m from the guess is dropped
        let accept = |t: &Isometry3<f64>| {
            let low = samples
                .iter()
                .map(|q| (t * q).z)
                .fold(f64::INFINITY, f64::min);
            let deepest = if p.zone_ground_cut { 0.05 } else { 0.1 };
            // a stone that was set down or flipped rests on the zone's ground
            let resting = !p.zone_rest_fit || low < ground_z + ZONE_REST_GAP;
            resting
                && low > ground_z - deepest
                && (t.translation.vector - guess.translation.vector).norm() < 1.0
        };
        if mission_sim::field::trace_enabled() {
            trace_single_fit(ctx, &samples, &scan, guess, ground_z);
        }
        let prior_fit = |g: &Isometry3<f64>| {
            ctx.robot.relocalize(&samples, &scan, g).filter(|(t, _)| {
                accept(t) && t.rotation.angle_to(&guess.rotation) < ZONE_PRIOR_TURN.to_radians()
            })
        };
        if p.zone_prior_first {
            if let Some((t, _)) = prior_fit(guess) {
                return Some(t);
            }
            // (session 18) the guess moved horizontally: a set-down from the hand lands the
            // stone up to ~0.2 m from where the in-hand pose put it
            if p.zone_prior_shifts {
                // the stone rests on the zone's ground: the expected pose lowered or raised
                // until its lowest model point is on it, then moved horizontally
                let low = samples
                    .iter()
                    .map(|q| (guess * q).z)
                    .fold(f64::INFINITY, f64::min);
                let grounded = Translation3::new(0.0, 0.0, ground_z - low) * guess;
                let best = (0..9)
                    .filter_map(|k| {
                        let a = k as f64 * std::f64::consts::FRAC_PI_4;
                        let r = if k == 0 { 0.0 } else { ZONE_PRIOR_SHIFT };
                        let d = Vector3::new(a.cos(), a.sin(), 0.0) * r;
                        prior_fit(&(Translation3::from(d) * grounded))
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((t, _)) = best {
                    return Some(t);
                }
            }
        }
        ctx.robot
            .relocalize_multistart(&samples, &scan, guess, accept)
            .map(|r| r.0)
    };
    let relocate = |ctx: &mut Ctx<'_>, guess: &Isometry3<f64>, timer: &mut StageTimer| {
        let fit = relocate_fit(ctx, guess, timer);
        if mission_sim::field::trace_enabled()
            && let Some((id, t_sm)) = truth_id
            && let Ok(t_s) = ctx.world.site.stone_pose(id)
        {
            let t_true = t_s * t_sm;
            let err = |t: &Isometry3<f64>| {
                format!(
                    "{:.0}° / {:.2} m",
                    t.rotation.angle_to(&t_true.rotation).to_degrees(),
                    (t.translation.vector - t_true.translation.vector).norm()
                )
            };
            eprintln!(
                "[trace] flip zone fit: guess vs truth {}, fit vs truth {}",
                err(guess),
                fit.as_ref().map_or_else(|| "none".into(), err)
            );
        }
        fit
    };
    // the TCP poses of the sequence moved with the stone (delta: planned zone pose to the
    // re-localised one)
    let moved_tcp =
        |delta: &Isometry3<f64>, s: &reorient::FlipStep| delta * s.t_world_tcp * t_reorient_tcp();
    let arm_steps = |s: &&reorient::FlipStep| {
        matches!(
            s.kind,
            StepKind::PreGrasp
                | StepKind::Grasp
                | StepKind::Lift
                | StepKind::Rotate(_)
                | StepKind::Place
                | StepKind::Retreat
        )
    };
    // a later flip starts where the earlier one left the stone, in the zone: its sequence
    // is moved there when that differs from the plan by a turn about the vertical only and
    // HEAP reaches every moved pose; otherwise the stone is picked and set down first
    let mut in_place = None;
    if k > 0 && template.is_some() {
        let now = inv.t_map_model;
        let delta = now * seq.t_world_zone.inverse();
        let up = delta.rotation * Vector3::z();
        let tilt = up.z.clamp(-1.0, 1.0).acos();
        if tilt <= SECOND_FLIP_TILT
            && seq
                .steps
                .iter()
                .filter(arm_steps)
                .all(|s| ctx.robot.rig.reachable(&moved_tcp(&delta, s)))
        {
            in_place = Some(now);
        } else if mission_sim::field::trace_enabled() {
            eprintln!(
                "[trace] flip {}: stone {:.0}° off the planned zone pose (tilt {:.0}°); pick and set down first",
                k + 1,
                delta.rotation.angle().to_degrees(),
                tilt.to_degrees()
            );
        }
    }
    let t_zone = match in_place {
        Some(t) => t,
        None => {
            // ---- 1. ordinary pick and set-down in the zone
            let mut object = inv.object.clone();
            let mut t_pick = inv.t_map_model;
            // the zone as the pick's place: grasp2jaw's hypotheses are made where the stone
            // will be set down (open ground) and checked at the pick, and HEAP's reach is
            // checked at both
            let zone_site = (&seq.t_world_zone, zone.scene, &[][..], zone.ground);
            let mut zone_note = String::new();
            let (mut end, mut grasp) = (PickEnd::Failed("no zone pick".into()), None);
            if p.zone_place {
                (end, grasp) = ctx
                    .pick(
                        &mut object,
                        &mut t_pick,
                        &samples,
                        Some(zone_site),
                        inv.mass,
                        rec,
                        timer,
                    )
                    .map_err(|e| format!("flip: pick for the zone: {e}"))?;
            }
            // a planning failure (nothing was tried) falls back to the plain pick where it lies
            if let PickEnd::Failed(why) = &end
                && grasp.is_none()
                && (!p.zone_place || planning_failure(why))
            {
                if p.zone_place {
                    zone_note = format!(" (with the zone as place: {why})");
                }
                (end, grasp) = ctx
                    .pick(
                        &mut object,
                        &mut t_pick,
                        &samples,
                        None,
                        inv.mass,
                        rec,
                        timer,
                    )
                    .map_err(|e| format!("flip: pick for the zone: {e}{zone_note}"))?;
            }
            inv.t_map_model = t_pick;
            let Some(g0) = grasp else {
                let why = match end {
                    PickEnd::Failed(r) => r,
                    PickEnd::Held => "no grasp".into(),
                };
                return Err(format!("flip: pick for the zone: {why}{zone_note}"));
            };
            let (t_release, held, guess) =
                held_set_down(p, &g0, &t_pick, &seq.t_world_zone, &samples);
            *template = Some(g0);
            // (session 22, always on) a guarded set-down: the arm stops where the carried
            // stone meets a stone lying in the zone
            let put = timer.time("flip", || set_down_guarded(ctx, &t_release, &held));
            if let Ok(Some(why)) = &put {
                ctx.progress
                    .note(&format!("flip zone set-down stopped early: {why}"));
            }
            let Some(t) = relocate(ctx, &guess, timer) else {
                // the stone is somewhere near the zone; keep the best guess
                inv.t_map_model = guess;
                return Err(format!(
                    "flip: stone not re-localised in the zone{}",
                    put.err().map(|e| format!(" ({e})")).unwrap_or_default()
                ));
            };
            t
        }
    };
    inv.t_map_model = t_zone;
    // ---- 2. the reorientation grasp, lift, rotate, place, release
    let delta = t_zone * seq.t_world_zone.inverse();
    let tcp = |s: &reorient::FlipStep| moved_tcp(&delta, s);
    if mission_sim::field::trace_enabled() {
        // (session 19) which steps HEAP's IK still reaches once the sequence is moved with
        // the re-localised stone (reorient checked them at the planned zone pose)
        let reach: Vec<String> = seq
            .steps
            .iter()
            .filter(arm_steps)
            .map(|s| {
                let ok = ctx.robot.rig.reachable(&tcp(s));
                format!("{:?} {}", s.kind, if ok { "y" } else { "n" })
            })
            .collect();
        eprintln!(
            "[trace] flip {}: zone pose {:.0}° / {:.2} m from the planned one; moved steps reachable: {}",
            k + 1,
            delta.rotation.angle().to_degrees(),
            (t_zone.translation.vector - seq.t_world_zone.translation.vector).norm(),
            reach.join(", ")
        );
    }
    // (session 20) the carry after the reorientation grasp (lift, rotation, place, retreat):
    // moved with the stone, or, when HEAP does not reach one of the moved poses, the
    // planned poses reorient checked (the stone is held the same way, so it is carried
    // onto the planned rest pose; the lift starts up to |delta| beside the grasp)
    let carry_step = |s: &reorient::FlipStep| {
        matches!(
            s.kind,
            StepKind::Lift | StepKind::Rotate(_) | StepKind::Place | StepKind::Retreat
        )
    };
    let planned_tcp = |s: &reorient::FlipStep| s.t_world_tcp * t_reorient_tcp();
    let carry_planned = p.planned_carry
        && seq
            .steps
            .iter()
            .filter(|s| carry_step(s))
            .any(|s| !ctx.robot.rig.reachable(&tcp(s)))
        && seq
            .steps
            .iter()
            .filter(|s| carry_step(s))
            .all(|s| ctx.robot.rig.reachable(&planned_tcp(s)));
    if carry_planned && mission_sim::field::trace_enabled() {
        eprintln!(
            "[trace] flip {}: a moved carry pose is out of reach; carrying along the planned poses",
            k + 1
        );
    }
    let carry = |s: &reorient::FlipStep| {
        if carry_planned {
            planned_tcp(s)
        } else {
            tcp(s)
        }
    };
    let step = |kind: StepKind| seq.steps.iter().find(|s| s.kind == kind);
    let Some(grasp_step) = step(StepKind::Grasp) else {
        return Err("flip: sequence without a grasp step".into());
    };
    let gripper = &ctx.robot.gripper;
    let Some(mut rg) = template.clone() else {
        return Err("flip: no zone pick before the reorientation grasp".into());
    };
    rg.t_map_tcp_pick = tcp(grasp_step);
    rg.opening_angle = gripper.opening_angle_for_aperture(gripper.max_aperture() * 0.9);
    rg.travel = 0.2;
    if mission_sim::field::trace_enabled() {
        // (session 20) where the stone (model samples at the re-localised zone pose) lies
        // in the reorientation grasp's TCP frame: the points inside the jaws' slab
        // (|z| <= half the jaw width, |y| <= half the aperture) and how deep they reach,
        // against the jaw tips' x at the grasp's opening
        let gp = gripper.params();
        let inv_tcp = rg.t_map_tcp_pick.inverse();
        let half_ap = gripper.aperture(rg.opening_angle) / 2.0;
        let inside: Vec<Point3<f64>> = samples
            .iter()
            .map(|q| inv_tcp * (t_zone * q))
            .filter(|q| q.z.abs() <= gp.jaw_width / 2.0 && q.y.abs() <= half_ap)
            .collect();
        let (lo, hi) = inside
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| {
                (a.0.min(q.x), a.1.max(q.x))
            });
        eprintln!(
            "[trace] flip {}: reorientation grasp: {} of {} stone samples inside the jaw slab, x {:.2}..{:.2} m (TCP frame; jaw tips at x {:.2}, palm at {:.2})",
            k + 1,
            inside.len(),
            samples.len(),
            lo,
            hi,
            gripper.tip_x(rg.opening_angle),
            gp.tcp_to_palm
        );
    }
    let level_before = ctx.robot.motion.level_above_goal;
    ctx.robot.motion.level_above_goal = p.zone_level_approach;
    let held = timer.time("flip", || ctx.try_grasp(&rg, inv.mass, rec));
    ctx.robot.motion.level_above_goal = level_before;
    let held = held.map_err(|e| format!("flip: reorientation grasp: {e}"))?;
    if !held.held() {
        if let Some(t) = relocate(ctx, &t_zone, timer) {
            inv.t_map_model = t;
        }
        return Err(format!(
            "flip: reorientation grasp did not hold: {}",
            held.describe()
        ));
    }
    let mut path = vec![ctx.robot.rig.tcp_pose().map_err(|e| format!("flip: {e}"))?];
    path.extend(
        seq.steps
            .iter()
            .filter(|s| {
                matches!(
                    s.kind,
                    StepKind::Lift | StepKind::Rotate(_) | StepKind::Place
                )
            })
            .map(carry),
    );
    // (session 22, always on) the lift, rotation and place with the arm's force limit: a
    // carried stone that meets another stone stops there instead of pushing it
    let moved = timer.time("flip", || {
        move_guarded(ctx, &path, &CarryCheck::default()).map(|_| ())
    });
    let t_release = *path.last().unwrap_or(&path[0]);
    ctx.world
        .release()
        .map_err(|e| format!("flip: release: {e}"))?;
    if let Some(r) = step(StepKind::Retreat) {
        let _ = ctx.plan_and_move(&[t_release, carry(r)], true);
    }
    settle_traced(&mut ctx.world.site, "flipped");
    if p.zone_clear_lift
        && let Ok(here) = ctx.robot.rig.tcp_pose()
    {
        let up = Translation3::new(0.0, 0.0, ZONE_CLEAR_LIFT) * here;
        let lifted = ctx.plan_and_move(&[here, up], true);
        if let Err(e) = lifted
            && mission_sim::field::trace_enabled()
        {
            eprintln!("[trace] flip: raise before the rescan failed: {e}");
        }
    }
    let planned = if carry_planned {
        seq.t_world_final
    } else {
        delta * seq.t_world_final
    };
    *planned_rest = Some(planned);
    let Some(t_final) = relocate(ctx, &planned, timer) else {
        inv.t_map_model = planned;
        return Err(format!(
            "flip: not re-localised after the flip{}",
            moved.err().map(|e| format!(" ({e})")).unwrap_or_default()
        ));
    };
    inv.t_map_model = t_final;
    if let Err(e) = moved {
        return Err(format!(
            "flip: motion broke off ({e}); stone released there"
        ));
    }
    let c = Point3::from(t_final.translation.vector);
    ctx.robot.map.retain(|q| (q - c).norm() > 1.2);
    if let Ok(scan) = ctx.robot.local_scan(ctx.world, &c, 1.5) {
        ctx.robot.map.extend(scan);
    }
    let tilt = (planned.rotation.inverse() * t_final.rotation).angle();
    Ok(format!(
        "flipped by {:.0}°{}, rests {:.0}° from the planned intermediate pose",
        flip.regrasp.flip_angle.to_degrees(),
        if in_place.is_some() {
            " (in place)"
        } else {
            ""
        },
        tilt.to_degrees()
    ))
}

/// Trace only (`MISSION_SIM_TRACE`): the single ICP from `guess` as mission-sim's
/// `relocalize_with` runs it (scan points within 0.2 m of the model at the guess), with what
/// the acceptance tests look at — RMSE (< 0.05 m), inlier ratio (> 0.5), status, the fit's
/// turn and shift from the guess, and its lowest model point above the zone's ground.
fn trace_single_fit(
    ctx: &Ctx<'_>,
    samples: &[Point3<f64>],
    scan: &[Point3<f64>],
    guess: &Isometry3<f64>,
    ground_z: f64,
) {
    let world: Vec<Point3<f64>> = samples.iter().map(|q| guess * q).collect();
    let Ok(tree) = icp_slam::PointTree::new(&world) else {
        return;
    };
    let near: Vec<Point3<f64>> = scan
        .iter()
        .filter(|q| tree.nearest(q).1.sqrt() < 0.2)
        .copied()
        .collect();
    let ground = near.iter().filter(|q| q.z < ground_z + 0.05).count();
    let what = match ctx.robot.icp.refine(&near, samples, &guess.inverse()) {
        Ok(r) => {
            let t = r.transform.inverse();
            let low = samples
                .iter()
                .map(|q| (t * q).z)
                .fold(f64::INFINITY, f64::min);
            format!(
                "rmse {:.3} inliers {:.2} {:?}; turn {:.0}° shift {:.2} m from the guess, lowest point {:+.2} m above the ground",
                r.rmse,
                r.inlier_ratio,
                r.status,
                t.rotation.angle_to(&guess.rotation).to_degrees(),
                (t.translation.vector - guess.translation.vector).norm(),
                low - ground_z
            )
        }
        Err(e) => e.to_string(),
    };
    eprintln!(
        "[trace] flip zone single fit from the guess: {} of {} scan points in the band ({ground} ground): {what}",
        near.len(),
        scan.len()
    );
}

/// grasp2jaw's gripper model as reorient's polyhedral gripper (TCP on the palm face,
/// approach z, closing x, hinge y; [`t_reorient_tcp`] maps grasp2jaw's TCP frame into it):
/// the palm and the two jaw plates as grasp2jaw's prisms with the jaws at the opening
/// where their tips meet (reorient's closed configuration), each hinge at its pivot.
/// reorient's opening `q` is grasp2jaw's opening angle minus
/// [`grasp2jaw::Gripper::min_opening_angle`]; `max_opening` the difference of the two
/// limits.
///
/// # Errors
/// A gripper whose opening range is empty, or one reorient's validation rejects.
pub fn reorient_gripper(g: &grasp2jaw::Gripper) -> Result<GripperGeometry, String> {
    use grasp2jaw::Jaw as Side;
    use nalgebra::UnitQuaternion;
    let t = t_reorient_tcp();
    let closed = g.min_opening_angle();
    let max_opening = g.params().max_opening_angle - closed;
    if !(max_opening.is_finite() && max_opening > 0.0) {
        return Err(format!("gripper opening range {max_opening} rad"));
    }
    let to_reo = |p: &grasp2jaw::Prism| p.vertices().iter().map(|q| t * q).collect::<Vec<_>>();
    let jaw = |side: Side| {
        let hinge = t * g.pivot(side);
        // the tips meet on the closing centre at the closed opening
        let rel = t * Point3::new(g.tip_x(closed), 0.0, 0.0) - hinge;
        // the axis (±y) about which a positive turn moves the tip away from the centre
        let turned = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.1) * rel;
        let axis = if (turned.x - rel.x) * hinge.x > 0.0 {
            Vector3::y_axis()
        } else {
            -Vector3::y_axis()
        };
        reorient::Jaw {
            parts: vec![to_reo(&g.jaw(side, closed))],
            hinge,
            axis,
        }
    };
    let geo = GripperGeometry {
        palm: to_reo(&g.palm()),
        jaws: [jaw(Side::Left), jaw(Side::Right)],
        max_opening,
    };
    geo.validate().map_err(|e| e.to_string())?;
    Ok(geo)
}

/// Whether a failed pick's reason is from planning, before any grasp was tried: no grasp
/// from grasp2jaw, or none of its grasps reachable by HEAP.
fn planning_failure(why: &str) -> bool {
    why.starts_with("no grasp") || why.starts_with("none of ")
}

/// Tool directions [`zone_reach_score`] tries: straight down, and tilted 30°, 60° and 90°
/// from the vertical at 8 azimuths, each with 2 jaw rolls (0° and 90°).
pub const ZONE_TEST_DIRECTIONS: usize = 2 * (1 + 3 * 8);

/// How well HEAP reaches a flipping zone centred at `zone` (x, y, site frame) on ground
/// `ground_z`: the number of test tool directions ([`ZONE_TEST_DIRECTIONS`]) for which
/// heap-model's IK (from the rig's current joints) reaches the grasp pose (TCP 0.35 m above
/// the ground), the pre-grasp (0.5 m back along the tool) and the grasp lifted by `lift`.
/// These are the poses of a flip that reorient checks first (`PreGrasp`, `Grasp`, `Lift`);
/// a zone that scores 0 cannot execute any flip.
pub fn zone_reach_score(
    rig: &mut mission_sim::heap_motion::HeapRig,
    zone: [f64; 2],
    ground_z: f64,
    lift: f64,
) -> usize {
    use nalgebra::{UnitQuaternion, UnitVector3};
    let c = Vector3::new(zone[0], zone[1], ground_z + 0.35);
    let mut dirs = vec![Vector3::z()];
    for tilt in [30f64, 60.0, 90.0] {
        for k in 0..8 {
            let (t, a) = (tilt.to_radians(), k as f64 * std::f64::consts::FRAC_PI_4);
            dirs.push(Vector3::new(t.sin() * a.cos(), t.sin() * a.sin(), t.cos()));
        }
    }
    let mut n = 0;
    for d in dirs {
        // the TCP's x axis points back from the object along the tool
        let Some(r0) = UnitQuaternion::rotation_between(&Vector3::x(), &d) else {
            continue;
        };
        for roll in [0.0, std::f64::consts::FRAC_PI_2] {
            let r = UnitQuaternion::from_axis_angle(&UnitVector3::new_normalize(d), roll) * r0;
            let g = Isometry3::from_parts(Translation3::from(c), r);
            let pre = g * Translation3::new(0.5, 0.0, 0.0);
            let lifted = Translation3::new(0.0, 0.0, lift) * g;
            if rig.reachable(&g) && rig.reachable(&pre) && rig.reachable(&lifted) {
                n += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// A sloped ground (z = 0.1 x + 0.05 y, 5 cm grid) with a 0.6 m stone-like box standing
    /// on it at (1, 1): the spot on the box is occupied, a spot 3 m away is free and its
    /// fitted ground is the slope's height there.
    #[test]
    fn view_spot_sees_a_stone_on_sloped_ground() {
        let z = |x: f64, y: f64| 0.1 * x + 0.05 * y;
        let mut scan = Vec::new();
        for i in -80..=80 {
            for j in -80..=80 {
                let (x, y) = (i as f64 * 0.05, j as f64 * 0.05);
                if (x - 1.0).abs() < 0.3 && (y - 1.0).abs() < 0.3 {
                    // the box's top and a few levels of its sides
                    for k in 1..=6 {
                        scan.push(Point3::new(x, y, z(x, y) + 0.1 * k as f64));
                    }
                } else {
                    scan.push(Point3::new(x, y, z(x, y)));
                }
            }
        }
        let on = view_spot(&scan, [1.0, 1.0], 0.8);
        assert!(on.stone_points >= ZONE_FREE_POINTS, "{on:?}");
        // 0.3 m beside the box's edge the margin still sees it
        let near = view_spot(&scan, [1.0, 2.0], 0.8);
        assert!(near.stone_points >= ZONE_FREE_POINTS, "{near:?}");
        let off = view_spot(&scan, [-2.0, -1.0], 0.8);
        assert_eq!(off.stone_points, 0, "{off:?}");
        let g = off.ground_z.expect("fitted");
        assert!((g - z(-2.0, -1.0)).abs() < 0.01, "{g}");
        // no points: no fit, nothing counted
        let empty = view_spot(&[], [0.0, 0.0], 0.8);
        assert_eq!(empty.ground_z, None);
    }

    #[test]
    fn zone_spots_start_at_the_zone_and_keep_its_distance_when_turned() {
        let zone = [-0.85, -4.42];
        let spots = zone_spots(zone);
        assert_eq!(spots[0], zone);
        assert_eq!(
            spots.len(),
            1 + ZONE_SPOT_TURNS.len() + ZONE_SPOT_SHIFTS.len()
        );
        let r = zone[0].hypot(zone[1]);
        for s in &spots[1..=ZONE_SPOT_TURNS.len()] {
            assert!((s[0].hypot(s[1]) - r).abs() < 1e-9);
            let d = (s[0] - zone[0]).hypot(s[1] - zone[1]);
            assert!(d > 0.9, "{s:?} only {d:.2} m from the zone");
        }
    }

    /// reorient's jaws from [`reorient_gripper`], turned about their hinges by reorient's
    /// opening `q`, are grasp2jaw's jaw prisms at opening angle `min + q` (in reorient's
    /// TCP frame); the palm is grasp2jaw's palm; at `q = 0` the tips meet on the centre.
    #[test]
    fn reorient_gripper_turns_like_grasp2jaws_jaws() {
        let g = grasp2jaw::Gripper::heap();
        let geo = reorient_gripper(&g).unwrap();
        let t = t_reorient_tcp();
        let min = g.min_opening_angle();
        assert!((geo.max_opening - (g.params().max_opening_angle - min)).abs() < 1e-12);
        let palm: Vec<Point3<f64>> = g.palm().vertices().iter().map(|q| t * q).collect();
        assert_eq!(geo.palm, palm);
        for (jaw, side) in geo
            .jaws
            .iter()
            .zip([grasp2jaw::Jaw::Left, grasp2jaw::Jaw::Right])
        {
            for q in [0.0, 0.3, geo.max_opening] {
                let r = UnitQuaternion::from_axis_angle(&jaw.axis, q);
                let ours: Vec<Point3<f64>> = jaw.parts[0]
                    .iter()
                    .map(|v| jaw.hinge + r * (v - jaw.hinge))
                    .collect();
                let theirs = g.jaw(side, min + q).vertices();
                for (a, b) in ours.iter().zip(theirs.iter().map(|v| t * v)) {
                    assert!((a - b).norm() < 1e-9, "{side:?} q {q}: {a} vs {b}");
                }
            }
            // closed: the inner face's tip is on the closing centre, 1.0 m ahead of the palm
            let tip = t * Point3::new(g.tip_x(min), 0.0, 0.0);
            assert!(tip.x.abs() < 1e-9 && tip.z > 0.5, "{tip}");
        }
    }
}
