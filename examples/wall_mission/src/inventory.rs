//! The inventory phase: an initial grasp on each segment, the spin scan, reconstruction and set-
//! down.

use std::path::Path;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::WallStone;
use grasp2jaw::ObjectModel;
use mission_sim::mesh::Mesh;
use mission_sim::progress::Progress;
use mission_sim::report::{StageTimer, StoneRecord};
use mission_sim::site::{Site, StoneId};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::{
    AxisBox, MissionError, ReconSettings, WallMissionConfig, gripper_hole_fill, reconstruct_with,
};
use mission_sim::field::{Ctx, PickEnd, convex_hull_mesh, sample_surface, set_down};
use mission_sim::field::{DENSITY, Robot, World};

/// An inventory stone as the robot knows it.
#[derive(Clone)]
pub struct InventoryStone {
    /// Inventory id.
    pub id: u64,
    /// Reconstructed closed mesh in the model frame (origin at its CoM).
    pub mesh: Mesh,
    /// Estimated pose of the model frame in the map.
    pub t_map_model: Isometry3<f64>,
    /// Estimated mass, kg.
    pub mass: f64,
    /// Surface samples in the model frame (for ICP).
    pub samples: Vec<Point3<f64>>,
    /// The planner's view of it.
    pub wall_stone: WallStone,
    /// The grasp planner's view of it.
    pub object: ObjectModel,
    /// Index in the report's stone list.
    pub record: usize,
    /// Scoring and tracing only, never read by the robot's side: the model frame in the
    /// simulated stone's own frame, taken from the simulator's truth when the stone joined
    /// the inventory (`None` until then).
    pub truth_stone_model: Option<Isometry3<f64>>,
    /// The spin scan in the model frame, thinned to 3 cm (what of the surface was measured;
    /// [`unmeasured_support`](crate::unmeasured_support)); empty for stones without one.
    pub measured: Vec<Point3<f64>>,
    /// The gripper's boxes during the spin scan (axis-aligned bounds, model frame): where
    /// the hole fill is ([`unmeasured_support`](crate::unmeasured_support)'s region).
    pub gripper_boxes_model: Vec<AxisBox>,
}

/// The record among `candidates` whose simulated stone lies nearest (horizontally) to `c`
/// and within 1 m of it.
pub(crate) fn nearest_record(site: &Site, candidates: &[usize], c: &Point3<f64>) -> Option<usize> {
    nearest_record_at(site, candidates, c)
        .filter(|x| x.1 < 1.0)
        .map(|x| x.0)
}

/// As [`nearest_record`] at any distance (report bookkeeping only).
pub(crate) fn nearest_record_any(
    site: &Site,
    candidates: &[usize],
    c: &Point3<f64>,
) -> Option<usize> {
    nearest_record_at(site, candidates, c).map(|x| x.0)
}

/// The nearest record (horizontally) to `c` and its distance, m.
fn nearest_record_at(site: &Site, candidates: &[usize], c: &Point3<f64>) -> Option<(usize, f64)> {
    candidates
        .iter()
        .filter_map(|&k| {
            site.stone_pose(StoneId(k))
                .ok()
                .map(|t| (k, (t.translation.vector - c.coords).xy().norm()))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

pub(crate) fn find_stone(site: &Site, name: &str) -> Option<StoneId> {
    site.stones()
        .iter()
        .position(|s| s.name == name)
        .map(StoneId)
}

/// (session 22) The settle of `site` judged on the stones whose centre of mass lies within
/// `radius` (m, horizontally) of `centre` only: the same windows as
/// [`mission_sim::site::StillParams::default`] (60 steps, 1 cm, 0.02 rad, at most 1200
/// steps), so a stone moving far from a set-down does not keep it stepping. Returns (steps,
/// settled).
pub fn settle_near(site: &mut Site, centre: &Point3<f64>, radius: f64) -> (usize, bool) {
    let p = mission_sim::site::StillParams::default();
    let near: Vec<StoneId> = (0..site.stones().len())
        .map(StoneId)
        .filter(|&id| {
            site.stone_pose(id)
                .is_ok_and(|t| (t.translation.vector - centre.coords).xy().norm() <= radius)
        })
        .collect();
    let r = site.settle_still_of(&p, &near);
    let (steps, settled) = (r.steps, r.settled);
    if mission_sim::field::trace_enabled() {
        eprintln!(
            "[trace] settle near the set-down ({} stones within {radius:.1} m): {steps} steps, settled {settled}",
            near.len()
        );
    }
    (steps, settled)
}

/// (session 22) [`set_down`] with the settle after the release judged near the release
/// pose ([`settle_near`]). A release pose HEAP cannot reach drops the stone from where the
/// arm is and settles the whole site, as [`set_down`] does.
///
/// # Errors
/// As [`set_down`].
pub fn set_down_settle_near(
    ctx: &mut Ctx<'_>,
    t_release: &Isometry3<f64>,
    radius: f64,
) -> Result<(), String> {
    if let Err(e) = ctx.transfer_holding(t_release, &[]) {
        mission_sim::field::drop_where_held(ctx)?;
        return Err(e.into());
    }
    mission_sim::field::release_and_back_off(ctx, t_release)?;
    settle_near(
        &mut ctx.world.site,
        &Point3::from(t_release.translation.vector),
        radius,
    );
    Ok(())
}

/// Inventory of one segment: initial grasp on the segment's hull, pick, spin scan,
/// reconstruction, set down, ICP re-localisation.
#[allow(clippy::too_many_arguments)]
pub(crate) fn inventory_stone(
    world: &mut World,
    robot: &mut Robot,
    next_id: usize,
    progress: &Progress,
    segpts: &[Point3<f64>],
    cfg: &WallMissionConfig,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<Option<InventoryStone>, MissionError> {
    // object model from the segment: hull of the points and their ground projection
    let gz = robot.ground.offset / robot.ground.normal.z.max(0.1);
    let mut hull_pts = segpts.to_vec();
    hull_pts.extend(segpts.iter().map(|p| Point3::new(p.x, p.y, gz)));
    let Some(hull) = convex_hull_mesh(&hull_pts) else {
        rec.reason = Some("segment hull degenerate".into());
        return Ok(None);
    };
    let mp = hull.mass_properties(DENSITY).ok();
    // the hull down to the ground overestimates the volume: expect at least half of it
    let expected_mass = mp.map(|m| m.mass).unwrap_or(0.0) * 0.5;
    let mut object = match ObjectModel::new(
        hull.vertices.clone(),
        hull.triangles.clone(),
        0.04,
        cfg.seed,
    ) {
        Ok(o) => o,
        Err(e) => {
            rec.reason = Some(format!("segment object model: {e}"));
            return Ok(None);
        }
    };
    let mut t_pick = Isometry3::identity();
    let samples = sample_surface(&hull, 0.05);
    // the pick rules tell the stone's own points from its neighbours' by its segment
    robot.pick_own_points = segpts.to_vec();
    // (session 22) the planner's push check for the initial grasp only
    let build_push = (
        robot.grasp_params.push_check,
        robot.grasp_params.push_max_distance,
    );
    if let Some(m) = cfg.inventory_push_check {
        if !(m.is_finite() && m >= 0.0) {
            return Err(MissionError::Input(format!(
                "--inventory-push-check: the longest push must be >= 0 m, got {m}"
            )));
        }
        robot.grasp_params.push_check = true;
        robot.grasp_params.push_max_distance = m;
    }
    let mut ctx = Ctx {
        world,
        robot,
        progress,
    };
    let picked = ctx.pick(
        &mut object,
        &mut t_pick,
        &samples,
        None,
        expected_mass,
        rec,
        timer,
    );
    (
        ctx.robot.grasp_params.push_check,
        ctx.robot.grasp_params.push_max_distance,
    ) = build_push;
    let (end, grasp) = picked?;
    let Some(g) = grasp else {
        if let PickEnd::Failed(r) = end {
            rec.reason = Some(format!("initial grasp: {r}"));
        }
        return Ok(None);
    };
    // ---- spin scan in front of the cabin
    progress.show("inventory", 0, "spin scan");
    let (mut cloud, t_world_tcp_home) = match timer.time("spin_scan", || spin_scan(&mut ctx)) {
        Ok(x) => x,
        Err(e) => {
            rec.reason = Some(format!("spin scan: {e}"));
            set_down(&mut ctx, &g.t_map_tcp_pick).ok();
            return Ok(None);
        }
    };
    // diagnostic: the spin scan (TCP frame) as JSON for `examples/recon_probe.rs`
    if let Ok(dir) = std::env::var("WALL_MISSION_DUMP_SCAN") {
        let pts: Vec<[f64; 3]> = cloud.iter().map(|p| [p.x, p.y, p.z]).collect();
        let boxes: Vec<Vec<[f64; 3]>> = ctx
            .world
            .gripper_body
            .boxes
            .iter()
            .map(|b| b.iter().map(|p| [p.x, p.y, p.z]).collect())
            .collect();
        // the simulator's truth, for diagnosis only: the carried stone's exact mesh in
        // the TCP frame (the robot side never reads it)
        let truth = ctx.world.carried.and_then(|(id, t_tcp_stone)| {
            let s = ctx.world.site.stones().get(id.0)?;
            let v: Vec<[f64; 3]> = s
                .mesh
                .vertices
                .iter()
                .map(|p| {
                    let q = t_tcp_stone * p;
                    [q.x, q.y, q.z]
                })
                .collect();
            Some(serde_json::json!({"name": s.name, "vertices": v, "triangles": s.mesh.triangles}))
        });
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(
            Path::new(&dir).join(format!("scan-{next_id:03}.json")),
            serde_json::json!({"points": pts, "gripper_boxes_tcp": boxes, "truth_tcp": truth})
                .to_string(),
        );
    }
    // ---- reconstruct (TCP frame)
    progress.show("inventory", 0, "reconstruction");
    let mut boxes = ctx.world.gripper_body.boxes.clone();
    // the scan plus the closure of the holes under the jaws and the palm
    // (`gripper_hole_fill`; an assumption, stated in the report notes)
    let filled = |cloud: &[Point3<f64>], boxes: &[[Point3<f64>; 8]], cell: f64| {
        let mut c = cloud.to_vec();
        if cfg.fill_gripper_holes {
            c.extend(gripper_hole_fill(cloud, boxes, cell, cell, 0.2));
        }
        c
    };
    let recon_of = |cloud: &[Point3<f64>], boxes: &[[Point3<f64>; 8]]| {
        let settings = |cell: f64| ReconSettings {
            cell,
            clip_to_scan_hull: cfg.recon_clip_to_scan_hull,
            ..ReconSettings::session9()
        };
        let (c1, c2) = (cfg.recon_cell, cfg.recon_cell * 1.5);
        reconstruct_with(&filled(cloud, boxes, c1), &settings(c1)).or_else(|e1| {
            reconstruct_with(&filled(cloud, boxes, c2), &settings(c2)).or_else(|e2| {
                // last resort: the convex hull of the scan (closed by construction)
                let (hull, mp) = scan_hull(cloud).map_err(|e| format!("{e1}; {e2}; hull: {e}"))?;
                progress.note(&format!(
                    "reconstruction failed ({e1}); convex hull of the scan used"
                ));
                Ok::<_, String>((hull, mp))
            })
        })
    };
    let mut recon = timer.time("reconstruction", || recon_of(&cloud, &boxes));
    // the simulator's truth, for scoring and tracing only: the carried stone's pose in the
    // TCP frame while the spin scan (and so the reconstruction's frame) was taken
    let truth_tcp_stone = ctx.world.carried.map(|c| c.1);
    let held = ctx.world.carried.map(|c| c.0);
    // (session 27, `--regrip-scan`) set down on its side, picked again, spun again: the
    // second scan joins the first in the first TCP frame ([`crate::regrip`]). `t_tcp_tcp1`:
    // the first TCP frame in the frame of the hold the set-down starts from (the first hold:
    // identity); `on_ground`: the belief of the first TCP frame in the map when the
    // stone already lies on the ground
    let mut pick_pose = g.t_map_tcp_pick;
    let mut t_tcp_tcp1 = Isometry3::identity();
    let mut on_ground: Option<Isometry3<f64>> = None;
    let mut unfitted_hold = false;
    if cfg.regrip_scan
        && let Some((m1, mp1)) = recon.as_ref().ok().cloned()
    {
        progress.show("inventory", 0, "regrip scan");
        let t0 = std::time::Instant::now();
        let first = crate::regrip::FirstHold {
            mesh: &m1,
            com: mp1.com,
            mass: mp1.mass,
            t_map_tcp_pick: g.t_map_tcp_pick,
            segpts,
            min_support: cfg.inhand_spin_support,
            seed: cfg.seed,
        };
        let com1 = mp1.com.coords;
        let r = crate::regrip::regrip_scan(&mut ctx, &first, rec, timer);
        let outcome = match r {
            crate::regrip::Regrip::FirstHold(why) => format!("kept the first hold: {why}"),
            crate::regrip::Regrip::OnGround { why, t_map_model } => {
                on_ground = Some(t_map_model * Translation3::from(-com1));
                format!("on the ground: {why}")
            }
            crate::regrip::Regrip::Held {
                t_tcp1_tcp2,
                cloud: c2,
                boxes: b2,
                t_map_tcp_pick,
                support,
                why,
            } => {
                pick_pose = t_map_tcp_pick;
                t_tcp_tcp1 = t_tcp1_tcp2.inverse();
                // truth, diagnosis only: the second hold in the first TCP frame
                let fit_err = truth_tcp_stone
                    .zip(ctx.world.carried.map(|c| c.1))
                    .map(|(a, b)| {
                        let (d, r) = crate::place::pose_err(&t_tcp1_tcp2, &(a * b.inverse()));
                        format!("{d:.3} m {r:.1} deg")
                    })
                    .unwrap_or_else(|| "-".into());
                let n2 = c2.len();
                unfitted_hold = n2 == 0;
                if n2 > 0 {
                    cloud.extend(c2);
                    boxes.extend(b2);
                    recon = recon_of(&cloud, &boxes);
                }
                format!(
                    "second hold, scan points {n2}, fit support {support:.2}, fit vs truth {fit_err}{}",
                    why.map_or(String::new(), |w| format!(" ({w})"))
                )
            }
        };
        let secs = t0.elapsed().as_secs_f64();
        *timer.seconds.entry("regrip".to_string()).or_default() += secs;
        if mission_sim::field::trace_enabled() {
            eprintln!("[trace] regrip inv{next_id}: {outcome}; {secs:.1} s");
            // the reconstruction of the first hold's scan and of both against the truth (TCP
            // frame of the first hold; jaws = its boxes, bottom = as the stone lay)
            if let (Some(tts), Ok((m, _))) = (truth_tcp_stone, &recon)
                && let Some(s) = held.and_then(|id| ctx.world.site.stones().get(id.0))
            {
                let mut truth = s.mesh.clone();
                truth.map_vertices(|p| tts * p);
                let first_boxes: Vec<AxisBox> = ctx
                    .world
                    .gripper_body
                    .boxes
                    .iter()
                    .map(|b| mission_sim::sensors::corner_bounds(&b[..]))
                    .collect();
                let line = |m: &Mesh| {
                    crate::planprobe::shape_error(
                        &truth,
                        m,
                        &first_boxes,
                        0.05,
                        &g.t_map_tcp_pick.rotation,
                        0.10,
                        0.02,
                    )
                    .map_or_else(|e| format!("shape error failed: {e}"), |e| e.line())
                };
                eprintln!(
                    "[trace] regrip inv{next_id} shape: first hold only: {}; both holds: {}",
                    line(&m1),
                    line(m)
                );
            }
        }
        progress.note(&format!("regrip scan: {outcome}"));
    }
    // ---- set down where it was (picked)
    progress.show("inventory", 0, "set down");
    let t_release = Isometry3::from_parts(
        Translation3::from(pick_pose.translation.vector + Vector3::z() * 0.05),
        pick_pose.rotation,
    );
    // (`--regrip-scan`) where the belief of the stone's frame is uncertain: the final fit
    // starts from 24 orientations
    let mut regrip_uncertain = on_ground.is_some() || (cfg.regrip_scan && unfitted_hold);
    if on_ground.is_none() {
        let r = timer.time("set_down", || match cfg.inventory_local_settle {
            Some(r) => set_down_settle_near(&mut ctx, &t_release, r),
            None => set_down(&mut ctx, &t_release),
        });
        match r {
            Ok(()) => {}
            // (`--regrip-scan`) a set-down from the second hold that HEAP cannot make drops
            // the stone where the arm is (`set_down`): it is located there
            Err(e) if pick_pose != g.t_map_tcp_pick => {
                let t_now = ctx.robot.rig.tcp_pose().map_err(|x| MissionError::Stage {
                    stage: "set down",
                    reason: format!("{e}; {x}"),
                })?;
                on_ground = Some(t_now * t_tcp_tcp1);
                regrip_uncertain = true;
                progress.note(&format!(
                    "regrip scan: set-down failed ({e}); dropped where held"
                ));
            }
            Err(e) => {
                return Err(MissionError::Stage {
                    stage: "set down",
                    reason: e,
                });
            }
        }
    }
    let (mesh, mass) = match recon {
        Ok(x) => x,
        Err(e) => {
            rec.reason = Some(format!("reconstruction: {e}"));
            return Ok(None);
        }
    };
    let _ = t_world_tcp_home;
    // (session 20) the planner's and the grasp planner's models of the reconstruction; when
    // either rejects it (sessions 1-19 lost the stone: a surface too small for the grasp
    // sampling, edges the planner finds open, a zero-area triangle), the convex hull of the
    // scan (closed by construction) instead
    // (session 34) timed as its own stage: the VSA face partition of `WallStone::new` takes
    // seconds on a dense reconstruction and was counted by no stage before
    let models = timer.time("stone_models", || stone_models(&mesh, &mass, next_id, cfg));
    let (mass, model_mesh, wall_stone, object) = match models {
        Ok((m, w, o)) => (mass, m, w, o),
        Err(e1) => {
            let hull = timer.time("stone_models", || {
                scan_hull(&cloud).and_then(|(h, mp)| {
                    let (m, w, o) = stone_models(&h, &mp, next_id, cfg)?;
                    Ok((mp, m, w, o))
                })
            });
            match hull {
                Ok(x) => {
                    progress.note(&format!("{e1}; convex hull of the scan used"));
                    x
                }
                Err(e2) => {
                    rec.reason = Some(format!("{e1}; convex hull of the scan: {e2}"));
                    return Ok(None);
                }
            }
        }
    };
    // believed pose after release, refined by ICP on a rescan
    let t_map_tcp1 = on_ground.unwrap_or(t_release * t_tcp_tcp1);
    let mut t_map_model = t_map_tcp1 * Translation3::from(mass.com.coords);
    let samples = sample_surface(&model_mesh, 0.04);
    let c = Point3::from(t_map_model.translation.vector);
    // (the same points in the same order as `local_scan`, with the rays kept)
    let rays = timer.time("rescan", || ctx.robot.local_scan_rays(ctx.world, &c, 1.5))?;
    let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let guess = t_map_model;
    let single = ctx.robot.relocalize(&samples, &scan, &guess);
    let trace = mission_sim::field::trace_enabled();
    // (session 19) ICP on the stone's own points, the ground cut (`cfg.setdown_own_points`);
    // in a trace run it is computed either way, for the comparison below
    let fitted = (cfg.setdown_own_points || trace || regrip_uncertain).then(|| {
        timer.time("setdown_fit", || {
            let o = setdown_points(&ctx.robot.map, &scan, segpts, &guess);
            let fit = setdown_fit_on(&ctx.robot.icp, &samples, &o.own, &guess);
            (o, fit)
        })
    });
    let multi = fitted.as_ref().map(|x| x.1);
    let own_pts = fitted.as_ref().map(|x| &x.0);
    let chosen = if regrip_uncertain {
        let own = own_pts.map_or(&scan, |o| &o.own);
        ctx.robot
            .relocalize_multistart(&samples, own, &guess, |_| true)
            .or(single)
    } else if cfg.setdown_own_points {
        multi.flatten()
    } else {
        single
    };
    if let Some((t, _)) = chosen {
        t_map_model = t;
    }
    if trace {
        // truth, diagnosis only: the model frame's true pose after the set-down
        let truth = held.zip(truth_tcp_stone).and_then(|(id, tts)| {
            let t = ctx.world.site.stone_pose(id).ok()?;
            Some(t * tts.inverse() * Translation3::from(mass.com.coords))
        });
        if let Some(tt) = truth {
            let f = |x: Option<Isometry3<f64>>| {
                x.map_or("no fit".to_string(), |x| {
                    let (a, b) = crate::place::pose_err(&x, &tt);
                    format!("{a:.3} m {b:.1} deg")
                })
            };
            eprintln!(
                "[trace] set-down inv{next_id}: belief vs truth: release guess {}, single-start ICP {}, own-points fit {} (used: {}); variants: {}",
                f(Some(guess)),
                f(single.map(|x| x.0)),
                f(multi.flatten().map(|x| x.0)),
                if regrip_uncertain {
                    format!("regrip multistart {}", f(chosen.map(|x| x.0)))
                } else if cfg.setdown_own_points {
                    "own points".to_string()
                } else {
                    "single".to_string()
                },
                own_pts.map_or(String::new(), |o| setdown_variants(
                    &ctx.robot.icp,
                    &samples,
                    scan.len(),
                    &rays,
                    o,
                    &guess,
                    &tt
                ))
            );
        }
    }
    // update the map around the stone with the rescan
    ctx.robot.map.retain(|p| (p - c).norm() > 1.2);
    ctx.robot.map.extend(scan);
    Ok(Some(InventoryStone {
        id: next_id as u64,
        mesh: model_mesh,
        t_map_model,
        mass: mass.mass,
        samples,
        wall_stone,
        object,
        record: 0,
        // the model frame is the reconstruction's CoM in the TCP frame of the spin scan
        truth_stone_model: truth_tcp_stone
            .map(|t| t.inverse() * Isometry3::from(Translation3::from(mass.com.coords))),
        measured: pcseg::filters::voxel_grid(&cloud, 0.03, 1)
            .map(|(p, _)| p.iter().map(|q| q - mass.com.coords).collect())
            .unwrap_or_default(),
        gripper_boxes_model: boxes
            .iter()
            .map(|b| {
                let (lo, hi) = mission_sim::sensors::corner_bounds(b);
                (lo - mass.com.coords, hi - mass.com.coords)
            })
            .collect(),
    }))
}

/// The convex hull of the spin scan `cloud` (closed by construction) and its mass
/// properties: a stone's model when its reconstruction failed or was rejected.
fn scan_hull(cloud: &[Point3<f64>]) -> Result<(Mesh, pcseg::recon::MassProperties), String> {
    let hull = Mesh::convex_hull(cloud).map_err(|e| e.to_string())?;
    let mp = pcseg::recon::mass_properties(&mission_sim::adapters::to_pcseg_mesh(&hull), DENSITY)
        .map_err(|e| e.to_string())?;
    Ok((hull, mp))
}

/// The reconstruction `mesh` (TCP frame, centre of mass `mass.com`) as the model mesh (origin
/// at its centre of mass), the planner's stone (Taubin-smoothed if configured: the stair steps
/// of the marching tetrahedra otherwise become many tiny facets of its hull) and the grasp
/// planner's object; the error says which of them rejected it.
fn stone_models(
    mesh: &Mesh,
    mass: &pcseg::recon::MassProperties,
    next_id: usize,
    cfg: &WallMissionConfig,
) -> Result<(Mesh, WallStone, ObjectModel), String> {
    let mut model_mesh = mesh.clone();
    let c = mass.com.coords;
    model_mesh.map_vertices(|p| p - c);
    let planner_mesh = if cfg.planner_mesh_smoothing > 0 {
        model_mesh.taubin_smoothed(cfg.planner_mesh_smoothing, 0.5, -0.53)
    } else {
        model_mesh.clone()
    };
    let stone_mesh = StoneMesh::new(planner_mesh.vertices, planner_mesh.triangles)
        .map_err(|e| format!("planner rejected the reconstruction: {e}"))?;
    let mut wall_stone = WallStone::new(format!("inv{next_id}"), &stone_mesh, DENSITY)
        .map_err(|e| format!("planner rejected the reconstruction: {e}"))?;
    if cfg.planner_physics_tolerance > 0.0 {
        wall_stone = wall_stone
            .with_physics_tolerance(cfg.planner_physics_tolerance)
            .map_err(|e| format!("planner's physics shape: {e}"))?;
    }
    let object = ObjectModel::new(
        model_mesh.vertices.clone(),
        model_mesh.triangles.clone(),
        0.04,
        cfg.seed,
    )
    .map_err(|e| format!("grasp model of the reconstruction: {e}"))?;
    Ok((model_mesh, wall_stone, object))
}

/// Moves the held stone in front of the cabin LiDARs and turns it about the vertical in
/// 15° steps, scanning at each; returns the gripper-filtered cloud in the TCP frame.
pub(crate) fn spin_scan(ctx: &mut Ctx<'_>) -> Result<(Vec<Point3<f64>>, Isometry3<f64>), String> {
    let yaw = ctx.robot.rig.q[ctx.robot.rig.arm.arm_coords[0]];
    let cab = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    // the scan poses are laid out in the base frame (about the yaw axis) and moved into the
    // world by the rig's base pose
    let o = ctx.robot.rig.arm.yaw_origin();
    let rig_base = ctx.robot.rig.clone();
    let to_world = |t: &Isometry3<f64>| rig_base.to_world(t);
    // keep the grasp's orientation
    let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
    let r0 = ctx.robot.rig.to_base(&cur).rotation;
    let mut found = None;
    'search: for r in [4.6, 4.0, 5.2] {
        for z in [3.4, 3.0, 2.6, 2.2] {
            let c = o + cab * Vector3::new(r, -0.55, 0.0);
            let home = to_world(&Isometry3::from_parts(Translation3::new(c.x, c.y, z), r0));
            if ctx.robot.rig.reachable(&home) && ctx.transfer(&home).is_ok() {
                found = Some((c, z));
                break 'search;
            }
        }
    }
    let (centre, z_scan) = found.ok_or_else(|| "no reachable spin-scan pose".to_string())?;
    // the rotator turns the stone about the tool axis (TCP x)
    let pose = |a: f64| {
        to_world(
            &(Isometry3::from_parts(Translation3::new(centre.x, centre.y, z_scan), r0)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)),
        )
    };
    let home = pose(0.0);
    let step = 15f64.to_radians();
    let down: Vec<Isometry3<f64>> = (0..=11).map(|k| pose(-(k as f64) * step)).collect();
    ctx.plan_and_move(&down, true)?;
    let mut cloud = Vec::new();
    for k in -11..=11 {
        let t = pose(k as f64 * step);
        if k > -11 {
            let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
            ctx.plan_and_move(&[cur, t], true)?;
        }
        ctx.world.site.step();
        let pts = ctx
            .robot
            .cabin_scan(
                ctx.world,
                Some((
                    rig_base.point_to_world(&Point3::new(centre.x, centre.y, z_scan - 0.6)),
                    1.6,
                )),
            )
            .map_err(|e| e.to_string())?;
        let inv = t.inverse();
        for p in pts {
            let q = inv * p;
            if q.coords.norm() < 1.8 && rig_base.point_to_base(&p).z > 1.0 {
                cloud.push(q);
            }
        }
    }
    let cur = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
    let back: Vec<Isometry3<f64>> = (0..=11).rev().map(|k| pose(k as f64 * step)).collect();
    let mut wp = vec![cur];
    wp.extend(back);
    ctx.plan_and_move(&wp, true)?;
    Ok((cloud, home))
}

/// (session 19) The ground around a stone set down where it lay: the robot's `map`
/// within 2 m of `c` with the points within 10 cm of the stone's segment `segpts` (where it
/// lay) removed, as a 0.2 m median height grid ([`crate::terrain_map`]).
pub fn setdown_ground(
    map: &[Point3<f64>],
    segpts: &[Point3<f64>],
    c: &Point3<f64>,
) -> Option<drystone_planner::wall::ElevationMap> {
    let seg_tree = icp_slam::PointTree::new(segpts).ok();
    let ground: Vec<Point3<f64>> = map
        .iter()
        .filter(|p| (p.coords - c.coords).xy().norm() < 2.0)
        .filter(|p| {
            seg_tree
                .as_ref()
                .is_none_or(|t| t.nearest(p).1.sqrt() > 0.1)
        })
        .copied()
        .collect();
    crate::terrain_map(&ground, [c.x - 2.0, c.y - 2.0], [c.x + 2.0, c.y + 2.0], 0.2).ok()
}

/// (session 19) The set-down re-localisation on the stone's own points: ICP of the model
/// onto the rescan points more than 5 cm above the ground ([`setdown_ground`]; the ground
/// under and around it otherwise pulls the model's bottom, and turned the fit 10–40° on the
/// 12-stone dev seeds 4/5) from the release guess and from it lowered by 2.5 and 5 cm (it
/// was released 5 cm above where it lay); the lowest RMSE wins. Without a ground grid, the
/// whole scan. `None` when no start gives a fit.
pub fn setdown_fit(
    icp: &mission_sim::adapters::IcpAlign,
    map: &[Point3<f64>],
    samples: &[Point3<f64>],
    scan: &[Point3<f64>],
    segpts: &[Point3<f64>],
    guess: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, f64)> {
    let pts = setdown_points(map, scan, segpts, guess);
    setdown_fit_on(icp, samples, &pts.own, guess)
}

/// [`setdown_fit`] on the own points already cut.
fn setdown_fit_on(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    own: &[Point3<f64>],
    guess: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, f64)> {
    [0.0, 0.025, 0.05]
        .iter()
        .filter_map(|dz| {
            let start = Translation3::new(0.0, 0.0, -dz) * guess;
            mission_sim::field::relocalize_with(icp, samples, own, &start)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The ground grid and the rescan points of [`setdown_fit`].
struct SetdownPoints {
    /// [`setdown_ground`] around the guess.
    ground: Option<drystone_planner::wall::ElevationMap>,
    /// The rescan points more than 5 cm above it (the whole scan without a grid).
    own: Vec<Point3<f64>>,
}

/// Cuts the rescan for [`setdown_fit`].
fn setdown_points(
    map: &[Point3<f64>],
    scan: &[Point3<f64>],
    segpts: &[Point3<f64>],
    guess: &Isometry3<f64>,
) -> SetdownPoints {
    let c = Point3::from(guess.translation.vector);
    let ground = setdown_ground(map, segpts, &c);
    let own = match &ground {
        Some(g) => scan
            .iter()
            .filter(|p| p.z > g.height_at(p.x, p.y) + 0.05)
            .copied()
            .collect(),
        None => scan.to_vec(),
    };
    SetdownPoints { ground, own }
}

/// (session 19, trace only) The set-down fit's variants against the truth `tt`: from the
/// guess on the own points, from the guess lowered 5 cm on them, and from 24 starts on them
/// chosen by the free-space test ([`crate::select_fit_by`]).
fn setdown_variants(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    scan_len: usize,
    rays: &[mission_sim::field::ScanRays],
    pts: &SetdownPoints,
    guess: &Isometry3<f64>,
    tt: &Isometry3<f64>,
) -> String {
    let own = &pts.own;
    let f = |x: Option<(Isometry3<f64>, f64)>| {
        x.map_or("no fit".to_string(), |(x, rmse)| {
            let (a, b) = crate::place::pose_err(&x, tt);
            format!("{a:.3} m {b:.1} deg (rmse {rmse:.4})")
        })
    };
    let n = samples.len().max(1) as f64;
    let centroid =
        Translation3::from(samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let starts: Vec<Isometry3<f64>> = mission_sim::field::principal_box_rotations(samples)
        .iter()
        .map(|r| guess * centroid * r * centroid.inverse())
        .collect();
    let multi = crate::select_fit_by(icp, samples, own, rays, &starts, None, |q| {
        pts.ground
            .as_ref()
            .map_or(0.0, |t| crate::terrain_penetration(q, t))
    });
    format!(
        "own points {} of {scan_len}: from guess {}, lowered 5 cm {}, 24 starts + free space {}",
        own.len(),
        f(mission_sim::field::relocalize_with(
            icp, samples, own, guess
        )),
        f(mission_sim::field::relocalize_with(
            icp,
            samples,
            own,
            &(Translation3::new(0.0, 0.0, -0.05) * guess)
        )),
        f(multi),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission_sim::site::{SiteParams, StillParams, TerrainParams};
    use mission_sim::stones::{StoneParams, generate};

    /// Two 500 kg stones 5 m apart, settled; then the far one (`b`) tipped and lifted 2 m.
    fn site_with_a_falling_stone() -> (Site, StoneId, StoneId) {
        let mut site = Site::new(SiteParams {
            terrain: TerrainParams {
                size_x: 8.0,
                size_y: 8.0,
                seed: 7,
                ..Default::default()
            },
            ..Default::default()
        })
        .unwrap();
        let p = StoneParams {
            mass_kg: 500.0,
            ..StoneParams::default()
        };
        let a = site
            .lay_stone("a", &generate(&p, 1).unwrap(), -2.5, 0.0, 0.0)
            .unwrap();
        let b = site
            .lay_stone("b", &generate(&p, 2).unwrap(), 2.5, 0.0, 0.0)
            .unwrap();
        assert!(site.settle_still(&StillParams::default()).settled);
        // tipped on its side 2 m up: it falls, tumbles and rolls for a while
        let t = site.stone_pose(b).unwrap();
        let tipped = Translation3::new(0.0, 0.0, 2.0)
            * t
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1.4);
        site.set_stone_pose(b, &tipped).unwrap();
        (site, a, b)
    }

    #[test]
    fn the_settle_near_a_set_down_waits_only_for_the_stones_near_it() {
        let (mut whole, _, _) = site_with_a_falling_stone();
        let full = whole.settle_still(&StillParams::default());
        // the falling stone keeps the whole site's settle going for several windows
        assert!(full.steps >= 240, "{full:?}");
        // judged near the resting stone only: done before the falling stone is
        let (mut near, a, _) = site_with_a_falling_stone();
        let c = Point3::from(near.stone_pose(a).unwrap().translation.vector);
        let (steps, settled) = settle_near(&mut near, &c, 1.0);
        assert!(settled);
        assert!(steps < full.steps, "{steps} vs {full:?}");
        // a radius that holds both stones judges as the whole site's settle does
        let (mut both, a, _) = site_with_a_falling_stone();
        let c = Point3::from(both.stone_pose(a).unwrap().translation.vector);
        assert_eq!(settle_near(&mut both, &c, 10.0), (full.steps, full.settled));
    }
}
