//! Two-view estimators: essential (five-point), fundamental (seven- and eight-point) and
//! homography, with Sampson and transfer residuals.

use super::ransac::Estimator;
use crate::geometry::essential::{essential_five_point, sampson_error_squared};
use crate::geometry::fundamental::{fundamental_eight_point, fundamental_seven_point_into};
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

/// [`sampson_error_squared`] with the same operations in the same order (so bit-identical),
/// written branch-free over scalars so that counting loops vectorise.
#[inline(always)]
fn sampson_kernel(m: &[f64; 9], x: f64, y: f64, u: f64, v: f64) -> f64 {
    // m is row-major; a = (x, y, 1), b = (u, v, 1).
    let ma0 = m[0] * x + m[1] * y + m[2];
    let ma1 = m[3] * x + m[4] * y + m[5];
    let ma2 = m[6] * x + m[7] * y + m[8];
    let mtb0 = m[0] * u + m[3] * v + m[6];
    let mtb1 = m[1] * u + m[4] * v + m[7];
    let e = u * ma0 + v * ma1 + ma2;
    let denom = ma0 * ma0 + ma1 * ma1 + mtb0 * mtb0 + mtb1 * mtb1;
    let r = e * e / denom;
    if denom <= 0.0 {
        f64::MAX
    } else {
        r
    }
}

/// [`transfer_error_squared`], bit-identical and branch-free (see [`sampson_kernel`]).
#[inline(always)]
fn transfer_kernel(h: &[f64; 9], x: f64, y: f64, u: f64, v: f64) -> f64 {
    let px = h[0] * x + h[1] * y + h[2];
    let py = h[3] * x + h[4] * y + h[5];
    let pz = h[6] * x + h[7] * y + h[8];
    let dx = px / pz - u;
    let dy = py / pz - v;
    let r = dx * dx + dy * dy;
    if pz.abs() < 1e-300 {
        f64::MAX
    } else {
        r
    }
}

fn row_major(m: &Matrix3<f64>) -> [f64; 9] {
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ]
}

/// Relative band around the threshold inside which the division-free tests below defer to the
/// exact residual. The division-free forms differ from the exact ones by a few roundings
/// (relative ~1e-15 for the Sampson form; ~1e-16 times the pixel coordinates over the
/// threshold for the transfer form), far inside this band, so the counts are the exact ones.
const BAND: f64 = 1e-9;

/// Counts the inliers of one block with a division-free classifier `classify(m, x, y, u, v)`
/// returning (surely inlier, surely outlier); a block with any unsure correspondence is recounted
/// with the exact `kernel`.
#[inline(always)]
fn count_block(
    bx: &[Vector2<f64>],
    by: &[Vector2<f64>],
    m: &[f64; 9],
    classify: impl Fn(&[f64; 9], f64, f64, f64, f64) -> (bool, bool),
    kernel: impl Fn(&[f64; 9], f64, f64, f64, f64) -> f64,
    max_residual: f64,
) -> usize {
    let mut sure = 0u32;
    let mut unsure = 0u32;
    for (a, b) in bx.iter().zip(by) {
        let (inlier, outlier) = classify(m, a.x, a.y, b.x, b.y);
        sure += inlier as u32;
        unsure += (!inlier & !outlier) as u32;
    }
    if unsure == 0 {
        return sure as usize;
    }
    let mut exact = 0u32;
    for (a, b) in bx.iter().zip(by) {
        exact += (kernel(m, a.x, a.y, b.x, b.y) <= max_residual) as u32;
    }
    exact as usize
}

/// Counts the inliers in blocks of 64 with an exit once `needed` cannot be reached (see
/// [`Estimator::count_inliers`]), each block by [`count_block`].
#[inline(always)]
fn count_banded(
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    m: &[f64; 9],
    classify: impl Fn(&[f64; 9], f64, f64, f64, f64) -> (bool, bool) + Copy,
    kernel: impl Fn(&[f64; 9], f64, f64, f64, f64) -> f64 + Copy,
    max_residual: f64,
    needed: usize,
) -> usize {
    const BLOCK: usize = 64;
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut count = 0usize;
    let mut done = 0usize;
    for (bx, by) in x.chunks(BLOCK).zip(y.chunks(BLOCK)) {
        count += count_block(bx, by, m, classify, kernel, max_residual);
        done += bx.len();
        if count + (n - done) < needed {
            break;
        }
    }
    count
}

/// Division-free Sampson classification: `e^2 / d <= t  <=>  e^2 <= t d` up to the rounding of
/// one division (for `d` in the normal range), tested against `t (1 -+ BAND)`.
#[inline(always)]
fn sampson_classify(
    m: &[f64; 9],
    x: f64,
    y: f64,
    u: f64,
    v: f64,
    band: (f64, f64),
) -> (bool, bool) {
    let ma0 = m[0] * x + m[1] * y + m[2];
    let ma1 = m[3] * x + m[4] * y + m[5];
    let ma2 = m[6] * x + m[7] * y + m[8];
    let mtb0 = m[0] * u + m[3] * v + m[6];
    let mtb1 = m[1] * u + m[4] * v + m[7];
    let e = u * ma0 + v * ma1 + ma2;
    let denom = ma0 * ma0 + ma1 * ma1 + mtb0 * mtb0 + mtb1 * mtb1;
    let ee = e * e;
    let normal = (1e-250..=1e250).contains(&denom);
    (
        normal & (ee < band.0 * denom),
        normal & (ee > band.1 * denom),
    )
}

/// Division-free transfer classification: `|p / pz - x2|^2 <= t  <=>  |p - pz x2|^2 <= t pz^2`
/// (for `pz` in the normal range), tested against `t (1 -+ BAND)`.
#[inline(always)]
fn transfer_classify(
    h: &[f64; 9],
    x: f64,
    y: f64,
    u: f64,
    v: f64,
    band: (f64, f64),
) -> (bool, bool) {
    let px = h[0] * x + h[1] * y + h[2];
    let py = h[3] * x + h[4] * y + h[5];
    let pz = h[6] * x + h[7] * y + h[8];
    let ex = px - pz * u;
    let ey = py - pz * v;
    let q = ex * ex + ey * ey;
    let pz2 = pz * pz;
    let normal = (1e-200..=1e200).contains(&pz2);
    (normal & (q < band.0 * pz2), normal & (q > band.1 * pz2))
}

macro_rules! banded_counter {
    ($name:ident, $avx2:ident, $classify:ident, $kernel:ident) => {
        /// The same code compiled for AVX2 (4 lanes instead of SSE2's 2; no FMA, so the
        /// arithmetic and the counts are the same).
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(
            x: &[Vector2<f64>],
            y: &[Vector2<f64>],
            m: &[f64; 9],
            max_residual: f64,
            needed: usize,
        ) -> usize {
            let band = (max_residual * (1.0 - BAND), max_residual * (1.0 + BAND));
            count_banded(
                x,
                y,
                m,
                move |m: &[f64; 9], x, y, u, v| $classify(m, x, y, u, v, band),
                $kernel,
                max_residual,
                needed,
            )
        }

        fn $name(
            x: &[Vector2<f64>],
            y: &[Vector2<f64>],
            m: &[f64; 9],
            max_residual: f64,
            needed: usize,
        ) -> usize {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { $avx2(x, y, m, max_residual, needed) };
            }
            let band = (max_residual * (1.0 - BAND), max_residual * (1.0 + BAND));
            count_banded(
                x,
                y,
                m,
                move |m: &[f64; 9], x, y, u, v| $classify(m, x, y, u, v, band),
                $kernel,
                max_residual,
                needed,
            )
        }
    };
}

banded_counter!(
    sampson_count,
    sampson_count_avx2,
    sampson_classify,
    sampson_kernel
);
banded_counter!(
    transfer_count,
    transfer_count_avx2,
    transfer_classify,
    transfer_kernel
);

/// Inlier count under the Sampson error (the fast path of the epipolar estimators): the same
/// count as comparing [`sampson_error_squared`] with `max_residual` point by point, with an early
/// exit below `needed` (see [`Estimator::count_inliers`]).
pub fn count_sampson_inliers(
    m: &Matrix3<f64>,
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    max_residual: f64,
    needed: usize,
) -> usize {
    sampson_count(x, y, &row_major(m), max_residual, needed)
}

/// Inlier count under the transfer error (the fast path of [`HomographyDlt`]); the same count
/// as comparing [`transfer_error_squared`] with `max_residual` point by point (see
/// [`count_sampson_inliers`]).
pub fn count_transfer_inliers(
    h: &Matrix3<f64>,
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    max_residual: f64,
    needed: usize,
) -> usize {
    transfer_count(x, y, &row_major(h), max_residual, needed)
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
    fn count_inliers(
        &self,
        x: &[Self::X],
        y: &[Self::Y],
        m: &Self::Model,
        max_residual: f64,
        needed: usize,
    ) -> Option<usize> {
        Some(count_sampson_inliers(m, x, y, max_residual, needed))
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
        fundamental_seven_point_into(x, y, models);
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        sampson_residuals(m, x, y, r);
    }
    fn count_inliers(
        &self,
        x: &[Self::X],
        y: &[Self::Y],
        m: &Self::Model,
        max_residual: f64,
        needed: usize,
    ) -> Option<usize> {
        Some(count_sampson_inliers(m, x, y, max_residual, needed))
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
    fn count_inliers(
        &self,
        x: &[Self::X],
        y: &[Self::Y],
        m: &Self::Model,
        max_residual: f64,
        needed: usize,
    ) -> Option<usize> {
        Some(count_sampson_inliers(m, x, y, max_residual, needed))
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
    fn count_inliers(
        &self,
        x: &[Self::X],
        y: &[Self::Y],
        m: &Self::Model,
        max_residual: f64,
        needed: usize,
    ) -> Option<usize> {
        Some(count_transfer_inliers(m, x, y, max_residual, needed))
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
