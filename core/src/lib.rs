//! # spirit-core
//!
//! The library behind spirit, the perceptive shared-autonomy console: geometry on SE(3), point
//! clouds, features, registration with covariances, the learned experts and their uncertainty,
//! the authority logic, the digital twin with its synthetic depth sensor, the simulator, the
//! wire messages, MCAP recording, the zenoh link and the runners of the whole system.
//!
//! Layers (DESIGN §1), each using only those above it in this list
//! (`ARCHITECTURE.md` states the rules; `tests/tests/architecture.rs` checks the ones that matter):
//! 1. [`lie`] — SO(3)/SE(3), pose-error coordinates, [`lie::Covariance6`]; [`task_mode`];
//!    [`seed`] — derived seeds.
//! 2. [`cloud`] — point clouds, voxel grids, the k-d tree, normals, PLY; [`authority`] — who
//!    commands the robot (α) and the blended wrench.
//! 3. [`features`], [`twin`] — FPFH and correspondences; the mock-up, its sensor and views.
//! 4. [`registration`] — Procrustes, ICP, RANSAC, FGR, pipelines; [`sim`] — the simulator: its
//!    parts, the robot, sensor and haptic models, failures and scenarios; [`dataset`] — the
//!    learned registration's data and its format; [`uncertainty`] — GP posteriors, aleatoric
//!    fit, conformal, metrics.
//! 5. [`perception`] — the estimator interface and the classical estimator; [`learned`] — the
//!    regressor, its NTK Jacobians, experts and the gate, an estimator too (candle training
//!    behind the `train` feature).
//! 6. [`msg`] — the wire types (protobuf) and their conversions; [`ros2`] — rmw_zenoh's keys,
//!    tokens, attachments, CDR messages, TF and a ROS robot's inputs; [`viewer`] — what every
//!    viewer derives from the samples; [`control`] — the authority node's tick on received
//!    samples.
//! 7. [`eval`] — scoring: registration and the ablation, a run's summary, β calibration.
//! 8. [`record`] — MCAP files; [`net`] — zenoh sessions, the router, its ACL and certificates.
//! 9. [`runtime`] — the loops and the runners that wire the nodes (threads, clocks, zenoh).
//!
//! Layers 1–7 are pure: no I/O beyond the explicit byte readers and the file helpers of
//! [`cloud::ply`], [`twin::mesh_io`] and `learned::model_dir`, no clocks, no threads other than
//! rayon's pool. Layers 8 and 9 are the edges: files, sockets, threads and clocks. [`fuzz`] is the
//! decoders' shared mutator (tests only use it).
//!
//! Features: `cli` (the `spirit` binary's flags, progress, plots and logs; default), `train`
//! (candle training; default), `clap` (clap derives on the shared flag groups and algorithm
//! choices). The console and the XR bridge use `clap` only: no candle, plotters or indicatif.

pub mod authority;
pub mod cloud;
pub mod control;
pub mod dataset;
pub mod eval;
pub mod features;
pub mod fuzz;
pub mod learned;
pub mod lie;
pub mod msg;
pub mod net;
pub mod perception;
pub mod record;
pub mod registration;
pub mod report;
pub mod ros2;
pub mod runtime;
pub mod seed;
pub mod sim;
pub mod task_mode;
pub mod twin;
pub mod uncertainty;
pub mod viewer;
