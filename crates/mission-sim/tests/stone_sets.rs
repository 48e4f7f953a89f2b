//! The committed stone sets under `fixtures/stones/` load, are valid, and match what the
//! generator produces today.

use mission_sim::mesh::Mesh;
use mission_sim::stones::{StoneSetSpec, fixtures_dir, load_set, read_manifest};

fn check_set(spec: &StoneSetSpec, mass_lo: f64, mass_hi: f64, min_count: usize) {
    let dir = fixtures_dir().join(spec.name);
    let loaded = load_set(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    assert!(
        loaded.len() >= min_count,
        "{}: only {} stones",
        spec.name,
        loaded.len()
    );
    let regenerated = spec.generate().unwrap();
    let mut convexities = Vec::new();
    assert_eq!(loaded.len(), regenerated.len());
    for ((entry, stone), (gen_entry, gen_stone)) in loaded.iter().zip(&regenerated) {
        let id = &entry.id;
        // mesh validity
        let topo = stone.mesh.topology();
        assert!(topo.is_closed_oriented_manifold(), "{id}: {topo:?}");
        assert_eq!(topo.euler, 2, "{id}");
        let nt = stone.mesh.triangles.len();
        assert!((1000..=3000).contains(&nt), "{id}: {nt} triangles");
        // manifest vs mesh recomputation
        assert!(
            entry.mass_kg >= mass_lo * 0.999 && entry.mass_kg <= mass_hi * 1.001,
            "{id}"
        );
        let rel = (stone.mass.mass - entry.mass_kg).abs() / entry.mass_kg;
        assert!(
            rel < 1e-9,
            "{id}: manifest mass {} vs mesh {}",
            entry.mass_kg,
            stone.mass.mass
        );
        assert!(
            stone.mass.com.coords.norm() < 1e-5,
            "{id}: CoM not at origin"
        );
        let di = (stone.mass.inertia_com - entry.inertia()).norm() / entry.inertia().norm();
        assert!(di < 1e-9, "{id}: inertia mismatch {di:e}");
        // regeneration gives the same stone (up to f32 storage)
        assert_eq!(entry.id, gen_entry.id);
        assert_eq!(
            stone.mesh.triangles, gen_stone.mesh.triangles,
            "{id}: topology differs"
        );
        let dv = stone
            .mesh
            .vertices
            .iter()
            .zip(&gen_stone.mesh.vertices)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        let scale = entry.principal_extents_m[0];
        assert!(
            dv < 1e-6 * scale,
            "{id}: regenerated vertices differ by {dv:e} m"
        );
        assert!(
            (gen_entry.mass_kg - entry.mass_kg).abs() < 1e-6 * entry.mass_kg,
            "{id}"
        );
        // irregular: noticeably non-convex
        let c = stone.convexity().unwrap();
        assert!(c < 0.975, "{id}: volume/hull = {c:.3}, too convex");
        convexities.push(c);
    }
    convexities.sort_by(f64::total_cmp);
    let median = convexities[convexities.len() / 2];
    assert!(
        median < 0.96,
        "{}: median volume/hull {median:.3}",
        spec.name
    );
    let masses: Vec<f64> = loaded.iter().map(|(e, _)| e.mass_kg).collect();
    let lo = masses.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = masses.iter().cloned().fold(0.0, f64::max);
    assert!((lo - mass_lo).abs() < 1e-3 * mass_lo && (hi - mass_hi).abs() < 1e-3 * mass_hi);
}

#[test]
fn boulders_fixture_is_valid_and_reproducible() {
    check_set(&StoneSetSpec::boulders(), 230.0, 2425.0, 60);
}

#[test]
fn limestones_fixture_is_valid_and_reproducible() {
    check_set(&StoneSetSpec::limestones(), 0.2, 1.5, 12);
}

#[test]
fn bedded_limestones_fixture_is_valid_and_reproducible() {
    check_set(&StoneSetSpec::limestones_bedded(), 0.2, 1.5, 12);
}

#[test]
fn shapes_are_varied() {
    // elongated and flat stones both occur in the boulder set
    let m = read_manifest(&fixtures_dir().join("boulders")).unwrap();
    let elongated = m
        .iter()
        .filter(|e| e.principal_extents_m[1] / e.principal_extents_m[0] < 0.7)
        .count();
    let flat = m
        .iter()
        .filter(|e| e.principal_extents_m[2] / e.principal_extents_m[1] < 0.7)
        .count();
    assert!(
        elongated >= 5 && flat >= 5,
        "elongated {elongated}, flat {flat}"
    );
}

#[test]
fn ply_files_are_binary_little_endian_with_the_shared_header() {
    let dir = fixtures_dir().join("limestones");
    let bytes = std::fs::read(dir.join("l000.ply")).unwrap();
    let text = String::from_utf8_lossy(&bytes[..300]);
    assert!(text.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(text.contains("property float x\nproperty float y\nproperty float z\n"));
    assert!(text.contains("property list uchar int vertex_indices\nend_header\n"));
    assert!(Mesh::from_ply_bytes(&bytes, "l000").is_ok());
}
