//! The MPC timing scene shared by `benches/mpc.rs` and `examples/timing.rs` (included with
//! `#[path]`): sea_arm at rest in its start posture, and a 5 cm circle of the end effector
//! in free space or pushing down with 5 N in contact.
#![allow(dead_code)] // each user takes a different part
use nalgebra::{DVector, Matrix3, SVector, Vector3, Vector6};
use sea_mpc::sea::{PlantState, SeaParams};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};

/// 5 cm circle in the horizontal plane at 2 rad/s, orientation held.
pub struct Circle {
    pub c: Vector3<f64>,
    pub r: Matrix3<f64>,
    pub contact: bool,
}

impl TaskReference for Circle {
    fn at(&self, t: f64) -> TaskRef {
        let w = 2.0;
        let (s, c) = (w * t).sin_cos();
        let p = self.c + Vector3::new(0.05 * s, 0.05 * (1.0 - c), 0.0);
        let v = Vector3::new(0.05 * w * c, 0.05 * w * s, 0.0);
        TaskRef {
            position: p,
            rotation: self.r,
            twist: Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0),
            accel: Vector6::zeros(),
            wrench: if self.contact {
                Vector6::new(0.0, 0.0, -5.0, 0.0, 0.0, 0.0)
            } else {
                Vector6::zeros()
            },
            contact: self.contact,
        }
    }
}

/// Everything an MPC timing run needs.
pub struct Scene {
    pub model: Model,
    pub sea: SeaParams,
    /// Plant state at rest in the start posture.
    pub state: PlantState,
    /// MPC-v_m state `(q, q̇ = 0, q_g)`.
    pub x18: SVector<f64, 18>,
    /// MPC-τ state `(q, q̇ = 0)`.
    pub x12: SVector<f64, 12>,
    /// Free-space circle.
    pub free: Circle,
    /// The same circle in contact.
    pub contact: Circle,
}

/// `fixtures/urdf/<name>`.
pub fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/urdf")
        .join(name)
}

/// The scene on `fixtures/urdf/sea_arm.urdf`.
pub fn scene() -> Scene {
    let model = Model::from_urdf_file(fixture("sea_arm.urdf")).expect("fixture sea_arm.urdf");
    let sea = SeaParams::default();
    let q0 = DVector::from_vec(vec![0.0, 0.5, 1.3, -0.3, 0.0, 0.0]);
    let mut d = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut d, &q0).expect("fk");
    let pl = dynamics::frame_placement(&model, &d, model.frame_id("ee").expect("ee frame"));
    let state = PlantState::at_rest(&model, &sea, &q0).expect("rest state");
    let x18 = SVector::<f64, 18>::from_fn(|i, _| match i {
        0..6 => state.q[i],
        6..12 => 0.0,
        _ => state.q_g[i - 12],
    });
    let x12 = SVector::<f64, 12>::from_fn(|i, _| if i < 6 { state.q[i] } else { 0.0 });
    Scene {
        free: Circle {
            c: pl.trans,
            r: pl.rot,
            contact: false,
        },
        contact: Circle {
            c: pl.trans,
            r: pl.rot,
            contact: true,
        },
        model,
        sea,
        state,
        x18,
        x12,
    }
}
