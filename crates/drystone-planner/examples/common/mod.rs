//! Shared helpers of the examples: a tiny binary-PLY reader, the fixture manifest loader
//! and a synthetic fallback stone generator (used only when fixtures/stones is absent).

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use drystone_planner::mesh::StoneMesh;
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d_f64::math::Vector;

/// One stone of a fixture set.
pub struct FixtureStone {
    pub id: String,
    pub mesh: StoneMesh,
    pub density: f64,
}

/// Reads a binary little-endian PLY with `float x,y,z` vertices and `list uchar int`
/// faces (triangles only).
pub fn read_ply(path: &Path) -> Result<StoneMesh, String> {
    let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let end = data
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or_else(|| format!("{}: no end_header", path.display()))?;
    let header = std::str::from_utf8(&data[..end]).map_err(|e| e.to_string())?;
    let mut nv = 0usize;
    let mut nf = 0usize;
    let mut vprops = 0usize;
    let mut in_vertex = false;
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, ..] if *f != "binary_little_endian" => {
                return Err(format!("{}: format {f} unsupported", path.display()));
            }
            ["element", "vertex", n] => {
                nv = n.parse().map_err(|_| "bad vertex count")?;
                in_vertex = true;
            }
            ["element", "face", n] => {
                nf = n.parse().map_err(|_| "bad face count")?;
                in_vertex = false;
            }
            ["property", "float", _] if in_vertex => vprops += 1,
            ["property", t, _] if in_vertex => {
                return Err(format!(
                    "{}: vertex property type {t} unsupported",
                    path.display()
                ));
            }
            _ => {}
        }
    }
    let mut off = end + 11;
    let f32_at = |o: usize| -> Result<f32, String> {
        data.get(o..o + 4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| "truncated".to_string())
    };
    let mut vertices = Vec::with_capacity(nv);
    for _ in 0..nv {
        vertices.push(Point3::new(
            f32_at(off)? as f64,
            f32_at(off + 4)? as f64,
            f32_at(off + 8)? as f64,
        ));
        off += 4 * vprops;
    }
    let mut triangles = Vec::with_capacity(nf);
    for _ in 0..nf {
        let n = *data.get(off).ok_or("truncated faces")? as usize;
        off += 1;
        let mut idx = Vec::with_capacity(n);
        for k in 0..n {
            let b = data
                .get(off + 4 * k..off + 4 * k + 4)
                .ok_or("truncated faces")?;
            idx.push(i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u32);
        }
        off += 4 * n;
        for k in 1..n.saturating_sub(1) {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    StoneMesh::new(vertices, triangles).map_err(|e| e.to_string())
}

/// The fixture directory `fixtures/stones/<set>` of the workspace.
pub fn fixture_dir(set: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/stones")
        .join(set)
}

/// Loads a fixture set, or `None` if its manifest is absent.
pub fn load_fixture_set(set: &str) -> Option<Result<Vec<FixtureStone>, String>> {
    let dir = fixture_dir(set);
    let manifest = std::fs::read_to_string(dir.join("manifest.json")).ok()?;
    Some((|| {
        let v: serde_json::Value = serde_json::from_str(&manifest).map_err(|e| e.to_string())?;
        let arr = v.as_array().ok_or("manifest is not an array")?;
        let mut out = Vec::new();
        for e in arr {
            let id = e["id"].as_str().ok_or("entry without id")?.to_string();
            let file = e["file"].as_str().ok_or("entry without file")?;
            let density = e["density_kg_m3"].as_f64().unwrap_or(2700.0);
            let mesh = read_ply(&dir.join(file))?;
            out.push(FixtureStone { id, mesh, density });
        }
        Ok(out)
    })())
}

/// A synthetic irregular stone: convex hull of a noisy ellipsoid with extents
/// `extents`, with its top and bottom clipped flat by `clip` (fraction of the half height).
pub fn synthetic_stone(rng: &mut ChaCha8Rng, extents: Vector3<f64>, clip: f64) -> StoneMesh {
    let h = extents / 2.0;
    let mut pts = Vec::new();
    for _ in 0..300 {
        let d = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm() > 1e-3 && v.norm() <= 1.0 {
                break v.normalize();
            }
        };
        let r = rng.random_range(0.85..1.0);
        let mut p = Vector3::new(d.x * h.x, d.y * h.y, d.z * h.z) * r;
        p.z = p.z.clamp(-clip * h.z, clip * h.z);
        pts.push(Vector::new(p.x, p.y, p.z));
    }
    let (v, t) = rapier3d_f64::parry::transformation::convex_hull(&pts);
    StoneMesh::new(v.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect(), t)
        .expect("hull is a valid mesh")
}

/// Six hand-sized synthetic limestones (fallback when the fixture set is missing).
pub fn synthetic_limestones(seed: u64) -> Vec<FixtureStone> {
    use rand::SeedableRng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..6)
        .map(|i| {
            let e = Vector3::new(
                rng.random_range(0.10..0.16),
                rng.random_range(0.08..0.12),
                rng.random_range(0.04..0.07),
            );
            FixtureStone {
                id: format!("syn{i:03}"),
                mesh: synthetic_stone(&mut rng, e, 0.7),
                density: 2700.0,
            }
        })
        .collect()
}
