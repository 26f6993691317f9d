//! Which image pairs to match: exhaustive, sequential (each image with the next k, plus loop
//! closure), a pair list file, or retrieval by global image descriptors (a small visual
//! vocabulary learnt from the images themselves; tf-idf bag of words; top-k by cosine).

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use rayon::prelude::*;

use crate::{Descriptor, Features, Keypoint, SiftError};

/// All pairs (i, j), i < j, of `n` images.
pub fn exhaustive_pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect()
}

/// Each image with the next `overlap` images (in the given order); with `loop_closure`, the
/// last `overlap` images also with the first ones (wrapping around, as a turntable ring).
pub fn sequential_pairs(n: usize, overlap: usize, loop_closure: bool) -> Vec<(usize, usize)> {
    let mut set = BTreeSet::new();
    for i in 0..n {
        for d in 1..=overlap {
            let j = i + d;
            if j < n {
                set.insert((i, j));
            } else if loop_closure && n > 2 {
                let j = j % n;
                if j != i {
                    set.insert((i.min(j), i.max(j)));
                }
            }
        }
    }
    set.into_iter().collect()
}

/// Reads a pair list: one pair per line, two image names separated by whitespace; `#` starts
/// a comment. Names are resolved with `index_of`; unknown names are an error naming the line.
pub fn read_pair_list(
    path: &Path,
    index_of: &HashMap<String, usize>,
) -> Result<Vec<(usize, usize)>, SiftError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SiftError::Io {
        path: name.clone(),
        source: e,
    })?;
    let mut set = BTreeSet::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() != 2 {
            return Err(SiftError::PairList {
                path: name,
                message: format!("line {}: expected two image names", ln + 1),
            });
        }
        let find = |s: &str| {
            index_of.get(s).copied().ok_or_else(|| SiftError::PairList {
                path: name.clone(),
                message: format!("line {}: unknown image {s:?}", ln + 1),
            })
        };
        let (a, b) = (find(parts[0])?, find(parts[1])?);
        if a != b {
            set.insert((a.min(b), a.max(b)));
        }
    }
    Ok(set.into_iter().collect())
}

/// Options of retrieval-based pair selection.
#[derive(Debug, Clone, PartialEq)]
pub struct RetrievalOptions {
    /// Neighbours per image by global-descriptor similarity. Default 10.
    pub num_neighbors: usize,
    /// Sequential overlap added to the retrieved pairs (0: none). Default 2.
    pub sequential_overlap: usize,
    /// Visual words. Default 256.
    pub num_words: usize,
    /// Descriptors per image used, the largest-scale ones. Default 1000.
    pub descriptors_per_image: usize,
    /// Lloyd iterations of k-means. Default 6.
    pub kmeans_iterations: usize,
}

impl Default for RetrievalOptions {
    fn default() -> Self {
        Self {
            num_neighbors: 10,
            sequential_overlap: 2,
            num_words: 256,
            descriptors_per_image: 1000,
            kmeans_iterations: 6,
        }
    }
}

fn largest_scale(keypoints: &[Keypoint], descriptors: &[Descriptor], k: usize) -> Vec<[f32; 128]> {
    let mut order: Vec<usize> = (0..keypoints.len()).collect();
    order.sort_by(|&a, &b| keypoints[b].scale().total_cmp(&keypoints[a].scale()));
    order.truncate(k);
    order
        .iter()
        .map(|&i| descriptors[i].map(|v| v as f32 / 512.0))
        .collect()
}

fn nearest(word_vecs: &[[f32; 128]], d: &[f32; 128]) -> usize {
    let mut best = (f32::MIN, 0);
    for (w, c) in word_vecs.iter().enumerate() {
        // Descriptors are unit length: nearest centre = largest dot minus half its norm.
        let mut dot = 0f32;
        for k in 0..128 {
            dot += c[k] * d[k];
        }
        let n2: f32 = 0.5 * c.iter().map(|v| v * v).sum::<f32>();
        let score = dot - n2;
        if score > best.0 {
            best = (score, w);
        }
    }
    best.1
}

/// Global descriptor of each image: L2-normalised tf-idf histogram over a vocabulary learnt
/// by k-means on the images' largest-scale descriptors (deterministic initialisation).
pub fn global_descriptors(features: &[Features], opts: &RetrievalOptions) -> Vec<Vec<f32>> {
    let samples: Vec<Vec<[f32; 128]>> = features
        .par_iter()
        .map(|f| largest_scale(&f.keypoints, &f.descriptors, opts.descriptors_per_image))
        .collect();
    let all: Vec<&[f32; 128]> = samples.iter().flatten().collect();
    if all.is_empty() {
        return vec![Vec::new(); features.len()];
    }
    let k = opts.num_words.min(all.len()).max(1);
    // Evenly spaced initial centres over the pooled samples.
    let mut centres: Vec<[f32; 128]> = (0..k).map(|i| *all[i * all.len() / k]).collect();
    for _ in 0..opts.kmeans_iterations {
        let assign: Vec<usize> = all.par_iter().map(|d| nearest(&centres, d)).collect();
        let mut sums = vec![[0f64; 128]; k];
        let mut counts = vec![0usize; k];
        for (d, &a) in all.iter().zip(&assign) {
            counts[a] += 1;
            for t in 0..128 {
                sums[a][t] += d[t] as f64;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                centres[c] = std::array::from_fn(|t| (sums[c][t] / counts[c] as f64) as f32);
            }
        }
    }
    let hists: Vec<Vec<f32>> = samples
        .par_iter()
        .map(|s| {
            let mut h = vec![0f32; k];
            for d in s {
                h[nearest(&centres, d)] += 1.0;
            }
            h
        })
        .collect();
    let n = hists.len() as f32;
    let idf: Vec<f32> = (0..k)
        .map(|w| {
            let df = hists.iter().filter(|h| h[w] > 0.0).count() as f32;
            (n / df.max(1.0)).ln()
        })
        .collect();
    hists
        .into_iter()
        .map(|mut h| {
            for (v, i) in h.iter_mut().zip(&idf) {
                *v *= i;
            }
            let norm = h.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
            h.iter_mut().for_each(|v| *v /= norm);
            h
        })
        .collect()
}

/// Pairs by retrieval: each image with its `num_neighbors` most similar images, plus
/// `sequential_overlap` sequential pairs (with loop closure).
pub fn retrieval_pairs(features: &[Features], opts: &RetrievalOptions) -> Vec<(usize, usize)> {
    let g = global_descriptors(features, opts);
    let n = g.len();
    let mut set: BTreeSet<(usize, usize)> = sequential_pairs(n, opts.sequential_overlap, true)
        .into_iter()
        .collect();
    for i in 0..n {
        let mut sims: Vec<(f32, usize)> = (0..n)
            .filter(|&j| j != i)
            .map(|j| (g[i].iter().zip(&g[j]).map(|(a, b)| a * b).sum::<f32>(), j))
            .collect();
        sims.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(_, j) in sims.iter().take(opts.num_neighbors) {
            set.insert((i.min(j), i.max(j)));
        }
    }
    set.into_iter().collect()
}

/// Pairs of a turntable capture: `rings` elevation rings of `azimuths` images each, stored
/// ring by ring in azimuth order (image `r * azimuths + a`). Each image is paired with the
/// next `ring_overlap` images of its own ring (wrapping around), and with the images of the
/// next `ring_reach` rings whose azimuth is within `cross_overlap` steps (wrapping). Between
/// neighbouring rings the same azimuth sees most of the same surface; far rings and far
/// azimuths rarely verify, and retrieval pairs can be added for the rest.
pub fn turntable_pairs(
    rings: usize,
    azimuths: usize,
    ring_overlap: usize,
    ring_reach: usize,
    cross_overlap: usize,
) -> Vec<(usize, usize)> {
    let mut set = BTreeSet::new();
    let index = |r: usize, a: usize| r * azimuths + a % azimuths;
    for r in 0..rings {
        for a in 0..azimuths {
            let i = index(r, a);
            for d in 1..=ring_overlap.min(azimuths.saturating_sub(1)) {
                let j = index(r, a + d);
                if j != i {
                    set.insert((i.min(j), i.max(j)));
                }
            }
            for dr in 1..=ring_reach {
                if r + dr >= rings {
                    break;
                }
                let reach = cross_overlap.min(azimuths / 2);
                for da in 0..=2 * reach {
                    let j = index(r + dr, a + azimuths - reach + da);
                    set.insert((i.min(j), i.max(j)));
                }
            }
        }
    }
    set.into_iter().collect()
}

/// [`turntable_pairs`] of `rings` rings (ring overlap `ring_overlap`, the next ring's three
/// nearest azimuths) plus `retrieval_neighbors` pairs per image by [`retrieval_pairs`]
/// (0: none). Images with `in_rings[i] == false` (an HSI image with its own camera, say) are
/// not part of the rings and are paired with every other image; `None` means all are in the
/// rings. Returns `None` when the ring images are not `rings` rings of equal size.
pub fn turntable_retrieval_pairs(
    features: &[Features],
    in_rings: Option<&[bool]>,
    rings: usize,
    ring_overlap: usize,
    retrieval_neighbors: usize,
) -> Option<Vec<(usize, usize)>> {
    let n = features.len();
    let ring = |i: usize| in_rings.is_none_or(|r| r.get(i).copied().unwrap_or(true));
    let ring_images: Vec<usize> = (0..n).filter(|&i| ring(i)).collect();
    let m = ring_images.len();
    if rings == 0 || m == 0 || !m.is_multiple_of(rings) {
        return None;
    }
    let mut set: BTreeSet<(usize, usize)> = turntable_pairs(rings, m / rings, ring_overlap, 1, 1)
        .into_iter()
        .map(|(a, b)| (ring_images[a], ring_images[b]))
        .collect();
    for i in (0..n).filter(|&i| !ring(i)) {
        set.extend((0..n).filter(|&j| j != i).map(|j| (i.min(j), i.max(j))));
    }
    if retrieval_neighbors > 0 {
        set.extend(retrieval_pairs(
            features,
            &RetrievalOptions {
                num_neighbors: retrieval_neighbors,
                sequential_overlap: 0,
                ..Default::default()
            },
        ));
    }
    Some(set.into_iter().collect())
}

/// Photos up to this many are matched exhaustively by the automatic pair selection: 60 photos
/// are 1,770 pairs (about 30 s of verification on 2 cores at 17 ms a pair), and every capture
/// of the real-data tests (11 to 16 photos) stays exhaustive. Above it, the 216 photos of a D5.3
/// capture would be 23,220 pairs.
pub const AUTO_MAX_EXHAUSTIVE: usize = 60;

/// The ring count of a turntable capture, read from its image names in the given order: the
/// names carry the same number of digit groups, one group (the ring) is non-decreasing with
/// `rings >= 2` distinct values of equal count `m >= 3`, and a later group (the azimuth) is
/// strictly increasing inside each ring, as in `el03_az012.png` or `ring2_017.jpg` sorted by
/// name. `None` when no pair of groups fits (e.g. a camera's running numbers `DSC_0042.JPG`).
pub fn rings_from_names(names: &[&str]) -> Option<usize> {
    let groups: Vec<Vec<u64>> = names.iter().map(|n| digit_groups(n)).collect();
    let g = groups.first()?.len();
    if names.len() < 6 || g < 2 || groups.iter().any(|x| x.len() != g) {
        return None;
    }
    for ring in 0..g {
        for azimuth in ring + 1..g {
            if let Some(rings) = rings_of(&groups, ring, azimuth) {
                return Some(rings);
            }
        }
    }
    None
}

/// The numbers in a name, in order (a run of more than 18 digits is cut).
fn digit_groups(name: &str) -> Vec<u64> {
    let mut out = Vec::new();
    let mut cur: Option<u64> = None;
    for c in name.chars() {
        match c.to_digit(10) {
            Some(d) => cur = Some(cur.unwrap_or(0).saturating_mul(10).saturating_add(d as u64)),
            None => out.extend(cur.take()),
        }
    }
    out.extend(cur);
    out
}

fn rings_of(groups: &[Vec<u64>], ring: usize, azimuth: usize) -> Option<usize> {
    let mut counts: Vec<usize> = Vec::new();
    for (i, x) in groups.iter().enumerate() {
        let new_ring = i == 0 || x[ring] != groups[i - 1][ring];
        if new_ring {
            if i > 0 && x[ring] < groups[i - 1][ring] {
                return None;
            }
            counts.push(1);
        } else {
            if x[azimuth] <= groups[i - 1][azimuth] {
                return None;
            }
            *counts.last_mut()? += 1;
        }
    }
    let m = counts[0];
    (counts.len() >= 2 && m >= 3 && counts.iter().all(|&c| c == m)).then_some(counts.len())
}

/// What the automatic pair selection chose ([`auto_pairs`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AutoChoice {
    /// Few photos: all pairs.
    Exhaustive,
    /// A turntable capture of this many rings, read from the names.
    Turntable {
        /// Number of rings.
        rings: usize,
    },
    /// Global-descriptor retrieval ([`RetrievalOptions`] defaults); track rounds find the rest.
    Retrieval,
}

impl std::fmt::Display for AutoChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Exhaustive => write!(f, "exhaustive"),
            Self::Turntable { rings } => write!(f, "turntable of {rings} rings (from the names)"),
            Self::Retrieval => write!(f, "retrieval"),
        }
    }
}

/// Automatic pair selection: exhaustive up to `max_exhaustive` images; above, the turntable
/// pairs ([`turntable_retrieval_pairs`], `ring_overlap` in the ring and `retrieval_neighbors`
/// by retrieval) when the names of the ring images ([`rings_from_names`]; `in_rings` as there)
/// give rings of equal size, else [`retrieval_pairs`] with the default options. Only the
/// exhaustive choice leaves nothing for track rounds to find.
pub fn auto_pairs(
    features: &[Features],
    names: &[&str],
    in_rings: Option<&[bool]>,
    max_exhaustive: usize,
    ring_overlap: usize,
    retrieval_neighbors: usize,
) -> (Vec<(usize, usize)>, AutoChoice) {
    let n = features.len();
    if n <= max_exhaustive {
        return (exhaustive_pairs(n), AutoChoice::Exhaustive);
    }
    let ring = |i: usize| in_rings.is_none_or(|r| r.get(i).copied().unwrap_or(true));
    let ring_names: Vec<&str> = names
        .iter()
        .enumerate()
        .filter(|&(i, _)| ring(i))
        .map(|(_, n)| *n)
        .collect();
    if let Some(rings) = rings_from_names(&ring_names) {
        if let Some(pairs) =
            turntable_retrieval_pairs(features, in_rings, rings, ring_overlap, retrieval_neighbors)
        {
            return (pairs, AutoChoice::Turntable { rings });
        }
    }
    (
        retrieval_pairs(features, &RetrievalOptions::default()),
        AutoChoice::Retrieval,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_are_read_from_names() {
        let names: Vec<String> = (0..4)
            .flat_map(|e| (0..9).map(move |a| format!("el{e:02}_az{:03}.png", a * 40)))
            .collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        assert_eq!(rings_from_names(&refs), Some(4));
        // A camera's running numbers say nothing about rings.
        let dsc: Vec<String> = (0..36).map(|i| format!("DSC_{:04}.JPG", 100 + i)).collect();
        let refs: Vec<&str> = dsc.iter().map(|s| s.as_str()).collect();
        assert_eq!(rings_from_names(&refs), None);
        // Rings of unequal size are no turntable of equal rings.
        let uneven: Vec<String> = (0..3)
            .flat_map(|e| (0..(5 + e)).map(move |a| format!("r{e}_{a}.jpg")))
            .collect();
        let refs: Vec<&str> = uneven.iter().map(|s| s.as_str()).collect();
        assert_eq!(rings_from_names(&refs), None);
    }

    #[test]
    fn auto_is_exhaustive_for_few_photos_and_turntable_from_names() {
        let few = vec![Features::default(); 16];
        let names: Vec<String> = (0..16).map(|i| format!("IMG_{i:04}.JPG")).collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let (pairs, choice) = auto_pairs(&few, &refs, None, AUTO_MAX_EXHAUSTIVE, 3, 0);
        assert_eq!(choice, AutoChoice::Exhaustive);
        assert_eq!(pairs, exhaustive_pairs(16));
        let many = vec![Features::default(); 64];
        let names: Vec<String> = (0..4)
            .flat_map(|e| (0..16).map(move |a| format!("el{e}_az{a:02}.png")))
            .collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let (pairs, choice) = auto_pairs(&many, &refs, None, AUTO_MAX_EXHAUSTIVE, 3, 0);
        assert_eq!(choice, AutoChoice::Turntable { rings: 4 });
        assert_eq!(pairs, turntable_pairs(4, 16, 3, 1, 1));
        let names: Vec<String> = (0..64).map(|i| format!("IMG_{i:04}.JPG")).collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let (_, choice) = auto_pairs(&many, &refs, None, AUTO_MAX_EXHAUSTIVE, 3, 0);
        assert_eq!(choice, AutoChoice::Retrieval);
    }

    #[test]
    fn sequential_with_loop_closure_wraps() {
        let p = sequential_pairs(5, 2, true);
        let want = vec![
            (0, 1),
            (0, 2),
            (0, 3),
            (0, 4),
            (1, 2),
            (1, 3),
            (1, 4),
            (2, 3),
            (2, 4),
            (3, 4),
        ];
        assert_eq!(p, want);
        let p = sequential_pairs(6, 1, false);
        assert_eq!(p, vec![(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]);
        assert_eq!(exhaustive_pairs(4).len(), 6);
    }

    #[test]
    fn pair_list_names_unknown_images() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pairs.txt");
        std::fs::write(&path, "# comment\na.jpg b.jpg\nb.jpg a.jpg\nc.jpg a.jpg\n").unwrap();
        let idx: HashMap<String, usize> = [
            ("a.jpg".to_string(), 0),
            ("b.jpg".to_string(), 1),
            ("c.jpg".to_string(), 2),
        ]
        .into();
        assert_eq!(read_pair_list(&path, &idx).unwrap(), vec![(0, 1), (0, 2)]);
        std::fs::write(&path, "a.jpg zz.jpg\n").unwrap();
        let e = read_pair_list(&path, &idx).unwrap_err().to_string();
        assert!(
            e.contains("pairs.txt") && e.contains("line 1") && e.contains("zz.jpg"),
            "{e}"
        );
    }

    /// An image outside the rings is paired with every image; the ring images keep their
    /// neighbourhood under the index mapping.
    #[test]
    fn images_outside_the_rings_pair_with_all() {
        let features = vec![Features::default(); 7];
        // Image 3 is outside two rings of three.
        let in_rings = [true, true, true, false, true, true, true];
        let got = turntable_retrieval_pairs(&features, Some(&in_rings), 2, 1, 0).unwrap();
        let ring_pairs: Vec<_> = turntable_pairs(2, 3, 1, 1, 1)
            .into_iter()
            .map(|(a, b)| {
                let map = |x: usize| if x >= 3 { x + 1 } else { x };
                (map(a), map(b))
            })
            .collect();
        for p in &ring_pairs {
            assert!(got.contains(p), "{p:?}");
        }
        for j in [0, 1, 2, 4, 5, 6] {
            assert!(got.contains(&(j.min(3), j.max(3))));
        }
        assert_eq!(got.len(), ring_pairs.len() + 6);
        assert!(turntable_retrieval_pairs(&features, None, 2, 1, 0).is_none());
    }

    /// The turntable pairs are exactly the brute-force neighbourhood: same ring within
    /// `ring_overlap` azimuth steps (circular), or rings up to `ring_reach` apart within
    /// `cross_overlap` steps.
    #[test]
    fn turntable_pairs_are_the_ring_neighbourhood() {
        let (rings, az) = (4, 10);
        let got = turntable_pairs(rings, az, 3, 2, 1);
        let circ = |a: usize, b: usize| {
            let d = a.abs_diff(b);
            d.min(az - d)
        };
        let mut want = Vec::new();
        for i in 0..rings * az {
            for j in i + 1..rings * az {
                let (ri, ai, rj, aj) = (i / az, i % az, j / az, j % az);
                let dr = ri.abs_diff(rj);
                let keep =
                    (dr == 0 && circ(ai, aj) <= 3) || ((1..=2).contains(&dr) && circ(ai, aj) <= 1);
                if keep {
                    want.push((i, j));
                }
            }
        }
        assert_eq!(got, want);
        // 8 x 24 with the defaults of the CLI: far fewer than the 18336 exhaustive pairs.
        assert_eq!(
            turntable_pairs(8, 24, 3, 1, 1).len(),
            8 * 24 * 3 + 7 * 24 * 3
        );
    }
}
