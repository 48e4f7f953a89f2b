//! Why does pcseg's reconstruction of a spin scan come out open? Reads a scan dumped by
//! `WALL_MISSION_DUMP_SCAN=DIR wall_mission ...` (`DIR/scan-NNN.json`, TCP frame), runs
//! the mission's reconstruction step by step and reports the open edges: how many, and
//! where they lie (at the border of the reconstruction grid, i.e. the implicit surface runs
//! out of the box through a hole in the scan, or inside it).
//!
//! `cargo run --release -p wall_mission --example recon_probe -- DIR/scan-000.json [cell]`

use mission_sim::mesh::Mesh;
use nalgebra::{Point3, Vector3};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: recon_probe SCAN.json [cell]");
        std::process::exit(2);
    };
    let cell: f64 = args.get(1).and_then(|c| c.parse().ok()).unwrap_or(0.04);
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    let v: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    let pts = wall_mission::points_from_json(&v["points"]);
    println!("{path}: {} points, cell {cell} m", pts.len());
    let (lo, hi) = bbox(&pts);
    println!("cloud box {lo:?} .. {hi:?}");
    // the mission's pipeline
    let (thin, _) = pcseg::filters::voxel_grid(&pts, cell * 0.5, 1).expect("voxel grid");
    let nrm = pcseg::normals::estimate_normals(
        &thin,
        &pcseg::normals::NormalParams {
            neighbourhood: pcseg::normals::Neighbourhood::Knn(16),
            orientation: pcseg::normals::Orientation::Outward,
        },
    )
    .expect("normals");
    // how many normals point towards the centroid (a wrongly oriented patch flips the sign
    // of the implicit function locally)
    let c = pcseg::centroid(&thin);
    let inward = thin
        .iter()
        .zip(&nrm.normals)
        .filter(|(p, n)| n.dot(&(*p - c)) < 0.0)
        .count();
    println!(
        "thinned {} points; normals pointing towards the centroid: {inward}",
        thin.len()
    );
    // angular coverage of the scan seen from the centroid: empty direction bins are holes
    let bins = 24usize;
    let mut hit = vec![false; bins * bins / 2];
    for p in &thin {
        let d = (p - c).normalize();
        let az = ((d.y.atan2(d.x) + std::f64::consts::PI) / std::f64::consts::TAU * bins as f64)
            as usize;
        let el =
            ((d.z.clamp(-1.0, 1.0).acos()) / std::f64::consts::PI * (bins / 2) as f64) as usize;
        hit[el.min(bins / 2 - 1) * bins + az.min(bins - 1)] = true;
    }
    let empty = hit.iter().filter(|h| !**h).count();
    println!(
        "direction bins (15° x 15°) without points: {empty} of {}",
        hit.len()
    );
    for (label, k, bw) in [
        ("mission k 10", 10, cell),
        ("k 20", 20, cell),
        ("k 10, bandwidth 2 cells", 10, 2.0 * cell),
    ] {
        let r = pcseg::recon::reconstruct(
            &thin,
            &nrm.normals,
            &pcseg::recon::ReconParams {
                cell,
                k,
                bandwidth: bw,
            },
        );
        let Ok(r) = r else {
            println!("{label}: error {:?}", r.err());
            continue;
        };
        let m = match Mesh::new(r.mesh.vertices.clone(), r.mesh.triangles.clone()) {
            Ok(m) => m,
            Err(e) => {
                println!("{label}: mesh {e}");
                continue;
            }
        };
        let t = m.topology();
        // open edges: at the grid border (beyond the cloud box + 2 cells) or inside
        let mut count = std::collections::HashMap::new();
        for tri in &m.triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_insert(0usize) += 1;
            }
        }
        let (mut border, mut inside) = (0, 0);
        for ((a, b), n) in &count {
            if *n != 1 {
                continue;
            }
            let mid = Point3::from(
                (m.vertices[*a as usize].coords + m.vertices[*b as usize].coords) * 0.5,
            );
            let out = (0..3).any(|i| mid[i] < lo[i] - 2.0 * cell || mid[i] > hi[i] + 2.0 * cell);
            if out {
                border += 1;
            } else {
                inside += 1;
            }
        }
        let (mlo, mhi) = bbox(&m.vertices);
        println!(
            "{label}: watertight {}, {} triangles ({} removed by cleaning), boundary edges {} (at the grid border {border}, inside {inside}), non-manifold {}, flipped {}, euler {}; mesh box {:?} .. {:?}",
            r.watertight,
            m.triangles.len(),
            r.removed_triangles,
            t.boundary_edges,
            t.non_manifold_edges,
            t.flipped_edges,
            t.euler,
            mlo - Vector3::zeros(),
            mhi
        );
    }
    // session 7: the mission's reconstruction with and without the gripper-hole fill
    let boxes = boxes_of(&v);
    for (label, fill) in [
        ("mission recon, no fill", None),
        ("fill gap 1.5 cells, near 0.12", Some((1.5, 0.12))),
        ("fill gap 1.0 cells, near 0.12", Some((1.0, 0.12))),
        ("fill gap 1.0 cells, near 0.2", Some((1.0, 0.2))),
        ("fill gap 0.75 cells, near 0.2", Some((0.75, 0.2))),
    ] {
        let mut cloud = pts.clone();
        let added = if let Some((g, near)) = fill {
            let f = wall_mission::gripper_hole_fill(&pts, &boxes, cell, g * cell, near);
            let n = f.len();
            cloud.extend(f);
            n
        } else {
            0
        };
        match wall_mission::reconstruct(&cloud, cell) {
            Ok((m, mp)) => println!(
                "{label}: watertight, {} triangles, {added} fill points, volume {:.4} m3",
                m.triangles.len(),
                mp.volume
            ),
            Err(e) => println!("{label}: {e} ({added} fill points)"),
        }
    }
}

/// The dumped gripper boxes (8 corners each, TCP frame).
fn boxes_of(v: &serde_json::Value) -> Vec<[Point3<f64>; 8]> {
    v["gripper_boxes_tcp"]
        .as_array()
        .map(|bs| {
            bs.iter()
                .filter_map(|b| wall_mission::points_from_json(b).try_into().ok())
                .collect()
        })
        .unwrap_or_default()
}

fn bbox(p: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::from(Vector3::repeat(f64::MAX));
    let mut hi = Point3::from(Vector3::repeat(f64::MIN));
    for q in p {
        lo = lo.inf(q);
        hi = hi.sup(q);
    }
    (lo, hi)
}
