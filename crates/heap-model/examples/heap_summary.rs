//! Prints the HEAP model's key numbers: mass, reach, cylinder strokes, gripper aperture and
//! the reachable approach-tilt range versus horizontal distance (§5.3.3).
//!
//! `cargo run --release -p heap-model --example heap_summary`

use heap_model::{
    Data, Gripper, GripperNames, HeapArm, TiltQuery, approach_tilt_range, heap_cylinders,
};

fn main() -> Result<(), heap_model::HeapError> {
    let (model, arm) = HeapArm::heap()?;
    let mut data = Data::new(&model);
    println!(
        "total mass {:.0} kg, {} coordinates",
        model.total_mass(),
        model.nq()
    );
    let (rmin, rmax) = arm.reach_bounds();
    println!(
        "wrist reach from boom pivot {rmin:.3}..{rmax:.3} m, tool length {:.3} m",
        arm.tool_length()
    );
    for c in heap_cylinders(&model)? {
        let (a, b) = c.length_range();
        println!(
            "{}: pin-to-pin {a:.3}..{b:.3} m (stroke {:.3} m)",
            c.name,
            b - a
        );
    }
    let g = Gripper::new(&model, &GripperNames::default())?;
    println!("max aperture {:.6} m", g.max_aperture(&model)?);
    for toward in [true, false] {
        println!(
            "approach tilt ranges (deg), TCP 1.0 m high, approach {}:",
            if toward {
                "towards chassis"
            } else {
                "away from chassis"
            }
        );
        for d in [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0] {
            let q = TiltQuery {
                horizontal_distance: d,
                height: 1.0,
                toward_chassis: toward,
                step: 1f64.to_radians(),
            };
            let r = approach_tilt_range(&model, &arm, &mut data, &q)?;
            let s: Vec<String> = r
                .iter()
                .map(|(a, b)| format!("[{:.0}, {:.0}]", a.to_degrees(), b.to_degrees()))
                .collect();
            println!(
                "  {d:.1} m: {}",
                if s.is_empty() {
                    "none".into()
                } else {
                    s.join(" ")
                }
            );
        }
    }
    Ok(())
}
