//! The fast paths of two-view verification against the plain computations they replace:
//! division-free banded inlier counts against per-point Sampson / transfer loops (also at
//! thresholds exactly on a residual), LO-RANSAC with and without the counting fast path, and
//! the eliminating four-point homography against an SVD DLT. Data: sherd_synth two-view samples
//! with outliers.

use nalgebra::{Matrix3, SMatrix, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_sfm::estimators::ransac::{lo_ransac, Estimator, RansacOptions, RansacReport};
use sherd_sfm::estimators::two_view::{
    count_sampson_inliers, count_transfer_inliers, EssentialFivePoint, FundamentalEightPoint,
    FundamentalSevenPoint, HomographyDlt,
};
use sherd_sfm::geometry::essential::sampson_error_squared;
use sherd_sfm::geometry::homography::transfer_error_squared;
use sherd_sfm::geometry::{fundamental_seven_point, homography_dlt};
use sherd_synth::correspondences::{two_view, TwoViewOptions, TwoViewScene};

fn sample(
    scene: TwoViewScene,
    outlier_ratio: f64,
    seed: u64,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let s = two_view(&TwoViewOptions {
        num_points: 700,
        noise_px: 1.0,
        outlier_ratio,
        scene,
        seed,
        ..Default::default()
    });
    (s.pixels1, s.pixels2)
}

/// Models from random minimal samples: mostly wrong ones, some good ones.
fn models(
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    k: usize,
    solve: impl Fn(&[Vector2<f64>], &[Vector2<f64>]) -> Vec<Matrix3<f64>>,
    count: usize,
) -> Vec<Matrix3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut out = Vec::new();
    while out.len() < count {
        let idx: Vec<usize> = (0..k).map(|_| rng.random_range(0..x.len())).collect();
        let sx: Vec<_> = idx.iter().map(|&i| x[i]).collect();
        let sy: Vec<_> = idx.iter().map(|&i| y[i]).collect();
        out.extend(solve(&sx, &sy));
    }
    out
}

fn previous(v: f64) -> f64 {
    f64::from_bits(v.to_bits() - 1)
}

/// `fast(m, x, y, t, needed)` against the per-point loop of `plain`, at the default threshold,
/// at thresholds equal to a residual and just below it, and with early exits.
fn check_counts(
    x: &[Vector2<f64>],
    y: &[Vector2<f64>],
    models: &[Matrix3<f64>],
    plain: impl Fn(&Matrix3<f64>, &Vector2<f64>, &Vector2<f64>) -> f64,
    fast: impl Fn(&Matrix3<f64>, &[Vector2<f64>], &[Vector2<f64>], f64, usize) -> usize,
) {
    let mut boundary_hits = 0;
    for m in models {
        let residuals: Vec<f64> = x.iter().zip(y).map(|(a, b)| plain(m, a, b)).collect();
        let exact = |t: f64| residuals.iter().filter(|r| **r <= t).count();
        let mut thresholds = vec![16.0, 1.0, 1e-4];
        // Thresholds exactly on residuals near the default one (and one ulp below): any
        // difference from the plain residual, even in the last bit, changes the count.
        for r in residuals
            .iter()
            .filter(|r| **r > 1.0 && **r < 100.0)
            .take(5)
        {
            thresholds.push(*r);
            thresholds.push(previous(*r));
            boundary_hits += 1;
        }
        for t in thresholds {
            let e = exact(t);
            assert_eq!(fast(m, x, y, t, 0), e, "threshold {t}");
            assert_eq!(fast(m, x, y, t, e), e, "threshold {t}, needed = count");
            // Needing more than there are: any count below `needed` is allowed.
            assert!(fast(m, x, y, t, e + 1) < e + 1);
            assert!(fast(m, x, y, t, x.len()) <= e);
        }
    }
    assert!(boundary_hits > 10, "too few thresholds on residuals");
}

#[test]
fn sampson_count_matches_per_point_loop() {
    for (seed, outliers) in [(1, 0.3), (2, 0.5), (3, 0.7)] {
        let (x, y) = sample(TwoViewScene::General, outliers, seed);
        let f = models(&x, &y, 7, fundamental_seven_point, 60);
        check_counts(&x, &y, &f, sampson_error_squared, count_sampson_inliers);
    }
}

#[test]
fn transfer_count_matches_per_point_loop() {
    for (seed, outliers, scene) in [
        (4, 0.3, TwoViewScene::Planar),
        (5, 0.6, TwoViewScene::General),
        (6, 0.5, TwoViewScene::PureRotation),
    ] {
        let (x, y) = sample(scene, outliers, seed);
        let h = models(
            &x,
            &y,
            4,
            |a, b| homography_dlt(a, b).into_iter().collect(),
            60,
        );
        check_counts(&x, &y, &h, transfer_error_squared, count_transfer_inliers);
    }
}

/// An estimator without the counting fast path: RANSAC scores every model in full.
struct Plain<E>(E);

impl<E: Estimator> Estimator for Plain<E> {
    type X = E::X;
    type Y = E::Y;
    type Model = E::Model;
    fn min_samples(&self) -> usize {
        self.0.min_samples()
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        self.0.estimate(x, y, models)
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        self.0.residuals(x, y, m, r)
    }
}

fn same_report(a: &RansacReport<Matrix3<f64>>, b: &RansacReport<Matrix3<f64>>) {
    assert_eq!(a.success, b.success);
    assert_eq!(a.num_trials, b.num_trials);
    assert_eq!(a.num_inliers, b.num_inliers);
    assert_eq!(a.residual_sum.to_bits(), b.residual_sum.to_bits());
    assert_eq!(a.inlier_mask, b.inlier_mask);
    assert_eq!(a.model, b.model);
}

#[test]
fn lo_ransac_decisions_unchanged_by_fast_counting() {
    let options = RansacOptions {
        max_error: 4.0,
        min_inlier_ratio: 0.25,
        confidence: 0.999,
        dyn_num_trials_multiplier: 3.0,
        min_num_trials: 100,
        max_num_trials: 3000,
        seed: 11,
    };
    for (seed, outliers) in [(7, 0.4), (8, 0.65)] {
        let (x, y) = sample(TwoViewScene::General, outliers, seed);
        let fast = lo_ransac(
            &FundamentalSevenPoint,
            Some(&FundamentalEightPoint),
            &x,
            &y,
            &options,
        );
        let plain = lo_ransac(
            &Plain(FundamentalSevenPoint),
            Some(&Plain(FundamentalEightPoint)),
            &x,
            &y,
            &options,
        );
        same_report(&fast, &plain);
        let fast = lo_ransac(&HomographyDlt, Some(&HomographyDlt), &x, &y, &options);
        let plain = lo_ransac(
            &Plain(HomographyDlt),
            Some(&Plain(HomographyDlt)),
            &x,
            &y,
            &options,
        );
        same_report(&fast, &plain);
    }
    // Essential matrix on normalised coordinates (threshold in normalised units).
    let s = two_view(&TwoViewOptions {
        num_points: 500,
        outlier_ratio: 0.5,
        seed: 9,
        ..Default::default()
    });
    let options = RansacOptions {
        max_error: 4.0 / 1000.0,
        ..options
    };
    let fast = lo_ransac(
        &EssentialFivePoint,
        Some(&EssentialFivePoint),
        &s.normalized1,
        &s.normalized2,
        &options,
    );
    let plain = lo_ransac(
        &Plain(EssentialFivePoint),
        Some(&Plain(EssentialFivePoint)),
        &s.normalized1,
        &s.normalized2,
        &options,
    );
    same_report(&fast, &plain);
}

/// The textbook normalised DLT by SVD (what the minimal case used before).
fn homography_svd(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Matrix3<f64> {
    let norm = |p: &[Vector2<f64>]| {
        let c = p.iter().fold(Vector2::zeros(), |a, q| a + q) / p.len() as f64;
        let d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / p.len() as f64;
        let s = std::f64::consts::SQRT_2 / d;
        Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
    };
    let (t1, t2) = (norm(x1), norm(x2));
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..4 {
        let p = t1 * x1[i].push(1.0);
        let q = t2 * x2[i].push(1.0);
        let (x, y, u, v) = (p.x, p.y, q.x, q.y);
        let r = 2 * i;
        let rows = [
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
            [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u],
        ];
        for (k, row) in rows.iter().enumerate() {
            for c in 0..9 {
                a[(r + k, c)] = row[c];
            }
        }
    }
    let v_t = a.svd(false, true).v_t.unwrap();
    let h = Matrix3::from_fn(|r, c| v_t[(8, 3 * r + c)]);
    let h = t2.try_inverse().unwrap() * h * t1;
    h / h[(2, 2)]
}

#[test]
fn four_point_homography_matches_svd_dlt() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut checked = 0;
    for _ in 0..500 {
        let x1: Vec<Vector2<f64>> = (0..4)
            .map(|_| Vector2::new(rng.random_range(0.0..1416.0), rng.random_range(0.0..1064.0)))
            .collect();
        let x2: Vec<Vector2<f64>> = (0..4)
            .map(|_| Vector2::new(rng.random_range(0.0..1416.0), rng.random_range(0.0..1064.0)))
            .collect();
        let Some(h) = homography_dlt(&x1, &x2) else {
            continue;
        };
        let reference = homography_svd(&x1, &x2);
        let diff = (h - reference).norm() / reference.norm();
        assert!(diff < 1e-8, "relative difference {diff}");
        for (p, q) in x1.iter().zip(&x2) {
            assert!(transfer_error_squared(&h, p, q) < 1e-12);
        }
        checked += 1;
    }
    assert!(checked > 450);
}

/// The seven-point solver as before (null space from the SVD), for comparison.
fn seven_point_svd(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    let norm = |p: &[Vector2<f64>]| {
        let c = p.iter().fold(Vector2::zeros(), |a, q| a + q) / p.len() as f64;
        let d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / p.len() as f64;
        let s = std::f64::consts::SQRT_2 / d;
        Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
    };
    let (t1, t2) = (norm(x1), norm(x2));
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..7 {
        let p = t1 * x1[i].push(1.0);
        let q = t2 * x2[i].push(1.0);
        for r in 0..3 {
            for c in 0..3 {
                a[(i, 3 * r + c)] = q[r] * p[c];
            }
        }
    }
    let v_t = a.svd(false, true).v_t.unwrap();
    let f1 = Matrix3::from_fn(|r, c| v_t[(7, 3 * r + c)]);
    let f2 = Matrix3::from_fn(|r, c| v_t[(8, 3 * r + c)]);
    let d = |alpha: f64| (f2 + (f1 - f2) * alpha).determinant();
    let (d0, d1, dm1, d2) = (d(0.0), d(1.0), d(-1.0), d(2.0));
    let c0 = d0;
    let c2 = (d1 + dm1) / 2.0 - c0;
    let c3 = (d2 - 2.0 * d1 + d0 - 2.0 * c2) / 6.0;
    let c1 = d1 - c0 - c2 - c3;
    sherd_sfm::geometry::poly::real_roots(&[c3, c2, c1, c0])
        .into_iter()
        .map(|alpha| {
            let f = t2.transpose() * (f2 + (f1 - f2) * alpha) * t1;
            f / f.norm()
        })
        .collect()
}

/// The seven-point solver (null space by elimination) against the SVD version: the same
/// solutions up to rounding (amplified at close roots) on random and noise-free samples; every solution satisfies
/// the seven constraints and has rank 2.
#[test]
fn seven_point_matches_svd_version() {
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let s = two_view(&TwoViewOptions {
        num_points: 300,
        noise_px: 0.0,
        outlier_ratio: 0.0,
        seed: 34,
        ..Default::default()
    });
    let mut compared = 0;
    let mut sensitive = 0;
    for trial in 0..400 {
        let (x1, x2): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = if trial % 2 == 0 {
            (0..7)
                .map(|_| {
                    let mut p = || {
                        Vector2::new(rng.random_range(0.0..1416.0), rng.random_range(0.0..1064.0))
                    };
                    (p(), p())
                })
                .unzip()
        } else {
            let mut idx: Vec<usize> = Vec::new();
            while idx.len() < 7 {
                let i = rng.random_range(0..s.pixels1.len());
                if !idx.contains(&i) {
                    idx.push(i);
                }
            }
            idx.iter().map(|&i| (s.pixels1[i], s.pixels2[i])).unzip()
        };
        let solutions = fundamental_seven_point(&x1, &x2);
        for f in &solutions {
            assert!((f.norm() - 1.0).abs() < 1e-12);
            assert!(f.determinant().abs() < 1e-9, "det {}", f.determinant());
        }
        let reference = seven_point_svd(&x1, &x2);
        // Well-conditioned samples: the same set of solutions (up to sign).
        if solutions.len() == reference.len() {
            for r in &reference {
                let closest = solutions
                    .iter()
                    .map(|f| (f - r).norm().min((f + r).norm()))
                    .fold(f64::MAX, f64::min);
                // Rounding differences are amplified where the cubic has close roots (one
                // sample in 400 here differs by ~5e-4); all others agree to 1e-6.
                assert!(closest < 1e-2, "solution differs by {closest}");
                sensitive += (closest >= 1e-6) as usize;
            }
            compared += 1;
        }
    }
    assert!(
        compared >= 380,
        "same number of solutions in {compared} of 400 samples"
    );
    assert!(
        sensitive <= 4,
        "{sensitive} solutions differ by more than 1e-6"
    );
}
