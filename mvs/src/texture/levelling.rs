//! Global seam levelling (Waechter et al. 2014, section 4.3), in the log domain: a gain
//! `exp(g)` per split vertex and channel, where `g` minimises
//!
//! `sum over seam pairs (f_a + g_a - f_b - g_b)^2 + w * sum over chart edges (g_i - g_j)^2
//!  + eps * sum g^2`,
//!
//! where a seam pair is two copies of one input vertex in different charts, `f` the log of the
//! colour its chart's view sees there, and `w` the smoothness (1 / lambda). Waechter et al. level
//! additively; exposure and white-balance differences between photos are multiplicative, so
//! an additive offset leaves seams wherever the albedo varies along them. The small `eps` pins
//! the free constant. Solved per channel by Jacobi-preconditioned conjugate gradients,
//! matrix-free.

use rayon::prelude::*;

use super::bake::box_sample;
use super::charts::Charts;
use super::ViewImages;
use crate::MvsError;

pub(crate) struct Corrections {
    /// Log gain per split vertex and channel: a colour `c` becomes `(c + 1) exp(g) - 1`.
    pub per_vertex: Vec<[f32; 3]>,
    pub seam_rms_before: f64,
    pub seam_rms_after: f64,
}

/// Keeps the system definite; small against the seam terms, so offsets are barely shrunk.
const EPS: f64 = 1e-3;
const MAX_ITERATIONS: usize = 1000;
const TOLERANCE: f64 = 1e-5;

struct System {
    /// Colour each split vertex's view sees at it (zero for unseen charts).
    colours: Vec<[f64; 3]>,
    /// `ln(1 + colour)`.
    logs: Vec<[f64; 3]>,
    seam_pairs: Vec<(u32, u32)>,
    edges: Vec<(u32, u32)>,
}

fn system(charts: &Charts, images: &ViewImages) -> Result<System, MvsError> {
    let seen = |k: usize| charts.charts[charts.vertices[k].chart as usize].view;
    // Each view's image loaded once, for the vertices it sees.
    let colours: Vec<[f64; 3]> = images
        .map_items(charts.vertices.len(), seen, |image, k| {
            let p = charts.vertices[k].pixel;
            box_sample(image, p[0], p[1]).map(f64::from)
        })?
        .into_iter()
        .map(|c| c.unwrap_or([0.0; 3]))
        .collect();
    // Copies of each input vertex, grouped by sorting.
    let mut by_original: Vec<(u32, u32)> = (0..charts.vertices.len() as u32)
        .filter(|&k| seen(k as usize).is_some())
        .map(|k| (charts.vertices[k as usize].original, k))
        .collect();
    by_original.sort_unstable();
    let mut seam_pairs = Vec::new();
    let mut i = 0;
    while i < by_original.len() {
        let mut j = i + 1;
        while j < by_original.len() && by_original[j].0 == by_original[i].0 {
            j += 1;
        }
        for a in i..j {
            for b in a + 1..j {
                seam_pairs.push((by_original[a].1, by_original[b].1));
            }
        }
        i = j;
    }
    let logs = colours.iter().map(|c| c.map(f64::ln_1p)).collect();
    let mut edges = Vec::new();
    for (fi, f) in charts.faces.iter().enumerate() {
        if charts.charts[charts.face_chart[fi] as usize].view.is_none() {
            continue;
        }
        for k in 0..3 {
            edges.push((f[k], f[(k + 1) % 3]));
        }
    }
    Ok(System {
        colours,
        logs,
        seam_pairs,
        edges,
    })
}

fn seam_rms(system: &System, g: &[[f32; 3]]) -> f64 {
    if system.seam_pairs.is_empty() {
        return 0.0;
    }
    let sum: f64 = system
        .seam_pairs
        .iter()
        .map(|&(a, b)| {
            let (a, b) = (a as usize, b as usize);
            (0..3)
                .map(|c| {
                    let level =
                        |k: usize| (system.colours[k][c] + 1.0) * (g[k][c] as f64).exp() - 1.0;
                    let d = level(a) - level(b);
                    d * d
                })
                .sum::<f64>()
        })
        .sum();
    (sum / (3.0 * system.seam_pairs.len() as f64)).sqrt()
}

impl Corrections {
    /// No correction (levelling off); the seam figures are still measured.
    pub fn none(charts: &Charts, images: &ViewImages) -> Result<Self, MvsError> {
        let s = system(charts, images)?;
        let per_vertex = vec![[0.0f32; 3]; charts.vertices.len()];
        let rms = seam_rms(&s, &per_vertex);
        Ok(Self {
            per_vertex,
            seam_rms_before: rms,
            seam_rms_after: rms,
        })
    }
}

pub(crate) fn level_seams(
    charts: &Charts,
    images: &ViewImages,
    smoothness: f64,
) -> Result<Corrections, MvsError> {
    let s = system(charts, images)?;
    let n = charts.vertices.len();
    let zero = vec![[0.0f32; 3]; n];
    let before = seam_rms(&s, &zero);
    let mut diagonal = vec![EPS; n];
    for &(a, b) in &s.seam_pairs {
        diagonal[a as usize] += 1.0;
        diagonal[b as usize] += 1.0;
    }
    for &(a, b) in &s.edges {
        diagonal[a as usize] += smoothness;
        diagonal[b as usize] += smoothness;
    }
    let channels: Vec<Vec<f64>> = (0..3)
        .into_par_iter()
        .map(|c| {
            let mut rhs = vec![0.0; n];
            for &(a, b) in &s.seam_pairs {
                let d = s.logs[a as usize][c] - s.logs[b as usize][c];
                rhs[a as usize] -= d;
                rhs[b as usize] += d;
            }
            conjugate_gradients(&s, smoothness, &diagonal, &rhs)
        })
        .collect();
    let per_vertex: Vec<[f32; 3]> = (0..n)
        .map(|k| [0, 1, 2].map(|c| channels[c][k] as f32))
        .collect();
    let after = seam_rms(&s, &per_vertex);
    Ok(Corrections {
        per_vertex,
        seam_rms_before: before,
        seam_rms_after: after,
    })
}

/// y = A x for A = eps I + L_seams + w L_edges.
fn apply(s: &System, smoothness: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = EPS * xi;
    }
    for &(a, b) in &s.seam_pairs {
        let d = x[a as usize] - x[b as usize];
        y[a as usize] += d;
        y[b as usize] -= d;
    }
    for &(a, b) in &s.edges {
        let d = smoothness * (x[a as usize] - x[b as usize]);
        y[a as usize] += d;
        y[b as usize] -= d;
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn conjugate_gradients(s: &System, smoothness: f64, diagonal: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = rhs.len();
    let mut x = vec![0.0; n];
    let mut r = rhs.to_vec();
    let rhs_norm = dot(rhs, rhs).sqrt();
    if rhs_norm == 0.0 {
        return x;
    }
    let mut z: Vec<f64> = r.iter().zip(diagonal).map(|(r, d)| r / d).collect();
    let mut p = z.clone();
    let mut ap = vec![0.0; n];
    let mut rz = dot(&r, &z);
    for _ in 0..MAX_ITERATIONS {
        apply(s, smoothness, &p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        if dot(&r, &r).sqrt() <= TOLERANCE * rhs_norm {
            break;
        }
        for i in 0..n {
            z[i] = r[i] / diagonal[i];
        }
        let rz_next = dot(&r, &z);
        let beta = rz_next / rz;
        rz = rz_next;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    x
}
