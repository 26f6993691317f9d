//! Compares our SIFT features with those in a COLMAP database, image by image.
//! Usage: compare_colmap DATABASE IMAGE_DIR [NAME ...]

use std::path::PathBuf;
use std::time::Instant;

use sherd_sift::oracle::compare_keypoints;
use sherd_sift::{extract_file, Descriptor, Keypoint, SiftExtractionOptions};

fn read_db(db: &rusqlite::Connection, name: &str) -> (Vec<Keypoint>, Vec<Descriptor>) {
    let id: i64 = db
        .query_row("SELECT image_id FROM images WHERE name = ?1", [name], |r| {
            r.get(0)
        })
        .unwrap_or(-1);
    let (rows, cols, blob): (i64, i64, Vec<u8>) = db
        .query_row(
            "SELECT rows, cols, data FROM keypoints WHERE image_id = ?1",
            [id],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .unwrap_or((0, 6, Vec::new()));
    let f: Vec<f32> = blob
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let kps = (0..rows as usize)
        .map(|i| {
            let r = &f[i * cols as usize..];
            Keypoint {
                x: r[0],
                y: r[1],
                a11: r[2],
                a12: r[3],
                a21: r[4],
                a22: r[5],
            }
        })
        .collect();
    let blob: Vec<u8> = db
        .query_row(
            "SELECT data FROM descriptors WHERE image_id = ?1",
            [id],
            |r| r.get(0),
        )
        .unwrap_or_default();
    let descs = blob
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            d
        })
        .collect();
    (kps, descs)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: compare_colmap DATABASE IMAGE_DIR [NAME ...]");
        std::process::exit(2);
    }
    let db = match rusqlite::Connection::open_with_flags(
        &args[1],
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY,
    ) {
        Ok(db) => db,
        Err(e) => {
            eprintln!("{}: {e}", args[1]);
            std::process::exit(1);
        }
    };
    let dir = PathBuf::from(&args[2]);
    let names: Vec<String> = if args.len() > 3 {
        args[3..].to_vec()
    } else {
        let mut stmt = db
            .prepare("SELECT name FROM images ORDER BY name")
            .expect("query");
        stmt.query_map([], |r| r.get(0))
            .expect("query")
            .filter_map(Result::ok)
            .collect()
    };
    let opts = SiftExtractionOptions::default();
    for name in names {
        let (rk, rd) = read_db(&db, &name);
        let t = Instant::now();
        let ours = match extract_file(&dir.join(&name), None, &opts) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("{e}");
                continue;
            }
        };
        let secs = t.elapsed().as_secs_f64();
        let a = compare_keypoints((&rk, &rd), (&ours.keypoints, &ours.descriptors), 1.5, 0.2);
        let rev = compare_keypoints((&ours.keypoints, &ours.descriptors), (&rk, &rd), 1.5, 0.2);
        println!(
            "{name}: colmap {} ours {} ({:+.1} %), repeated {:.1} % (ours found in colmap {:.1} %), median desc dist {:.4}, {:.2} s",
            a.num_reference,
            a.num_ours,
            100.0 * (a.num_ours as f64 / a.num_reference as f64 - 1.0),
            100.0 * a.repeated_fraction,
            100.0 * rev.repeated_fraction,
            a.median_descriptor_distance,
            secs
        );
    }
}
