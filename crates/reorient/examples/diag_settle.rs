//! Measures the reorientation planner on seeded stones and executes every planned flip in
//! rapier.
//!
//! `cargo run --release -p reorient --example plan_flips -- --stones 50 --seed 1`
//!
//! Stones come from `fixtures/stones/boulders/manifest.json` (binary PLY meshes) if it
//! exists, otherwise from `reorient::synthetic::stone` (convex, labelled "synthetic").
//! The two port adapters below are EXAMPLE ADAPTERS, not the mission's: a polyhedral
//! gripper-vs-ground/object check and an annulus/tilt reach model.

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reorient::*;

// ---------------------------------------------------------------- stone loading

type Mesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

fn read_ply(path: &Path) -> Result<Mesh, String> {
    let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let end = data
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or("no end_header")?;
    let header = std::str::from_utf8(&data[..end]).map_err(|e| e.to_string())?;
    let (mut nv, mut nf) = (0usize, 0usize);
    for l in header.lines() {
        let w: Vec<_> = l.split_whitespace().collect();
        if w.len() == 3 && w[0] == "element" {
            let n = w[2].parse().map_err(|_| "bad count")?;
            match w[1] {
                "vertex" => nv = n,
                "face" => nf = n,
                _ => {}
            }
        }
    }
    if !header.contains("binary_little_endian") {
        return Err("only binary_little_endian PLY is supported".into());
    }
    let mut p = end + 11;
    let f32_at = |p: usize| -> Result<f32, String> {
        data.get(p..p + 4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| "truncated".to_string())
    };
    let mut v = Vec::with_capacity(nv);
    for _ in 0..nv {
        v.push(Point3::new(
            f32_at(p)? as f64,
            f32_at(p + 4)? as f64,
            f32_at(p + 8)? as f64,
        ));
        p += 12;
    }
    let mut t = Vec::with_capacity(nf);
    for _ in 0..nf {
        let k = *data.get(p).ok_or("truncated")? as usize;
        p += 1;
        let mut idx = Vec::with_capacity(k);
        for _ in 0..k {
            let b = data.get(p..p + 4).ok_or("truncated")?;
            idx.push(i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u32);
            p += 4;
        }
        for j in 1..k.saturating_sub(1) {
            t.push([idx[0], idx[j], idx[j + 1]]);
        }
    }
    Ok((v, t))
}

struct Stone {
    id: String,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    density: f64,
}

fn load_boulders(over: Option<&String>) -> Option<Vec<Stone>> {
    let dir: PathBuf = match over {
        Some(d) => PathBuf::from(d),
        None => [
            env!("CARGO_MANIFEST_DIR"),
            "..",
            "..",
            "fixtures",
            "stones",
            "boulders",
        ]
        .iter()
        .collect(),
    };
    let text = std::fs::read_to_string(dir.join("manifest.json")).ok()?;
    let list: serde_json::Value = serde_json::from_str(&text).ok()?;
    let mut out = Vec::new();
    for e in list.as_array()? {
        let file = e.get("file")?.as_str()?;
        let density = e
            .get("density_kg_m3")
            .and_then(|d| d.as_f64())
            .unwrap_or(2700.0);
        match read_ply(&dir.join(file)) {
            Ok((vertices, triangles)) => out.push(Stone {
                id: e
                    .get("id")
                    .and_then(|i| i.as_str())
                    .unwrap_or(file)
                    .to_string(),
                vertices,
                triangles,
                density,
            }),
            Err(err) => eprintln!("skipping {file}: {err}"),
        }
    }
    (!out.is_empty()).then_some(out)
}

fn synthetic_stones(seed: u64, n: usize) -> Vec<Stone> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    (0..n)
        .map(|i| {
            let a = Vector3::new(
                rng.random_range(0.45..0.75),
                rng.random_range(0.35..0.55),
                rng.random_range(0.25..0.4),
            );
            let (vertices, triangles) = synthetic::stone(rng.random(), a, 0.12, 160);
            Stone {
                id: format!("syn{i:03}"),
                vertices,
                triangles,
                density: 2700.0,
            }
        })
        .collect()
}

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let q = nalgebra::Quaternion::new(
        (1.0 - u1).sqrt() * (2.0 * PI * u2).sin(),
        (1.0 - u1).sqrt() * (2.0 * PI * u2).cos(),
        u1.sqrt() * (2.0 * PI * u3).sin(),
        u1.sqrt() * (2.0 * PI * u3).cos(),
    );
    UnitQuaternion::from_quaternion(q)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pool = load_boulders(None).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let only: Option<usize> = std::env::var("ONLY").ok().and_then(|s| s.parse().ok());
    let damp: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5.0);
    let tmax: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(8.0);
    let mut cfg = SettleConfig::default();
    cfg.angular_damping = damp;
    cfg.max_time = tmax;
    if let Ok(d) = std::env::var("DT") {
        cfg.dt = 1.0 / d.parse::<f64>().unwrap();
    }
    if let Ok(d) = std::env::var("FR") {
        cfg.friction = d.parse::<f64>().unwrap();
    }
    let mut n_ok = 0;
    let mut times = vec![];
    let t = Instant::now();
    for i in 0..200 {
        let st = &pool[i % pool.len()];
        if only.is_some_and(|o| o != i) {
            let _ = random_rotation(&mut rng);
            continue;
        }
        let m = ObjectModel::new(
            st.vertices.clone(),
            st.triangles.clone(),
            st.density,
            CollisionApprox::ConvexHull,
        )
        .unwrap();
        let r = random_rotation(&mut rng);
        let ri = Isometry3::from_parts(Translation3::identity(), r);
        let start =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.05 - m.lowest_height(&ri)), r);
        let s = settle(&m, &Ground::default(), &start, &cfg).unwrap();
        if s.settled {
            n_ok += 1;
            times.push(s.sim_time);
        } else if args.iter().any(|a| a == "-v") {
            // continue longer and see
            let s2 = settle(
                &m,
                &Ground::default(),
                &s.t_world_object,
                &SettleConfig {
                    max_time: 30.0,
                    max_quenches: 0,
                    ..cfg
                },
            )
            .unwrap();
            let sup = support_on_flat(&m, &s.t_world_object, 0.0, 0.01);
            eprintln!(
                "{i} {} q {} unsettled e={:.2e} gap {:.3} contacts {} margin {:.3}; +30s: settled {} at {:.1}s, moved {:.1} deg {:.3} m",
                st.id,
                s.quenches,
                s.energy_per_kg,
                sup.gap,
                sup.contact_vertices,
                sup.margin,
                s2.settled,
                s2.sim_time,
                s2.t_world_object
                    .rotation
                    .angle_to(&s.t_world_object.rotation)
                    .to_degrees(),
                (s2.t_world_object.translation.vector - s.t_world_object.translation.vector).norm()
            );
        }
    }
    times.sort_by(f64::total_cmp);
    if times.is_empty() {
        times.push(0.0);
    }
    println!(
        "damp {damp} tmax {tmax}: settled {n_ok}/200, sim time median {:.2} p90 {:.2}; wall {:.2}s",
        times[times.len() / 2],
        times[times.len() * 9 / 10],
        t.elapsed().as_secs_f64()
    );
}
#[allow(dead_code)]
fn unused() {}
