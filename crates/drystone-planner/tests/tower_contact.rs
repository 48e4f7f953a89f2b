//! Session 5: contact manifolds on many-cornered faces. A prism whose end faces are regular
//! 16-gons lies on one of them: with `face_quads` (default) the support polygon spans the
//! largest inscribed quadrilateral of the face (2 r² for a circle-inscribed polygon) and the
//! prism rests; parry's first-four-corners face is reported for comparison.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::tower::{
    PlacedStone, StandCriterion, TowerConfig, TowerStone, simulate_tower, top_support, tower_stands,
};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

/// Prism of height `h` over a regular `n`-gon of circumradius `r`, axis z, centred.
fn prism(n: usize, r: f64, h: f64) -> StoneMesh {
    let mut v = Vec::new();
    for z in [-h / 2.0, h / 2.0] {
        for k in 0..n {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            v.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    v.push(Point3::new(0.0, 0.0, -h / 2.0));
    v.push(Point3::new(0.0, 0.0, h / 2.0));
    let (cb, ct) = (2 * n as u32, 2 * n as u32 + 1);
    let mut t = Vec::new();
    for k in 0..n as u32 {
        let k1 = (k + 1) % n as u32;
        let (b0, b1, t0, t1) = (k, k1, k + n as u32, k1 + n as u32);
        t.push([b0, b1, t1]);
        t.push([b0, t1, t0]);
        t.push([cb, b1, b0]);
        t.push([ct, t0, t1]);
    }
    StoneMesh::new(v, t).unwrap()
}

#[test]
fn a_sixteen_gon_face_rests_on_a_quad_spanning_the_face() {
    let (r, h) = (0.04, 0.03);
    // yawed so that no face corner sits on an axis of the ground cuboid
    let inv = vec![TowerStone::new("prism", &prism(16, r, h), 2600.0).unwrap()];
    let start = Isometry3::from_parts(
        Vector3::new(0.0, 0.0, h / 2.0 + 2e-4).into(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    for face_quads in [true, false] {
        let cfg = TowerConfig {
            face_quads,
            ..TowerConfig::default()
        };
        let placed = vec![PlacedStone {
            stone: 0,
            pose: start,
        }];
        let rest = simulate_tower(&inv, 0.0, &placed, 1.0, &cfg);
        let placed = vec![PlacedStone {
            stone: 0,
            pose: rest[0],
        }];
        let area = top_support(&inv, 0.0, &placed, &cfg).map_or(0.0, |s| s.area);
        let rep = tower_stands(&inv, 0.0, &placed, &cfg, &StandCriterion::default());
        let tilt = (rest[0].rotation * Vector3::z()).z.acos().to_degrees();
        eprintln!(
            "face_quads {face_quads}: support area {:.2} cm2 (quad bound {:.2}), tilt {tilt:.2} deg, stands {}",
            area * 1e4,
            2.0 * r * r * 1e4,
            rep.stands
        );
        if face_quads {
            // the largest quad inscribed in the 16-gon is the square of area 2 r²
            assert!(
                area > 0.95 * 2.0 * r * r,
                "support {area} m² < 95 % of {}",
                2.0 * r * r
            );
            assert!(tilt < 0.5, "tilted {tilt}°");
            assert!(rep.stands);
        }
    }
}
