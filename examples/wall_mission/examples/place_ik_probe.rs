//! Why does heap-model's IK refuse a TCP pose? For a position (r, z) and a tool tilt
//! toward the cabin, prints the IK error of the pose and of its pre-place (0.5 m back
//! along the tool) for 12 rolls.
//!
//! `cargo run --release -p wall_mission --example place_ik_probe -- R Z TILT_DEG`

use mission_sim::heap_motion::HeapRig;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    if a.len() < 3 {
        eprintln!("usage: place_ik_probe R Z TILT_DEG");
        std::process::exit(2);
    }
    let (r, z, tilt) = (a[0], a[1], a[2]);
    let back = a.get(3).copied().unwrap_or(0.5);
    let Ok(mut rig) = HeapRig::heap() else {
        eprintln!("HEAP model");
        std::process::exit(1);
    };
    let q0 = rig.q.clone();
    let Some(down) = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()) else {
        std::process::exit(1);
    };
    for (name, axis) in [
        ("in", Vector3::y()),
        ("out", -Vector3::y()),
        ("side", Vector3::x()),
    ] {
        let lean = UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), -tilt.to_radians());
        for k in 0..12 {
            let roll = UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                (k as f64 * 15.0f64).to_radians(),
            );
            let t = Isometry3::from_parts(Translation3::new(r, 0.0, z), lean * down * roll);
            let pre = t * Translation3::new(back, 0.0, 0.0);
            rig.q.clone_from(&q0);
            let e1 = rig.ik(&t, None).err().unwrap_or_else(|| "ok".into());
            let e2 = rig.ik(&pre, None).err().unwrap_or_else(|| "ok".into());
            println!("{name} roll {:3}: place {e1} | pre {e2}", k * 15);
        }
    }
}
