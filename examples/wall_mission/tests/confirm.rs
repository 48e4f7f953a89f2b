//! Session 17, placements confirmed by the rescan (hand-made geometry, no site): a
//! 0.8 x 0.5 x 0.3 m block believed on the wall at the goal lies 1.9 m away on the ground
//! (wall seed 6 of session 16: a stone believed on the wall lay 1.9 m off it). The rescan
//! at the believed pose must not confirm it, the wider rescan must find it where it lies,
//! and the ground re-measured from the rescan must show it.

mod support;

use drystone_planner::wall::ElevationMap;
use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3, Vector3};
use wall_mission::{
    ConfirmParams, PlaceEvidence, placed_stone_points, placement_evidence, point_clusters,
    refind_stone, remeasure_terrain,
};

use support::{H, at, ground};

fn block_surface(step: f64) -> Vec<Point3<f64>> {
    support::block_surface(H, step)
}

/// What a LiDAR above and to the -x side sees of the block at `t`: its top and the faces
/// turned towards -x and -y (world frame), and none of its bottom.
fn seen(t: &Isometry3<f64>, step: f64) -> Vec<Point3<f64>> {
    block_surface(step)
        .into_iter()
        .filter(|p| p.z > H[2] - 1e-9 || p.x < -H[0] + 1e-9 || p.y < -H[1] + 1e-9)
        .map(|p| t * p)
        .collect()
}

#[test]
fn a_stone_the_rescan_does_not_show_is_not_confirmed_and_is_refound_where_it_lies() {
    let samples = block_surface(0.04);
    // believed on top of a neighbour block (the wall's first course) at the goal
    let neighbour = at(0.0, 0.0, H[2], 0.0);
    let belief = at(0.0, 0.0, 3.0 * H[2], 0.1);
    // truly on the ground 1.9 m away, turned
    let truth = at(1.5, -1.17, H[2], 0.7);
    let terrain = ElevationMap::flat(-4.0, -4.0, 4.0, 4.0, 0.2, 0.0).expect("flat map");
    let neighbour_model: Vec<Point3<f64>> = samples.iter().map(|p| neighbour * p).collect();
    let models = vec![neighbour_model.clone()];

    // the local rescan around the goal: the neighbour and the ground, no stone on it
    let goal = Point3::from(belief.translation.vector);
    let mut local = ground(&goal, 1.6, 0.05, &[neighbour]);
    local.extend(seen(&neighbour, 0.03));
    let own = placed_stone_points(&local, &terrain, &models, 0.05, 0.04);
    let believed: Vec<Point3<f64>> = samples.iter().map(|p| belief * p).collect();
    let ev = placement_evidence(&believed, &own, 0.04);
    assert!(
        !ev.confirms(0.1),
        "the absent stone must not be confirmed: {ev:?}"
    );

    // had it been there, the same rescan would confirm it
    let mut with_stone = local.clone();
    with_stone.extend(seen(&belief, 0.03));
    let own_there = placed_stone_points(&with_stone, &terrain, &models, 0.05, 0.04);
    let ev_there = placement_evidence(&believed, &own_there, 0.04);
    assert!(
        ev_there.confirms(0.1),
        "a stone that is there must be confirmed: {ev_there:?}"
    );

    // the wider rescan sees it on the ground, 1.9 m away: it is found there
    let mut wide = ground(&goal, 3.0, 0.05, &[neighbour, truth]);
    wide.extend(seen(&neighbour, 0.03));
    wide.extend(seen(&truth, 0.03));
    let cp = ConfirmParams {
        min_support: 0.1,
        inlier: 0.04,
        refind_radius: 3.0,
    };
    let mut evidence = PlaceEvidence::default();
    let found = refind_stone(
        &IcpAlign::default(),
        &samples,
        &wide,
        &terrain,
        &models,
        &belief,
        &cp,
        &mut evidence,
    )
    .expect("the stone is re-found");
    let err = (found.translation.vector - truth.translation.vector).norm();
    assert!(err < 0.05, "re-found {err:.3} m from where it lies");
    assert!(evidence.clusters >= 1);
    assert!(evidence.refound.is_some_and(|e| e.confirms(0.1)));

    // without it in the wider rescan there is nothing to find
    let mut empty = ground(&goal, 3.0, 0.05, &[neighbour]);
    empty.extend(seen(&neighbour, 0.03));
    let mut evidence = PlaceEvidence::default();
    assert!(
        refind_stone(
            &IcpAlign::default(),
            &samples,
            &empty,
            &terrain,
            &models,
            &belief,
            &cp,
            &mut evidence,
        )
        .is_none()
    );

    // the planner's ground re-measured from the wider rescan shows the fallen stone; the
    // neighbour (a placed stone) stays out of the ground
    let mut map = terrain.clone();
    let changed = remeasure_terrain(&mut map, &wide, &models, &goal, 3.0, 0.06);
    assert!(changed > 0);
    let top = map.height_at(truth.translation.x, truth.translation.y);
    assert!(
        (top - 2.0 * H[2]).abs() < 0.05,
        "ground at the fallen stone {top:.3} m"
    );
    assert!(map.height_at(0.0, 0.0).abs() < 1e-9, "under the neighbour");
    assert!(map.height_at(-2.5, 2.5).abs() < 0.01, "bare ground");
}

#[test]
fn clusters_split_at_gaps_and_drop_small_ones() {
    let blob = |c: Point3<f64>, n: usize| -> Vec<Point3<f64>> {
        (0..n)
            .map(|k| c + Vector3::new((k % 7) as f64 * 0.02, (k / 7 % 7) as f64 * 0.02, 0.0))
            .collect()
    };
    let mut pts = blob(Point3::new(0.0, 0.0, 0.5), 49);
    pts.extend(blob(Point3::new(1.0, 0.0, 0.5), 30));
    pts.extend(blob(Point3::new(0.0, 1.0, 0.5), 5));
    let c = point_clusters(&pts, 0.1, 10);
    assert_eq!(c.iter().map(|c| c.len()).collect::<Vec<_>>(), [49, 30]);
}

#[test]
fn clusters_are_the_same_every_call() {
    // two clusters of the same size, each over several voxels: before session 33 their
    // order and the order of their points followed the hash map's random iteration order
    let blob = |c: Point3<f64>| -> Vec<Point3<f64>> {
        (0..40)
            .map(|k| c + Vector3::new((k % 8) as f64 * 0.04, (k / 8) as f64 * 0.04, 0.0))
            .collect()
    };
    let mut pts = blob(Point3::new(0.0, 0.0, 0.5));
    pts.extend(blob(Point3::new(2.0, 0.0, 0.5)));
    let first = point_clusters(&pts, 0.1, 10);
    assert_eq!(first.iter().map(|c| c.len()).collect::<Vec<_>>(), [40, 40]);
    for _ in 0..10 {
        assert_eq!(point_clusters(&pts, 0.1, 10), first);
    }
}
