//! Replays a grasp-planning request dumped by the missions (`MISSION_SIM_DUMP_GRASP=DIR`)
//! with grasp2jaw's coupled and static closing models, and with the pick cloud's ground
//! treatment varied; writes the pick planning cloud as PLY next to the dump.
//!
//! ```text
//! cargo run --release -p mission-sim --example grasp_replay -- DIR/grasp-000.json [--samples N]
//! ```

use std::io::Write;

use grasp2jaw::{
    Gripper, ObjectModel, PlanRequest, Plane, PlannerParams, SiteInputs, build_planning_cloud,
};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

fn pts(v: &Value) -> Vec<Point3<f64>> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| {
                    let p = p.as_array()?;
                    Some(Point3::new(p[0].as_f64()?, p[1].as_f64()?, p[2].as_f64()?))
                })
                .collect()
        })
        .unwrap_or_default()
}

fn pose(v: &Value) -> Isometry3<f64> {
    let a: Vec<f64> = v
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    Isometry3::from_parts(
        Translation3::new(a[0], a[1], a[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(a[6], a[3], a[4], a[5])),
    )
}

struct SiteData {
    map: Vec<Point3<f64>>,
    models: Vec<Vec<Point3<f64>>>,
    ground: Option<Plane>,
    t: Isometry3<f64>,
}

fn site(v: &Value) -> SiteData {
    let ground = v["ground"].as_array().map(|g| {
        let f: Vec<f64> = g.iter().filter_map(Value::as_f64).collect();
        Plane {
            normal: Vector3::new(f[0], f[1], f[2]),
            offset: f[3],
        }
    });
    SiteData {
        map: pts(&v["map"]),
        models: v["models"]
            .as_array()
            .map(|a| a.iter().map(pts).collect())
            .unwrap_or_default(),
        ground,
        t: pose(&v["t_map_object"]),
    }
}

fn write_ply(path: &std::path::Path, groups: &[(&[Point3<f64>], [u8; 3])]) -> std::io::Result<()> {
    let n: usize = groups.iter().map(|g| g.0.len()).sum();
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header"
    )?;
    for (g, c) in groups {
        for p in *g {
            writeln!(f, "{} {} {} {} {} {}", p.x, p.y, p.z, c[0], c[1], c[2])?;
        }
    }
    Ok(())
}

/// Plans one request and prints its outcome and funnel counts on one line.
fn replay(
    name: &str,
    g: &Gripper,
    p: &PlannerParams,
    object: &ObjectModel,
    pick: SiteInputs<'_>,
    place: SiteInputs<'_>,
) -> Result<(), Box<dyn std::error::Error>> {
    let plan = grasp2jaw::plan_grasps(
        g,
        p,
        &PlanRequest {
            object,
            pick,
            place,
        },
    )?;
    let s = &plan.stats;
    println!(
        "{name:32}: {:?}, grasps {}, hypotheses {}, antipodal {}, force closure {}, free at pick {}",
        plan.no_grasp,
        plan.grasps.len(),
        s.hypotheses,
        s.antipodal,
        s.force_closure,
        s.free_at_pick
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args
        .first()
        .ok_or("usage: grasp_replay FILE.json [--samples N]")?;
    let samples = args
        .iter()
        .position(|a| a == "--samples")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(300usize);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(file)?)?;
    let verts = pts(&v["vertices"]);
    let tris: Vec<[u32; 3]> = v["triangles"]
        .as_array()
        .ok_or("triangles")?
        .iter()
        .filter_map(|t| {
            let t = t.as_array()?;
            Some([
                t[0].as_u64()? as u32,
                t[1].as_u64()? as u32,
                t[2].as_u64()? as u32,
            ])
        })
        .collect();
    let mut object = ObjectModel::new(verts, tris, 0.03, 1)?;
    if let Some(m) = v["mass"].as_f64() {
        object = object.with_mass(m)?;
    }
    let pick = site(&v["pick"]);
    let place = site(&v["place"]);
    println!("dumped reason: {}", v["reason"]);
    let g = Gripper::heap();
    let base = PlannerParams {
        num_samples: samples,
        ..PlannerParams::default()
    };
    // the pick cloud as the planner builds it (no constraint plane at the pick)
    let mut cp = base.cloud.clone();
    cp.constraint_plane = false;
    fn mk(s: &SiteData) -> SiteInputs<'_> {
        SiteInputs {
            map: &s.map,
            models: &s.models,
            ground: s.ground,
            t_map_object: s.t,
        }
    }
    let pc = build_planning_cloud(&object, &mk(&pick), g.max_aperture(), &cp)?;
    let out = std::path::Path::new(file).with_extension("pick.ply");
    let ground_pts: Vec<Point3<f64>> = pc
        .env_points
        .iter()
        .zip(&pc.env_sources)
        .filter(|(_, s)| matches!(s, grasp2jaw::PointSource::Ground))
        .map(|(p, _)| *p)
        .collect();
    let map_pts: Vec<Point3<f64>> = pc
        .env_points
        .iter()
        .zip(&pc.env_sources)
        .filter(|(_, s)| !matches!(s, grasp2jaw::PointSource::Ground))
        .map(|(p, _)| *p)
        .collect();
    write_ply(
        &out,
        &[
            (&pc.target_points, [255, 60, 60]),
            (&map_pts, [200, 200, 200]),
            (&ground_pts, [60, 120, 255]),
        ],
    )?;
    let low = pc
        .target_points
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let under = ground_pts
        .iter()
        .filter(|p| {
            pc.target_points
                .iter()
                .any(|q| (q.xy() - p.xy()).norm() < 0.05)
        })
        .count();
    println!(
        "pick cloud: {} target, {} map, {} ground-fill points ({} under the object footprint), object bottom z {:.3}, ground {:?}; written {}",
        pc.target_points.len(),
        map_pts.len(),
        ground_pts.len(),
        under,
        low,
        pick.ground,
        out.display()
    );
    // signed distance of the map's points to the model at the pick (nearest target point,
    // along its normal): stone points the model does not explain become obstacles
    let mut hist = [0usize; 8];
    let edges = [-0.3, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1];
    for p in &pick.map {
        let Some((q, n)) = pc
            .target_points
            .iter()
            .zip(&pc.target_normals)
            .min_by(|a, b| (a.0 - p).norm().total_cmp(&(b.0 - p).norm()))
        else {
            continue;
        };
        if (q - p).norm() > 0.3 {
            continue;
        }
        let d = (p - q).dot(n);
        let k = edges.iter().rposition(|e| d >= *e).unwrap_or(0);
        hist[k] += 1;
    }
    println!("map points within 0.3 m of the model, signed distance bins from {edges:?}: {hist:?}");
    let cleaned = mission_sim::field::without_object_points(&pick.map, &object, &pick.t, 0.02);
    println!(
        "object's own points (inside or < 2 cm outside the model): {} of {} map points",
        pick.map.len() - cleaned.len(),
        pick.map.len()
    );
    let pick_clean = SiteData {
        map: cleaned,
        models: pick.models.clone(),
        ground: pick.ground,
        t: pick.t,
    };
    for (name, coupled, clean, ground) in [
        ("coupled, map cleaned", true, true, true),
        ("static, map cleaned", false, true, true),
        ("coupled, cleaned, no ground", true, true, false),
    ] {
        let mut p = base.clone();
        p.coupled_closing = coupled;
        let mut pk = mk(if clean { &pick_clean } else { &pick });
        let mut pl = mk(&place);
        if !ground {
            pk.ground = None;
            pl.ground = None;
        }
        replay(name, &g, &p, &object, pk, pl)?;
    }
    for (name, coupled, fill, ground) in [
        ("coupled", true, true, true),
        ("static", false, true, true),
        ("coupled, no ground fill", true, false, true),
        ("coupled, no pick ground plane", true, true, false),
        ("coupled, neither", true, false, false),
    ] {
        let mut p = base.clone();
        p.coupled_closing = coupled;
        p.cloud.ground_fill = fill;
        let mut pk = mk(&pick);
        let mut pl = mk(&place);
        if !ground {
            pk.ground = None;
            pl.ground = None;
        }
        replay(name, &g, &p, &object, pk, pl)?;
    }
    Ok(())
}
