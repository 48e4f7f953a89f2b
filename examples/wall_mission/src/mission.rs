//! The mission loop ([`run`]): map, inventory phase, then the build phase stone by stone, and the
//! summary table.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use drystone_planner::wall::{
    CandidateOutcome, CandidateReport, WallConfig, WallPlan, WallPlanStatus, WallStone, WallTarget,
    plan_next_stone,
};
use grasp2jaw::Plane;
use mission_sim::mesh::Mesh;
use mission_sim::progress::{Progress, summary_table};
use mission_sim::report::{Report, StageTimer, StoneRecord, elevation_svg};
use mission_sim::sensors::{ExternalCloudParams, external_cloud};
use mission_sim::site::{Site, StillParams, StoneId};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::{
    ConfirmParams, InventoryStone, MissionError, PlaceEnd, PlaceEvidence, PlannerPorts,
    WallMissionConfig, as_built_feedback, as_built_of, default_wall_frame, dump_plan_request,
    face_grids, find_stone, flip, inventory_stone, lay_stock_field, nearest_record,
    nearest_record_any, outcome_summary, place_stone, placed_stone_points, placement_evidence,
    prepare_out, remeasure_terrain, stage_err, start_penetrations, target_extent, target_from_mesh,
    terrain_map, unmeasured_support, wall_prism,
};
use mission_sim::field::{Robot, World, ground_z_at, pose7, vertical_tilt_deg};

/// The flip chance of one stone in the build loop (the reorientation runs at most once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum FlipChance {
    /// Not used yet.
    #[default]
    Unused,
    /// Its first `AllCollideAtPick` was sent back without a flip (`defer_flip`); the next
    /// try may flip.
    Deferred,
    /// Flipped, or given up.
    Used,
}

/// What the build loop remembers of one inventory stone's failed tries.
#[derive(Debug, Clone, Default)]
struct Tries {
    /// Failed tries that count against `build_retries` (a deferred flip does not).
    failed: usize,
    /// Stones placed when it last failed: it is planned again once the wall has changed.
    since: Option<usize>,
    /// Its flip chance.
    flip: FlipChance,
    /// The reason of every failed try, oldest first.
    reasons: Vec<String>,
}

impl Tries {
    /// Whether the stone may be planned with `n_placed` stones on the wall: never failed,
    /// or the wall changed since.
    fn plannable(&self, n_placed: usize) -> bool {
        self.since.is_none_or(|n| n_placed > n)
    }

    /// Books a failed try that left the stone where the robot believes it (`end` is
    /// [`PlaceEnd::PickPlanning`] or [`PlaceEnd::Failed`]); returns whether it goes back
    /// to the inventory. `flip_now`: the try was one of the deferred flips given when
    /// nothing else was left; `defer`: `defer_flip` is on and the mission flips at all.
    fn after_failure(
        &mut self,
        end: PlaceEnd,
        why: String,
        n_placed: usize,
        flip_now: bool,
        defer: bool,
        retries: usize,
    ) -> bool {
        self.reasons.push(why);
        self.since = Some(n_placed);
        if flip_now || matches!(end, PlaceEnd::Failed { flip_tried: true }) {
            self.flip = FlipChance::Used;
        }
        if defer
            && self.flip == FlipChance::Unused
            && matches!(end, PlaceEnd::PickPlanning { all_collide: true })
        {
            // its flip is put off: the wall is planned without it first
            self.flip = FlipChance::Deferred;
            return true;
        }
        self.failed += 1;
        self.failed <= retries
    }
}

/// The inventory stones (indices into `ids`) the build loop plans with now: those never
/// failed or failed before the last placement. When there are none, the stones whose flip
/// was put off (the second value is then `true`); an empty list ends the build.
fn select_active(ids: &[u64], tries: &HashMap<u64, Tries>, n_placed: usize) -> (Vec<usize>, bool) {
    let active: Vec<usize> = (0..ids.len())
        .filter(|&i| tries.get(&ids[i]).is_none_or(|t| t.plannable(n_placed)))
        .collect();
    if !active.is_empty() {
        return (active, false);
    }
    let deferred = (0..ids.len())
        .filter(|&i| {
            tries
                .get(&ids[i])
                .is_some_and(|t| t.flip == FlipChance::Deferred)
        })
        .collect();
    (deferred, true)
}

/// (session 20) Up to `n` of the plan's other feasible poses of its chosen stone, cheapest
/// first, with their costs: each at least 5 cm or 10° from the chosen pose and from the
/// poses kept before it. The planner's whole-wall check ran on the chosen pose only; with
/// `--anchor all` (the default) it holds the placed stones fixed, as the candidate's own
/// physics check did.
/// Only poses whose rotation from the stone's `current` orientation tilts the vertical by
/// at most `max_tilt_deg` are kept (a grasp tilted a from vertical at the pick is tilted at
/// least that tilt − a at the place: session 20's 12-stone dev runs s4 / s8 found every
/// "none reachable" pick at a planned tilt of 80–151°).
fn reach_alternatives(
    plan: &WallPlan,
    current: &UnitQuaternion<f64>,
    max_tilt_deg: f64,
    n: usize,
) -> Vec<(Isometry3<f64>, f64)> {
    match plan.stone {
        Some(stone) => feasible_alternatives(
            &plan.candidates,
            stone,
            &plan.t_world_stone,
            current,
            max_tilt_deg,
            n,
        ),
        None => Vec::new(),
    }
}

/// The poses of [`reach_alternatives`] from the candidate reports of a plan that chose
/// stone `stone` at `chosen`.
fn feasible_alternatives(
    candidates: &[CandidateReport],
    stone: usize,
    chosen: &Isometry3<f64>,
    current: &UnitQuaternion<f64>,
    max_tilt_deg: f64,
    n: usize,
) -> Vec<(Isometry3<f64>, f64)> {
    let mut feasible: Vec<&CandidateReport> = candidates
        .iter()
        .filter(|c| c.stone == stone && c.outcome == CandidateOutcome::Feasible)
        .filter(|c| vertical_tilt_deg(current, &c.t_world_stone.rotation) <= max_tilt_deg)
        .collect();
    feasible.sort_by(|a, b| a.terms.total.total_cmp(&b.terms.total));
    let distinct = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
        (a.translation.vector - b.translation.vector).norm() > 0.05
            || a.rotation.angle_to(&b.rotation) > 10f64.to_radians()
    };
    let mut kept: Vec<(Isometry3<f64>, f64)> = Vec::new();
    for c in feasible {
        if kept.len() >= n {
            break;
        }
        if distinct(&c.t_world_stone, chosen)
            && kept.iter().all(|(t, _)| distinct(&c.t_world_stone, t))
        {
            kept.push((c.t_world_stone, c.terms.total));
        }
    }
    kept
}

/// Whether the robot believes a stone centred at `p` is part of the wall: over a goal
/// face's extent, within 0.1 m of the target volume and not above its top by more than
/// 0.1 m (the truth test of the report, on the belief).
fn believed_in_wall(target: &WallTarget, p: &Point3<f64>) -> bool {
    let (d, covered) = target.outside_distance(p);
    covered && d <= 0.1 && target.top_at(p.x, p.y).is_some_and(|z| p.z <= z + 0.1)
}

/// The believed stones' model samples at their believed poses (map frame), one list per
/// stone: the footprints `remeasure_terrain_keeping` keeps.
fn placed_models(placed: &[InventoryStone]) -> Vec<Vec<Point3<f64>>> {
    placed
        .iter()
        .map(|s| s.samples.iter().map(|q| s.t_map_model * q).collect())
        .collect()
}

/// (session 17) After a whole-wall check failure: the believed wall settled alone in the
/// planner's physics (`final_check_time`); the placed stone the planner's failed checks all
/// blamed (`blamed`, drystone-planner's `WallPlanStats::blocking_stone`) and each placed
/// stone that moves there more than 1 cm (two at most, the blamed one and those that move
/// most) is rescanned and ICP-refined from its belief and from its
/// settled pose (the pose the rescan supports best wins). Shown in the rescan: its belief becomes it; not
/// shown (`confirm`): it is removed from the as-built state with the reason and the ground
/// around it re-measured. Returns whether the believed wall changed.
#[allow(clippy::too_many_arguments)]
fn remeasure_moving_stones(
    world: &mut crate::World,
    robot: &mut crate::Robot,
    placed: &mut Vec<InventoryStone>,
    terrain: &mut drystone_planner::wall::ElevationMap,
    wcfg: &WallConfig,
    blamed: Option<usize>,
    confirm: Option<&ConfirmParams>,
    cfg: &WallMissionConfig,
    report: &mut Report,
    progress: &Progress,
) -> bool {
    let ab = as_built_of(terrain, placed);
    let Ok(st) = drystone_planner::wall::settle_wall(&ab, wcfg, wcfg.final_check_time) else {
        return false;
    };
    let mut moving: Vec<(usize, f64)> = st
        .displacement
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, d)| *d > 0.01)
        .collect();
    moving.sort_by(|a, b| b.1.total_cmp(&a.1));
    moving.truncate(2);
    // the stone the planner's failed checks all blamed comes first
    if let Some(k) = blamed.filter(|&k| k < placed.len()) {
        moving.retain(|m| m.0 != k);
        moving.insert(0, (k, st.displacement.get(k).copied().unwrap_or(0.0)));
        moving.truncate(2);
    }
    let trace = mission_sim::field::trace_enabled();
    if trace {
        eprintln!(
            "[trace] whole-wall check failed; the believed wall alone moves: {:?}",
            st.displacement
                .iter()
                .map(|d| (d * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }
    let mut changed = false;
    let mut removed: Vec<usize> = Vec::new();
    for &(i, d) in &moving {
        let Some(s) = placed.get(i) else {
            continue;
        };
        let c = Point3::from(s.t_map_model.translation.vector);
        progress.show("build", 0, "re-measure a moving stone");
        let Ok(rays) = robot.local_scan_rays(world, &c, 1.6) else {
            continue;
        };
        let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        let others: Vec<Vec<Point3<f64>>> = placed
            .iter()
            .enumerate()
            .filter(|(j, o)| *j != i && (o.t_map_model.translation.vector - c.coords).norm() < 3.5)
            .map(|(_, o)| o.samples.iter().map(|p| o.t_map_model * p).collect())
            .collect();
        let own = placed_stone_points(&scan, terrain, &others, 0.05, 0.04);
        // ICP from its belief and from its settled pose; the pose the rescan shows best
        // (most support) wins, the belief itself included
        let evidence_at = |t: &Isometry3<f64>| {
            let pts: Vec<Point3<f64>> = s.samples.iter().map(|p| t * p).collect();
            placement_evidence(&pts, &own, 0.04)
        };
        let mut at = s.t_map_model;
        let mut ev = evidence_at(&at);
        let mut fit = None;
        for start in [s.t_map_model, st.poses[i]] {
            if let Some((t, rmse)) =
                mission_sim::field::relocalize_with(&robot.icp, &s.samples, &own, &start)
            {
                let e = evidence_at(&t);
                if e.support >= ev.support {
                    (at, ev, fit) = (t, e, Some((t, rmse)));
                }
            }
        }
        let name = report
            .stones
            .get(s.record)
            .map(|r| r.name.clone())
            .unwrap_or_default();
        let shown = confirm.is_none_or(|cp| ev.confirms(cp.min_support));
        let moved = (at.translation.vector - s.t_map_model.translation.vector).norm();
        let note = format!(
            "re-measured {name} ({}moves {d:.3} m in the believed wall alone): ICP {}, {moved:.3} m from its belief, support {:.3} ({} points){}",
            if Some(i) == blamed {
                "blamed by the planner's checks; "
            } else {
                ""
            },
            if fit.is_some() { "ok" } else { "failed" },
            ev.support,
            ev.inliers,
            if shown {
                ""
            } else {
                "; not shown: removed from the as-built state"
            }
        );
        if trace {
            eprintln!("[trace] {note}");
        }
        progress.note(&note);
        report.notes.push(note);
        robot.map.retain(|p| (p - c).norm() > 1.2);
        robot.map.extend(scan.iter().copied());
        if shown {
            let updated = fit.is_some() && moved > 0.002;
            if updated {
                if let Some(s) = placed.get_mut(i) {
                    s.t_map_model = at;
                }
                changed = true;
            }
            if cfg.anchor_rule != crate::AnchorRule::Off {
                // session 18: shown, yet the planner's physics cannot hold it: the
                // planner takes it as fixed where the rescan shows it
                if let Some(s) = placed.get_mut(i)
                    && !s.wall_stone.is_anchored()
                {
                    crate::as_built::anchor(s);
                    let note = format!(
                        "{name}: shown by the rescan but moves {d:.3} m in the planner's physics; anchored (a fixed body in the planner's checks)"
                    );
                    progress.note(&note);
                    report.notes.push(note);
                    changed = true;
                }
            } else if !updated && cfg.moving_to_ground && d > 0.05 {
                // the rescan shows it where the robot believes it, yet the planner's
                // physics cannot hold it there: it becomes ground to the planner (the
                // terrain re-measured from the rescan, the stone's points included)
                removed.push(i);
                remeasure_terrain(terrain, &scan, &others, &c, 1.0, 0.06);
                let note = format!(
                    "{name}: shown where believed but moves {d:.3} m in the planner's physics; now part of the planner's ground"
                );
                progress.note(&note);
                report.notes.push(note);
                changed = true;
            }
        } else {
            removed.push(i);
            if let Some(r) = report.stones.get_mut(s.record) {
                r.status = "failed".into();
                r.reason = Some(format!(
                    "placed, then re-measured after a whole-wall check failure: the rescan does not show it at its believed pose (support {:.2}); removed from the as-built state",
                    ev.support
                ));
            }
            if cfg.remeasure_ground {
                crate::remeasure_terrain_keeping(
                    terrain,
                    &scan,
                    &others,
                    &c,
                    1.6,
                    0.06,
                    cfg.remeasure_keep_footprints,
                );
            }
            changed = true;
        }
    }
    removed.sort_unstable();
    for i in removed.into_iter().rev() {
        placed.remove(i);
    }
    changed
}

/// Runs the wall mission; the report is also written to `cfg.out` after every stone.
///
/// # Errors
/// Bad input ([`MissionError::Input`], [`MissionError::Output`]) or a stage that cannot be
/// routed around (site construction, mapping).
pub fn run(cfg: &WallMissionConfig) -> Result<Report, MissionError> {
    let t_start = Instant::now();
    cfg.validate()?;
    prepare_out(&cfg.out)?;
    // ---- target (designer input)
    let target_mesh = match &cfg.target {
        Some(p) => Mesh::read_ply(p)
            .map_err(|e| MissionError::Input(format!("--target {}: {e}", p.display())))?,
        None => wall_prism(cfg.wall, &default_wall_frame(cfg.wall[0])),
    };
    let target = target_from_mesh(&target_mesh)?;
    target_mesh
        .write_ply(&cfg.out.join("target.ply"), "wall_mission target")
        .map_err(|e| MissionError::Output {
            path: cfg.out.display().to_string(),
            reason: e.to_string(),
        })?;
    let wall_centre = target.t_world_wall.translation.vector;

    let mut report = Report {
        mission: "wall".into(),
        seed: cfg.seed,
        stones_total: cfg.stones,
        mapping: "cabin swing scans (2 VLP-16 at heap-model mounts, self-filtered) fused with the known HEAP pose; drone cloud registered by pcseg segment registration (icp-slam ICP port), ICP from the survey prior if that is rejected".into(),
        planner: "drystone-planner wall::plan_next_stone (SPFH descriptors built in, icp-slam ICP port)".into(),
        ..Default::default()
    };
    let mut progress = Progress::new(cfg.stones, cfg.quiet);

    // ---- the simulated site (truth)
    let e_site = stage_err("site");
    let mut site = Site::new(cfg.site_params(cfg.seed)).map_err(|x| e_site(x.to_string()))?;
    let (laid, notes) = lay_stock_field(cfg, &mut site, &wall_centre)?;
    report.notes.extend(notes);
    for k in 0..laid {
        report.stones.push(StoneRecord {
            name: format!("s{k:02}"),
            status: "skipped".into(),
            reason: Some("not seen by the mapping".into()),
            ..Default::default()
        });
    }
    site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    // park the arm: gripper up and in front of the cabin
    let (mut world, mut robot) = crate::harness::parked_heap(cfg, site, cfg.seed)?;

    let mut inventory: Vec<InventoryStone> = Vec::new();
    let mut placed: Vec<InventoryStone> = Vec::new();

    // ---- map: swing scans fused with the known pose
    let mut timer = StageTimer::default();
    progress.show("map", 0, "swing scan");
    let (map, raw_len, n_yaws) =
        timer.time("mapping", || robot.swing_map(&mut world, cfg.swing_step))?;
    progress.note(&format!(
        "map: {} points ({} raw) from {} yaws",
        map.len(),
        raw_len,
        n_yaws
    ));
    robot.map = map;

    // ---- external (drone) cloud: register and merge
    progress.show("map", 0, "external cloud");
    let ext_p = ExternalCloudParams {
        spacing: 0.08,
        size: 20.0,
        ..Default::default()
    };
    let drone = external_cloud(&world.site, &ext_p, cfg.seed ^ 0xd0)
        .map_err(|x| stage_err("external")(x.to_string()))?;
    match timer.time("registration", || {
        let own = cfg.drone_self_filter.then_some(&world.gripper_body);
        robot.merge_external(own, &drone, &ext_p, cfg.seed)
    }) {
        Ok(note) => report.notes.push(note),
        Err(why) => report
            .notes
            .push(format!("external cloud not merged: {why}")),
    }

    // ---- segmentation of the stock field
    progress.show("map", 0, "segmentation");
    let stock: Vec<Point3<f64>> = robot
        .map
        .iter()
        .filter(|p| in_stock_region(p, cfg, &wall_centre))
        .copied()
        .collect();
    let seg = timer
        .time("segmentation", || {
            pcseg::segment::segment(&stock, &stock_segment_params(cfg.seed))
        })
        .map_err(|x| stage_err("segmentation")(x.to_string()))?;
    if !seg.ground.is_empty() {
        let gz = ground_z_at(&seg, &stock);
        if let Ok(pl) = Plane::new(Vector3::z(), Point3::new(0.0, 0.0, gz)) {
            robot.ground = pl;
        }
    }
    // (session 20) the segments as point lists; segments of several stones bridged by low
    // points split (`cfg.segment_split_cut`)
    let mut segments: Vec<Vec<Point3<f64>>> = Vec::with_capacity(seg.segments.len());
    for s in &seg.segments {
        let pts: Vec<Point3<f64>> = s.indices.iter().map(|&i| stock[i]).collect();
        match cfg.segment_split_cut {
            Some(cut) => {
                let parts = crate::split_bridged_segment(&pts, cut, 0.12, 40);
                if parts.len() > 1 {
                    report.notes.push(format!(
                        "segment of {} points split into {} ({:?} points)",
                        pts.len(),
                        parts.len(),
                        parts.iter().map(Vec::len).collect::<Vec<_>>()
                    ));
                }
                segments.extend(parts);
            }
            None => segments.push(pts),
        }
    }
    if mission_sim::field::trace_enabled() {
        // truth, trace only: which simulated stones each segment's points lie nearest to
        // (session 20: nearest true surface vertex within 20 cm; up to session 19 the
        // nearest stone centre, which gave a large stone's far points to its neighbours)
        let mut verts: Vec<Point3<f64>> = Vec::new();
        let mut owner: Vec<usize> = Vec::new();
        for k in 0..cfg.stones {
            if let (Ok(t), Some(st)) = (
                world.site.stone_pose(StoneId(k)),
                world.site.stones().get(k),
            ) {
                for v in &st.mesh.vertices {
                    verts.push(t * v);
                    owner.push(k);
                }
            }
        }
        let tree = icp_slam::PointTree::new(&verts).ok();
        let mut seen = vec![0usize; cfg.stones];
        let mut merged = 0;
        for sg in &segments {
            let mut hits = vec![0usize; cfg.stones];
            for p in sg {
                if let Some((i, d2)) = tree.as_ref().map(|t| t.nearest(p))
                    && d2 < 0.04
                    && let Some(&k) = owner.get(i)
                {
                    hits[k] += 1;
                }
            }
            let stones: Vec<usize> = (0..hits.len()).filter(|&k| hits[k] >= 20).collect();
            if stones.len() > 1 {
                merged += 1;
                eprintln!(
                    "[trace] segment of {} points spans stones {stones:?}",
                    sg.len()
                );
            }
            for k in stones {
                seen[k] += 1;
            }
        }
        let unseen: Vec<usize> = (0..seen.len()).filter(|&k| seen[k] == 0).collect();
        let split: Vec<usize> = (0..seen.len()).filter(|&k| seen[k] > 1).collect();
        eprintln!(
            "[trace] segmentation vs truth: {} segments, {merged} span several stones; stones in no segment: {unseen:?}; stones in several: {split:?}",
            segments.len()
        );
    }
    progress.note(&format!(
        "segmentation: {} segments (stones in the field: {})",
        segments.len(),
        cfg.stones
    ));
    report.notes.push(format!(
        "segments found: {} of {} stones",
        segments.len(),
        cfg.stones
    ));

    // ---- inventory phase: grasp each segment, spin scan, reconstruct, set down
    // nearest to the machine first
    segments.sort_by(|a, b| {
        let ra = pcseg::centroid(a).coords.xy().norm();
        let rb = pcseg::centroid(b).coords.xy().norm();
        ra.total_cmp(&rb)
    });
    let mut unmatched_records: Vec<usize> = (0..cfg.stones).collect();
    // (session 20) the inventory phase's own centred closing, if set
    let build_centre_closing = robot.pick_rules.centre_closing;
    if let Some(c) = cfg.inventory_centre_closing {
        robot.pick_rules.centre_closing = c;
    }
    // (session 24) where an inventory step left no stone in the inventory (the robot's
    // knowledge: the segment centroids), for the second look
    let mut failed_at: Vec<Point3<f64>> = Vec::new();
    for (k, segpts) in segments.iter().enumerate() {
        let joined = inventory_segment(
            &mut world,
            &mut robot,
            &progress,
            cfg,
            k,
            segpts,
            &mut inventory,
            &mut unmatched_records,
            &mut report,
            t_start,
        );
        if !joined {
            failed_at.push(pcseg::centroid(segpts));
        }
    }
    if cfg.second_look {
        // (session 24) a second swing scan after the inventory phase: what it sees in the
        // stock field that no inventory stone (at its believed pose) explains and that is not
        // where an inventory step failed is a stone the first segmentation merged with a
        // neighbour ("not seen by the mapping")
        progress.show("inventory", segments.len(), "second look");
        match second_look_segments(
            &mut world,
            &mut robot,
            cfg,
            &wall_centre,
            &inventory,
            &failed_at,
        ) {
            Ok((found, note)) => {
                report.notes.push(note.clone());
                progress.note(&note);
                for (j, segpts) in found.iter().enumerate() {
                    inventory_segment(
                        &mut world,
                        &mut robot,
                        &progress,
                        cfg,
                        segments.len() + j,
                        segpts,
                        &mut inventory,
                        &mut unmatched_records,
                        &mut report,
                        t_start,
                    );
                }
            }
            Err(e) => report.notes.push(format!("second look: not made: {e}")),
        }
    }
    robot.pick_rules.centre_closing = build_centre_closing;
    // the build phase counts grasps from here on
    let inv_attempts: Vec<(usize, usize, usize)> = report
        .stones
        .iter()
        .map(|s| (s.grasp_attempts, s.grasp_successes, s.slips))
        .collect();
    for s in &mut report.stones {
        s.stage_seconds.retain(|_, _| true);
    }
    report.notes.push(format!(
        "inventory phase: {} of {} stones scanned and reconstructed; grasp attempts {} (successes {}, slips {})",
        inventory.len(),
        cfg.stones,
        inv_attempts.iter().map(|a| a.0).sum::<usize>(),
        inv_attempts.iter().map(|a| a.1).sum::<usize>(),
        inv_attempts.iter().map(|a| a.2).sum::<usize>()
    ));
    if cfg.inventory_only {
        // (session 20) stop here: the report holds the inventory phase only
        report
            .notes
            .push("stopped after the inventory phase (--inventory-only)".into());
        finish_report(&mut report, &cfg.out, t_start)?;
        return Ok(report);
    }
    for s in &mut report.stones {
        s.grasp_attempts = 0;
        s.grasp_successes = 0;
        s.slips = 0;
    }

    // ---- build phase
    let (lo, hi) = target_extent(&target);
    let mut terrain = terrain_map(
        &robot.map,
        [lo.x - 1.0, lo.y - 1.0],
        [hi.x + 1.0, hi.y + 1.0],
        cfg.terrain_cell,
    )
    .map_err(|x| stage_err("terrain map")(x.to_string()))?;
    let wcfg = WallConfig {
        max_physics_candidates: cfg.planner_physics_candidates,
        // Prefer targets close to the stone's current orientation: the missions have no
        // reorientation step yet, and a target tilted 90–170° from the pick pose (what the
        // planner chose without this term) leaves no grasp that works at both pick and
        // place (every one collides with the ground at the pick: `AllCollideAtPick`).
        w_rotation: cfg.planner_rotation_weight,
        final_check_absolute: cfg.planner_final_check_absolute,
        settle_as_built: cfg.planner_settle_as_built,
        wall_check_budget: cfg.planner_check_budget,
        // session 21: the tilt of the stone's vertical (off by default)
        max_tilt: cfg.planner_max_tilt_deg.to_radians(),
        w_tilt: cfg.planner_tilt_weight,
        // session 22: the plan robustness check (off by default)
        robust_variants: cfg.planner_robust_variants,
        // session 24: damped rolled candidates (off by default)
        roll_damping: cfg.planner_roll_damping,
        // session 25: the planner's drop fallback, pinned off here (planner default 12)
        drop_fallback: cfg.planner_drop_fallback,
        ..WallConfig::default()
    };
    let mut ports = PlannerPorts {
        icp: robot.icp.clone(),
        align_calls: 0,
        align_seconds: 0.0,
    };
    let flip_params = cfg
        .reorient
        .then(|| flip::FlipParams::from_config(cfg, cfg.seed));
    let mut k_build = 0;
    // per inventory id: what the build loop remembers of the stone's failed tries
    let mut tries: HashMap<u64, Tries> = HashMap::new();
    let confirm = cfg.confirm_min_support.map(|m| ConfirmParams {
        min_support: m,
        inlier: 0.04,
        refind_radius: cfg.refind_radius,
    });
    // the as-built state's version: counts placements and every other change of the
    // believed wall (a stone removed or re-measured, the ground re-measured); a stone that
    // failed waits for the next version
    let mut wall_version = 0usize;
    // session 22: the wall version the last wall recheck saw (`--recheck-wall`)
    let mut rechecked_at: Option<usize> = None;
    // wall versions at which the moving placed stones were re-measured (once per version)
    let mut remeasured_at: Option<usize> = None;
    // seconds of each build step (plan + place), for the time budget
    let mut step_s: Vec<f64> = Vec::new();
    while !inventory.is_empty() {
        // the stones to plan with now: not given up, and the wall changed since their last
        // failure (a plan on the same wall would come out the same)
        let n_placed = wall_version;
        let ids: Vec<u64> = inventory.iter().map(|s| s.id).collect();
        let (active, flip_now) = select_active(&ids, &tries, n_placed);
        if active.is_empty() {
            break;
        }
        // the time budget: no planner call that would end after it
        if let Some(budget) = cfg.time_budget_s {
            let elapsed = t_start.elapsed().as_secs_f64();
            // (0 before the first step)
            let next = mission_sim::report::median(&step_s);
            if elapsed + next > budget {
                let why = format!(
                    "time budget: {elapsed:.0} s elapsed, a build step takes {next:.0} s (median), budget {budget:.0} s"
                );
                progress.note(&why);
                report.notes.push(format!("build stopped: {why}"));
                for s in &inventory {
                    let t = tries.entry(s.id).or_default();
                    t.reasons.push(why.clone());
                }
                break;
            }
        }
        let t_step = Instant::now();
        k_build += 1;
        // session 22 (`--recheck-wall`): on a changed wall, the placed stones the wall's
        // rescan passes through are taken out of the as-built state before planning
        if cfg.planner_recheck_wall && rechecked_at != Some(wall_version) && !placed.is_empty() {
            rechecked_at = Some(wall_version);
            progress.show("build", k_build, "wall recheck");
            let centre = Point3::from((lo.coords + hi.coords) / 2.0);
            let radius = (hi - lo).norm() / 2.0 + 0.5;
            match robot.local_scan_rays(&mut world, &centre, radius) {
                Ok(rays) => {
                    let seen = crate::recheck::core_rays(&rays, &placed);
                    let mut k = placed.len();
                    while k > 0 {
                        k -= 1;
                        if seen.get(k).is_some_and(|c| c.absent()) {
                            let s = placed.remove(k);
                            let c = seen[k];
                            let name = report
                                .stones
                                .get(s.record)
                                .map_or(String::new(), |r| r.name.clone());
                            let note = format!(
                                "wall recheck: {name} (inv{}) taken out of the as-built state: {} of {} scan rays into its believed body pass through it",
                                s.id, c.through, c.entering
                            );
                            progress.note(&note);
                            report.notes.push(note);
                        }
                    }
                    if placed.len() < seen.len() {
                        wall_version += 1;
                        rechecked_at = Some(wall_version);
                    }
                }
                Err(e) => report
                    .notes
                    .push(format!("wall recheck: rescan failed: {e}")),
            }
        }
        progress.show("build", k_build, "planning");
        let as_built = as_built_of(&terrain, &placed);
        let stones: Vec<WallStone> = inventory
            .iter()
            .map(|s| {
                let mut w = s.wall_stone.clone();
                // the model frame's orientation as the robot believes it now
                w.current_orientation = Some(s.t_map_model.rotation);
                w
            })
            .collect();
        let active_stones: Vec<WallStone> = active.iter().map(|&i| stones[i].clone()).collect();
        let t_plan = Instant::now();
        let plan = plan_next_stone(&target, &as_built, &active_stones, &wcfg, &mut ports);
        let plan_s = t_plan.elapsed().as_secs_f64();
        // diagnosis: failing requests with `WALL_MISSION_DUMP_PLAN`, every request when
        // `WALL_MISSION_DUMP_PLAN_ALL` is set as well (the first one holds the whole inventory)
        if let Ok(p) = &plan
            && (p.status != WallPlanStatus::Planned
                || std::env::var_os("WALL_MISSION_DUMP_PLAN_ALL").is_some())
            && let Some(dir) = std::env::var_os("WALL_MISSION_DUMP_PLAN")
        {
            let planned: Vec<InventoryStone> =
                active.iter().map(|&i| inventory[i].clone()).collect();
            let path = dump_plan_request(
                Path::new(&dir),
                &target_mesh,
                &terrain,
                &world.site,
                &report,
                &placed,
                &planned,
                &wcfg,
                cfg.planner_physics_tolerance,
                &p.reason,
            );
            progress.note(&format!("planner request written to {path}"));
        }
        if mission_sim::field::trace_enabled() {
            let tris: usize = active_stones.iter().map(|s| s.mesh().triangles.len()).sum();
            let hull_v: usize = active_stones.iter().map(|s| s.hull().vertices.len()).sum();
            if let Ok(p) = &plan {
                eprintln!(
                    "[trace] wall planning: {plan_s:.1} s; {} stones ({tris} triangles, {hull_v} hull vertices), {} placed; fitted {}, geometric ok {}, simulated {}, geometry {:.1} s, physics {:.1} s; ICP port {} calls {:.1} s",
                    active_stones.len(),
                    placed.len(),
                    p.stats.fitted,
                    p.stats.geometric_ok,
                    p.stats.simulated,
                    p.stats.seconds_geometry,
                    p.stats.seconds_physics,
                    ports.align_calls,
                    ports.align_seconds
                );
            }
            if let Ok(p) = &plan
                && p.status != WallPlanStatus::Planned
            {
                eprintln!(
                    "[trace] no-solution outcomes: {}",
                    outcome_summary(&p.candidates)
                );
                // do the candidates physics would settle start inside the placed stones'
                // hulls or the terrain? The same request once more with physics on one
                // candidate only, so that the rest come back with their fitted poses
                let probe_cfg = WallConfig {
                    max_physics_candidates: 1,
                    max_physics_rounds: 1,
                    prescreen_candidates: 0,
                    ..wcfg
                };
                if let Ok(q) =
                    plan_next_stone(&target, &as_built, &active_stones, &probe_cfg, &mut ports)
                {
                    let pens = start_penetrations(&q.candidates, &active_stones, &as_built, 12);
                    eprintln!(
                        "[trace] fitted start poses of the {} cheapest unsimulated candidates: penetration (terrain m, placed hulls m): {:?}",
                        pens.len(),
                        pens.iter()
                            .map(|(t, h)| format!("({t:.3}, {h:.3})"))
                            .collect::<Vec<_>>()
                    );
                }
            }
            ports.align_calls = 0;
            ports.align_seconds = 0.0;
        }
        // session 14: a plan whose support is mostly unmeasured surface is set aside and
        // the planner asked again without that stone (`max_unmeasured_support`)
        let mut plan = plan;
        let mut plan_map: Vec<usize> = active.clone();
        let mut replan_s = 0.0;
        // session 34 (`--planner-escalate`): a call that found no solution is made once more
        // with a wider search when the time budget has room for three median build steps
        if cfg.planner_escalate
            && matches!(&plan, Ok(p) if p.status != WallPlanStatus::Planned)
            && cfg.time_budget_s.is_none_or(|b| {
                t_start.elapsed().as_secs_f64() + 3.0 * mission_sim::report::median(&step_s) < b
            })
        {
            let wide = escalated(&wcfg);
            let t_re = Instant::now();
            let next = plan_next_stone(&target, &as_built, &active_stones, &wide, &mut ports);
            replan_s += t_re.elapsed().as_secs_f64();
            let found = matches!(&next, Ok(p) if p.status == WallPlanStatus::Planned);
            let note = format!(
                "planner: no solution; the wider search {} ({:.1} s)",
                if found {
                    "found one"
                } else {
                    "found none either"
                },
                t_re.elapsed().as_secs_f64()
            );
            progress.note(&note);
            report.notes.push(note);
            if found {
                plan = next;
            }
        }
        // session 26: the plan's shape check (`plan_shape_check`) sets aside the same way
        if cfg.max_unmeasured_support.is_some() || cfg.plan_shape_check.is_some() {
            let mut first = None;
            let mut excluded: Vec<usize> = Vec::new();
            loop {
                let verdict = match &plan {
                    Ok(p) if p.status == WallPlanStatus::Planned => {
                        p.stone.and_then(|i| plan_map.get(i)).and_then(|&k| {
                            let s = &inventory[k];
                            let unmeasured = cfg.max_unmeasured_support.and_then(|max_f| {
                                unmeasured_support(
                                    &s.wall_stone.mesh().vertices,
                                    &s.measured,
                                    &p.t_world_stone,
                                    &as_built,
                                    0.02,
                                    0.06,
                                    cfg.unmeasured_support_near_gripper
                                        .map(|near| (&s.gripper_boxes_model[..], near)),
                                )
                                .ok()
                                .filter(|c| c.unmeasured_fraction() > max_f)
                                .map(|c| {
                                    format!(
                                        "planner: inv{} planned on {} of {} contact samples unmeasured ({:.0} %); set aside",
                                        s.id,
                                        c.unmeasured,
                                        c.contact,
                                        100.0 * c.unmeasured_fraction()
                                    )
                                })
                            });
                            unmeasured
                                .or_else(|| {
                                    let sp = cfg.plan_shape_check?;
                                    let v = crate::shapecheck::plan_shape_check(
                                        &s.wall_stone,
                                        &s.measured,
                                        &p.t_world_stone,
                                        &as_built,
                                        &wcfg,
                                        &sp,
                                    );
                                    if mission_sim::field::trace_enabled() {
                                        eprintln!("[trace] plan shape check inv{}: {v:?}", s.id);
                                    }
                                    v.ok().filter(|v| v.fails).map(|v| {
                                        format!(
                                            "planner: inv{} plan not at rest for its reconstruction bulged by up to {:.2} m where unmeasured ({} vertices): moves {:.3} m {:.1} deg; set aside",
                                            s.id, sp.bulge, v.pushed, v.moved.0, v.moved.1
                                        )
                                    })
                                })
                                .map(|note| (k, note))
                        })
                    }
                    _ => None,
                };
                let Some((k, note)) = verdict else {
                    if !matches!(&plan, Ok(p) if p.status == WallPlanStatus::Planned)
                        && let Some((p0, m0)) = first.take()
                    {
                        // the replan found nothing: the first plan after all
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                };
                progress.note(&note);
                // session 15: the decision goes into the report too (`--quiet` hides notes)
                let spent = excluded.len() >= cfg.support_replans;
                report.notes.push(if spent {
                    format!("{note}: replans spent, the first plan taken")
                } else {
                    note
                });
                if spent {
                    if let Some((p0, m0)) = first.take() {
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                }
                excluded.push(k);
                let map: Vec<usize> = active
                    .iter()
                    .copied()
                    .filter(|i| !excluded.contains(i))
                    .collect();
                if map.is_empty() {
                    if let Some((p0, m0)) = first.take() {
                        plan = p0;
                        plan_map = m0;
                    }
                    break;
                }
                let subset: Vec<WallStone> = map.iter().map(|&i| stones[i].clone()).collect();
                let t_re = Instant::now();
                let next = plan_next_stone(&target, &as_built, &subset, &wcfg, &mut ports);
                replan_s += t_re.elapsed().as_secs_f64();
                let prev = std::mem::replace(&mut plan, next);
                if first.is_none() {
                    first = Some((prev, std::mem::replace(&mut plan_map, map)));
                } else {
                    plan_map = map;
                }
            }
        }
        let plan_s = plan_s + replan_s;
        let plan = match plan {
            Ok(p) if p.status == WallPlanStatus::Planned && p.stone.is_some() => p,
            Ok(p) if cfg.no_early_stop => {
                // the whole-wall check failed: do placed stones move in the believed wall?
                // Re-measure them, and plan again on the updated wall
                // (the planner names the placed stone every failed check blamed)
                let blamed = p.stats.blocking_stone();
                let wall_moved = blamed.is_some()
                    || p.stats.wall_blamed_checks + p.stats.wall_blamed_other > 0
                    || p.candidates
                        .iter()
                        .any(|c| matches!(c.outcome, CandidateOutcome::WallMoved(..)));
                if cfg.remeasure_moving
                    && wall_moved
                    && remeasured_at != Some(wall_version)
                    && !placed.is_empty()
                {
                    remeasured_at = Some(wall_version);
                    let changed = remeasure_moving_stones(
                        &mut world,
                        &mut robot,
                        &mut placed,
                        &mut terrain,
                        &wcfg,
                        blamed,
                        confirm.as_ref(),
                        cfg,
                        &mut report,
                        &progress,
                    );
                    if changed {
                        wall_version += 1;
                        remeasured_at = Some(wall_version);
                        step_s.push(t_step.elapsed().as_secs_f64());
                        continue;
                    }
                }
                // no stone of this set fits the wall as it is: each waits for the wall to
                // change (a later placement), a deferred flip is not given again
                for &i in &active {
                    let s = &inventory[i];
                    let pos = plan_map.iter().position(|&k| k == i);
                    let t = tries.entry(s.id).or_default();
                    t.since = Some(n_placed);
                    if flip_now {
                        t.flip = FlipChance::Used;
                    }
                    let stage = p
                        .stone_stages
                        .iter()
                        .find(|g| Some(g.stone) == pos)
                        .map(|g| format!("; its furthest stage {:?}", g.stage))
                        .unwrap_or_default();
                    let why = format!("planner: no solution: {}{stage}", p.reason);
                    t.reasons.push(why.clone());
                    let r = &mut report.stones[s.record];
                    r.status = "failed".into();
                    r.reason = Some(why);
                }
                progress.note(&format!(
                    "planner: no solution for {} stone(s) ({}); they wait for the wall to change",
                    active.len(),
                    p.reason
                ));
                step_s.push(t_step.elapsed().as_secs_f64());
                continue;
            }
            Ok(p) => {
                for s in &inventory {
                    let r = &mut report.stones[s.record];
                    r.status = "failed".into();
                    r.reason = Some(format!("planner: no solution: {}", p.reason));
                }
                progress.note(&format!(
                    "planner: no solution ({}); stopping the build",
                    p.reason
                ));
                break;
            }
            Err(e) => {
                for s in &inventory {
                    let r = &mut report.stones[s.record];
                    r.status = "failed".into();
                    r.reason = Some(format!("planner error: {e}"));
                }
                break;
            }
        };
        let idx = plan_map.get(plan.stone.unwrap_or(0)).copied().unwrap_or(0);
        // session 24 (`--grasp-check K`): the plan's choice and then its other feasible
        // candidates are checked for a reachable grasp before HEAP moves
        let t_check = Instant::now();
        let check = plan.stone.filter(|_| cfg.grasp_check > 0).and_then(|k| {
            crate::graspcheck::choose(
                &mut mission_sim::field::Ctx {
                    world: &mut world,
                    robot: &mut robot,
                    progress: &progress,
                },
                &placed,
                &inventory,
                &plan_map,
                &plan.candidates,
                k,
                &plan.t_world_stone,
                cfg.grasp_check,
                cfg.reach_tilt_filter_deg,
            )
        });
        // session 26 (`--reach-tilt-filter DEG`, without the grasp check): the plan's choice
        // and then its other feasible candidates, the first whose rotation from the stone's
        // believed orientation tilts the vertical by at most DEG
        let by_tilt = cfg.grasp_check == 0;
        let check = match (plan.stone, cfg.reach_tilt_filter_deg) {
            (Some(k), Some(deg)) if by_tilt => crate::graspcheck::choose_by_tilt(
                &inventory,
                &plan_map,
                &plan.candidates,
                k,
                &plan.t_world_stone,
                deg,
            ),
            _ => check,
        };
        let check_s = t_check.elapsed().as_secs_f64();
        let check_note = check.as_ref().map(|c| {
            let name = |i: usize| {
                inventory
                    .get(i)
                    .map_or("?".into(), |s| format!("inv{}", s.id))
            };
            if by_tilt {
                c.describe_tilt(&name(idx), &name(c.inventory))
            } else {
                c.describe(&name(idx), &name(c.inventory))
            }
        });
        let (idx, t_planned) = check
            .as_ref()
            .map_or((idx, plan.t_world_stone), |c| (c.inventory, c.t_target));
        let mut inv = inventory.remove(idx);
        let ri = inv.record;
        let mut t = tries.remove(&inv.id).unwrap_or_default();
        // the flip: at most once per stone; with `defer_flip` only once the stone's first
        // `AllCollideAtPick` sent it back and a replan without it has been tried
        let flip_allowed = match t.flip {
            FlipChance::Unused => !cfg.defer_flip,
            FlipChance::Deferred => true,
            FlipChance::Used => false,
        };
        let mut rec = std::mem::take(&mut report.stones[ri]);
        rec.status = "failed".into();
        // a retried stone: the last try's reason is in `t.reasons`
        rec.reason = None;
        *rec.stage_seconds.entry("wall_planning".into()).or_default() += plan_s;
        rec.planned_pose = Some(pose7(&t_planned));
        if let Some(note) = check_note {
            let stage = if by_tilt {
                "tilt_filter"
            } else {
                "grasp_check"
            };
            *rec.stage_seconds.entry(stage.into()).or_default() += check_s;
            progress.note(&format!("{}: {note}", rec.name));
            report
                .notes
                .push(format!("{}: {note} ({check_s:.1} s)", rec.name));
        }
        let mut stimer = StageTimer::default();
        let mut evidence = PlaceEvidence::default();
        // session 20: the plan's other feasible poses of this stone, for a pick that finds
        // none of its grasps reachable at the planned pose (`reach_alternatives`)
        let alternatives = match check.as_ref().filter(|c| c.switched()) {
            Some(c) => feasible_alternatives(
                &plan.candidates,
                c.stone,
                &c.t_target,
                &inv.t_map_model.rotation,
                cfg.reach_alternative_tilt_deg,
                cfg.reach_alternatives,
            ),
            None => reach_alternatives(
                &plan,
                &inv.t_map_model.rotation,
                cfg.reach_alternative_tilt_deg,
                cfg.reach_alternatives,
            ),
        };
        if mission_sim::field::trace_enabled()
            && let Some(k) = plan.stone
        {
            // the vertical tilt of the chosen pose and of the stone's other feasible poses
            let cur = &inv.t_map_model.rotation;
            let mut tilts: Vec<f64> = plan
                .candidates
                .iter()
                .filter(|c| c.stone == k && c.outcome == CandidateOutcome::Feasible)
                .map(|c| vertical_tilt_deg(cur, &c.t_world_stone.rotation))
                .collect();
            tilts.sort_by(f64::total_cmp);
            eprintln!(
                "[trace] reach alternatives: chosen pose tilts the vertical {:.0} deg; {} other feasible poses of the stone, tilts {:.0?} deg; {} kept (<= {:.0} deg, at most {})",
                vertical_tilt_deg(cur, &plan.t_world_stone.rotation),
                tilts.len(),
                tilts,
                alternatives.len(),
                cfg.reach_alternative_tilt_deg,
                cfg.reach_alternatives
            );
        }
        let mut t_goal = t_planned;
        let mut alt_used = 0usize;
        let res = loop {
            let attempts_before = rec.grasp_attempts;
            let events_before = world.site.stone_events().len();
            let res = place_stone(
                &mut world,
                &mut robot,
                &placed,
                &progress,
                &mut inv,
                &t_goal,
                flip_params.as_ref().filter(|_| flip_allowed),
                cfg.consistent_as_built.then_some(&terrain),
                cfg.place_icp_multistart.then_some(&terrain),
                cfg.place_until_touch,
                (cfg.place_icp_rest_starts && cfg.consistent_as_built).then_some((&terrain, &wcfg)),
                confirm.as_ref(),
                &cfg.inhand_params(),
                cfg.failed_refine,
                cfg.refine_explained,
                &mut evidence,
                &mut rec,
                &mut stimer,
            );
            crate::place::note_site_events(&world.site, events_before, &rec.name, &progress);
            // only when nothing was touched: no grasp attempt in this pick
            let reach_failed = matches!(res, Ok(PlaceEnd::PickPlanning { all_collide: false }))
                && rec.grasp_attempts == attempts_before
                && rec
                    .reason
                    .as_deref()
                    .is_some_and(|r| r.contains("reachable by HEAP"));
            let Some(next) = alternatives.get(alt_used).filter(|_| reach_failed) else {
                if alt_used > 0
                    && let Some(r) = rec.reason.take()
                {
                    rec.reason = Some(format!(
                        "{r} (the plan's pose {alt_used} of {} other feasible poses tried after the chosen one)",
                        alternatives.len()
                    ));
                }
                break res;
            };
            alt_used += 1;
            let note = format!(
                "{}: {}; the plan's feasible pose {} of {} instead (cost {:.3}, centre ({:.2}, {:.2}, {:.2}))",
                rec.name,
                rec.reason.take().unwrap_or_default(),
                alt_used,
                alternatives.len(),
                next.1,
                next.0.translation.vector.x,
                next.0.translation.vector.y,
                next.0.translation.vector.z
            );
            progress.note(&note);
            report.notes.push(note);
            t_goal = next.0;
            rec.planned_pose = Some(pose7(&t_goal));
            evidence = PlaceEvidence::default();
        };
        for (k, v) in stimer.seconds {
            *rec.stage_seconds.entry(k).or_default() += v;
        }
        let mut back_to_inventory = None;
        if let Some(ev) = evidence.at_belief {
            report.notes.push(format!(
                "placement evidence {}: support {:.3} ({} points){}",
                rec.name,
                ev.support,
                ev.inliers,
                if matches!(res, Ok(PlaceEnd::NotShown { .. })) {
                    format!(
                        "; not shown, re-find over {} clusters: {}",
                        evidence.clusters,
                        evidence.refound.map_or("no fit".into(), |e| format!(
                            "best support {:.3} ({} points)",
                            e.support, e.inliers
                        ))
                    )
                } else {
                    String::new()
                }
            ));
        }
        let tc = Point3::from(t_goal.translation.vector);
        let unbelieved = matches!(res, Ok(PlaceEnd::Unbelieved));
        match res {
            Ok(PlaceEnd::Unbelieved) => {
                // (session 28, `--failed-refine drop`) placed (the final check measures
                // where it lies) but not believed: out of the as-built state, the ground
                // around the goal re-measured from the rescan with its points included
                rec.status = "placed".into();
                let models = placed_models(&placed);
                let n = crate::remeasure_terrain_keeping(
                    &mut terrain,
                    &evidence.rescan,
                    &models,
                    &tc,
                    1.6,
                    0.06,
                    cfg.remeasure_keep_footprints,
                );
                report.notes.push(format!(
                    "{}: lost to the belief (no fit of the rescan): not in the as-built state; ground re-measured from the rescan, {n} terrain nodes changed by > 2 cm",
                    rec.name
                ));
                wall_version += 1;
            }
            Ok(PlaceEnd::Placed) => {
                rec.status = "placed".into();
                placed.push(inv);
                wall_version += 1;
            }
            Ok(PlaceEnd::NotShown { refound }) => {
                // the rescan does not show the stone where the robot believed it
                let p = Point3::from(inv.t_map_model.translation.vector);
                let on_wall = refound && believed_in_wall(&target, &p);
                let support = evidence.at_belief.map_or(0.0, |e| e.support);
                if on_wall {
                    rec.status = "placed".into();
                    progress.note(&format!(
                        "{}: not shown at the believed pose (support {support:.2}); re-found on the wall at ({:.2}, {:.2}, {:.2})",
                        rec.name, p.x, p.y, p.z
                    ));
                    placed.push(inv);
                } else {
                    rec.reason = Some(if refound {
                        format!(
                            "released, but the rescan does not show it at the believed pose (support {support:.2}); re-found off the wall at ({:.2}, {:.2}, {:.2}): removed from the as-built state",
                            p.x, p.y, p.z
                        )
                    } else {
                        format!(
                            "released, but the rescan does not show it at the believed pose (support {support:.2}) and the wider rescan did not find it: removed from the as-built state"
                        )
                    });
                }
                if cfg.remeasure_ground {
                    let models = placed_models(&placed);
                    let n = crate::remeasure_terrain_keeping(
                        &mut terrain,
                        &evidence.rescan,
                        &models,
                        &tc,
                        cfg.refind_radius.max(1.6),
                        0.06,
                        cfg.remeasure_keep_footprints,
                    );
                    report.notes.push(format!(
                        "{}: ground re-measured from the rescan, {n} terrain nodes changed by > 2 cm",
                        rec.name
                    ));
                }
                wall_version += 1;
            }
            Ok(end @ (PlaceEnd::PickPlanning { .. } | PlaceEnd::Failed { .. })) => {
                let why = rec.reason.clone().unwrap_or_else(|| "not placed".into());
                // the time budget: no later try in its last quarter
                let retries = if cfg
                    .time_budget_s
                    .is_some_and(|b| t_start.elapsed().as_secs_f64() > 0.75 * b)
                {
                    0
                } else {
                    cfg.build_retries
                };
                let again = t.after_failure(
                    end,
                    why.clone(),
                    wall_version,
                    flip_now,
                    cfg.defer_flip && flip_params.is_some(),
                    retries,
                );
                if again {
                    rec.reason = Some(format!(
                        "{why} (try {}; back in the inventory for a later try)",
                        t.reasons.len()
                    ));
                    back_to_inventory = Some((inv, t));
                } else if t.reasons.len() > 1 {
                    rec.reason = Some(format!(
                        "{why} (given up after {} tries; earlier: {})",
                        t.reasons.len(),
                        t.reasons[..t.reasons.len() - 1].join(" | ")
                    ));
                }
            }
            Ok(PlaceEnd::Lost) => {}
            Err(e) => rec.reason = Some(e.to_string()),
        }
        // truth, for the report only: where did the stone end up?
        if rec.status == "placed"
            && let Some(tid) = find_stone(&world.site, &rec.name)
            && let Ok(t) = world.site.stone_pose(tid)
        {
            let p = Point3::from(t.translation.vector);
            let (d, covered) = target.outside_distance(&p);
            rec.in_wall = Some(
                covered && d <= 0.1 && target.top_at(p.x, p.y).is_some_and(|z| p.z <= z + 0.1),
            );
        }
        if rec.status == "placed" && !unbelieved {
            as_built_feedback(
                &world.site,
                &report,
                &rec,
                &mut placed,
                &terrain,
                &wcfg,
                cfg,
            );
        }
        progress.note(&format!(
            "stone {} -> {} {}",
            rec.name,
            rec.status,
            rec.reason.clone().unwrap_or_default()
        ));
        report.stones[ri] = rec;
        if let Some((inv, t)) = back_to_inventory {
            tries.insert(inv.id, t);
            inventory.push(inv);
        } else {
            progress.finish_item();
        }
        step_s.push(t_step.elapsed().as_secs_f64());
        report.wall_clock_s = t_start.elapsed().as_secs_f64();
        report.aggregate();
        let _ = report.write(&cfg.out);
    }
    // the stones left: nothing more to try for them (the wall did not change since their
    // last failure)
    for s in &inventory {
        let r = &mut report.stones[s.record];
        r.status = "failed".into();
        if let Some(t) = tries.get(&s.id)
            && let Some((last, earlier)) = t.reasons.split_last()
        {
            r.reason = Some(if earlier.is_empty() {
                format!("{last} (nothing left to try)")
            } else {
                format!(
                    "{last} (nothing left to try after {} tries; earlier: {})",
                    t.reasons.len(),
                    earlier.join(" | ")
                )
            });
        }
    }
    report.aggregate();

    // ---- final checks (truth): stability, face accuracy, exports
    progress.show("report", cfg.stones, "stability check");
    let placed_ids: Vec<StoneId> = report
        .stones
        .iter()
        .filter(|s| s.status == "placed")
        .filter_map(|s| find_stone(&world.site, &s.name))
        .collect();
    let before: Vec<Isometry3<f64>> = placed_ids
        .iter()
        .filter_map(|&i| world.site.stone_pose(i).ok())
        .collect();
    for _ in 0..300 {
        world.site.step();
    }
    let mut max_disp: f64 = 0.0;
    for (i, id) in placed_ids.iter().enumerate() {
        if let (Ok(t), Some(b)) = (world.site.stone_pose(*id), before.get(i)) {
            max_disp = max_disp.max((t.translation.vector - b.translation.vector).norm());
        }
    }
    report.max_settle_displacement_m = max_disp;
    // (session 21) placed stones that fell through or off the terrain: their own class
    let left_site = crate::left_site_check(&world.site, &mut report);
    report.stable = !placed_ids.is_empty() && max_disp <= 0.02 && left_site == 0;
    let grids = face_grids(&world.site, &target, 0.1);
    let cells: usize = grids.iter().map(|g| g.values.len()).sum();
    let within: f64 = grids
        .iter()
        .map(|g| g.within_fraction(0.1) * g.values.len() as f64)
        .sum();
    report.face_within_10cm_fraction = if cells > 0 {
        within / cells as f64
    } else {
        0.0
    };
    let with_vals: Vec<f64> = grids
        .iter()
        .flat_map(|g| g.values.iter().flatten().map(|d| d.abs()))
        .collect();
    report.face_deviation_mean_m = mission_sim::report::mean(&with_vals);
    let svg = elevation_svg(&[("front face", &grids[0]), ("back face", &grids[1])]);
    let _ = std::fs::write(cfg.out.join("elevation.svg"), svg);
    let _ = world.site.export(&cfg.out.join("as_built.obj"));
    let _ = world.site.export(&cfg.out.join("as_built.ply"));
    if cfg.fill_gripper_holes {
        report.notes.push(format!(
            "assumption: the spin-scan holes under the jaws and the palm (no ray reaches the stone there; the self-filter cuts {:.0} cm around the gripper's boxes at the closed jaw angle) are closed with the scan's convex hull before reconstruction; the stone's true surface there is unknown",
            world.gripper_body.filter_margin * 100.0
        ));
    }
    report.notes.push(
        "simplified: the gripper body is a sensor (never pushes stones); the carried stone is kinematic; HEAP's linked jaws close at one common angle (one actuator, torque-limited squeeze; the first jaw to touch pushes the stone horizontally, ray-cast contacts, no jaw bodies); HEAP's base and legs are not bodies in the site; no in-sweep LiDAR motion".into(),
    );
    finish_report(&mut report, &cfg.out, t_start)?;
    if !cfg.quiet {
        eprintln!("{}", summary(&report));
    }
    Ok(report)
}

pub fn summary(r: &Report) -> String {
    let rows = vec![
        (
            "stones placed".to_string(),
            format!("{} / {}", r.stones_placed, r.stones_total),
        ),
        ("out of wall".into(), r.placements_out_of_wall.to_string()),
        (
            "first-attempt grasp success".into(),
            format!("{:.1} %", 100.0 * r.first_attempt_success),
        ),
        (
            "grasp attempts / successes".into(),
            format!("{} / {}", r.grasp_attempts, r.grasp_successes),
        ),
        (
            "attempts per placement".into(),
            format!("{:.2}", r.attempts_per_placement),
        ),
        ("slips".into(), r.slips.to_string()),
        (
            "placement deviation (mean)".into(),
            format!("{:.3} m", r.placement_deviation_mean_m),
        ),
        (
            "face deviation (mean)".into(),
            format!("{:.3} m", r.face_deviation_mean_m),
        ),
        (
            "face within 10 cm".into(),
            format!("{:.1} %", 100.0 * r.face_within_10cm_fraction),
        ),
        (
            "stable".into(),
            format!("{} (max {:.3} m)", r.stable, r.max_settle_displacement_m),
        ),
        (
            "wall clock".into(),
            mission_sim::progress::clock(r.wall_clock_s),
        ),
    ];
    summary_table(&rows)
}

/// The mission's last step: marks `report` complete, stamps its wall clock (from `t_start`),
/// aggregates it and writes it to `out`.
fn finish_report(report: &mut Report, out: &Path, t_start: Instant) -> Result<(), MissionError> {
    report.complete = true;
    report.wall_clock_s = t_start.elapsed().as_secs_f64();
    report.aggregate();
    report.write(out).map_err(|e| MissionError::Output {
        path: out.display().to_string(),
        reason: e.to_string(),
    })?;
    Ok(())
}

/// Whether map point `p` lies in the stock field's region: 2.8–10 m from the machine and
/// off the wall's site (the wall's length + 1 m each side, 2 m either side of its centre line).
fn in_stock_region(p: &Point3<f64>, cfg: &WallMissionConfig, wall_centre: &Vector3<f64>) -> bool {
    let r = p.coords.xy().norm();
    let in_wall =
        (p.x - wall_centre.x).abs() < 0.5 * cfg.wall[0] + 1.0 && (p.y - wall_centre.y).abs() < 2.0;
    r > 2.8 && r < 10.0 && !in_wall
}

/// The segmentation parameters of the stock field (≥ 60 points a segment, 12 cm tolerance).
fn stock_segment_params(seed: u64) -> pcseg::segment::SegmentParams {
    pcseg::segment::SegmentParams {
        min_points: 60,
        cluster_tolerance: 0.12,
        seed,
        ..Default::default()
    }
}

/// A stock-field segment's map points.
pub type StockSegment = Vec<Point3<f64>>;

/// (session 24) Map points within this distance (m) of an inventory stone's surface samples
/// at its believed pose are explained by it (`--second-look`, mission.rs `second_look_segments`).
pub const SECOND_LOOK_EXPLAINED: f64 = 0.10;

/// (session 24) The second look of `--second-look`: a new swing scan after the inventory
/// phase, its stock-field points less those explained by the inventory stones at their
/// believed poses ([`SECOND_LOOK_EXPLAINED`]), segmented as the first time. A segment is new
/// when its centroid lies more than 0.6 m (horizontally) from every place an inventory step
/// failed (`failed_at`: a stone there was seen and tried already) and it spans at least
/// 0.2 m from its centroid (smaller ones are remnants of known stones). Returns the new
/// segments, nearest to the machine first, and a note of the counts. The robot's map is not
/// changed.
///
/// # Errors
/// The swing scan, the point tree or the segmentation failed.
fn second_look_segments(
    world: &mut World,
    robot: &mut Robot,
    cfg: &WallMissionConfig,
    wall_centre: &Vector3<f64>,
    inventory: &[InventoryStone],
    failed_at: &[Point3<f64>],
) -> Result<(Vec<StockSegment>, String), MissionError> {
    let (map, _, _) = robot.swing_map(world, cfg.swing_step)?;
    // every inventory stone explains the points at its belief and, when the new scan fits
    // it elsewhere nearby, at that fit too (a belief a few cm off leaves no remnant)
    let ground_z = robot.ground.offset;
    let mut known: Vec<Point3<f64>> = Vec::new();
    let mut refits = 0usize;
    for s in inventory {
        known.extend(s.samples.iter().map(|q| s.t_map_model * q));
        if let Some(t) = refit_seen(&robot.icp, &map, &s.samples, &s.t_map_model, ground_z) {
            refits += 1;
            known.extend(s.samples.iter().map(|q| t * q));
        }
    }
    let in_stock: Vec<Point3<f64>> = map
        .iter()
        .filter(|p| in_stock_region(p, cfg, wall_centre))
        .copied()
        .collect();
    let (found, c) = unexplained_segments(&in_stock, &known, failed_at, cfg.seed)?;
    let note = format!(
        "second look: {} stock-field points, {} not explained by the {} inventory stones ({} refitted on the new scan); {} segments: {} where an inventory step failed, {} smaller than 0.2 m, {} new",
        in_stock.len(),
        c.unexplained,
        inventory.len(),
        refits,
        c.segments,
        c.near_failed,
        c.small,
        found.len()
    );
    Ok((found, note))
}

/// (session 24) The pose of a known stone (model `samples`, believed at `belief`) fitted by
/// `icp` on the scan points within 0.3 m of it that lie more than 5 cm above `ground_z`;
/// `None` when fewer than 50 such points, or the fit's RMSE exceeds 3 cm, its inlier ratio
/// is below 0.5 or it moved the stone more than 0.3 m.
pub fn refit_seen(
    icp: &mission_sim::adapters::IcpAlign,
    scan: &[Point3<f64>],
    samples: &[Point3<f64>],
    belief: &Isometry3<f64>,
    ground_z: f64,
) -> Option<Isometry3<f64>> {
    let at: Vec<Point3<f64>> = samples.iter().map(|q| belief * q).collect();
    let tree = icp_slam::PointTree::new(&at).ok()?;
    // only points within the stone's radius + 0.3 m of its centre can lie within 0.3 m of a
    // sample: crop the whole scan to them before the tree queries
    let reach = samples.iter().map(|q| q.coords.norm()).fold(0.0, f64::max) + 0.3;
    let centre = Point3::from(belief.translation.vector);
    let near: Vec<Point3<f64>> = mission_sim::sensors::crop_sphere(scan, &centre, reach)
        .into_iter()
        .filter(|q| q.z > ground_z + 0.05 && tree.nearest(q).1 < 0.09)
        .collect();
    if near.len() < 50 {
        return None;
    }
    let r = icp.refine(&near, samples, &belief.inverse()).ok()?;
    let t = r.transform.inverse();
    let moved = (t.translation.vector - belief.translation.vector).norm();
    (r.rmse <= 0.03 && r.inlier_ratio >= 0.5 && moved <= 0.3).then_some(t)
}

/// (session 24) What [`unexplained_segments`] counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SecondLookCounts {
    /// Points not explained by a known stone.
    pub unexplained: usize,
    /// Segments of those points.
    pub segments: usize,
    /// Segments left out: centroid within 0.6 m of a failed inventory step.
    pub near_failed: usize,
    /// Segments left out: spanning less than 0.2 m from the centroid.
    pub small: usize,
}

/// (session 24) The new segments of `--second-look` (mission.rs `second_look_segments`): the points of `in_stock` farther
/// than [`SECOND_LOOK_EXPLAINED`] from every point of `known` (the inventory stones' samples
/// at their believed poses), segmented with the stock field's parameters; segments whose
/// centroid lies within 0.6 m (horizontally) of a point of `failed_at` or that span less
/// than 0.2 m from their centroid are left out. Nearest to the machine first.
///
/// # Errors
/// The point tree or the segmentation failed.
pub fn unexplained_segments(
    in_stock: &[Point3<f64>],
    known: &[Point3<f64>],
    failed_at: &[Point3<f64>],
    seed: u64,
) -> Result<(Vec<StockSegment>, SecondLookCounts), MissionError> {
    let tree = if known.is_empty() {
        None
    } else {
        Some(icp_slam::PointTree::new(known).map_err(|x| stage_err("second look")(x.to_string()))?)
    };
    let unexplained: Vec<Point3<f64>> = in_stock
        .iter()
        .filter(|p| {
            tree.as_ref()
                .is_none_or(|t| t.nearest(p).1 > SECOND_LOOK_EXPLAINED.powi(2))
        })
        .copied()
        .collect();
    let mut c = SecondLookCounts {
        unexplained: unexplained.len(),
        ..Default::default()
    };
    let seg = pcseg::segment::segment(&unexplained, &stock_segment_params(seed))
        .map_err(|x| stage_err("second look")(x.to_string()))?;
    c.segments = seg.segments.len();
    let mut found: Vec<StockSegment> = Vec::new();
    for sg in &seg.segments {
        let pts: Vec<Point3<f64>> = sg.indices.iter().map(|&i| unexplained[i]).collect();
        let centre = pcseg::centroid(&pts);
        if failed_at.iter().any(|f| (f - centre).xy().norm() < 0.6) {
            c.near_failed += 1;
            continue;
        }
        let span = pts
            .iter()
            .map(|p| (p - centre).xy().norm())
            .fold(0.0, f64::max);
        if span < 0.2 {
            c.small += 1;
            continue;
        }
        found.push(pts);
    }
    found.sort_by(|a, b| {
        let ra = pcseg::centroid(a).coords.xy().norm();
        let rb = pcseg::centroid(b).coords.xy().norm();
        ra.total_cmp(&rb)
    });
    Ok((found, c))
}

/// One step of the inventory phase on stock-field segment `segpts` (number `k`, from 0):
/// initial grasp, spin scan, reconstruction, set-down ([`inventory_stone`]); the stone's
/// record (report bookkeeping from the simulator's truth: the nearest unmatched record)
/// is written and the report saved. Returns whether a stone joined the inventory.
#[allow(clippy::too_many_arguments)]
fn inventory_segment(
    world: &mut World,
    robot: &mut Robot,
    progress: &Progress,
    cfg: &WallMissionConfig,
    k: usize,
    segpts: &[Point3<f64>],
    inventory: &mut Vec<InventoryStone>,
    unmatched_records: &mut Vec<usize>,
    report: &mut Report,
    t_start: Instant,
) -> bool {
    progress.show("inventory", k + 1, "initial grasp");
    let t0 = Instant::now();
    let mut rec = StoneRecord {
        status: "failed".into(),
        ..Default::default()
    };
    let mut stimer = StageTimer::default();
    // which true stone is it? (report bookkeeping only: the record of the simulated
    // stone nearest to the segment centroid before the grasp can push it; session 20)
    let c = pcseg::centroid(segpts);
    let ri_before = nearest_record(&world.site, unmatched_records, &c);
    let res = inventory_stone(
        world,
        robot,
        inventory.len(),
        progress,
        segpts,
        cfg,
        &mut rec,
        &mut stimer,
    );
    // else the one nearest after it, else the nearest unmatched one at any distance: a
    // scanned stone is never dropped for want of a record (up to session 19 it was, when
    // no simulated stone was within 1 m of its segment after the inventory step)
    let ri = ri_before
        .or_else(|| nearest_record(&world.site, unmatched_records, &c))
        .or_else(|| nearest_record_any(&world.site, unmatched_records, &c));
    if mission_sim::field::trace_enabled() {
        eprintln!(
            "[trace] segment {} ({} points) matched record {:?} (before the step {:?}); scanned: {}",
            k + 1,
            segpts.len(),
            ri.and_then(|r| report.stones.get(r))
                .map(|r| r.name.clone()),
            ri_before
                .and_then(|r| report.stones.get(r))
                .map(|r| r.name.clone()),
            matches!(res, Ok(Some(_)))
        );
    }
    let mut joined = false;
    if let Some(ri) = ri {
        unmatched_records.retain(|&x| x != ri);
        let name = report.stones[ri].name.clone();
        rec.name = name;
        rec.stage_seconds = stimer.seconds.clone();
        match res {
            Ok(Some(mut inv)) => {
                rec.status = "inventory".into();
                rec.reason = None;
                rec.inventory_id = Some(inv.id);
                inv.record = ri;
                // truth for the trace and the report only (the model frame in the
                // simulated stone's frame): from the carried stone's true pose in the
                // gripper during the spin scan, else as far as the inventory ICP got
                // it right
                if inv.truth_stone_model.is_none() {
                    inv.truth_stone_model = find_stone(&world.site, &rec.name)
                        .and_then(|id| world.site.stone_pose(id).ok())
                        .map(|t| t.inverse() * inv.t_map_model);
                }
                inventory.push(inv);
                joined = true;
            }
            Ok(None) => {}
            Err(e) => rec.reason = Some(e.to_string()),
        }
        report.stones[ri] = rec;
    }
    progress.note(&format!(
        "segment {}: {:.1} s",
        k + 1,
        t0.elapsed().as_secs_f64()
    ));
    report.wall_clock_s = t_start.elapsed().as_secs_f64();
    report.aggregate();
    let _ = report.write(&cfg.out);
    joined
}

/// The wider search of `--planner-escalate` (session 34): every geometric survivor refined
/// by ICP, twice the physics rounds, at least 8 whole-wall checks per rim band and at
/// least 4 feasible candidates collected before the rounds stop.
fn escalated(wcfg: &WallConfig) -> WallConfig {
    WallConfig {
        align_candidates: 0,
        max_physics_rounds: 2 * wcfg.max_physics_rounds,
        wall_check_budget: wcfg.wall_check_budget.max(8),
        min_feasible: wcfg.min_feasible.max(4),
        ..*wcfg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COLLIDE: PlaceEnd = PlaceEnd::PickPlanning { all_collide: true };
    const UNREACHABLE: PlaceEnd = PlaceEnd::PickPlanning { all_collide: false };

    fn candidate(stone: usize, x: f64, yaw_deg: f64, total: f64, ok: bool) -> CandidateReport {
        CandidateReport {
            route: Default::default(),
            on_edge: false,
            physics_support: false,
            stone,
            face: 0,
            rim_point: [x, 0.0, 0.0],
            t_world_stone: Isometry3::new(
                Vector3::new(x, 0.0, 0.5),
                Vector3::z() * yaw_deg.to_radians(),
            ),
            terms: drystone_planner::wall::WallCostTerms {
                total,
                ..Default::default()
            },
            margin: None,
            outcome: if ok {
                CandidateOutcome::Feasible
            } else {
                CandidateOutcome::NotSimulated
            },
            fit_support: None,
        }
    }

    #[test]
    fn reach_alternatives_are_the_chosen_stones_other_feasible_poses_cheapest_first() {
        let chosen = candidate(0, 0.0, 0.0, 1.0, true);
        let cands = vec![
            chosen.clone(),
            // the chosen pose again (2 cm, 3°): left out
            candidate(0, 0.02, 3.0, 1.1, true),
            candidate(0, 1.0, 0.0, 1.5, true),
            // another stone, and a pose that was not simulated: left out
            candidate(1, 2.0, 0.0, 1.2, true),
            candidate(0, 3.0, 0.0, 1.05, false),
            // same place, turned 30°: kept, and cheaper than the one at x = 1
            candidate(0, 0.0, 30.0, 1.3, true),
            // a twin of the x = 1 pose: left out
            candidate(0, 1.01, 1.0, 1.6, true),
            candidate(0, -1.0, 0.0, 1.7, true),
        ];
        let up = UnitQuaternion::identity();
        let alt = feasible_alternatives(&cands, 0, &chosen.t_world_stone, &up, 60.0, 5);
        let got: Vec<(f64, f64)> = alt
            .iter()
            .map(|(t, c)| (t.translation.vector.x, *c))
            .collect();
        assert_eq!(got, vec![(0.0, 1.3), (1.0, 1.5), (-1.0, 1.7)]);
        let n = |c: &UnitQuaternion<f64>, tilt: f64, n: usize| {
            feasible_alternatives(&cands, 0, &chosen.t_world_stone, c, tilt, n).len()
        };
        assert_eq!(n(&up, 60.0, 1), 1);
        assert_eq!(n(&up, 60.0, 0), 0);
        // a stone lying turned over by 90° about x: the yaw-only poses tilt its vertical 90°
        let over = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert_eq!(n(&over, 60.0, 5), 0);
        assert_eq!(n(&over, 90.5, 5), 3);
        let t = vertical_tilt_deg(&up, &UnitQuaternion::from_euler_angles(0.0, 0.0, 2.0));
        assert!(t.abs() < 1e-6, "{t}");
    }

    #[test]
    fn a_failed_stone_waits_for_the_wall_to_change_and_is_given_up_after_its_retries() {
        let mut t = Tries::default();
        assert!(t.plannable(0));
        // two retries: the first and second failures send it back, the third does not
        assert!(t.after_failure(UNREACHABLE, "a".into(), 0, false, true, 2));
        assert!(!t.plannable(0));
        assert!(t.plannable(1));
        assert!(t.after_failure(
            PlaceEnd::Failed { flip_tried: false },
            "b".into(),
            1,
            false,
            true,
            2
        ));
        assert!(!t.after_failure(UNREACHABLE, "c".into(), 2, false, true, 2));
        assert_eq!(t.reasons, ["a", "b", "c"]);
        // no retries: lost at the first failure (sessions 1-15)
        let mut t = Tries::default();
        assert!(!t.after_failure(UNREACHABLE, "a".into(), 0, false, false, 0));
    }

    #[test]
    fn the_first_all_collide_defers_the_flip_once_without_using_a_retry() {
        let mut t = Tries::default();
        assert!(t.after_failure(COLLIDE, "a".into(), 3, false, true, 0));
        assert_eq!((t.flip, t.failed), (FlipChance::Deferred, 0));
        // the second all-collide (the flip was allowed but did not run) counts
        assert!(!t.after_failure(COLLIDE, "b".into(), 4, false, true, 0));
        // without `defer_flip` the first all-collide counts at once
        let mut t = Tries::default();
        assert!(!t.after_failure(COLLIDE, "a".into(), 0, false, false, 0));
        assert_eq!(t.flip, FlipChance::Unused);
        // a flip that ran uses the chance
        let mut t = Tries::default();
        assert!(t.after_failure(
            PlaceEnd::Failed { flip_tried: true },
            "a".into(),
            0,
            false,
            true,
            1
        ));
        assert_eq!(t.flip, FlipChance::Used);
    }

    #[test]
    fn deferred_flips_come_back_when_nothing_else_is_left_and_then_the_build_ends() {
        let ids = [10, 11, 12];
        let mut tries: HashMap<u64, Tries> = HashMap::new();
        assert_eq!(select_active(&ids, &tries, 0), (vec![0, 1, 2], false));
        let mut t = Tries::default();
        t.after_failure(COLLIDE, "a".into(), 0, false, true, 2);
        tries.insert(11, t);
        assert_eq!(select_active(&ids, &tries, 0), (vec![0, 2], false));
        for id in [10, 12] {
            let mut t = Tries::default();
            t.after_failure(UNREACHABLE, "b".into(), 0, false, true, 2);
            tries.insert(id, t);
        }
        // nothing plannable on the same wall: the deferred flip
        assert_eq!(select_active(&ids, &tries, 0), (vec![1], true));
        // once it is used, the build ends
        if let Some(t) = tries.get_mut(&11) {
            t.after_failure(
                PlaceEnd::Failed { flip_tried: true },
                "c".into(),
                0,
                true,
                true,
                2,
            );
        }
        assert_eq!(select_active(&ids, &tries, 0), (vec![], true));
        // a placement wakes every stone still in the inventory
        assert_eq!(select_active(&ids, &tries, 1), (vec![0, 1, 2], false));
    }
}
