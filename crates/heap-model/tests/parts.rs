//! Cylinders, self-filter, gripper geometry, sensors, the fixture model itself.

use heap_model::{
    Data, Gripper, GripperNames, HeapArm, LidarMounts, Model, SelfFilter, forward_kinematics,
    heap_cylinders,
};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn heap_fixture_is_a_12_t_machine() {
    let model = Model::heap().unwrap();
    let m = model.total_mass();
    assert!((11_000.0..13_000.0).contains(&m), "total mass {m}");
    assert_eq!(model.nq(), 8);
    assert!(HeapArm::heap().is_ok());
}

#[test]
fn cylinder_round_trip_and_rate() {
    let model = Model::heap().unwrap();
    for c in heap_cylinders(&model).unwrap() {
        let j = &model.joints[model.coordinate_joints[c.coord]];
        let (lmin, lmax) = c.length_range();
        assert!(
            lmin > 0.5 && lmax < 3.5 && lmax / lmin < 2.0,
            "{}: {lmin}..{lmax}",
            c.name
        );
        for k in 0..=50 {
            let th = j.lower + (j.upper - j.lower) * k as f64 / 50.0;
            let l = c.length(th).unwrap();
            let back = c.angle(l).unwrap();
            assert!(
                (back - th).abs() < 1e-9,
                "{}: {th} -> {l} -> {back}",
                c.name
            );
            // dL/dθ against central differences
            let h = 1e-6;
            let (a, b) = ((th - h).max(j.lower), (th + h).min(j.upper));
            let fd = (c.length(b).unwrap() - c.length(a).unwrap()) / (b - a);
            assert!((fd - c.length_rate(th).unwrap()).abs() < 1e-6);
            let v = c.piston_velocity(th, 0.3).unwrap();
            assert!((c.joint_velocity(l, v).unwrap() - 0.3).abs() < 1e-9);
        }
        assert!(c.angle(lmax + 0.1).is_err());
        assert!(c.angle(f64::NAN).is_err());
        assert!(c.length(j.upper + 0.5).is_err());
    }
}

#[test]
fn gripper_aperture_and_polyhedra() {
    let model = Model::heap().unwrap();
    let g = Gripper::new(&model, &GripperNames::default()).unwrap();
    let max = g.max_aperture(&model).unwrap();
    assert!((max - 1.8).abs() < 1e-6, "max aperture {max}");
    let closed = g.aperture(&model, 0.0).unwrap();
    assert!(closed < 1e-9, "closed aperture {closed}");
    let geo = g.geometry(&model, 0.5).unwrap();
    assert_eq!(geo.palm.len(), 8);
    assert_eq!(geo.jaw_left.len(), 8);
    // TCP frame: palm behind the TCP (+x), jaws towards the object (-x side), left jaw at +y
    assert!(geo.palm.iter().all(|p| p.x > 0.0));
    assert!(geo.jaw_left.iter().map(|p| p.y).sum::<f64>() > 0.0);
    assert!(geo.jaw_right.iter().map(|p| p.y).sum::<f64>() < 0.0);
    assert!(
        (geo.tips[0].y + geo.tips[1].y).abs() < 1e-12,
        "symmetric jaws"
    );
    let o = g.opening_for_aperture(&model, 1.2).unwrap();
    assert!((g.aperture(&model, o).unwrap() - 1.2).abs() < 1e-9);
    assert!(g.geometry(&model, 2.0).is_err());
    assert!(g.opening_for_aperture(&model, 2.5).is_err());
}

#[test]
fn lidar_mounts_are_orthogonal_on_the_cabin_roof() {
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let mut q = model.neutral();
    q[0] = 0.7;
    forward_kinematics(&model, &mut data, &q).unwrap();
    let m = LidarMounts::heap(&model).unwrap();
    let [h, v, s] = m.poses(&data).unwrap();
    let zh = h.rotation * Vector3::z();
    let zv = v.rotation * Vector3::z();
    assert!(zh.dot(&zv).abs() < 1e-12, "spin axes orthogonal");
    assert!(
        (zh.z - 1.0).abs() < 1e-12,
        "horizontal LiDAR spins about vertical"
    );
    assert!(
        h.translation.z > 3.4 && v.translation.z > 3.4,
        "on the roof"
    );
    // the stick LiDAR moves with the stick
    let mut q2 = q.clone();
    q2[2] += 0.3;
    forward_kinematics(&model, &mut data, &q2).unwrap();
    let [_, _, s2] = m.poses(&data).unwrap();
    assert!((s2.translation.vector - s.translation.vector).norm() > 0.1);
}

fn sample_in_shapes(
    model: &Model,
    data: &Data,
    rng: &mut ChaCha8Rng,
    n: usize,
) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let shapes: Vec<_> = model
        .links
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.shapes.iter().map(move |s| (i, s)))
        .collect();
    while out.len() < n {
        let (li, s) = shapes[rng.random_range(0..shapes.len())];
        let local = match s.shape {
            heap_model::Shape::Box { half_extents: h } => Point3::new(
                rng.random_range(-h.x..h.x),
                rng.random_range(-h.y..h.y),
                rng.random_range(-h.z..h.z),
            ),
            heap_model::Shape::Cylinder {
                radius,
                half_length,
            } => {
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                let r = radius * rng.random_range(0.0f64..1.0).sqrt();
                Point3::new(
                    r * a.cos(),
                    r * a.sin(),
                    rng.random_range(-half_length..half_length),
                )
            }
            heap_model::Shape::Sphere { radius } => {
                Point3::new(0.0, 0.0, radius * rng.random_range(-1.0..1.0))
            }
        };
        out.push(data.link_poses[li] * s.origin * local);
    }
    out
}

#[test]
fn self_filter_removes_machine_points_and_keeps_the_rest() {
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..10 {
        let q: Vec<f64> = model
            .lower_limits()
            .iter()
            .zip(model.upper_limits())
            .map(|(a, b)| rng.random_range(*a..b))
            .collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        let f = SelfFilter::new(&model, &data, 0.1).unwrap();
        let on = sample_in_shapes(&model, &data, &mut rng, 2000);
        assert!(f.filter(&on).is_empty(), "every point on a link is removed");
        // points pushed 0.05 m outside a box face are still within the 0.1 m margin
        let far: Vec<Point3<f64>> = (0..2000)
            .map(|_| {
                Point3::new(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(0.0..3.0),
                )
            })
            .filter(|p| p.coords.xy().norm() > 12.0)
            .collect();
        assert_eq!(
            f.filter(&far).len(),
            far.len(),
            "points away from the machine are kept"
        );
    }
    // near a box face: inside margin removed, beyond margin kept
    let q = model.neutral();
    forward_kinematics(&model, &mut data, &q).unwrap();
    let f = SelfFilter::new(&model, &data, 0.1).unwrap();
    // chassis box: x half 2.2 at z 0.8 (cabin box is higher), y half-width 1.5
    assert!(f.is_on_machine(&Point3::new(0.0, 1.55, 0.3)));
    assert!(!f.is_on_machine(&Point3::new(0.0, 1.65, 0.3)));
    assert!(SelfFilter::new(&model, &data, -1.0).is_err());
    let with_nan = [Point3::new(f64::NAN, 0.0, 0.0), Point3::new(50.0, 0.0, 0.0)];
    assert_eq!(f.filter(&with_nan).len(), 1);
}

/// Reference implementation without any acceleration structure.
fn brute_force(model: &Model, data: &Data, p: &Point3<f64>, m: f64) -> bool {
    model.links.iter().enumerate().any(|(i, l)| {
        l.shapes.iter().any(|s| {
            let q = (data.link_poses[i] * s.origin).inverse_transform_point(p);
            match s.shape {
                heap_model::Shape::Box { half_extents: h } => {
                    q.x.abs() <= h.x + m && q.y.abs() <= h.y + m && q.z.abs() <= h.z + m
                }
                heap_model::Shape::Cylinder {
                    radius,
                    half_length,
                } => q.z.abs() <= half_length + m && q.x.hypot(q.y) <= radius + m,
                heap_model::Shape::Sphere { radius } => q.coords.norm() <= radius + m,
            }
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    /// The margin only ever removes more points.
    #[test]
    fn larger_margin_removes_superset(seed in 0u64..1000) {
        let model = Model::heap().unwrap();
        let mut data = Data::new(&model);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q: Vec<f64> = model.lower_limits().iter().zip(model.upper_limits()).map(|(a, b)| rng.random_range(*a..b)).collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        let small = SelfFilter::new(&model, &data, 0.0).unwrap();
        let big = SelfFilter::new(&model, &data, 0.2).unwrap();
        for _ in 0..500 {
            let p = Point3::new(rng.random_range(-8.0..8.0), rng.random_range(-8.0..8.0), rng.random_range(-1.0..8.0));
            prop_assert!(!small.is_on_machine(&p) || big.is_on_machine(&p));
            prop_assert_eq!(big.is_on_machine(&p), brute_force(&model, &data, &p, 0.2));
        }
    }
}
