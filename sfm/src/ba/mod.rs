//! Bundle adjustment: Levenberg-Marquardt with analytic Jacobians, robust losses, the Schur
//! complement on points and the reduced camera system solved with faer (dense Cholesky, sparse
//! Cholesky with a reused symbolic factorisation, or block-Jacobi PCG). BAL file I/O.

pub mod bal;
pub mod error;
pub mod linear;
pub mod loss;
pub mod problem;
pub mod reconstruction;
pub mod solver;

pub use error::BaError;
pub use loss::LossFunction;
pub use problem::{BundleObservation, BundleOptions, BundleProblem, LinearSolverKind};
pub use reconstruction::{adjust_reconstruction, ReconstructionBundle};
pub use solver::{solve_bundle, BundleSummary, IterationSummary, PhaseTimes, Termination};
