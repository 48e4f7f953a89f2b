//! Which environment points make the pick-collision test reject grasps, for a grasp request
//! dumped by the missions (`MISSION_SIM_DUMP_GRASP=DIR`, JSON: object mesh, pick site).
//!
//! ```text
//! cargo run --release -p grasp2jaw --example pick_collision_diag -- DIR/grasp-000.json [more.json ...]
//! ```
//!
//! The grasps are planned with no environment at all (place = pick pose, empty map), then
//! each one's stroke / closing / ground-plane tests are repeated against the pick site's
//! planning cloud and against parts of it: points low above the ground plane (terrain),
//! points near the object model, the rest (neighbours). Prints one line per request.

use grasp2jaw::{
    Gripper, ObjectModel, PlanRequest, Plane, PlannerParams, PointGrid, SiteInputs,
    closing_clears_plane, closing_is_free, stroke_is_free,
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

fn pose(v: &Value) -> Option<Isometry3<f64>> {
    let a: Vec<f64> = v.as_array()?.iter().filter_map(Value::as_f64).collect();
    (a.len() == 7).then(|| {
        Isometry3::from_parts(
            Translation3::new(a[0], a[1], a[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(a[6], a[3], a[4], a[5])),
        )
    })
}

fn one(file: &str, samples: usize) -> Result<(), Box<dyn std::error::Error>> {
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
    let object = ObjectModel::new(verts, tris, 0.04, 1)?;
    let pick = &v["pick"];
    let map = pts(&pick["map"]);
    let ground = pick["ground"].as_array().and_then(|g| {
        let f: Vec<f64> = g.iter().filter_map(Value::as_f64).collect();
        (f.len() == 4).then(|| Plane {
            normal: Vector3::new(f[0], f[1], f[2]),
            offset: f[3],
        })
    });
    let t = pose(&pick["t_map_object"]).ok_or("t_map_object")?;
    let g = Gripper::heap();
    let params = PlannerParams {
        num_samples: samples,
        ..PlannerParams::default()
    };
    let empty = SiteInputs {
        map: &[],
        models: &[],
        ground,
        t_map_object: t,
    };
    let plan = grasp2jaw::plan_grasps(
        &g,
        &params,
        &PlanRequest {
            object: &object,
            pick: empty,
            place: empty,
        },
    )?;
    let site = SiteInputs { map: &map, ..empty };
    let env = grasp2jaw::plan::pick_site_points(&object, &site, g.max_aperture(), &params.cloud)?;
    let surf: Vec<Point3<f64>> = object.points().iter().map(|p| t * p).collect();
    let near_obj = |p: &Point3<f64>, r: f64| surf.iter().any(|q| (q - p).norm() < r);
    let h = |p: &Point3<f64>| ground.map(|pl| pl.distance(p)).unwrap_or(f64::INFINITY);
    let terrain: Vec<Point3<f64>> = env.iter().filter(|p| h(p) < 0.1).copied().collect();
    let above: Vec<Point3<f64>> = env.iter().filter(|p| h(p) >= 0.1).copied().collect();
    let inv = t.inverse();
    let inside: Vec<Point3<f64>> = env
        .iter()
        .filter(|p| object.contains(&(inv * **p)))
        .copied()
        .collect();
    let close: Vec<Point3<f64>> = above
        .iter()
        .filter(|p| near_obj(p, 0.15) && !object.contains(&(inv * **p)))
        .copied()
        .collect();
    let far: Vec<Point3<f64>> = above
        .iter()
        .filter(|p| !near_obj(p, 0.15))
        .copied()
        .collect();
    let cell = params.grid_cell;
    let grids = [
        ("all", PointGrid::new(&env, cell)),
        ("terrain<0.1", PointGrid::new(&terrain, cell)),
        ("inside", PointGrid::new(&inside, cell)),
        ("near<0.15 outside", PointGrid::new(&close, cell)),
        ("far", PointGrid::new(&far, cell)),
    ];
    let mut counts = [[0usize; 2]; 5];
    let mut plane_rej = 0;
    for gr in &plan.grasps {
        let p = gr.t_map_tcp_pick;
        if let Some(pl) = ground
            && !closing_clears_plane(&g, &p, gr.opening_angle, gr.contact_angles, &pl)
        {
            plane_rej += 1;
        }
        for (k, (_, grid)) in grids.iter().enumerate() {
            if !stroke_is_free(&g, grid, &p, gr.opening_angle, gr.travel) {
                counts[k][0] += 1;
            } else if !closing_is_free(&g, grid, &p, gr.opening_angle, gr.contact_angles) {
                counts[k][1] += 1;
            }
        }
    }
    if std::env::var("DIAG_POINTS").is_ok() {
        // the near-outside points that block closings: distance to the model, height
        let mut hits = vec![0usize; close.len()];
        for gr in &plan.grasps {
            let p = gr.t_map_tcp_pick;
            for (i, q) in close.iter().enumerate() {
                let one = PointGrid::new(&[*q], cell);
                if !closing_is_free(&g, &one, &p, gr.opening_angle, gr.contact_angles) {
                    hits[i] += 1;
                }
            }
        }
        for (i, q) in close.iter().enumerate() {
            if hits[i] > 0 {
                let d = surf
                    .iter()
                    .map(|s| (s - q).norm())
                    .fold(f64::INFINITY, f64::min);
                println!(
                    "  point {:.2} {:.2} {:.2}: blocks {} closings, {:.3} m from the model, {:.3} m above the plane",
                    q.x,
                    q.y,
                    q.z,
                    hits[i],
                    d,
                    h(q)
                );
            }
        }
    }
    // free grasps when the points inside the model and those within `band` of it are dropped
    for band in [0.0, 0.05, 0.075, 0.1] {
        let kept: Vec<Point3<f64>> = env
            .iter()
            .filter(|p| !object.contains(&(inv * **p)) && !near_obj(p, band))
            .copied()
            .collect();
        let grid = PointGrid::new(&kept, cell);
        let free = plan
            .grasps
            .iter()
            .filter(|gr| {
                let p = gr.t_map_tcp_pick;
                stroke_is_free(&g, &grid, &p, gr.opening_angle, gr.travel)
                    && closing_is_free(&g, &grid, &p, gr.opening_angle, gr.contact_angles)
                    && ground.is_none_or(|pl| {
                        closing_clears_plane(&g, &p, gr.opening_angle, gr.contact_angles, &pl)
                    })
            })
            .count();
        print!(" [outside, band {band}: {free} free]");
    }
    let obj_low = surf.iter().map(h).fold(f64::INFINITY, f64::min);
    print!(
        "{file}: {} ({:?} no env: {} grasps), env {} (terrain {}, inside {}, near {}, far {}), object bottom {:.3} above plane; plane rejects {plane_rej};",
        v["reason"],
        plan.no_grasp,
        plan.grasps.len(),
        env.len(),
        terrain.len(),
        inside.len(),
        close.len(),
        far.len(),
        obj_low
    );
    for (k, (name, _)) in grids.iter().enumerate() {
        print!(" {name}: stroke {} closing {};", counts[k][0], counts[k][1]);
    }
    println!();
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut samples = 600usize;
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--samples" {
            samples = args
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or("--samples N")?;
        } else {
            files.push(a);
        }
    }
    if files.is_empty() {
        return Err("usage: pick_collision_diag FILE.json [...] [--samples N]".into());
    }
    for f in &files {
        if let Err(e) = one(f, samples) {
            println!("{f}: error {e}");
        }
    }
    Ok(())
}
