//! `mission_sim::walk::walk_to` (docs/s54-preset.md, design item 2): HEAP walks along the
//! stock field of `walk::stock_field`, its true base moved with the drift its odometry does
//! not see, and re-localises by a cabin swing scan registered against its map. A blocked
//! walk is refused before the base moves; after a walk a stone is picked at the pose the map
//! holds for it, through the belief (target → `t_map_base` → IK → the true base · FK(q)).

use grasp2jaw::ObjectModel;
use grasp2jaw::RankedGrasp;
use mission_sim::field::{Ctx, PickEnd, Robot, World};
use mission_sim::progress::Progress;
use mission_sim::report::{StageTimer, StoneRecord};
use mission_sim::site::StoneId;
use mission_sim::walk::{Stand, WalkError, WalkReport, WalkTo, stock_field, walk_to};

use nalgebra::Isometry3;

fn show(label: &str, r: &WalkReport) {
    println!(
        "{label}: localisation {:.3} m / {:.2} deg, odometry alone {:.3} m / {:.2} deg; {} scan points; {}",
        r.localisation_error_m,
        r.localisation_error_deg,
        r.odometry_error_m,
        r.odometry_error_deg,
        r.scan_points,
        r.corrections.join("; ")
    );
}

fn assert_localised(r: &WalkReport) {
    assert!(
        r.localisation_error_m <= 0.05 && r.localisation_error_deg <= 1.0,
        "{r:?}"
    );
    assert!(r.odometry_error_m > r.localisation_error_m, "{r:?}");
}

/// Picks boulder `id` of the stock field at its true pose (what the map holds) with the
/// load check expecting `mass_factor` × its true mass; returns how the pick ended, the grasp
/// held and the stone's record.
fn pick_boulder(
    world: &mut World,
    robot: &mut Robot,
    id: StoneId,
    mass_factor: f64,
) -> (PickEnd, Option<RankedGrasp>, StoneRecord) {
    let mut t_pick: Isometry3<f64> = world.site.stone_pose(id).unwrap();
    let stone = &world.site.stones()[id.0];
    let mesh = stone.mesh.clone();
    let mass = stone.mass.mass;
    let mut object = ObjectModel::new(mesh.vertices.clone(), mesh.triangles.clone(), 0.04, 1)
        .expect("object model");
    let progress = Progress::new(1, true);
    let mut rec = StoneRecord::default();
    let mut timer = StageTimer::default();
    let mut ctx = Ctx {
        world,
        robot,
        progress: &progress,
    };
    let (end, grasp) = ctx
        .pick(
            &mut object,
            &mut t_pick,
            &mesh.vertices,
            None,
            mass_factor * mass,
            &mut rec,
            &mut timer,
        )
        .expect("pick");
    (end, grasp, rec)
}

/// 3 m ahead, then 6 m back (driving backwards) from where the robot believes it is; the
/// robot's and the simulator's base poses after the first walk, and both reports.
fn walk_3_then_6(
    world: &mut World,
    robot: &mut Robot,
) -> ((Isometry3<f64>, Isometry3<f64>), WalkReport, WalkReport) {
    let p = WalkTo {
        seed: 1,
        ..WalkTo::default()
    };
    let r3 = walk_to(world, robot, &Stand::new(3.0, 0.0, 0.0), &p).expect("3 m walk");
    let after_3 = (robot.t_map_base(), world.t_world_base());
    let p2 = WalkTo { seed: 2, ..p };
    let r6 = walk_to(world, robot, &Stand::new(-3.0, 0.0, 0.0), &p2).expect("6 m walk");
    (after_3, r3, r6)
}

#[test]
fn walks_of_3_and_6_m_along_the_stock_field_are_relocalised_and_a_stone_is_picked_after() {
    let (mut world, mut robot, ids) = stock_field(1).unwrap();
    let ((belief_3, truth_3), r3, r6) = walk_3_then_6(&mut world, &mut robot);
    show("3 m", &r3);
    assert!((r3.path.length - 3.0).abs() < 1e-6);
    assert_localised(&r3);
    assert_eq!(belief_3, r3.belief);
    assert_eq!(truth_3, r3.truth);
    show("6 m", &r6);
    assert!((r6.path.length - 6.0).abs() < 0.1, "{}", r6.path.length);
    assert_localised(&r6);

    // boulder 0 lies at (-5, 5): 5.4 m from the stand. The map frame is the site's (the
    // belief was the truth at the first stand), so its settled pose is what the map holds.
    let id = ids[0];
    let (end, grasp, rec) = pick_boulder(&mut world, &mut robot, id, 1.0);
    let reason = match &end {
        PickEnd::Failed(r) => r.clone(),
        _ => String::new(),
    };
    assert!(
        matches!(end, PickEnd::Held) && grasp.is_some(),
        "pick after the walks: {reason}"
    );
    assert_eq!(world.carried.map(|c| c.0), Some(id));
    println!(
        "pick after the walks: held boulder 0 in {} attempt(s)",
        rec.grasp_attempts
    );
}

#[test]
fn a_walk_into_the_stone_row_is_refused_before_the_base_moves() {
    let (mut world, mut robot, _) = stock_field(1).unwrap();
    let (truth, belief) = (world.t_world_base(), robot.t_map_base());
    // the stones at y = 5 m: the footprint's grown side reaches 1.8 m from the base
    let err = walk_to(
        &mut world,
        &mut robot,
        &Stand::new(1.0, 4.0, 0.0),
        &WalkTo::default(),
    )
    .expect_err("blocked");
    let WalkError::Blocked(b) = &err else {
        panic!("{err}");
    };
    assert!(b.cell.y > 3.5 && b.at.y < 4.0 + 1e-9, "{err}");
    assert_eq!(world.t_world_base(), truth);
    assert_eq!(robot.t_map_base(), belief);
    // and a carried stone is a parameter error
    world.carried = Some((mission_sim::site::StoneId(0), Isometry3::identity()));
    assert!(matches!(
        walk_to(
            &mut world,
            &mut robot,
            &Stand::new(3.0, 0.0, 0.0),
            &WalkTo::default()
        ),
        Err(WalkError::Param(_))
    ));
}

#[test]
fn a_grasp_whose_load_is_too_low_opens_the_jaws() {
    // session 31: `Ctx::try_grasp` judged "low load" (a stone lighter than the robot expected)
    // and left the stone carried; every later move of the mission dragged it along, or,
    // guarded, stalled. Expecting three times the true mass, every attempt reads a low load:
    // the pick fails, and the stone is not held but lies where it was picked
    // the stand of the test above (its grasp is executable there)
    let (mut world, mut robot, ids) = stock_field(1).unwrap();
    walk_3_then_6(&mut world, &mut robot);
    let id = ids[0];
    let t0: Isometry3<f64> = world.site.stone_pose(id).unwrap();
    let (end, grasp, rec) = pick_boulder(&mut world, &mut robot, id, 3.0);
    let PickEnd::Failed(reason) = &end else {
        panic!("a load a third of the expected one must fail the pick");
    };
    assert!(grasp.is_none());
    // the jaws held the stone and the load check said no (a "slip" in the record; after
    // the drop the re-planned grasps may fail otherwise, which is the final reason)
    assert!(
        rec.grasp_attempts >= 1 && rec.grasp_successes == 0,
        "{reason}"
    );
    assert!(rec.slips >= 1, "{reason}");
    assert!(world.carried.is_none(), "the jaws must be open ({reason})");
    let t1 = world.site.stone_pose(id).unwrap();
    let moved = (t1.translation.vector - t0.translation.vector).norm();
    assert!(
        moved < 0.5,
        "the stone lies {moved:.3} m from where it was picked"
    );
}
