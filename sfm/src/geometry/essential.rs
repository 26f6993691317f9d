//! Essential matrix: the five-point solver (Stewénius' Gröbner-basis formulation of Nistér's
//! problem), the Sampson residual and the essential matrix of a relative pose.
//!
//! Convention: `x2^T E x1 = 0` with `E = [t]x R` for `cam2_from_cam1 = (R, t)`.

// Index loops mirror the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, Matrix3, SMatrix, Vector2, Vector3};
use sherd_geometry::Rigid3;
use std::sync::OnceLock;

/// Monomials of degree <= 3 in (x, y, z), in the solver's order: the ten cubics (eliminated),
/// then the quotient-ring basis x^2, xy, xz, y^2, yz, z^2, x, y, z, 1.
const MONOMIALS: [(u8, u8, u8); 20] = [
    (3, 0, 0),
    (2, 1, 0),
    (2, 0, 1),
    (1, 2, 0),
    (1, 1, 1),
    (1, 0, 2),
    (0, 3, 0),
    (0, 2, 1),
    (0, 1, 2),
    (0, 0, 3),
    (2, 0, 0),
    (1, 1, 0),
    (1, 0, 1),
    (0, 2, 0),
    (0, 1, 1),
    (0, 0, 2),
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (0, 0, 0),
];

type Poly = [f64; 20];

/// `PRODUCT[i][j]`: index of monomial i times monomial j, or 255 if the degree exceeds 3.
fn product_table() -> &'static [[u8; 20]; 20] {
    static TABLE: OnceLock<[[u8; 20]; 20]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut table = [[255u8; 20]; 20];
        for (i, a) in MONOMIALS.iter().enumerate() {
            for (j, b) in MONOMIALS.iter().enumerate() {
                let m = (a.0 + b.0, a.1 + b.1, a.2 + b.2);
                if let Some(k) = MONOMIALS.iter().position(|&q| q == m) {
                    table[i][j] = k as u8;
                }
            }
        }
        table
    })
}

fn mul(a: &Poly, b: &Poly) -> Poly {
    let table = product_table();
    let mut out = [0.0; 20];
    // Entries before the first non-zero one are skipped anyway: start the loops there (the
    // linear and quadratic polynomials of the solver are zero in their leading entries).
    let start_a = a.iter().position(|v| *v != 0.0).unwrap_or(20);
    let start_b = b.iter().position(|v| *v != 0.0).unwrap_or(20);
    for i in start_a..20 {
        if a[i] == 0.0 {
            continue;
        }
        for j in start_b..20 {
            if b[j] == 0.0 {
                continue;
            }
            let k = table[i][j];
            if k != 255 {
                out[k as usize] += a[i] * b[j];
            }
        }
    }
    out
}

fn add(a: &Poly, b: &Poly, scale_b: f64) -> Poly {
    let mut out = *a;
    for (o, v) in out.iter_mut().zip(b) {
        *o += scale_b * v;
    }
    out
}

fn set_constraints<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::StorageMut<f64, R, C>>(
    constraints: &mut nalgebra::Matrix<f64, R, C, S>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) {
    for (i, (p, q)) in x1.iter().zip(x2).enumerate() {
        let a = p.push(1.0);
        let b = q.push(1.0);
        for r in 0..3 {
            for c in 0..3 {
                constraints[(i, 3 * r + c)] = b[r] * a[c];
            }
        }
    }
}

/// Essential matrices consistent with `>= 5` correspondences (normalised coordinates). With more
/// than five points the null space is the least-squares one. Returns up to 10 unit-norm matrices.
pub fn essential_five_point(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    let n = x1.len().min(x2.len());
    if n < 5 {
        return Vec::new();
    }
    // E = x X + y Y + z Z + W from the four null-space vectors (rows 5..9 of V^T). Up to nine
    // points the constraint matrix is padded to 9x9 and kept on the stack.
    let mut basis = [[0.0; 9]; 4];
    if n <= 9 {
        let mut constraints = SMatrix::<f64, 9, 9>::zeros();
        set_constraints(&mut constraints, &x1[..n], &x2[..n]);
        let Some(v_t) = constraints.svd(false, true).v_t else {
            return Vec::new();
        };
        for (k, b) in basis.iter_mut().enumerate() {
            for (i, v) in b.iter_mut().enumerate() {
                *v = v_t[(5 + k, i)];
            }
        }
    } else {
        let mut constraints = DMatrix::<f64>::zeros(n, 9);
        set_constraints(&mut constraints, &x1[..n], &x2[..n]);
        let Some(v_t) = constraints.svd(false, true).v_t else {
            return Vec::new();
        };
        if v_t.nrows() < 9 {
            return Vec::new();
        }
        for (k, b) in basis.iter_mut().enumerate() {
            for (i, v) in b.iter_mut().enumerate() {
                *v = v_t[(5 + k, i)];
            }
        }
    }
    let mut e = [[[0.0; 20]; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let k = 3 * r + c;
            e[r][c][16] = basis[0][k];
            e[r][c][17] = basis[1][k];
            e[r][c][18] = basis[2][k];
            e[r][c][19] = basis[3][k];
        }
    }
    let mut equations: Vec<Poly> = Vec::with_capacity(10);
    // det(E) = 0.
    let minor = |a: usize, b: usize, c: usize, d: usize| -> Poly {
        add(&mul(&e[1][a], &e[2][b]), &mul(&e[1][c], &e[2][d]), -1.0)
    };
    let det = add(
        &add(
            &mul(&e[0][0], &minor(1, 2, 2, 1)),
            &mul(&e[0][1], &minor(0, 2, 2, 0)),
            -1.0,
        ),
        &mul(&e[0][2], &minor(0, 1, 1, 0)),
        1.0,
    );
    equations.push(det);
    // 2 E E^T E - trace(E E^T) E = 0.
    let mut eet = [[[0.0; 20]; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut s = [0.0; 20];
            for k in 0..3 {
                s = add(&s, &mul(&e[i][k], &e[j][k]), 1.0);
            }
            eet[i][j] = s;
        }
    }
    let trace = add(&add(&eet[0][0], &eet[1][1], 1.0), &eet[2][2], 1.0);
    for i in 0..3 {
        for j in 0..3 {
            let mut s = [0.0; 20];
            for k in 0..3 {
                s = add(&s, &mul(&eet[i][k], &e[k][j]), 1.0);
            }
            let eq = add(&mul(&trace, &e[i][j]), &s, -2.0);
            equations.push(eq);
        }
    }
    // Eliminate the cubic monomials: A_cubic * m_cubic + A_rest * m_rest = 0.
    let mut a_cubic = SMatrix::<f64, 10, 10>::zeros();
    let mut a_rest = SMatrix::<f64, 10, 10>::zeros();
    for (i, eq) in equations.iter().enumerate() {
        for j in 0..10 {
            a_cubic[(i, j)] = eq[j];
            a_rest[(i, j)] = eq[10 + j];
        }
    }
    let Some(reduced) = a_cubic.lu().solve(&a_rest) else {
        return Vec::new();
    };
    // Action matrix of multiplication by x on the basis [x^2, xy, xz, y^2, yz, z^2, x, y, z, 1]:
    // x * (x^2, xy, xz, y^2, yz, z^2) are the cubics 0..6; x * (x, y, z, 1) are basis entries.
    let mut action = SMatrix::<f64, 10, 10>::zeros();
    for row in 0..6 {
        for col in 0..10 {
            action[(row, col)] = -reduced[(row, col)];
        }
    }
    action[(6, 0)] = 1.0;
    action[(7, 1)] = 1.0;
    action[(8, 2)] = 1.0;
    action[(9, 6)] = 1.0;
    if !action.iter().all(|v| v.is_finite()) {
        return Vec::new();
    }
    // Real eigenvalues from a fixed-size real Schur form (no heap); the eigenvector of each
    // is the monomial vector (x^2, .., x, y, z, 1): fix its last entry to 1 and solve the
    // first nine rows of (A - lambda I) v = 0.
    let Some(schur) = nalgebra::Schur::try_new(action, f64::EPSILON, 1000) else {
        return Vec::new();
    };
    let values = schur.complex_eigenvalues();
    let mut out = Vec::new();
    for lambda in values.iter() {
        if lambda.im.abs() > 1e-8 * (1.0 + lambda.re.abs()) {
            continue;
        }
        let mut m = SMatrix::<f64, 9, 9>::zeros();
        let mut rhs = nalgebra::SVector::<f64, 9>::zeros();
        for r in 0..9 {
            for c in 0..9 {
                m[(r, c)] = action[(r, c)] - if r == c { lambda.re } else { 0.0 };
            }
            rhs[r] = -action[(r, 9)];
        }
        let Some(v) = m.lu().solve(&rhs) else {
            continue;
        };
        // As the unit eigenvector's last entry w = 1 / |(v, 1)|: skip w < 1e-12.
        let norm2 = v.norm_squared() + 1.0;
        if !(norm2.is_finite() && norm2 < 1e24) {
            continue;
        }
        let (x, y, z) = (v[6], v[7], v[8]);
        let mut essential = Matrix3::zeros();
        for r in 0..3 {
            for c in 0..3 {
                let i = 3 * r + c;
                essential[(r, c)] =
                    x * basis[0][i] + y * basis[1][i] + z * basis[2][i] + basis[3][i];
            }
        }
        let norm = essential.norm();
        if norm > 0.0 && norm.is_finite() {
            out.push(essential / norm);
        }
    }
    out
}

/// Squared Sampson distance of a correspondence to the epipolar geometry `x2^T M x1 = 0`
/// (M an essential or fundamental matrix, points in the matching coordinates).
#[inline]
pub fn sampson_error_squared(m: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    let a = x1.push(1.0);
    let b = x2.push(1.0);
    let m_a = m * a;
    let mt_b = m.transpose() * b;
    let e = b.dot(&m_a);
    let denom = m_a.x * m_a.x + m_a.y * m_a.y + mt_b.x * mt_b.x + mt_b.y * mt_b.y;
    if denom <= 0.0 {
        return f64::MAX;
    }
    e * e / denom
}

/// `E = [t]x R` of `cam2_from_cam1`.
pub fn essential_from_pose(cam2_from_cam1: &Rigid3) -> Matrix3<f64> {
    let r = cam2_from_cam1.rotation.to_rotation_matrix().into_inner();
    cross_matrix(&cam2_from_cam1.translation) * r
}

pub(crate) fn cross_matrix(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}
