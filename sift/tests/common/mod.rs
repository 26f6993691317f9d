//! Helpers shared by the real-data tests: the shared data folder and COLMAP's database.

#![allow(dead_code)]

use std::path::PathBuf;

use sherd_sift::{Descriptor, FeatureMatch, Keypoint};

pub fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("data/sceaux_castle/images")
}

pub fn colmap_db(shared: &std::path::Path) -> rusqlite::Connection {
    rusqlite::Connection::open_with_flags(
        shared.join("oracles/sceaux_castle/colmap-3.8/database.db"),
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY,
    )
    .expect("open COLMAP database")
}

pub fn image_id(db: &rusqlite::Connection, name: &str) -> i64 {
    db.query_row("SELECT image_id FROM images WHERE name = ?1", [name], |r| {
        r.get(0)
    })
    .expect("image in database")
}

pub fn colmap_features(db: &rusqlite::Connection, name: &str) -> (Vec<Keypoint>, Vec<Descriptor>) {
    let id = image_id(db, name);
    let kb: Vec<u8> = db
        .query_row(
            "SELECT data FROM keypoints WHERE image_id = ?1",
            [id],
            |r| r.get(0),
        )
        .expect("keypoints");
    let f: Vec<f32> = kb
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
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
            "SELECT data FROM descriptors WHERE image_id = ?1",
            [id],
            |r| r.get(0),
        )
        .expect("descriptors");
    let ds = db_
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            d
        })
        .collect();
    (kps, ds)
}

pub fn colmap_matches(db: &rusqlite::Connection, a: &str, b: &str) -> Vec<FeatureMatch> {
    let (ia, ib) = (image_id(db, a), image_id(db, b));
    assert!(ia < ib);
    let blob: Vec<u8> = db
        .query_row(
            "SELECT data FROM matches WHERE pair_id = ?1",
            [ia * 2147483647 + ib],
            |r| r.get(0),
        )
        .expect("matches");
    blob.chunks_exact(8)
        .map(|c| FeatureMatch {
            idx1: u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            idx2: u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
        })
        .collect()
}
