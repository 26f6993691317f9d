//! Bundle adjustment (Levenberg-Marquardt, Schur complement, faer).
