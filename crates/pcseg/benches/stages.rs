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
    // detection: three fixture limestones side by side, the part of each that a
    // camera 0.6 m away sees (σ = 1 mm noise), 2 mm voxels; the scene is described
    // once and both a present and an absent model are searched in it
    let stones = load_fixture_stones("limestones", 0.0, 1.0);
    if stones.len() >= 4 {
        use pcseg::detection::{DetectionParams, ModelFeatures, SceneDescription};
        use rand::Rng;
        let p = DetectionParams::default();
        let cam = Point3::new(0.0, -0.42, 0.42);
        let mut scene = Vec::new();
        for (k, st) in stones.iter().take(3).enumerate() {
            let pose = nalgebra::Isometry3::translation(-0.1 + 0.1 * k as f64, 0.0, 0.04);
            let pts = st.sample_surface(40_000, &mut rng);
            let (_, front) =
                pcseg::detection::visibility_check(&pts, &pose, &[], &cam, 0.002, 0.0015);
            scene.extend(front.iter().map(|&i| {
                let q = pose * pts[i];
                q + (q - cam).normalize() * (rng.random_range(-1.0..1.0) * 0.0017)
            }));
        }
        let (scene, _) = pcseg::filters::voxel_grid(&scene, 0.002, 1).unwrap();
        let model = |st: &MeshShape, rng: &mut rand_chacha::ChaCha8Rng| {
            let (m, _) =
                pcseg::filters::voxel_grid(&st.sample_surface(20_000, rng), 0.002, 1).unwrap();
            ModelFeatures::new(&m, &p).unwrap()
        };
        let present = model(&stones[0], &mut rng);
        let absent = model(&stones[3], &mut rng);
        let icp = TestIcp {
            iterations: 40,
            max_distance: 0.02,
            min_distance: 0.003,
        };
        g.bench_function(
            format!("detect/describe_scene_{}_points", scene.len()),
            |b| b.iter(|| SceneDescription::new(&scene, &cam, &p).unwrap()),
        );
        let sd = SceneDescription::new(&scene, &cam, &p).unwrap();
        g.bench_function("detect/present_model_in_described_scene", |b| {
            b.iter(|| pcseg::detection::detect_in_scene(&present, &sd, &icp).unwrap())
        });
        g.bench_function("detect/absent_model_in_described_scene", |b| {
            b.iter(|| pcseg::detection::detect_in_scene(&absent, &sd, &icp).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
