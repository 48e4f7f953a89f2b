//! Prints shape statistics of the two stone sets as the generator makes them:
//! `cargo run --release -p mission-sim --example stone_stats`

use mission_sim::stones::StoneSetSpec;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for spec in [StoneSetSpec::boulders(), StoneSetSpec::limestones()] {
        let set = spec.generate()?;
        let mut conv = Vec::new();
        println!(
            "{}: id mass_kg extents_m convexity(vol/hull) elong flat",
            spec.name
        );
        for (e, s) in &set {
            let c = s.convexity()?;
            conv.push(c);
            let x = e.principal_extents_m;
            println!(
                "  {} {:9.3} [{:.3} {:.3} {:.3}] {:.3} {:.2} {:.2}",
                e.id,
                e.mass_kg,
                x[0],
                x[1],
                x[2],
                c,
                x[1] / x[0],
                x[2] / x[1]
            );
        }
        conv.sort_by(f64::total_cmp);
        println!(
            "  convexity min {:.3} median {:.3} max {:.3}",
            conv[0],
            conv[conv.len() / 2],
            conv[conv.len() - 1]
        );
    }
    Ok(())
}
