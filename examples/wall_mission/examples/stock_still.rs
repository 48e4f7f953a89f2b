//! Does the wall mission's stock field come to rest? (diagnosis, session 30)
//!
//! ```text
//! cargo run --release -p wall_mission --example stock_still -- --seed 10 [--seconds 20]
//!     [--no-clustering] [--solver-iterations N] [--damping LIN,ANG] [--decomposition hull]
//! ```
//!
//! Builds the site as [`wall_mission::run`] does (terrain, stones laid in the stock field,
//! the 900-step settle), then steps it in 1 s windows and prints, per window, how many
//! stones moved ≥ 1 cm or turned ≥ 0.02 rad over the window (the missions' `settle_still`
//! test) and the three that moved most. Every later settle of the mission runs its whole
//! 1200-step budget while one stone is not still (session 30: every set-down of seed 10).

use mission_sim::site::{Decomposition, Site, StillParams, StoneId};
use wall_mission::{
    WallMissionConfig, default_wall_frame, lay_stock_field, target_from_mesh, wall_prism,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let mut cfg = WallMissionConfig {
        seed: value("--seed").and_then(|s| s.parse().ok()).unwrap_or(10),
        ..Default::default()
    };
    if value("--decomposition").as_deref() == Some("hull") {
        cfg.decomposition = Decomposition::ConvexHull;
    }
    let seconds: usize = value("--seconds")
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut params = cfg.site_params(cfg.seed);
    if args.iter().any(|a| a == "--no-clustering") {
        params.contact_clustering = false;
    }
    if let Some(d) = value("--damping") {
        let v: Vec<f64> = d.split(',').filter_map(|x| x.parse().ok()).collect();
        if let [l, a] = v[..] {
            params.stone_linear_damping = l;
            params.stone_angular_damping = a;
        }
    }
    let target = target_from_mesh(&wall_prism(cfg.wall, &default_wall_frame(cfg.wall[0])))
        .expect("default target");
    let wall_centre = target.t_world_wall.translation.vector;
    let mut site = Site::new(params).expect("site");
    if let Some(n) = value("--solver-iterations").and_then(|s| s.parse().ok()) {
        site.world_mut()
            .integration_parameters
            .num_solver_iterations = n;
    }
    lay_stock_field(&cfg, &mut site, &wall_centre).expect("stock field");
    let t0 = std::time::Instant::now();
    let r = site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    println!(
        "seed {} initial settle: {} steps, settled {}, {:.1} s wall",
        cfg.seed,
        r.steps,
        r.settled,
        t0.elapsed().as_secs_f64()
    );
    let n = site.stones().len();
    let still = StillParams::default();
    let poses = |s: &Site| -> Vec<_> { (0..n).map(|k| s.stone_pose(StoneId(k)).ok()).collect() };
    let start = poses(&site);
    let mut before = start.clone();
    let mut never_still = vec![true; n];
    let t1 = std::time::Instant::now();
    for w in 0..seconds {
        for _ in 0..still.window_steps {
            site.step();
        }
        let now = poses(&site);
        let mut moves: Vec<(usize, f64, f64)> = (0..n)
            .filter_map(|k| {
                let (a, b) = (now[k]?, before[k]?);
                Some((
                    k,
                    (a.translation.vector - b.translation.vector).norm(),
                    a.rotation.angle_to(&b.rotation),
                ))
            })
            .collect();
        let moving: Vec<usize> = moves
            .iter()
            .filter(|m| m.1 >= still.max_move || m.2 >= still.max_turn)
            .map(|m| m.0)
            .collect();
        for (k, flag) in never_still.iter_mut().enumerate() {
            *flag &= moving.contains(&k);
        }
        moves.sort_by(|a, b| b.1.total_cmp(&a.1));
        let top: Vec<String> = moves
            .iter()
            .take(3)
            .map(|(k, d, t)| format!("s{k:02} {:.1} cm {:.3} rad", d * 100.0, t))
            .collect();
        println!(
            "window {w:2}: {} not still; {}",
            moving.len(),
            top.join(", ")
        );
        before = now;
    }
    let end = poses(&site);
    let drift: Vec<String> = (0..n)
        .filter(|&k| never_still[k])
        .filter_map(|k| {
            let d = (end[k]?.translation.vector - start[k]?.translation.vector).norm();
            let p = start[k]?.translation.vector;
            Some(format!(
                "s{k:02} at ({:.2}, {:.2}, {:.2}) drifted {:.1} cm",
                p.x,
                p.y,
                p.z,
                d * 100.0
            ))
        })
        .collect();
    println!(
        "never still over {seconds} s: {} stones [{}]; stepping {:.1} s wall",
        drift.len(),
        drift.join("; "),
        t1.elapsed().as_secs_f64()
    );
}
