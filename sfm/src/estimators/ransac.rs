//! RANSAC and LO-RANSAC with COLMAP's adaptive stopping and inlier-count support
//! (ties broken by the smaller residual sum).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A model estimator for robust estimation.
pub trait Estimator {
    /// One side of a correspondence (e.g. a normalised image point).
    type X: Copy;
    /// The other side of a correspondence.
    type Y: Copy;
    /// The model estimated.
    type Model: Clone;
    /// Minimal sample size.
    fn min_samples(&self) -> usize;
    /// Appends all models consistent with the sample (minimal or larger) to `models`.
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>);
    /// Squared residuals of every correspondence (same length as `x`), written to `residuals`.
    fn residuals(
        &self,
        x: &[Self::X],
        y: &[Self::Y],
        model: &Self::Model,
        residuals: &mut Vec<f64>,
    );
    /// Optional fast path: the number of correspondences whose squared residual (exactly as
    /// [`Estimator::residuals`] computes it) is `<= max_residual`. It may stop early and return
    /// any count below `needed` once `needed` can no longer be reached; a count `>= needed` is
    /// exact. `None` (the default): not implemented, RANSAC scores every model in full.
    fn count_inliers(
        &self,
        _x: &[Self::X],
        _y: &[Self::Y],
        _model: &Self::Model,
        _max_residual: f64,
        _needed: usize,
    ) -> Option<usize> {
        None
    }
}

/// Whether `model` may beat a support of `best_num_inliers` inliers: false only when the
/// estimator's [`Estimator::count_inliers`] proves it has fewer inliers (then it cannot be better
/// under [`Support::better_than`], which needs at least as many).
#[inline]
fn may_beat<E: Estimator>(
    estimator: &E,
    x: &[E::X],
    y: &[E::Y],
    model: &E::Model,
    max_residual: f64,
    best_num_inliers: usize,
) -> bool {
    match estimator.count_inliers(x, y, model, max_residual, best_num_inliers) {
        Some(count) => count >= best_num_inliers,
        None => true,
    }
}

/// RANSAC options (COLMAP's `RANSACOptions`; defaults are COLMAP's generic ones).
#[derive(Debug, Clone)]
pub struct RansacOptions {
    /// Inlier threshold on the (non-squared) residual.
    pub max_error: f64,
    /// Lower bound on the inlier ratio; bounds the number of trials.
    pub min_inlier_ratio: f64,
    /// Probability that at least one sample is outlier-free when stopping.
    pub confidence: f64,
    /// Multiplies the adaptive number of trials (COLMAP: 3).
    pub dyn_num_trials_multiplier: f64,
    /// Trials at least.
    pub min_num_trials: usize,
    /// Trials at most.
    pub max_num_trials: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        Self {
            max_error: 4.0,
            min_inlier_ratio: 0.1,
            confidence: 0.99,
            dyn_num_trials_multiplier: 3.0,
            min_num_trials: 0,
            max_num_trials: 10_000,
            seed: 0,
        }
    }
}

impl RansacOptions {
    /// Checks the option ranges; the message names the offending option.
    pub fn validate(&self) -> Result<(), String> {
        if self.max_error.is_nan() || self.max_error <= 0.0 {
            return Err(format!("max_error must be > 0, got {}", self.max_error));
        }
        if !(0.0..=1.0).contains(&self.min_inlier_ratio) {
            return Err(format!(
                "min_inlier_ratio must be in [0, 1], got {}",
                self.min_inlier_ratio
            ));
        }
        if self.confidence.is_nan() || self.confidence <= 0.0 || self.confidence >= 1.0 {
            return Err(format!(
                "confidence must be in (0, 1), got {}",
                self.confidence
            ));
        }
        if self.dyn_num_trials_multiplier.is_nan() || self.dyn_num_trials_multiplier <= 0.0 {
            return Err("dyn_num_trials_multiplier must be > 0".into());
        }
        if self.min_num_trials > self.max_num_trials {
            return Err("min_num_trials must be <= max_num_trials".into());
        }
        Ok(())
    }
}

/// Outcome of a RANSAC run.
#[derive(Debug, Clone)]
pub struct RansacReport<M> {
    /// A model with at least a minimal sample's worth of inliers was found.
    pub success: bool,
    /// Trials run.
    pub num_trials: usize,
    /// Inliers of the best model.
    pub num_inliers: usize,
    /// Sum of squared residuals of the inliers.
    pub residual_sum: f64,
    /// Inlier flag per correspondence.
    pub inlier_mask: Vec<bool>,
    /// The best model, if any.
    pub model: Option<M>,
}

/// COLMAP's `ComputeNumTrials`.
pub fn compute_num_trials(
    num_inliers: usize,
    num_samples: usize,
    sample_size: usize,
    confidence: f64,
    multiplier: f64,
) -> usize {
    if num_samples == 0 {
        return 1;
    }
    let inlier_ratio = num_inliers as f64 / num_samples as f64;
    let nom = 1.0 - confidence;
    if nom <= 0.0 {
        return usize::MAX;
    }
    let denom = 1.0 - inlier_ratio.powi(sample_size as i32);
    if denom <= 0.0 {
        return 1;
    }
    if denom >= 1.0 {
        return usize::MAX;
    }
    let trials = (nom.ln() / denom.ln() * multiplier).ceil();
    if trials >= usize::MAX as f64 {
        usize::MAX
    } else {
        trials as usize
    }
}

#[derive(Clone, Copy)]
struct Support {
    num_inliers: usize,
    residual_sum: f64,
}

impl Support {
    fn better_than(&self, other: &Support) -> bool {
        self.num_inliers > other.num_inliers
            || (self.num_inliers == other.num_inliers && self.residual_sum < other.residual_sum)
    }
}

fn evaluate(residuals: &[f64], max_residual: f64) -> Support {
    let mut support = Support {
        num_inliers: 0,
        residual_sum: 0.0,
    };
    for &r in residuals {
        if r <= max_residual {
            support.num_inliers += 1;
            support.residual_sum += r;
        }
    }
    support
}

/// Plain RANSAC.
pub fn ransac<E: Estimator>(
    estimator: &E,
    x: &[E::X],
    y: &[E::Y],
    options: &RansacOptions,
) -> RansacReport<E::Model> {
    lo_ransac::<E, E>(estimator, None, x, y, options)
}

/// LO-RANSAC (COLMAP's variant): every time the best model improves, the local estimator is
/// re-run on the current inliers (up to 10 rounds while the support keeps improving).
pub fn lo_ransac<E, L>(
    estimator: &E,
    local: Option<&L>,
    x: &[E::X],
    y: &[E::Y],
    options: &RansacOptions,
) -> RansacReport<E::Model>
where
    E: Estimator,
    L: Estimator<X = E::X, Y = E::Y, Model = E::Model>,
{
    let n = x.len().min(y.len());
    let sample_size = estimator.min_samples();
    let mut report = RansacReport {
        success: false,
        num_trials: 0,
        num_inliers: 0,
        residual_sum: 0.0,
        inlier_mask: vec![false; n],
        model: None,
    };
    if n < sample_size || sample_size == 0 || options.validate().is_err() {
        return report;
    }
    let max_residual = options.max_error * options.max_error;
    // Trial budget implied by the assumed minimum inlier ratio (COLMAP: on 100000 samples).
    let budget = compute_num_trials(
        (options.min_inlier_ratio * 100_000.0) as usize,
        100_000,
        sample_size,
        options.confidence,
        options.dyn_num_trials_multiplier,
    );
    let max_num_trials = options
        .max_num_trials
        .min(budget)
        .max(options.min_num_trials);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut indices: Vec<usize> = (0..n).collect();
    let mut sample_x = Vec::with_capacity(sample_size);
    let mut sample_y = Vec::with_capacity(sample_size);
    let mut models = Vec::new();
    let mut residuals = Vec::with_capacity(n);
    let mut best_support = Support {
        num_inliers: 0,
        residual_sum: f64::MAX,
    };
    let mut best_model: Option<E::Model> = None;
    let mut dyn_max_num_trials = max_num_trials;
    let mut inlier_x = Vec::new();
    let mut inlier_y = Vec::new();
    let mut local_models = Vec::new();
    while report.num_trials < max_num_trials {
        if report.num_trials >= dyn_max_num_trials && report.num_trials >= options.min_num_trials {
            break;
        }
        report.num_trials += 1;
        // Partial Fisher-Yates: the first `sample_size` entries become the sample.
        for i in 0..sample_size {
            let j = rng.random_range(i..n);
            indices.swap(i, j);
        }
        sample_x.clear();
        sample_y.clear();
        for &i in &indices[..sample_size] {
            sample_x.push(x[i]);
            sample_y.push(y[i]);
        }
        models.clear();
        estimator.estimate(&sample_x, &sample_y, &mut models);
        let mut improved = false;
        for model in &models {
            // Most hypotheses have fewer inliers than the best: count them (with early exit)
            // and score in full only those that can win, so the decisions are the same.
            if !may_beat(
                estimator,
                x,
                y,
                model,
                max_residual,
                best_support.num_inliers,
            ) {
                continue;
            }
            estimator.residuals(x, y, model, &mut residuals);
            let support = evaluate(&residuals, max_residual);
            if support.better_than(&best_support) {
                best_support = support;
                best_model = Some(model.clone());
                improved = true;
            }
        }
        if !improved {
            continue;
        }
        if let (Some(local), Some(model)) = (local, best_model.clone()) {
            let mut current = model;
            for _ in 0..10 {
                if best_support.num_inliers <= sample_size
                    || best_support.num_inliers < local.min_samples()
                {
                    break;
                }
                estimator.residuals(x, y, &current, &mut residuals);
                inlier_x.clear();
                inlier_y.clear();
                for i in 0..n {
                    if residuals[i] <= max_residual {
                        inlier_x.push(x[i]);
                        inlier_y.push(y[i]);
                    }
                }
                local_models.clear();
                local.estimate(&inlier_x, &inlier_y, &mut local_models);
                let previous = best_support.num_inliers;
                for model in &local_models {
                    if !may_beat(local, x, y, model, max_residual, best_support.num_inliers) {
                        continue;
                    }
                    local.residuals(x, y, model, &mut residuals);
                    let support = evaluate(&residuals, max_residual);
                    if support.better_than(&best_support) {
                        best_support = support;
                        best_model = Some(model.clone());
                        current = model.clone();
                    }
                }
                if best_support.num_inliers <= previous {
                    break;
                }
            }
        }
        dyn_max_num_trials = compute_num_trials(
            best_support.num_inliers,
            n,
            sample_size,
            options.confidence,
            options.dyn_num_trials_multiplier,
        );
    }
    if let Some(model) = best_model {
        estimator.residuals(x, y, &model, &mut residuals);
        for (m, r) in report.inlier_mask.iter_mut().zip(&residuals) {
            *m = *r <= max_residual;
        }
        report.num_inliers = best_support.num_inliers;
        report.residual_sum = best_support.residual_sum;
        report.success = best_support.num_inliers >= sample_size;
        report.model = Some(model);
    }
    report
}
