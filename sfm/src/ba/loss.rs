//! Robust loss functions on the squared residual norm `s` (Ceres' definitions, scale `a`).

/// A robust loss `rho(s)` applied to the squared norm of each observation's residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LossFunction {
    /// `rho(s) = s`.
    Trivial,
    /// `s` for `s <= a^2`, else `2 a sqrt(s) - a^2`.
    Huber(f64),
    /// `a^2 log(1 + s / a^2)`.
    Cauchy(f64),
    /// `2 a^2 (sqrt(1 + s / a^2) - 1)`.
    SoftL1(f64),
}

impl LossFunction {
    /// `(rho(s), rho'(s))`.
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            LossFunction::Trivial => (s, 1.0),
            LossFunction::Huber(a) => {
                let a2 = a * a;
                if s <= a2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * a * r - a2, a / r)
                }
            }
            LossFunction::Cauchy(a) => {
                let a2 = a * a;
                let inv = 1.0 / a2;
                let sum = 1.0 + s * inv;
                (a2 * sum.ln(), 1.0 / sum)
            }
            LossFunction::SoftL1(a) => {
                let a2 = a * a;
                let sum = 1.0 + s / a2;
                let root = sum.sqrt();
                (2.0 * a2 * (root - 1.0), 1.0 / root)
            }
        }
    }

    /// The scale, if any, must be positive and finite.
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            LossFunction::Trivial => Ok(()),
            LossFunction::Huber(a) | LossFunction::Cauchy(a) | LossFunction::SoftL1(a) => {
                if a.is_finite() && a > 0.0 {
                    Ok(())
                } else {
                    Err(format!("loss scale must be positive and finite, got {a}"))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        for loss in [
            LossFunction::Trivial,
            LossFunction::Huber(1.5),
            LossFunction::Cauchy(0.7),
            LossFunction::SoftL1(2.0),
        ] {
            for s in [0.01, 0.5, 1.0, 3.0, 40.0] {
                let h = 1e-6 * s;
                let numeric = (loss.evaluate(s + h).0 - loss.evaluate(s - h).0) / (2.0 * h);
                let (_, analytic) = loss.evaluate(s);
                assert!(
                    (numeric - analytic).abs() < 1e-6,
                    "{loss:?} at {s}: {numeric} vs {analytic}"
                );
            }
            // All losses agree with the squared norm near zero.
            let (value, _) = loss.evaluate(1e-8);
            assert!((value - 1e-8).abs() < 1e-14);
        }
    }
}
