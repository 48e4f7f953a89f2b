use grasp2jaw::force_closure::*;
use grasp2jaw::{Contact, FrictionModel};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (mut dis, mut fc, mut tot) = (0, 0, 0);
    for _ in 0..20000 {
        let mut v = || Vector3::new(rng.random::<f64>() * 2.0 - 1.0, rng.random::<f64>() * 2.0 - 1.0, rng.random::<f64>() * 2.0 - 1.0);
        let c0 = Point3::from(v() * 0.2);
        let c1 = Point3::from(v() * 0.2);
        let (a, b) = (v(), v());
        let u = (c1 - c0).normalize();
        let na = (u + a * 0.6).normalize();
        let nb = (-u + b * 0.6).normalize();
        let m = FrictionModel { mu: 0.5, torsional_length: 0.05, cone_edges: 4 };
        let c = [Contact { point: c0, normal: na }, Contact { point: c1, normal: nb }];
        let w = primitive_wrenches(&c, &Point3::origin(), 1.0, &m).unwrap();
        let lp = force_closure_lp(&w).unwrap();
        if lp.margin.abs() < 1e-6 { continue; }
        tot += 1;
        let an = two_soft_contacts_force_closure(&c, &m);
        if lp.force_closure { fc += 1; }
        if lp.force_closure && !an {
            dis += 1;
            if dis <= 3 { println!("{c0:?} {c1:?} {na:?} {nb:?} margin {}", lp.margin); }
        }
        assert!(!an || lp.force_closure);
    }
    println!("total {tot} lp-fc {fc} disagreements {dis}");
}
