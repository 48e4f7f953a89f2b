//! Carrying a held stone without sweeping it through the others, and a physics guard.
//!
//! A carried stone is a kinematic body ([`crate::field::World::execute`]): it follows the
//! TCP exactly and pushes whatever it meets with unlimited force. A carry path that sweeps
//! it through a placed stone therefore does not stop the arm, as a real collision would; it
//! drives the other stone deep into the solver's penetration recovery, which can launch it
//! (relocate, session 11, seed 1: a stone at 48 m/s).
//!
//! Two parts, one per side:
//! - robot side, [`sweep_hit`] and [`transfer_clear`]: before a carry is executed, the held
//!   object's model (its inventory cloud in the TCP frame, what the robot believes it
//!   holds) is swept along the planned TCP samples against the mapped obstacles (the other
//!   objects' clouds). A path that comes closer than a clearance is not executed: the
//!   transfer is re-planned at the next transport height, and if none is clear the carry
//!   fails with a reason;
//! - simulator side, [`fastest_stone`], [`check_speeds`] and [`execute_guarded`]: a stone
//!   faster than a limit is a simulation fault, returned as an error naming the stone,
//!   never carried on silently.

use icp_slam::PointTree;
use nalgebra::{Isometry3, Point3};

use crate::error::{MoveError, SimError};
use crate::field::Ctx;
use crate::field::World;
use crate::heap_motion::{Motion, MotionParams, linear_polyline};
use crate::site::{Site, StoneId};

/// Limits of the carry check and the physics guard.
#[derive(Debug, Clone, PartialEq)]
pub struct CarryCheck {
    /// Smallest allowed distance between the held object's model points and an obstacle
    /// point during a transfer, m. `0` (or less) turns the sweep test off for the transfer
    /// and the stroke; the physics guard stays.
    pub clearance: f64,
    /// Smallest allowed distance during the final straight place stroke, m (the stone is
    /// set down next to others there, so less than `clearance`).
    pub stroke_clearance: f64,
    /// At most this many model points of the held object are swept (evenly subsampled).
    pub max_model_points: usize,
    /// A stone faster than this is a simulation fault, m/s.
    pub max_stone_speed: f64,
    /// Overlap of the carried stone with another stone at which the arm stops, m (its force
    /// limit; [`execute_guarded`]).
    pub contact_depth: f64,
}

impl Default for CarryCheck {
    fn default() -> Self {
        CarryCheck {
            clearance: 0.15,
            stroke_clearance: 0.03,
            max_model_points: 400,
            max_stone_speed: 10.0,
            contact_depth: 0.02,
        }
    }
}

/// The fastest stone body of the site other than `except` (the carried stone: a kinematic
/// body following the TCP samples moves up to a few decimetres per step) and its linear
/// speed, m/s. Stones that have left the site ([`Site::stone_left`]: fallen through or off
/// the terrain, in free fall ever since) are not counted: that fault happened earlier and
/// is the site's record ([`Site::stone_events`]); counting it would fail every later motion
/// (session 21: one stock stone under the terrain failed 15 picks of a 40-stone wall).
pub fn fastest_stone(site: &Site, except: Option<StoneId>) -> Option<(StoneId, f64)> {
    (0..site.stones().len())
        .filter(|&k| except != Some(StoneId(k)))
        .filter(|&k| !matches!(site.stone_left(StoneId(k)), Ok(Some(_))))
        .filter_map(|k| {
            let (v, _) = site.stone_velocity(StoneId(k)).ok()?;
            Some((StoneId(k), v.norm()))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Simulation-fault guard: `Err` if a stone other than `except` (the carried one) moves
/// faster than `max_speed` (m/s).
///
/// # Errors
/// [`SimError::Stage`] with stage `"physics"`, naming the stone, its speed and position.
pub fn check_speeds(site: &Site, except: Option<StoneId>, max_speed: f64) -> Result<(), SimError> {
    match fastest_stone(site, except) {
        Some((id, v)) if v > max_speed || !v.is_finite() => {
            let at = site
                .stone_pose(id)
                .map(|t| t.translation.vector)
                .unwrap_or_default();
            let name = site
                .stones()
                .get(id.0)
                .map(|s| s.name.clone())
                .unwrap_or_default();
            Err(SimError::Stage {
                stage: "physics",
                reason: format!(
                    "simulation fault: stone {} ({name}) at {v:.1} m/s (limit {max_speed:.1}), at x {:.2} y {:.2} z {:.2}",
                    id.0, at.x, at.y, at.z
                ),
            })
        }
        _ => Ok(()),
    }
}

/// How a guarded motion ended.
#[derive(Debug, Clone, PartialEq)]
pub struct GuardedRun {
    /// TCP samples executed.
    pub executed: usize,
    /// Samples in the motion.
    pub samples: usize,
    /// Why the arm stopped before the end (the carried stone met another stone), if so.
    pub stalled: Option<String>,
}

/// [`World::execute`] with the arm's force limit and the physics guard. Before each sample
/// the carried stone's next pose is checked against the other stones (simulator truth, the
/// way HEAP feels a contact as a load change in its cylinders, §4.5.3): if it would press
/// deeper than `check.contact_depth` into one, and deeper than at the sample before, the
/// arm stops there — a kinematic body cannot push with unlimited force. After every
/// physics step a stone other than the carried one faster than `check.max_stone_speed` is
/// a simulation fault. Only the translation to the next sample is checked (the per-sample
/// rotation of a planned path is small).
///
/// # Errors
/// A bad pose from the site, or the fault ([`check_speeds`]).
pub fn execute_guarded(
    world: &mut World,
    motion: &Motion,
    check: &CarryCheck,
) -> Result<GuardedRun, SimError> {
    let err = |x: SimError| SimError::Stage {
        stage: "execute",
        reason: x.to_string(),
    };
    let trace = crate::field::trace_enabled();
    let mut run = GuardedRun {
        executed: 0,
        samples: motion.tcp.len(),
        stalled: None,
    };
    let mut prev_depth = f64::INFINITY;
    // diagnostics (MISSION_SIM_TRACE, simulator truth): deepest overlap of the carried
    // stone with another stone over the motion, and where
    let mut deepest = (0.0f64, 0usize);
    for k in 0..motion.tcp.len() {
        // the true base · FK(q) (the planned pose while the belief is the truth)
        let t = &world.motion_tcp(motion, k).map_err(err)?;
        if let Some((id, t_tcp_stone)) = world.carried {
            let now = world.site.stone_pose(id)?;
            let next = t * t_tcp_stone;
            let shift = next.translation.vector - now.translation.vector;
            let depth = world.site.stone_penetration_shifted(id, &shift)?;
            if depth > check.contact_depth && depth > prev_depth {
                run.stalled = Some(format!(
                    "the carried stone met another stone at sample {k} of {} ({depth:.3} m overlap ahead)",
                    motion.tcp.len()
                ));
                break;
            }
            prev_depth = depth;
        }
        world
            .gripper_body
            .set_pose(&mut world.site, t)
            .map_err(err)?;
        run.executed = k + 1;
        if let Some((id, t_tcp_stone)) = world.carried {
            world
                .site
                .move_carried_stone(id, &(t * t_tcp_stone))
                .map_err(err)?;
            world.site.step();
            if trace {
                let d = world
                    .site
                    .stone_penetration_shifted(id, &nalgebra::Vector3::zeros())?;
                if d > deepest.0 {
                    deepest = (d, k);
                }
            }
            if let Err(e) = check_speeds(&world.site, Some(id), check.max_stone_speed) {
                if trace {
                    eprintln!(
                        "[trace] carry: fault at sample {k} of {}; deepest overlap of the carried stone {:.3} m at sample {}",
                        motion.tcp.len(),
                        deepest.0,
                        deepest.1
                    );
                }
                return Err(e);
            }
        }
    }
    if trace && world.carried.is_some() {
        eprintln!(
            "[trace] carry: {} of {} samples, deepest overlap of the carried stone {:.3} m at sample {}{}",
            run.executed,
            motion.tcp.len(),
            deepest.0,
            deepest.1,
            run.stalled
                .as_ref()
                .map(|s| format!("; stopped: {s}"))
                .unwrap_or_default()
        );
    }
    world.site.refresh_queries();
    Ok(run)
}

/// Evenly subsampled `points`, at most `n` of them.
fn subsample(points: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    let step = points.len().div_ceil(n.max(1)).max(1);
    points.iter().step_by(step).copied().collect()
}

/// The first TCP sample at which the held model (`held_tcp`, points in the TCP frame) comes
/// closer than `clearance` to an obstacle point, with that distance (m). `None`: clear.
pub fn sweep_hit(
    tcp: &[Isometry3<f64>],
    held_tcp: &[Point3<f64>],
    obstacles: &PointTree,
    clearance: f64,
) -> Option<(usize, f64)> {
    if clearance <= 0.0 {
        return None;
    }
    let c2 = clearance * clearance;
    for (k, t) in tcp.iter().enumerate() {
        let mut nearest = f64::INFINITY;
        for p in held_tcp {
            let d2 = obstacles.nearest(&(t * p)).1;
            nearest = nearest.min(d2);
        }
        if nearest < c2 {
            return Some((k, nearest.sqrt()));
        }
    }
    None
}

/// What the robot knows about a carry: the held object's model in the TCP frame and the
/// mapped obstacles (world frame) it must keep clear of.
pub struct CarryScene<'a> {
    /// Held object's model points, TCP frame (e.g. its inventory cloud seen from the grasp).
    pub held_tcp: &'a [Point3<f64>],
    /// Obstacle points, world frame (e.g. the other objects' clouds). Empty: nothing to avoid.
    /// Points within the clearance of the held model at the carry's start are left out.
    pub obstacles: &'a [Point3<f64>],
}

/// A transfer of the held stone from the current TCP to `goal` (lift, swing at a transport
/// height, descend; heights tried from 4.2 m down to 2.2 m as [`Ctx::transfer`]) whose
/// every sample keeps the held model `check.clearance` away from the obstacles, then the
/// straight stroke `stroke` (if not empty, starting at `goal`) checked with
/// `check.stroke_clearance`. Executed with the arm's force limit and the physics guard
/// ([`execute_guarded`]). Returns the TCP pose reached: the stroke's end, or where the
/// stroke stopped because the held stone met another.
///
/// # Errors
/// `Err(reason)` if no transport height gives a reachable and clear path, the stroke is not
/// reachable or not clear (nothing moved then), or the physics guard fired.
pub fn transfer_clear(
    ctx: &mut Ctx<'_>,
    goal: &Isometry3<f64>,
    stroke: &[Isometry3<f64>],
    scene: &CarryScene<'_>,
    check: &CarryCheck,
) -> Result<Isometry3<f64>, MoveError> {
    let held = subsample(scene.held_tcp, check.max_model_points);
    let cur = ctx.robot.rig.tcp_pose()?;
    // obstacle points already within the clearance of the held model where the carry
    // starts are not what the carry would run into (a neighbour the stone was lifted from
    // beside, or a stale map point): only the rest is checked
    let obstacles: Vec<Point3<f64>> = match PointTree::new(&held) {
        Ok(t) if check.clearance > 0.0 => {
            let t_tcp_world = cur.inverse();
            scene
                .obstacles
                .iter()
                .filter(|p| t.nearest(&(t_tcp_world * *p)).1.sqrt() >= check.clearance)
                .copied()
                .collect()
        }
        _ => Vec::new(),
    };
    let tree = if obstacles.is_empty() || held.is_empty() || check.clearance <= 0.0 {
        None
    } else {
        PointTree::new(&obstacles).ok()
    };
    let mut last = MoveError::Other("no transport height tried".into());
    let mut chosen: Option<Motion> = None;
    for h in [4.2, 3.7, 3.2, 2.7, 2.2] {
        let mp = MotionParams {
            transport_height: h,
            ..ctx.robot.motion.clone()
        };
        let motion = match ctx.robot.rig.plan(
            &ctx.robot.rig.transfer_waypoints(&cur, goal, &mp),
            &ctx.robot.motion,
        ) {
            Ok(m) => m,
            Err(f) => {
                last = MoveError::Unreachable(format!(
                    "sample {} at transport {h:.1} m: {}",
                    f.sample, f.reason
                ));
                continue;
            }
        };
        if let Some(tree) = &tree
            && let Some((k, d)) = sweep_hit(&motion.tcp, &held, tree, check.clearance)
        {
            let p = motion.tcp[k].translation.vector;
            last = MoveError::Other(format!(
                "carry: the held stone would pass {d:.2} m from a mapped stone at sample {k} of {} (TCP at {:.2} {:.2} {:.2}, transport {h:.1} m)",
                motion.tcp.len(),
                p.x,
                p.y,
                p.z
            ));
            continue;
        }
        chosen = Some(motion);
        break;
    }
    let Some(motion) = chosen else {
        return Err(last);
    };
    // the stroke is checked from the transfer's end joints before anything moves
    let q_start = ctx.robot.rig.q.clone();
    ctx.robot.rig.commit(&motion);
    let stroke_motion = if stroke.is_empty() {
        None
    } else {
        let path = linear_polyline(stroke, ctx.robot.motion.samples_per_m);
        match ctx.robot.rig.check(path, &ctx.robot.motion) {
            Ok(m) => Some(m),
            Err(f) => {
                ctx.robot.rig.q = q_start;
                return Err(MoveError::Unreachable(format!(
                    "stroke sample {}: {}",
                    f.sample, f.reason
                )));
            }
        }
    };
    if let (Some(tree), Some(m)) = (&tree, &stroke_motion)
        && let Some((k, d)) = sweep_hit(&m.tcp, &held, tree, check.stroke_clearance)
    {
        ctx.robot.rig.q = q_start;
        return Err(MoveError::Other(format!(
            "carry: the place stroke would bring the held stone {d:.2} m from a mapped stone at sample {k} of {}",
            m.tcp.len()
        )));
    }
    ctx.robot.rig.q = q_start;
    let run = execute_guarded(ctx.world, &motion, check)?;
    commit_executed(ctx, &motion, run.executed);
    if let Some(why) = run.stalled {
        return Err(MoveError::CarryStopped(why));
    }
    let mut reached = motion.tcp.last().copied().unwrap_or(cur);
    if let Some(m) = stroke_motion {
        // the stroke ends where the stone meets the ground or a neighbour: stopping early
        // there is the place, not a failure
        let run = execute_guarded(ctx.world, &m, check)?;
        commit_executed(ctx, &m, run.executed);
        if let Some(t) = run.executed.checked_sub(1).and_then(|k| m.tcp.get(k)) {
            reached = *t;
        }
    }
    Ok(reached)
}

/// A straight-line move of the arm through `waypoints` (IK-checked whole before anything
/// moves, as [`Ctx::plan_and_move`] with `linear`), executed with the arm's force limit and
/// the physics guard ([`execute_guarded`]); the joints of the last executed sample are
/// adopted. Used for the pick's lift, which carries the stone as a transfer does.
///
/// # Errors
/// `Err(reason)` for an IK or reach failure on the path (nothing moved then), the physics
/// guard's fault, or a stall: the carried stone met another stone and the arm stopped
/// (the joints reached are kept).
pub fn move_guarded(
    ctx: &mut Ctx<'_>,
    waypoints: &[Isometry3<f64>],
    check: &CarryCheck,
) -> Result<GuardedRun, MoveError> {
    let path = linear_polyline(waypoints, ctx.robot.motion.samples_per_m);
    let motion = ctx
        .robot
        .rig
        .check(path, &ctx.robot.motion)
        .map_err(|f| MoveError::Unreachable(f.to_string()))?;
    run_guarded(ctx, &motion, check)
}

/// Executes a checked `motion` with [`execute_guarded`] and adopts the joints of the last
/// sample executed; a stall is a [`MoveError::CarryStopped`] (the joints reached are kept).
/// Shared by [`move_guarded`] and [`Ctx::plan_and_move`] while carrying.
///
/// # Errors
/// The physics guard's fault, a bad pose, or the stall.
pub(crate) fn run_guarded(
    ctx: &mut Ctx<'_>,
    motion: &Motion,
    check: &CarryCheck,
) -> Result<GuardedRun, MoveError> {
    let run = execute_guarded(ctx.world, motion, check)?;
    commit_executed(ctx, motion, run.executed);
    match &run.stalled {
        Some(why) => Err(MoveError::CarryStopped(why.clone())),
        None => Ok(run),
    }
}

/// Adopts the joints of the last executed sample of `motion`.
fn commit_executed(ctx: &mut Ctx<'_>, motion: &Motion, executed: usize) {
    if let Some(q) = executed.checked_sub(1).and_then(|k| motion.q.get(k)) {
        ctx.robot.rig.q = q.clone();
    }
}
