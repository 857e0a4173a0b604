//! # spirit-core
//!
//! The library behind spirit, the perceptive shared-autonomy console: geometry on SE(3), point
//! clouds, features, classical registration with geometric covariances, and the digital twin
//! with its synthetic depth sensor.
//!
//! Layers (DESIGN §1), each using only those above it in this list:
//! 1. [`lie`] — SO(3)/SE(3), pose-error coordinates, [`lie::Covariance6`]; [`task_mode`].
//! 2. [`cloud`] — point clouds, voxel grids, the k-d tree, normals, PLY; [`authority`] — who
//!    commands the robot (α) and the blended wrench.
//! 3. [`features`], [`twin`] — FPFH and correspondences; the mock-up, its sensor and views.
//! 4. [`registration`] — Procrustes, ICP, RANSAC, FGR, pipelines; [`eval`] scores them on the twin;
//!    [`sim`] — the simulator's pure parts (delay, floating base, end effector, operator).
//!    [`dataset`] — the learned registration's data (views, clouds, ground truth) and its format;
//!    [`uncertainty`] — GP posteriors, aleatoric fit, conformal, metrics (pure numerics).
//! 5. [`learned`] — the regressor, its NTK Jacobians, candle training, experts and the gate.
//!
//! Layer 6, [`msg`], holds the wire types (protobuf) and their conversions, and [`viewer`] what
//! every viewer derives from them (the sensor-pose history so far); layer 7, [`record`], writes
//! them to MCAP and [`net`] carries them over zenoh. [`fuzz`] is the decoders' shared mutator.
//!
//! Everything here is pure: no I/O beyond the explicit file readers and writers in
//! [`cloud::ply`] and [`twin::mesh_io`], no clocks, no threads other than rayon's pool.

pub mod authority;
pub mod cloud;
pub mod dataset;
pub mod eval;
pub mod features;
pub mod fuzz;
pub mod learned;
pub mod lie;
pub mod msg;
pub mod net;
pub mod record;
pub mod registration;
pub mod runtime;
pub mod sim;
pub mod task_mode;
pub mod twin;
pub mod uncertainty;
pub mod viewer;
