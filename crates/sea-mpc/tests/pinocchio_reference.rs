//! Compare the dynamics against Pinocchio reference values (fixtures/reference/*.json,
//! written by tools/pinocchio_dynamics.py) to 1e-9 relative.

#![allow(clippy::needless_range_loop)]
use nalgebra::{DMatrix, DVector};
use sea_mpc::{Data, Model, dynamics};
use serde_json::Value;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn mat(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v.as_array().unwrap().iter().map(vecf).collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// relative error: |a - b|_inf / max(1, |b|_inf)
fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

struct Worst {
    name: &'static str,
    err: f64,
}

fn check_robot(file: &str, urdf: &str) {
    let text = std::fs::read_to_string(root().join("fixtures/reference").join(file)).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    let model = Model::from_urdf_file(root().join("fixtures/urdf").join(urdf)).unwrap();
    let names: Vec<String> = doc["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    assert_eq!(model.joint_names(), names);
    let mut data = Data::new(&model);
    let n = model.nv();
    let mut worst = [
        Worst {
            name: "rnea",
            err: 0.0,
        },
        Worst {
            name: "crba",
            err: 0.0,
        },
        Worst {
            name: "aba",
            err: 0.0,
        },
        Worst {
            name: "gravity",
            err: 0.0,
        },
        Worst {
            name: "coriolis",
            err: 0.0,
        },
        Worst {
            name: "fk",
            err: 0.0,
        },
        Worst {
            name: "jacobian",
            err: 0.0,
        },
        Worst {
            name: "djacobian",
            err: 0.0,
        },
    ];
    let samples = doc["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 50);
    let mut frames_checked = 0;
    for s in samples {
        let q = DVector::from_vec(vecf(&s["q"]));
        let v = DVector::from_vec(vecf(&s["v"]));
        let a = DVector::from_vec(vecf(&s["a"]));
        let tau_in = DVector::from_vec(vecf(&s["tau_in"]));
        let tau = dynamics::rnea(&model, &mut data, &q, &v, &a)
            .unwrap()
            .clone();
        worst[0].err = worst[0].err.max(rel(tau.as_slice(), &vecf(&s["rnea"])));
        let m = dynamics::crba(&model, &mut data, &q).unwrap().clone();
        worst[1].err = worst[1]
            .err
            .max(rel(m.as_slice(), mat(&s["crba"]).as_slice()));
        let ddq = dynamics::aba(&model, &mut data, &q, &v, &tau_in)
            .unwrap()
            .clone();
        worst[2].err = worst[2].err.max(rel(ddq.as_slice(), &vecf(&s["aba"])));
        let g = dynamics::gravity(&model, &mut data, &q).unwrap();
        worst[3].err = worst[3].err.max(rel(g.as_slice(), &vecf(&s["gravity"])));
        let b = dynamics::coriolis(&model, &mut data, &q, &v).unwrap();
        worst[4].err = worst[4].err.max(rel(b.as_slice(), &vecf(&s["coriolis"])));
        dynamics::forward_kinematics_vel(&model, &mut data, &q, &v).unwrap();
        let mut j = DMatrix::zeros(6, n);
        let mut dj = DMatrix::zeros(6, n);
        for (name, fr) in s["frames"].as_object().unwrap() {
            let Ok(fid) = model.frame_id(name) else {
                panic!("frame {name} missing in the Rust model");
            };
            let pl = dynamics::frame_placement(&model, &data, fid);
            let e_t = rel(pl.trans.as_slice(), &vecf(&fr["translation"]));
            let e_r = rel(pl.rot.as_slice(), mat(&fr["rotation"]).as_slice());
            worst[5].err = worst[5].err.max(e_t).max(e_r);
            dynamics::frame_jacobian(&model, &data, fid, &mut j).unwrap();
            worst[6].err = worst[6]
                .err
                .max(rel(j.as_slice(), mat(&fr["jacobian"]).as_slice()));
            dynamics::frame_jacobian_time_variation(&model, &data, fid, &mut dj).unwrap();
            worst[7].err = worst[7]
                .err
                .max(rel(dj.as_slice(), mat(&fr["djacobian"]).as_slice()));
            frames_checked += 1;
        }
    }
    assert!(frames_checked >= 50 * 8);
    for w in &worst {
        eprintln!("{file}: {} max relative error {:.3e}", w.name, w.err);
    }
    for w in &worst {
        assert!(
            w.err < 1e-9,
            "{file}: {} relative error {:.3e} exceeds 1e-9",
            w.name,
            w.err
        );
    }
}

#[test]
fn sea_arm_matches_pinocchio() {
    check_robot("sea_arm_dynamics.json", "sea_arm.urdf");
}

#[test]
fn ur5_matches_pinocchio() {
    check_robot("ur5_dynamics.json", "ur5.urdf");
}
