use criterion::{Criterion, criterion_group, criterion_main};
use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AsBuilt, DefaultPorts, ElevationMap, WallConfig, WallStone, WallTarget, plan_next_stone,
};
use nalgebra::{Isometry3, Vector3};

fn bench(c: &mut Criterion) {
    let m = StoneMesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
    c.bench_function("mass_properties_box", |b| {
        b.iter(|| m.mass_properties(2700.0).unwrap())
    });
    // first stone of a 2 m x 1 m wall from 4 boxes (geometry + physics + equilibrium)
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let as_built = AsBuilt {
        terrain: ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap(),
        placed: vec![],
    };
    let stones: Vec<WallStone> = (0..4)
        .map(|i| {
            let e = Vector3::new(0.5 + 0.05 * i as f64, 0.4, 0.3);
            WallStone::new(format!("b{i}"), &StoneMesh::cuboid(e), 2700.0).unwrap()
        })
        .collect();
    let cfg = WallConfig::default();
    c.bench_function("wall_plan_first_stone_4_boxes", |b| {
        b.iter(|| plan_next_stone(&target, &as_built, &stones, &cfg, &mut DefaultPorts).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
