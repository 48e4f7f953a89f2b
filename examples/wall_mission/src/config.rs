//! The mission configuration: one flat struct with the §7.3 defaults, and the output folder.

use std::path::{Path, PathBuf};

use crate::{MissionError, stock_slots};
use mission_sim::site::Decomposition;

/// Mission configuration (one flat struct; `Default` = the §7.3 wall with 40 stones).
#[derive(Debug, Clone, PartialEq)]
pub struct WallMissionConfig {
    /// Number of stones in the stock field.
    pub stones: usize,
    /// Seed of every random choice (site, stones, sensors, slips).
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Optional target: a closed PLY mesh of the wall volume (site frame).
    pub target: Option<PathBuf>,
    /// Stone mass range, kg.
    pub mass_range: [f64; 2],
    /// Default target: length, height, base width, top width (m).
    pub wall: [f64; 4],
    /// Grasp samples per plan (2000 in the dissertation).
    pub grasp_samples: usize,
    /// Reconstruction grid cell, m.
    pub recon_cell: f64,
    /// Physics colliders of the stones (default V-HACD, `--decomposition hull|vhacd`).
    pub decomposition: Decomposition,
    /// Wall planner candidates settled in physics per batch (drystone-planner's
    /// `max_physics_candidates`). 12 = the planner's default since session 9: with 4
    /// (sessions 5–8) a replayed failing request of the full run left one feasible
    /// candidate for the whole-wall check and failed, with 12 it planned
    /// (`examples/plan_replay.rs`, mission-sim README, Status).
    pub planner_physics_candidates: usize,
    /// Wall planner cost per radian of rotation from the stone's current orientation
    /// (drystone-planner's `w_rotation`; 0 = off, the dissertation's cost).
    pub planner_rotation_weight: f64,
    /// Whole-wall checks per rim band (drystone-planner's `wall_check_budget`; 0 = the
    /// planner's default, only the cheapest feasible candidates of each round are checked).
    pub planner_check_budget: usize,
    /// (session 21) Largest tilt of a stone's vertical from its current orientation that
    /// the wall planner may plan (degrees; drystone-planner's `max_tilt`): fitted poses
    /// tilted more are dropped before physics. 180 = off (the default).
    pub planner_max_tilt_deg: f64,
    /// (session 21) Wall planner cost per radian of tilt of the stone's vertical
    /// (drystone-planner's `w_tilt`; unlike `planner_rotation_weight` it charges no yaw).
    /// 0 = off (the default).
    pub planner_tilt_weight: f64,
    /// (session 22) Before the planner is asked on a changed wall, rescan the wall and take
    /// out of the as-built state the placed stones whose believed body the scan's rays pass
    /// through (`recheck` module: a stone that fell or was pushed off after its placement
    /// was confirmed). Default off. **Known wrong (session 22):** on dev s7 it took out 6
    /// stones that the final check found 2–9 cm from their plans (5 in the wall); do not
    /// use it until its ray test is fixed.
    pub planner_recheck_wall: bool,
    /// (session 22) Wall planner's plan robustness check (drystone-planner's
    /// `robust_variants`): each feasible candidate re-settled from this many perturbed
    /// starts (tilted 4°, shifted 2.5 cm) before its whole-wall check. 0 = off (the default).
    pub planner_robust_variants: usize,
    /// (session 24) Damping (1/s) of the wall planner's rolled candidates while they look
    /// for a rest near their fit (drystone-planner's `roll_damping`). 0 = off (the default).
    pub planner_roll_damping: f64,
    /// (session 25) The wall planner's drop fallback (drystone-planner's `drop_fallback`):
    /// when a request would find no solution, one more pass over this many lowest ground
    /// nodes inside the target. 0 = off (the mission's default, pinned while the planner's
    /// default is 12: the mission has not been measured with it).
    pub planner_drop_fallback: usize,
    /// Grasp attempts per stone and stage before giving up.
    pub max_grasp_attempts: usize,
    /// Yaw step of the mapping swing, rad.
    pub swing_step: f64,
    /// Cell of the terrain elevation map the wall planner gets (median LiDAR height per
    /// cell), m. The planner settles its candidates on this map as a triangle mesh, so a
    /// fine cell makes every candidate simulation slow (session 6: 0.05 m → 0.7 s per
    /// candidate).
    pub terrain_cell: f64,
    /// Reorient a stone in the flipping zone when none of its placement grasps works at the
    /// pick (`AllCollideAtPick`), at most once per stone.
    pub reorient: bool,
    /// Rules of the pick loop on the planner's grasps (mission-sim's `PickRules`; README).
    pub pick_rules: mission_sim::field::PickRules,
    /// Park the arm by a joint-space move and plan once more from there when a transfer
    /// from the current pose fails (mission-sim's `ParkRecovery`; the park configuration is
    /// the one the mission starts in).
    pub park_recovery: bool,
    /// The flip's pick for the zone is planned with the zone as its place (flip.rs
    /// `FlipParams::zone_place`; falls back to the plain pick). Default off.
    pub flip_zone_place: bool,
    /// (session 16) Execute reorient's two-flip plans (flip.rs `FlipParams::two_flips`).
    /// Off = single flips only, a two-flip plan is given up (sessions 6–15).
    pub flip_two_flips: bool,
    /// (session 16) Re-localise a stone in the flipping zone by multi-start ICP (flip.rs
    /// `FlipParams::zone_multistart`). Off = ICP from the guess only (sessions 6–15).
    pub flip_zone_multistart: bool,
    /// (session 17) Let the flip's plan turn the stone's zone pose about the vertical when
    /// the outward yaw gives no reachable sequence (flip.rs `FlipParams::zone_yaw_search`).
    pub flip_zone_yaw_search: bool,
    /// (session 17) Re-localise in the flipping zone from two more cabin viewpoints (flip.rs
    /// `FlipParams::zone_side_views`).
    pub flip_zone_side_views: bool,
    /// (session 17) Drop the zone rescan's ground points before its ICP (flip.rs
    /// `FlipParams::zone_ground_cut`).
    pub flip_zone_ground_cut: bool,
    /// (session 17) Take the zone fit from the expected pose first when it is accepted
    /// (flip.rs `FlipParams::zone_prior_first`).
    pub flip_zone_prior_first: bool,
    /// (session 17) Raise the TCP 1 m after the flip's retreat, before the rescan (flip.rs
    /// `FlipParams::zone_clear_lift`).
    pub flip_zone_clear_lift: bool,
    /// (session 18) The two-flip fallback tries the stone's stable hull faces as via poses
    /// first, smallest larger flip first (flip.rs `FlipParams::two_flip_faces`).
    pub flip_two_flip_faces: bool,
    /// (session 18) Zone fits must rest on the zone's ground (flip.rs
    /// `FlipParams::zone_rest_fit`).
    pub flip_zone_rest_fit: bool,
    /// (session 18) The zone's fit from the expected pose also starts from it moved
    /// horizontally (flip.rs `FlipParams::zone_prior_shifts`).
    pub flip_zone_prior_shifts: bool,
    /// (session 19) The transfer to the reorientation grasp's pre-grasp carries the tool
    /// straight down above it (flip.rs `FlipParams::zone_level_approach`).
    pub flip_zone_level_approach: bool,
    /// (session 20) reorient plans the reorientation grasp with the mission's own jaws
    /// (flip.rs `FlipParams::sim_gripper`, `reorient_gripper`) instead of `heap_like`.
    pub flip_sim_gripper: bool,
    /// (session 20) A flip's carry takes the planned poses when a moved one is out of reach
    /// (flip.rs `FlipParams::planned_carry`).
    pub flip_planned_carry: bool,
    /// (session 20) The zone set-down is aimed with the stone moved by the pick's closing
    /// shift (flip.rs `FlipParams::setdown_shift`).
    pub flip_setdown_shift: bool,
    /// (session 21) reorient accepts a reorientation grasp only if its squeeze line lies
    /// inside both contacts' friction cones (μ of the mission's gripper) with this margin,
    /// degrees (flip.rs `FlipParams::cone_margin_deg`); `None` = off (sessions 6–20).
    pub flip_cone_test: Option<f64>,
    /// (session 21) When the cone test rejects every reorientation grasp, plan again with
    /// `heap_like` and no cone test (flip.rs `FlipParams::cone_fallback`).
    pub flip_cone_fallback: bool,
    /// (session 23) After a flip that failed with the stone lying in the flipping zone (and
    /// not held), carry it out of the zone to a free, even spot HEAP reaches, away from the
    /// zone and the wall, checked with the cabin LiDARs, and keep it in the inventory at its
    /// re-localised pose (flip.rs `FlipParams::clear_zone`). Default off.
    pub flip_clear_zone: bool,
    /// (session 16) The park move also keeps the arm's links (boom, stick, rotator) clear
    /// of the mapped points (mission-sim's `ParkRecovery::check_arm`). Off (the default) =
    /// the gripper only (session 15).
    pub park_arm_check: bool,
    /// (session 16) When the straight park line fails a check, try the boom alone first
    /// (mission-sim's `ParkRecovery::boom_raise`, 0.3 rad). Off = the straight line only.
    pub park_boom_first: bool,
    /// (session 17) Leave the robot's own points (heap-model's self-filter at the survey's
    /// joints and the gripper boxes at its TCP, + 0.1 m) out of the registered drone cloud
    /// before it is merged into the map (mission-sim's `Robot::merge_external`). Off = every
    /// drone point is merged (session 16: the gripper body appeared in the map).
    pub drone_self_filter: bool,
    /// (session 17) When the straight park line and boom first both fail, search other via
    /// poses (mission-sim's `ParkRecovery::via_search`: telescope first, other boom raises,
    /// stick first, other cabin yaws). Off = refused (session 16).
    pub park_via_search: bool,
    /// Flipping-zone centre (x, y), site frame, m: between the cabin and the first ring of
    /// the stock field, away from the wall.
    pub flip_zone: [f64; 2],
    /// Keep the as-built state the planner gets physically consistent: refine a placed
    /// stone's pose by ICP on its own rescan points only (ground within 5 cm of the terrain
    /// map and points within 4 cm of a neighbour's model cut), then settle the believed
    /// wall in the planner's physics (`settle_wall`, 2 s) and keep the settled poses of
    /// stones that moved less than 0.15 m. Off = session 6's behaviour (all rescan points,
    /// measured poses as they came).
    pub consistent_as_built: bool,
    /// Refine a placed stone's pose by ICP from the planned pose and from 23 more
    /// orientations about the model's centroid (the box rotations of its principal axes,
    /// `mission_sim::field::relocalize_multistart`), keeping the best fit whose model does
    /// not sink more than 5 cm into the terrain map. A stone that tipped over on release
    /// is otherwise believed at a wrong orientation (session 11: 130°–155° on seed 4).
    /// Default off: on seeds 4 and 5 (12 stones) it mended one of four placed poses
    /// (155° → 91°) and broke another (5° → 174°), as the lowest RMSE of a partial view
    /// often belongs to a symmetric flip. Off = ICP from the planned pose only.
    pub place_icp_multistart: bool,
    /// (session 11) The planner's whole-wall check after each candidate: `true` (the
    /// planner's default, `WallConfig::final_check_absolute`) requires every stone to stay
    /// put in absolute terms; `false` counts only motion beyond what the believed wall does
    /// alone (the check before session 11).
    pub planner_final_check_absolute: bool,
    /// Close the spin scan's holes under the jaws and the palm with the scan's convex
    /// hull before reconstructing ([`gripper_hole_fill`](crate::gripper_hole_fill), gap 1 cell, 0.2 m around the
    /// gripper boxes). Off = session 6 (open scans, convex-hull fallback).
    pub fill_gripper_holes: bool,
    /// Keep the spin-scan reconstruction inside the convex hull of the scan (with the hole
    /// fill, if on): [`ReconSettings::clip_to_scan_hull`](crate::ReconSettings::clip_to_scan_hull). Default on (session 13); off =
    /// the implicit surface as it comes, which bulged up to 15 cm past the scan's hull
    /// where the scan has gaps (dev seeds 4–6).
    pub recon_clip_to_scan_hull: bool,
    /// (session 14) Largest share of a planned pose's support that may rest on surface the
    /// spin scan never measured ([`unmeasured_support`](crate::unmeasured_support): reconstruction-hull samples within
    /// 2 cm of the terrain map or a placed stone, farther than 6 cm from every scan point,
    /// i.e. the hole fill under the jaws or the hull clip across an unseen bottom). A plan
    /// above it is set aside and the planner asked again without that stone (at most
    /// [`WallMissionConfig::support_replans`] times; then the first plan is taken). `None`
    /// = no check (sessions 1–13).
    pub max_unmeasured_support: Option<f64>,
    /// Planner calls spent per build step on plans that fail
    /// [`WallMissionConfig::max_unmeasured_support`].
    pub support_replans: usize,
    /// Count only unmeasured support within this distance (m) of the gripper's boxes (the
    /// hole fill under the jaws) in [`WallMissionConfig::max_unmeasured_support`]; `None` =
    /// everywhere (the unseen bottom too).
    pub unmeasured_support_near_gripper: Option<f64>,
    /// Lay the stock field out on the fixed rings of sessions 1–7 (slots 1.6 m apart on
    /// rings 1.1 m apart, whatever the stones' sizes; neighbours touch and segment as one).
    /// Off (default) = [`stock_layout`](crate::stock_layout) with [`WallMissionConfig::stock_gap`].
    pub stock_rings: bool,
    /// Clear gap between the footprints of two stock stones, m (footprint = the stone's
    /// largest horizontal distance from its centre of mass as laid). If the field is too
    /// small for this gap, the mission lowers it in 0.1 m steps down to 0.15 m and says so
    /// in `report.json`'s notes.
    pub stock_gap: f64,
    /// (session 23) Smallest centre radius of a stock stone, m ([`StockArea::radius`]'s
    /// lower end; the outer end stays 6.6 m). Default 3.7 m (sessions 16-22); a larger one keeps
    /// the field inside HEAP's reach for tools tilted toward the cabin (example `tilt_reach`).
    /// When the field does not fit, it comes back toward 3.7 m ([`lay_out_stock_field`]).
    ///
    /// [`lay_out_stock_field`]: crate::lay_out_stock_field
    /// [`StockArea::radius`]: crate::StockArea::radius
    pub stock_inner_radius: f64,
    /// Supply reorient's grasp-generator port when flipping (grasp2jaw re-planned at the
    /// settled intermediate pose, [`mission_sim::adapters::ReplanGraspGenerator`]); off =
    /// session 8 (the desired placement grasps only).
    pub flip_grasp_port: bool,
    /// Taubin smoothing iterations applied to a reconstruction before the wall planner
    /// gets it (0 = the raw marching-tetrahedra mesh, as in session 8). The grasp planner
    /// and the ICP samples keep the raw reconstruction.
    pub planner_mesh_smoothing: usize,
    /// (session 34) Simplify each reconstruction's physics shape in the wall planner to
    /// the greedy tolerance hull of its vertices (m; 0 = the full hull):
    /// [`drystone_planner::wall::WallStone::with_physics_tolerance`].
    pub planner_physics_tolerance: f64,
    /// (session 12) Set a stone down on its support: the place stroke is sampled every
    /// 5 mm and stops where the carried stone touches anything (terrain included) by more
    /// than 5 mm, then the stone is lowered straight down (at most 0.3 m) until it touches,
    /// and only then the jaws open. Off = the session-11 stroke (4 samples per metre,
    /// stopped one sample, up to 25 cm, before a stone-stone contact deeper than 1 cm,
    /// terrain not sensed; released 2 cm above the planned pose).
    pub place_until_touch: bool,
    /// (session 12) Refine a placed stone's pose by ICP from the planned pose and from
    /// the poses its reconstruction comes to rest in when released at the believed
    /// release pose (and tilted ±6° about the two horizontal axes) on the believed wall in
    /// the planner's physics (`settle_wall`, 1.5 s, placed stones within 2.5 m); of the
    /// fits whose model sinks less than 15 cm into the terrain map, those with a
    /// free-space violation (surface points in space the rescan's rays saw free,
    /// [`mission_sim::field::free_space_violation`]) within 0.05 of the smallest are kept
    /// and the lowest RMSE of them wins.
    /// Off = ICP from the planned pose only (session 11).
    pub place_icp_rest_starts: bool,
    /// (session 12) Let the wall planner settle the believed as-built wall once before its
    /// checks (`WallConfig::settle_as_built`) and plan on the settled poses. Default off.
    pub planner_settle_as_built: bool,
    /// (session 16) When the wall planner finds no solution, the stones it was given wait
    /// until the wall has changed (another stone placed) and the build goes on with the
    /// rest; the build stops when no stone is left to try, each with its last reason. Off =
    /// the build stops at the first planner failure and every stone left is lost
    /// (sessions 1–15).
    pub no_early_stop: bool,
    /// (session 34) A planner call that finds no solution is made once more with a wider
    /// search (every geometric survivor refined, twice the physics rounds, ≥ 8 whole-wall
    /// checks per band, ≥ 4 feasible candidates collected) when the time budget has room
    /// for three median build steps.
    pub planner_escalate: bool,
    /// (session 16) Later tries a stone gets after a failed pick or placement (it goes back
    /// to the inventory where it was last re-localised and is planned again once the wall
    /// has changed). 0 = a failed stone is lost (sessions 1–15). A stone whose position is
    /// no longer known (dropped, still in the jaws) is never retried.
    pub build_retries: usize,
    /// (session 20) When none of a stone's grasps is reachable by HEAP for the planned pose
    /// ("pick: none of N grasps is reachable by HEAP"), the pick is planned again for up
    /// to this many of the plan's other feasible poses of the same stone (cheapest first,
    /// each its own grasp plan) before the try counts as failed. 0 = the try fails at the
    /// first pose (sessions 1–19).
    pub reach_alternatives: usize,
    /// (session 20) The alternatives of [`WallMissionConfig::reach_alternatives`] are the
    /// poses whose rotation from the stone's current orientation tilts its vertical by at
    /// most this much (degrees).
    pub reach_alternative_tilt_deg: f64,
    /// (session 16) On a stone's first `AllCollideAtPick` the flip is put off: the stone goes
    /// back to the inventory (not counted against [`WallMissionConfig::build_retries`]),
    /// the planner is asked again without it, and the flip runs on its next try, or once
    /// nothing else is left to try. Off = flip at once (sessions 6–15).
    pub defer_flip: bool,
    /// (session 17) Confirm every placement from the rescan: the stone's model at its
    /// believed (ICP-refined) pose must have at least this fraction of its surface samples
    /// within 4 cm of a rescan point of its own ([`crate::placement_evidence`]); a stone not
    /// shown is searched for in a wider rescan ([`WallMissionConfig::refind_radius`]) and,
    /// when not found on the wall, removed from the as-built state with the reason. `None`
    /// = every released stone counts as placed at its ICP pose (sessions 1–16).
    pub confirm_min_support: Option<f64>,
    /// (session 17) Radius (m) of the wider rescan around the goal that looks for a placed
    /// stone the rescan did not show; 0 = no search.
    pub refind_radius: f64,
    /// (session 17) When a placed stone is not shown, re-measure the planner's ground
    /// within the wider rescan's radius from the rescan points off the placed stones
    /// ([`crate::remeasure_terrain`]): what lies there now is ground to the planner.
    pub remeasure_ground: bool,
    /// (session 17) When the planner's whole-wall check fails (`WallMoved`), settle the
    /// believed wall alone in the planner's physics; the placed stone the planner's failed
    /// checks all blamed (`WallPlanStats::blocking_stone`) and a placed stone that moves
    /// there more than 1 cm are rescanned and ICP-refined (from the belief and the settled
    /// pose, the pose the rescan supports best wins),
    /// its belief updated (or the stone removed when the rescan does not show it), and the
    /// stones are planned again on the updated wall.
    pub remeasure_moving: bool,
    /// (session 17) Wall-clock budget of the whole mission (s): no planner call starts when
    /// the elapsed time plus the median build step so far exceeds it, and a failed stone
    /// gets no later try after 75 % of it. `None` = no budget.
    pub time_budget_s: Option<f64>,
    /// (session 17) With [`WallMissionConfig::remeasure_moving`]: a re-measured placed
    /// stone that the rescan shows where the robot believes it but that still moves more
    /// than 5 cm in the believed wall alone leaves the as-built state and becomes ground
    /// (the terrain within 1 m re-measured from the rescan, its points included; it stays
    /// placed in the report). Off = it stays a placed stone.
    pub moving_to_ground: bool,
    /// (session 17) Refine the held stone's pose in the jaws by ICP from 24 starts (the
    /// belief turned by its principal box's rotations), the fit the scan supports best
    /// (`place::inhand_fit`). Off = ICP from the belief only (sessions 1–16).
    pub inhand_multistart: bool,
    /// (session 18) Refine the held stone's pose in the jaws on a spin scan in front of the
    /// cabin (`place::inhand_spin_fit`) instead of the lift-pose scan.
    pub inhand_spin: bool,
    /// (session 18) Least support of the in-hand spin fit; below it the belief is kept.
    pub inhand_spin_support: f64,
    /// (session 20) The place stroke's check (place.rs `InHandParams::stroke_retry`): a
    /// stroke that stops more than this (m) short of the planned pose is tried once more
    /// straight down. `None` (the default) = release where it stopped.
    pub stroke_retry: Option<f64>,
    /// (session 20) With `stroke_retry`: a straight-down stroke still short puts the stone
    /// back instead of releasing it (place.rs `InHandParams::stroke_abort`). Default off.
    pub stroke_abort: bool,
    /// (session 23) A place stroke that stops more than this (m) short of the planned pose
    /// measures the held stone again on a spin scan and strokes once more (place.rs
    /// `InHandParams::stroke_spin`). `None` (the default) = off.
    pub stroke_spin: Option<f64>,
    /// (session 24) Measure the held stone on its held-stone points (place.rs
    /// `InHandParams::global`, `held_fit`: the lift-pose scan, or a spin scan when it shows
    /// too few points). Default off.
    pub inhand_global: bool,
    /// (session 19) Re-localise a stone set down in the inventory phase by ICP on its own
    /// rescan points (the ground cut) from the release pose and from it lowered 2.5 / 5 cm
    /// ([`crate::setdown_fit`]). Off = ICP on the whole rescan from the release pose only
    /// (sessions 1–18).
    pub setdown_own_points: bool,
    /// (session 19) rapier's contact clustering in the site's physics (the truth; mission-sim
    /// `SiteParams::contact_clustering`). On (sessions 1–18), a released stone resting on the
    /// wall crept ~0.6 cm/s for the whole 20 s settle (12-stone dev s4: 0.12 / 0.15 m); off
    /// it came to rest within 0.002–0.040 m (truth probes of the same releases). Session 30
    /// (`--example stock_still`, README): with it on, 7–14 of seed 10's 40 stock stones are
    /// not still in any 1 s window and every set-down settle runs its 1200-step budget; off,
    /// 0–1. Four full runs off placed 60 against 56 in 990 s median against 5549 s, but one
    /// was not stable (two placed stones launched by the carried stone): still on. Session 31,
    /// with every carried motion guarded: the four off placed 57, all stable, but the
    /// defaults' seed 3 off placed 0 (a low-load grasp left its stone carried, mended since):
    /// still on. Session 32, the defaults (870 s budget) on / off, seeds 2–5: placed
    /// 3 / 20, 5 / 12, 1 / 17, 2 / 11 (11 / 60), every run stable, no placed stone left the
    /// site: **off** by default since (`--site-clustering` turns it on).
    pub site_contact_clustering: bool,
    /// (session 18) How placed stones the rescan confirmed are made to stand in the
    /// planner's physics (with [`WallMissionConfig::consistent_as_built`]): see
    /// [`AnchorRule`](crate::AnchorRule).
    pub anchor_rule: crate::AnchorRule,
    /// (session 18) When the ground is re-measured from a rescan
    /// ([`WallMissionConfig::remeasure_ground`], the re-measure of moving stones), the nodes
    /// under placed stones keep their height ([`crate::remeasure_terrain_keeping`]). Off =
    /// session 17 (every node with rescan points off the models, which raised the ground
    /// under placed stones).
    pub remeasure_keep_footprints: bool,
    /// (session 18) With [`AnchorRule::Moving`](crate::AnchorRule::Moving): the largest
    /// move (m) of a new stone on the fixed older wall whose settled pose is adopted.
    pub anchor_adopt_move: f64,
    /// (session 18) As [`WallMissionConfig::anchor_adopt_move`], the largest rotation (rad).
    pub anchor_adopt_rotation: f64,
    /// (session 20) Stop after the inventory phase (map, segment, initial grasps, spin scans,
    /// set-downs) and write the report; no build phase. Off = the whole mission.
    pub inventory_only: bool,
    /// (session 24) After the inventory phase, a second swing scan: stock-field segments that
    /// no inventory stone explains and that lie away from a failed inventory step go through
    /// the inventory too (stones the first segmentation merged with a neighbour; mission.rs
    /// `second_look_segments`). Off = one look (sessions 1–23).
    pub second_look: bool,
    /// (session 20) Split stock-field segments that hold several stones bridged by low points
    /// ([`crate::split_bridged_segment`]): the height (m) above the local lowest point below
    /// which points are left out of the split's clustering. `None` = off (sessions 1–19).
    pub segment_split_cut: Option<f64>,
    /// (session 20) The centred closing ([`mission_sim::field::PickRules::centre_closing`])
    /// of the inventory phase's initial grasps; `None` = the pick rules' own (also the build
    /// phase's).
    pub inventory_centre_closing: Option<mission_sim::field::CentreClosing>,
    /// (session 22) grasp2jaw's push check (`PlannerParams::push_check`) for the inventory
    /// phase's initial grasps only, with this longest accepted push (m,
    /// `push_max_distance`): the grasps whose coupled closing would push the stone farther
    /// go after the others, the rest shortest push first. `None` = off (sessions 1–21).
    pub inventory_push_check: Option<f64>,
    /// (session 22) The inventory phase's set-down settle judged on the stones within this
    /// distance (m) of the release pose only (`inventory::settle_near`); `None` = off
    /// (the whole site's stones, sessions 1–21).
    pub inventory_local_settle: Option<f64>,
    /// (session 24) Before HEAP moves, check the plan's chosen (stone, pose) and then its
    /// other feasible candidates of every stone, cheapest first, with grasp2jaw at pick and
    /// place and HEAP's reach filter (at most this many checks, [`crate::graspcheck`]); the
    /// first that passes is built. 0 = off (the plan's choice, sessions 1–23).
    pub grasp_check: usize,
    /// (session 26) Before HEAP moves, build the plan's chosen (stone, pose) only when its
    /// rotation from the stone's believed orientation tilts the vertical by at most this
    /// many degrees, else the cheapest feasible candidate of any stone within it
    /// ([`crate::graspcheck::choose_by_tilt`]; none = the plan's choice). With
    /// `grasp_check` on, a candidate beyond it fails its grasp check at once. `None` = off
    /// (sessions 1–25).
    pub reach_tilt_filter_deg: Option<f64>,
    /// (session 26) The plan's shape check ([`crate::shapecheck`], `--plan-shape-check B`): a
    /// plan whose reconstruction, bulged outward by up to B m where the spin scan measured
    /// nothing, moves or turns at the plan in the planner's physics is set aside and the
    /// planner asked again without that stone (the set-aside of `max_unmeasured_support`, at
    /// most `support_replans` times). `None` = off (sessions 1–25).
    pub plan_shape_check: Option<crate::shapecheck::ShapeCheckParams>,
    /// (session 27) After the inventory's spin scan, set the stone down turned on its side,
    /// pick it again and spin it once more; the second scan, fitted to the first
    /// reconstruction, joins the first before the reconstruction is made again
    /// ([`crate::regrip`], `--regrip-scan`). `false` = off (sessions 1–26).
    pub regrip_scan: bool,
    /// (session 28) When the ICP refinement of a placed stone's pose fails
    /// (`--failed-refine keep|multistart|drop`): keep the plan as its belief, refit the
    /// rescan from many starts, or refit and else take it out of the as-built state
    /// ([`crate::FailedRefine`]). Default `Keep` (sessions 1–27).
    pub failed_refine: crate::FailedRefine,
    /// (session 29) Least share of a placed stone's own rescan points within 4 cm of its
    /// model at the refinement's fit (`--refine-explained F`, [`crate::explained_fraction`]);
    /// a fit below it counts as a failed refinement (then [`WallMissionConfig::failed_refine`]
    /// decides). `None` = every fit is taken (sessions 1–28).
    pub refine_explained: Option<f64>,
    /// Suppress terminal output.
    pub quiet: bool,
}

impl Default for WallMissionConfig {
    fn default() -> Self {
        WallMissionConfig {
            stones: 40,
            seed: 1,
            out: PathBuf::from("target/missions/wall-1"),
            target: None,
            mass_range: [230.0, 1550.0],
            wall: [5.0, 3.0, 1.6, 0.9],
            grasp_samples: 600,
            recon_cell: 0.04,
            // V-HACD (session 11): 12-stone runs on seeds 4 and 5 took 3:57 and 3:36
            // against 5:24 and 2:32 with one hull, settle medians 1.7 / 0.8 s against
            // 4.1 / 2.6 s (mission-sim README, session 11)
            decomposition: Decomposition::default(),
            planner_physics_candidates: 12,
            planner_rotation_weight: 0.5,
            planner_check_budget: 0,
            planner_max_tilt_deg: 180.0,
            planner_tilt_weight: 0.0,
            planner_recheck_wall: false,
            planner_robust_variants: 0,
            planner_roll_damping: 0.0,
            planner_drop_fallback: 0,
            max_grasp_attempts: 3,
            swing_step: 2f64.to_radians(),
            terrain_cell: 0.2,
            reorient: true,
            // session 16 (12-stone dev seeds 4-6, inventory phase: 42 attempts / 30 held at
            // first / 0 misses against 46 / 29 / 2 with mission-sim's defaults)
            pick_rules: mission_sim::field::PickRules {
                crop_at_stone: true,
                own_inside: true,
                own_margin: Some(0.075),
                ..mission_sim::field::PickRules::default()
            },
            park_recovery: true,
            // off: worse on 12-stone dev seeds 4 and 5 (placed 2 and 4, against 3 and 5)
            flip_zone_place: false,
            flip_two_flips: true,
            flip_zone_multistart: true,
            flip_zone_yaw_search: false,
            flip_zone_side_views: false,
            // session 19 flip harness, dev seeds 6-9 x 6 stones (one binary): with ground cut,
            // two-flip faces, rest fit and prior shifts 4 of 23 flips succeeded, 2 of 23
            // without (session 18, seeds 4/5: 2 of 8 both)
            flip_zone_ground_cut: true,
            // session 17 flip harness, dev seeds 4/5 x 6 stones: 2 of 8 flips succeeded
            // against 1 of 8 without it (ground cut 2, side views 1, zone yaw search 1)
            flip_zone_prior_first: true,
            flip_zone_clear_lift: false,
            flip_two_flip_faces: true,
            flip_zone_rest_fit: true,
            flip_zone_prior_shifts: true,
            flip_zone_level_approach: false,
            flip_sim_gripper: false,
            flip_planned_carry: false,
            flip_setdown_shift: false,
            flip_cone_test: None,
            flip_cone_fallback: false,
            flip_clear_zone: false,
            // off since the session-16 measurement: on seeds 3 and 5 every park move was
            // refused by a mapped point 3.5 m up (likely the arm's own points in the map), the
            // arm stayed trapped and 10 / 39 stones were lost (seed 5: 0 of 40 placed)
            park_arm_check: false,
            park_boom_first: true,
            drone_self_filter: true,
            park_via_search: true,
            // 4.5 m from the cabin axis at 259° (sessions 6–9: 3.8 m). heap-model's IK
            // reaches a flip's grasp and pre-grasp with the tool tilted 60° from the
            // vertical and pointing back at the cabin only from 4.5 m on (at 3.8 m: lift
            // only; `cargo run --release -p wall_mission --example flip_zone_reach`)
            flip_zone: [-0.846, -4.420],
            consistent_as_built: true,
            place_icp_multistart: false,
            planner_final_check_absolute: true,
            fill_gripper_holes: true,
            recon_clip_to_scan_hull: true,
            max_unmeasured_support: None,
            support_replans: 2,
            unmeasured_support_near_gripper: Some(0.2),
            stock_rings: false,
            stock_gap: 0.5,
            stock_inner_radius: crate::STOCK_INNER_RADIUS,
            flip_grasp_port: true,
            planner_mesh_smoothing: 0,
            planner_physics_tolerance: 0.0,
            place_until_touch: true,
            place_icp_rest_starts: true,
            planner_settle_as_built: false,
            no_early_stop: true,
            planner_escalate: false,
            build_retries: 2,
            reach_alternatives: 0,
            reach_alternative_tilt_deg: 60.0,
            defer_flip: true,
            confirm_min_support: Some(0.1),
            refind_radius: 3.0,
            remeasure_ground: true,
            remeasure_moving: true,
            time_budget_s: Some(870.0),
            inhand_multistart: false,
            inhand_spin: false,
            inhand_spin_support: 0.5,
            stroke_retry: None,
            stroke_abort: false,
            stroke_spin: None,
            inhand_global: false,
            setdown_own_points: false,
            site_contact_clustering: false,
            moving_to_ground: false,
            remeasure_keep_footprints: true,
            // session 19: full default dev seeds 6 / 7 / 8 (`--no-time-budget`, one binary per
            // pair) placed 1 / 1 / 9 with off, 14 / 10 / 10 with all, every real wall stable
            anchor_rule: crate::AnchorRule::All,
            anchor_adopt_move: 0.03,
            anchor_adopt_rotation: 3f64.to_radians(),
            inventory_only: false,
            second_look: false,
            segment_split_cut: None,
            inventory_centre_closing: None,
            inventory_push_check: None,
            inventory_local_settle: None,
            grasp_check: 0,
            reach_tilt_filter_deg: None,
            plan_shape_check: None,
            regrip_scan: false,
            failed_refine: crate::FailedRefine::Keep,
            refine_explained: None,
            quiet: false,
        }
    }
}

impl WallMissionConfig {
    /// The simulated site for `seed`: 22 m × 22 m of gently rolling terrain (3 cm
    /// amplitude, 3 m wavelength) with this configuration's stone colliders. The mission
    /// and the flip harness build their sites from it.
    pub fn site_params(&self, seed: u64) -> mission_sim::site::SiteParams {
        mission_sim::site::SiteParams {
            terrain: mission_sim::site::TerrainParams {
                size_x: 22.0,
                size_y: 22.0,
                cell: 0.25,
                amplitude: 0.03,
                wavelength: 3.0,
                roughness: 0.005,
                seed,
            },
            decomposition: self.decomposition,
            contact_clustering: self.site_contact_clustering,
            ..Default::default()
        }
    }

    /// (session 18) How the build phase refines the held stone's pose in the jaws.
    pub fn inhand_params(&self) -> crate::place::InHandParams {
        crate::place::InHandParams {
            multistart: self.inhand_multistart,
            spin: self.inhand_spin,
            min_support: self.inhand_spin_support,
            stroke_retry: self.stroke_retry,
            stroke_abort: self.stroke_abort,
            stroke_spin: self.stroke_spin,
            global: self.inhand_global,
        }
    }

    /// The arm's park recovery this configuration asks for (arm check, boom first, via
    /// search), parking at `q_park`; `None` when `park_recovery` is off.
    pub fn park_recovery_to(&self, q_park: Vec<f64>) -> Option<mission_sim::recover::ParkRecovery> {
        self.park_recovery
            .then(|| mission_sim::recover::ParkRecovery {
                check_arm: self.park_arm_check,
                boom_raise: if self.park_boom_first { 0.3 } else { 0.0 },
                via_search: self.park_via_search,
                ..mission_sim::recover::ParkRecovery::to(q_park)
            })
    }

    /// Checks the configuration.
    ///
    /// # Errors
    /// Zero stones, an empty/inverted mass range, non-positive sizes.
    pub fn validate(&self) -> Result<(), MissionError> {
        if self.stones == 0 {
            return Err(MissionError::Input("--stones must be at least 1".into()));
        }
        if self.stock_rings && self.stones > stock_slots().len() {
            return Err(MissionError::Input(format!(
                "--stones {} exceeds the stock field (at most {} within HEAP's reach)",
                self.stones,
                stock_slots().len()
            )));
        }
        if self.stones > 80 {
            return Err(MissionError::Input(format!(
                "--stones {} exceeds the stock field (at most 80 within HEAP's reach)",
                self.stones
            )));
        }
        if !(self.anchor_adopt_move.is_finite()
            && self.anchor_adopt_move >= 0.0
            && self.anchor_adopt_rotation.is_finite()
            && self.anchor_adopt_rotation >= 0.0)
        {
            return Err(MissionError::Input(format!(
                "anchor adopt limits {} m, {} rad must be finite numbers >= 0",
                self.anchor_adopt_move, self.anchor_adopt_rotation
            )));
        }
        if let Some(f) = self.refine_explained
            && !(f > 0.0 && f <= 1.0)
        {
            return Err(MissionError::Input(format!(
                "--refine-explained {f} must be a fraction in (0, 1]"
            )));
        }
        if !(self.stock_inner_radius.is_finite()
            && self.stock_inner_radius > 0.0
            && self.stock_inner_radius <= 6.6)
        {
            return Err(MissionError::Input(format!(
                "--stock-inner-radius {} m must be a number in (0, 6.6]",
                self.stock_inner_radius
            )));
        }
        if !(self.stock_gap.is_finite() && self.stock_gap >= 0.0) {
            return Err(MissionError::Input(format!(
                "stock gap {} m must be a finite number >= 0",
                self.stock_gap
            )));
        }
        let [a, b] = self.mass_range;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && b >= a) {
            return Err(MissionError::Input(format!("bad mass range {a}..{b} kg")));
        }
        if self.wall.iter().any(|v| !(v.is_finite() && *v > 0.0)) || self.wall[3] > self.wall[2] {
            return Err(MissionError::Input(format!(
                "bad wall dimensions {:?}",
                self.wall
            )));
        }
        if self.grasp_samples == 0
            || self.max_grasp_attempts == 0
            || self.recon_cell.is_nan()
            || self.recon_cell <= 0.005
            || !(self.terrain_cell.is_finite() && self.terrain_cell >= 0.01)
        {
            return Err(MissionError::Input(
                "grasp samples, attempts, recon cell and terrain cell (>= 0.01 m) must be > 0"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// Makes the output folder and proves it is writable.
///
/// # Errors
/// [`MissionError::Output`].
pub fn prepare_out(dir: &Path) -> Result<(), MissionError> {
    let err = |r: String| MissionError::Output {
        path: dir.display().to_string(),
        reason: r,
    };
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"ok").map_err(|e| err(e.to_string()))?;
    std::fs::remove_file(&probe).map_err(|e| err(e.to_string()))?;
    Ok(())
}
