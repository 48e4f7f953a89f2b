//! Mass properties of the committed fixture stones against their manifests (skipped,
//! with a message, when fixtures/stones is absent).

#[path = "../examples/common/mod.rs"]
mod common;

use drystone_planner::faces::{FaceConfig, partition_faces};
use drystone_planner::mesh::{extents_in_frame, principal_frame};

#[test]
fn fixture_mass_properties_match_manifest() {
    for set in ["limestones", "boulders"] {
        let dir = common::fixture_dir(set);
        let Ok(text) = std::fs::read_to_string(dir.join("manifest.json")) else {
            eprintln!("fixtures/stones/{set} absent: skipped");
            continue;
        };
        let manifest: serde_json::Value = serde_json::from_str(&text).unwrap();
        for e in manifest.as_array().unwrap().iter().take(4) {
            let mesh = common::read_ply(&dir.join(e["file"].as_str().unwrap())).unwrap();
            let clean = mesh.cleaned(1e-9).unwrap();
            assert_eq!(clean.open_edge_count(), 0, "{} not closed", e["id"]);
            let rho = e["density_kg_m3"].as_f64().unwrap();
            let p = clean.mass_properties(rho).unwrap();
            let v = e["volume_m3"].as_f64().unwrap();
            assert!(
                (p.volume - v).abs() / v < 1e-3,
                "{}: {} vs {v}",
                e["id"],
                p.volume
            );
            let com = &e["com"];
            let scale = v.cbrt();
            for k in 0..3 {
                assert!((p.com[k] - com[k].as_f64().unwrap()).abs() < 1e-3 * scale);
            }
            let ext = extents_in_frame(&clean, &principal_frame(&p));
            let mut mine = [ext.x, ext.y, ext.z];
            let mut theirs: Vec<f64> = e["principal_extents_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            mine.sort_by(f64::total_cmp);
            theirs.sort_by(f64::total_cmp);
            for k in 0..3 {
                // principal axes from PCA vs. inertia may differ slightly on irregular stones
                assert!((mine[k] - theirs[k]).abs() < 0.1 * theirs[2], "{}", e["id"]);
            }
            let faces = partition_faces(&clean, &FaceConfig::default()).unwrap();
            assert!(
                faces.faces.len() >= 4,
                "{}: {} faces",
                e["id"],
                faces.faces.len()
            );
            assert!(!faces.edges.is_empty());
        }
    }
}
