//! Arms with series-elastic actuators (dissertation chapter 3, §2.5): rigid-body dynamics
//! from URDF, an SEA plant simulator, task-space IK with singularity handling, an
//! inverse-dynamics baseline, MPC with torque or motor-velocity input, and the
//! stiffness analysis of §3.4.
//!
//! ```
//! use sea_mpc::{Model, Data, dynamics};
//! use nalgebra::DVector;
//! let urdf = r#"<robot name="pendulum">
//!   <link name="base"/>
//!   <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
//!     <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
//!   <link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="2"/>
//!     <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
//! </robot>"#;
//! let model = Model::from_urdf_str(urdf)?;
//! let mut data = Data::new(&model);
//! let q = DVector::from_vec(vec![0.0]);
//! let g = dynamics::gravity(&model, &mut data, &q)?;
//! // a 2 kg point mass 0.5 m out on a horizontal arm about y: |g| = m g l
//! assert!((g[0].abs() - 2.0 * 9.81 * 0.5).abs() < 1e-12);
//! # Ok::<(), sea_mpc::SeaMpcError>(())
//! ```
#![warn(missing_docs)]
// index loops mirror the recursions of the algorithms (bodies, joints, nodes)
#![allow(clippy::needless_range_loop)]

pub mod controller;
pub mod dynamics;
pub mod error;
pub mod feedforward;
pub mod ik;
pub mod lq;
pub mod model;
pub mod mpc;
pub mod observer;
pub mod sea;
pub mod spatial;
pub mod task;

pub use dynamics::Data;
pub use error::{Result, SeaMpcError};
pub use model::Model;
