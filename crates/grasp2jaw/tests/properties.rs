//! Property: every grasp returned as feasible is collision-free against the
//! pick and place clouds (open jaws at the final pose, along the approach
//! stroke at the pick, and the closing sweep of the jaws at the pick, which
//! must also stay above the ground plane), its contacts lie on the target,
//! and it is force closure (Clarabel LP).

use grasp2jaw::synthetic::{cluttered_site, min_z, stone_mesh};
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]
    #[test]
    fn feasible_grasps_are_feasible(
        stone in 0u64..1000,
        clutter in 0u64..1000,
        yaw_pick in -3.1f64..3.1,
        yaw_place in -3.1f64..3.1,
        gap in 0.1f64..0.6,
        n_neighbors in 0usize..6,
    ) {
        let g = Gripper::heap();
        let (v, f) = stone_mesh(0.9, stone);
        let obj = ObjectModel::new(v.clone(), f, 0.05, stone).unwrap();
        let mk_pose = |x: f64, yaw: f64| {
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            let dz = -min_z(&v.iter().map(|p| r * p).collect::<Vec<_>>());
            Isometry3::from_parts(Translation3::new(x, 0.0, dz), r)
        };
        let pick = mk_pose(0.0, yaw_pick);
        let place = mk_pose(7.0, yaw_place);
        let s_pick = cluttered_site(Point3::origin(), 1.8, 0.45, n_neighbors, 0.8, gap, 0.05, clutter);
        let s_place = cluttered_site(Point3::new(7.0, 0.0, 0.0), 1.8, 0.45, n_neighbors, 0.8, gap, 0.05, clutter + 1);
        let ground = Plane::new(Vector3::z(), Point3::origin()).ok();
        let req = PlanRequest {
            object: &obj,
            pick: SiteInputs { map: &s_pick.map, models: &s_pick.models, ground, t_map_object: pick },
            place: SiteInputs { map: &s_place.map, models: &s_place.models, ground, t_map_object: place },
        };
        let p = PlannerParams {
            num_samples: 60,
            compute_epsilon: false,
            cloud: CloudParams { voxel_size: 0.05, ..CloudParams::default() },
            ..PlannerParams::default()
        };
        let plan = plan_grasps(&g, &p, &req).unwrap();
        prop_assert_eq!(plan.grasps.is_empty(), plan.no_grasp.is_some());
        // Only cases with grasps exercise the property (rejects are retried).
        prop_assume!(!plan.grasps.is_empty());
        let place_cloud = build_planning_cloud(&obj, &req.place, g.max_aperture(), &p.cloud).unwrap();
        let pick_env = grasp2jaw::plan::pick_site_points(&obj, &req.pick, g.max_aperture(), &p.cloud).unwrap();
        let pick_grid = PointGrid::new(&pick_env, 0.2);
        let target_grid = PointGrid::new(&place_cloud.target_points, 0.2);
        let env_grid = PointGrid::new(&place_cloud.env_points, 0.2);
        let model = FrictionModel {
            mu: g.params().friction,
            torsional_length: g.params().torsional_friction_length,
            cone_edges: p.cone_edges,
        };
        for gr in &plan.grasps {
            prop_assert!(!pose_collides(&g, &place_cloud.env_points, &gr.t_map_tcp_place, gr.opening_angle));
            prop_assert!(!pose_collides(&g, &place_cloud.target_points, &gr.t_map_tcp_place, gr.opening_angle));
            prop_assert!(!pose_collides(&g, &pick_env, &gr.t_map_tcp_pick, gr.opening_angle));
            prop_assert!(stroke_is_free(&g, &pick_grid, &gr.t_map_tcp_pick, gr.opening_angle, gr.travel));
            // The closing jaws sweep neither pick-site points nor the ground.
            prop_assert!(closing_is_free(&g, &pick_grid, &gr.t_map_tcp_pick, gr.opening_angle, gr.contact_angles));
            prop_assert!(closing_clears_plane(&g, &gr.t_map_tcp_pick, gr.opening_angle, gr.contact_angles, &ground.unwrap()));
            // Pick pose is the place pose carried along with the object.
            let rel_place = place.inverse() * gr.t_map_tcp_place;
            let rel_pick = pick.inverse() * gr.t_map_tcp_pick;
            prop_assert!((rel_place.translation.vector - rel_pick.translation.vector).norm() < 1e-9);
            for c in &gr.contacts_place {
                prop_assert!(target_grid.any_within(&c.point, 2.0 * p.cloud.voxel_size));
                prop_assert!(!env_grid.any_within(&c.point, 0.5 * p.cloud.voxel_size));
            }
            let w = grasp2jaw::force_closure::primitive_wrenches(
                &gr.contacts_place, &place_cloud.centroid, obj.char_length(), &model).unwrap();
            prop_assert!(grasp2jaw::force_closure::force_closure_lp(&w).unwrap().force_closure);
        }
    }
}
