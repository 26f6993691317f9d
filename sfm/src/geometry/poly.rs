//! Real roots of small univariate polynomials (companion-matrix eigenvalues, Newton-polished).

use nalgebra::DMatrix;

/// Real roots of `c[0] x^n + c[1] x^(n-1) + ... + c[n]`. Leading zero coefficients are dropped.
/// Roots whose imaginary part is small relative to their magnitude are taken as real.
pub fn real_roots(coeffs: &[f64]) -> Vec<f64> {
    let scale = coeffs.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return Vec::new();
    }
    let first = coeffs
        .iter()
        .position(|c| c.abs() > 1e-14 * scale)
        .unwrap_or(coeffs.len());
    let c = &coeffs[first..];
    let degree = c.len().saturating_sub(1);
    match degree {
        0 => return Vec::new(),
        1 => return vec![-c[1] / c[0]],
        2 => return quadratic(c[0], c[1], c[2]),
        _ => {}
    }
    if degree == 3 {
        // Fixed size for the cubic (the seven-point solver's): the same algorithm, no heap.
        let companion = nalgebra::Matrix3::new(
            -c[1] / c[0],
            -c[2] / c[0],
            -c[3] / c[0],
            1.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        );
        let eigenvalues = companion.complex_eigenvalues();
        let mut roots = Vec::with_capacity(3);
        for z in eigenvalues.iter() {
            if z.im.abs() <= 1e-6 * (1.0 + z.re.abs()) {
                roots.push(polish(c, z.re));
            }
        }
        return roots;
    }
    let mut companion = DMatrix::<f64>::zeros(degree, degree);
    for j in 0..degree {
        companion[(0, j)] = -c[j + 1] / c[0];
    }
    for i in 1..degree {
        companion[(i, i - 1)] = 1.0;
    }
    let eigenvalues = companion.complex_eigenvalues();
    let mut roots = Vec::new();
    for z in eigenvalues.iter() {
        if z.im.abs() <= 1e-6 * (1.0 + z.re.abs()) {
            roots.push(polish(c, z.re));
        }
    }
    roots
}

fn quadratic(a: f64, b: f64, c: f64) -> Vec<f64> {
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return Vec::new();
    }
    // Numerically stable form: avoid cancellation between -b and sqrt(disc).
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    if q == 0.0 {
        return vec![0.0, 0.0];
    }
    vec![q / a, c / q]
}

/// Evaluates the polynomial and its derivative (Horner).
pub fn eval_with_derivative(c: &[f64], x: f64) -> (f64, f64) {
    let mut value = 0.0;
    let mut derivative = 0.0;
    for &coeff in c {
        derivative = derivative * x + value;
        value = value * x + coeff;
    }
    (value, derivative)
}

fn polish(c: &[f64], mut x: f64) -> f64 {
    for _ in 0..5 {
        let (v, d) = eval_with_derivative(c, x);
        if d.abs() < 1e-300 {
            break;
        }
        let step = v / d;
        x -= step;
        if step.abs() < 1e-15 * (1.0 + x.abs()) {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartic_roots_match_construction() {
        // (x - 1)(x + 2)(x - 0.5)(x^2 + 1) = degree 5 with three real roots.
        let mut poly = vec![1.0];
        for factor in [[1.0, -1.0], [1.0, 2.0], [1.0, -0.5]] {
            poly = multiply(&poly, &factor);
        }
        poly = multiply(&poly, &[1.0, 0.0, 1.0]);
        let mut roots = real_roots(&poly);
        roots.sort_by(|a, b| a.total_cmp(b));
        assert_eq!(roots.len(), 3);
        for (r, e) in roots.iter().zip([-2.0, 0.5, 1.0]) {
            assert!((r - e).abs() < 1e-10, "{r} vs {e}");
        }
    }

    fn multiply(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    }
}
