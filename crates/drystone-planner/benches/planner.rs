use criterion::{Criterion, criterion_group, criterion_main};
use drystone_planner::mesh::StoneMesh;
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let m = StoneMesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
    c.bench_function("mass_properties_box", |b| {
        b.iter(|| m.mass_properties(2700.0).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
