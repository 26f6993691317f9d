//! Rigid and similarity transforms, COLMAP conventions (quaternions as w, x, y, z).
//!
//! A transform is named after the frames it maps: `cam_from_world` maps a point in the world
//! frame to the camera frame. Composition follows the names: `c_from_a = c_from_b * b_from_a`.

use nalgebra::{Matrix3, Matrix3x4, Point3, Quaternion, UnitQuaternion, Vector3};
use std::ops::Mul;

/// Builds a unit quaternion from COLMAP's `(w, x, y, z)`. A quaternion that is already unit to
/// within 1e-12 is kept bit-exact (so models round-trip byte-identically); otherwise it is
/// normalised. Returns `None` for a zero or non-finite quaternion.
pub fn quaternion_from_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !norm.is_finite() || norm < 1e-300 {
        return None;
    }
    if (norm - 1.0).abs() <= 1e-12 {
        Some(UnitQuaternion::new_unchecked(q))
    } else {
        Some(UnitQuaternion::new_normalize(q))
    }
}

/// COLMAP's `(w, x, y, z)` of a unit quaternion.
pub fn quaternion_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// The angle in radians of the rotation that takes `a` to `b` (0 to pi).
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    // atan2 of the relative quaternion: accurate for small angles, and sign-agnostic (q ~ -q).
    let rel = a.inverse() * b;
    2.0 * rel.imag().norm().atan2(rel.w.abs())
}

/// Nearest rotation (in the Frobenius sense) to a 3x3 matrix, as a unit quaternion.
/// Returns `None` when the matrix is not finite or degenerate.
pub fn rotation_from_matrix(m: &Matrix3<f64>) -> Option<UnitQuaternion<f64>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    if svd.singular_values.min() <= 1e-12 * svd.singular_values.max().max(1e-300) {
        return None;
    }
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    Some(UnitQuaternion::from_matrix_eps(
        &r,
        1e-15,
        100,
        UnitQuaternion::identity(),
    ))
}

/// A rigid transform `b_from_a`: `x_b = rotation * x_a + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid3 {
    /// Rotation from frame a to frame b.
    pub rotation: UnitQuaternion<f64>,
    /// Translation, in frame b.
    pub translation: Vector3<f64>,
}

impl Default for Rigid3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Rigid3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The transform `x_b = rotation * x_a + translation`.
    pub fn new(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// Maps a point from frame a to frame b.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.rotation * p + self.translation
    }

    /// Rotates a direction (no translation).
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// The inverse transform, `a_from_b`.
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// `cam_from_world` of a camera at `centre` looking at `target`, with `up` pointing up in
    /// the image (COLMAP's camera frame: x right, y down, z forward). `None` when `target` is
    /// `centre` or the view direction is parallel to `up`.
    pub fn look_at(centre: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Option<Self> {
        let z = (target - centre).try_normalize(1e-12)?;
        // y (down) = -up made orthogonal to z, so x = y x z = z x up.
        let x = z.cross(up).try_normalize(1e-12)?;
        let y = z.cross(&x);
        // Rows: the camera's axes in world coordinates.
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let rotation =
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
        Some(Self {
            rotation,
            translation: -(rotation * centre.coords),
        })
    }

    /// For a `cam_from_world` pose: the camera centre in the world frame (`-R^T t`).
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.inverse() * self.translation))
    }

    /// The 3x4 matrix `[R | t]`.
    pub fn to_matrix3x4(&self) -> Matrix3x4<f64> {
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.to_rotation_matrix().matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// From a 3x4 matrix `[R | t]`; the rotation block is projected onto the nearest rotation.
    /// Returns `None` when the block is degenerate or not finite.
    pub fn from_matrix3x4(m: &Matrix3x4<f64>) -> Option<Self> {
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
        if t.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Self {
            rotation: rotation_from_matrix(&r)?,
            translation: t,
        })
    }
}

impl Mul for Rigid3 {
    type Output = Rigid3;

    /// `c_from_a = c_from_b * b_from_a`.
    fn mul(self, rhs: Rigid3) -> Rigid3 {
        Rigid3 {
            rotation: self.rotation * rhs.rotation,
            translation: self.rotation * rhs.translation + self.translation,
        }
    }
}

impl Mul<Point3<f64>> for Rigid3 {
    type Output = Point3<f64>;

    fn mul(self, p: Point3<f64>) -> Point3<f64> {
        self.transform_point(&p)
    }
}

/// A similarity transform `b_from_a`: `x_b = scale * rotation * x_a + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sim3 {
    /// Scale factor.
    pub scale: f64,
    /// Rotation from frame a to frame b.
    pub rotation: UnitQuaternion<f64>,
    /// Translation, in frame b.
    pub translation: Vector3<f64>,
}

impl Default for Sim3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Sim3 {
    /// The identity transform (scale 1).
    pub fn identity() -> Self {
        Self {
            scale: 1.0,
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The transform `x_b = scale * rotation * x_a + translation`.
    pub fn new(scale: f64, rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            scale,
            rotation,
            translation,
        }
    }

    /// The rigid transform as a similarity with scale 1.
    pub fn from_rigid(rigid: &Rigid3) -> Self {
        Self {
            scale: 1.0,
            rotation: rigid.rotation,
            translation: rigid.translation,
        }
    }

    /// Maps a point from frame a to frame b.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        (self.rotation * p) * self.scale + self.translation
    }

    /// Rotates and scales a vector (no translation).
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        (self.rotation * v) * self.scale
    }

    /// The inverse similarity. The scale must be non-zero.
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        let scale = 1.0 / self.scale;
        Self {
            scale,
            rotation,
            translation: -(rotation * self.translation) * scale,
        }
    }

    /// The 3x4 matrix `[s R | t]`.
    pub fn to_matrix3x4(&self) -> Matrix3x4<f64> {
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.rotation.to_rotation_matrix().matrix() * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// From a 3x4 matrix `[s R | t]` (the scale is the cube root of the determinant of the
    /// left block). Returns `None` for a degenerate, reflecting or non-finite block.
    pub fn from_matrix3x4(m: &Matrix3x4<f64>) -> Option<Self> {
        let sr: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let det = sr.determinant();
        if !det.is_finite() || det <= 0.0 {
            return None;
        }
        let scale = det.cbrt();
        let rigid = Rigid3::from_matrix3x4(&{
            let mut n = *m;
            n.fixed_view_mut::<3, 3>(0, 0).copy_from(&(sr / scale));
            n
        })?;
        Some(Self {
            scale,
            rotation: rigid.rotation,
            translation: rigid.translation,
        })
    }

    /// Re-expresses a `cam_from_world` pose in the new world frame `new_world = self * world`
    /// (COLMAP's `TransformPose`): the camera keeps its place relative to the scene, and its
    /// translation is scaled with the world.
    pub fn transform_rigid(&self, cam_from_world: &Rigid3) -> Rigid3 {
        let rotation = cam_from_world.rotation * self.rotation.inverse();
        Rigid3 {
            rotation,
            translation: cam_from_world.translation * self.scale - rotation * self.translation,
        }
    }

    /// Umeyama's least-squares alignment: the similarity (or rigid transform when `with_scale`
    /// is false) minimising `sum |dst_i - T src_i|^2`. Returns `None` for fewer than 3 pairs,
    /// mismatched lengths, non-finite input or a degenerate (collinear) configuration.
    pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>], with_scale: bool) -> Option<Sim3> {
        let n = src.len();
        if n < 3 || dst.len() != n {
            return None;
        }
        let inv_n = 1.0 / n as f64;
        let mean_src = src.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords) * inv_n;
        let mean_dst = dst.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords) * inv_n;
        let mut cov = Matrix3::zeros();
        let mut var_src = 0.0;
        for (s, d) in src.iter().zip(dst) {
            let ds = s.coords - mean_src;
            let dd = d.coords - mean_dst;
            cov += dd * ds.transpose();
            var_src += ds.norm_squared();
        }
        cov *= inv_n;
        var_src *= inv_n;
        if !var_src.is_finite() || cov.iter().any(|v| !v.is_finite()) || var_src <= 0.0 {
            return None;
        }
        let svd = cov.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let sv = svd.singular_values;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| sv[b].total_cmp(&sv[a]));
        // A rank below 2 leaves the rotation about the common line undetermined.
        if sv[order[1]] <= 1e-12 * sv[order[0]].max(1e-300) {
            return None;
        }
        let mut d = Vector3::new(1.0, 1.0, 1.0);
        if u.determinant() * v_t.determinant() < 0.0 {
            d[order[2]] = -1.0;
        }
        let r = u * Matrix3::from_diagonal(&d) * v_t;
        let scale = if with_scale {
            sv.dot(&d) / var_src
        } else {
            1.0
        };
        if !scale.is_finite() || scale <= 0.0 {
            return None;
        }
        let rotation = UnitQuaternion::from_matrix_eps(&r, 1e-15, 100, UnitQuaternion::identity());
        let translation = mean_dst - (rotation * mean_src) * scale;
        Some(Sim3 {
            scale,
            rotation,
            translation,
        })
    }
}

impl Mul for Sim3 {
    type Output = Sim3;

    /// `c_from_a = c_from_b * b_from_a`.
    fn mul(self, rhs: Sim3) -> Sim3 {
        Sim3 {
            scale: self.scale * rhs.scale,
            rotation: self.rotation * rhs.rotation,
            translation: (self.rotation * rhs.translation) * self.scale + self.translation,
        }
    }
}

impl Mul<Point3<f64>> for Sim3 {
    type Output = Point3<f64>;

    fn mul(self, p: Point3<f64>) -> Point3<f64> {
        self.transform_point(&p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
        let q = Quaternion::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        UnitQuaternion::new_normalize(q)
    }

    fn random_vector(rng: &mut ChaCha8Rng, r: f64) -> Vector3<f64> {
        Vector3::new(
            rng.random_range(-r..r),
            rng.random_range(-r..r),
            rng.random_range(-r..r),
        )
    }

    fn random_rigid(rng: &mut ChaCha8Rng) -> Rigid3 {
        Rigid3::new(random_rotation(rng), random_vector(rng, 10.0))
    }

    fn random_sim(rng: &mut ChaCha8Rng) -> Sim3 {
        Sim3::new(
            rng.random_range(0.1..10.0),
            random_rotation(rng),
            random_vector(rng, 10.0),
        )
    }

    fn close(a: &Point3<f64>, b: &Point3<f64>, tol: f64) -> bool {
        (a - b).norm() <= tol * (1.0 + b.coords.norm())
    }

    #[test]
    fn rigid_compose_inverse_and_matrix_agree_with_explicit_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100 {
            let b_from_a = random_rigid(&mut rng);
            let c_from_b = random_rigid(&mut rng);
            let p = Point3::from(random_vector(&mut rng, 5.0));
            let c_from_a = c_from_b * b_from_a;
            let expected = c_from_b.transform_point(&b_from_a.transform_point(&p));
            assert!(close(&c_from_a.transform_point(&p), &expected, 1e-12));
            let back = b_from_a
                .inverse()
                .transform_point(&b_from_a.transform_point(&p));
            assert!(close(&back, &p, 1e-12));
            // Matrix form: [R t] * [p; 1].
            let m = b_from_a.to_matrix3x4();
            let mp = m * p.to_homogeneous();
            assert!(close(
                &Point3::from(mp),
                &b_from_a.transform_point(&p),
                1e-12
            ));
            let again = Rigid3::from_matrix3x4(&m).unwrap();
            assert!(rotation_angle(&again.rotation, &b_from_a.rotation) < 1e-9);
            assert!((again.translation - b_from_a.translation).norm() < 1e-12);
            // The centre maps to the origin of the camera frame.
            assert!(b_from_a.transform_point(&b_from_a.centre()).coords.norm() < 1e-9);
        }
    }

    #[test]
    fn sim_compose_inverse_and_matrix_agree_with_explicit_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..100 {
            let b_from_a = random_sim(&mut rng);
            let c_from_b = random_sim(&mut rng);
            let p = Point3::from(random_vector(&mut rng, 5.0));
            let expected = c_from_b.transform_point(&b_from_a.transform_point(&p));
            assert!(close(
                &(c_from_b * b_from_a).transform_point(&p),
                &expected,
                1e-12
            ));
            let back = b_from_a
                .inverse()
                .transform_point(&b_from_a.transform_point(&p));
            assert!(close(&back, &p, 1e-10));
            let m = b_from_a.to_matrix3x4();
            assert!(close(
                &Point3::from(m * p.to_homogeneous()),
                &b_from_a.transform_point(&p),
                1e-12
            ));
            let again = Sim3::from_matrix3x4(&m).unwrap();
            assert!((again.scale - b_from_a.scale).abs() < 1e-10 * b_from_a.scale);
            assert!(rotation_angle(&again.rotation, &b_from_a.rotation) < 1e-9);
        }
    }

    #[test]
    fn transform_rigid_keeps_image_projections_and_moves_centres() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let cam_from_world = random_rigid(&mut rng);
            let new_from_old = random_sim(&mut rng);
            let cam_from_new = new_from_old.transform_rigid(&cam_from_world);
            // The centre moves with the world.
            let c_new = new_from_old.transform_point(&cam_from_world.centre());
            assert!(close(&cam_from_new.centre(), &c_new, 1e-10));
            // A point's camera coordinates scale with the world, so its projection is kept.
            let x_old = Point3::from(random_vector(&mut rng, 5.0));
            let x_new = new_from_old.transform_point(&x_old);
            let in_cam_old = cam_from_world.transform_point(&x_old);
            let in_cam_new = cam_from_new.transform_point(&x_new);
            assert!(close(
                &in_cam_new,
                &Point3::from(in_cam_old.coords * new_from_old.scale),
                1e-10
            ));
        }
    }

    #[test]
    fn umeyama_recovers_random_similarities_and_rigid_transforms() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for trial in 0..50 {
            let truth = random_sim(&mut rng);
            let n = 3 + trial % 20;
            let src: Vec<Point3<f64>> = (0..n)
                .map(|_| Point3::from(random_vector(&mut rng, 3.0)))
                .collect();
            let dst: Vec<Point3<f64>> = src.iter().map(|p| truth.transform_point(p)).collect();
            let est = Sim3::umeyama(&src, &dst, true).unwrap();
            assert!((est.scale - truth.scale).abs() < 1e-9 * truth.scale);
            assert!(rotation_angle(&est.rotation, &truth.rotation) < 1e-8);
            assert!((est.translation - truth.translation).norm() < 1e-8);

            let rigid = Sim3::new(1.0, truth.rotation, truth.translation);
            let dst: Vec<Point3<f64>> = src.iter().map(|p| rigid.transform_point(p)).collect();
            let est = Sim3::umeyama(&src, &dst, false).unwrap();
            assert_eq!(est.scale, 1.0);
            assert!(rotation_angle(&est.rotation, &rigid.rotation) < 1e-8);
        }
    }

    #[test]
    fn umeyama_least_squares_with_noise_beats_perturbed_solutions() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let truth = random_sim(&mut rng);
        let src: Vec<Point3<f64>> = (0..40)
            .map(|_| Point3::from(random_vector(&mut rng, 3.0)))
            .collect();
        let dst: Vec<Point3<f64>> = src
            .iter()
            .map(|p| truth.transform_point(p) + random_vector(&mut rng, 0.05))
            .collect();
        let cost = |t: &Sim3| -> f64 {
            src.iter()
                .zip(&dst)
                .map(|(s, d)| (t.transform_point(s) - d).norm_squared())
                .sum()
        };
        let est = Sim3::umeyama(&src, &dst, true).unwrap();
        let best = cost(&est);
        for _ in 0..200 {
            let mut p = est;
            p.scale *= 1.0 + rng.random_range(-1e-3..1e-3);
            p.rotation =
                UnitQuaternion::from_scaled_axis(random_vector(&mut rng, 1e-3)) * p.rotation;
            p.translation += random_vector(&mut rng, 1e-3);
            assert!(cost(&p) >= best);
        }
    }

    #[test]
    fn umeyama_rejects_degenerate_input() {
        let p = |x: f64| Point3::new(x, 2.0 * x, -x);
        let line = [p(0.0), p(1.0), p(2.0), p(3.0)];
        assert!(Sim3::umeyama(&line, &line, true).is_none());
        assert!(Sim3::umeyama(&line[..2], &line[..2], true).is_none());
        assert!(Sim3::umeyama(&line, &line[..3], true).is_none());
    }

    #[test]
    fn rotation_angle_matches_axis_angle() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..100 {
            let a = random_rotation(&mut rng);
            let axis = nalgebra::Unit::new_normalize(random_vector(&mut rng, 1.0));
            let angle = rng.random_range(0.0..std::f64::consts::PI);
            let b = UnitQuaternion::from_axis_angle(&axis, angle) * a;
            assert!((rotation_angle(&a, &b) - angle).abs() < 1e-7);
            // Sign-agnostic: q and -q are the same rotation.
            let neg = UnitQuaternion::new_unchecked(-b.into_inner());
            assert!((rotation_angle(&a, &neg) - angle).abs() < 1e-7);
        }
    }

    #[test]
    fn quaternion_wxyz_keeps_unit_input_bit_exact() {
        let (w, x, y, z) = (
            0.9329575352445412,
            0.0430606519105472,
            0.35006620698597596,
            -0.07203935323086556,
        );
        let q = quaternion_from_wxyz(w, x, y, z).unwrap();
        assert_eq!(quaternion_to_wxyz(&q), [w, x, y, z]);
        let q2 = quaternion_from_wxyz(2.0, 0.0, 0.0, 0.0).unwrap();
        assert_eq!(quaternion_to_wxyz(&q2), [1.0, 0.0, 0.0, 0.0]);
        assert!(quaternion_from_wxyz(0.0, 0.0, 0.0, 0.0).is_none());
    }
}
