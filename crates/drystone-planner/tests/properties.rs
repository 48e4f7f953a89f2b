//! Property tests of the geometric and static invariants.

use drystone_planner::equilibrium::{
    Block, Contact, ContactBody, EquilibriumConfig, check_equilibrium,
};
use drystone_planner::mesh::StoneMesh;
use drystone_planner::support::SupportPolygon;
use nalgebra::{Isometry3, Point3, Vector3};
use proptest::prelude::*;

fn iso() -> impl Strategy<Value = Isometry3<f64>> {
    (
        prop::array::uniform3(-2.0f64..2.0),
        prop::array::uniform3(-3.0f64..3.0),
    )
        .prop_map(|(t, r)| Isometry3::new(Vector3::from(t), Vector3::from(r)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn mass_properties_are_rigid_invariant(
        e in prop::array::uniform3(0.05f64..1.0),
        t in iso(),
    ) {
        let m = StoneMesh::cuboid(Vector3::from(e));
        let a = m.mass_properties(2000.0).unwrap();
        let b = m.transformed(&t).mass_properties(2000.0).unwrap();
        prop_assert!((a.volume - b.volume).abs() < 1e-9 * a.volume.max(1.0));
        prop_assert!((t * a.com - b.com).norm() < 1e-9);
        let r = t.rotation.to_rotation_matrix();
        let ia = r.matrix() * a.inertia_com * r.matrix().transpose();
        prop_assert!((ia - b.inertia_com).norm() < 1e-8 * a.inertia_com.norm().max(1e-12));
    }

    #[test]
    fn support_area_is_rigid_invariant(
        pts in prop::collection::vec(prop::array::uniform2(-0.2f64..0.2), 3..20),
        t in iso(),
    ) {
        let p3: Vec<Point3<f64>> = pts.iter().map(|p| Point3::new(p[0], p[1], 0.0)).collect();
        let moved: Vec<Point3<f64>> = p3.iter().map(|p| t * p).collect();
        let a = SupportPolygon::from_points(&p3, 1e-6, &Vector3::z()).unwrap();
        let b = SupportPolygon::from_points(&moved, 1e-6, &(t * Vector3::z())).unwrap();
        prop_assert!(a.area >= 0.0);
        prop_assert!((a.area - b.area).abs() < 1e-9);
        if a.area > 1e-6 {
            prop_assert!(a.contains_projection(&a.centroid, &-Vector3::z(), 0.0));
        }
    }

    #[test]
    fn box_margin_is_min_of_friction_and_tipping(
        hw in 0.05f64..0.5,
        h in 0.05f64..1.0,
        mu in 0.2f64..0.9,
    ) {
        let blocks = [Block { mass: 50.0, com: Point3::new(0.0, 0.0, h) }];
        let contacts: Vec<Contact> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(x, y)| Contact {
                point: Point3::new(x * hw, y * hw, 0.0),
                normal: Vector3::z(),
                a: ContactBody::Ground,
                b: ContactBody::Block(0),
            })
            .collect();
        let cfg = EquilibriumConfig { friction: mu, ..EquilibriumConfig::default() };
        let r = check_equilibrium(&blocks, &contacts, &cfg).unwrap();
        let expected = mu.min(hw / h).min(cfg.max_load_factor);
        prop_assert!((r.margin - expected).abs() < 5e-3 * expected.max(0.1), "{} vs {}", r.margin, expected);
    }
}
