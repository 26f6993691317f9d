//! Lens distortion of normalised image coordinates, with analytic Jacobians.
//!
//! Two families cover the supported COLMAP models:
//! - Brown-Conrady (`SIMPLE_RADIAL`, `RADIAL`, `OPENCV`, `FULL_OPENCV`): a rational radial factor
//!   `(1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)` plus tangential `p1, p2`.
//! - Kannala-Brandt fisheye (`SIMPLE_RADIAL_FISHEYE`, `RADIAL_FISHEYE`, `OPENCV_FISHEYE`), in
//!   COLMAP 3.8's form: `θ = atan(r)`, `θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`, and the
//!   distorted point is `(u, v) θd / r`.
//!
//! Each model's extra parameters are mapped onto the general coefficient vector of its family,
//! so one evaluation (and one Jacobian) serves every model of that family.

use nalgebra::{Matrix2, Point2, Vector2};

/// General Brown coefficients, in this order: k1, k2, k3, k4, k5, k6, p1, p2.
pub(crate) const BROWN_LEN: usize = 8;
/// General fisheye coefficients: k1, k2, k3, k4.
pub(crate) const FISHEYE_LEN: usize = 4;
/// Largest number of general coefficients of any family.
pub(crate) const MAX_COEFFS: usize = BROWN_LEN;

/// The distortion family of a model and where its extra parameters go in the general vector.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Family {
    None,
    /// `map[i]` is the general Brown index of the model's i-th extra parameter.
    Brown(&'static [usize]),
    /// `map[i]` is the general fisheye index of the model's i-th extra parameter.
    Fisheye(&'static [usize]),
}

/// A distortion evaluation: the distorted point, its Jacobian w.r.t. the undistorted point and
/// w.r.t. the general coefficients of the family (columns beyond the family's length are zero).
pub(crate) struct Distorted {
    pub point: Point2<f64>,
    pub d_point: Matrix2<f64>,
    pub d_coeffs: [Vector2<f64>; MAX_COEFFS],
}

impl Family {
    /// Expands the model's extra parameters into the family's general coefficient vector.
    fn general(&self, extra: &[f64]) -> [f64; MAX_COEFFS] {
        let mut c = [0.0; MAX_COEFFS];
        if let Family::Brown(map) | Family::Fisheye(map) = self {
            for (&g, &value) in map.iter().zip(extra) {
                c[g] = value;
            }
        }
        c
    }

    /// Maps the general coefficient columns back onto the model's extra parameters.
    pub fn map(&self) -> &'static [usize] {
        match self {
            Family::None => &[],
            Family::Brown(map) | Family::Fisheye(map) => map,
        }
    }

    /// Distorts a normalised point (on the z = 1 plane) with the model's extra parameters.
    pub fn distort(&self, extra: &[f64], xy: Point2<f64>) -> Distorted {
        let c = self.general(extra);
        match self {
            Family::None => Distorted {
                point: xy,
                d_point: Matrix2::identity(),
                d_coeffs: [Vector2::zeros(); MAX_COEFFS],
            },
            Family::Brown(_) => brown(&c, xy),
            Family::Fisheye(_) => fisheye(&c, xy),
        }
    }

    /// Inverts `distort` by Newton's method with the analytic Jacobian, starting from the
    /// distorted point. `tolerance` is the wanted residual in normalised units.
    pub fn undistort(&self, extra: &[f64], distorted: Point2<f64>, tolerance: f64) -> Point2<f64> {
        if let Family::None = self {
            return distorted;
        }
        const MAX_ITERATIONS: usize = 100;
        let mut xy = distorted;
        for _ in 0..MAX_ITERATIONS {
            let d = self.distort(extra, xy);
            let residual = d.point - distorted;
            if residual.norm() <= tolerance {
                break;
            }
            let Some(inverse) = d.d_point.try_inverse() else {
                break;
            };
            let step = inverse * residual;
            if !step.iter().all(|s| s.is_finite()) {
                break;
            }
            xy -= step;
            // A step below the spacing of doubles cannot improve further.
            if step.norm() <= f64::EPSILON * (1.0 + xy.coords.norm()) {
                break;
            }
        }
        xy
    }
}

fn brown(c: &[f64; MAX_COEFFS], xy: Point2<f64>) -> Distorted {
    let [k1, k2, k3, k4, k5, k6, p1, p2] = *c;
    let (u, v) = (xy.x, xy.y);
    let (u2, v2, uv) = (u * u, v * v, u * v);
    let r2 = u2 + v2;
    let r4 = r2 * r2;
    let r6 = r4 * r2;
    let num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
    let den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6;
    let radial = num / den;
    let d_num = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
    let d_den = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
    // d radial / d r².
    let d_radial = (d_num * den - num * d_den) / (den * den);

    let point = Point2::new(
        u * radial + 2.0 * p1 * uv + p2 * (r2 + 2.0 * u2),
        v * radial + 2.0 * p2 * uv + p1 * (r2 + 2.0 * v2),
    );
    let d_point = Matrix2::new(
        radial + 2.0 * u2 * d_radial + 2.0 * p1 * v + 6.0 * p2 * u,
        2.0 * uv * d_radial + 2.0 * p1 * u + 2.0 * p2 * v,
        2.0 * uv * d_radial + 2.0 * p2 * v + 2.0 * p1 * u,
        radial + 2.0 * v2 * d_radial + 2.0 * p2 * u + 6.0 * p1 * v,
    );
    let uv_vec = Vector2::new(u, v);
    let d_radial_d_k = [
        r2 / den,
        r4 / den,
        r6 / den,
        -num * r2 / (den * den),
        -num * r4 / (den * den),
        -num * r6 / (den * den),
    ];
    let mut d_coeffs = [Vector2::zeros(); MAX_COEFFS];
    for (col, d) in d_coeffs.iter_mut().zip(d_radial_d_k) {
        *col = uv_vec * d;
    }
    d_coeffs[6] = Vector2::new(2.0 * uv, r2 + 2.0 * v2);
    d_coeffs[7] = Vector2::new(r2 + 2.0 * u2, 2.0 * uv);
    Distorted {
        point,
        d_point,
        d_coeffs,
    }
}

fn fisheye(c: &[f64; MAX_COEFFS], xy: Point2<f64>) -> Distorted {
    let [k1, k2, k3, k4, ..] = *c;
    let (u, v) = (xy.x, xy.y);
    let r2 = u * u + v * v;
    let r = r2.sqrt();
    // Below this radius the closed form loses digits to cancellation; the series is exact to
    // O(r⁴) there, far below double precision.
    const SERIES_RADIUS: f64 = 1e-4;
    // s = θd / r, g = (ds/dr) / r, and theta_over_r = θ / r.
    let (s, g, theta, theta_over_r) = if r < SERIES_RADIUS {
        let a = k1 - 1.0 / 3.0;
        (1.0 + a * r2, 2.0 * a, r, 1.0 - r2 / 3.0)
    } else {
        let theta = r.atan();
        let t2 = theta * theta;
        let poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
        let d_poly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
        let theta_d = theta * poly;
        let d_theta_d_dr = d_poly / (1.0 + r2);
        let s = theta_d / r;
        let g = (d_theta_d_dr * r - theta_d) / (r2 * r);
        (s, g, theta, theta / r)
    };
    let point = Point2::new(u * s, v * s);
    let d_point = Matrix2::new(s + u * u * g, u * v * g, u * v * g, s + v * v * g);
    // d θd / d k_j = θ^(2j+3); divided by r this is θ^(2j+2) θ/r.
    let t2 = theta * theta;
    let mut power = t2 * theta_over_r;
    let mut d_coeffs = [Vector2::zeros(); MAX_COEFFS];
    for col in d_coeffs.iter_mut().take(FISHEYE_LEN) {
        *col = Vector2::new(u, v) * power;
        power *= t2;
    }
    Distorted {
        point,
        d_point,
        d_coeffs,
    }
}
