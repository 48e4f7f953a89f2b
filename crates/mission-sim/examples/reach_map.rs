//! Prints where HEAP can put its TCP pointing straight down (radius × height grid), the
//! workspace the missions plan in: `cargo run --release -p mission-sim --example reach_map`.

use mission_sim::heap_motion::HeapRig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn main() {
    let mut rig = HeapRig::heap().expect("embedded HEAP model");
    let down = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()).expect("rotation");
    println!(
        "z\\r  {}",
        (0..15)
            .map(|i| format!("{:4.1}", 2.0 + 0.5 * i as f64))
            .collect::<String>()
    );
    for j in (0..12).rev() {
        let z = -0.5 + 0.5 * j as f64;
        let row: String = (0..15)
            .map(|i| {
                let r = 2.0 + 0.5 * i as f64;
                let t = Isometry3::from_parts(Translation3::new(r, 0.0, z), down);
                if rig.ik(&t, None).is_ok() {
                    "   #"
                } else {
                    "   ."
                }
            })
            .collect();
        println!("{z:4.1} {row}");
    }
}
