//! Minimal solvers and robust estimation (RANSAC).
