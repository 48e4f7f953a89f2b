//! The equilibrium check against rapier on simple stacks, and support polygons of boxes.

use drystone_planner::equilibrium::{AssemblyStone, EquilibriumConfig, assembly_equilibrium};
use drystone_planner::mesh::StoneMesh;
use drystone_planner::tower::{PlacedStone, TowerConfig, TowerStone, simulate_tower, top_support};
use nalgebra::{Isometry3, Vector3};

/// Two boxes: a 0.2 x 0.2 x 0.1 base on the ground and a 0.1 x 0.1 x 0.1 box on top,
/// shifted by `dx` along x.
fn stack(dx: f64) -> (Vec<TowerStone>, Vec<PlacedStone>) {
    let base = StoneMesh::cuboid(Vector3::new(0.2, 0.2, 0.1));
    let top = StoneMesh::cuboid(Vector3::new(0.1, 0.1, 0.1));
    let inv = vec![
        TowerStone::new("base", &base, 2700.0).unwrap(),
        TowerStone::new("top", &top, 2700.0).unwrap(),
    ];
    let placed = vec![
        PlacedStone {
            stone: 0,
            pose: Isometry3::translation(0.0, 0.0, 0.05),
        },
        PlacedStone {
            stone: 1,
            pose: Isometry3::translation(dx, 0.0, 0.15),
        },
    ];
    (inv, placed)
}

fn margin(dx: f64) -> f64 {
    let (inv, placed) = stack(dx);
    let stones: Vec<AssemblyStone> = placed
        .iter()
        .map(|p| AssemblyStone {
            mesh: &inv[p.stone].mesh,
            mass: inv[p.stone].mass.mass,
            pose: p.pose,
        })
        .collect();
    assembly_equilibrium(&stones, Some(0.0), 1e-3, &EquilibriumConfig::default())
        .unwrap()
        .margin
}

fn rapier_stands(dx: f64) -> bool {
    let (inv, placed) = stack(dx);
    let cfg = TowerConfig::default();
    let end = simulate_tower(&inv, 0.0, &placed, 2.0, &cfg);
    placed
        .iter()
        .zip(&end)
        .all(|(p, e)| (p.pose.translation.vector - e.translation.vector).norm() < 5e-3)
}

#[test]
fn equilibrium_agrees_with_rapier_on_offset_stacks() {
    // top half-width 0.05, base half-width 0.1: the top CoM leaves the base at dx = 0.1
    for dx in [0.0, 0.04, 0.08, 0.12, 0.14] {
        let m = margin(dx);
        let stands = rapier_stands(dx);
        assert_eq!(
            m >= 0.0,
            stands,
            "dx {dx}: margin {m}, rapier stands {stands}"
        );
    }
}

#[test]
fn centred_stack_margin_is_the_tipping_ratio() {
    // Upper box alone: tips at α = half-width / CoM height above its support = 0.05/0.05 = 1
    // but slides first (μ = 0.6); the base carries both: (0.1·m_b + 0.1·m_t... ) — sliding
    // governs, so the margin is μ up to the linearisation-free cone: 0.6.
    let m = margin(0.0);
    assert!((m - 0.6).abs() < 5e-3, "margin {m}");
    // a cantilevered top box has a smaller margin than a centred one
    assert!(margin(0.08) < m);
}

#[test]
fn box_on_box_support_polygon_area() {
    for dx in [0.0, 0.05] {
        let (inv, placed) = stack(dx);
        let s = top_support(&inv, 0.0, &placed, &TowerConfig::default()).unwrap();
        // overlap of the 0.1 x 0.1 top face with the 0.2 x 0.2 base (fully inside here)
        assert!((s.area - 0.01).abs() < 1e-4, "dx {dx}: area {}", s.area);
        assert!(s.normal.z > 0.999);
    }
    // overhanging: overlap is 0.1 (y) x (0.1 - 0.05 - ... ) = x ∈ [0.07, 0.1] → 0.03 x 0.1
    let (inv, placed) = stack(0.12);
    let s = top_support(&inv, 0.0, &placed, &TowerConfig::default()).unwrap();
    assert!((s.area - 0.003).abs() < 1e-4, "area {}", s.area);
}
