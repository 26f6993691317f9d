//! Pairs predicted from feature tracks: after a first round of matching, features chained by
//! verified matches form tracks, and two images that share several tracks but were never
//! matched see the same surface points. On a turntable the pairs that neighbourhood and
//! retrieval miss (far azimuths and elevations that still overlap a little) are found this way,
//! a few rounds of matching the predicted pairs reaching most of what exhaustive matching
//! would verify, at a fraction of its cost.

use std::collections::{BTreeMap, HashMap, HashSet};

/// Predicted pairs per image and round the pipeline keeps by default ([`strongest_per_image`]):
/// on the demo's 8 x 27 turntable one round otherwise predicts every untested pair (21,657,
/// after 1,779 turntable pairs).
pub const DEFAULT_PAIRS_PER_IMAGE: usize = 8;

/// Union-find over every feature of every image (`offsets[i] + feature index`).
struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let up = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = up;
            x = up;
        }
        x
    }

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // The smaller root wins: the result does not depend on the order of the matches.
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
        }
    }
}

/// Image pairs `(i, j)`, `i < j`, not in `tested`, that share at least `min_shared_tracks`
/// tracks of the `verified` matches (pair, inlier matches of that pair as feature indices
/// `(in i, in j)`), with the number of shared tracks, most shared first (ties by pair).
/// `num_features[i]` is image `i`'s feature count; matches referring past it are ignored. A
/// track that holds two features of one image (an inconsistent chain) counts that image once.
///
/// With `max_per_image > 0` only each image's `max_per_image` strongest predictions are kept
/// ([`strongest_per_image`]): around a small object most images share a few tracks with most
/// others (a turntable of 217 photos predicted all 21,657 untested pairs in one round), and
/// the weakest of them add verification time but little to the model.
pub fn pairs_from_tracks<M>(
    num_features: &[usize],
    verified: impl IntoIterator<Item = ((usize, usize), M)>,
    tested: &HashSet<(usize, usize)>,
    min_shared_tracks: usize,
    max_per_image: usize,
) -> Vec<((usize, usize), usize)>
where
    M: IntoIterator<Item = (u32, u32)>,
{
    let mut offsets = Vec::with_capacity(num_features.len() + 1);
    let mut total = 0usize;
    for &n in num_features {
        offsets.push(total);
        total += n;
    }
    offsets.push(total);
    let mut sets = DisjointSets::new(total);
    let node = |image: usize, feature: u32| -> Option<u32> {
        (image < num_features.len() && (feature as usize) < num_features[image])
            .then(|| (offsets[image] + feature as usize) as u32)
    };
    let mut used = vec![false; total];
    for ((i, j), matches) in verified {
        for (f1, f2) in matches {
            if let (Some(a), Some(b)) = (node(i, f1), node(j, f2)) {
                sets.union(a, b);
                used[a as usize] = true;
                used[b as usize] = true;
            }
        }
    }
    // Images of each track.
    let mut track_images: HashMap<u32, Vec<usize>> = HashMap::new();
    for image in 0..num_features.len() {
        for x in offsets[image]..offsets[image + 1] {
            if used[x] {
                let images = track_images.entry(sets.find(x as u32)).or_default();
                if images.last() != Some(&image) {
                    images.push(image);
                }
            }
        }
    }
    let mut shared: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for images in track_images.values().filter(|v| v.len() >= 3) {
        for (a, &i) in images.iter().enumerate() {
            for &j in &images[a + 1..] {
                if !tested.contains(&(i, j)) {
                    *shared.entry((i, j)).or_default() += 1;
                }
            }
        }
    }
    let mut out: Vec<_> = shared
        .into_iter()
        .filter(|&(_, n)| n >= min_shared_tracks.max(1))
        .collect();
    out.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    if max_per_image > 0 {
        out = strongest_per_image(&out, max_per_image);
    }
    out
}

/// The pairs of `pairs` (most shared first) that are among the `k` strongest of either of
/// their images: walking the list, a pair is kept while one of its images has fewer than `k`.
/// Every image keeps its `k` strongest (or all it has); the order is kept.
pub fn strongest_per_image(
    pairs: &[((usize, usize), usize)],
    k: usize,
) -> Vec<((usize, usize), usize)> {
    let mut kept_of: HashMap<usize, usize> = HashMap::new();
    let mut out = Vec::new();
    for &((i, j), n) in pairs {
        let (ki, kj) = (
            kept_of.get(&i).copied().unwrap_or(0),
            kept_of.get(&j).copied().unwrap_or(0),
        );
        if ki < k || kj < k {
            *kept_of.entry(i).or_default() += 1;
            *kept_of.entry(j).or_default() += 1;
            out.push(((i, j), n));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(idx1: u32, idx2: u32) -> (u32, u32) {
        (idx1, idx2)
    }

    /// Brute force: follow the chains by hand on a small example.
    #[test]
    fn chained_matches_predict_the_untested_pair() {
        // Images 0-1-2 chained by features: 0:0-1:0-2:0, 0:1-1:1-2:1, 0:2-1:2 (no 2).
        let m01 = [m(0, 0), m(1, 1), m(2, 2)];
        let m12 = [m(0, 0), m(1, 1), m(3, 5)];
        let verified = [((0, 1), m01.to_vec()), ((1, 2), m12.to_vec())];
        let tested: HashSet<_> = [(0, 1), (1, 2)].into();
        let got = pairs_from_tracks(&[3, 4, 6], verified.clone(), &tested, 1, 0);
        assert_eq!(got, vec![((0, 2), 2)]);
        assert!(pairs_from_tracks(&[3, 4, 6], verified.clone(), &tested, 3, 0).is_empty());
        // Already tested pairs are never proposed.
        let tested: HashSet<_> = [(0, 1), (1, 2), (0, 2)].into();
        assert!(pairs_from_tracks(&[3, 4, 6], verified.clone(), &tested, 1, 0).is_empty());
    }

    /// Brute force: for each kept pair, one of its images ranks it among its k strongest.
    #[test]
    fn each_image_keeps_its_strongest_predictions() {
        let pairs = vec![
            ((0, 1), 9),
            ((0, 2), 8),
            ((1, 2), 7),
            ((0, 3), 6),
            ((2, 3), 5),
            ((1, 3), 4),
        ];
        let kept = strongest_per_image(&pairs, 1);
        // 0-1 (both first), 0-2 (2's first), 0-3 (3's first).
        assert_eq!(kept, vec![((0, 1), 9), ((0, 2), 8), ((0, 3), 6)]);
        let rank = |image: usize, pair: (usize, usize)| {
            pairs
                .iter()
                .filter(|(p, _)| p.0 == image || p.1 == image)
                .position(|(p, _)| *p == pair)
                .unwrap()
        };
        for k in 1..=3 {
            let kept = strongest_per_image(&pairs, k);
            for &(p, _) in &kept {
                assert!(rank(p.0, p) < k || rank(p.1, p) < k);
            }
            for image in 0..4 {
                let have = kept
                    .iter()
                    .filter(|(p, _)| p.0 == image || p.1 == image)
                    .count();
                assert!(have >= k.min(3), "image {image} keeps {have} at k = {k}");
            }
        }
        assert_eq!(strongest_per_image(&pairs, 3), pairs);
    }

    #[test]
    fn out_of_range_features_are_ignored_and_counts_are_sorted() {
        let m01 = [m(0, 0), m(1, 1), m(9, 9)];
        let m12 = [m(0, 0), m(1, 1)];
        let m23 = [m(1, 0)];
        let m03 = [m(0, 1)];
        let verified = [
            ((0, 1), m01.to_vec()),
            ((1, 2), m12.to_vec()),
            ((2, 3), m23.to_vec()),
            ((0, 3), m03.to_vec()),
        ];
        let tested: HashSet<_> = verified.iter().map(|v| v.0).collect();
        let got = pairs_from_tracks(&[2, 2, 2, 2], verified, &tested, 1, 0);
        // Track A: 0:0 1:0 2:0 3:1; track B: 0:1 1:1 2:1 3:0.
        assert_eq!(got, vec![((0, 2), 2), ((1, 3), 2)]);
    }
}
