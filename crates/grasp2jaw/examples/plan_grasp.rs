//! Plan grasps from files and print the ranked grasps and the timing split as
//! JSON.
//!
//! ```text
//! cargo run --release -p grasp2jaw --example plan_grasp -- \
//!     --object stone.ply --pick-scene pick.ply --place-scene place.ply \
//!     --poses poses.json [--samples 2000] [--top 10]
//! cargo run --release -p grasp2jaw --example plan_grasp -- --demo /tmp/g2j_demo
//! ```
//! `--demo DIR` writes a synthetic scene (binary PLYs + poses.json) to DIR
//! and then plans on those files.
//!
//! poses.json: `{"pick": {"translation": [x,y,z], "quaternion_wxyz": [w,x,y,z]},
//! "place": {...}, "ground": {"normal": [0,0,1], "point": [0,0,0]}}` (ground
//! optional). Scene PLYs: vertices with float or double x, y, z (ascii or
//! binary little endian). Object PLY: closed mesh, faces as
//! `list uchar int|uint vertex_indices`.

use grasp2jaw::synthetic::benchmark_scene;
use grasp2jaw::{Gripper, ObjectModel, PlanRequest, Plane, PlannerParams, SiteInputs, plan_grasps};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use std::io::Write;
use std::time::Instant;

type Mesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

fn read_ply(path: &str) -> Result<Mesh, String> {
    let data = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let end = data
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or(format!("{path}: no end_header"))?
        + 11;
    let header = String::from_utf8_lossy(&data[..end]).to_string();
    let mut binary = false;
    let mut elems: Vec<(String, usize, Vec<Vec<String>>)> = Vec::new();
    for line in header.lines() {
        let t: Vec<String> = line.split_whitespace().map(String::from).collect();
        match t.first().map(String::as_str) {
            Some("format") => {
                binary = match t.get(1).map(String::as_str) {
                    Some("binary_little_endian") => true,
                    Some("ascii") => false,
                    other => return Err(format!("{path}: unsupported format {other:?}")),
                }
            }
            Some("element") if t.len() == 3 => elems.push((
                t[1].clone(),
                t[2].parse().map_err(|_| format!("{path}: bad count"))?,
                Vec::new(),
            )),
            Some("property") => elems
                .last_mut()
                .ok_or(format!("{path}: property before element"))?
                .2
                .push(t[1..].to_vec()),
            _ => {}
        }
    }
    let size = |ty: &str| -> Result<usize, String> {
        Ok(match ty {
            "char" | "uchar" | "int8" | "uint8" => 1,
            "short" | "ushort" | "int16" | "uint16" => 2,
            "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
            "double" | "float64" => 8,
            _ => return Err(format!("{path}: unknown type {ty}")),
        })
    };
    let mut verts = Vec::new();
    let mut faces = Vec::new();
    let body = &data[end..];
    let mut pos = 0usize;
    let mut words = std::str::from_utf8(body).unwrap_or("").split_whitespace();
    let mut read = |ty: &str| -> Result<f64, String> {
        if binary {
            let n = size(ty)?;
            let b = body.get(pos..pos + n).ok_or(format!("{path}: truncated"))?;
            pos += n;
            Ok(match ty {
                "char" | "int8" => b[0] as i8 as f64,
                "uchar" | "uint8" => b[0] as f64,
                "short" | "int16" => i16::from_le_bytes([b[0], b[1]]) as f64,
                "ushort" | "uint16" => u16::from_le_bytes([b[0], b[1]]) as f64,
                "int" | "int32" => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                "uint" | "uint32" => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                "float" | "float32" => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                _ => f64::from_le_bytes(b.try_into().map_err(|_| "bad double")?),
            })
        } else {
            words
                .next()
                .ok_or(format!("{path}: truncated"))?
                .parse()
                .map_err(|_| format!("{path}: bad number"))
        }
    };
    for (name, count, props) in &elems {
        for _ in 0..*count {
            let mut xyz = [0.0; 3];
            for p in props {
                if p[0] == "list" {
                    let n = read(&p[1])? as usize;
                    let idx: Vec<u32> = (0..n)
                        .map(|_| read(&p[2]).map(|v| v as u32))
                        .collect::<Result<_, _>>()?;
                    if name == "face" {
                        for k in 1..n.saturating_sub(1) {
                            faces.push([idx[0], idx[k], idx[k + 1]]);
                        }
                    }
                } else {
                    let v = read(&p[0])?;
                    if name == "vertex" {
                        match p[1].as_str() {
                            "x" => xyz[0] = v,
                            "y" => xyz[1] = v,
                            "z" => xyz[2] = v,
                            _ => {}
                        }
                    }
                }
            }
            if name == "vertex" {
                verts.push(Point3::new(xyz[0], xyz[1], xyz[2]));
            }
        }
    }
    Ok((verts, faces))
}

fn write_ply(path: &std::path::Path, v: &[Point3<f64>], f: &[[u32; 3]]) -> std::io::Result<()> {
    let mut out = Vec::new();
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        v.len(),
        f.len()
    )?;
    for p in v {
        for c in p.iter() {
            out.extend_from_slice(&(*c as f32).to_le_bytes());
        }
    }
    for t in f {
        out.push(3);
        for i in t {
            out.extend_from_slice(&(*i as i32).to_le_bytes());
        }
    }
    std::fs::write(path, out)
}

fn pose_json(t: &Isometry3<f64>) -> Value {
    let q = t.rotation.quaternion();
    json!({"translation": t.translation.vector.as_slice(), "quaternion_wxyz": [q.w, q.i, q.j, q.k]})
}

fn parse_pose(v: &Value, name: &str) -> Result<Isometry3<f64>, String> {
    let arr = |k: &str, n: usize| -> Result<Vec<f64>, String> {
        let a: Vec<f64> = v[k]
            .as_array()
            .ok_or(format!("{name}.{k} missing"))?
            .iter()
            .map(|x| x.as_f64().ok_or(format!("{name}.{k}: not a number")))
            .collect::<Result<_, _>>()?;
        if a.len() != n {
            return Err(format!("{name}.{k}: expected {n} numbers"));
        }
        Ok(a)
    };
    let t = arr("translation", 3)?;
    let q = arr("quaternion_wxyz", 4)?;
    // Deliberately no normalization: the planner rejects non-unit rotations.
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3])),
    ))
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let (object_p, pick_p, place_p, poses_p) = if let Some(dir) = get("--demo") {
        let d = std::path::Path::new(&dir);
        std::fs::create_dir_all(d).map_err(|e| e.to_string())?;
        let ((v, f), s_pick, s_place, pick, place) = benchmark_scene(0.03, 11);
        let flat = |s: &grasp2jaw::synthetic::ClutteredSite| {
            let mut p = s.map.clone();
            for m in &s.models {
                p.extend_from_slice(m);
            }
            p
        };
        write_ply(&d.join("stone.ply"), &v, &f).map_err(|e| e.to_string())?;
        write_ply(&d.join("pick.ply"), &flat(&s_pick), &[]).map_err(|e| e.to_string())?;
        write_ply(&d.join("place.ply"), &flat(&s_place), &[]).map_err(|e| e.to_string())?;
        let poses = json!({"pick": pose_json(&pick), "place": pose_json(&place),
            "ground": {"normal": [0.0, 0.0, 1.0], "point": [0.0, 0.0, 0.0]}});
        std::fs::write(d.join("poses.json"), poses.to_string()).map_err(|e| e.to_string())?;
        let s = |n: &str| d.join(n).to_string_lossy().to_string();
        (
            s("stone.ply"),
            s("pick.ply"),
            s("place.ply"),
            s("poses.json"),
        )
    } else {
        let need = |k: &str| get(k).ok_or(format!("missing {k} (see --help in the source)"));
        (
            need("--object")?,
            need("--pick-scene")?,
            need("--place-scene")?,
            need("--poses")?,
        )
    };
    let t_io = Instant::now();
    let (v, f) = read_ply(&object_p)?;
    let (pick_pts, _) = read_ply(&pick_p)?;
    let (place_pts, _) = read_ply(&place_p)?;
    let poses: Value = serde_json::from_str(
        &std::fs::read_to_string(&poses_p).map_err(|e| format!("{poses_p}: {e}"))?,
    )
    .map_err(|e| format!("{poses_p}: {e}"))?;
    let pick = parse_pose(&poses["pick"], "pick")?;
    let place = parse_pose(&poses["place"], "place")?;
    let ground = if poses["ground"].is_object() {
        let n: Vec<f64> = serde_json::from_value(poses["ground"]["normal"].clone())
            .map_err(|e| format!("ground.normal: {e}"))?;
        let p: Vec<f64> = serde_json::from_value(poses["ground"]["point"].clone())
            .map_err(|e| format!("ground.point: {e}"))?;
        if n.len() != 3 || p.len() != 3 {
            return Err("ground.normal and ground.point need 3 numbers".into());
        }
        Some(
            Plane::new(
                Vector3::new(n[0], n[1], n[2]),
                Point3::new(p[0], p[1], p[2]),
            )
            .map_err(|e| e.to_string())?,
        )
    } else {
        None
    };
    let io_s = t_io.elapsed().as_secs_f64();

    let mut params = PlannerParams::default();
    if let Some(n) = get("--samples") {
        params.num_samples = n.parse().map_err(|_| "--samples: not a number")?;
    }
    let top: usize = get("--top").and_then(|s| s.parse().ok()).unwrap_or(10);
    let obj = ObjectModel::new(v, f, 0.02, 1).map_err(|e| e.to_string())?;
    let req = PlanRequest {
        object: &obj,
        pick: SiteInputs {
            map: &pick_pts,
            models: &[],
            ground,
            t_map_object: pick,
        },
        place: SiteInputs {
            map: &place_pts,
            models: &[],
            ground,
            t_map_object: place,
        },
    };
    let plan = plan_grasps(&Gripper::heap(), &params, &req).map_err(|e| e.to_string())?;
    let grasps: Vec<Value> = plan
        .grasps
        .iter()
        .take(top)
        .map(|g| {
            json!({
                "rank": g.rank, "stage": g.stage,
                "tcp_pick": pose_json(&g.t_map_tcp_pick),
                "tcp_place": pose_json(&g.t_map_tcp_place),
                "aperture_m": g.aperture, "opening_angle_rad": g.opening_angle,
                "cost_align_rad": g.costs.align, "cost_enclosing_m": g.costs.enclosing,
                "cost_distance_m": g.costs.distance, "epsilon": g.epsilon,
            })
        })
        .collect();
    let out = json!({
        "feasible": plan.grasps.len(),
        "no_grasp": plan.no_grasp.map(|r| format!("{r:?}")),
        "placement_direction": plan.placement_direction.as_slice(),
        "grasps": grasps,
        "stats": serde_json::to_value(plan.stats).map_err(|e| e.to_string())?,
        "timing_s": {
            "read_files": io_s,
            "cloud": plan.timings.cloud,
            "sampling": plan.timings.sampling,
            "force_closure": plan.timings.force_closure,
            "collision": plan.timings.collision,
            "ranking": plan.timings.ranking,
            "total_plan": plan.timings.total,
        }
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
    );
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("plan_grasp: {e}");
        std::process::exit(1);
    }
}
