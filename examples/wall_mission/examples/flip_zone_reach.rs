//! Where can HEAP flip a stone? For flipping-zone centres at radii 3–7 m from the cabin axis
//! (at the mission's zone bearing) and lift heights, counts the tool directions for which
//! heap-model's IK reaches the grasp, the pre-grasp (0.5 m back along the tool) and the
//! lifted grasp pose ([`wall_mission::flip::zone_reach_score`]).
//!
//! `cargo run --release -p wall_mission --example flip_zone_reach`

use mission_sim::heap_motion::HeapRig;
use wall_mission::flip::{ZONE_TEST_DIRECTIONS, zone_reach_score};

fn main() {
    let mut rig = match HeapRig::heap() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("HEAP model: {e}");
            std::process::exit(1);
        }
    };
    let cfg = wall_mission::WallMissionConfig::default();
    let [x0, y0] = cfg.flip_zone;
    let bearing = y0.atan2(x0);
    println!(
        "zone bearing {:.0}°, ground z 0; reachable tool directions of {} (grasp, pre-grasp and lift all reached)",
        bearing.to_degrees(),
        ZONE_TEST_DIRECTIONS
    );
    let lifts = [1.5, 1.2, 1.0, 0.8];
    println!(
        "r (m)  {}",
        lifts
            .iter()
            .map(|l| format!("lift {l:.1}  "))
            .collect::<String>()
    );
    for i in 0..17 {
        let r = 3.0 + 0.25 * i as f64;
        let zone = [r * bearing.cos(), r * bearing.sin()];
        let row: String = lifts
            .iter()
            .map(|&l| format!("{:>8}    ", zone_reach_score(&mut rig, zone, 0.0, l)))
            .collect();
        println!("{r:5.2}  {row}");
    }

    // per tool tilt (from the vertical), lift 1.5 m and 1.0 m, pre-grasp 0.5 m and 0.3 m back
    println!(
        "per tilt: grasp / +pre-grasp 0.5 / +pre 0.3 / +lift 1.5 (pre 0.5) / +lift 1.0 (pre 0.3), of 16 (8 azimuths x 2 rolls)"
    );
    for i in 0..9 {
        let r = 3.0 + 0.5 * i as f64;
        let c = nalgebra::Vector3::new(r * bearing.cos(), r * bearing.sin(), 0.35);
        let mut line = format!("r {r:4.1}:");
        for tilt in [0f64, 30.0, 60.0, 90.0, 120.0] {
            let mut n = [0usize; 5];
            for k in 0..8 {
                let (t, a) = (tilt.to_radians(), k as f64 * std::f64::consts::FRAC_PI_4);
                let d = nalgebra::Vector3::new(t.sin() * a.cos(), t.sin() * a.sin(), t.cos());
                let Some(r0) =
                    nalgebra::UnitQuaternion::rotation_between(&nalgebra::Vector3::x(), &d)
                else {
                    continue;
                };
                for roll in [0.0, std::f64::consts::FRAC_PI_2] {
                    let q = nalgebra::UnitQuaternion::from_axis_angle(
                        &nalgebra::UnitVector3::new_normalize(d),
                        roll,
                    ) * r0;
                    let g = nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(c), q);
                    let ok = |t: &nalgebra::Isometry3<f64>, rig: &mut HeapRig| rig.reachable(t);
                    let a0 = ok(&g, &mut rig);
                    let p5 = a0 && ok(&(g * nalgebra::Translation3::new(0.5, 0.0, 0.0)), &mut rig);
                    let p3 = a0 && ok(&(g * nalgebra::Translation3::new(0.3, 0.0, 0.0)), &mut rig);
                    let l15 = p5 && ok(&(nalgebra::Translation3::new(0.0, 0.0, 1.5) * g), &mut rig);
                    let l10 = p3 && ok(&(nalgebra::Translation3::new(0.0, 0.0, 1.0) * g), &mut rig);
                    for (j, b) in [a0, p5, p3, l15, l10].iter().enumerate() {
                        n[j] += usize::from(*b);
                    }
                }
            }
            line += &format!(
                "  {tilt:3.0}°: {:2}/{:2}/{:2}/{:2}/{:2}",
                n[0], n[1], n[2], n[3], n[4]
            );
        }
        println!("{line}");
    }

    // reorient's flip: horizontal approach pointing away from the chassis (TCP x towards it)
    println!(
        "radial approach (tool back towards the cabin), tilt from vertical; per roll 0/90°: grasp, pre 0.5, pre 0.3, lift 1.5, lift 1.0, lift 0.8 reached (1/0)"
    );
    for i in 0..9 {
        let r = 2.5 + 0.25 * i as f64;
        let u = nalgebra::Vector3::new(bearing.cos(), bearing.sin(), 0.0);
        let c = u * r + nalgebra::Vector3::z() * 0.35;
        let mut line = format!("r {r:4.2}:");
        for tilt in [45f64, 60.0, 75.0, 90.0] {
            let t = tilt.to_radians();
            let d = -u * t.sin() + nalgebra::Vector3::z() * t.cos();
            let Some(r0) = nalgebra::UnitQuaternion::rotation_between(&nalgebra::Vector3::x(), &d)
            else {
                continue;
            };
            line += &format!("  {tilt:2.0}°:");
            for roll in [0.0, std::f64::consts::FRAC_PI_2] {
                let q = nalgebra::UnitQuaternion::from_axis_angle(
                    &nalgebra::UnitVector3::new_normalize(d),
                    roll,
                ) * r0;
                let g = nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(c), q);
                let poses = [
                    g,
                    g * nalgebra::Translation3::new(0.5, 0.0, 0.0),
                    g * nalgebra::Translation3::new(0.3, 0.0, 0.0),
                    nalgebra::Translation3::new(0.0, 0.0, 1.5) * g,
                    nalgebra::Translation3::new(0.0, 0.0, 1.0) * g,
                    nalgebra::Translation3::new(0.0, 0.0, 0.8) * g,
                ];
                let bits: String = poses
                    .iter()
                    .map(|p| if rig.reachable(p) { '1' } else { '0' })
                    .collect();
                line += &format!(" {bits}");
            }
        }
        println!("{line}");
    }
}
