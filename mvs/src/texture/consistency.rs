//! Photo-consistency of a face's candidate views (Waechter et al. 2014, section 4.1; OpenMVS
//! `FaceOutlierDetection`, Gaussian clamping): the views that see something else in front of
//! the face (a tree, a passer-by that the mesh does not hold) see a colour far from the
//! others'. Each view's mean colour of the face is compared with a Gaussian fitted to the
//! inliers; views whose unnormalised Gaussian value is below a threshold are dropped, and the
//! fit is repeated until the inliers stop changing.
//!
//! Unlike Waechter and OpenMVS, the first fit is robust (median and median absolute deviation):
//! a face that three of ten views see through the same tree gets a first mean already near the
//! wall's colour, not between the wall and the tree.

use nalgebra::{Matrix3, Vector3};

use super::bake::bilinear;
use crate::ViewImage;

/// Covariance floor (colours in [0, 1]); OpenMVS's `minCovariance`: below this spread the views
/// agree and nothing is dropped.
const MIN_COVARIANCE: f64 = 1e-3;
const MAX_ITERATIONS: usize = 10;

/// Barycentric sample points of a face: the centroid, and points 60 % towards each corner.
pub(crate) const SAMPLE_WEIGHTS: [[f64; 3]; 4] = [
    [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
    [0.6, 0.2, 0.2],
    [0.2, 0.6, 0.2],
    [0.2, 0.2, 0.6],
];

/// Mean colour (in [0, 1]) of a face in an image, from bilinear samples at the centroid and
/// towards each corner; `q` are the corners in pixels.
pub(crate) fn face_colour(image: &ViewImage, q: &[(f64, f64); 3]) -> [f32; 3] {
    let mut sum = [0.0f32; 3];
    for w in SAMPLE_WEIGHTS {
        let u = w[0] * q[0].0 + w[1] * q[1].0 + w[2] * q[2].0;
        let v = w[0] * q[0].1 + w[1] * q[1].1 + w[2] * q[2].1;
        let c = bilinear(image, u, v);
        for k in 0..3 {
            sum[k] += c[k];
        }
    }
    sum.map(|s| s / (4.0 * 255.0))
}

/// Marks the inliers among a face's view colours; `threshold` is the smallest unnormalised
/// Gaussian value `exp(-d^2 / 2)` (d: Mahalanobis distance) of an inlier. With three views or
/// fewer, or if the fit fails, every view is kept.
pub(crate) fn inliers(colours: &[[f32; 3]], threshold: f64) -> Vec<bool> {
    let n = colours.len();
    let mut keep = vec![true; n];
    if n <= 3 || threshold <= 0.0 {
        return keep;
    }
    let c: Vec<Vector3<f64>> = colours
        .iter()
        .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64))
        .collect();
    // Robust start: per-channel median, and a diagonal covariance from the MAD.
    let (mut mean, mut covariance) = robust_start(&c);
    for iteration in 0..MAX_ITERATIONS {
        if iteration > 0 {
            let inl: Vec<&Vector3<f64>> =
                c.iter().zip(&keep).filter(|x| *x.1).map(|x| x.0).collect();
            let m = inl.len() as f64;
            mean = inl.iter().fold(Vector3::zeros(), |s, &x| s + x) / m;
            covariance = inl.iter().fold(Matrix3::zeros(), |s, &x| {
                let d = x - mean;
                s + d * d.transpose()
            }) / (m - 1.0);
        }
        if covariance.abs().max() < MIN_COVARIANCE {
            break;
        }
        let Some(inverse) = (covariance + Matrix3::identity() * MIN_COVARIANCE).try_inverse()
        else {
            return vec![true; n];
        };
        let next: Vec<bool> = c
            .iter()
            .map(|x| {
                let d = x - mean;
                (-0.5 * (d.transpose() * inverse * d)[0]).exp() > threshold
            })
            .collect();
        if next.iter().filter(|&&b| b).count() < 3 {
            // No majority to trust: keep what the previous fit kept.
            break;
        }
        let changed = next != keep;
        keep = next;
        if !changed && iteration > 0 {
            break;
        }
    }
    keep
}

fn robust_start(c: &[Vector3<f64>]) -> (Vector3<f64>, Matrix3<f64>) {
    let median = |mut v: Vec<f64>| {
        v.sort_unstable_by(f64::total_cmp);
        let m = v.len() / 2;
        if v.len() % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        }
    };
    let mut mean = Vector3::zeros();
    let mut covariance = Matrix3::zeros();
    for k in 0..3 {
        let med = median(c.iter().map(|x| x[k]).collect());
        let mad = median(c.iter().map(|x| (x[k] - med).abs()).collect());
        mean[k] = med;
        // 1.4826 MAD estimates the standard deviation of a normal distribution.
        covariance[(k, k)] = (1.4826 * mad).powi(2);
    }
    (mean, covariance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_minority_of_occluded_views_is_dropped() {
        // Seven views see a beige wall (small noise), three see a green tree in front of it.
        let mut colours = Vec::new();
        for i in 0..7 {
            let e = 0.01 * (i as f32 - 3.0);
            colours.push([0.8 + e, 0.7 - e, 0.55 + 0.5 * e]);
        }
        for i in 0..3 {
            let e = 0.03 * i as f32;
            colours.push([0.2 + e, 0.45, 0.15 + e]);
        }
        let keep = inliers(&colours, 6e-2);
        assert_eq!(keep, [vec![true; 7], vec![false; 3]].concat());
    }

    #[test]
    fn agreeing_views_are_all_kept() {
        let colours: Vec<[f32; 3]> = (0..6)
            .map(|i| {
                let e = 0.004 * i as f32;
                [0.5 + e, 0.5 - e, 0.5]
            })
            .collect();
        assert!(inliers(&colours, 6e-2).iter().all(|&b| b));
        // Three views or fewer: nothing to vote with.
        let few = [[0.1, 0.1, 0.1], [0.9, 0.9, 0.9], [0.5, 0.5, 0.5]];
        assert!(inliers(&few, 6e-2).iter().all(|&b| b));
    }

    #[test]
    fn face_colour_of_a_flat_image_is_its_colour() {
        let img = ViewImage::from_rgb(8, 8, vec![[51, 102, 204]; 64]);
        let c = face_colour(&img, &[(1.0, 1.0), (7.0, 2.0), (3.0, 7.0)]);
        for (got, want) in c.iter().zip([0.2f32, 0.4, 0.8]) {
            assert!((got - want).abs() < 1e-6, "{c:?}");
        }
    }
}
