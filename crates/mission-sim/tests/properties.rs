//! Property tests of the generator and the PLY reader.

use mission_sim::mesh::Mesh;
use mission_sim::stones::{StoneParams, generate};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn any_seed_gives_a_closed_stone_of_the_asked_mass(seed in any::<u64>(), mass in 0.1f64..5000.0) {
        let p = StoneParams { mass_kg: mass, subdivision: 6, ..StoneParams::default() };
        let s = generate(&p, seed).unwrap();
        prop_assert!(s.mesh.topology().is_closed_oriented_manifold());
        prop_assert!((s.mass.mass - mass).abs() < 1e-5 * mass);
        prop_assert!(s.mass.com.coords.norm() < 1e-5 * s.principal_extents.x);
        prop_assert!(s.convexity().unwrap() < 1.0);
    }

    #[test]
    fn ply_reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400), cut in 0usize..400) {
        let _ = Mesh::from_ply_bytes(&bytes, "random");
        // a valid file truncated anywhere is an error, not a panic
        let good = Mesh::cuboid(nalgebra::Vector3::new(1.0, 1.0, 1.0)).to_ply_bytes("p");
        let k = cut.min(good.len());
        let r = Mesh::from_ply_bytes(&good[..k], "cut");
        prop_assert!(k == good.len() || r.is_err());
    }
}
