//! One or more full plans on the benchmark scene of `benches/plan.rs`
//! (`synthetic::benchmark_scene(0.03, 11)`, HEAP gripper, 2000 samples × 10
//! orientations), printing the stage split for the parallel and the
//! sequential planner from the same run. Used for profiling:
//!
//! ```text
//! cargo run --release -p grasp2jaw --example bench_scene -- [--runs N] [--seq-only | --par-only] [--static-closing] [--grid-cell 0.15] [--no-hold] [--push] [--dump grasps.json]
//! valgrind --tool=callgrind target/release/examples/bench_scene --runs 1 --seq-only
//! ```

use grasp2jaw::synthetic::BenchmarkSetup;
use grasp2jaw::*;

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: usize = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let seq_only = args.iter().any(|a| a == "--seq-only");
    let par_only = args.iter().any(|a| a == "--par-only");
    // `--static-closing`: the static-object closing model instead of the
    // default coupled closing (for comparisons).
    let coupled = !args.iter().any(|a| a == "--static-closing");
    // `--grid-cell X`: cell edge of the point index, m.
    let grid_cell: Option<f64> = args
        .iter()
        .position(|a| a == "--grid-cell")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    // `--no-hold`: the holding check off (the ranking of session 4).
    let hold = !args.iter().any(|a| a == "--no-hold");
    // `--push`: the push check on (off by default).
    let push = args.iter().any(|a| a == "--push");
    let dump = args
        .iter()
        .position(|a| a == "--dump")
        .and_then(|i| args.get(i + 1).cloned());
    let setup = BenchmarkSetup::new()?;
    let req = setup.request();
    let g = Gripper::heap();
    let mut modes = Vec::new();
    if !seq_only {
        modes.push(("parallel", true));
    }
    if !par_only {
        modes.push(("sequential", false));
    }
    let mut first: Option<GraspPlan> = None;
    for (name, parallel) in modes {
        let p = PlannerParams {
            parallel,
            coupled_closing: coupled,
            hold_check_top: if hold {
                PlannerParams::default().hold_check_top
            } else {
                0
            },
            push_check: push,
            grid_cell: grid_cell.unwrap_or(PlannerParams::default().grid_cell),
            ..PlannerParams::default()
        };
        let mut totals = Vec::new();
        for _ in 0..runs {
            let plan = plan_grasps(&g, &p, &req)?;
            let t = plan.timings;
            println!(
                "{name}: total {:.4} s = cloud {:.4} + sampling {:.4} + fc {:.4} + collision {:.4} + ranking {:.4}",
                t.total, t.cloud, t.sampling, t.force_closure, t.collision, t.ranking
            );
            totals.push(t.total);
            match &first {
                None => {
                    println!("  stats {:?}", plan.stats);
                    if let Some(b) = plan.grasps.first() {
                        println!(
                            "  best: aperture {:.4} costs {:?} eps {:.5} t {:?}",
                            b.aperture, b.costs, b.epsilon, b.t_map_tcp_place.translation.vector
                        );
                    }
                    if let Some(path) = &dump {
                        std::fs::write(path, serde_json::to_string_pretty(&plan.grasps)?)?;
                    }
                    first = Some(plan);
                }
                Some(f0) => {
                    let same = f0.grasps.len() == plan.grasps.len()
                        && f0.grasps.iter().zip(&plan.grasps).all(|(a, b)| {
                            a.t_map_tcp_place == b.t_map_tcp_place && a.costs == b.costs
                        });
                    if !same {
                        println!("  RESULT DIFFERS from the first run");
                    }
                }
            }
        }
        totals.sort_by(f64::total_cmp);
        println!(
            "{name}: median total {:.4} s over {runs} runs",
            totals[runs / 2]
        );
    }
    Ok(())
}
