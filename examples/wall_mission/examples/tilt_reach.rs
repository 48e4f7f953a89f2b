//! Where can HEAP pick a stone with its tool tilted? For TCP positions at radii 3–7 m from
//! the cabin axis and a pick height `--z` (default 0.7 m, the median build-phase pick TCP
//! height of session-22 traces), prints how many of 12 rolls about the tool's approach axis
//! (every 15°) heap-model's IK reaches with the tool tilted 0–60° from the vertical, for
//! three directions of the tilt: the wrist leaning toward the cabin ("in"), away from it
//! ("out") and sideways ("side"). The pre-grasp (0.3 m + 0.5 m back along the tool, as
//! `Ctx::pick`'s filter checks it) must be reached too.
//!
//! `cargo run --release -p wall_mission --example tilt_reach [-- --z 0.7]`

use mission_sim::heap_motion::HeapRig;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// Rolls about the approach axis tried per cell.
const ROLLS: usize = 12;

fn main() {
    let mut z = 0.7;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match (a.as_str(), it.next().map(|v| v.parse::<f64>())) {
            ("--z", Some(Ok(v))) if v.is_finite() => z = v,
            _ => {
                eprintln!("usage: tilt_reach [--z M]");
                std::process::exit(2);
            }
        }
    }
    let mut rig = match HeapRig::heap() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("HEAP model: {e}");
            std::process::exit(1);
        }
    };
    let q0 = rig.q.clone();
    let Some(down) = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()) else {
        eprintln!("no rotation from x to z");
        std::process::exit(1);
    };
    let tilts = [0.0f64, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
    println!(
        "TCP at z {z:.2} m; reachable rolls of {ROLLS} (pick pose and pre-grasp 0.8 m back along the tool)"
    );
    for (name, axis) in [
        // the tool's x axis (TCP -> wrist) leans toward the cabin: tilt about +y at (r, 0)
        ("in", Vector3::y()),
        ("out", -Vector3::y()),
        ("side", Vector3::x()),
    ] {
        println!(
            "tilt {name:<4} r (m): {}",
            tilts
                .iter()
                .map(|t| format!("{t:>5.0}°"))
                .collect::<String>()
        );
        for i in 0..17 {
            let r = 3.0 + 0.25 * i as f64;
            let row: String = tilts
                .iter()
                .map(|&t| {
                    let lean = UnitQuaternion::from_axis_angle(
                        &Unit::new_normalize(axis),
                        -t.to_radians(),
                    );
                    let n = (0..ROLLS)
                        .filter(|&k| {
                            let roll = UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                (k as f64 * 180.0 / ROLLS as f64).to_radians(),
                            );
                            let t_pick = Isometry3::from_parts(
                                Translation3::new(r, 0.0, z),
                                lean * down * roll,
                            );
                            let pre = t_pick * Translation3::new(0.8, 0.0, 0.0);
                            rig.q.clone_from(&q0);
                            rig.reachable(&t_pick) && rig.reachable(&pre)
                        })
                        .count();
                    format!("{n:>6}")
                })
                .collect();
            println!("       {r:5.2}  {row}");
        }
    }
}
