//! Feature tracks by union-find over the verified matches.

use super::input::MapperInput;

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

/// Tracks (each a list of `(image, keypoint)` with at most one keypoint per image) and, per
/// image and keypoint, its track. Keypoints that would put two features of one image in a
/// track are left out of it; tracks with fewer than two images are dropped.
#[allow(clippy::type_complexity)]
pub(crate) fn build_tracks(input: &MapperInput) -> (Vec<Vec<(usize, u32)>>, Vec<Vec<Option<u32>>>) {
    let mut offset = Vec::with_capacity(input.images.len() + 1);
    let mut total = 0usize;
    for image in &input.images {
        offset.push(total);
        total += image.keypoints.len();
    }
    offset.push(total);
    let mut parent: Vec<u32> = (0..total as u32).collect();
    for pair in &input.pairs {
        for &(a, b) in &pair.matches {
            let x = find(&mut parent, (offset[pair.image1] + a as usize) as u32);
            let y = find(&mut parent, (offset[pair.image2] + b as usize) as u32);
            if x != y {
                parent[x.max(y) as usize] = x.min(y);
            }
        }
    }
    let mut size = vec![0u32; total];
    for f in 0..total {
        let root = find(&mut parent, f as u32);
        size[root as usize] += 1;
    }
    let mut members: std::collections::HashMap<u32, Vec<(usize, u32)>> = Default::default();
    for (image, w) in offset.windows(2).enumerate() {
        for f in w[0]..w[1] {
            let root = find(&mut parent, f as u32);
            if size[root as usize] >= 2 {
                members
                    .entry(root)
                    .or_default()
                    .push((image, (f - w[0]) as u32));
            }
        }
    }
    let mut roots: Vec<u32> = members.keys().copied().collect();
    roots.sort_unstable();
    let mut tracks = Vec::new();
    let mut feature_track: Vec<Vec<Option<u32>>> = input
        .images
        .iter()
        .map(|i| vec![None; i.keypoints.len()])
        .collect();
    for root in roots {
        let list = &members[&root];
        let mut per_image: std::collections::BTreeMap<usize, Vec<u32>> = Default::default();
        for &(i, k) in list {
            per_image.entry(i).or_default().push(k);
        }
        let track: Vec<(usize, u32)> = per_image
            .into_iter()
            .filter(|(_, ks)| ks.len() == 1)
            .map(|(i, ks)| (i, ks[0]))
            .collect();
        if track.len() < 2 {
            continue;
        }
        let id = tracks.len() as u32;
        for &(i, k) in &track {
            feature_track[i][k as usize] = Some(id);
        }
        tracks.push(track);
    }
    (tracks, feature_track)
}
