//! Exhaustive matching on the features of a COLMAP database, compared with its `matches`
//! table: (1) our matcher on COLMAP's own features (should reproduce COLMAP's raw matches),
//! (2) our features + our matcher, matches compared by keypoint positions (1.5 px).
//! Usage: match_colmap DATABASE IMAGE_DIR

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use sherd_sift::{
    extract_file, match_descriptors, Descriptor, FeatureMatch, Keypoint, SiftExtractionOptions,
    SiftMatchingOptions,
};

const PAIR_ID_FACTOR: i64 = 2147483647;

fn blob_f32(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: match_colmap DATABASE IMAGE_DIR");
        std::process::exit(2);
    }
    let db =
        rusqlite::Connection::open_with_flags(&args[1], rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .expect("open db");
    let dir = PathBuf::from(&args[2]);
    let mut stmt = db
        .prepare("SELECT image_id, name FROM images ORDER BY image_id")
        .expect("q");
    let images: Vec<(i64, String)> = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .expect("q")
        .filter_map(Result::ok)
        .collect();
    let mut colmap: Vec<(Vec<Keypoint>, Vec<Descriptor>)> = Vec::new();
    for (id, _) in &images {
        let kb: Vec<u8> = db
            .query_row("SELECT data FROM keypoints WHERE image_id=?1", [id], |r| {
                r.get(0)
            })
            .expect("kp");
        let f = blob_f32(&kb);
        let kps = f
            .chunks_exact(6)
            .map(|r| Keypoint {
                x: r[0],
                y: r[1],
                a11: r[2],
                a12: r[3],
                a21: r[4],
                a22: r[5],
            })
            .collect();
        let db_: Vec<u8> = db
            .query_row(
                "SELECT data FROM descriptors WHERE image_id=?1",
                [id],
                |r| r.get(0),
            )
            .expect("d");
        let ds = db_
            .chunks_exact(128)
            .map(|c| {
                let mut d = [0u8; 128];
                d.copy_from_slice(c);
                d
            })
            .collect();
        colmap.push((kps, ds));
    }
    let mut colmap_matches: HashMap<(usize, usize), Vec<FeatureMatch>> = HashMap::new();
    for a in 0..images.len() {
        for b in a + 1..images.len() {
            let pid = images[a].0 * PAIR_ID_FACTOR + images[b].0;
            let blob: Vec<u8> = db
                .query_row("SELECT data FROM matches WHERE pair_id=?1", [pid], |r| {
                    r.get(0)
                })
                .unwrap_or_default();
            let v: Vec<u32> = blob
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            colmap_matches.insert(
                (a, b),
                v.chunks_exact(2)
                    .map(|m| FeatureMatch {
                        idx1: m[0],
                        idx2: m[1],
                    })
                    .collect(),
            );
        }
    }
    let pairs: Vec<(usize, usize)> = (0..images.len())
        .flat_map(|a| (a + 1..images.len()).map(move |b| (a, b)))
        .collect();
    let mopts = SiftMatchingOptions::default();

    // (1) COLMAP's features, our matcher.
    let t = Instant::now();
    let ours_on_colmap: Vec<Vec<FeatureMatch>> = pairs
        .par_iter()
        .map(|&(a, b)| match_descriptors(&colmap[a].1, &colmap[b].1, &mopts).unwrap_or_default())
        .collect();
    let secs = t.elapsed().as_secs_f64();
    let (mut same, mut ours_n, mut theirs_n) = (0usize, 0usize, 0usize);
    for (p, m) in pairs.iter().zip(&ours_on_colmap) {
        let theirs: HashSet<&FeatureMatch> = colmap_matches[p].iter().collect();
        same += m.iter().filter(|x| theirs.contains(x)).count();
        ours_n += m.len();
        theirs_n += theirs.len();
    }
    println!(
        "matcher on COLMAP features: {} pairs in {:.2} s ({} threads); ours {} colmap {} identical {} (recall {:.2} %, precision {:.2} %)",
        pairs.len(), secs, rayon::current_num_threads(), ours_n, theirs_n, same,
        100.0 * same as f64 / theirs_n as f64, 100.0 * same as f64 / ours_n as f64
    );

    // (2) Our features and matches vs COLMAP's, by position.
    let eopts = SiftExtractionOptions::default();
    let t = Instant::now();
    let ours: Vec<_> = images
        .par_iter()
        .map(|(_, n)| extract_file(&dir.join(n), None, &eopts).expect("extract"))
        .collect();
    let t_extract = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let our_matches: Vec<Vec<FeatureMatch>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            match_descriptors(&ours[a].descriptors, &ours[b].descriptors, &mopts)
                .unwrap_or_default()
        })
        .collect();
    let t_match = t.elapsed().as_secs_f64();
    let (mut found, mut total_theirs, mut total_ours, mut ours_found) =
        (0usize, 0usize, 0usize, 0usize);
    let close = |p: &Keypoint, q: &Keypoint| (p.x - q.x).powi(2) + (p.y - q.y).powi(2) <= 1.5 * 1.5;
    for (&(a, b), m) in pairs.iter().zip(&our_matches) {
        let theirs = &colmap_matches[&(a, b)];
        // grid on our match endpoints in image a
        let mut grid: HashMap<(i32, i32), Vec<usize>> = HashMap::new();
        for (k, x) in m.iter().enumerate() {
            let p = ours[a].keypoints[x.idx1 as usize];
            grid.entry(((p.x / 2.0) as i32, (p.y / 2.0) as i32))
                .or_default()
                .push(k);
        }
        let mut used = vec![false; m.len()];
        for t in theirs {
            let p1 = colmap[a].0[t.idx1 as usize];
            let p2 = colmap[b].0[t.idx2 as usize];
            let (gx, gy) = ((p1.x / 2.0) as i32, (p1.y / 2.0) as i32);
            let mut hit = false;
            'g: for x in gx - 1..=gx + 1 {
                for y in gy - 1..=gy + 1 {
                    for &k in grid.get(&(x, y)).map(|v| v.as_slice()).unwrap_or(&[]) {
                        let q1 = ours[a].keypoints[m[k].idx1 as usize];
                        let q2 = ours[b].keypoints[m[k].idx2 as usize];
                        if close(&p1, &q1) && close(&p2, &q2) {
                            hit = true;
                            used[k] = true;
                            break 'g;
                        }
                    }
                }
            }
            found += hit as usize;
        }
        total_theirs += theirs.len();
        total_ours += m.len();
        ours_found += used.iter().filter(|&&u| u).count();
    }
    println!(
        "our features+matches: extraction {:.2} s, matching {:.2} s; ours {} colmap {}; colmap matches reproduced {:.1} %, ours that are colmap's {:.1} %",
        t_extract, t_match, total_ours, total_theirs,
        100.0 * found as f64 / total_theirs as f64, 100.0 * ours_found as f64 / total_ours as f64
    );
}
