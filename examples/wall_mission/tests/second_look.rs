//! (session 24) `--second-look`'s segment test: what no inventory stone explains and lies
//! away from a failed inventory step is a new segment.

use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3, Vector3};
use wall_mission::{SECOND_LOOK_EXPLAINED, refit_seen, unexplained_segments};

/// Ground points on a 5 cm grid over x 3…7 m, y −2…2 m at z 0.
fn ground() -> Vec<Point3<f64>> {
    let mut g = Vec::new();
    for i in 0..=80 {
        for j in 0..=80 {
            g.push(Point3::new(
                3.0 + 0.05 * i as f64,
                -2.0 + 0.05 * j as f64,
                0.0,
            ));
        }
    }
    g
}

/// The upper half of a sphere of radius `r` centred on the ground at (`x`, `y`), ≈ 4 cm apart.
fn dome(x: f64, y: f64, r: f64) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    let n = (std::f64::consts::FRAC_PI_2 * r / 0.04).ceil() as usize;
    for i in 0..=n {
        let el = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
        let ring = ((std::f64::consts::TAU * r * el.cos()) / 0.04)
            .ceil()
            .max(1.0) as usize;
        for j in 0..ring {
            let az = std::f64::consts::TAU * j as f64 / ring as f64;
            pts.push(Point3::new(
                x + r * el.cos() * az.cos(),
                y + r * el.cos() * az.sin(),
                r * el.sin(),
            ));
        }
    }
    pts
}

/// The ground with `domes` on it.
fn on_ground(domes: &[&[Point3<f64>]]) -> Vec<Point3<f64>> {
    let mut scene = ground();
    for d in domes {
        scene.extend_from_slice(d);
    }
    scene
}

fn centre(pts: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64)
}

#[test]
fn the_stone_no_inventory_stone_explains_is_new() {
    let a = dome(5.0, -0.6, 0.4);
    let b = dome(5.0, 0.6, 0.4);
    let scene = on_ground(&[&a, &b]);
    // the known stone A, believed 4 cm off its true place (within the explained distance)
    const { assert!(0.04 < SECOND_LOOK_EXPLAINED) };
    let known: Vec<Point3<f64>> = a.iter().map(|p| p + Vector3::new(0.04, 0.0, 0.0)).collect();
    let (found, c) = unexplained_segments(&scene, &known, &[], 1).expect("segments");
    assert_eq!(found.len(), 1, "{c:?}");
    let cb = centre(&found[0]);
    assert!((cb.x - 5.0).hypot(cb.y - 0.6) < 0.15, "found at {cb:?}");
    // the segmenter takes the dome's lowest points for ground
    assert!(
        found[0].len() * 2 >= b.len(),
        "{} of {} points",
        found[0].len(),
        b.len()
    );
    // with nothing known both domes are new
    let (found, _) = unexplained_segments(&scene, &[], &[], 1).expect("segments");
    assert_eq!(found.len(), 2);
}

#[test]
fn a_stone_where_an_inventory_step_failed_is_left() {
    let a = dome(5.0, -0.6, 0.4);
    let b = dome(5.0, 0.6, 0.4);
    let scene = on_ground(&[&a, &b]);
    let (found, c) =
        unexplained_segments(&scene, &a, &[Point3::new(5.1, 0.5, 0.2)], 1).expect("segments");
    assert!(found.is_empty(), "{c:?}");
    assert_eq!(c.near_failed, 1, "{c:?}");
}

#[test]
fn a_known_stone_believed_15_cm_off_is_refitted_and_leaves_no_remnant() {
    let a = dome(5.0, 0.0, 0.4);
    let scene = on_ground(&[&a]);
    // the model: the dome about its own centre; believed 15 cm off along x
    let samples: Vec<Point3<f64>> = a.iter().map(|p| p - Vector3::new(5.0, 0.0, 0.0)).collect();
    let belief = Isometry3::translation(5.15, 0.0, 0.0);
    let at_belief: Vec<Point3<f64>> = samples.iter().map(|q| belief * q).collect();
    // from the belief alone a remnant of the true stone is left as a "new" segment
    let (found, _) = unexplained_segments(&scene, &at_belief, &[], 1).expect("segments");
    assert_eq!(found.len(), 1, "the belief alone explains the stone");
    let t = refit_seen(&IcpAlign::default(), &scene, &samples, &belief, 0.0).expect("refit");
    assert!(
        (t.translation.vector - Vector3::new(5.0, 0.0, 0.0)).norm() < 0.03,
        "refit at {:?}",
        t.translation
    );
    let mut known = at_belief.clone();
    known.extend(samples.iter().map(|q| t * q));
    let (found, c) = unexplained_segments(&scene, &known, &[], 1).expect("segments");
    assert!(found.is_empty(), "{c:?}");
}

#[test]
fn no_refit_without_enough_points_near_the_belief() {
    let a = dome(5.0, 0.0, 0.4);
    let samples: Vec<Point3<f64>> = a.iter().map(|p| p - Vector3::new(5.0, 0.0, 0.0)).collect();
    // the scan shows only the ground: nothing to fit
    let belief = Isometry3::translation(5.0, 0.0, 0.0);
    assert!(refit_seen(&IcpAlign::default(), &ground(), &samples, &belief, 0.0).is_none());
}
