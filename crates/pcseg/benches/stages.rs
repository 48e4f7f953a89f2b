//! Criterion benches per stage: I/O, voxel grid, normals, segmentation of a
//! ~100k-point synthetic stone scene, ISS + SHOT, reconstruction.
#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;

fn stages(c: &mut Criterion) {
    let scene = Scene::random(0, 7);
    let scan = voxelize(&lidar_scan(&scene, 0, 20, 0.2f64.to_radians(), 0.01), 0.03);
    let pts = scan.points.clone();
    let cloud = pcseg::PointCloud::from_points(pts.clone());
    let mut g = c.benchmark_group("pcseg");
    g.sample_size(20);
    g.bench_function(format!("io/ply_binary_roundtrip_{}", pts.len()), |b| {
        b.iter(|| {
            let mut v = Vec::new();
            pcseg::io::write_ply_to(&mut v, &cloud, pcseg::io::Encoding::Binary).unwrap();
            pcseg::io::read_ply_from(&v[..]).unwrap()
        })
    });
    g.bench_function("filters/voxel_grid_3cm", |b| {
        b.iter(|| pcseg::filters::voxel_grid(&pts, 0.03, 1).unwrap())
    });
    g.bench_function("normals/knn16", |b| {
        b.iter(|| {
            pcseg::normals::estimate_normals(&pts, &pcseg::normals::NormalParams::default())
                .unwrap()
        })
    });
    g.bench_function(format!("segment/scene_{}_points", pts.len()), |b| {
        b.iter(|| pcseg::segment::segment(&pts, &pcseg::segment::SegmentParams::default()).unwrap())
    });
    let seg = pcseg::segment::segment(&pts, &pcseg::segment::SegmentParams::default()).unwrap();
    let sp: Vec<Point3<f64>> = seg
        .segments
        .iter()
        .flat_map(|s| s.indices.iter().map(|&i| pts[i]))
        .collect();
    let tree = pcseg::KdTree::new(&sp);
    let n =
        pcseg::normals::estimate_normals(&sp, &pcseg::normals::NormalParams::default()).unwrap();
    g.bench_function("features/iss_segments", |b| {
        b.iter(|| {
            pcseg::features::iss_keypoints(&sp, &tree, &pcseg::features::IssParams::default())
                .unwrap()
        })
    });
    let kp =
        pcseg::features::iss_keypoints(&sp, &tree, &pcseg::features::IssParams::default()).unwrap();
    g.bench_function("features/shot_keypoints", |b| {
        b.iter(|| pcseg::features::shot(&sp, &n.normals, &tree, &kp, 0.10))
    });
    g.finish();

    // whole-pipeline benches: registration of one LiDAR/drone pair, reconstruction
    let mut g = c.benchmark_group("pcseg_pipeline");
    g.sample_size(10);
    let scene = Scene::random_boulders(100, 7);
    let target = voxelize(&lidar_scan(&scene, 0, 20, 0.2f64.to_radians(), 0.01), 0.03);
    let drone = drone_scan(&scene, 0, 10.0, 290, 0.005);
    let off = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(2.0, -3.0, 0.2),
        nalgebra::Vector3::new(0.0, 0.0, 2.0),
    );
    let source: Vec<Point3<f64>> = drone.points.iter().map(|p| off * p).collect();
    let icp = TestIcp::default();
    let rp = pcseg::registration::RegistrationParams::default();
    g.bench_function(
        format!(
            "register/{}_into_{}_points",
            source.len(),
            target.points.len()
        ),
        |b| b.iter(|| pcseg::registration::register(&source, &target.points, &rp, &icp).unwrap()),
    );
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7);
    let stone = Stone::random(&mut rng, 0.52);
    let (v, t) = stone.mesh(120, 240);
    let shape = MeshShape {
        id: "bench".into(),
        vertices: v,
        triangles: t,
        radius: 2.0,
        volume: 0.52,
    };
    let (cloud, _) =
        pcseg::filters::voxel_grid(&shape.sample_surface(60_000, &mut rng), 0.01, 1).unwrap();
    let nr =
        pcseg::normals::estimate_normals(&cloud, &pcseg::normals::NormalParams::default()).unwrap();
    g.bench_function(format!("recon/imls_marching_{}_points", cloud.len()), |b| {
        b.iter(|| {
            pcseg::recon::reconstruct(&cloud, &nr.normals, &pcseg::recon::ReconParams::default())
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
