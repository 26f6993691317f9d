//! A minimal COLMAP 3.8 `database.db` writer/reader for the tables this crate produces
//! (cameras, images, keypoints, descriptors, matches), so `sherd features` / `sherd match`
//! and COLMAP's own tools can exchange features. The full database API (two-view
//! geometries, priors) lives in `sherd_sfm::database`.

use std::path::Path;

use rusqlite::{params, Connection, OptionalExtension};

use crate::{Descriptor, FeatureMatch, Features, Keypoint, SiftError};

/// COLMAP's `image_id1 * 2147483647 + image_id2` with `image_id1 < image_id2`.
pub fn pair_id(image_id1: i64, image_id2: i64) -> i64 {
    let (a, b) = if image_id1 < image_id2 {
        (image_id1, image_id2)
    } else {
        (image_id2, image_id1)
    };
    a * 2147483647 + b
}

/// Inverse of [`pair_id`].
pub fn image_ids_of_pair(pair_id: i64) -> (i64, i64) {
    (pair_id / 2147483647, pair_id % 2147483647)
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB, prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL, prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL, CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647), FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
";

/// COLMAP's SIMPLE_RADIAL model id.
pub const SIMPLE_RADIAL: i64 = 2;

/// An open COLMAP database.
pub struct FeatureDb {
    conn: Connection,
    path: String,
}

impl FeatureDb {
    fn err(&self, e: rusqlite::Error) -> SiftError {
        SiftError::Database {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Opens (creating the tables if needed) a database file.
    pub fn open(path: &Path) -> Result<Self, SiftError> {
        let p = path.display().to_string();
        let conn = Connection::open(path).map_err(|e| SiftError::Database {
            path: p.clone(),
            message: e.to_string(),
        })?;
        let db = FeatureDb { conn, path: p };
        db.conn.execute_batch(SCHEMA).map_err(|e| db.err(e))?;
        Ok(db)
    }

    /// Runs `f` in one transaction (much faster for many inserts).
    pub fn transaction<T>(
        &mut self,
        f: impl FnOnce(&FeatureDb) -> Result<T, SiftError>,
    ) -> Result<T, SiftError> {
        self.conn.execute_batch("BEGIN").map_err(|e| self.err(e))?;
        match f(self) {
            Ok(v) => {
                self.conn.execute_batch("COMMIT").map_err(|e| self.err(e))?;
                Ok(v)
            }
            Err(e) => {
                let _ = self.conn.execute_batch("ROLLBACK");
                Err(e)
            }
        }
    }

    /// Adds a SIMPLE_RADIAL camera with COLMAP's default prior (f = 1.2 max(w, h), centre
    /// principal point, k = 0) and returns its id.
    pub fn add_default_camera(&self, width: u32, height: u32) -> Result<i64, SiftError> {
        let f = 1.2 * width.max(height) as f64;
        let params_: Vec<u8> = [f, width as f64 / 2.0, height as f64 / 2.0, 0.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        self.conn
            .execute(
                "INSERT INTO cameras (model, width, height, params, prior_focal_length) VALUES (?1, ?2, ?3, ?4, 0)",
                params![SIMPLE_RADIAL, width, height, params_],
            )
            .map_err(|e| self.err(e))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// The id of the image called `name`, if any.
    pub fn image_id(&self, name: &str) -> Result<Option<i64>, SiftError> {
        self.conn
            .query_row("SELECT image_id FROM images WHERE name = ?1", [name], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Adds an image (or finds it by name) and returns its id.
    pub fn add_image(&self, name: &str, camera_id: i64) -> Result<i64, SiftError> {
        if let Some(id) = self.image_id(name)? {
            return Ok(id);
        }
        self.conn
            .execute(
                "INSERT INTO images (name, camera_id) VALUES (?1, ?2)",
                params![name, camera_id],
            )
            .map_err(|e| self.err(e))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// Writes (replacing) an image's keypoints (6 columns) and descriptors.
    pub fn write_features(&self, image_id: i64, features: &Features) -> Result<(), SiftError> {
        let kp: Vec<u8> = features
            .keypoints
            .iter()
            .flat_map(|k| [k.x, k.y, k.a11, k.a12, k.a21, k.a22])
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let desc: Vec<u8> = features.descriptors.iter().flatten().copied().collect();
        let n = features.keypoints.len() as i64;
        self.conn
            .execute("INSERT OR REPLACE INTO keypoints (image_id, rows, cols, data) VALUES (?1, ?2, 6, ?3)", params![image_id, n, kp])
            .map_err(|e| self.err(e))?;
        self.conn
            .execute(
                "INSERT OR REPLACE INTO descriptors (image_id, rows, cols, data) VALUES (?1, ?2, 128, ?3)",
                params![image_id, features.descriptors.len() as i64, desc],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// All images as (id, name), ordered by id.
    pub fn images(&self) -> Result<Vec<(i64, String)>, SiftError> {
        let mut stmt = self
            .conn
            .prepare("SELECT image_id, name FROM images ORDER BY image_id")
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(|e| self.err(e))?;
        rows.collect::<Result<Vec<_>, _>>().map_err(|e| self.err(e))
    }

    /// An image's keypoints and descriptors (empty if absent). Keypoints with 2 or 4 columns
    /// (older COLMAP layouts) are converted.
    pub fn read_features(&self, image_id: i64) -> Result<Features, SiftError> {
        let bad = |m: String| SiftError::Database {
            path: self.path.clone(),
            message: m,
        };
        let kp: Option<(i64, i64, Vec<u8>)> = self
            .conn
            .query_row(
                "SELECT rows, cols, data FROM keypoints WHERE image_id = ?1",
                [image_id],
                |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get::<_, Option<Vec<u8>>>(2)?.unwrap_or_default(),
                    ))
                },
            )
            .optional()
            .map_err(|e| self.err(e))?;
        let mut out = Features::default();
        if let Some((rows, cols, data)) = kp {
            if !matches!(cols, 2 | 4 | 6) || data.len() != (rows * cols * 4) as usize {
                return Err(bad(format!(
                    "keypoints of image {image_id}: {rows}x{cols} with {} bytes",
                    data.len()
                )));
            }
            let f: Vec<f32> = data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            out.keypoints = f
                .chunks_exact(cols as usize)
                .map(|r| match cols {
                    6 => Keypoint {
                        x: r[0],
                        y: r[1],
                        a11: r[2],
                        a12: r[3],
                        a21: r[4],
                        a22: r[5],
                    },
                    4 => {
                        let (s, c) = r[3].sin_cos();
                        Keypoint {
                            x: r[0],
                            y: r[1],
                            a11: r[2] * c,
                            a12: -r[2] * s,
                            a21: r[2] * s,
                            a22: r[2] * c,
                        }
                    }
                    _ => Keypoint {
                        x: r[0],
                        y: r[1],
                        a11: 1.0,
                        a12: 0.0,
                        a21: 0.0,
                        a22: 1.0,
                    },
                })
                .collect();
        }
        let d: Option<(i64, i64, Vec<u8>)> = self
            .conn
            .query_row(
                "SELECT rows, cols, data FROM descriptors WHERE image_id = ?1",
                [image_id],
                |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        r.get::<_, Option<Vec<u8>>>(2)?.unwrap_or_default(),
                    ))
                },
            )
            .optional()
            .map_err(|e| self.err(e))?;
        if let Some((rows, cols, data)) = d {
            if cols != 128 || data.len() != (rows * 128) as usize {
                return Err(bad(format!(
                    "descriptors of image {image_id}: {rows}x{cols} with {} bytes",
                    data.len()
                )));
            }
            out.descriptors = data
                .chunks_exact(128)
                .map(|c| {
                    let mut d: Descriptor = [0; 128];
                    d.copy_from_slice(c);
                    d
                })
                .collect();
        }
        if out.descriptors.len() != out.keypoints.len() {
            return Err(bad(format!(
                "image {image_id} has {} keypoints but {} descriptors",
                out.keypoints.len(),
                out.descriptors.len()
            )));
        }
        Ok(out)
    }

    /// Writes (replacing) the raw matches of a pair; indices are swapped if id1 > id2.
    pub fn write_matches(
        &self,
        image_id1: i64,
        image_id2: i64,
        matches: &[FeatureMatch],
    ) -> Result<(), SiftError> {
        let swap = image_id1 > image_id2;
        let data: Vec<u8> = matches
            .iter()
            .flat_map(|m| {
                if swap {
                    [m.idx2, m.idx1]
                } else {
                    [m.idx1, m.idx2]
                }
            })
            .flat_map(|v| v.to_le_bytes())
            .collect();
        self.conn
            .execute(
                "INSERT OR REPLACE INTO matches (pair_id, rows, cols, data) VALUES (?1, ?2, 2, ?3)",
                params![pair_id(image_id1, image_id2), matches.len() as i64, data],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// The raw matches of a pair, oriented from `image_id1` to `image_id2`.
    pub fn read_matches(
        &self,
        image_id1: i64,
        image_id2: i64,
    ) -> Result<Vec<FeatureMatch>, SiftError> {
        let data: Option<Vec<u8>> = self
            .conn
            .query_row(
                "SELECT data FROM matches WHERE pair_id = ?1",
                [pair_id(image_id1, image_id2)],
                |r| r.get::<_, Option<Vec<u8>>>(0),
            )
            .optional()
            .map_err(|e| self.err(e))?
            .flatten();
        let swap = image_id1 > image_id2;
        Ok(data
            .unwrap_or_default()
            .chunks_exact(8)
            .map(|c| {
                let a = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                let b = u32::from_le_bytes([c[4], c[5], c[6], c[7]]);
                if swap {
                    FeatureMatch { idx1: b, idx2: a }
                } else {
                    FeatureMatch { idx1: a, idx2: b }
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_and_matches_round_trip_with_colmap_pair_ids() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("db.db");
        let mut db = FeatureDb::open(&path).unwrap();
        let f = Features {
            keypoints: vec![
                Keypoint {
                    x: 1.5,
                    y: 2.5,
                    a11: 2.0,
                    a12: -0.5,
                    a21: 0.5,
                    a22: 2.0,
                },
                Keypoint {
                    x: 10.0,
                    y: 20.0,
                    a11: 1.0,
                    a12: 0.0,
                    a21: 0.0,
                    a22: 1.0,
                },
            ],
            descriptors: vec![[7u8; 128], [200u8; 128]],
        };
        let (a, b) = db
            .transaction(|db| {
                let cam = db.add_default_camera(640, 480)?;
                let a = db.add_image("a.jpg", cam)?;
                let b = db.add_image("b.jpg", cam)?;
                db.write_features(a, &f)?;
                db.write_features(b, &f)?;
                // Written from the higher id to the lower: stored swapped, as COLMAP does.
                db.write_matches(b, a, &[FeatureMatch { idx1: 1, idx2: 0 }])?;
                Ok((a, b))
            })
            .unwrap();
        drop(db);
        let db = FeatureDb::open(&path).unwrap();
        assert_eq!(db.read_features(a).unwrap(), f);
        assert_eq!(
            db.images().unwrap(),
            vec![(a, "a.jpg".to_string()), (b, "b.jpg".to_string())]
        );
        assert_eq!(
            db.read_matches(a, b).unwrap(),
            vec![FeatureMatch { idx1: 0, idx2: 1 }]
        );
        assert_eq!(
            db.read_matches(b, a).unwrap(),
            vec![FeatureMatch { idx1: 1, idx2: 0 }]
        );
        assert_eq!(pair_id(a, b), a * 2147483647 + b);
        assert_eq!(image_ids_of_pair(pair_id(b, a)), (a, b));
    }
}
