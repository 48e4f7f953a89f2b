//! The fixed-radius grid gives the same nearest neighbour as the k-d tree.

use icp_slam::{NnGrid, PointTree};
use nalgebra::Point3;
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

/// `nearest(q)` agrees with the k-d tree for every query: the same squared distance
/// (a true one for the returned index), or `None` only when nothing lies within
/// `radius`.
fn check_nearest(
    pts: &[Point3<f64>],
    tree: &PointTree,
    queries: &[(f64, f64, f64)],
    radius: f64,
    nearest: impl Fn(&Point3<f64>) -> Option<(usize, f64)>,
) -> Result<(), TestCaseError> {
    for &(x, y, z) in queries {
        let q = Point3::new(x, y, z);
        let (j, d2) = tree.nearest(&q);
        match nearest(&q) {
            Some((g, gd2)) => {
                prop_assert!((gd2 - d2).abs() < 1e-12, "grid {gd2} tree {d2}");
                prop_assert!(((pts[g] - q).norm_squared() - gd2).abs() < 1e-12);
            }
            None => prop_assert!(d2 > radius * radius, "missed {j} at {}", d2.sqrt()),
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn grid_matches_kdtree_within_reach(
        raw in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -0.5f64..0.5), 20..300),
        queries in prop::collection::vec((-2.2f64..2.2, -2.2f64..2.2, -0.7f64..0.7), 1..40),
        cell in 0.05f64..1.0,
        frac in 0.1f64..1.0,
    ) {
        let pts: Vec<Point3<f64>> = raw.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let grid = NnGrid::new(&pts, cell).unwrap();
        let tree = PointTree::new(&pts).unwrap();
        let radius = frac * grid.reach();
        check_nearest(&pts, &tree, &queries, radius, |q| grid.nearest_within(q, radius))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Beyond the reach, the shell search still finds the k-d tree's nearest point.
    #[test]
    fn grid_matches_kdtree_at_any_radius(
        raw in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -0.5f64..0.5), 20..300),
        queries in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -1.5f64..1.5), 1..40),
        cell in 0.05f64..1.0,
        reaches in 0.0f64..8.0,
        unbounded in any::<bool>(),
    ) {
        let pts: Vec<Point3<f64>> = raw.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let grid = NnGrid::new(&pts, cell).unwrap();
        let tree = PointTree::new(&pts).unwrap();
        let radius = if unbounded { f64::INFINITY } else { reaches * grid.reach() };
        check_nearest(&pts, &tree, &queries, radius, |q| grid.nearest_any(q, radius))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The grid's k nearest neighbours are the k-d tree's (same squared distances, in
    /// the same order).
    #[test]
    fn grid_knn_matches_kdtree(
        raw in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -0.5f64..0.5), 20..300),
        queries in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -1.5f64..1.5), 1..20),
        cell in 0.05f64..1.0,
        k in 1usize..40,
        max_shells in 0usize..6,
    ) {
        let pts: Vec<Point3<f64>> = raw.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let grid = NnGrid::new(&pts, cell).unwrap();
        let tree = PointTree::new(&pts).unwrap();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for &(x, y, z) in &queries {
            let q = Point3::new(x, y, z);
            tree.knn_into(&q, k, &mut a);
            // unlimited shells: always exact
            prop_assert!(grid.knn_into(&q, k, usize::MAX, &mut b));
            prop_assert_eq!(a.len(), b.len());
            for (ta, gb) in a.iter().zip(&b) {
                prop_assert!((ta.1 - gb.1).abs() < 1e-12, "tree {:?} grid {:?}", a, b);
            }
            if !grid.knn_into(&q, k, max_shells, &mut b) {
                // not exact: whatever it found are true neighbours, but not all k
                prop_assert!(b.iter().all(|e| ((pts[e.0] - q).norm_squared() - e.1).abs() < 1e-12));
                continue;
            }
            prop_assert_eq!(a.len(), b.len());
            for (ta, gb) in a.iter().zip(&b) {
                prop_assert!((ta.1 - gb.1).abs() < 1e-12, "tree {:?} grid {:?}", a, b);
                prop_assert!(((pts[gb.0] - q).norm_squared() - gb.1).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn grid_rejects_bad_input() {
    assert!(NnGrid::new(&[], 0.1).is_err());
    assert!(NnGrid::new(&[Point3::origin()], 0.0).is_err());
    assert!(NnGrid::new(&[Point3::new(f64::NAN, 0.0, 0.0)], 0.1).is_err());
}
