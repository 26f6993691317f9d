//! Cloud-to-cloud evaluation: accuracy (share of A within tau of B), completeness (share of B
//! within tau of A) and their harmonic mean, the F-score (as in Tanks and Temples / ETH3D);
//! and the points a mesh is scored by ([`area_samples`]).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use crate::MvsError;

/// Scores at one distance threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudScore {
    /// The distance threshold (scene units).
    pub tau: f64,
    /// Share of the evaluated cloud's points within `tau` of the reference.
    pub accuracy: f64,
    /// Share of the reference's points within `tau` of the evaluated cloud.
    pub completeness: f64,
    /// Harmonic mean of accuracy and completeness.
    pub f_score: f64,
}

/// Points spread evenly over a mesh's surface, `per_unit_area` of them per unit of area (each
/// face gets its share, the fractions carried from face to face), placed inside each face by a
/// low-discrepancy (R2) sequence: deterministic, so two meshes are scored alike.
pub fn area_samples(mesh: &sherd_raster::Mesh, per_unit_area: f64) -> Vec<Point3<f32>> {
    let mut out = Vec::new();
    let mut carry = 0.0;
    let mut seq = 0u64;
    for f in &mesh.faces {
        let [a, b, c] = f.map(|v| mesh.positions[v as usize].coords.cast::<f64>());
        carry += 0.5 * (b - a).cross(&(c - a)).norm() * per_unit_area;
        let n = carry.floor() as usize;
        carry -= n as f64;
        for _ in 0..n {
            seq += 1;
            let (mut u, mut v) = (
                (seq as f64 * 0.754_877_666).fract(),
                (seq as f64 * 0.569_840_291).fract(),
            );
            // Folded into the triangle.
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let p = a + (b - a) * u + (c - a) * v;
            out.push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
        }
    }
    out
}

/// Distance from each point of `queries` to its nearest neighbour in `reference`.
pub fn nearest_distances(
    queries: &[Point3<f32>],
    reference: &[Point3<f32>],
) -> Result<Vec<f64>, MvsError> {
    if reference.is_empty() {
        return Err(MvsError::InvalidOption(
            "nearest distances to an empty cloud".into(),
        ));
    }
    let points: Vec<[f64; 3]> = reference
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    let tree = ImmutableKdTree::<f64, 3>::new_from_slice(&points)
        .map_err(|e| MvsError::InvalidOption(format!("k-d tree construction failed: {e:?}")))?;
    let query: Vec<[f64; 3]> = queries
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    Ok(query
        .iter()
        .map(|q| {
            tree.query(q)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute()
                .distance
                .sqrt()
        })
        .collect())
}

/// Accuracy, completeness and F-score of `evaluated` against `reference` at each `tau`.
pub fn evaluate_clouds(
    evaluated: &[Point3<f32>],
    reference: &[Point3<f32>],
    taus: &[f64],
) -> Result<Vec<CloudScore>, MvsError> {
    if evaluated.is_empty() || reference.is_empty() {
        return Err(MvsError::InvalidOption(format!(
            "cannot evaluate clouds of {} and {} points",
            evaluated.len(),
            reference.len()
        )));
    }
    if let Some(t) = taus.iter().find(|t| !(t.is_finite() && **t > 0.0)) {
        return Err(MvsError::InvalidOption(format!("tau {t} must be positive")));
    }
    let a_to_b = nearest_distances(evaluated, reference)?;
    let b_to_a = nearest_distances(reference, evaluated)?;
    let share =
        |d: &[f64], tau: f64| d.iter().filter(|&&x| x <= tau).count() as f64 / d.len() as f64;
    Ok(taus
        .iter()
        .map(|&tau| {
            let accuracy = share(&a_to_b, tau);
            let completeness = share(&b_to_a, tau);
            let f_score = if accuracy + completeness > 0.0 {
                2.0 * accuracy * completeness / (accuracy + completeness)
            } else {
                0.0
            };
            CloudScore {
                tau,
                accuracy,
                completeness,
                f_score,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg_points(n: usize, seed: u64, scale: f32) -> Vec<Point3<f32>> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * scale
        };
        (0..n)
            .map(|_| Point3::new(next(), next(), next()))
            .collect()
    }

    #[test]
    fn matches_brute_force() {
        let a = lcg_points(400, 1, 1.0);
        let b = lcg_points(300, 2, 1.0);
        let taus = [0.03, 0.08];
        let scores = evaluate_clouds(&a, &b, &taus).unwrap();
        let dist = |p: &Point3<f32>, q: &Point3<f32>| {
            ((p[0] - q[0]) as f64)
                .hypot((p[1] - q[1]) as f64)
                .hypot((p[2] - q[2]) as f64)
        };
        for (s, &tau) in scores.iter().zip(&taus) {
            let acc = a
                .iter()
                .filter(|p| b.iter().any(|q| dist(p, q) <= tau))
                .count() as f64
                / a.len() as f64;
            let comp = b
                .iter()
                .filter(|q| a.iter().any(|p| dist(p, q) <= tau))
                .count() as f64
                / b.len() as f64;
            assert!((s.accuracy - acc).abs() < 1e-12, "{} vs {acc}", s.accuracy);
            assert!((s.completeness - comp).abs() < 1e-12);
            assert!((s.f_score - 2.0 * acc * comp / (acc + comp)).abs() < 1e-12);
            assert!(acc > 0.0 && acc < 1.0, "test should be non-trivial: {acc}");
        }
    }

    #[test]
    fn empty_cloud_is_an_error() {
        let origin = [Point3::origin()];
        assert!(evaluate_clouds(&[], &origin, &[0.1]).is_err());
        assert!(evaluate_clouds(&origin, &origin, &[0.0]).is_err());
    }
}
