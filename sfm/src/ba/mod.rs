//! Bundle adjustment: Levenberg-Marquardt with analytic Jacobians, robust losses, the Schur
//! complement on points and the reduced camera system solved with faer (dense Cholesky, sparse
//! Cholesky with a reused symbolic factorisation, or block-Jacobi PCG). Absolute pose
//! refinement (a one-image bundle adjustment). BAL file I/O.
//!
//! Layer: ba, above geometry and the estimators (geometry -> estimators -> ba -> mapper). Its
//! modules import those two layers, the reconstruction model (`crate::model`) and each other;
//! never the mapper or the database.

pub mod bal;
pub mod error;
pub mod linear;
pub mod loss;
pub mod pose_refinement;
pub mod problem;
pub mod reconstruction;
pub mod solver;

pub use error::BaError;
pub use loss::LossFunction;
pub use pose_refinement::{
    estimate_and_refine_absolute_pose, refine_absolute_pose, PoseRefinementOptions,
    PoseRefinementResult,
};
pub use problem::{BundleObservation, BundleOptions, BundleProblem, LinearSolverKind};
pub use reconstruction::{adjust_reconstruction, ReconstructionBundle};
pub use solver::{solve_bundle, BundleSummary, IterationSummary, PhaseTimes, Termination};
