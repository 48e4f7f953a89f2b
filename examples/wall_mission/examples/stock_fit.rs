//! How the mission's stock field is laid out for given seeds and inner radii (no physics, no
//! mission run): the gap the layout kept, the outer radius it needed, and how many stone
//! centres lie in each radius band. `--list` prints every stone's centre radius too.
//!
//! `cargo run --release -p wall_mission --example stock_fit -- --seeds 6,7,8,9 --inner 3.7,4.0 [--stones 40] [--list]`

use wall_mission::{
    MissionError, WallMissionConfig, default_wall_frame, footprint_radius, lay_out_stock_field,
    mission_stock_area, stock_stones, target_from_mesh, wall_prism,
};

fn list(v: &str) -> Result<Vec<f64>, MissionError> {
    v.split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|e| MissionError::Input(format!("{x}: {e}")))
        })
        .collect()
}

fn run() -> Result<(), MissionError> {
    let mut seeds = vec![6.0, 7.0, 8.0, 9.0];
    let mut inner = vec![3.7];
    let mut stones = 40usize;
    let mut print_list = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .ok_or_else(|| MissionError::Input(format!("{a} needs a value")))
        };
        match a.as_str() {
            "--seeds" => seeds = list(&value()?)?,
            "--inner" => inner = list(&value()?)?,
            "--stones" => {
                stones = value()?
                    .parse()
                    .map_err(|e| MissionError::Input(format!("--stones: {e}")))?
            }
            "--list" => print_list = true,
            _ => {
                return Err(MissionError::Input(format!(
                    "unknown argument {a}; usage: stock_fit [--seeds S,..] [--inner R,..] [--stones N] [--list]"
                )));
            }
        }
    }
    let bands = [0.0, 4.0, 4.5, 5.0, 5.5, 6.0, 6.6, f64::INFINITY];
    println!("centre radius bands (m): <4.0 4.0-4.5 4.5-5.0 5.0-5.5 5.5-6.0 6.0-6.6 >=6.6");
    for &seed in &seeds {
        for &r_in in &inner {
            let cfg = WallMissionConfig {
                seed: seed as u64,
                stones,
                stock_inner_radius: r_in,
                ..Default::default()
            };
            cfg.validate()?;
            let target = target_from_mesh(&wall_prism(cfg.wall, &default_wall_frame(cfg.wall[0])))?;
            let wall_centre = target.t_world_wall.translation.vector;
            let field = stock_stones(&cfg).map_err(MissionError::Input)?;
            let radii: Vec<f64> = field
                .iter()
                .map(|(s, _)| footprint_radius(&s.mesh))
                .collect();
            let laid = lay_out_stock_field(
                &radii,
                cfg.stock_gap,
                &mission_stock_area(&cfg, &wall_centre),
            );
            match laid {
                Ok(f) => {
                    let r: Vec<f64> = f.centres.iter().map(|(x, y)| x.hypot(*y)).collect();
                    let counts: Vec<String> = bands
                        .windows(2)
                        .map(|b| {
                            r.iter()
                                .filter(|&&v| v >= b[0] && v < b[1])
                                .count()
                                .to_string()
                        })
                        .collect();
                    println!(
                        "seed {seed} inner {r_in:.2}: {} stones, gap {:.2} m, outer radius {:.2} m, largest centre radius {:.2} m; bands {}",
                        r.len(),
                        f.gap,
                        f.outer_radius,
                        r.iter().copied().fold(0.0, f64::max),
                        counts.join(" ")
                    );
                    if print_list {
                        let l: Vec<String> = r
                            .iter()
                            .enumerate()
                            .map(|(k, v)| format!("s{k:02} {v:.2}"))
                            .collect();
                        println!("  {}", l.join(", "));
                    }
                }
                Err(e) => println!("seed {seed} inner {r_in:.2}: {e}"),
            }
        }
    }
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("stock_fit: {e}");
        std::process::exit(2);
    }
}
