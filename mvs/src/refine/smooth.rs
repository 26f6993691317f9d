//! The smoothness side: the moves found per vertex are averaged over the one-ring, weighted by
//! their confidence (a vertex without evidence follows its neighbours, a lone outlier is
//! outvoted), and the positions get a Taubin lambda/mu pass of the umbrella operator (smooths
//! without shrinking; border vertices are smoothed along the border only).

use nalgebra::Vector3;

use super::topology::Topology;

/// Confidence-weighted mean of each vertex's move and its neighbours' (the vertex's own
/// counts twice). Returns the filtered moves.
pub(crate) fn filter_moves(moves: &[f64], confidence: &[f64], topology: &Topology) -> Vec<f64> {
    (0..moves.len())
        .map(|v| {
            let mut num = 2.0 * confidence[v] * moves[v];
            let mut den = 2.0 * confidence[v];
            for &u in topology.ring.of(v) {
                num += confidence[u as usize] * moves[u as usize];
                den += confidence[u as usize];
            }
            if den > 0.0 {
                num / den
            } else {
                0.0
            }
        })
        .collect()
}

/// One umbrella step: each vertex moves `weight` of the way to the mean of its neighbours
/// (border vertices: of their border neighbours).
fn umbrella(positions: &mut [Vector3<f64>], topology: &Topology, weight: f64) {
    let before = positions.to_vec();
    for (v, p) in positions.iter_mut().enumerate() {
        let border = topology.border.of(v);
        let neighbours = if border.is_empty() {
            topology.ring.of(v)
        } else {
            border
        };
        if neighbours.is_empty() {
            continue;
        }
        let mean = neighbours
            .iter()
            .map(|&u| before[u as usize])
            .sum::<Vector3<f64>>()
            / neighbours.len() as f64;
        *p += (mean - before[v]) * weight;
    }
}

/// A Taubin pass: umbrella with `lambda`, then with the negative mu that puts the pass-band
/// frequency at 0.1 (1/lambda + 1/mu = 0.1), so that the mesh does not shrink.
pub(crate) fn taubin(positions: &mut [Vector3<f64>], topology: &Topology, lambda: f64) {
    if lambda <= 0.0 {
        return;
    }
    umbrella(positions, topology, lambda);
    let mu = -lambda / (1.0 - 0.1 * lambda);
    umbrella(positions, topology, mu);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_move_is_outvoted_and_an_unseen_vertex_follows() {
        // A fan: vertex 0 in the middle of 1..=4.
        let faces = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]];
        let t = Topology::new(5, &faces);
        let moves = [1.0, 0.0, 0.0, 0.0, 0.0];
        let conf = [1.0, 1.0, 1.0, 1.0, 1.0];
        let f = filter_moves(&moves, &conf, &t);
        assert!((f[0] - 2.0 / 6.0).abs() < 1e-12);
        let moves = [0.0, 1.0, 1.0, 1.0, 1.0];
        let conf = [0.0, 1.0, 1.0, 1.0, 1.0];
        let f = filter_moves(&moves, &conf, &t);
        assert!((f[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn taubin_keeps_a_flat_grid_flat_and_in_place() {
        // A 5x5 grid of vertices on z = 0.
        let n = 5;
        let positions: Vec<Vector3<f64>> = (0..n * n)
            .map(|i| Vector3::new((i % n) as f64, (i / n) as f64, 0.0))
            .collect();
        let mut faces = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let i = (y * n + x) as u32;
                faces.push([i, i + 1, i + n as u32 + 1]);
                faces.push([i, i + n as u32 + 1, i + n as u32]);
            }
        }
        let t = Topology::new(positions.len(), &faces);
        let mut p = positions.clone();
        taubin(&mut p, &t, 0.5);
        for (a, b) in p.iter().zip(&positions) {
            assert!(a.z.abs() < 1e-12);
            // Border vertices stay on their straight border lines; inner ones barely move.
            assert!((a - b).norm() < 0.2, "{a:?} {b:?}");
        }
    }
}
