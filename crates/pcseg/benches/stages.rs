//! Criterion benches per stage (filled in as stages land).
use criterion::{Criterion, criterion_group, criterion_main};

fn io(c: &mut Criterion) {
    let pts: Vec<nalgebra::Point3<f64>> = (0..10_000)
        .map(|i| nalgebra::Point3::new(i as f64 * 0.001, (i % 97) as f64 * 0.01, 0.0))
        .collect();
    let cloud = pcseg::PointCloud::from_points(pts);
    c.bench_function("io/ply_binary_roundtrip_10k", |b| {
        b.iter(|| {
            let mut v = Vec::new();
            pcseg::io::write_ply_to(&mut v, &cloud, pcseg::io::Encoding::Binary).unwrap();
            pcseg::io::read_ply_from(&v[..]).unwrap()
        })
    });
}

criterion_group!(benches, io);
criterion_main!(benches);
