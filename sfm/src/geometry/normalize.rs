//! Hartley normalisation of 2D point sets (centroid to the origin, mean distance sqrt(2)).

use nalgebra::{Matrix3, Vector2};

/// The normalisation of `points`: centroid, scale and the transform `T` with
/// `normalised = T * point = (point - centroid) * scale`. Allocates nothing.
pub fn normalization(points: &[Vector2<f64>]) -> (Vector2<f64>, f64, Matrix3<f64>) {
    let n = points.len().max(1) as f64;
    let centroid = points.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let mean_distance = points.iter().map(|p| (p - centroid).norm()).sum::<f64>() / n;
    let scale = if mean_distance > 1e-300 {
        std::f64::consts::SQRT_2 / mean_distance
    } else {
        1.0
    };
    let transform = Matrix3::new(
        scale,
        0.0,
        -scale * centroid.x,
        0.0,
        scale,
        -scale * centroid.y,
        0.0,
        0.0,
        1.0,
    );
    (centroid, scale, transform)
}

/// Returns the normalised points and the transform `T` with `normalised = T * point`.
pub fn normalize_points(points: &[Vector2<f64>]) -> (Vec<Vector2<f64>>, Matrix3<f64>) {
    let (centroid, scale, transform) = normalization(points);
    let normalized = points.iter().map(|p| (p - centroid) * scale).collect();
    (normalized, transform)
}
