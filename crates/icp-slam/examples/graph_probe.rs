//! Temporary probe: time of one warm-started pose-graph update at 1000 nodes.
use icp_slam::{Edge, GraphConfig, PoseGraph};
use nalgebra::{Isometry3, Matrix6, Vector3};

fn main() {
    let reps: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    let mut g = PoseGraph::new();
    g.add_node(Isometry3::identity()).unwrap();
    let step = Isometry3::new(Vector3::new(0.05, 0.0, 0.0), Vector3::z() * 0.01);
    let info = Matrix6::identity() * 1e4;
    for k in 1..1000 {
        let prev = g.nodes()[k - 1];
        g.add_node(prev * step * Isometry3::translation(0.001, 0.0, 0.0)).unwrap();
        for s in [1.0, 10.0] {
            g.add_edge(Edge { from: k - 1, to: k, measurement: step, information: info * s }).unwrap();
        }
        if k % 100 == 0 && k >= 200 {
            let rel = g.nodes()[k - 150].inverse() * g.nodes()[k];
            g.add_edge(Edge { from: k - 150, to: k, measurement: rel, information: info }).unwrap();
        }
    }
    g.optimize(&GraphConfig::default()).unwrap();
    let mut times = Vec::new();
    for _ in 0..reps {
        let mut h = g.clone();
        let last = h.nodes().len() - 1;
        let p = h.nodes()[last] * step;
        let id = h.add_node(p * Isometry3::translation(0.002, 0.0, 0.0)).unwrap();
        h.add_edge(Edge { from: last, to: id, measurement: step, information: info }).unwrap();
        let t = std::time::Instant::now();
        let r = h.optimize(&GraphConfig { max_iterations: 3, ..GraphConfig::default() }).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if reps <= 1 { println!("{r:?}"); }
    }
    times.sort_by(f64::total_cmp);
    println!("median {:.2} ms over {reps}", times.get(reps / 2).copied().unwrap_or(0.0));
}
