//! Session 28, a placed stone whose ICP refinement failed (hand-made geometry, no site):
//! the bumped block was planned at the goal but lies 0.98 m away turned 61° (full dev seed
//! 15 of session 27: s20's belief stayed 0.47 m from where it lay). ICP from the plan
//! finds no fit; sessions 1–27 then kept the planned pose as the stone's belief. With
//! `--failed-refine multistart|drop` the rescan is fitted again from many starts and the
//! belief is where the stone lies; with nothing to fit, `drop` leaves no belief and the
//! ground re-measured from the rescan shows the stone.

mod support;

use drystone_planner::wall::ElevationMap;
use mission_sim::adapters::IcpAlign;
use mission_sim::field::relocalize_with;
use nalgebra::{Isometry3, Point3};
use wall_mission::{
    FailedRefine, RefineOutcome, WallMissionConfig, explained_fraction, placed_stone_points,
    refine_outcome, refit_placed, remeasure_terrain_keeping, terrain_penetration,
};

use support::{H, at, ground};

/// What a LiDAR above sees of the bumped block at `t`: every surface point whose outward
/// side faces up or sideways (none of the bottom).
fn seen(t: &Isometry3<f64>, step: f64) -> Vec<Point3<f64>> {
    support::bumped_block(step)
        .into_iter()
        .filter(|p| p.z > -H[2] + 1e-9)
        .map(|p| t * p)
        .collect()
}

fn err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

#[test]
fn a_stone_whose_refinement_fails_is_not_believed_at_its_plan() {
    let samples = support::bumped_block(0.04);
    let icp = IcpAlign::default();
    let terrain = ElevationMap::flat(-4.0, -4.0, 4.0, 4.0, 0.1, 0.0).expect("flat map");
    let plan = at(0.0, 0.0, H[2], 0.0);
    // where it lies: 0.98 m off the plan, turned 61° about the vertical (session 29: at
    // 0.47 m, as s20 lay, the ICP from the plan does not fail here but takes a partial
    // overlap for a fit, 0.25 m / 58° from the truth at RMSE 0.026 m)
    let truth = at(0.9, -0.4, H[2], 61f64.to_radians());
    let goal = Point3::from(plan.translation.vector);
    let mut scan = ground(&goal, 1.6, 0.05, &[truth]);
    scan.extend(seen(&truth, 0.03));
    let own = placed_stone_points(&scan, &terrain, &[], 0.05, 0.04);
    assert!(own.len() > 100, "own points {}", own.len());

    // the refinement from the plan fails: sessions 1-27 kept the plan as the belief
    assert!(relocalize_with(&icp, &samples, &own, &plan).is_none());
    assert_eq!(
        refine_outcome(FailedRefine::Keep, None, || panic!("keep runs no refit")),
        RefineOutcome::PlanKept
    );

    // the multi-start refit finds it where it lies
    let refit = refit_placed(&icp, &samples, &own, &[], &plan, |pts| {
        terrain_penetration(pts, &terrain)
    });
    let (t, _) = refit.expect("the refit fits");
    let (dt, dr) = err(&t, &truth);
    assert!(
        dt < 0.03 && dr < 3.0,
        "refit {dt:.3} m {dr:.1} deg from the truth"
    );
    for mode in [FailedRefine::Multistart, FailedRefine::Drop] {
        match refine_outcome(mode, None, || refit.map(|r| r.0)) {
            RefineOutcome::Refitted(b) => {
                let (dp, _) = err(&b, &plan);
                assert!(dp > 0.4, "{mode}: believed {dp:.3} m from the plan");
            }
            other => panic!("{mode}: {other:?}"),
        }
    }
    // a refinement that fitted is taken as it is
    assert_eq!(
        refine_outcome(FailedRefine::Drop, Some(truth), || panic!("no refit")),
        RefineOutcome::Refined(truth)
    );
}

#[test]
fn with_nothing_to_fit_drop_leaves_no_belief_and_the_stone_becomes_ground() {
    let samples = support::bumped_block(0.04);
    let icp = IcpAlign::default();
    let terrain = ElevationMap::flat(-4.0, -4.0, 4.0, 4.0, 0.1, 0.0).expect("flat map");
    let plan = at(0.0, 0.0, H[2], 0.0);
    // a placed neighbour, believed where it is
    let neighbour = at(-1.0, 0.0, H[2], 0.0);
    let neighbour_model: Vec<Point3<f64>> = support::bumped_block(0.04)
        .into_iter()
        .map(|p| neighbour * p)
        .collect();
    // the stone lies off the goal; the rescan shows only 20 points of its side
    let truth = at(0.5, 0.9, H[2], 0.4);
    let goal = Point3::from(plan.translation.vector);
    let mut scan = ground(&goal, 1.6, 0.05, &[truth, neighbour]);
    scan.extend(seen(&neighbour, 0.03));
    let side: Vec<Point3<f64>> = seen(&truth, 0.03)
        .into_iter()
        .filter(|p| p.z < 2.0 * H[2] - 0.01)
        .take(20)
        .collect();
    let mut own = placed_stone_points(
        &scan,
        &terrain,
        std::slice::from_ref(&neighbour_model),
        0.05,
        0.04,
    );
    assert!(
        own.is_empty(),
        "{} points off the ground and the neighbour",
        own.len()
    );
    own.extend(side);
    let refit = refit_placed(&icp, &samples, &own, &[], &plan, |pts| {
        terrain_penetration(pts, &terrain)
    });
    assert!(refit.is_none(), "{refit:?}");
    assert_eq!(
        refine_outcome(FailedRefine::Drop, None, || refit.map(|r| r.0)),
        RefineOutcome::NoBelief
    );
    assert_eq!(
        refine_outcome(FailedRefine::Multistart, None, || refit.map(|r| r.0)),
        RefineOutcome::PlanKept
    );

    // out of the as-built state, its region is measured ground: the ground re-measured
    // from a rescan that shows it rises to its top, the believed neighbour's footprint
    // stays as it was
    let mut rescan = scan.clone();
    rescan.extend(seen(&truth, 0.03));
    let mut map = terrain.clone();
    let changed = remeasure_terrain_keeping(
        &mut map,
        &rescan,
        std::slice::from_ref(&neighbour_model),
        &goal,
        1.6,
        0.06,
        true,
    );
    assert!(changed > 0);
    let top = map.height_at(truth.translation.x, truth.translation.y);
    assert!(
        (top - 2.0 * H[2]).abs() < 0.05,
        "ground at the stone {top:.3} m"
    );
    assert!(
        map.height_at(neighbour.translation.x, neighbour.translation.y)
            .abs()
            < 1e-9,
        "under the believed neighbour"
    );
}

/// Session 29: 0.47 m / 61° off the plan (s20's belief in session 27) ICP from the plan
/// does not fail but takes a partial overlap for a fit; the fit explains little of the
/// stone's own points, a fit of the whole stone explains them all
/// (`--refine-explained`).
#[test]
fn a_partial_overlap_taken_for_a_fit_explains_little_of_the_stone() {
    let samples = support::bumped_block(0.04);
    let icp = IcpAlign::default();
    let terrain = ElevationMap::flat(-4.0, -4.0, 4.0, 4.0, 0.1, 0.0).expect("flat map");
    let plan = at(0.0, 0.0, H[2], 0.0);
    let view = |truth: &Isometry3<f64>| {
        let goal = Point3::from(plan.translation.vector);
        let mut scan = ground(&goal, 1.6, 0.05, &[*truth]);
        scan.extend(seen(truth, 0.03));
        placed_stone_points(&scan, &terrain, &[], 0.05, 0.04)
    };
    // far: the ICP from the plan takes a wrong fit, RMSE below the 5 cm acceptance
    let truth = at(0.38, -0.28, H[2], 61f64.to_radians());
    let own = view(&truth);
    let (fit, rmse) = relocalize_with(&icp, &samples, &own, &plan).expect("a fit is accepted");
    let (dt, dr) = err(&fit, &truth);
    assert!(
        dt > 0.2 && dr > 30.0,
        "{dt:.3} m {dr:.1} deg off, rmse {rmse:.3}"
    );
    let wrong = explained_fraction(&samples, &fit, &own, 0.04);
    let right = explained_fraction(&samples, &truth, &own, 0.04);
    assert!(
        wrong < 0.5 && right > 0.95,
        "wrong {wrong:.3}, truth {right:.3}"
    );
    // the multi-start refit, which the rule hands it to, finds where it lies
    let (t, _) = refit_placed(&icp, &samples, &own, &[], &plan, |pts| {
        terrain_penetration(pts, &terrain)
    })
    .expect("the refit fits");
    let (dt, dr) = err(&t, &truth);
    assert!(dt < 0.03 && dr < 3.0, "refit {dt:.3} m {dr:.1} deg");
    assert!(explained_fraction(&samples, &t, &own, 0.04) > 0.95);
    // near: the ICP from the plan fits the whole stone and explains it
    let truth = at(0.1, -0.05, H[2], 15f64.to_radians());
    let own = view(&truth);
    let (fit, _) = relocalize_with(&icp, &samples, &own, &plan).expect("fit");
    assert!(err(&fit, &truth).0 < 0.01);
    assert!(explained_fraction(&samples, &fit, &own, 0.04) > 0.95);
    assert_eq!(explained_fraction(&samples, &fit, &[], 0.04), 0.0);
    // the option takes a fraction in (0, 1]
    for bad in [0.0, 1.5, f64::NAN] {
        let cfg = WallMissionConfig {
            refine_explained: Some(bad),
            ..WallMissionConfig::default()
        };
        assert!(cfg.validate().is_err(), "{bad}");
    }
}
