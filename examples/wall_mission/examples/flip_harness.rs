//! The flip path alone: one generated stone (the wall mission's generator and mass range)
//! lies on the site's ground beside the flipping zone, HEAP maps the site, and the stone is
//! to be placed on the wall's ground line turned by 90°, 135° or 180° about a horizontal axis —
//! a target at which grasp2jaw finds placement grasps but every one collides at the pick
//! (`AllCollideAtPick`, the mission's flip condition). [`wall_mission::flip::flip_stone`]
//! then plans and executes the reorientation in mission-sim's physics.
//!
//! Per trial it prints: whether a flip was needed and planned, whether it was executed,
//! the angle between the stone's true rest pose and the flip's planned rest pose, and
//! whether a placement grasp is then free at the pick (grasp2jaw asked again with the
//! robot's re-localised pose). The robot's side is given the stone's true mesh and pose
//! (a perfect reconstruction): the harness isolates the flip from recon and mapping errors.
//!
//! `cargo run --release -p wall_mission --example flip_harness -- --seeds 4,5 --stones 6
//! [--zone-stone] [--zone-place] [--zone-yaw-search] [--zone-side-views] [--zone-ground-cut] [--zone-prior-first] [--zone-clear-lift] [--no-two-flips] [--no-zone-multistart] [--flip-sim-gripper] [--flip-planned-carry] [--flip-setdown-shift] [--flip-cone-test DEG] [--flip-cone-fallback] [--flip-clear-zone] [--tol-deg 20]`

use std::time::Instant;

use grasp2jaw::{PlanRequest, Plane, SiteInputs};
use mission_sim::field::Ctx;
use mission_sim::progress::Progress;
use mission_sim::report::{StageTimer, StoneRecord};
use mission_sim::site::{Site, StillParams, StoneId};
use mission_sim::stones::{StoneParams, generate};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wall_mission::flip::{FlipParams, flip_stone};
use wall_mission::harness::{known_stone, mapped_heap, true_pose};
use wall_mission::{InventoryStone, WallMissionConfig};

struct Args {
    seeds: Vec<u64>,
    stones: usize,
    tol_deg: f64,
    flip: FlipParams,
    reach_probe: bool,
    only: Vec<(u64, usize)>,
    /// (session 22) `--zone-stone`: a second generated stone lies at the flipping zone's
    /// centre (an occupied zone, as a failed flip leaves it).
    zone_stone: bool,
}

fn parse() -> Result<Args, String> {
    let cfg = WallMissionConfig::default();
    let mut a = Args {
        seeds: vec![4, 5],
        stones: 6,
        tol_deg: 20.0,
        flip: FlipParams::from_config(&cfg, 0),
        reach_probe: false,
        only: Vec::new(),
        zone_stone: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--seeds" => {
                a.seeds = val()?
                    .split(',')
                    .map(|s| s.trim().parse().map_err(|e| format!("--seeds: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--stones" => a.stones = val()?.parse().map_err(|e| format!("--stones: {e}"))?,
            "--tol-deg" => a.tol_deg = val()?.parse().map_err(|e| format!("--tol-deg: {e}"))?,
            "--zone-place" => a.flip.zone_place = true,
            "--no-zone-place" => a.flip.zone_place = false,
            "--no-two-flips" => a.flip.two_flips = false,
            "--no-zone-multistart" => a.flip.zone_multistart = false,
            "--no-grasp-port" => a.flip.grasp_port = false,
            "--zone-yaw-search" => a.flip.zone_yaw_search = true,
            "--no-zone-yaw-search" => a.flip.zone_yaw_search = false,
            "--zone-side-views" => a.flip.zone_side_views = true,
            "--no-zone-side-views" => a.flip.zone_side_views = false,
            "--zone-ground-cut" => a.flip.zone_ground_cut = true,
            "--no-zone-ground-cut" => a.flip.zone_ground_cut = false,
            "--zone-prior-first" => a.flip.zone_prior_first = true,
            "--no-zone-prior-first" => a.flip.zone_prior_first = false,
            "--zone-clear-lift" => a.flip.zone_clear_lift = true,
            "--no-zone-clear-lift" => a.flip.zone_clear_lift = false,
            "--two-flip-faces" => a.flip.two_flip_faces = true,
            "--no-two-flip-faces" => a.flip.two_flip_faces = false,
            "--zone-radius" => {
                let r: f64 = val()?.parse().map_err(|e| format!("--zone-radius: {e}"))?;
                let [x, y] = a.flip.zone;
                let n = x.hypot(y);
                a.flip.zone = [x * r / n, y * r / n];
            }
            "--zone-rest-fit" => a.flip.zone_rest_fit = true,
            "--no-zone-rest-fit" => a.flip.zone_rest_fit = false,
            "--zone-prior-shifts" => a.flip.zone_prior_shifts = true,
            "--no-zone-prior-shifts" => a.flip.zone_prior_shifts = false,
            "--zone-level-approach" => a.flip.zone_level_approach = true,
            "--no-zone-level-approach" => a.flip.zone_level_approach = false,
            "--flip-sim-gripper" => a.flip.sim_gripper = true,
            "--no-flip-sim-gripper" => a.flip.sim_gripper = false,
            "--flip-planned-carry" => a.flip.planned_carry = true,
            "--no-flip-planned-carry" => a.flip.planned_carry = false,
            "--flip-setdown-shift" => a.flip.setdown_shift = true,
            "--no-flip-setdown-shift" => a.flip.setdown_shift = false,
            "--flip-cone-test" => {
                a.flip.cone_margin_deg = Some(
                    val()?
                        .parse()
                        .map_err(|e| format!("--flip-cone-test: {e}"))?,
                )
            }
            "--no-flip-cone-test" => a.flip.cone_margin_deg = None,
            "--flip-cone-fallback" => a.flip.cone_fallback = true,
            "--no-flip-cone-fallback" => a.flip.cone_fallback = false,
            "--flip-clear-zone" => a.flip.clear_zone = true,
            "--no-flip-clear-zone" => a.flip.clear_zone = false,
            "--reach-probe" => a.reach_probe = true,
            "--zone-stone" => a.zone_stone = true,
            "--only" => {
                a.only = val()?
                    .split(',')
                    .map(|t| {
                        let (s, k) = t
                            .split_once(':')
                            .ok_or(format!("--only: {t} is not SEED:STONE"))?;
                        Ok((
                            s.trim().parse().map_err(|e| format!("--only: {e}"))?,
                            k.trim().parse().map_err(|e| format!("--only: {e}"))?,
                        ))
                    })
                    .collect::<Result<_, String>>()?
            }
            other => return Err(format!("unknown option {other}")),
        }
    }
    Ok(a)
}

/// One trial's outcome.
#[derive(Default)]
struct Outcome {
    needed: bool,
    flipped: bool,
    rest_deg: Option<f64>,
    free_after: bool,
    note: String,
    /// (session 22) The site's events (stones launched > 10 m/s or gone off the site).
    events: usize,
}

fn placement_plan(
    inv: &InventoryStone,
    t_pick: &Isometry3<f64>,
    t_target: &Isometry3<f64>,
    map_pick: &[Point3<f64>],
    robot: &mission_sim::field::Robot,
    ground: Plane,
) -> grasp2jaw::GraspPlan {
    let pick = SiteInputs {
        map: map_pick,
        models: &[],
        ground: Some(ground),
        t_map_object: *t_pick,
    };
    let place = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground),
        t_map_object: *t_target,
    };
    match grasp2jaw::plan_grasps(
        &robot.gripper,
        &robot.grasp_params,
        &PlanRequest {
            object: &inv.object,
            pick,
            place,
        },
    ) {
        Ok(p) => p,
        Err(_) => grasp2jaw::GraspPlan {
            grasps: Vec::new(),
            no_grasp: None,
            placement_direction: Vector3::z(),
            stats: Default::default(),
            timings: Default::default(),
        },
    }
}

fn trial(seed: u64, k: usize, a: &Args) -> Result<Outcome, String> {
    let cfg = WallMissionConfig::default();
    let mut site = Site::new(cfg.site_params(seed)).map_err(|e| e.to_string())?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(k as u64));
    let mass = rng.random_range(cfg.mass_range[0]..=cfg.mass_range[1]);
    let stone = generate(
        &StoneParams {
            mass_kg: mass,
            ..Default::default()
        },
        seed.wrapping_mul(7919).wrapping_add(k as u64),
    )
    .map_err(|e| e.to_string())?;
    // beside the zone, on the stock field's ring (r 5.6 m, 20° further round than the zone)
    let [zx, zy] = a.flip.zone;
    let bearing = zy.atan2(zx) + 20f64.to_radians();
    let (x, y) = (5.6 * bearing.cos(), 5.6 * bearing.sin());
    let yaw = rng.random_range(-3.1..3.1);
    site.lay_stone("s00", &stone, x, y, yaw)
        .map_err(|e| e.to_string())?;
    if a.zone_stone {
        let other = generate(
            &StoneParams {
                mass_kg: rng.random_range(cfg.mass_range[0]..=cfg.mass_range[1]),
                ..Default::default()
            },
            seed.wrapping_mul(7919).wrapping_add(1000 + k as u64),
        )
        .map_err(|e| e.to_string())?;
        site.lay_stone("s01", &other, zx, zy, rng.random_range(-3.1..3.1))
            .map_err(|e| e.to_string())?;
    }
    site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    let (mut world, mut robot) = mapped_heap(&cfg, site, seed).map_err(|e| e.to_string())?;
    // the robot's model: the true mesh about its CoM, at the true pose (the truth's model
    // frame is kept for tracing only: flip.rs compares its zone fits with the truth under
    // MISSION_SIM_TRACE)
    let com = stone.mass.com;
    let t_true = |world: &mission_sim::field::World| true_pose(world, StoneId(0), &com);
    let t0 = t_true(&world).map_err(|e| e.to_string())?;
    let mut inv = known_stone("s00", &stone, t0, seed, true).map_err(|e| e.to_string())?;
    let ground = Plane::new(Vector3::z(), Point3::origin()).map_err(|e| e.to_string())?;
    // the target: on the wall's ground line at (0.4 k - 1, 4.6), turned about a horizontal
    // axis; the first turn that needs a flip is used
    let c0 = Point3::from(t0.translation.vector);
    let map_pick = mission_sim::sensors::crop_sphere(&robot.map, &c0, 3.0);
    let axis_yaw = rng.random_range(0.0..std::f64::consts::PI);
    let mut chosen = None;
    let mut tried = Vec::new();
    // turns about 4 horizontal axes (45° apart, from a random one) by π, ±π/2, 3π/4
    let turns: Vec<(f64, f64)> = [
        std::f64::consts::PI,
        std::f64::consts::FRAC_PI_2,
        -std::f64::consts::FRAC_PI_2,
        3.0 * std::f64::consts::FRAC_PI_4,
    ]
    .iter()
    .flat_map(|&ang| (0..4).map(move |j| (j as f64 * std::f64::consts::FRAC_PI_4, ang)))
    .collect();
    for (ax_off, ang) in turns {
        let ax = Vector3::new((axis_yaw + ax_off).cos(), (axis_yaw + ax_off).sin(), 0.0);
        let r =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(ax), ang) * t0.rotation;
        let low = inv
            .samples
            .iter()
            .map(|q| (r * q).z)
            .fold(f64::INFINITY, f64::min);
        let t_target = Isometry3::from_parts(
            Translation3::new(0.4 * (k % 6) as f64 - 1.0, 4.6, 0.01 - low),
            r,
        );
        let plan = placement_plan(&inv, &t0, &t_target, &map_pick, &robot, ground);
        if plan.grasps.is_empty()
            && plan.no_grasp == Some(grasp2jaw::NoGraspReason::AllCollideAtPick)
        {
            chosen = Some(t_target);
            break;
        }
        tried.push(format!("{}: {:?}", plan.grasps.len(), plan.no_grasp));
    }
    let Some(t_target) = chosen else {
        return Ok(Outcome {
            note: format!(
                "no target turn needs a flip (grasps per turn: {})",
                tried.join(", ")
            ),
            ..Outcome::default()
        });
    };
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let mut rec = StoneRecord {
        name: "s00".into(),
        ..StoneRecord::default()
    };
    let mut timer = StageTimer::default();
    let fp = FlipParams { seed, ..a.flip };
    let r = flip_stone(
        &mut ctx,
        &mut inv,
        &t_target,
        &[],
        &[],
        ground,
        &fp,
        &mut rec,
        &mut timer,
    );
    let mut out = Outcome {
        needed: true,
        flipped: r.flipped,
        note: r.note,
        ..Outcome::default()
    };
    let t_now = t_true(ctx.world).map_err(|e| e.to_string())?;
    if let Some(planned) = r.planned_rest {
        out.rest_deg = Some(
            (planned.rotation.inverse() * t_now.rotation)
                .angle()
                .to_degrees(),
        );
    }
    if let Some(planned) = r.planned_rest {
        out.note += &format!("; fit vs truth {}", pose_error(&inv.t_map_model, &t_now));
        let gz = ground_z(ctx.robot);
        out.note += &rescan_diagnosis(&mut ctx, &inv.samples, &t_now, &planned, gz);
    }
    if r.flipped {
        let c = Point3::from(inv.t_map_model.translation.vector);
        let map_pick = mission_sim::sensors::crop_sphere(&ctx.robot.map, &c, 3.0);
        let plan = placement_plan(
            &inv,
            &inv.t_map_model,
            &t_target,
            &map_pick,
            ctx.robot,
            ground,
        );
        out.free_after = !plan.grasps.is_empty();
        if !out.free_after {
            out.note += &format!("; after the flip: {:?}", plan.no_grasp);
        }
    }
    let site = &ctx.world.site;
    out.events = site.stone_events().len();
    for e in site.stone_events() {
        out.note += &format!("; site event: {}", e.describe(site));
    }
    Ok(out)
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("flip_harness: {e}");
            std::process::exit(2);
        }
    };
    if a.reach_probe {
        if let Err(e) = reach_probe(a.seeds.first().copied().unwrap_or(4)) {
            eprintln!("flip_harness: {e}");
            std::process::exit(1);
        }
        return;
    }
    let t_all = Instant::now();
    let (mut n, mut needed, mut flipped, mut within, mut free, mut success) = (0, 0, 0, 0, 0, 0);
    let mut events = 0;
    for &seed in &a.seeds {
        for k in 0..a.stones {
            if !a.only.is_empty() && !a.only.contains(&(seed, k)) {
                continue;
            }
            let t = Instant::now();
            n += 1;
            match trial(seed, k, &a) {
                Ok(o) => {
                    needed += usize::from(o.needed);
                    flipped += usize::from(o.flipped);
                    let ok_rest = o.flipped && o.rest_deg.is_some_and(|d| d <= a.tol_deg);
                    within += usize::from(ok_rest);
                    free += usize::from(o.flipped && o.free_after);
                    success += usize::from(ok_rest && o.free_after);
                    events += o.events;
                    println!(
                        "seed {seed} stone {k}: needed {} flipped {} rest {} free-after {} ({:.0} s): {}",
                        o.needed,
                        o.flipped,
                        o.rest_deg
                            .map_or_else(|| "-".into(), |d| format!("{d:.0}°")),
                        o.free_after,
                        t.elapsed().as_secs_f64(),
                        o.note
                    );
                }
                Err(e) => println!("seed {seed} stone {k}: setup failed: {e}"),
            }
        }
    }
    println!(
        "trials {n}: flip needed {needed}, flipped {flipped}, rest within {:.0}° {within}, \
         placement grasp free after {free}; success (flipped, within, free) {success} of {needed}; \
         site events (launched > 10 m/s, left the site) {events}; {:.0} s",
        a.tol_deg,
        t_all.elapsed().as_secs_f64(),
    );
}

/// `--reach-probe`: heap-model IK (from the rig's mapping pose) at a reorientation grasp in
/// the flipping zone's direction, by zone radius, grasp height, approach tilt below the
/// horizontal (approach pointing away from the cabin), jaw roll and pre-grasp retreat.
fn reach_probe(seed: u64) -> Result<(), String> {
    use nalgebra::UnitVector3;
    let cfg = WallMissionConfig::default();
    let site = Site::new(cfg.site_params(seed)).map_err(|e| e.to_string())?;
    // the rig as after the mission's mapping (only its IK is probed)
    let (_, mut robot) = mapped_heap(&cfg, site, seed).map_err(|e| e.to_string())?;
    let [zx, zy] = cfg.flip_zone;
    let bearing = zy.atan2(zx);
    let out = Vector3::new(bearing.cos(), bearing.sin(), 0.0);
    let retreats = [0.5, 0.4, 0.3, 0.2, 0.1];
    println!("radius height tilt roll: grasp | pre-grasp reachable at retreat {retreats:?}");
    for radius in [4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0] {
        for h in [0.4, 0.6, 0.8, 1.0] {
            for tilt in [0.0f64, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0] {
                for roll in [0.0f64] {
                    let t = tilt.to_radians();
                    let approach = out * t.cos() - Vector3::z() * t.sin();
                    let back = -approach;
                    let Some(r0) = UnitQuaternion::rotation_between(&Vector3::x(), &back) else {
                        continue;
                    };
                    let r = UnitQuaternion::from_axis_angle(
                        &UnitVector3::new_normalize(back),
                        roll.to_radians(),
                    ) * r0;
                    let c = out * radius + Vector3::z() * h;
                    let g = Isometry3::from_parts(Translation3::from(c), r);
                    let ok_g = robot.rig.reachable(&g);
                    let pre: Vec<&str> = retreats
                        .iter()
                        .map(|&d| {
                            if robot.rig.reachable(&(g * Translation3::new(d, 0.0, 0.0))) {
                                "y"
                            } else {
                                "."
                            }
                        })
                        .collect();
                    println!(
                        "{radius:.1} {h:.1} {tilt:2.0} {roll:2.0}: {} | {}",
                        if ok_g { "y" } else { "." },
                        pre.join(" ")
                    );
                }
            }
        }
    }
    Ok(())
}

/// "A° / D m" between two model poses.
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> String {
    format!(
        "{:.0}° / {:.2} m",
        a.rotation.angle_to(&b.rotation).to_degrees(),
        (a.translation.vector - b.translation.vector).norm()
    )
}

/// The robot's ground height under the site frame's origin.
fn ground_z(robot: &mission_sim::field::Robot) -> f64 {
    robot.ground.offset / robot.ground.normal.z.max(0.1)
}

/// Diagnosis of the zone rescan after a flip, with the simulator's truth (never the robot's
/// input): a fresh local rescan around the true pose; how many of its points lie on the
/// stone's true surface (within 3 cm of the model at the truth), within the 0.2 m band the
/// re-localisation keeps, and of those how many are ground (< 5 cm above it); and plain ICP
/// of the band from the truth and from the planned pose (RMSE, inliers, error to the truth).
fn rescan_diagnosis(
    ctx: &mut Ctx<'_>,
    samples: &[Point3<f64>],
    t_true: &Isometry3<f64>,
    planned: &Isometry3<f64>,
    gz: f64,
) -> String {
    let c = Point3::from(t_true.translation.vector);
    let Ok(scan) = ctx.robot.local_scan(ctx.world, &c, 1.5) else {
        return "; rescan failed".into();
    };
    let world: Vec<Point3<f64>> = samples.iter().map(|q| t_true * q).collect();
    let dist = |p: &Point3<f64>| {
        world
            .iter()
            .map(|q| (q - p).norm_squared())
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    };
    let d: Vec<f64> = scan.iter().map(dist).collect();
    let on = d.iter().filter(|&&x| x < 0.03).count();
    let band: Vec<Point3<f64>> = scan
        .iter()
        .zip(&d)
        .filter(|(_, x)| **x < 0.2)
        .map(|(p, _)| *p)
        .collect();
    let ground = band.iter().filter(|p| p.z < gz + 0.05).count();
    let icp_from = |guess: &Isometry3<f64>| {
        let wg: Vec<Point3<f64>> = samples.iter().map(|q| guess * q).collect();
        let near: Vec<Point3<f64>> = scan
            .iter()
            .filter(|p| {
                wg.iter()
                    .map(|q| (*q - **p).norm_squared())
                    .fold(f64::INFINITY, f64::min)
                    < 0.04
            })
            .copied()
            .collect();
        match ctx.robot.icp.refine(&near, samples, &guess.inverse()) {
            Ok(r) => format!(
                "{} pts rmse {:.3} inl {:.2} -> {}",
                near.len(),
                r.rmse,
                r.inlier_ratio,
                pose_error(&r.transform.inverse(), t_true)
            ),
            Err(e) => format!("{} pts: {e}", near.len()),
        }
    };
    format!(
        "; rescan {} pts, on stone {on}, band {} (ground {ground}); ICP from truth [{}], from planned [{}]",
        scan.len(),
        band.len(),
        icp_from(t_true),
        icp_from(planned)
    )
}
