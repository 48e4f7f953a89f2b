//! Analytic seats of fixture limestones: a stone seated on the top face of another lies
//! exactly on the top plane (no penetration, no gap, normals opposite) with the margin the
//! seat reports, and the load margin keeps the combined CoM over the base's support. In
//! session 4 two of five such seats stood in rapier; session 5 traced that to parry's
//! four-corner support faces (see `tower::contact`): with `face_quads` (default) at least
//! four of the five must stand (measured: five). The parry-default outcome is printed.

#[path = "../examples/common/mod.rs"]
mod common;

use drystone_planner::tower::seed::{rest_states, seat_on_face, stack_top_faces};
use drystone_planner::tower::{
    PlacedStone, StandCriterion, TowerConfig, TowerState, TowerStone, simulate_tower, stack_loads,
    tower_stands,
};
use nalgebra::{Point3, Translation3, Vector3};

#[test]
fn seats_on_fixture_stones_stand_where_planned() {
    let Some(set) = common::load_fixture_set("limestones") else {
        eprintln!("fixtures/stones/limestones absent: skipped");
        return;
    };
    let set = set.expect("readable fixture set");
    let inv: Vec<TowerStone> = set
        .iter()
        .map(|s| TowerStone::new(s.id.clone(), &s.mesh, s.density).unwrap())
        .collect();
    let cfg = TowerConfig::default();
    let up = Vector3::z();
    let crit = StandCriterion {
        seconds: 1.5,
        ..StandCriterion::default()
    };
    let mut tried = 0;
    let mut stood = 0;
    for (a, b) in [(13, 2), (15, 10), (11, 7), (10, 5), (14, 3)] {
        let ra = rest_states(&inv[a], cfg.top_max_tilt);
        let best_a = ra
            .iter()
            .max_by(|x, y| {
                x.top_radius
                    .total_cmp(&y.top_radius)
                    .then(x.margin.total_cmp(&y.margin))
            })
            .filter(|r| r.margin > 3e-3)
            .or_else(|| ra.iter().max_by(|x, y| x.margin.total_cmp(&y.margin)))
            .unwrap();
        let seat_a = seat_on_face(&inv[a], best_a.face, None, &Point3::origin(), &[], 1).unwrap();
        let mut placed = vec![PlacedStone {
            stone: a,
            pose: seat_a.pose,
        }];
        let rest = simulate_tower(&inv, 0.0, &placed, 1.0, &cfg);
        let moved = (rest[0].translation.vector - seat_a.pose.translation.vector).norm();
        assert!(moved < 5e-3, "{} on the ground moved {moved}", inv[a].id);
        placed[0].pose = rest[0];
        let tops = stack_top_faces(&inv, &placed, &up, cfg.top_max_tilt, 1e-3);
        let mut state = TowerState::new(0.0, 0.0, 0.0);
        state.placed = placed.clone();
        let loads = stack_loads(&inv, &state, &cfg);
        assert_eq!(loads.len(), 1);
        let best = rest_states(&inv[b], cfg.top_max_tilt)
            .iter()
            .flat_map(|r| {
                tops.iter()
                    .filter_map(|t| {
                        seat_on_face(&inv[b], r.face, Some(t), &Point3::origin(), &loads, 24)
                    })
                    .collect::<Vec<_>>()
            })
            .max_by(|x, y| x.margin.total_cmp(&y.margin));
        let Some(seat) = best else { continue };
        tried += 1;
        // geometry: the bottom face lies on the top plane, nothing penetrates
        let t = tops.iter().find(|t| Some(t.face) == seat.top_face).unwrap();
        let d = t.normal.dot(&t.polygon[0].coords);
        let lo = inv[b]
            .mesh
            .vertices
            .iter()
            .map(|v| t.normal.dot(&(seat.pose * v).coords) - d)
            .fold(f64::INFINITY, f64::min);
        let hi = inv[a]
            .mesh
            .vertices
            .iter()
            .map(|v| t.normal.dot(&(placed[0].pose * v).coords) - d)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            lo.abs() < 1e-3 && lo > -1e-6,
            "new stone {lo} off the plane"
        );
        assert!(hi < 1e-3, "base pokes {hi} above its top face");
        let nb = seat.pose.rotation * inv[b].faces[seat.bottom_face].normal;
        assert!((nb + t.normal).norm() < 1e-9);
        // the combined CoM is over the base's support by the reported margin (or more)
        let (mb, ma) = (inv[b].mass.mass, inv[a].mass.mass);
        let combined = (seat.pose.translation.vector * mb + placed[0].pose.translation.vector * ma)
            / (ma + mb);
        let m = drystone_planner::tower::facets::signed_margin(
            &loads[0].support,
            &Point3::from(combined),
            &-Vector3::z(),
        );
        assert!(
            m >= seat.margin - 1e-6,
            "load margin {m} < seat margin {}",
            seat.margin
        );
        let mut trial = placed.clone();
        trial.push(PlacedStone {
            stone: b,
            pose: Translation3::new(0.0, 0.0, 5e-4) * seat.pose,
        });
        let rep = tower_stands(&inv, 0.0, &trial, &cfg, &crit);
        let parry_cfg = TowerConfig {
            face_quads: false,
            ..cfg
        };
        let parry = tower_stands(&inv, 0.0, &trial, &parry_cfg, &crit);
        eprintln!(
            "{} on {}: seat margin {:.1} mm, area {:.2} cm2, top tilt {:.1} deg -> moved {:.2} mm, turned {:.2} deg, stands {} (parry faces: moved {:.2} mm, stands {})",
            inv[b].id,
            inv[a].id,
            seat.margin * 1e3,
            seat.area * 1e4,
            t.normal.z.acos().to_degrees(),
            rep.max_displacement * 1e3,
            rep.max_rotation.to_degrees(),
            rep.stands,
            parry.max_displacement * 1e3,
            parry.stands
        );
        stood += usize::from(rep.stands);
    }
    assert!(tried >= 3, "only {tried} pairs had a seat");
    eprintln!("{stood} of {tried} seats stood in rapier");
    assert!(
        stood + 1 >= tried,
        "only {stood} of {tried} analytic seats stood in rapier"
    );
}
