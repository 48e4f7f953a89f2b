//! Settling of one boulder on rough terrain, and the cost of building its collider.
//! `cargo bench -p mission-sim --bench settle`

use criterion::{Criterion, criterion_group, criterion_main};
use mission_sim::site::{
    Decomposition, SettleParams, Site, SiteParams, TerrainParams, stone_shape,
};
use mission_sim::stones::{fixtures_dir, load_set};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

fn bench(c: &mut Criterion) {
    let set = load_set(&fixtures_dir().join("boulders")).expect("fixtures/stones/boulders");
    let stone = set[20].1.clone();
    let mut g = c.benchmark_group("settle_one_boulder");
    g.sample_size(10);
    for (name, dec) in [
        ("convex_hull", Decomposition::ConvexHull),
        ("vhacd_default", Decomposition::default()),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut site = Site::new(SiteParams {
                    terrain: TerrainParams {
                        size_x: 6.0,
                        size_y: 6.0,
                        seed: 3,
                        ..Default::default()
                    },
                    decomposition: dec,
                    ..Default::default()
                })
                .unwrap();
                let h = site.terrain().height_at(0.0, 0.0).unwrap();
                let pose = Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, h + stone.principal_extents.x / 2.0 + 0.2),
                    UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2),
                );
                site.add_stone("b020", &stone, &pose).unwrap();
                let r = site.settle(&SettleParams::default());
                assert!(r.settled);
                r.steps
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("stone_collider");
    g.sample_size(10);
    for (name, dec) in [
        ("convex_hull", Decomposition::ConvexHull),
        ("vhacd_default", Decomposition::default()),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| stone_shape(&stone.mesh, dec).unwrap().1)
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
