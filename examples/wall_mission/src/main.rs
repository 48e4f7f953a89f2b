//! `cargo run --release -p wall_mission -- [--stones N] [--seed S] [--out DIR] [--target FILE.ply]`
//!
//! Builds a double-faced dry-stone wall with HEAP in a simulated site and writes
//! `report.json`, `elevation.svg`, `as_built.obj`/`.ply` and `target.ply` to `--out`
//! (default `target/missions/wall-<seed>`). Exit code 0 on a finished mission (whatever it
//! placed), 2 on bad input, 1 if the mission broke.

use std::path::PathBuf;
use std::process::ExitCode;

use mission_sim::cli::Cli;
use mission_sim::site::Decomposition;
use wall_mission::{MissionError, WallMissionConfig, run};

const USAGE: &str = "usage: wall_mission [--stones N] [--seed S] [--out DIR] [--target FILE.ply] \
[--max-tilt DEG] [--tilt-weight W] [--recheck-wall] [--planner-robust N] [--planner-roll-damping D] [--planner-drop-fallback N] \
[--grasp-samples N] [--quick] [--planner-candidates N] [--rotation-weight W] [--check-budget N] [--raw-as-built] [--no-hole-fill] [--no-recon-hull-clip] [--ring-stock] [--stock-gap M] [--stock-inner-radius M] [--no-flip-grasp-port] [--planner-smoothing N] [--planner-physics-tolerance M] [--planner-escalate] [--no-planner-escalate] [--decomposition hull|vhacd] [--multistart-icp] [--relative-final-check] [--no-place-touch] [--no-rest-starts] [--planner-settle] [--squeeze-cone-margin DEG] [--no-squeeze-rule] [--distinct-retry M DEG] [--no-distinct-retry] [--edge-squeeze-margin DEG] [--no-edge-rule] [--neighbour-clearance M] [--no-neighbour-rule] [--no-neighbour-extrude] [--sensed-squeeze-margin DEG] [--no-sensed-squeeze-rule] [--crop-at-stone] [--no-crop-at-stone] [--own-inside] [--no-own-inside] [--own-margin M] [--no-own-margin] [--no-park-recovery] [--park-arm-check] [--no-park-arm-check] [--no-park-boom-first] [--no-drone-self-filter] [--no-park-via-search] [--zone-place] [--no-two-flips] [--no-zone-multistart] [--zone-yaw-search] [--no-zone-yaw-search] [--zone-side-views] [--no-zone-side-views] [--zone-ground-cut] [--no-zone-ground-cut] [--zone-prior-first] [--no-zone-prior-first] [--zone-clear-lift] [--no-zone-clear-lift] [--two-flip-faces] [--no-two-flip-faces] [--zone-rest-fit] [--no-zone-rest-fit] [--zone-prior-shifts] [--no-zone-prior-shifts] [--zone-level-approach] [--no-zone-level-approach] [--flip-sim-gripper] [--no-flip-sim-gripper] [--flip-planned-carry] [--no-flip-planned-carry] [--flip-setdown-shift] [--no-flip-setdown-shift] [--flip-cone-test DEG] [--no-flip-cone-test] [--flip-cone-fallback] [--no-flip-cone-fallback] [--flip-clear-zone] [--no-flip-clear-zone] [--early-stop] [--build-retries N] [--reach-alternatives N] [--grasp-check K] [--reach-tilt-filter DEG] [--no-reach-tilt-filter] [--plan-shape-check B] [--no-plan-shape-check] [--regrip-scan] [--no-regrip-scan] [--failed-refine keep|multistart|drop] [--refine-explained F] [--no-refine-explained] [--reach-alternative-tilt DEG] [--no-defer-flip] [--confirm-support F] [--no-confirm-placement] [--refind-radius M] [--no-remeasure-ground] [--no-remeasure-moving] [--time-budget S] [--no-time-budget] [--inhand-multistart] [--inhand-spin] [--no-inhand-spin] [--inhand-spin-support F] [--stroke-retry M] [--no-stroke-retry] [--stroke-abort] [--no-stroke-abort] [--stroke-spin M] [--no-stroke-spin] [--inhand-global] [--no-inhand-global] [--setdown-own-points] [--no-setdown-own-points] [--site-clustering] [--no-site-clustering] [--moving-to-ground] [--remeasure-under-stones] [--anchor off|moving|all] [--anchor-adopt-move M] [--anchor-adopt-rotation DEG] [--centre-closing off|flagged|all] [--part-starts] [--no-part-starts] [--inventory-centre-closing off|flagged|all] [--inventory-only] [--second-look] [--no-second-look] [--segment-split M] [--no-segment-split] [--inventory-push-check M] [--no-inventory-push-check] [--inventory-local-settle M] [--no-inventory-local-settle] [--quiet]";

fn parse(args: &[String]) -> Result<WallMissionConfig, String> {
    let mut cfg = WallMissionConfig::default();
    let mut out: Option<PathBuf> = None;
    let mut cli = Cli::new(args, USAGE);
    while let Some(flag) = cli.next_flag() {
        match flag {
            "--stones" => cfg.stones = cli.value()?,
            "--seed" => cfg.seed = cli.value()?,
            "--out" => out = Some(cli.value()?),
            "--target" => cfg.target = Some(cli.value()?),
            "--grasp-samples" => cfg.grasp_samples = cli.value()?,
            "--quick" => {
                cfg.grasp_samples = 300;
                cfg.recon_cell = 0.06;
                cfg.planner_physics_candidates = 2;
                cfg.swing_step = 3f64.to_radians();
            }
            "--planner-candidates" => cfg.planner_physics_candidates = cli.value()?,
            "--rotation-weight" => cfg.planner_rotation_weight = cli.value()?,
            "--check-budget" => cfg.planner_check_budget = cli.value()?,
            "--max-tilt" => cfg.planner_max_tilt_deg = cli.value()?,
            "--tilt-weight" => cfg.planner_tilt_weight = cli.value()?,
            "--recheck-wall" => cfg.planner_recheck_wall = true,
            "--planner-robust" => cfg.planner_robust_variants = cli.value()?,
            "--planner-roll-damping" => cfg.planner_roll_damping = cli.value()?,
            "--planner-drop-fallback" => cfg.planner_drop_fallback = cli.value()?,
            "--no-hole-fill" => cfg.fill_gripper_holes = false,
            "--no-recon-hull-clip" => cfg.recon_clip_to_scan_hull = false,
            "--raw-as-built" => cfg.consistent_as_built = false,
            "--ring-stock" => cfg.stock_rings = true,
            "--stock-gap" => cfg.stock_gap = cli.value()?,
            "--stock-inner-radius" => cfg.stock_inner_radius = cli.value()?,
            "--no-flip-grasp-port" => cfg.flip_grasp_port = false,
            "--planner-smoothing" => cfg.planner_mesh_smoothing = cli.value()?,
            "--planner-physics-tolerance" => cfg.planner_physics_tolerance = cli.value()?,
            "--planner-escalate" => cfg.planner_escalate = true,
            "--no-planner-escalate" => cfg.planner_escalate = false,
            "--decomposition" => {
                cfg.decomposition = cli.choice(&[
                    ("hull", Decomposition::ConvexHull),
                    ("vhacd", Decomposition::default()),
                ])?
            }
            "--multistart-icp" => cfg.place_icp_multistart = true,
            "--relative-final-check" => cfg.planner_final_check_absolute = false,
            "--no-place-touch" => cfg.place_until_touch = false,
            "--no-rest-starts" => cfg.place_icp_rest_starts = false,
            "--planner-settle" => cfg.planner_settle_as_built = true,
            "--squeeze-cone-margin" => {
                let deg: f64 = cli.value()?;
                cfg.pick_rules.squeeze_cone_margin = Some(deg.to_radians());
            }
            "--no-squeeze-rule" => cfg.pick_rules.squeeze_cone_margin = None,
            "--distinct-retry" => {
                let m: f64 = cli.value()?;
                let deg: f64 = cli.value()?;
                cfg.pick_rules.distinct_retry = Some((m, deg.to_radians()));
            }
            "--no-distinct-retry" => cfg.pick_rules.distinct_retry = None,
            "--edge-squeeze-margin" => {
                let deg: f64 = cli.value()?;
                cfg.pick_rules.edge_squeeze_margin = Some(deg.to_radians());
            }
            "--no-edge-rule" => cfg.pick_rules.edge_squeeze_margin = None,
            "--neighbour-clearance" => {
                cfg.pick_rules.neighbour_clearance = Some(cli.value()?);
            }
            "--no-neighbour-rule" => cfg.pick_rules.neighbour_clearance = None,
            "--no-neighbour-extrude" => cfg.pick_rules.neighbour_extrude = false,
            "--sensed-squeeze-margin" => {
                let deg: f64 = cli.value()?;
                cfg.pick_rules.sensed_squeeze_margin = Some(deg.to_radians());
            }
            "--no-sensed-squeeze-rule" => cfg.pick_rules.sensed_squeeze_margin = None,
            "--crop-at-stone" => cfg.pick_rules.crop_at_stone = true,
            "--no-crop-at-stone" => cfg.pick_rules.crop_at_stone = false,
            "--own-inside" => cfg.pick_rules.own_inside = true,
            "--no-own-inside" => cfg.pick_rules.own_inside = false,
            "--own-margin" => cfg.pick_rules.own_margin = Some(cli.value()?),
            "--no-own-margin" => cfg.pick_rules.own_margin = None,
            "--no-park-recovery" => cfg.park_recovery = false,
            "--zone-place" => cfg.flip_zone_place = true,
            "--no-two-flips" => cfg.flip_two_flips = false,
            "--no-zone-multistart" => cfg.flip_zone_multistart = false,
            "--zone-yaw-search" => cfg.flip_zone_yaw_search = true,
            "--no-zone-yaw-search" => cfg.flip_zone_yaw_search = false,
            "--zone-side-views" => cfg.flip_zone_side_views = true,
            "--no-zone-side-views" => cfg.flip_zone_side_views = false,
            "--zone-ground-cut" => cfg.flip_zone_ground_cut = true,
            "--no-zone-ground-cut" => cfg.flip_zone_ground_cut = false,
            "--zone-prior-first" => cfg.flip_zone_prior_first = true,
            "--no-zone-prior-first" => cfg.flip_zone_prior_first = false,
            "--zone-clear-lift" => cfg.flip_zone_clear_lift = true,
            "--no-zone-clear-lift" => cfg.flip_zone_clear_lift = false,
            "--two-flip-faces" => cfg.flip_two_flip_faces = true,
            "--no-two-flip-faces" => cfg.flip_two_flip_faces = false,
            "--zone-rest-fit" => cfg.flip_zone_rest_fit = true,
            "--no-zone-rest-fit" => cfg.flip_zone_rest_fit = false,
            "--zone-prior-shifts" => cfg.flip_zone_prior_shifts = true,
            "--no-zone-prior-shifts" => cfg.flip_zone_prior_shifts = false,
            "--zone-level-approach" => cfg.flip_zone_level_approach = true,
            "--no-zone-level-approach" => cfg.flip_zone_level_approach = false,
            "--flip-sim-gripper" => cfg.flip_sim_gripper = true,
            "--no-flip-sim-gripper" => cfg.flip_sim_gripper = false,
            "--flip-planned-carry" => cfg.flip_planned_carry = true,
            "--no-flip-planned-carry" => cfg.flip_planned_carry = false,
            "--flip-setdown-shift" => cfg.flip_setdown_shift = true,
            "--no-flip-setdown-shift" => cfg.flip_setdown_shift = false,
            "--flip-cone-test" => cfg.flip_cone_test = Some(cli.value()?),
            "--no-flip-cone-test" => cfg.flip_cone_test = None,
            "--flip-cone-fallback" => cfg.flip_cone_fallback = true,
            "--no-flip-cone-fallback" => cfg.flip_cone_fallback = false,
            "--flip-clear-zone" => cfg.flip_clear_zone = true,
            "--no-flip-clear-zone" => cfg.flip_clear_zone = false,
            "--park-arm-check" => cfg.park_arm_check = true,
            "--no-park-arm-check" => cfg.park_arm_check = false,
            "--no-park-boom-first" => cfg.park_boom_first = false,
            "--no-drone-self-filter" => cfg.drone_self_filter = false,
            "--no-park-via-search" => cfg.park_via_search = false,
            "--max-unmeasured-support" => {
                let f: f64 = cli.value()?;
                cfg.max_unmeasured_support = (f < 1.0).then_some(f);
            }
            "--support-replans" => cfg.support_replans = cli.value()?,
            "--unmeasured-support-anywhere" => cfg.unmeasured_support_near_gripper = None,
            "--early-stop" => cfg.no_early_stop = false,
            "--build-retries" => cfg.build_retries = cli.value()?,
            "--reach-alternatives" => cfg.reach_alternatives = cli.value()?,
            "--grasp-check" => cfg.grasp_check = cli.value()?,
            "--reach-tilt-filter" => cfg.reach_tilt_filter_deg = Some(cli.value()?),
            "--no-reach-tilt-filter" => cfg.reach_tilt_filter_deg = None,
            "--plan-shape-check" => {
                cfg.plan_shape_check = Some(wall_mission::shapecheck::ShapeCheckParams {
                    bulge: cli.value()?,
                    ..Default::default()
                })
            }
            "--no-plan-shape-check" => cfg.plan_shape_check = None,
            "--regrip-scan" => cfg.regrip_scan = true,
            "--no-regrip-scan" => cfg.regrip_scan = false,
            "--failed-refine" => {
                cfg.failed_refine = cli.choice(&[
                    ("keep", wall_mission::FailedRefine::Keep),
                    ("multistart", wall_mission::FailedRefine::Multistart),
                    ("drop", wall_mission::FailedRefine::Drop),
                ])?
            }
            "--refine-explained" => cfg.refine_explained = Some(cli.value()?),
            "--no-refine-explained" => cfg.refine_explained = None,
            "--reach-alternative-tilt" => cfg.reach_alternative_tilt_deg = cli.value()?,
            "--no-defer-flip" => cfg.defer_flip = false,
            "--confirm-support" => cfg.confirm_min_support = Some(cli.value()?),
            "--no-confirm-placement" => cfg.confirm_min_support = None,
            "--refind-radius" => cfg.refind_radius = cli.value()?,
            "--no-remeasure-ground" => cfg.remeasure_ground = false,
            "--no-remeasure-moving" => cfg.remeasure_moving = false,
            "--time-budget" => {
                let s: f64 = cli.value()?;
                cfg.time_budget_s = (s > 0.0).then_some(s);
            }
            "--no-time-budget" => cfg.time_budget_s = None,
            "--inhand-multistart" => cfg.inhand_multistart = true,
            "--inhand-spin" => cfg.inhand_spin = true,
            "--no-inhand-spin" => cfg.inhand_spin = false,
            "--inhand-spin-support" => cfg.inhand_spin_support = cli.value()?,
            "--stroke-retry" => cfg.stroke_retry = Some(cli.value()?),
            "--no-stroke-retry" => cfg.stroke_retry = None,
            "--stroke-abort" => cfg.stroke_abort = true,
            "--no-stroke-abort" => cfg.stroke_abort = false,
            "--stroke-spin" => cfg.stroke_spin = Some(cli.value()?),
            "--no-stroke-spin" => cfg.stroke_spin = None,
            "--inhand-global" => cfg.inhand_global = true,
            "--no-inhand-global" => cfg.inhand_global = false,
            "--setdown-own-points" => cfg.setdown_own_points = true,
            "--no-setdown-own-points" => cfg.setdown_own_points = false,
            "--site-clustering" => cfg.site_contact_clustering = true,
            "--no-site-clustering" => cfg.site_contact_clustering = false,
            "--moving-to-ground" => cfg.moving_to_ground = true,
            "--anchor" => {
                cfg.anchor_rule = cli.choice(&[
                    ("off", wall_mission::AnchorRule::Off),
                    ("moving", wall_mission::AnchorRule::Moving),
                    ("all", wall_mission::AnchorRule::All),
                ])?
            }
            "--remeasure-under-stones" => cfg.remeasure_keep_footprints = false,
            "--anchor-adopt-move" => cfg.anchor_adopt_move = cli.value()?,
            "--anchor-adopt-rotation" => {
                let deg: f64 = cli.value()?;
                cfg.anchor_adopt_rotation = deg.to_radians();
            }
            "--centre-closing" => {
                cfg.pick_rules.centre_closing = cli.choice(&[
                    ("off", mission_sim::field::CentreClosing::Off),
                    ("flagged", mission_sim::field::CentreClosing::Flagged),
                    ("all", mission_sim::field::CentreClosing::All),
                ])?
            }
            "--part-starts" => cfg.pick_rules.relocalize_part_starts = true,
            "--no-part-starts" => cfg.pick_rules.relocalize_part_starts = false,
            "--inventory-centre-closing" => {
                cfg.inventory_centre_closing = Some(cli.choice(&[
                    ("off", mission_sim::field::CentreClosing::Off),
                    ("flagged", mission_sim::field::CentreClosing::Flagged),
                    ("all", mission_sim::field::CentreClosing::All),
                ])?)
            }
            "--inventory-only" => cfg.inventory_only = true,
            "--second-look" => cfg.second_look = true,
            "--no-second-look" => cfg.second_look = false,
            "--segment-split" => {
                let m: f64 = cli.value()?;
                cfg.segment_split_cut = (m > 0.0).then_some(m);
            }
            "--no-segment-split" => cfg.segment_split_cut = None,
            "--inventory-push-check" => cfg.inventory_push_check = Some(cli.value()?),
            "--no-inventory-push-check" => cfg.inventory_push_check = None,
            "--inventory-local-settle" => {
                let m: f64 = cli.value()?;
                cfg.inventory_local_settle = (m > 0.0).then_some(m);
            }
            "--no-inventory-local-settle" => cfg.inventory_local_settle = None,
            "--quiet" => cfg.quiet = true,
            other => return Err(cli.unknown(other)),
        }
    }
    cfg.out = out.unwrap_or_else(|| PathBuf::from(format!("target/missions/wall-{}", cfg.seed)));
    Ok(cfg)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cfg = match parse(&args) {
        Ok(c) => c,
        Err(m) => {
            eprintln!("wall_mission: {m}");
            return ExitCode::from(2);
        }
    };
    match run(&cfg) {
        Ok(r) => {
            println!("{}", cfg.out.join("report.json").display());
            if !r.complete {
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e @ (MissionError::Input(_) | MissionError::Output { .. })) => {
            eprintln!("wall_mission: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!(
                "wall_mission: mission stopped: {e} (the last report.json in {} holds what was done)",
                cfg.out.display()
            );
            ExitCode::from(1)
        }
    }
}
