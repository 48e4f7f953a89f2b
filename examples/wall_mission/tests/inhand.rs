//! Session 18, the in-hand refinement on a spin scan (hand-made geometry, no site): a
//! 0.8 x 0.5 x 0.3 m block with a 0.3 x 0.2 x 0.15 m bump on one corner of its top (so no
//! half turn maps it onto itself) is held at a known pose in the TCP frame; the spin scan
//! sees all of it but the faces under the jaws. The fit must recover the held pose from a
//! belief 8 cm and 25° off, from a belief turned half a turn (the flipped belief that a
//! fit from the belief alone keeps), and from a belief 0.7 m off (a grasp that pushed the
//! stone; wall seed 5 of session 18).

mod support;

use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use wall_mission::inhand_spin_fit;

use support::{H, bumped_block as shape, held};

/// The spin scan of the held stone (TCP frame): everything but its faces under the jaws
/// (model ±y faces within 0.15 m of the block's centre line).
fn spin_cloud() -> Vec<Point3<f64>> {
    let t = held();
    shape(0.02)
        .into_iter()
        .filter(|p| !((p.y.abs() - H[1]).abs() < 1e-9 && p.x.abs() < 0.15 && p.z.abs() < 0.15))
        .map(|p| t * p)
        .collect()
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation).to_degrees(),
    )
}

/// The spin fit `t` lies within 1 cm and 2° of the held pose.
fn assert_at_held(t: &Isometry3<f64>, rmse: f64, support: f64) {
    let (dt, dr) = errors(t, &held());
    assert!(
        dt < 0.01 && dr < 2.0,
        "fit {dt:.3} m {dr:.1} deg (rmse {rmse:.4}, support {support:.2})"
    );
}

#[test]
fn the_spin_fit_recovers_the_held_pose_from_a_belief_off_by_8_cm_and_25_deg() {
    let samples = shape(0.04);
    let cloud = spin_cloud();
    let belief = held()
        * Isometry3::from_parts(
            Translation3::new(0.05, -0.04, 0.05),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 25f64.to_radians()),
        );
    let (t0, r0) = errors(&belief, &held());
    assert!(t0 > 0.07 && r0 > 20.0, "belief {t0:.3} m {r0:.1} deg");
    let (t, rmse, support) =
        inhand_spin_fit(&IcpAlign::default(), &samples, &cloud, &belief).expect("a fit");
    assert_at_held(&t, rmse, support);
    assert!(support > 0.8, "support {support:.2}");
}

#[test]
fn the_spin_fit_turns_a_flipped_belief_back() {
    let samples = shape(0.04);
    let cloud = spin_cloud();
    let n = samples.len() as f64;
    let c = samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    // half a turn about the model's long axis through its centroid, 3 cm off
    let flip = Translation3::from(c)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        * Translation3::from(-c);
    let belief = held() * Translation3::new(0.03, 0.0, 0.0) * flip;
    let (_, r0) = errors(&belief, &held());
    assert!(r0 > 170.0, "belief {r0:.1} deg");
    // from the belief alone ICP keeps the flip (the block fits either way up; the bump
    // alone tells them apart)
    let single =
        mission_sim::field::relocalize_with(&IcpAlign::default(), &samples, &cloud, &belief);
    if let Some((t, _)) = single {
        let (_, dr) = errors(&t, &held());
        assert!(
            dr > 90.0,
            "single-start fit {dr:.1} deg: the test no longer needs the multistart"
        );
    }
    let (t, rmse, support) =
        inhand_spin_fit(&IcpAlign::default(), &samples, &cloud, &belief).expect("a fit");
    assert_at_held(&t, rmse, support);
}

#[test]
fn the_spin_fit_finds_a_stone_held_far_from_its_belief() {
    let samples = shape(0.04);
    let cloud = spin_cloud();
    let belief = Translation3::new(0.1, 0.68, -0.15) * held();
    let (t0, _) = errors(&belief, &held());
    assert!(t0 > 0.7, "belief {t0:.3} m");
    // from the belief alone nothing is near the model
    assert!(
        mission_sim::field::relocalize_with(&IcpAlign::default(), &samples, &cloud, &belief)
            .is_none_or(|(t, _)| errors(&t, &held()).0 > 0.1)
    );
    let (t, rmse, support) =
        inhand_spin_fit(&IcpAlign::default(), &samples, &cloud, &belief).expect("a fit");
    assert_at_held(&t, rmse, support);
}
