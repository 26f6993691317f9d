//! Two-view estimators: essential (five-point), fundamental (seven- and eight-point) and
//! homography, with Sampson and transfer residuals.

use super::ransac::Estimator;
use crate::geometry::essential::{essential_five_point, sampson_error_squared};
use crate::geometry::fundamental::{fundamental_eight_point, fundamental_seven_point};
use crate::geometry::homography::{homography_dlt, transfer_error_squared};
use nalgebra::{Matrix3, Vector2};

fn sampson_residuals(
    m: &Matrix3<f64>,
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    residuals: &mut Vec<f64>,
) {
    residuals.clear();
    residuals.extend(x.iter().zip(y).map(|(a, b)| sampson_error_squared(m, a, b)));
}

/// Five-point essential matrix on normalised coordinates.
#[derive(Debug, Clone, Copy, Default)]
pub struct EssentialFivePoint;

impl Estimator for EssentialFivePoint {
    type X = Vector2<f64>;
    type Y = Vector2<f64>;
    type Model = Matrix3<f64>;
    fn min_samples(&self) -> usize {
        5
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(essential_five_point(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        sampson_residuals(m, x, y, r);
    }
}

/// Seven-point fundamental matrix (pixel coordinates).
#[derive(Debug, Clone, Copy, Default)]
pub struct FundamentalSevenPoint;

impl Estimator for FundamentalSevenPoint {
    type X = Vector2<f64>;
    type Y = Vector2<f64>;
    type Model = Matrix3<f64>;
    fn min_samples(&self) -> usize {
        7
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(fundamental_seven_point(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        sampson_residuals(m, x, y, r);
    }
}

/// Normalised eight-point fundamental matrix (the local estimator of LO-RANSAC).
#[derive(Debug, Clone, Copy, Default)]
pub struct FundamentalEightPoint;

impl Estimator for FundamentalEightPoint {
    type X = Vector2<f64>;
    type Y = Vector2<f64>;
    type Model = Matrix3<f64>;
    fn min_samples(&self) -> usize {
        8
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(fundamental_eight_point(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        sampson_residuals(m, x, y, r);
    }
}

/// Homography by normalised DLT.
#[derive(Debug, Clone, Copy, Default)]
pub struct HomographyDlt;

impl Estimator for HomographyDlt {
    type X = Vector2<f64>;
    type Y = Vector2<f64>;
    type Model = Matrix3<f64>;
    fn min_samples(&self) -> usize {
        4
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(homography_dlt(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        r.clear();
        r.extend(
            x.iter()
                .zip(y)
                .map(|(a, b)| transfer_error_squared(m, a, b)),
        );
    }
}

/// 2D translation (for COLMAP's watermark test).
#[derive(Debug, Clone, Copy, Default)]
pub struct Translation2d;

impl Estimator for Translation2d {
    type X = Vector2<f64>;
    type Y = Vector2<f64>;
    type Model = Vector2<f64>;
    fn min_samples(&self) -> usize {
        1
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        if x.is_empty() {
            return;
        }
        let sum = x
            .iter()
            .zip(y)
            .fold(Vector2::zeros(), |s, (a, b)| s + (b - a));
        models.push(sum / x.len() as f64);
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        r.clear();
        r.extend(x.iter().zip(y).map(|(a, b)| (a + m - b).norm_squared()));
    }
}
