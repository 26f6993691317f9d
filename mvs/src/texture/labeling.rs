//! View selection per face: a data cost from the face's candidate views and a Potts smoothness
//! on the face adjacency graph, minimised by iterated conditional modes (ICM) started from each
//! face's best view. ICM finds a local minimum only, but it removes the speckle of isolated
//! labels that makes most seams.

use super::visibility::FaceViews;
use super::TextureOptions;

/// Faces sharing an edge with each face, CSR: `neighbours[offsets[f]..offsets[f + 1]]`.
pub(crate) struct Adjacency {
    pub offsets: Vec<usize>,
    pub neighbours: Vec<u32>,
}

impl Adjacency {
    pub fn of(&self, face: usize) -> &[u32] {
        &self.neighbours[self.offsets[face]..self.offsets[face + 1]]
    }
}

/// Edge adjacency by sorting (edge, face) records; a non-manifold edge links all its faces.
pub(crate) fn face_adjacency(faces: &[[u32; 3]]) -> Adjacency {
    let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(3 * faces.len());
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if a != b {
                edges.push((a.min(b), a.max(b), fi as u32));
            }
        }
    }
    edges.sort_unstable();
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(2 * edges.len());
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
            j += 1;
        }
        for a in i..j {
            for b in i..j {
                if a != b && edges[a].2 != edges[b].2 {
                    pairs.push((edges[a].2, edges[b].2));
                }
            }
        }
        i = j;
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut offsets = vec![0usize; faces.len() + 1];
    for &(f, _) in &pairs {
        offsets[f as usize + 1] += 1;
    }
    for k in 0..faces.len() {
        offsets[k + 1] += offsets[k];
    }
    Adjacency {
        offsets,
        neighbours: pairs.into_iter().map(|(_, g)| g).collect(),
    }
}

/// One view per face (`None`: no view sees it).
pub(crate) fn select_views(
    face_views: &FaceViews,
    adjacency: &Adjacency,
    options: &TextureOptions,
) -> Vec<Option<u32>> {
    let num_faces = face_views.offsets.len() - 1;
    let best_quality: Vec<f32> = (0..num_faces)
        .map(|f| face_views.of(f).iter().map(|e| e.1).fold(0.0f32, f32::max))
        .collect();
    let mut labels: Vec<Option<u32>> = (0..num_faces)
        .map(|f| {
            face_views
                .of(f)
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|e| e.0)
        })
        .collect();
    let lambda = options.smoothness as f32;
    if lambda == 0.0 {
        return labels;
    }
    for _ in 0..options.smoothness_iterations {
        let mut changed = 0usize;
        for f in 0..num_faces {
            let candidates = face_views.of(f);
            if candidates.len() < 2 {
                continue;
            }
            let neighbours = adjacency.of(f);
            let cost = |view: u32, quality: f32| {
                let data = 1.0 - quality / best_quality[f];
                let disagree = neighbours
                    .iter()
                    .filter(|&&g| matches!(labels[g as usize], Some(l) if l != view))
                    .count();
                data + lambda * disagree as f32
            };
            let mut best = labels[f];
            let mut best_cost = f32::INFINITY;
            for &(view, quality) in candidates {
                let c = cost(view, quality);
                // Ties keep the current label (stable, deterministic).
                if c < best_cost || (c == best_cost && labels[f] == Some(view)) {
                    best_cost = c;
                    best = Some(view);
                }
            }
            if best != labels[f] {
                labels[f] = best;
                changed += 1;
            }
        }
        if changed == 0 {
            break;
        }
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adjacency_of_a_strip_matches_brute_force() {
        // A strip of 4 triangles over vertices 0..6, plus a lone triangle.
        let faces = [[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4], [6, 7, 8]];
        let adj = face_adjacency(&faces);
        for (f, fa) in faces.iter().enumerate() {
            let mut expected: Vec<u32> = Vec::new();
            for (g, fb) in faces.iter().enumerate() {
                let shared = fa.iter().filter(|v| fb.contains(v)).count();
                if g != f && shared == 2 {
                    expected.push(g as u32);
                }
            }
            assert_eq!(adj.of(f), expected.as_slice(), "face {f}");
        }
    }

    #[test]
    fn icm_removes_an_isolated_label() {
        // Face 1 prefers view 1 slightly; its neighbours all use view 0.
        let faces = [[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]];
        let adj = face_adjacency(&faces);
        let fv = FaceViews {
            offsets: vec![0, 1, 3, 4, 5],
            entries: vec![(0, 10.0), (0, 9.0), (1, 10.0), (0, 10.0), (0, 10.0)],
            rejected: vec![0; 4],
        };
        let labels = select_views(&fv, &adj, &TextureOptions::default());
        assert_eq!(labels, vec![Some(0); 4]);
        let no_smoothing = TextureOptions {
            smoothness: 0.0,
            ..TextureOptions::default()
        };
        assert_eq!(select_views(&fv, &adj, &no_smoothing)[1], Some(1));
    }
}
