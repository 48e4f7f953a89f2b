//! HEAP's coupled jaws (one actuator, one DoF) closing on a boulder resting on the terrain.

mod support;

use grasp2jaw::Gripper;
use mission_sim::field::down_rotation;
use mission_sim::grasping::{
    GraspOutcome, SlipParams, close_jaws_coupled, grasp_coupled, jaw_faces,
};
use mission_sim::site::{HitTarget, Site, StoneId};
use nalgebra::{Isometry3, Point3, Translation3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A settled boulder on gentle terrain; returns the site, the stone and the TCP pose that
/// straddles its centre with the closing axis along world y (`dy` shifts the TCP along y).
fn scene() -> (Site, StoneId, Point3<f64>) {
    let (site, _, id, pose) = support::settled_boulder();
    (site, id, Point3::from(pose.translation.vector))
}

fn tcp_at(c: &Point3<f64>, dy: f64) -> Isometry3<f64> {
    // jaws hang 0.5 m below the pivots: put the TCP 0.45 m above the centre of mass
    Isometry3::from_parts(
        Translation3::new(c.x, c.y + dy, c.z + 0.45),
        down_rotation(0.0),
    )
}

#[test]
fn centred_jaws_meet_the_stone_with_the_torque_limited_squeeze() {
    let (site, id, c) = scene();
    let g = Gripper::heap();
    let p = SlipParams::default();
    let jaws = jaw_faces(&g, g.params().max_opening_angle, &p);
    assert_eq!(jaws[0].stages.len(), jaws[1].stages.len());
    let r = close_jaws_coupled(&site, &tcp_at(&c, 0.0), &jaws, &p).unwrap();
    let [Some(a), Some(b)] = r.contacts else {
        panic!("both jaws should touch: {r:?}");
    };
    assert_eq!(a.target, HitTarget::Stone(id));
    assert_eq!(b.target, HitTarget::Stone(id));
    assert!(r.stall.is_none(), "{r:?}");
    // equal jaw forces from the summed torque limit; lever arms are within the jaw length
    let len = g.params().jaw_length;
    assert!(
        r.jaw_force_n >= p.max_closing_torque_nm / (2.0 * len) - 1e-6,
        "{}",
        r.jaw_force_n
    );
    // contacts on opposite sides of the closing axis (world y)
    assert!((a.point.y - c.y) * (b.point.y - c.y) < 0.0, "{a:?} {b:?}");
}

#[test]
fn an_off_centre_closing_pushes_the_stone_until_both_jaws_touch() {
    let (mut site, id, c) = scene();
    let g = Gripper::heap();
    let p = SlipParams::default();
    let jaws = jaw_faces(&g, g.params().max_opening_angle, &p);
    let t = tcp_at(&c, 0.2);
    let centred = close_jaws_coupled(&site, &tcp_at(&c, 0.0), &jaws, &p).unwrap();
    let r = close_jaws_coupled(&site, &t, &jaws, &p).unwrap();
    assert!(r.contacts.iter().all(|k| k.is_some()), "{r:?}");
    assert_eq!(r.pushed, Some(id));
    // the stone is pushed towards the TCP (+y), by more than the centred closing pushed it
    assert!(r.push.y > 0.05, "push {:?}", r.push);
    assert!(
        r.push.y > centred.push.y + 0.05,
        "{:?} vs {:?}",
        r.push,
        centred.push
    );
    assert!(r.push.z.abs() < 1e-12);
    // grasp_coupled commits the push to the site
    let before = site.stone_pose(id).unwrap().translation.vector;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (out, c2) = grasp_coupled(&mut site, &t, &jaws, &p, &mut rng).unwrap();
    let after = site.stone_pose(id).unwrap().translation.vector;
    assert!(((after - before) - c2.push).norm() < 1e-9);
    assert!(
        matches!(
            out,
            GraspOutcome::Held { .. } | GraspOutcome::Slipped { .. }
        ),
        "{out:?}"
    );
}

#[test]
fn a_weak_actuator_stalls_on_the_first_contact_and_misses() {
    let (mut site, id, c) = scene();
    let g = Gripper::heap();
    let p = SlipParams {
        max_closing_torque_nm: 10.0,
        ..SlipParams::default()
    };
    let jaws = jaw_faces(&g, g.params().max_opening_angle, &p);
    let t = tcp_at(&c, 0.2);
    let r = close_jaws_coupled(&site, &t, &jaws, &p).unwrap();
    assert_eq!(
        r.contacts.iter().filter(|k| k.is_some()).count(),
        1,
        "{r:?}"
    );
    assert!(
        r.stall
            .as_deref()
            .is_some_and(|s| s.contains("cannot push")),
        "{r:?}"
    );
    assert_eq!(r.jaw_force_n, 0.0);
    let before = site.stone_pose(id).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (out, _) = grasp_coupled(&mut site, &t, &jaws, &p, &mut rng).unwrap();
    assert!(matches!(out, GraspOutcome::Missed { .. }), "{out:?}");
    // nothing was pushed
    assert_eq!(site.stone_pose(id).unwrap(), before);
}

#[test]
fn a_jaw_on_the_terrain_stalls_the_actuator() {
    let (site, _, c) = scene();
    let g = Gripper::heap();
    let p = SlipParams::default();
    let jaws = jaw_faces(&g, g.params().max_opening_angle, &p);
    // 0.6 m lower: the tips are in the ground before any jaw reaches the stone's flanks
    let mut t = tcp_at(&c, 0.0);
    t.translation.vector.z -= 0.6;
    let r = close_jaws_coupled(&site, &t, &jaws, &p).unwrap();
    assert!(
        r.contacts
            .iter()
            .flatten()
            .any(|k| k.target == HitTarget::Terrain),
        "{r:?}"
    );
    assert!(r.jaw_force_n == 0.0 || r.contacts.iter().all(|k| k.is_some()));
}

#[test]
fn the_pushing_jaws_pad_normal_turns_with_the_hinge_while_it_pushes() {
    // off-centre: one jaw touches first and pushes the stone until the other touches. The
    // pushing pad keeps turning with the hinge, so at the stall its contact normal is the
    // pad normal of the last stage, both pads at the same hinge angle (one actuator)
    let (site, _, c) = scene();
    let g = Gripper::heap();
    let t = tcp_at(&c, 0.25);
    let run = |at_stall: bool| {
        let p = SlipParams {
            pusher_normal_at_stall: at_stall,
            ..SlipParams::default()
        };
        let jaws = jaw_faces(&g, g.params().max_opening_angle, &p);
        let r = close_jaws_coupled(&site, &t, &jaws, &p).unwrap();
        (r, jaws)
    };
    let (r, jaws) = run(true);
    assert!(r.push.norm() > 0.05, "the stone must be pushed: {r:?}");
    assert!(r.contacts.iter().all(Option::is_some), "{r:?}");
    // the pusher is the jaw whose contact moved with the stone: find it by the stages
    let pad = |k: usize| -(t.rotation * jaws[k].stages[r.stage].1);
    for k in 0..2 {
        let n = r.contacts[k].unwrap().normal;
        assert!(
            (n - pad(k)).norm() < 1e-9,
            "jaw {k}: contact normal {n:?} is not the pad normal at the stall {:?}",
            pad(k)
        );
    }
    // session 11's first-touch normal: the pusher's differs from its stall pad normal by
    // the hinge angle turned while pushing (one degree per stage)
    let (r0, _) = run(false);
    assert_eq!(r0.stage, r.stage);
    let turned = (0..2)
        .map(|k| r0.contacts[k].unwrap().normal.angle(&pad(k)).to_degrees())
        .fold(0.0, f64::max);
    assert!(
        turned > 2.0,
        "pushed {:.2} m, turned {turned:.1} deg",
        r.push.norm()
    );
}
