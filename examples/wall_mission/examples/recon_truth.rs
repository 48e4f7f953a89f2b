//! How far is a spin-scan reconstruction from the stone it was made of? Reads scans dumped
//! by `WALL_MISSION_DUMP_SCAN=DIR wall_mission ...` (`DIR/scan-NNN.json`: the scan in the
//! TCP frame, the gripper boxes, and, for diagnosis only, the simulator's exact mesh of the
//! carried stone in the same frame), reconstructs each with the mission's pipeline and with
//! variants, and prints per variant: volume error against the true mesh, the signed mean
//! offset of the reconstruction's surface from the true one (positive = outside), the
//! Hausdorff distance both ways (sampled), the triangle count, and the same offsets split
//! into the part near the gripper boxes (the filled holes) and the rest. The raw scan's
//! offset from the truth (the noise model) is printed first.
//!
//! `cargo run --release -p wall_mission --example recon_truth -- DIR/scan-*.json`
//!
//! The reference is the convex hull of the exact mesh (what the site's ray casts hit with the
//! mission's default `Decomposition::ConvexHull`), or, with `RECON_TRUTH_EXACT=1`, the
//! exact mesh itself.
//!
//! The truth is used here for measurement only; the mission never reads it.

use mission_sim::mesh::Mesh;
use nalgebra::{Point3, Vector3};
use wall_mission::{
    ReconSettings, gripper_hole_fill, hull_halfspaces, points_from_json, reconstruct_with,
};

struct Truth {
    mesh: Mesh,
    samples: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    tree: icp_slam::PointTree,
    volume: f64,
}

/// Surface samples about `spacing` apart with the triangle's outward normal.
fn oriented_samples(m: &Mesh, spacing: f64) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let (mut p, mut n) = (Vec::new(), Vec::new());
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.vertices[i as usize]);
        let cr = (b - a).cross(&(c - a));
        let area = 0.5 * cr.norm();
        let Some(nn) = cr.try_normalize(1e-15) else {
            continue;
        };
        let k = (((area / (spacing * spacing)).ceil().sqrt()).ceil() as usize).max(1);
        for i in 0..k {
            for j in 0..k - i {
                let u = (i as f64 + 1.0 / 3.0) / k as f64;
                let v = (j as f64 + 1.0 / 3.0) / k as f64;
                p.push(a + (b - a) * u + (c - a) * v);
                n.push(nn);
            }
        }
    }
    (p, n)
}

fn truth_of(v: &serde_json::Value) -> Option<Truth> {
    let t = &v["truth_tcp"];
    let vertices = points_from_json(&t["vertices"]);
    let triangles: Vec<[u32; 3]> = t["triangles"]
        .as_array()?
        .iter()
        .filter_map(|x| {
            let c: Vec<u32> = x
                .as_array()?
                .iter()
                .filter_map(|y| y.as_u64())
                .map(|y| y as u32)
                .collect();
            (c.len() == 3).then(|| [c[0], c[1], c[2]])
        })
        .collect();
    let mesh = Mesh::new(vertices, triangles).ok()?;
    // the site senses (and simulates) a stone by its collider: with the mission's default
    // `Decomposition::ConvexHull` that is the exact mesh's convex hull
    let mesh = if std::env::var("RECON_TRUTH_EXACT").is_ok() {
        mesh
    } else {
        Mesh::convex_hull(&mesh.vertices).ok()?
    };
    let volume = mesh.mass_properties(1.0).ok()?.volume;
    let (samples, normals) = oriented_samples(&mesh, 0.005);
    let tree = icp_slam::PointTree::new(&samples).ok()?;
    Some(Truth {
        mesh,
        samples,
        normals,
        tree,
        volume,
    })
}

/// Signed offsets of `pts` from the true surface (positive outside).
fn signed(tr: &Truth, pts: &[Point3<f64>]) -> Vec<f64> {
    pts.iter()
        .map(|p| {
            let (i, d2) = tr.tree.nearest(p);
            d2.sqrt() * tr.normals[i].dot(&(p - tr.samples[i])).signum()
        })
        .collect()
}

/// Where the reconstruction lies more than 3 cm outside the truth: the share of its
/// surface, and of that share the parts farther than 6 cm from every scan point (not
/// measured, made up by the implicit surface), outside the scan's convex hull by more than
/// 1 cm, or near the gripper; and their position along the tool axis (TCP x, the spin axis) as a fraction of
/// the true stone's extent along it.
fn bulges(
    rs: &[Point3<f64>],
    off: &[f64],
    cloud: &[Point3<f64>],
    boxes: &[(Point3<f64>, Point3<f64>)],
    tr: &Truth,
) {
    let Ok(ctree) = icp_slam::PointTree::new(cloud) else {
        return;
    };
    let Ok(planes) = hull_halfspaces(cloud) else {
        return;
    };
    let outside = |p: &Point3<f64>| {
        planes
            .iter()
            .map(|(n, d)| n.dot(&p.coords) - d)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let zlo = tr
        .mesh
        .vertices
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let zhi = tr
        .mesh
        .vertices
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let idx: Vec<usize> = (0..rs.len()).filter(|&i| off[i] > 0.03).collect();
    let n = idx.len().max(1) as f64;
    let unseen = idx
        .iter()
        .filter(|&&i| ctree.nearest(&rs[i]).1.sqrt() > 0.06)
        .count() as f64;
    let out_hull = idx.iter().filter(|&&i| outside(&rs[i]) > 0.01).count() as f64;
    let near_g = idx
        .iter()
        .filter(|&&i| near_boxes(&rs[i], boxes, 0.2))
        .count() as f64;
    let mut hist = [0usize; 5];
    for &i in &idx {
        let f = ((rs[i].x - zlo) / (zhi - zlo).max(1e-9)).clamp(0.0, 0.999);
        hist[(f * 5.0) as usize] += 1;
    }
    let worst = idx.iter().map(|&i| off[i]).fold(0.0f64, f64::max);
    let worst_out = rs.iter().map(&outside).fold(f64::NEG_INFINITY, f64::max);
    println!(
        "    bulges > 3 cm: {:.1} % of the surface (max {:.3} m); of them unseen (> 6 cm from the scan) {:.0} %, outside the scan hull {:.0} %, near the gripper {:.0} %; along the tool axis TCP x (true x {zlo:+.2}..{zhi:+.2}) fifths {hist:?}; recon max outside the scan hull {worst_out:.3} m",
        100.0 * idx.len() as f64 / rs.len().max(1) as f64,
        worst,
        100.0 * unseen / n,
        100.0 * out_hull / n,
        100.0 * near_g / n,
    );
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn near_boxes(p: &Point3<f64>, boxes: &[(Point3<f64>, Point3<f64>)], near: f64) -> bool {
    boxes
        .iter()
        .any(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] - near && p[k] <= hi[k] + near))
}

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        eprintln!("usage: recon_truth SCAN.json ...");
        std::process::exit(2);
    }
    let variants: Vec<(&str, ReconSettings)> = vec![
        ("mission(old)", ReconSettings::session9()),
        ("default", ReconSettings::default()),
        (
            "cell 0.06",
            ReconSettings {
                cell: 0.06,
                ..ReconSettings::session9()
            },
        ),
        (
            "k 20",
            ReconSettings {
                k: 20,
                bandwidth: 2.0,
                ..ReconSettings::session9()
            },
        ),
        (
            "hull clip",
            ReconSettings {
                clip_to_scan_hull: true,
                ..ReconSettings::session9()
            },
        ),
        (
            "nofill",
            ReconSettings {
                fill_gripper_holes: false,
                ..ReconSettings::default()
            },
        ),
    ];
    let mut sums: Vec<Vec<(f64, f64, f64, usize)>> = vec![Vec::new(); variants.len()];
    for path in &files {
        let Ok(text) = std::fs::read_to_string(path) else {
            eprintln!("{path}: cannot read");
            continue;
        };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
            eprintln!("{path}: not JSON");
            continue;
        };
        let cloud = points_from_json(&v["points"]);
        let boxes8: Vec<[Point3<f64>; 8]> = v["gripper_boxes_tcp"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|b| <[Point3<f64>; 8]>::try_from(points_from_json(b)).ok())
                    .collect()
            })
            .unwrap_or_default();
        let boxes: Vec<_> = boxes8
            .iter()
            .map(|b| mission_sim::sensors::corner_bounds(b))
            .collect();
        let Some(tr) = truth_of(&v) else {
            eprintln!("{path}: no truth_tcp in the dump");
            continue;
        };
        let sc = signed(&tr, &cloud);
        let sd = (sc.iter().map(|x| x * x).sum::<f64>() / sc.len().max(1) as f64).sqrt();
        let far = sc.iter().filter(|x| x.abs() > 0.1).count();
        println!(
            "{path}: {} scan points, true volume {:.4} m3, {} true triangles; scan offset mean {:+.4} m, rms {:.4} m, {} points > 0.1 m off",
            cloud.len(),
            tr.volume,
            tr.mesh.triangles.len(),
            mean(&sc),
            sd,
            far
        );
        for (vi, (name, s)) in variants.iter().enumerate() {
            let t0 = std::time::Instant::now();
            let mut c = cloud.clone();
            if s.fill_gripper_holes {
                c.extend(gripper_hole_fill(&cloud, &boxes8, s.cell, s.cell, 0.2));
            }
            match reconstruct_with(&c, s) {
                Ok((m, mp)) => {
                    let (rs, _) = oriented_samples(&m, 0.01);
                    let off = signed(&tr, &rs);
                    let rtree = icp_slam::PointTree::new(&rs).ok();
                    let back = rtree
                        .map(|t| {
                            tr.samples
                                .iter()
                                .map(|p| t.nearest(p).1.sqrt())
                                .fold(0.0, f64::max)
                        })
                        .unwrap_or(f64::NAN);
                    let h_fwd = off.iter().map(|x| x.abs()).fold(0.0, f64::max);
                    let (mut o_near, mut o_rest) = (Vec::new(), Vec::new());
                    for (p, o) in rs.iter().zip(&off) {
                        if near_boxes(p, &boxes, 0.2) {
                            o_near.push(*o)
                        } else {
                            o_rest.push(*o)
                        }
                    }
                    let dv = mp.volume / tr.volume - 1.0;
                    println!(
                        "  {name:>13}: volume {:+.1} %, offset mean {:+.4} m (near gripper {:+.4}, rest {:+.4}), Hausdorff recon->true {:.3} m, true->recon {:.3} m, {} triangles, {:.2} s",
                        100.0 * dv,
                        mean(&off),
                        mean(&o_near),
                        mean(&o_rest),
                        h_fwd,
                        back,
                        m.triangles.len(),
                        t0.elapsed().as_secs_f64()
                    );
                    sums[vi].push((dv, mean(&off), h_fwd.max(back), m.triangles.len()));
                    if vi == 0 || name == &"hull clip" {
                        bulges(&rs, &off, &cloud, &boxes, &tr);
                    }
                }
                Err(e) => println!("  {name:>13}: failed: {e}"),
            }
        }
    }
    println!("summary over {} scans:", files.len());
    for (vi, (name, _)) in variants.iter().enumerate() {
        let s = &sums[vi];
        let n = s.len().max(1) as f64;
        let dvs: Vec<f64> = s.iter().map(|x| x.0).collect();
        println!(
            "  {name:>13}: {} ok, volume error mean {:+.1} % (min {:+.1}, max {:+.1}), |volume error| mean {:.1} %, offset mean {:+.4} m, Hausdorff mean {:.3} m, triangles mean {:.0}",
            s.len(),
            100.0 * mean(&dvs),
            100.0 * dvs.iter().copied().fold(f64::INFINITY, f64::min),
            100.0 * dvs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            100.0 * s.iter().map(|x| x.0.abs()).sum::<f64>() / n,
            s.iter().map(|x| x.1).sum::<f64>() / n,
            s.iter().map(|x| x.2).sum::<f64>() / n,
            s.iter().map(|x| x.3 as f64).sum::<f64>() / n,
        );
    }
}
