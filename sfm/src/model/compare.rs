//! Comparison of two reconstructions by image name, after a similarity alignment.
