//! (session 24) The grasp check before HEAP moves (`--grasp-check K`): the wall plan's
//! chosen (stone, pose) and then its other feasible candidates, cheapest first, over all
//! stones, are checked with grasp2jaw at pick and place and HEAP's reach filter
//! ([`mission_sim::field::Ctx::grasp_check`], no motion, only what the machine knows: the
//! map, the inventory pose and the reconstructed model); the first that passes is built.
//! When none of at most K checks passes, the plan's choice is kept (the pick then fails as
//! before and the stone gets its later try).

use drystone_planner::wall::{CandidateOutcome, CandidateReport};
use grasp2jaw::Plane;
use mission_sim::field::{Ctx, GraspCheck};
use mission_sim::sensors::crop_sphere;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::InventoryStone;

/// One (stone, pose) the check may take: a candidate of the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckCandidate {
    /// Index of the stone in the plan's stone list (`CandidateReport::stone`).
    pub stone: usize,
    /// Pose of the stone's mesh frame in the wall.
    pub t_world_stone: Isometry3<f64>,
    /// The planner's total cost (the plan's choice has the place of cost −∞).
    pub cost: f64,
    /// Index in the plan's `candidates` (`None`: the plan's own pose of the chosen stone).
    pub report: Option<usize>,
}

/// What [`select_first`] found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Selection {
    /// Rank (in the order given) of the candidate that passed; `None` = none of the checked.
    pub taken: Option<usize>,
    /// Checks made (at most the limit).
    pub checks: usize,
    /// Candidates left out unchecked as twins (same stone, within 5 cm and 10°) of one that
    /// failed.
    pub twins: usize,
    /// Each check's rank and result text ("ok", or why it failed).
    pub results: Vec<(usize, String)>,
}

/// The order the check walks: the plan's chosen stone at the plan's pose first, then every
/// feasible candidate of every stone, cheapest first (candidates at the chosen pose of the
/// chosen stone — within 5 cm and 10° — are left out).
pub fn check_order(
    candidates: &[CandidateReport],
    chosen_stone: usize,
    chosen: &Isometry3<f64>,
) -> Vec<CheckCandidate> {
    let mut rest: Vec<CheckCandidate> = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.outcome == CandidateOutcome::Feasible)
        .filter(|(_, c)| !(c.stone == chosen_stone && twin(&c.t_world_stone, chosen)))
        .map(|(i, c)| CheckCandidate {
            stone: c.stone,
            t_world_stone: c.t_world_stone,
            cost: c.terms.total,
            report: Some(i),
        })
        .collect();
    rest.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut order = vec![CheckCandidate {
        stone: chosen_stone,
        t_world_stone: *chosen,
        cost: f64::NEG_INFINITY,
        report: None,
    }];
    order.extend(rest);
    order
}

/// Two poses within 5 cm and 10° of each other.
fn twin(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    (a.translation.vector - b.translation.vector).norm() <= 0.05
        && a.rotation.angle_to(&b.rotation) <= 10f64.to_radians()
}

/// Walks `order` and checks at most `limit` candidates with `check` (`Ok(())` = passes,
/// `Err(why)` = fails); the first that passes is taken. A candidate that is a twin (same
/// stone, within 5 cm and 10°) of one that failed is skipped without a check.
pub fn select_first<F>(order: &[CheckCandidate], limit: usize, mut check: F) -> Selection
where
    F: FnMut(&CheckCandidate) -> Result<(), String>,
{
    let mut sel = Selection::default();
    let mut failed: Vec<&CheckCandidate> = Vec::new();
    for (rank, c) in order.iter().enumerate() {
        if sel.checks >= limit {
            break;
        }
        if failed
            .iter()
            .any(|f| f.stone == c.stone && twin(&f.t_world_stone, &c.t_world_stone))
        {
            sel.twins += 1;
            continue;
        }
        sel.checks += 1;
        match check(c) {
            Ok(()) => {
                sel.results.push((rank, "ok".into()));
                sel.taken = Some(rank);
                break;
            }
            Err(why) => {
                sel.results.push((rank, why));
                failed.push(c);
            }
        }
    }
    sel
}

/// The place site of a pick: map points, the placed stones' models, the ground plane.
pub type PlaceInputs = (Vec<Point3<f64>>, Vec<Vec<Point3<f64>>>, Plane);

/// The place site `place_stone` (place.rs) gives the pick for a stone placed at
/// `t_target`: the map within 3 m of it, the placed stones' models within 3.5 m, the
/// wall's ground plane z = 0.
pub fn place_inputs(
    map: &[Point3<f64>],
    placed: &[InventoryStone],
    t_target: &Isometry3<f64>,
) -> Result<PlaceInputs, String> {
    let tc = Point3::from(t_target.translation.vector);
    let place_map = crop_sphere(map, &tc, 3.0);
    let models: Vec<Vec<Point3<f64>>> = placed
        .iter()
        .filter(|s| (s.t_map_model.translation.vector - tc.coords).norm() < 3.5)
        .map(|s| s.samples.iter().map(|p| s.t_map_model * p).collect())
        .collect();
    let ground = Plane::new(Vector3::z(), Point3::origin()).map_err(|e| e.to_string())?;
    Ok((place_map, models, ground))
}

/// The grasp check of `stone` placed at `t_target`: what the pick's first attempt would find
/// before HEAP moves. `Ok(())` = a reachable grasp; `Err` = why not, in the pick's words.
pub fn check_stone(
    ctx: &mut Ctx<'_>,
    stone: &InventoryStone,
    placed: &[InventoryStone],
    t_target: &Isometry3<f64>,
) -> Result<(), String> {
    let (place_map, models, ground) = place_inputs(&ctx.robot.map, placed, t_target)?;
    let c: GraspCheck = ctx.grasp_check(
        &stone.object,
        &stone.t_map_model,
        &stone.samples,
        Some((t_target, &place_map, &models, ground)),
    )?;
    if c.passes() {
        Ok(())
    } else {
        Err(c.unreachable_reason(""))
    }
}

/// What [`choose`] decided for one plan.
#[derive(Debug, Clone)]
pub struct Choice {
    /// Index in the inventory of the stone to build.
    pub inventory: usize,
    /// Its index in the plan's stone list.
    pub stone: usize,
    /// Where to build it.
    pub t_target: Isometry3<f64>,
    /// The walk's result (rank 0 = the plan's choice).
    pub selection: Selection,
    /// Candidates in the walk's order.
    pub walked: usize,
}

impl Choice {
    /// Whether a candidate other than the plan's choice was taken.
    pub fn switched(&self) -> bool {
        self.selection.taken.is_some_and(|r| r > 0)
    }

    /// One line for the report's notes.
    pub fn describe(&self, chosen_name: &str, taken_name: &str) -> String {
        self.describe_as(
            "grasp check",
            "has no usable grasp",
            chosen_name,
            taken_name,
        )
    }

    /// [`Choice::describe`] for the tilt filter (`--reach-tilt-filter`).
    pub fn describe_tilt(&self, chosen_name: &str, taken_name: &str) -> String {
        self.describe_as(
            "tilt filter",
            "tilts its vertical too far",
            chosen_name,
            taken_name,
        )
    }

    /// The note with `label` ("grasp check", "tilt filter") at its head and `fails` (what
    /// the plan's choice failed) when another candidate was taken.
    fn describe_as(&self, label: &str, fails: &str, chosen_name: &str, taken_name: &str) -> String {
        let s = &self.selection;
        let head = match s.taken {
            Some(0) => format!("the plan's choice {chosen_name} passed"),
            Some(r) => format!(
                "{chosen_name} at the plan's pose {fails}; candidate rank {r} taken ({taken_name})"
            ),
            None => format!("none passed, the plan's choice {chosen_name} kept"),
        };
        format!(
            "{label}: {head}; {} checks of {} candidates, {} twins skipped",
            s.checks, self.walked, s.twins
        )
    }
}

impl Choice {
    /// The walk's result as a choice: the taken candidate of `order`, or the plan's choice
    /// (`first` in the inventory, `chosen_stone` in the plan, at `chosen`) when none was
    /// taken. `None` when the taken candidate's stone is not in `plan_map`.
    fn from_walk(
        order: &[CheckCandidate],
        selection: Selection,
        plan_map: &[usize],
        first: usize,
        chosen_stone: usize,
        chosen: &Isometry3<f64>,
    ) -> Option<Choice> {
        let (inventory, stone, t_target) = match selection.taken.and_then(|r| order.get(r)) {
            Some(c) => (*plan_map.get(c.stone)?, c.stone, c.t_world_stone),
            None => (first, chosen_stone, *chosen),
        };
        Some(Choice {
            inventory,
            stone,
            t_target,
            selection,
            walked: order.len(),
        })
    }
}

/// The grasp check of a plan (`--grasp-check K`): walks [`check_order`] over the plan's
/// candidates with at most `limit` checks ([`select_first`], [`check_stone`]); `plan_map`
/// maps the plan's stone indices to `inventory` indices. With `max_tilt_deg` (the tilt
/// filter, `--reach-tilt-filter`) a candidate that tilts its stone's vertical further fails
/// its check at once ([`choose_by_tilt`]'s test). `None` when the plan's choice is not in
/// `plan_map`.
#[allow(clippy::too_many_arguments)]
pub fn choose(
    ctx: &mut Ctx<'_>,
    placed: &[InventoryStone],
    inventory: &[InventoryStone],
    plan_map: &[usize],
    candidates: &[CandidateReport],
    chosen_stone: usize,
    chosen: &Isometry3<f64>,
    limit: usize,
    max_tilt_deg: Option<f64>,
) -> Option<Choice> {
    let first = *plan_map.get(chosen_stone)?;
    let order = check_order(candidates, chosen_stone, chosen);
    let trace = mission_sim::field::trace_enabled();
    let selection = select_first(&order, limit, |c| {
        // with the tilt filter on, a candidate beyond its tilt fails without grasp planning
        if let Some(t) = max_tilt_deg {
            tilt_ok(inventory, plan_map, c, t)?;
        }
        let stone = plan_map
            .get(c.stone)
            .and_then(|&i| inventory.get(i))
            .ok_or_else(|| format!("stone {} is not in the inventory", c.stone))?;
        let r = check_stone(ctx, stone, placed, &c.t_world_stone);
        if trace {
            eprintln!(
                "[trace] grasp check: inv{} at ({:.2}, {:.2}, {:.2}) cost {:.3}: {}",
                stone.id,
                c.t_world_stone.translation.vector.x,
                c.t_world_stone.translation.vector.y,
                c.t_world_stone.translation.vector.z,
                c.cost,
                r.as_ref().err().map_or("ok", |e| e.as_str())
            );
        }
        r
    });
    Choice::from_walk(&order, selection, plan_map, first, chosen_stone, chosen)
}

/// (session 26) How far the rotation from `current` to `planned` tilts the stone's
/// vertical, in degrees ([`mission_sim::field::vertical_tilt_deg`]). A grasp tilted a
/// from the vertical at the pick is tilted at least this − a at the place, so above
/// ≈ 80° no grasp is near vertical at both ends (session 20: every "none of N grasps is
/// reachable by HEAP" pick of 12-stone dev s4 / s8 was planned at 80–151°).
pub fn planned_tilt_deg(current: &UnitQuaternion<f64>, planned: &Isometry3<f64>) -> f64 {
    mission_sim::field::vertical_tilt_deg(current, &planned.rotation)
}

/// The tilt filter of a plan (`--reach-tilt-filter DEG`): walks [`check_order`] over the
/// plan's candidates (the plan's choice first, then every feasible candidate of every
/// stone, cheapest first) and takes the first whose rotation from its stone's believed
/// inventory orientation tilts the vertical by at most `max_tilt_deg`
/// ([`planned_tilt_deg`]); no grasp planning, no motion. When none does, the plan's choice
/// is kept. `None` when the plan's choice is not in `plan_map`.
pub fn choose_by_tilt(
    inventory: &[InventoryStone],
    plan_map: &[usize],
    candidates: &[CandidateReport],
    chosen_stone: usize,
    chosen: &Isometry3<f64>,
    max_tilt_deg: f64,
) -> Option<Choice> {
    let first = *plan_map.get(chosen_stone)?;
    let order = check_order(candidates, chosen_stone, chosen);
    let selection = select_by_tilt(&order, inventory, plan_map, max_tilt_deg);
    Choice::from_walk(&order, selection, plan_map, first, chosen_stone, chosen)
}

/// [`select_first`] over all of `order` with the tilt test of [`choose_by_tilt`]: the first
/// candidate whose pose tilts its stone's vertical (from `inventory[plan_map[stone]]`'s
/// believed orientation) by at most `max_tilt_deg`.
pub fn select_by_tilt(
    order: &[CheckCandidate],
    inventory: &[InventoryStone],
    plan_map: &[usize],
    max_tilt_deg: f64,
) -> Selection {
    select_first(order, order.len(), |c| {
        tilt_ok(inventory, plan_map, c, max_tilt_deg)
    })
}

/// `Ok(())` when candidate `c`'s pose tilts its stone's vertical (from the believed
/// inventory orientation) by at most `max_tilt_deg`; `Err` says by how much it does.
fn tilt_ok(
    inventory: &[InventoryStone],
    plan_map: &[usize],
    c: &CheckCandidate,
    max_tilt_deg: f64,
) -> Result<(), String> {
    let stone = plan_map
        .get(c.stone)
        .and_then(|&i| inventory.get(i))
        .ok_or_else(|| format!("stone {} is not in the inventory", c.stone))?;
    let tilt = planned_tilt_deg(&stone.t_map_model.rotation, &c.t_world_stone);
    if tilt <= max_tilt_deg {
        Ok(())
    } else {
        Err(format!(
            "inv{} tilts its vertical {tilt:.0} deg (> {max_tilt_deg:.0})",
            stone.id
        ))
    }
}
