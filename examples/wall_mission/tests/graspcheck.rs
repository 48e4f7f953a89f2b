//! (session 24) The grasp check before HEAP moves (`--grasp-check K`, `graspcheck`): the
//! walk over the plan's candidates, and the check's agreement with `Ctx::pick`'s own grasp
//! planning and reach filter.

use mission_sim::field::Ctx;
use mission_sim::progress::Progress;
use mission_sim::report::{StageTimer, StoneRecord};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use wall_mission::WallMissionConfig;
use wall_mission::graspcheck::{CheckCandidate, check_stone, place_inputs, select_first};
use wall_mission::harness::{LoneStone, lone_known_stone};

fn cand(stone: usize, x: f64, yaw_deg: f64, cost: f64) -> CheckCandidate {
    CheckCandidate {
        stone,
        t_world_stone: Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.5),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        ),
        cost,
        report: None,
    }
}

/// The walk takes the first candidate that passes, skips twins of failed ones without a
/// check, and stops at the limit.
#[test]
fn the_first_passing_candidate_is_taken_within_the_limit() {
    let order = vec![
        cand(0, 0.0, 0.0, f64::NEG_INFINITY),
        // the chosen pose again (2 cm, 4°): a twin, skipped
        cand(0, 0.02, 4.0, 1.0),
        cand(1, 1.0, 0.0, 1.1),
        // the same place as the chosen, another stone: checked
        cand(2, 0.0, 0.0, 1.2),
        cand(3, 2.0, 0.0, 1.3),
        cand(4, 3.0, 0.0, 1.4),
    ];
    // stones 3 and 4 pass
    let pass = |c: &CheckCandidate| {
        if c.stone >= 3 {
            Ok(())
        } else {
            Err(format!("stone {} fails", c.stone))
        }
    };
    let mut seen = Vec::new();
    let s = select_first(&order, 8, |c| {
        seen.push(c.stone);
        pass(c)
    });
    assert_eq!(s.taken, Some(4));
    assert_eq!(seen, vec![0, 1, 2, 3]);
    assert_eq!(s.checks, 4);
    assert_eq!(s.twins, 1);
    assert_eq!(s.results.len(), 4);
    assert_eq!(s.results[3], (4, "ok".to_string()));
    assert_eq!(s.results[0].1, "stone 0 fails");
    // the limit: three checks, none passes, nothing taken
    let s = select_first(&order, 3, pass);
    assert_eq!(s.taken, None);
    assert_eq!(s.checks, 3);
    // the plan's choice passes: rank 0, one check
    let s = select_first(&order, 8, |_| Ok(()));
    assert_eq!((s.taken, s.checks), (Some(0), 1));
    // limit 0 checks nothing
    assert_eq!(select_first(&order, 0, |_| Ok(())).taken, None);
}

/// `Ctx::grasp_check` (through `check_stone`) finds what `Ctx::pick`'s first attempt finds
/// on the same inputs: for a place out of HEAP's reach no usable grasp, and the pick fails
/// with the same reason before any grasp attempt; for a place next to where the stone lies
/// a reachable grasp, and the pick makes a grasp attempt.
#[test]
fn the_check_agrees_with_the_picks_reach_filter() {
    let cfg = WallMissionConfig::default();
    let seed = 6;
    let LoneStone {
        mut world,
        mut robot,
        t0,
        inv,
        ..
    } = lone_known_stone(&cfg, seed).expect("set-up");
    let progress = Progress::new(1, true);
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let pick = |ctx: &mut Ctx<'_>, t_target: &Isometry3<f64>| {
        let (place_map, models, ground) =
            place_inputs(&ctx.robot.map, &[], t_target).expect("place inputs");
        let mut rec = StoneRecord::default();
        let mut timer = StageTimer::default();
        let mut object = inv.object.clone();
        let mut t_pick = inv.t_map_model;
        let (end, grasp) = ctx
            .pick(
                &mut object,
                &mut t_pick,
                &inv.samples,
                Some((t_target, &place_map, &models, ground)),
                inv.mass,
                &mut rec,
                &mut timer,
            )
            .expect("pick");
        let reason = match end {
            mission_sim::field::PickEnd::Failed(r) => Some(r),
            mission_sim::field::PickEnd::Held => None,
        };
        (reason, grasp.is_some(), rec.grasp_attempts)
    };
    // 14 m from the machine: out of reach
    let far = Isometry3::from_parts(Translation3::new(14.0, 0.0, 0.5), t0.rotation);
    let checked = check_stone(&mut ctx, &inv, &[], &far);
    let Err(why) = checked else {
        panic!("a place 14 m away passed the check");
    };
    let (reason, held, attempts) = pick(&mut ctx, &far);
    let reason = reason.expect("the pick fails");
    assert!(!held);
    assert_eq!(attempts, 0, "{reason}");
    // the same counts; the pick adds the stone's radius before the closing parenthesis
    assert!(
        reason.starts_with(why.trim_end_matches(')')),
        "check: {why}\npick: {reason}"
    );
    // 15 % closer to the machine than where it lies, as it lies: within reach
    let near = Isometry3::from_parts(
        Translation3::new(
            t0.translation.x * 0.85,
            t0.translation.y * 0.85,
            t0.translation.z,
        ),
        t0.rotation,
    );
    let checked = check_stone(&mut ctx, &inv, &[], &near);
    assert!(checked.is_ok(), "{checked:?}");
    let (reason, _, attempts) = pick(&mut ctx, &near);
    assert!(attempts >= 1, "{reason:?}");
}
