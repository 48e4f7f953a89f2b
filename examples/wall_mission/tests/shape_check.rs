//! The plan's shape check (session 26, `--plan-shape-check`): analytic cases.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{AsBuilt, ElevationMap, WallConfig, WallStone};
use mission_sim::field::sample_surface;
use mission_sim::mesh::Mesh;
use nalgebra::{Isometry3, Point3, Vector3};
use std::collections::HashMap;
use wall_mission::shapecheck::{ShapeCheckParams, bulge_unmeasured, plan_shape_check};

/// `m` with every triangle split into four, `n` times (closed and outward stays so).
fn subdivided(m: &Mesh, n: usize) -> Mesh {
    let mut v = m.vertices.clone();
    let mut t = m.triangles.clone();
    for _ in 0..n {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::new();
        for tri in &t {
            let mut m3 = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m3[k] = *mid.entry(key).or_insert_with(|| {
                    v.push(Point3::from(
                        (v[a as usize].coords + v[b as usize].coords) / 2.0,
                    ));
                    (v.len() - 1) as u32
                });
            }
            let [a, b, c] = *tri;
            next.extend([[a, m3[0], m3[2]], [m3[0], b, m3[1]], [m3[2], m3[1], c], m3]);
        }
        t = next;
    }
    Mesh::new(v, t).expect("subdivided mesh")
}

fn stone(half: Vector3<f64>) -> (Mesh, WallStone) {
    let m = subdivided(&Mesh::cuboid(half), 4);
    let sm = StoneMesh::new(m.vertices.clone(), m.triangles.clone()).expect("stone mesh");
    let ws = WallStone::new("box", &sm, wall_mission::DENSITY).expect("wall stone");
    (m, ws)
}

#[test]
fn unmeasured_surface_is_pushed_out_and_measured_surface_stays() {
    let m = subdivided(&Mesh::cuboid(Vector3::new(0.5, 0.5, 0.5)), 3);
    // only the upper half was measured
    let measured: Vec<Point3<f64>> = sample_surface(&m, 0.02)
        .into_iter()
        .filter(|p| p.z > 0.0)
        .collect();
    let p = ShapeCheckParams::default();
    let sm = StoneMesh::new(m.vertices.clone(), m.triangles.clone()).expect("stone mesh");
    let v = bulge_unmeasured(&sm, &measured, &p).expect("variant");
    for (a, b) in v.iter().zip(&m.vertices) {
        if b.z > -0.05 {
            assert!((a - b).norm() < 1e-12, "measured vertex moved: {b} -> {a}");
        }
        // the bottom face's centre is ~0.7 m from the measured half: pushed the full bulge
        if b.z < -0.49 && b.x.abs() < 0.01 && b.y.abs() < 0.01 {
            assert!((a.z - (b.z - p.bulge)).abs() < 1e-9, "{b} -> {a}");
        }
    }
    assert!(bulge_unmeasured(&sm, &[], &p).is_err());
}

#[test]
fn a_slab_with_an_unmeasured_bottom_fails_and_a_measured_one_passes() {
    let terrain = ElevationMap::flat(-2.0, -2.0, 2.0, 2.0, 0.1, 0.0).expect("flat map");
    let as_built = AsBuilt {
        terrain,
        placed: Vec::new(),
    };
    let wcfg = WallConfig::default();
    let p = ShapeCheckParams::default();
    // a slab 0.2 m x 0.6 m x 0.8 m standing on its narrow end, bottom on the ground
    let (m, ws) = stone(Vector3::new(0.1, 0.3, 0.4));
    let plan = Isometry3::translation(0.0, 0.0, 0.4);
    let all = sample_surface(&m, 0.02);
    let measured_all = all.clone();
    let v = plan_shape_check(&ws, &measured_all, &plan, &as_built, &wcfg, &p).expect("check");
    assert_eq!(v.pushed, 0);
    eprintln!("fully measured: {v:?}");
    assert!(!v.fails, "fully measured slab: {v:?}");
    // the lowest 0.1 m not measured: the ridge pushed under the 0.2 m wide end tips it
    let measured: Vec<Point3<f64>> = all.into_iter().filter(|q| q.z > -0.3).collect();
    let v = plan_shape_check(&ws, &measured, &plan, &as_built, &wcfg, &p).expect("check");
    eprintln!("unmeasured bottom: {v:?}");
    assert!(v.pushed > 0);
    assert!(v.fails, "slab with an unmeasured bottom: {v:?}");
}
