//! The build phase's placement of one stone: pick (and flip), in-hand refinement, transfer,
//! release, settle, rescan and ICP refinement.

use drystone_planner::wall::{AsBuilt, ElevationMap, PlacedWallStone, WallConfig, WallStone};
use mission_sim::progress::Progress;
use mission_sim::report::{Report, StageTimer, StoneRecord};
use mission_sim::sensors::crop_sphere;
use mission_sim::site::{Site, StillParams, StoneId};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::{InventoryStone, MissionError, flip, placed_stone_points, terrain_penetration};
use mission_sim::field::{Ctx, PickEnd, pose7, set_down};
use mission_sim::field::{Robot, World};

/// How one placement attempt of the build phase ended: the build loop decides from it
/// whether a stone that was not placed goes back to the inventory for a later try.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaceEnd {
    /// Released at the planned pose, settled, rescanned.
    Placed,
    /// The pick failed at grasp planning or reach, before HEAP moved: the stone lies where
    /// the robot believes it. `all_collide`: every placement grasp collided at the pick
    /// (`AllCollideAtPick`), the case a flip is for.
    PickPlanning {
        /// Every placement grasp collided at the pick.
        all_collide: bool,
    },
    /// The stone was touched or carried and set down again; it lies where it was last
    /// re-localised (`InventoryStone::t_map_model`).
    Failed {
        /// The flip in the zone ran (successfully or not).
        flip_tried: bool,
    },
    /// Where the stone is is not known (dropped on the way back, or still in the jaws).
    Lost,
    /// (session 17) Released and settled, but the rescan does not show the stone at the
    /// pose the robot believes ([`ConfirmParams`]). `refound`: a wider rescan found it
    /// elsewhere (`InventoryStone::t_map_model` then holds that pose), else where it is is
    /// not known.
    NotShown {
        /// The wider rescan found the stone.
        refound: bool,
    },
    /// (session 28, [`FailedRefine::Drop`]) Released and settled, but no fit of the rescan
    /// (ICP from the plan and [`refit_placed`] failed): placed, yet lost to the belief. It
    /// is not in the as-built state; the rescan ([`PlaceEvidence::rescan`]) re-measures the
    /// ground around the goal.
    Unbelieved,
}

/// (session 17) How a placement is confirmed by the rescan: the stone's model at its
/// believed (ICP-refined) pose must be seen in the rescan ([`crate::placement_evidence`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfirmParams {
    /// Least fraction of the model's surface samples with a rescan point within
    /// `inlier` m.
    pub min_support: f64,
    /// Inlier distance (m).
    pub inlier: f64,
    /// Radius (m) of the wider rescan around the goal that looks for a stone the rescan
    /// does not show; 0 = no search (the stone is given up at once).
    pub refind_radius: f64,
}

/// (session 28) What the build phase does when the ICP refinement of a placed stone's pose
/// fails (`--failed-refine`): the plan is then no measurement of where the stone lies
/// (full dev seed 15 of session 27: a belief 0.471 m / 60.9° off spoiled the next plans).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FailedRefine {
    /// The planned pose is kept as the stone's belief (sessions 1–27).
    #[default]
    Keep,
    /// The rescan is fitted again from many starts ([`refit_placed`]); its fit becomes the
    /// belief, else the planned pose is kept.
    Multistart,
    /// As [`FailedRefine::Multistart`]; when that fails too the stone is taken out of the
    /// believed as-built state ([`PlaceEnd::Unbelieved`]: placed, not believed) and the
    /// ground around the goal is re-measured from the rescan, the stone's points included.
    Drop,
}

impl std::fmt::Display for FailedRefine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FailedRefine::Keep => "keep",
            FailedRefine::Multistart => "multistart",
            FailedRefine::Drop => "drop",
        })
    }
}

/// (session 28) The belief a placed stone's rescan gives it ([`refine_outcome`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RefineOutcome {
    /// The ICP refinement from the plan (and the rest starts) fitted: its pose.
    Refined(Isometry3<f64>),
    /// It failed and the multi-start refit ([`refit_placed`]) fitted: its pose.
    Refitted(Isometry3<f64>),
    /// It failed and the planned pose stands for the stone ([`FailedRefine::Keep`], or
    /// [`FailedRefine::Multistart`] with no refit).
    PlanKept,
    /// It failed, the refit too: the stone is lost to the belief ([`FailedRefine::Drop`]).
    NoBelief,
}

/// (session 28) What a placement's belief becomes under `mode`: the refinement's pose
/// `fit` when there is one; else with [`FailedRefine::Keep`] the plan, otherwise the
/// refit's pose (`refit` is run only then), and with no refit the plan
/// ([`FailedRefine::Multistart`]) or no belief ([`FailedRefine::Drop`]).
pub fn refine_outcome(
    mode: FailedRefine,
    fit: Option<Isometry3<f64>>,
    refit: impl FnOnce() -> Option<Isometry3<f64>>,
) -> RefineOutcome {
    if let Some(t) = fit {
        return RefineOutcome::Refined(t);
    }
    if mode == FailedRefine::Keep {
        return RefineOutcome::PlanKept;
    }
    match refit() {
        Some(t) => RefineOutcome::Refitted(t),
        None if mode == FailedRefine::Drop => RefineOutcome::NoBelief,
        None => RefineOutcome::PlanKept,
    }
}

/// (session 29) The share of a placed stone's own rescan points `own` (ground and
/// neighbours cut, [`crate::placed_stone_points`]) that lie within `inlier` (m) of its
/// model `samples` at `t`: ≈ 1 for a fit of the whole stone, 0.21–0.37 for the partial
/// overlaps that ICP from a plan 0.5–0.7 m off takes for a fit (tests/failed_refine.rs),
/// which the placement confirm's support (≥ 0.1) passes. 0 with no points.
pub fn explained_fraction(
    samples: &[Point3<f64>],
    t: &Isometry3<f64>,
    own: &[Point3<f64>],
    inlier: f64,
) -> f64 {
    if own.is_empty() {
        return 0.0;
    }
    let model: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
    crate::placement_evidence(&model, own, inlier).inliers as f64 / own.len() as f64
}

/// (session 28) The fit of a placed stone's rescan when ICP from the plan (and the rest
/// starts) failed: ICP ([`mission_sim::field::relocalize_with`]) from `t_plan` turned about
/// the model's centroid by each of [`mission_sim::field::principal_box_rotations`] (24
/// starts), and the same 24 moved so that the model's centroid lies on the centroid of each
/// of the two largest clusters of `own` (10 cm voxels, ≥ 40 points); the fit is chosen as
/// [`select_fit_by`] chooses (sinks < 15 cm by `penetration`, least free-space violation
/// within 0.05, lowest RMSE). `None` when no start gives a fit.
pub fn refit_placed(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    own: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    t_plan: &Isometry3<f64>,
    penetration: impl Fn(&[Point3<f64>]) -> f64,
) -> Option<(Isometry3<f64>, f64)> {
    let n = samples.len().max(1) as f64;
    let c_model = samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let c = Translation3::from(c_model);
    let turned: Vec<Isometry3<f64>> = mission_sim::field::principal_box_rotations(samples)
        .iter()
        .map(|r| t_plan * c * r * c.inverse())
        .collect();
    let mut starts = turned.clone();
    let at_plan = t_plan * Point3::from(c_model);
    for cl in crate::point_clusters(own, 0.1, 40).iter().take(2) {
        let m = cl.len() as f64;
        let cc = cl.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / m;
        let shift = Translation3::from(cc - at_plan.coords);
        starts.extend(turned.iter().map(|t| shift * t));
    }
    select_fit_by(icp, samples, own, rays, &starts, None, penetration)
}

/// (session 18) How the held stone's pose in the jaws is refined before the transfer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InHandParams {
    /// ICP of the lift-pose scan from 24 starts ([`inhand_fit`]); off = from the belief.
    pub multistart: bool,
    /// A spin scan in front of the cabin (the inventory phase's, `spin_scan`) fitted in
    /// the TCP frame from 24 starts ([`inhand_spin_fit`]) instead of the lift-pose scan.
    pub spin: bool,
    /// Least support (fraction of model samples with a spin-scan point within 4 cm) for
    /// the spin fit to be used; below it the belief is kept.
    pub min_support: f64,
    /// (session 20) The place stroke's check ([`stroke_next`]): when the until-touch
    /// stroke leaves the held stone's believed pose more than this far (m) from its
    /// planned pose, the TCP backs out to the stroke's start and strokes again straight
    /// down from 0.5 m above the release pose. `None` = release where the stroke stopped
    /// (sessions 1–19).
    pub stroke_retry: Option<f64>,
    /// (session 20) With `stroke_retry`: when the straight-down stroke also stops short by
    /// more than that, the stone is not released there but put back where it was picked
    /// (the attempt fails, the stone gets a later try). Off = release it there.
    pub stroke_abort: bool,
    /// (session 23) When the until-touch stroke leaves the held stone's believed pose more
    /// than this far (m) from its planned pose and no spin scan was made yet, the TCP backs
    /// out to the stroke's start, the held stone is measured again on a spin scan in front
    /// of the cabin ([`inhand_spin_fit`], `min_support`) and the stroke is made once more
    /// with that in-hand pose ([`stroke_spin_due`]). `None` = off (sessions 1–22).
    pub stroke_spin: Option<f64>,
    /// (session 24) The held stone is measured by [`held_fit`] on its own points
    /// ([`held_points`], cut out around the grasp's contacts, no crop by the belief) from 48
    /// starts, so a belief far off (a grasp that pushed the stone) is recovered: on the
    /// lift-pose scan when it shows at least [`HeldFitParams::min_points`] of them, else on
    /// a spin scan in front of the cabin (then [`inhand_spin_fit`] with `min_support` when
    /// the held fit fails); with no fit the lift-pose refinement (`multistart` or ICP from
    /// the belief) as before. Off = unchanged.
    pub global: bool,
}

/// What the rescan of one placement showed (session 17): the evidence at the believed
/// pose, and of the search when it ran.
#[derive(Debug, Clone, Default)]
pub struct PlaceEvidence {
    /// Evidence at the believed (ICP-refined, or planned when ICP failed) pose.
    pub at_belief: Option<crate::PlacementEvidence>,
    /// Evidence of the best fit the wider rescan found (when it ran).
    pub refound: Option<crate::PlacementEvidence>,
    /// Clusters the wider rescan tried.
    pub clusters: usize,
    /// The rescan points (the local rescan and the wider one): what the planner's ground
    /// is re-measured from when the stone is not shown.
    pub rescan: Vec<Point3<f64>>,
}

/// Build phase for one stone: grasp planning at pick and place, pick (regrasp on slip),
/// in-hand ICP refinement, transfer, release, settle, rescan, ICP refinement.
#[allow(clippy::too_many_arguments)]
pub(crate) fn place_stone(
    world: &mut World,
    robot: &mut Robot,
    placed: &[InventoryStone],
    progress: &Progress,
    inv: &mut InventoryStone,
    t_target: &Isometry3<f64>,
    flip: Option<&flip::FlipParams>,
    own_points: Option<&ElevationMap>,
    multistart: Option<&ElevationMap>,
    until_touch: bool,
    rest_starts: Option<(&ElevationMap, &WallConfig)>,
    confirm: Option<&ConfirmParams>,
    inhand: &InHandParams,
    failed_refine: FailedRefine,
    min_explained: Option<f64>,
    evidence: &mut PlaceEvidence,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Result<PlaceEnd, MissionError> {
    let tc = Point3::from(t_target.translation.vector);
    let (place_map, models, wall_ground) =
        crate::graspcheck::place_inputs(&robot.map, placed, t_target).map_err(|reason| {
            MissionError::Stage {
                stage: "place",
                reason,
            }
        })?;
    let mut object = inv.object.clone();
    let mut t_pick = inv.t_map_model;
    let samples = inv.samples.clone();
    let mut ctx = Ctx {
        world,
        robot,
        progress,
    };
    progress.show("build", 0, "grasp + pick");
    let (mut end, mut grasp) = ctx.pick(
        &mut object,
        &mut t_pick,
        &samples,
        Some((t_target, &place_map, &models, wall_ground)),
        inv.mass,
        rec,
        timer,
    )?;
    inv.t_map_model = t_pick;
    // a pick that failed at grasp planning or reach has not moved anything yet
    let mut planning_only = matches!(&end, PickEnd::Failed(why) if pick_failed_at_planning(why));
    let all_collide = matches!(&end, PickEnd::Failed(why) if why.contains("AllCollideAtPick"));
    let mut flip_tried = false;
    if let (PickEnd::Failed(why), Some(fp)) = (&end, flip)
        && all_collide
    {
        // no placement grasp works where the stone lies: flip it in the zone (§5.3)
        progress.show("build", 0, "reorientation");
        let r = flip::flip_stone(
            &mut ctx,
            inv,
            t_target,
            &place_map,
            &models,
            wall_ground,
            fp,
            rec,
            timer,
        );
        progress.note(&format!("reorientation: {}", r.note));
        planning_only = false;
        flip_tried = true;
        if r.flipped {
            rec.reorientations += 1;
            let mut t_pick = inv.t_map_model;
            (end, grasp) = ctx.pick(
                &mut object,
                &mut t_pick,
                &samples,
                Some((t_target, &place_map, &models, wall_ground)),
                inv.mass,
                rec,
                timer,
            )?;
            inv.t_map_model = t_pick;
        } else {
            end = PickEnd::Failed(format!("{why}; reorientation: {}", r.note));
        }
    }
    let t_pick = inv.t_map_model;
    let Some(g) = grasp else {
        if let PickEnd::Failed(r) = end {
            rec.reason = Some(format!("pick: {r}"));
        }
        return Ok(if planning_only {
            PlaceEnd::PickPlanning { all_collide }
        } else if ctx.world.carried.is_some() {
            PlaceEnd::Lost
        } else {
            PlaceEnd::Failed { flip_tried }
        });
    };
    // believed model pose in the TCP frame; refine in hand by ICP on a scan at the lift pose
    let t_lift = ctx.robot.rig.tcp_pose().map_err(|e| MissionError::Stage {
        stage: "pick",
        reason: e.to_string(),
    })?;
    let mut t_tcp_model = g.t_map_tcp_pick.inverse() * t_pick;
    // truth diagnostics (trace only): the held stone's true model pose in the TCP frame
    let trace = mission_sim::field::trace_enabled();
    let truth_tcp_model = ctx
        .world
        .carried
        .zip(inv.truth_stone_model)
        .map(|((_, t), m)| t * m);
    let mut diag = PlaceDiag::default();
    if let Some(tt) = truth_tcp_model {
        diag.in_hand_before = Some(pose_err(&t_tcp_model, &tt));
    }
    // (session 18) a spin scan in front of the cabin, clear of the ground and the stock
    // field, fitted in the TCP frame (`inhand.spin`); a fit below `inhand.min_support`
    // keeps the belief. Without it, or when the spin scan cannot be made, the scan where
    // the TCP is (the lift pose) is fitted.
    let mut spun = false;
    if inhand.spin {
        progress.show("build", 0, "in-hand spin scan");
        if let Ok((cloud, _)) = timer.time("in_hand_spin", || crate::inventory::spin_scan(&mut ctx))
        {
            spun = true;
            let f = inhand_spin_fit(&ctx.robot.icp, &inv.samples, &cloud, &t_tcp_model);
            diag.spin = Some(f.map(|(_, _, sup)| sup));
            if let Some((t, _, _)) = f.filter(|(_, _, sup)| *sup >= inhand.min_support) {
                t_tcp_model = t;
            }
        }
    }
    if !spun && ctx.world.carried.is_some() {
        let t_now = ctx.robot.rig.tcp_pose().unwrap_or(t_lift);
        let guess = t_now * t_tcp_model;
        // (session 24, `inhand.global`) the scan is centred on the grasp's contacts (where
        // the stone is held, however far off the belief is), 1.6 m
        let inv_tcp = g.t_map_tcp_place.inverse();
        let anchor = Point3::from(
            ((inv_tcp * g.contacts_place[0].point).coords
                + (inv_tcp * g.contacts_place[1].point).coords)
                / 2.0,
        );
        let (c, radius) = if inhand.global {
            (t_now * anchor, 1.6)
        } else {
            (Point3::from(guess.translation.vector), 1.4)
        };
        let scan = timer.time("in_hand_refine", || {
            ctx.robot.cabin_scan(ctx.world, Some((c, radius)))
        })?;
        let scan = crop_sphere(&scan, &c, radius);
        // gripper points are already filtered; keep what is above the ground
        let scan: Vec<Point3<f64>> = scan.into_iter().filter(|p| p.z > 0.2).collect();
        let held = if inhand.global {
            let hp = HeldFitParams::default();
            let local: Vec<Point3<f64>> = scan.iter().map(|p| t_now.inverse() * p).collect();
            let pts = held_points(&local, &anchor, &hp);
            let thin = pts.as_ref().map_or(0, |h| {
                pcseg::filters::voxel_grid(h, 0.02, 1).map_or(h.len(), |(q, _)| q.len())
            });
            let f = pts
                .as_ref()
                .filter(|_| thin >= hp.min_points)
                .and_then(|h| held_fit(&ctx.robot.icp, &inv.samples, h, &t_tcp_model, &hp));
            let truth_err = |t: &Isometry3<f64>, ctx: &Ctx<'_>| {
                ctx.world
                    .carried
                    .zip(inv.truth_stone_model)
                    .map_or("-".into(), |((_, tt), m)| {
                        let (a, b) = pose_err(t, &(tt * m));
                        format!("{a:.3} m {b:.1} deg")
                    })
            };
            let show = |f: &Option<HeldFit>| {
                f.map_or("none".into(), |f| {
                    format!(
                        "explained {:.3} support {:.3} rmse {:.3} ({} starts fitted)",
                        f.explained, f.support, f.rmse, f.fits
                    )
                })
            };
            if trace {
                eprintln!(
                    "[trace] inhand-global inv{}: lift scan {} points, held cluster {} ({thin} thinned); fit {}; belief vs truth {}, fit vs truth {}",
                    inv.id,
                    local.len(),
                    pts.as_ref().map_or("none".into(), |h| h.len().to_string()),
                    show(&f),
                    truth_err(&t_tcp_model, &ctx),
                    f.map_or("-".into(), |f| truth_err(&f.t, &ctx))
                );
            }
            match f {
                Some(f) => Some(f.t),
                None => {
                    // too few points or no fit: a spin scan in front of the cabin, its
                    // held cluster fitted the same way (TCP frame); then the session-18
                    // spin fit; else the lift-pose refinement below
                    progress.show("build", 0, "in-hand spin scan");
                    let spin = timer.time("in_hand_spin", || crate::inventory::spin_scan(&mut ctx));
                    let (sf, alt) = match &spin {
                        Ok((cloud, _)) => {
                            let sp = held_points(cloud, &anchor, &hp);
                            let sf = sp.as_ref().and_then(|h| {
                                held_fit(&ctx.robot.icp, &inv.samples, h, &t_tcp_model, &hp)
                            });
                            let alt = if sf.is_none() {
                                inhand_spin_fit(&ctx.robot.icp, &inv.samples, cloud, &t_tcp_model)
                                    .filter(|x| x.2 >= inhand.min_support)
                            } else {
                                None
                            };
                            (sf, alt)
                        }
                        Err(_) => (None, None),
                    };
                    if trace {
                        eprintln!(
                            "[trace] inhand-global spin inv{}: {}; held fit {} vs truth {}; spin fit {}",
                            inv.id,
                            spin.as_ref().map_or_else(
                                |e| format!("no spin scan ({e})"),
                                |(c, _)| format!("{} points", c.len())
                            ),
                            show(&sf),
                            sf.map_or("-".into(), |f| truth_err(&f.t, &ctx)),
                            alt.map_or("-".into(), |(t, _, sup)| format!(
                                "support {sup:.3} vs truth {}",
                                truth_err(&t, &ctx)
                            ))
                        );
                    }
                    sf.map(|f| f.t).or(alt.map(|a| a.0))
                }
            }
        } else {
            None
        };
        // the held fit is in the TCP frame (the TCP may have moved for the spin scan)
        let fit = if let Some(t) = held {
            Some((t_now * t, 0.0))
        } else if inhand.multistart {
            inhand_fit(&ctx.robot.icp, &inv.samples, &scan, &guess)
        } else {
            ctx.robot.relocalize(&inv.samples, &scan, &guess)
        };
        if let Some((t, _)) = fit {
            t_tcp_model = t_now.inverse() * t;
        }
    }
    // the truth after the refinement (the stone may have moved in the jaws meanwhile)
    let truth_tcp_model = ctx
        .world
        .carried
        .zip(inv.truth_stone_model)
        .map(|((_, t), m)| t * m);
    if let Some(tt) = truth_tcp_model {
        diag.in_hand_after = Some(pose_err(&t_tcp_model, &tt));
    }
    // place: TCP for the target model pose, approach along the planned direction
    progress.show("build", 0, "transfer + place");
    let t_place = t_target * t_tcp_model.inverse();
    let (mut pre, mut release) = stroke_poses(&t_place);
    let transferred = timer
        .time("transfer", || ctx.transfer(&pre))
        .map_err(String::from);
    let moved = transferred.and_then(|_| {
        timer.time("place", || {
            // stop the stroke where the carried stone first presses into a placed
            // one (load change), instead of shoving the wall aside
            if until_touch {
                // set it on its support: stop the stroke at the first touch (5 mm
                // samples), then lower it until it touches, at most 0.3 m
                stroke_to_touch(&mut ctx, &pre, &release, &mut diag)?;
                // (session 23) stopped short of the goal: measure the held stone again on
                // a spin scan and stroke once more with that in-hand pose
                if let Some(gap) = inhand.stroke_spin {
                    let short = stroke_shortfall(&mut ctx, &t_tcp_model, t_target)?;
                    if stroke_spin_due(gap, short, spun) {
                        let here = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
                        // back out to the stroke's start (a back-out that fails is left
                        // to the transfer of the spin scan)
                        let _ = ctx.plan_and_move(&[here, pre], true);
                        let fit = crate::inventory::spin_scan(&mut ctx).ok().and_then(|(cloud, _)| {
                            inhand_spin_fit(&ctx.robot.icp, &inv.samples, &cloud, &t_tcp_model)
                        });
                        let support = fit.map(|f| f.2);
                        if let Some((t, _, _)) = fit.filter(|f| f.2 >= inhand.min_support) {
                            t_tcp_model = t;
                        }
                        (pre, release) = stroke_poses(&(t_target * t_tcp_model.inverse()));
                        ctx.transfer(&pre)?;
                        stroke_to_touch(&mut ctx, &pre, &release, &mut diag)?;
                        let again = stroke_shortfall(&mut ctx, &t_tcp_model, t_target)?;
                        if trace {
                            let now = ctx
                                .world
                                .carried
                                .zip(inv.truth_stone_model)
                                .map(|((_, t), m)| pose_err(&t_tcp_model, &(t * m)));
                            eprintln!(
                                "[trace] stroke-spin inv{}: short {short:.3} m, spin support {}, stroke again short {again:.3} m; in-hand now {}",
                                inv.id,
                                support.map_or("no fit".into(), |s| format!("{s:.3}")),
                                now.map_or("-".into(), |(a, b)| format!("{a:.3} m {b:.1} deg"))
                            );
                        }
                    }
                }
                // (session 20) stopped short of the goal: once more straight down
                if inhand.stroke_retry.is_none() {
                    return Ok(());
                }
                let short = stroke_shortfall(&mut ctx, &t_tcp_model, t_target)?;
                if stroke_next(inhand, short, false) != StrokeNext::StraightDown {
                    return Ok(());
                }
                let here = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
                let above = Isometry3::from_parts(
                    Translation3::from(release.translation.vector + Vector3::z() * 0.5),
                    release.rotation,
                );
                ctx.plan_and_move(&[here, pre, above], true)?;
                ctx.move_until_touch(&[above, release], 0.005, 0.005)
                    .and_then(|_| ctx.lower_until_touch(0.3, 0.005, 0.005))?;
                let again = stroke_shortfall(&mut ctx, &t_tcp_model, t_target)?;
                diag.stroke_retry = Some((short, again));
                if trace {
                    eprintln!(
                        "[trace] stroke-retry inv{}: short {short:.3} m, straight down {again:.3} m; in-hand after refinement {}",
                        inv.id,
                        diag.in_hand_after
                            .map_or("-".into(), |(a, b)| format!("{a:.3} m {b:.1} deg"))
                    );
                }
                if stroke_next(inhand, again, true) == StrokeNext::PutBack {
                    return Err(format!(
                        "the place stroke stopped {short:.3} m short of the goal, straight down {again:.3} m: not released"
                    ));
                }
                Ok(())
            } else {
                ctx.move_until_contact(&[pre, release], 0.01)
                    .map(|(k, early)| {
                        if early && mission_sim::field::trace_enabled() {
                            eprintln!("[trace] place stroke stopped at contact (sample {k})");
                        }
                        diag.stroke_early = early;
                    })
                    .map_err(String::from)
            }
        })
    });
    if let Err(e) = moved {
        // put it back in the stock field where it came from
        rec.reason = Some(format!("transfer/place: {e}"));
        let back = g.t_map_tcp_pick * Translation3::new(0.0, 0.0, 0.0);
        let back = Isometry3::from_parts(
            Translation3::from(back.translation.vector + Vector3::z() * 0.05),
            back.rotation,
        );
        let dropped = set_down(&mut ctx, &back).is_err();
        if dropped {
            rec.reason = Some(format!("transfer/place: {e}; dropped on the way back"));
        }
        let cc = Point3::from((back * t_tcp_model).translation.vector);
        let scan = ctx.robot.local_scan(ctx.world, &cc, 1.5)?;
        if let Some((t, _)) = ctx
            .robot
            .relocalize(&inv.samples, &scan, &(back * t_tcp_model))
        {
            inv.t_map_model = t;
        }
        return Ok(if dropped || ctx.world.carried.is_some() {
            PlaceEnd::Lost
        } else {
            PlaceEnd::Failed { flip_tried }
        });
    }
    let true_id = ctx.world.carried.map(|c| c.0);
    let before = true_id.and_then(|id| ctx.world.site.stone_pose(id).ok());
    // the believed model pose at the moment the jaws open
    let t_release_model = ctx
        .robot
        .rig
        .tcp_pose()
        .map_or(*t_target, |h| h * t_tcp_model);
    let mut probe_at_release: Vec<((bool, bool), (Site, StoneId))> = Vec::new();
    if trace && let (Some(id), Some(b), Some(m)) = (true_id, before, inv.truth_stone_model) {
        let here = ctx.robot.rig.tcp_pose().unwrap_or(release);
        let (p, q) = (
            t_release_model.translation.vector,
            (b * m).translation.vector,
        );
        diag.parts = Some([
            p - t_target.translation.vector,
            q - p,
            Vector3::zeros(),
            Vector3::zeros(),
        ]);
        // where the robot believes the stone is at release vs where it is
        diag.release_vs_plan = Some(pose_err(&(b * m), t_target));
        diag.believed_release_vs_plan = Some(pose_err(&(here * t_tcp_model), t_target));
        diag.drop = release_gap(&ctx.world.site, id).ok();
        // would the true stone rest at the plan? (a fresh site with the true terrain and
        // the true stones within 2.5 m; truth, diagnosis only)
        diag.truth_at_plan = truth_rest_probe(&ctx.world.site, id, &(t_target * m.inverse()));
        diag.truth_at_release = truth_rest_probe(&ctx.world.site, id, &b);
        // (session 19) the same probe, kept to be stepped as long as the mission's settle,
        // with the site's physics and with rapier's contact clustering / recycling off
        let p0 = ctx.world.site.params().clone();
        for (c, r) in [(true, true), (false, true), (true, false), (false, false)] {
            let p = mission_sim::site::SiteParams {
                contact_clustering: p0.contact_clustering && c,
                contact_recycling: p0.contact_recycling && r,
                ..p0.clone()
            };
            if let Some(x) = truth_probe_site(&ctx.world.site, id, &b, p) {
                probe_at_release.push(((c, r), x));
            }
        }
        // and the reconstruction at the plan in the planner's physics on the believed wall
        if let Some((terrain, wcfg)) = rest_starts {
            let r = rest_start_poses(terrain, placed, inv, t_target, wcfg);
            diag.recon_at_plan = r.first().map(|p| pose_err(p, t_target));
        }
        // (session 26) probes that swap one thing at a time between the two above
        if let Some(st) = ctx.world.site.stones().get(id.0) {
            plan_probes(
                &ctx.world.site,
                id,
                &st.mesh,
                &m,
                inv,
                t_target,
                placed,
                rest_starts,
            );
        }
        // the lowest point of the reconstruction and of the true mesh at the planned pose
        if let Some(st) = ctx.world.site.stones().get(id.0) {
            let t_stone = t_target * m.inverse();
            let low_true = st.mesh.vertices.iter().map(|p| (t_stone * p).z);
            let low_rec = inv.mesh.vertices.iter().map(|p| (t_target * p).z);
            diag.bottom_bulge = Some(
                low_true.fold(f64::INFINITY, f64::min) - low_rec.fold(f64::INFINITY, f64::min),
            );
        }
    }
    ctx.world.release().map_err(|e| MissionError::Stage {
        stage: "release",
        reason: e.to_string(),
    })?;
    // back out along the approach from wherever the stroke stopped
    let here = ctx.robot.rig.tcp_pose().unwrap_or(release);
    let back = here * Translation3::new(0.8, 0.0, 0.0);
    let _ = ctx.plan_and_move(&[here, back], true);
    match (true_id, before) {
        // the windowed settle only for the trace: the same stepping and stop as
        // `settle_traced`, with per-window statistics
        (Some(id), Some(b)) if trace => {
            let (r, own, most) =
                timer.time("settle", || settle_windows(&mut ctx.world.site, id, &b));
            // the probes stepped as many steps as the mission's settle ran
            let fmt = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{x:.3}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            let probe = std::mem::take(&mut probe_at_release)
                .into_iter()
                .map(|((c, rc), (mut p, k))| {
                    let mut at = Vec::new();
                    for n in 1..=r.steps {
                        p.step();
                        if n % 60 == 0 || n == r.steps {
                            at.extend(
                                p.stone_pose(k)
                                    .ok()
                                    .map(|a| (a.translation.vector - b.translation.vector).norm()),
                            );
                        }
                    }
                    format!("[clustering {c} recycling {rc}: {}]", fmt(&at))
                })
                .collect::<Vec<_>>()
                .join(" ");
            eprintln!(
                "[trace] release-settle inv{} (site stone {}): {} steps, settled {}, max speed {:.3} m/s; stone moved per 60-step window (cumulative, m): {}; truth probes at release, same steps: {}; most-moving stone per window: {}",
                inv.id,
                id.0,
                r.steps,
                r.settled,
                r.max_linear_speed,
                fmt(&own),
                probe,
                most.iter()
                    .map(|(k, d)| format!("{k}:{d:.3}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        _ => {
            timer.time("settle", || {
                mission_sim::field::settle_traced(&mut ctx.world.site, "placed")
            });
        }
    }
    if let (Some(id), Some(b)) = (true_id, before)
        && let Ok(a) = ctx.world.site.stone_pose(id)
    {
        rec.settle_displacement_m = Some((a.translation.vector - b.translation.vector).norm());
        if let Some(m) = inv.truth_stone_model {
            diag.settled_vs_plan = Some(pose_err(&(a * m), t_target));
            diag.settled_vs_release = Some(pose_err(&(a * m), &(b * m)));
        }
    }
    // rescan and refine
    progress.show("build", 0, "rescan + ICP");
    let rays = timer.time("rescan", || ctx.robot.local_scan_rays(ctx.world, &tc, 1.6))?;
    let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let mut refined = *t_target;
    let mut refined_ok = false;
    // the stone's own points: ground and neighbours cut (else ICP pairs the model's bottom
    // and sides with them and pulls it into the terrain and the wall)
    let own = match own_points {
        Some(terrain) => placed_stone_points(&scan, terrain, &models, 0.05, 0.04),
        None => scan.clone(),
    };
    let fit = match (rest_starts, multistart) {
        (Some((terrain, wcfg)), _) => {
            let starts = timer.time("rest_starts", || {
                rest_start_poses(terrain, placed, inv, &t_release_model, wcfg)
            });
            let truth_now = true_id
                .zip(inv.truth_stone_model)
                .and_then(|(id, m)| ctx.world.site.stone_pose(id).ok().map(|a| a * m));
            let mut all = vec![*t_target];
            all.extend(starts);
            select_fit(
                &ctx.robot.icp,
                &inv.samples,
                &own,
                &rays,
                terrain,
                &all,
                truth_now.as_ref().filter(|_| trace),
            )
        }
        (None, Some(terrain)) => {
            ctx.robot
                .relocalize_multistart(&inv.samples, &own, t_target, |t| {
                    let pts: Vec<Point3<f64>> = inv.samples.iter().map(|p| t * p).collect();
                    terrain_penetration(&pts, terrain) < 0.05
                })
        }
        (None, None) => ctx.robot.relocalize(&inv.samples, &own, t_target),
    };
    // (session 29, `--refine-explained`) a fit that explains too little of the stone's own
    // points is a partial overlap, not the stone: counted as a failed refinement
    let fit = match (fit, min_explained) {
        (Some(f), Some(min)) => {
            let e = explained_fraction(&inv.samples, &f.0, &own, 0.04);
            if trace {
                eprintln!(
                    "[trace] refine-explained inv{}: the fit explains {e:.3} of {} own points (min {min}){}",
                    inv.id,
                    own.len(),
                    if e < min { ": refused" } else { "" }
                );
            }
            (e >= min).then_some(f)
        }
        (f, _) => f,
    };
    // (session 28) a failed refinement: the rescan fitted again from many starts
    // (`failed_refine`; with it off only for the trace, which prints what it would give)
    let ground = own_points.or(rest_starts.map(|r| r.0));
    let refit_now = || {
        refit_placed(&ctx.robot.icp, &inv.samples, &own, &rays, t_target, |pts| {
            ground.map_or(0.0, |g| terrain_penetration(pts, g))
        })
    };
    let mut traced = None;
    if trace && fit.is_none() {
        let refit = refit_now();
        let truth_now = true_id
            .zip(inv.truth_stone_model)
            .and_then(|(id, m)| ctx.world.site.stone_pose(id).ok().map(|a| a * m));
        let f = |x: Option<(f64, f64)>| {
            x.map_or("-".to_string(), |(a, b)| format!("{a:.3} m {b:.1} deg"))
        };
        let support = refit.map(|(t, _)| {
            let pts: Vec<Point3<f64>> = inv.samples.iter().map(|p| t * p).collect();
            crate::placement_evidence(&pts, &own, confirm.map_or(0.04, |c| c.inlier)).support
        });
        eprintln!(
            "[trace] failed-refine inv{}: {} own points; planned vs truth {}; multi-start refit {} (rmse {}, support {}) vs truth {}; mode {failed_refine}",
            inv.id,
            own.len(),
            f(truth_now.map(|tt| pose_err(t_target, &tt))),
            if refit.is_some() { "fit" } else { "none" },
            refit.map_or("-".into(), |r| format!("{:.4}", r.1)),
            support.map_or("-".into(), |s| format!("{s:.3}")),
            f(refit.zip(truth_now).map(|((t, _), tt)| pose_err(&t, &tt))),
        );
        traced = Some(refit);
    }
    let outcome = refine_outcome(failed_refine, fit.map(|f| f.0), || {
        traced
            .unwrap_or_else(|| timer.time("refit", refit_now))
            .map(|r| r.0)
    });
    let mut no_belief = false;
    match outcome {
        RefineOutcome::Refined(t) => {
            refined = t;
            refined_ok = true;
        }
        RefineOutcome::Refitted(t) => {
            refined = t;
            refined_ok = true;
            rec.reason = Some(
                "ICP refinement of the placed pose failed; the multi-start refit of the rescan taken"
                    .into(),
            );
        }
        RefineOutcome::PlanKept | RefineOutcome::NoBelief => {
            no_belief = outcome == RefineOutcome::NoBelief;
            rec.reason = Some("ICP refinement of the placed pose failed; planned pose kept".into());
        }
    }
    if trace {
        if let (Some(id), Some(m)) = (true_id, inv.truth_stone_model)
            && let Ok(a) = ctx.world.site.stone_pose(id)
        {
            diag.icp_vs_truth = Some(pose_err(&refined, &(a * m)));
            if let (Some(parts), Some(b)) = (diag.parts.as_mut(), before) {
                parts[2] = (a * m).translation.vector - (b * m).translation.vector;
                parts[3] = refined.translation.vector - (a * m).translation.vector;
            }
            if let (Some((terrain, _)), Some(st)) = (rest_starts, ctx.world.site.stones().get(id.0))
            {
                let v: Vec<Point3<f64>> = st.mesh.vertices.iter().map(|p| a * p).collect();
                diag.truth_in_terrain_map = Some(terrain_penetration(&v, terrain));
            }
        }
        eprintln!("[trace] place-diag inv{}: {}", inv.id, diag.line());
        if let Some(p) = diag.parts {
            let v =
                |x: &Vector3<f64>| format!("{:.3} [{:.3} {:.3} {:.3}]", x.norm(), x.x, x.y, x.z);
            eprintln!(
                "[trace] place-parts inv{}: deviation {}; stroke stop {}; in-hand at goal {}; release motion {}; ICP {}; in-hand spin {}",
                inv.id,
                v(&(p[0] + p[1] + p[2] + p[3])),
                v(&p[0]),
                v(&p[1]),
                v(&p[2]),
                v(&p[3]),
                match diag.spin {
                    None => "off".to_string(),
                    Some(None) => "no fit".to_string(),
                    Some(Some(sup)) => format!("support {sup:.3}"),
                }
            );
        }
    }
    let mut end = PlaceEnd::Placed;
    if let Some(cp) = confirm {
        let model_at = |t: &Isometry3<f64>| -> Vec<Point3<f64>> {
            inv.samples.iter().map(|p| t * p).collect()
        };
        let ev = crate::placement_evidence(&model_at(&refined), &own, cp.inlier);
        evidence.at_belief = Some(ev);
        if trace {
            eprintln!(
                "[trace] placement evidence inv{}: support {:.3}, {} points; ICP ok {refined_ok}; ICP vs truth {}",
                inv.id,
                ev.support,
                ev.inliers,
                diag.icp_vs_truth
                    .map_or("-".into(), |(a, b)| format!("{a:.3} m {b:.1} deg"))
            );
        }
        // an ICP failure with the stone shown at the planned pose keeps the planned pose
        if !ev.confirms(cp.min_support) {
            evidence.rescan.extend(scan.iter().copied());
            let ground = own_points.or(rest_starts.map(|r| r.0));
            let found = match ground.filter(|_| cp.refind_radius > 0.0) {
                Some(terrain) => {
                    progress.show("build", 0, "re-find");
                    let wide = timer.time("refind", || {
                        ctx.robot.local_scan(ctx.world, &tc, cp.refind_radius)
                    })?;
                    let found = timer.time("refind", || {
                        refind_stone(
                            &ctx.robot.icp,
                            &inv.samples,
                            &wide,
                            terrain,
                            &models,
                            &refined,
                            cp,
                            evidence,
                        )
                    });
                    evidence.rescan.extend(wide);
                    found
                }
                None => None,
            };
            if trace {
                let truth_now = true_id
                    .zip(inv.truth_stone_model)
                    .and_then(|(id, m)| ctx.world.site.stone_pose(id).ok().map(|a| a * m));
                eprintln!(
                    "[trace] placement not shown inv{}: re-find over {} clusters -> {}; truth {}",
                    inv.id,
                    evidence.clusters,
                    found.map_or("none".into(), |t| format!(
                        "{:.2?}",
                        t.translation.vector.as_slice()
                    )),
                    truth_now.map_or("-".into(), |t| format!(
                        "{:.2?}{}",
                        t.translation.vector.as_slice(),
                        found.map_or(String::new(), |f| format!(
                            ", re-found vs truth {:.3} m",
                            (f.translation.vector - t.translation.vector).norm()
                        ))
                    ))
                );
            }
            if let Some(t) = found {
                refined = t;
                refined_ok = true;
            } else {
                refined_ok = false;
            }
            end = PlaceEnd::NotShown {
                refound: found.is_some(),
            };
        }
    }
    // (session 28, `--failed-refine drop`) no fit at all: lost to the belief, its rescan
    // re-measures the ground
    if end == PlaceEnd::Placed && no_belief {
        evidence.rescan.extend(scan.iter().copied());
        rec.reason = Some(
            "ICP refinement of the placed pose failed and the multi-start refit too: lost to the belief (placed, not in the as-built state; the ground around it re-measured from the rescan)"
                .into(),
        );
        end = PlaceEnd::Unbelieved;
    }
    ctx.robot.map.retain(|p| (p - tc).norm() > 1.2);
    ctx.robot.map.extend(scan);
    inv.t_map_model = refined;
    // no refinement, no measurement: the deviation stays unknown (not 0)
    if refined_ok {
        rec.refined_pose = Some(pose7(&refined));
        rec.placement_deviation_m =
            Some((refined.translation.vector - t_target.translation.vector).norm());
    } else {
        rec.refined_pose = None;
        rec.placement_deviation_m = None;
    }
    Ok(end)
}

/// (session 17) The in-hand refinement from several starts: ICP of the model onto the scan
/// of the held stone from the believed pose and from it turned about the model's centroid
/// by the 23 other rotations of its principal box
/// ([`mission_sim::field::principal_box_rotations`]); of the fits whose centroid stays
/// within 0.35 m of the believed one (the stone is in the jaws), the one the scan supports
/// best ([`crate::placement_evidence`], 4 cm) wins, the lower RMSE on a tie within 0.02.
pub fn inhand_fit(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    scan: &[Point3<f64>],
    guess: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, f64)> {
    let n = samples.len().max(1) as f64;
    let c = Translation3::from(samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let centre = |t: &Isometry3<f64>| t * Point3::from(c.vector);
    let mut best: Option<(Isometry3<f64>, f64, f64)> = None;
    for r in mission_sim::field::principal_box_rotations(samples) {
        let start = guess * c * r * c.inverse();
        let Some((t, rmse)) = mission_sim::field::relocalize_with(icp, samples, scan, &start)
        else {
            continue;
        };
        if (centre(&t) - centre(guess)).norm() > 0.35 {
            continue;
        }
        let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
        let support = crate::placement_evidence(&pts, scan, 0.04).support;
        let better = best
            .as_ref()
            .is_none_or(|b| support > b.2 + 0.02 || ((support - b.2).abs() <= 0.02 && rmse < b.1));
        if better {
            best = Some((t, rmse, support));
        }
    }
    best.map(|b| (b.0, b.1))
}

/// (session 18) The in-hand refinement on a spin scan (`cloud`, TCP frame, the gripper
/// filtered, so it shows the held stone only): ICP of the model onto the cloud from the
/// believed `t_tcp_model`, from the belief moved so that the model's centroid lies on the
/// cloud's (a grasp that pushed the stone leaves the belief far off), and from both turned
/// about the model's centroid by the 23 other rotations of its principal box (48 starts);
/// fits whose centroid lies more than 0.5 m from the cloud's are dropped; of the rest the
/// one the cloud supports best (4 cm) wins, the lower RMSE on a tie within 0.02. Returns
/// (t_tcp_model, RMSE, support).
pub fn inhand_spin_fit(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    cloud: &[Point3<f64>],
    t_tcp_model: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, f64, f64)> {
    let n = samples.len().max(1) as f64;
    let c = Translation3::from(samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let centre = |t: &Isometry3<f64>| t * Point3::from(c.vector);
    // thin the cloud (23 views overlap): 2 cm voxels, one point each
    let cloud: Vec<Point3<f64>> = pcseg::filters::voxel_grid(cloud, 0.02, 1)
        .map(|(p, _)| p)
        .unwrap_or_else(|_| cloud.to_vec());
    if cloud.is_empty() {
        return None;
    }
    let cc =
        Point3::from(cloud.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / cloud.len() as f64);
    let centred = Translation3::from(cc - centre(t_tcp_model)) * t_tcp_model;
    let rotations = mission_sim::field::principal_box_rotations(samples);
    let mut best: Option<(Isometry3<f64>, f64, f64)> = None;
    for (base, r) in [t_tcp_model, &centred]
        .into_iter()
        .flat_map(|b| rotations.iter().map(move |r| (b, r)))
    {
        let start = base * c * r * c.inverse();
        let Some((t, rmse)) = mission_sim::field::relocalize_with(icp, samples, &cloud, &start)
        else {
            continue;
        };
        if (centre(&t) - cc).norm() > 0.5 {
            continue;
        }
        let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
        let support = crate::placement_evidence(&pts, &cloud, 0.04).support;
        let better = best
            .as_ref()
            .is_none_or(|b| support > b.2 + 0.02 || ((support - b.2).abs() <= 0.02 && rmse < b.1));
        if better {
            best = Some((t, rmse, support));
        }
    }
    best
}

/// (session 24) The held-stone fit from large errors (`--inhand-global`): its tuning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldFitParams {
    /// Voxel (m) of the Euclidean clustering that cuts the held stone's points out of the
    /// lift-pose scan.
    pub cell: f64,
    /// Largest distance (m) from the grasp's contact midpoint (TCP frame, inside the
    /// stone) to the nearest point of a cluster taken for the held stone.
    pub anchor_radius: f64,
    /// Least share of the cluster's points within 4 cm of the fitted model.
    pub min_explained: f64,
    /// Least share of the model's samples with a cluster point within 4 cm.
    pub min_support: f64,
    /// Largest move (m) of the model's centroid from the belief (the stone is in the jaws).
    pub max_move: f64,
    /// Least held points (2 cm voxels) for the lift-pose scan's fit; fewer (the lift-pose
    /// scan sees the held stone from one side, often with tens of points only) and the
    /// held stone is measured on a spin scan instead.
    pub min_points: usize,
}

impl Default for HeldFitParams {
    fn default() -> Self {
        HeldFitParams {
            cell: 0.1,
            anchor_radius: 0.7,
            min_explained: 0.8,
            min_support: 0.25,
            max_move: 1.0,
            min_points: 150,
        }
    }
}

/// (session 24) What [`held_fit`] found: the model pose in the frame of the points given,
/// its ICP RMSE, the share of the held points it explains (4 cm), the share of model
/// samples seen (4 cm), and how many starts gave a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldFit {
    /// The fitted model pose (the frame of the held points).
    pub t: Isometry3<f64>,
    /// ICP RMSE (m).
    pub rmse: f64,
    /// Share of the held points within 4 cm of the fitted model's samples.
    pub explained: f64,
    /// Share of the model's samples with a held point within 4 cm.
    pub support: f64,
    /// Starts whose ICP converged.
    pub fits: usize,
}

/// (session 24) The held stone's points in a scan (any frame): the Euclidean clusters
/// ([`crate::point_clusters`], `p.cell`, ≥ 30 points) with a point within
/// `p.anchor_radius` of `anchor` (the grasp's contact midpoint, where the jaws hold the
/// stone; the jaws' filter may split its points in two); `None` when there is none.
/// Neighbours and ground that do not come that close are cut, so the fit does not depend on
/// the belief to crop the scan.
pub fn held_points(
    scan: &[Point3<f64>],
    anchor: &Point3<f64>,
    p: &HeldFitParams,
) -> Option<Vec<Point3<f64>>> {
    let near = |cl: &Vec<Point3<f64>>| {
        cl.iter()
            .map(|q| (q - anchor).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let out: Vec<Point3<f64>> = crate::point_clusters(scan, p.cell, 30)
        .into_iter()
        .filter(|cl| near(cl) <= p.anchor_radius)
        .flatten()
        .collect();
    (!out.is_empty()).then_some(out)
}

/// (session 24) The held stone's pose from a belief that may be far off (0.1-0.9 m and
/// any turn after a grasp that pushed the stone): ICP of the held points (no crop by the
/// belief: they are the stone's alone, [`held_points`]) onto the model from the belief and
/// from the belief moved so that the model's centroid lies on the points' centroid, each
/// turned about the model's centroid by the 24 rotations of its principal box (48 starts).
/// A fit is kept when its centroid lies within `p.max_move` of the belief's; of those the
/// one with the highest explained + support share (4 cm each way) wins, the lower RMSE on a
/// tie within 0.02. `None` when no fit reaches `p.min_explained` and `p.min_support`.
pub fn held_fit(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    held: &[Point3<f64>],
    belief: &Isometry3<f64>,
    p: &HeldFitParams,
) -> Option<HeldFit> {
    let held: Vec<Point3<f64>> = pcseg::filters::voxel_grid(held, 0.02, 1)
        .map(|(q, _)| q)
        .unwrap_or_else(|_| held.to_vec());
    if held.len() < 30 || samples.len() < 10 {
        return None;
    }
    let n = samples.len() as f64;
    let c = Translation3::from(samples.iter().fold(Vector3::zeros(), |a, q| a + q.coords) / n);
    let centre = |t: &Isometry3<f64>| t * Point3::from(c.vector);
    let hc =
        Point3::from(held.iter().fold(Vector3::zeros(), |a, q| a + q.coords) / held.len() as f64);
    let centred = Translation3::from(hc - centre(belief)) * belief;
    let rotations = mission_sim::field::principal_box_rotations(samples);
    let mut best: Option<HeldFit> = None;
    let mut fits = 0usize;
    for (base, r) in [belief, &centred]
        .into_iter()
        .flat_map(|b| rotations.iter().map(move |r| (b, r)))
    {
        let start = base * c * r * c.inverse();
        let Ok(res) = icp.refine(&held, samples, &start.inverse()) else {
            continue;
        };
        if res.rmse >= 0.05
            || matches!(
                res.status,
                icp_slam::IcpStatus::TooFewCorrespondences { .. }
            )
        {
            continue;
        }
        let t = res.transform.inverse();
        if (centre(&t) - centre(belief)).norm() > p.max_move {
            continue;
        }
        fits += 1;
        let pts: Vec<Point3<f64>> = samples.iter().map(|q| t * q).collect();
        let ev = crate::placement_evidence(&pts, &held, 0.04);
        let explained = ev.inliers as f64 / held.len() as f64;
        let score = explained + ev.support;
        let better = best.as_ref().is_none_or(|b| {
            let sb = b.explained + b.support;
            score > sb + 0.02 || ((score - sb).abs() <= 0.02 && res.rmse < b.rmse)
        });
        if better {
            best = Some(HeldFit {
                t,
                rmse: res.rmse,
                explained,
                support: ev.support,
                fits: 0,
            });
        }
    }
    best.map(|b| HeldFit { fits, ..b })
        .filter(|b| b.explained >= p.min_explained && b.support >= p.min_support)
}

/// (session 17) Looks for a placed stone that the rescan did not show at its believed pose:
/// the points of the wider rescan `wide` above the ground (5 cm over `terrain`) and off the
/// placed neighbours' models (4 cm), clustered (10 cm voxels, ≥ 40 points); ICP of the
/// model onto each of the six largest clusters from its centroid in 24 orientations (the
/// fit may not sink > 10 cm into the terrain map); the fit with the most support that
/// [`crate::PlacementEvidence::confirms`] wins.
#[allow(clippy::too_many_arguments)]
pub fn refind_stone(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    wide: &[Point3<f64>],
    terrain: &ElevationMap,
    models: &[Vec<Point3<f64>>],
    belief: &Isometry3<f64>,
    cp: &ConfirmParams,
    evidence: &mut PlaceEvidence,
) -> Option<Isometry3<f64>> {
    let cand = placed_stone_points(wide, terrain, models, 0.05, 0.04);
    let clusters = crate::point_clusters(&cand, 0.1, 40);
    let n = samples.len().max(1) as f64;
    let c_model = samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut best: Option<(Isometry3<f64>, crate::PlacementEvidence)> = None;
    for cl in clusters.iter().take(6) {
        evidence.clusters += 1;
        let m = cl.len() as f64;
        let c = cl.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / m;
        // the model's centroid on the cluster's, the believed orientation
        let start = Isometry3::from_parts(
            Translation3::from(c - belief.rotation * c_model),
            belief.rotation,
        );
        let Some((t, _)) =
            mission_sim::field::relocalize_multistart(icp, samples, cl, &start, |t| {
                let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
                terrain_penetration(&pts, terrain) < 0.1
            })
        else {
            continue;
        };
        let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
        let ev = crate::placement_evidence(&pts, cl, cp.inlier);
        if best.as_ref().is_none_or(|b| ev.support > b.1.support) {
            best = Some((t, ev));
        }
    }
    evidence.refound = best.map(|b| b.1);
    best.filter(|b| b.1.confirms(cp.min_support)).map(|b| b.0)
}

/// Whether a pick's failure reason (mission-sim's `PickEnd::Failed`) is one of grasp
/// planning or reach, which `Ctx::pick` reports before HEAP moves.
pub(crate) fn pick_failed_at_planning(why: &str) -> bool {
    why.starts_with("no grasp:")
        || why.starts_with("grasp planning error")
        || why.starts_with("none of ")
}

/// Truth diagnostics of one placement, printed with `MISSION_SIM_TRACE` (the robot side
/// never reads them): pose errors as (translation m, rotation deg) of the model frame.
#[derive(Default)]
pub(crate) struct PlaceDiag {
    /// Believed vs true model pose in the TCP frame after the pick (pick-time estimate and
    /// grasp push), before the in-hand refinement.
    in_hand_before: Option<(f64, f64)>,
    /// The same after the in-hand ICP refinement.
    in_hand_after: Option<(f64, f64)>,
    /// (session 18) The in-hand spin fit's support when it ran (`None` inside: no fit).
    spin: Option<Option<f64>>,
    /// (session 18) The parts of the deviation as translations (m, world frame) that sum to
    /// it exactly: plan → believed release (stroke stop), believed → true release (the
    /// in-hand error at the goal), true release → true settled (release motion), true
    /// settled → ICP-refined.
    parts: Option<[Vector3<f64>; 4]>,
    /// True model pose at the moment the jaws open vs the plan.
    release_vs_plan: Option<(f64, f64)>,
    /// Believed model pose at the moment the jaws open vs the plan (stroke stop only).
    believed_release_vs_plan: Option<(f64, f64)>,
    /// Whether the place stroke stopped at contact.
    stroke_early: bool,
    /// How far the stone was lowered after the stroke until it touched (m).
    lowered: Option<f64>,
    /// (session 20) The stroke's shortfall (m) before and after the straight-down retry.
    stroke_retry: Option<(f64, f64)>,
    /// The true stone released exactly at the planned pose in a fresh truth site: how far
    /// it moves while settling.
    truth_at_plan: Option<(f64, f64)>,
    /// The same from its true pose at release.
    truth_at_release: Option<(f64, f64)>,
    /// How far the reconstruction reaches below the true mesh at the planned pose (m; > 0:
    /// the model the planner set down has a bottom the stone does not).
    bottom_bulge: Option<f64>,
    /// The true mesh at its settled true pose: how deep it sinks into the terrain map (m).
    truth_in_terrain_map: Option<f64>,
    /// The reconstruction released at the planned pose on the believed wall in the
    /// planner's physics (1.5 s): how far it moves.
    recon_at_plan: Option<(f64, f64)>,
    /// The gap under the true stone at release: (to the terrain, to another stone), m.
    drop: Option<(f64, f64)>,
    /// True settled model pose vs the plan.
    settled_vs_plan: Option<(f64, f64)>,
    /// True settled model pose vs the true pose at release (the tip).
    settled_vs_release: Option<(f64, f64)>,
    /// ICP-refined vs true settled model pose.
    icp_vs_truth: Option<(f64, f64)>,
}

impl PlaceDiag {
    fn line(&self) -> String {
        let f = |x: Option<(f64, f64)>| {
            x.map_or("-".to_string(), |(t, r)| format!("{t:.3} m {r:.1} deg"))
        };
        let d = self
            .drop
            .map_or("-".to_string(), |(a, b)| format!("{a:.3}/{b:.3} m"));
        format!(
            "in-hand before {} after {}; release vs plan {} (believed {}, stroke early {}, lowered {}, retry {}); gap terrain/stone {d}; settled vs plan {} vs release {}; ICP vs truth {}; probes: truth at plan moves {}, truth at release {}, recon at plan (planner physics) {}; recon below truth at plan {}; true mesh in terrain map {}",
            f(self.in_hand_before),
            f(self.in_hand_after),
            f(self.release_vs_plan),
            f(self.believed_release_vs_plan),
            self.stroke_early,
            self.lowered
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
            self.stroke_retry
                .map_or("-".to_string(), |(a, b)| format!("{a:.3} -> {b:.3} m")),
            f(self.settled_vs_plan),
            f(self.settled_vs_release),
            f(self.icp_vs_truth),
            f(self.truth_at_plan),
            f(self.truth_at_release),
            f(self.recon_at_plan),
            self.bottom_bulge
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
            self.truth_in_terrain_map
                .map_or("-".to_string(), |z| format!("{z:.3} m")),
        )
    }
}

/// The poses a placed stone's reconstruction comes to rest in when released at
/// `t_release` (and tilted ±6° about the world x and y axes, 1 cm higher) on the believed
/// wall (placed stones within 2.5 m and the terrain map) in the planner's physics
/// (`settle_wall`, 1.5 s); near-duplicates (within 3 cm and 5°) dropped. A settle that
/// fails is skipped.
pub(crate) fn rest_start_poses(
    terrain: &ElevationMap,
    placed: &[InventoryStone],
    inv: &InventoryStone,
    t_release: &Isometry3<f64>,
    wcfg: &WallConfig,
) -> Vec<Isometry3<f64>> {
    let near = placed_near(placed, t_release);
    rest_poses(terrain, &near, &inv.wall_stone, t_release, wcfg)
}

/// The placed stones (believed poses) whose centres lie within 2.5 m of `t`'s origin, as
/// the planner's neighbours of a stone released there.
fn placed_near(placed: &[InventoryStone], t: &Isometry3<f64>) -> Vec<PlacedWallStone> {
    let c = t.translation.vector;
    placed
        .iter()
        .filter(|s| (s.t_map_model.translation.vector - c).norm() < 2.5)
        .map(|s| PlacedWallStone {
            stone: s.wall_stone.clone(),
            t_world_stone: s.t_map_model,
        })
        .collect()
}

/// The poses `stone` comes to rest in when released at `t_release` (model frame = the
/// stone's mesh frame), and tilted ±6° about the world x and y axes, 1 cm higher, on
/// `placed` and `terrain` in the planner's physics (`settle_wall`, 1.5 s; every stone
/// dynamic); near-duplicates (within 3 cm and 5°) dropped, failed settles skipped. The
/// starts for [`select_fit`] after a release.
pub fn rest_poses(
    terrain: &ElevationMap,
    near: &[PlacedWallStone],
    stone: &WallStone,
    t_release: &Isometry3<f64>,
    wcfg: &WallConfig,
) -> Vec<Isometry3<f64>> {
    let c = t_release.translation.vector;
    let tilt = 6f64.to_radians();
    let tilts = [
        (Vector3::x_axis(), 0.0),
        (Vector3::x_axis(), tilt),
        (Vector3::x_axis(), -tilt),
        (Vector3::y_axis(), tilt),
        (Vector3::y_axis(), -tilt),
    ];
    let mut out: Vec<Isometry3<f64>> = Vec::new();
    for (axis, a) in tilts {
        let t = Isometry3::from_parts(
            Translation3::from(c + Vector3::z() * 0.01),
            UnitQuaternion::from_axis_angle(&axis, a) * t_release.rotation,
        );
        let mut ab = AsBuilt {
            terrain: terrain.clone(),
            placed: near.to_vec(),
        };
        ab.placed.push(PlacedWallStone {
            stone: stone.clone(),
            t_world_stone: t,
        });
        let Ok(st) = drystone_planner::wall::settle_wall(&ab, wcfg, 1.5) else {
            continue;
        };
        let Some(rest) = st.poses.last() else {
            continue;
        };
        let dup = out.iter().any(|o| {
            let (dt, dr) = pose_err(o, rest);
            dt < 0.03 && dr < 5.0
        });
        if !dup {
            out.push(*rest);
        }
    }
    out
}

/// ICP from each of `starts` (the first is the planned pose). Of the fits whose model
/// sinks < 15 cm into the terrain map (a sanity bound only: on dev seed 5 the fit 1.5 cm /
/// 0.9° from the truth sank 10.7 cm, as the reconstruction reaches below the stone), those
/// whose free-space violation (the fraction of its surface points in space the rays saw
/// free, [`mission_sim::field::free_space_violation`]) is within 0.05 of the smallest are
/// kept, and of them the lowest RMSE wins. (A relative bound: on the dev seeds the fits
/// near the truth violated 0.07–0.13, those tipped 70°–130° off 0.24–0.28.) With `truth`
/// (trace only) every start's fit is printed against the truth. `None` when no start
/// gives a fit.
pub fn select_fit(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    own: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    terrain: &ElevationMap,
    starts: &[Isometry3<f64>],
    truth: Option<&Isometry3<f64>>,
) -> Option<(Isometry3<f64>, f64)> {
    select_fit_by(icp, samples, own, rays, starts, truth, |pts| {
        terrain_penetration(pts, terrain)
    })
}

/// (session 19) [`select_fit`] with the depth a fit sinks into the ground measured by
/// `penetration` (m, of the model's surface samples at the fit) instead of a terrain map.
pub fn select_fit_by(
    icp: &mission_sim::adapters::IcpAlign,
    samples: &[Point3<f64>],
    own: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    starts: &[Isometry3<f64>],
    truth: Option<&Isometry3<f64>>,
    penetration: impl Fn(&[Point3<f64>]) -> f64,
) -> Option<(Isometry3<f64>, f64)> {
    // (pose, rmse, free-space violation)
    let mut fits: Vec<(Isometry3<f64>, f64, f64)> = Vec::new();
    for (k, start) in starts.iter().enumerate() {
        let Some((t, rmse)) = mission_sim::field::relocalize_with(icp, samples, own, start) else {
            if let Some(tt) = truth {
                let (a, b) = pose_err(start, tt);
                eprintln!("[trace] rest-start {k}: start vs truth {a:.3} m {b:.1} deg; no fit");
            }
            continue;
        };
        let pts: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
        let pen = penetration(&pts);
        let (free, n) =
            mission_sim::field::free_space_violation(rays, &pts, 0.5f64.to_radians(), 0.05);
        // too few points tested: no evidence against it
        let free = if n < 20 { 0.0 } else { free };
        if let Some(tt) = truth {
            let (a, b) = pose_err(start, tt);
            let (c, d) = pose_err(&t, tt);
            eprintln!(
                "[trace] rest-start {k}: start vs truth {a:.3} m {b:.1} deg; fit vs truth {c:.3} m {d:.1} deg, rmse {rmse:.4}, terrain {pen:.3} m, free-space {free:.3} of {n}"
            );
        }
        if pen < 0.15 {
            fits.push((t, rmse, free));
        }
    }
    let least = fits.iter().map(|f| f.2).fold(f64::INFINITY, f64::min);
    fits.into_iter()
        .filter(|f| f.2 <= least + 0.05)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(t, rmse, _)| (t, rmse))
}

/// (session 26) Trace only: the probes of [`crate::planprobe`] for one placement at the
/// plan `t_target` (model pose), printed as one `[trace] plan-probes` line: the true
/// mesh's hull in the planner's physics on the believed wall, the reconstruction in the
/// planner's physics among the true stones (on the terrain map), the true mesh's hull in the
/// site among the true stones, the reconstruction (V-HACD and hull) in the site among the
/// true stones, and the reconstruction's shape error against the true mesh.
#[allow(clippy::too_many_arguments)]
fn plan_probes(
    site: &Site,
    id: StoneId,
    true_mesh: &mission_sim::mesh::Mesh,
    m: &Isometry3<f64>,
    inv: &InventoryStone,
    t_target: &Isometry3<f64>,
    placed: &[InventoryStone],
    rest_starts: Option<(&ElevationMap, &WallConfig)>,
) {
    use crate::planprobe::{com_stone, settle_probe, shape_error};
    let f =
        |x: Option<(f64, f64)>| x.map_or("-".to_string(), |(t, r)| format!("{t:.3} m {r:.1} deg"));
    // the true mesh in the model frame
    let mut true_model = true_mesh.clone();
    let mi = m.inverse();
    true_model.map_vertices(|p| mi * p);
    let true_planner = rest_starts.and_then(|(terrain, wcfg)| {
        let sm = drystone_planner::mesh::StoneMesh::new(
            true_model.vertices.clone(),
            true_model.triangles.clone(),
        )
        .ok()?;
        let ws = WallStone::new("truth", &sm, crate::DENSITY).ok()?;
        let near = placed_near(placed, t_target);
        rest_poses(terrain, &near, &ws, t_target, wcfg)
            .first()
            .map(|p| pose_err(p, t_target))
    });
    // the reconstruction in the planner's physics among the TRUE stones (their meshes at
    // their true poses) on the terrain map: the believed wall against the true one
    let recon_true_wall = rest_starts.and_then(|(terrain, wcfg)| {
        let c = t_target.translation.vector;
        let near: Vec<PlacedWallStone> = site
            .stones()
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != id.0)
            .filter_map(|(k, s)| {
                let t = site.stone_pose(StoneId(k)).ok()?;
                if (t.translation.vector - c).norm() >= 2.5 {
                    return None;
                }
                let sm = drystone_planner::mesh::StoneMesh::new(
                    s.mesh.vertices.clone(),
                    s.mesh.triangles.clone(),
                )
                .ok()?;
                Some(PlacedWallStone {
                    stone: WallStone::new(s.name.clone(), &sm, crate::DENSITY).ok()?,
                    t_world_stone: t,
                })
            })
            .collect();
        rest_poses(terrain, &near, &inv.wall_stone, t_target, wcfg)
            .first()
            .map(|p| pose_err(p, t_target))
    });
    let t_stone = t_target * mi;
    let in_site = |mesh: &mission_sim::mesh::Mesh, pose: &Isometry3<f64>, hull: bool| {
        let (s, shift) = com_stone(mesh, crate::DENSITY, hull)?;
        let t = pose * shift.inverse();
        settle_probe(site, id, &s, &t)
    };
    let true_hull_site = in_site(true_mesh, &t_stone, true);
    let recon_site = in_site(&inv.mesh, t_target, false);
    let recon_hull_site = in_site(&inv.mesh, t_target, true);
    let shape = shape_error(
        &true_model,
        &inv.mesh,
        &inv.gripper_boxes_model,
        0.05,
        &t_target.rotation,
        0.10,
        0.02,
    )
    .map_or_else(|e| format!("shape error failed: {e}"), |e| e.line());
    eprintln!(
        "[trace] plan-probes inv{}: true hull in planner physics (believed wall) moves {}; recon in planner physics (true stones, terrain map) {}; true hull in site (true wall) {}; recon V-HACD in site (true wall) {}; recon hull in site (true wall) {}; shape: {}",
        inv.id,
        f(true_planner),
        f(recon_true_wall),
        f(true_hull_site),
        f(recon_site),
        f(recon_hull_site),
        shape
    );
}

/// Truth diagnostic: a fresh site with the same parameters (the true terrain) and the true
/// stones within 2.5 m of `t_world_stone` at their current poses, stone `id` added at
/// `t_world_stone` and settled (the missions' still window); how far it moved.
pub(crate) fn truth_rest_probe(
    site: &Site,
    id: StoneId,
    t_world_stone: &Isometry3<f64>,
) -> Option<(f64, f64)> {
    let (mut probe, k) = truth_probe_site(site, id, t_world_stone, site.params().clone())?;
    probe.settle_still(&StillParams::default());
    probe
        .stone_pose(k)
        .ok()
        .map(|a| pose_err(&a, t_world_stone))
}

/// (session 19) The fresh site of [`truth_rest_probe`] before it is settled: the true
/// terrain, the true stones within 2.5 m of `t_world_stone` at their current poses and
/// stone `id` added at `t_world_stone`, with the physics `params` (the site's, or a
/// variant); with the id it has there.
pub(crate) fn truth_probe_site(
    site: &Site,
    id: StoneId,
    t_world_stone: &Isometry3<f64>,
    params: mission_sim::site::SiteParams,
) -> Option<(Site, StoneId)> {
    let mut probe = Site::new(params).ok()?;
    let c = t_world_stone.translation.vector;
    let as_stone = |s: &mission_sim::site::SiteStone| mission_sim::stones::Stone {
        mesh: s.mesh.clone(),
        mass: s.mass,
        principal_extents: Vector3::zeros(),
    };
    for (k, s) in site.stones().iter().enumerate() {
        if k == id.0 {
            continue;
        }
        let Ok(t) = site.stone_pose(StoneId(k)) else {
            continue;
        };
        if (t.translation.vector - c).norm() < 2.5 {
            probe.add_stone(&s.name, &as_stone(s), &t).ok()?;
        }
    }
    let me = site.stones().get(id.0)?;
    let k = probe
        .add_stone(&me.name, &as_stone(me), t_world_stone)
        .ok()?;
    Some((probe, k))
}

/// (session 19) The settle after a release, window by window: the site's still check
/// ([`Site::settle_still`] with the default [`StillParams`], one window per call, which is
/// the same stepping and the same stop as one call), with how far stone `id` moved from
/// `start` after each window and, per window, the stone that moved most in it (index, m).
pub(crate) fn settle_windows(
    site: &mut Site,
    id: StoneId,
    start: &Isometry3<f64>,
) -> (mission_sim::site::SettleReport, Vec<f64>, Vec<(usize, f64)>) {
    let d = StillParams::default();
    let one = StillParams {
        max_steps: d.window_steps,
        ..d
    };
    let poses = |site: &Site| -> Vec<Option<Vector3<f64>>> {
        (0..site.stones().len())
            .map(|k| {
                site.stone_pose(StoneId(k))
                    .ok()
                    .map(|t| t.translation.vector)
            })
            .collect()
    };
    let mut own = Vec::new();
    let mut most = Vec::new();
    let mut steps = 0;
    let mut sim = 0.0;
    let mut before = poses(site);
    loop {
        let mut r = site.settle_still(&one);
        steps += r.steps;
        sim += r.sim_time_s;
        let now = poses(site);
        if let Ok(t) = site.stone_pose(id) {
            own.push((t.translation.vector - start.translation.vector).norm());
        }
        let m = now
            .iter()
            .zip(&before)
            .enumerate()
            .filter_map(|(k, (a, b))| Some((k, (a.as_ref()? - b.as_ref()?).norm())))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        most.extend(m);
        before = now;
        if r.settled || steps >= d.max_steps || r.steps == 0 {
            r.steps = steps;
            r.sim_time_s = sim;
            return (r, own, most);
        }
    }
}

/// (session 20) What the place stroke does after it stopped (the check of
/// [`InHandParams::stroke_retry`] / [`InHandParams::stroke_abort`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrokeNext {
    /// Open the jaws where the stroke stopped.
    Release,
    /// Back out and stroke again straight down from above the release pose.
    StraightDown,
    /// Do not release here: put the stone back where it was picked.
    PutBack,
}

/// (session 20) The stroke check's decision: the stroke stopped with the believed model pose
/// `short` m from the plan, on its first stroke or (`retried`) the straight-down one.
pub fn stroke_next(p: &InHandParams, short: f64, retried: bool) -> StrokeNext {
    match p.stroke_retry {
        Some(gap) if short > gap => match (retried, p.stroke_abort) {
            (false, _) => StrokeNext::StraightDown,
            (true, true) => StrokeNext::PutBack,
            (true, false) => StrokeNext::Release,
        },
        _ => StrokeNext::Release,
    }
}

/// The until-touch place stroke (the first stroke and `stroke_spin`'s second): from `pre`
/// toward `release` in 5 mm samples until the carried stone first touches, then lowered
/// until it touches, at most 0.3 m; where it stopped and how far it was lowered go to
/// `diag`.
fn stroke_to_touch(
    ctx: &mut Ctx<'_>,
    pre: &Isometry3<f64>,
    release: &Isometry3<f64>,
    diag: &mut PlaceDiag,
) -> Result<(), String> {
    let (_, early) = ctx.move_until_touch(&[*pre, *release], 0.005, 0.005)?;
    diag.stroke_early = early;
    diag.lowered = Some(ctx.lower_until_touch(0.3, 0.005, 0.005)?);
    Ok(())
}

/// (session 23) The place stroke's start and end for the TCP pose `t_place` that puts the
/// held stone at its planned pose: the start 0.5 m back along the approach (the TCP's −x)
/// and 0.3 m up, the release 2 cm above `t_place`.
fn stroke_poses(t_place: &Isometry3<f64>) -> (Isometry3<f64>, Isometry3<f64>) {
    let approach = t_place.rotation * -Vector3::x();
    let pre = Isometry3::from_parts(
        Translation3::from(t_place.translation.vector - approach * 0.5 + Vector3::z() * 0.3),
        t_place.rotation,
    );
    let release = Isometry3::from_parts(
        Translation3::from(t_place.translation.vector + Vector3::z() * 0.02),
        t_place.rotation,
    );
    (pre, release)
}

/// (session 23) [`InHandParams::stroke_spin`]'s decision: a stroke that left the held
/// stone's believed pose more than `gap` (m) from the plan is measured again on a spin scan,
/// unless a spin scan was made already for this placement (`spun`).
pub fn stroke_spin_due(gap: f64, short: f64, spun: bool) -> bool {
    !spun && short > gap
}

/// (session 20) How far (m) the held stone's believed model pose (the TCP's pose now times
/// `t_tcp_model`) is from `t_target`: what is left of the place stroke after it stopped.
pub(crate) fn stroke_shortfall(
    ctx: &mut Ctx<'_>,
    t_tcp_model: &Isometry3<f64>,
    t_target: &Isometry3<f64>,
) -> Result<f64, String> {
    let tcp = ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?;
    Ok(((tcp * t_tcp_model).translation.vector - t_target.translation.vector).norm())
}

/// Translation (m) and rotation (deg) between two poses.
pub(crate) fn pose_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

/// Truth diagnostic: the vertical gap under a stone at its current pose, to the terrain
/// (its exact mesh's vertices over the terrain's heights; negative when it is in the
/// ground) and to the other stones (the smallest downward shift, 5 mm steps up to 0.6 m,
/// at which its collider touches one; 0 when it already does, 0.6 when none is below).
pub(crate) fn release_gap(site: &Site, id: StoneId) -> Result<(f64, f64), mission_sim::SimError> {
    let t = site.stone_pose(id)?;
    let terrain = site.stones().get(id.0).map_or(f64::INFINITY, |s| {
        s.mesh
            .vertices
            .iter()
            .map(|p| t * p)
            .filter_map(|q| site.terrain().height_at(q.x, q.y).map(|h| q.z - h))
            .fold(f64::INFINITY, f64::min)
    });
    let mut stone = 0.6;
    for k in 0..=120 {
        let dz = k as f64 * 0.005;
        if site.stone_penetration_shifted(id, &(-Vector3::z() * dz))? > 0.0 {
            stone = dz;
            break;
        }
    }
    Ok((terrain, stone))
}

/// (session 21) Stones the site saw launched or leaving it ([`Site::stone_events`],
/// simulator truth) since event `from`, noted on the terminal (in trace runs as `[trace]
/// site event …`), naming the stone whose build attempt it was.
pub(crate) fn note_site_events(site: &Site, from: usize, name: &str, progress: &Progress) {
    for line in site_events_since(site, from) {
        let note = format!("site event during the build attempt on {name}: {line}");
        if mission_sim::field::trace_enabled() {
            eprintln!("[trace] {note}");
        } else {
            progress.note(&note);
        }
    }
}

/// (session 21) The site's stone events ([`Site::stone_events`]) from index `from` on, one
/// line each.
pub fn site_events_since(site: &Site, from: usize) -> Vec<String> {
    site.stone_events()
        .iter()
        .skip(from)
        .map(|e| e.describe(site))
        .collect()
}

/// (session 21) The final check's class for placed stones that left the site (simulator
/// truth: centre of mass under the terrain surface or outside its grid,
/// [`Site::stone_left`]): each such record's `reason` names where it is and the site's
/// first event for it (launch / leaving, with the site time and the carried stone then);
/// `report.placed_left_site` counts them; every stone event of the run (any stone) goes to
/// the notes. Status and `stones_placed` are left alone (the placement happened; the
/// stability check sees the stone move). Returns the count.
pub fn left_site_check(site: &Site, report: &mut Report) -> usize {
    let mut count = 0;
    for rec in report.stones.iter_mut().filter(|r| r.status == "placed") {
        let Some(id) = crate::inventory::find_stone(site, &rec.name) else {
            continue;
        };
        let Ok(Some(left)) = site.stone_left(id) else {
            continue;
        };
        count += 1;
        let first = site
            .stone_events()
            .iter()
            .find(|e| e.stone == id)
            .map(|e| format!("; first seen: {}", e.describe(site)))
            .unwrap_or_default();
        let was = rec
            .reason
            .take()
            .map(|r| format!(" (before: {r})"))
            .unwrap_or_default();
        rec.reason = Some(format!(
            "placed, then left the site: {}{first}{was}",
            left.describe()
        ));
    }
    for line in site_events_since(site, 0) {
        report.notes.push(format!("site event: {line}"));
    }
    report.placed_left_site = Some(count);
    count
}
