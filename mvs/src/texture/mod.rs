//! Texturing of a mesh from calibrated photos (work in progress).
