//! COLMAP database.db (SQLite) reading and writing, with exactly the schema COLMAP 3.8 writes.
//!
//! Encodings (as COLMAP 3.8): camera `params` is an f64 blob; `keypoints` rows x 6 (x, y, a11,
//! a12, a21, a22) f32 blobs (2- and 4-column rows from older tools are read too);
//! `descriptors` rows x 128 u8; `matches` and the inliers of `two_view_geometries` rows x 2
//! u32; F, E, H row-major 3x3 f64; `qvec` (w, x, y, z) and `tvec` f64 (`cam2_from_cam1`). A pair
//! is keyed by `pair_id = id1 * 2147483647 + id2` with `id1 < id2`; data given for the other
//! order is swapped (and geometry inverted) on the way in and out, as COLMAP does.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use sherd_geometry::pose::{quaternion_from_wxyz, quaternion_to_wxyz};
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use sherd_sift::{Descriptor, FeatureMatch, Keypoint};

use crate::model::{CameraId, ImageId};

pub use crate::estimators::two_view_geometry::{TwoViewConfig, TwoViewGeometry};

/// COLMAP's largest image id + 1, the multiplier of pair ids.
pub const MAX_NUM_IMAGES: u64 = 2_147_483_647;

/// The `user_version` COLMAP 3.8 stores (its version number).
pub const COLMAP_38_USER_VERSION: i64 = 3800;

/// Errors of database access. Each names the database file.
#[derive(Debug, thiserror::Error)]
pub enum DatabaseError {
    /// An SQLite error.
    #[error("{path}: {source}")]
    Sqlite {
        /// The database file.
        path: String,
        /// The SQLite error.
        #[source]
        source: rusqlite::Error,
    },
    /// The file is not a COLMAP database, or holds data that breaks COLMAP's encodings.
    #[error("{path}: {message}")]
    Invalid {
        /// The database file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// A camera row: the camera and whether its focal length is a prior from EXIF.
#[derive(Debug, Clone, PartialEq)]
pub struct DbCamera {
    /// Camera id.
    pub id: CameraId,
    /// The camera.
    pub camera: Camera,
    /// Whether the focal length is a prior (from EXIF) rather than a guess.
    pub prior_focal_length: bool,
}

/// An image row. COLMAP 3.8 stores an optional pose prior (`prior_q*`, `prior_t*`).
#[derive(Debug, Clone, PartialEq)]
pub struct DbImage {
    /// Image id.
    pub id: ImageId,
    /// File name relative to the image folder.
    pub name: String,
    /// The camera it was taken with.
    pub camera_id: CameraId,
    /// The pose prior, when stored.
    pub prior_cam_from_world: Option<Rigid3>,
}

/// COLMAP's pair id of two images (order-independent).
pub fn pair_id(a: ImageId, b: ImageId) -> u64 {
    let (lo, hi) = if a.0 <= b.0 { (a, b) } else { (b, a) };
    u64::from(lo.0) * MAX_NUM_IMAGES + u64::from(hi.0)
}

/// The two image ids of a pair id, smaller first.
pub fn image_ids_of_pair(pair_id: u64) -> (ImageId, ImageId) {
    let id2 = (pair_id % MAX_NUM_IMAGES) as u32;
    let id1 = ((pair_id - u64::from(id2)) / MAX_NUM_IMAGES) as u32;
    (ImageId(id1), ImageId(id2))
}

fn swap_matches(matches: &[FeatureMatch]) -> Vec<FeatureMatch> {
    matches
        .iter()
        .map(|m| FeatureMatch {
            idx1: m.idx2,
            idx2: m.idx1,
        })
        .collect()
}

// The schema as COLMAP 3.8 creates it (SQLite stores it without "IF NOT EXISTS").
const CREATE_TABLES: &str = "\
CREATE TABLE IF NOT EXISTS cameras   (camera_id            INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    model                INTEGER                             NOT NULL,    width                INTEGER                             NOT NULL,    height               INTEGER                             NOT NULL,    params               BLOB,    prior_focal_length   INTEGER                             NOT NULL);
CREATE TABLE IF NOT EXISTS images   (image_id   INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    name       TEXT                                NOT NULL UNIQUE,    camera_id  INTEGER                             NOT NULL,    prior_qw   REAL,    prior_qx   REAL,    prior_qy   REAL,    prior_qz   REAL,    prior_tx   REAL,    prior_ty   REAL,    prior_tz   REAL,CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB,    config   INTEGER               NOT NULL,    F        BLOB,    E        BLOB,    H        BLOB,    qvec     BLOB,    tvec     BLOB);
";

const REQUIRED_TABLES: [&str; 6] = [
    "cameras",
    "images",
    "keypoints",
    "descriptors",
    "matches",
    "two_view_geometries",
];

/// An open COLMAP database.
pub struct Database {
    conn: Connection,
    path: PathBuf,
}

impl std::fmt::Debug for Database {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Database")
            .field("path", &self.path)
            .finish()
    }
}

impl Database {
    /// Creates a new database with COLMAP 3.8's schema. Fails if the file already exists.
    pub fn create(path: &Path) -> Result<Self, DatabaseError> {
        if path.exists() {
            return Err(invalid(path, "already exists (open it instead)"));
        }
        Self::open_or_create(path)
    }

    /// Opens a database, creating it with COLMAP 3.8's schema when absent (as COLMAP does).
    pub fn open_or_create(path: &Path) -> Result<Self, DatabaseError> {
        let conn = Connection::open(path).map_err(|e| sqlite(path, e))?;
        let db = Self {
            conn,
            path: path.to_path_buf(),
        };
        db.configure()?;
        db.conn
            .execute_batch(CREATE_TABLES)
            .map_err(|e| db.sql(e))?;
        let version: i64 = db
            .conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| db.sql(e))?;
        if version == 0 {
            db.conn
                .execute_batch(&format!("PRAGMA user_version = {COLMAP_38_USER_VERSION}"))
                .map_err(|e| db.sql(e))?;
        }
        Ok(db)
    }

    /// Opens an existing COLMAP database for reading and writing.
    pub fn open(path: &Path) -> Result<Self, DatabaseError> {
        if !path.is_file() {
            return Err(invalid(path, "no such database file"));
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| sqlite(path, e))?;
        let db = Self {
            conn,
            path: path.to_path_buf(),
        };
        db.check_schema()?;
        db.configure()?;
        Ok(db)
    }

    /// Opens an existing COLMAP database read-only (works on read-only folders, also for
    /// databases in WAL mode).
    pub fn open_read_only(path: &Path) -> Result<Self, DatabaseError> {
        if !path.is_file() {
            return Err(invalid(path, "no such database file"));
        }
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY
            | OpenFlags::SQLITE_OPEN_URI
            | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let first = Connection::open_with_flags(path, flags)
            .map_err(|e| sqlite(path, e))
            .and_then(|conn| {
                let db = Self {
                    conn,
                    path: path.to_path_buf(),
                };
                db.check_schema().map(|_| db)
            });
        match first {
            Ok(db) => Ok(db),
            Err(DatabaseError::Invalid { path: p, message }) => {
                Err(DatabaseError::Invalid { path: p, message })
            }
            Err(_) => {
                // A WAL database in a folder we cannot write: read it as immutable.
                let uri = format!("file:{}?immutable=1", uri_escape(path));
                let conn = Connection::open_with_flags(uri, flags).map_err(|e| sqlite(path, e))?;
                let db = Self {
                    conn,
                    path: path.to_path_buf(),
                };
                db.check_schema()?;
                Ok(db)
            }
        }
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Runs `f` in one transaction: committed if it succeeds, rolled back otherwise.
    /// Bulk writes (all keypoints, all matches) are much faster this way.
    pub fn transaction<T, E>(&self, f: impl FnOnce(&Self) -> Result<T, E>) -> Result<T, E>
    where
        E: From<DatabaseError>,
    {
        self.conn
            .execute_batch("BEGIN TRANSACTION")
            .map_err(|e| self.sql(e))?;
        match f(self) {
            Ok(v) => {
                self.conn.execute_batch("COMMIT").map_err(|e| self.sql(e))?;
                Ok(v)
            }
            Err(e) => {
                let _ = self.conn.execute_batch("ROLLBACK");
                Err(e)
            }
        }
    }

    fn configure(&self) -> Result<(), DatabaseError> {
        // COLMAP's settings (no fsync per write, foreign keys on) but a rollback journal, not
        // WAL: sherd writes a private copy that is renamed into place, so WAL's concurrency
        // buys nothing, and on a full disk WAL's shared-memory file fails with a vague "disk
        // I/O error" where the rollback journal reports SQLITE_FULL. COLMAP switches the file
        // back to WAL when it opens it.
        self.conn
            .execute_batch(
                "PRAGMA synchronous=OFF; PRAGMA journal_mode=DELETE; PRAGMA temp_store=MEMORY; PRAGMA foreign_keys=ON;",
            )
            .map_err(|e| self.sql(e))
    }

    fn check_schema(&self) -> Result<(), DatabaseError> {
        let mut stmt = self
            .conn
            .prepare("SELECT name FROM sqlite_master WHERE type='table'")
            .map_err(|e| self.not_colmap(e))?;
        let names: Vec<String> = stmt
            .query_map([], |r| r.get(0))
            .and_then(|rows| rows.collect())
            .map_err(|e| self.not_colmap(e))?;
        let missing: Vec<&str> = REQUIRED_TABLES
            .iter()
            .copied()
            .filter(|t| !names.iter().any(|n| n == t))
            .collect();
        if !missing.is_empty() {
            return Err(invalid(
                &self.path,
                format!(
                    "not a COLMAP database: missing table(s) {}",
                    missing.join(", ")
                ),
            ));
        }
        Ok(())
    }

    fn not_colmap(&self, e: rusqlite::Error) -> DatabaseError {
        match e {
            rusqlite::Error::SqliteFailure(ref f, _)
                if f.code == rusqlite::ErrorCode::NotADatabase =>
            {
                invalid(&self.path, "not a COLMAP database: not an SQLite file")
            }
            other => self.sql(other),
        }
    }

    fn sql(&self, e: rusqlite::Error) -> DatabaseError {
        sqlite(&self.path, e)
    }

    fn bad(&self, message: impl Into<String>) -> DatabaseError {
        invalid(&self.path, message)
    }

    // ---- cameras ----

    /// Adds a camera with a new id (COLMAP's autoincrement) and returns the id.
    pub fn add_camera(
        &self,
        camera: &Camera,
        prior_focal_length: bool,
    ) -> Result<CameraId, DatabaseError> {
        self.conn
            .prepare_cached(
                "INSERT INTO cameras(camera_id, model, width, height, params, prior_focal_length) VALUES(NULL, ?, ?, ?, ?, ?)",
            )
            .and_then(|mut s| {
                s.execute(params![
                    camera.model as i64,
                    camera.width,
                    camera.height,
                    f64_blob(&camera.params),
                    prior_focal_length
                ])
            })
            .map_err(|e| self.sql(e))?;
        self.rowid_u32().map(CameraId)
    }

    /// Writes a camera with a given id (inserted, or replacing the row with that id).
    pub fn write_camera(&self, camera: &DbCamera) -> Result<(), DatabaseError> {
        let c = &camera.camera;
        self.conn
            .prepare_cached(
                "INSERT OR REPLACE INTO cameras(camera_id, model, width, height, params, prior_focal_length) VALUES(?, ?, ?, ?, ?, ?)",
            )
            .and_then(|mut s| {
                s.execute(params![
                    camera.id.0,
                    c.model as i64,
                    c.width,
                    c.height,
                    f64_blob(&c.params),
                    camera.prior_focal_length
                ])
            })
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// All cameras, by id.
    pub fn cameras(&self) -> Result<Vec<DbCamera>, DatabaseError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT camera_id, model, width, height, params, prior_focal_length FROM cameras ORDER BY camera_id",
            )
            .map_err(|e| self.sql(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, i64>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, i64>(3)?,
                    r.get::<_, Option<Vec<u8>>>(4)?,
                    r.get::<_, i64>(5)?,
                ))
            })
            .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
            .map_err(|e| self.sql(e))?;
        rows.into_iter()
            .map(|(id, model, width, height, params, prior)| {
                // `model as i32` would wrap 2^32 + 1 to a valid id: convert checked.
                let (model, params) = decode_camera_params(model, params.as_deref().unwrap_or(&[]))
                    .map_err(|m| self.bad(format!("camera {id}: {m}")))?;
                let dim = |v: i64, what: &str| {
                    u32::try_from(v)
                        .map_err(|_| self.bad(format!("camera {id}: invalid {what} {v}")))
                };
                Ok(DbCamera {
                    id: CameraId(
                        to_u32(id).ok_or_else(|| self.bad(format!("invalid camera id {id}")))?,
                    ),
                    camera: Camera {
                        model,
                        width: dim(width, "width")?,
                        height: dim(height, "height")?,
                        params,
                    },
                    prior_focal_length: prior != 0,
                })
            })
            .collect()
    }

    // ---- images ----

    /// Adds an image with a new id and returns it. Names are unique.
    pub fn add_image(&self, name: &str, camera_id: CameraId) -> Result<ImageId, DatabaseError> {
        self.conn
            .prepare_cached("INSERT INTO images(image_id, name, camera_id) VALUES(NULL, ?, ?)")
            .and_then(|mut s| s.execute(params![name, camera_id.0]))
            .map_err(|e| self.sql(e))?;
        self.rowid_u32().map(ImageId)
    }

    /// Writes an image with a given id (inserted, or replacing the row with that id).
    pub fn write_image(&self, image: &DbImage) -> Result<(), DatabaseError> {
        let (q, t) = match &image.prior_cam_from_world {
            Some(p) => (
                quaternion_to_wxyz(&p.rotation).map(Some),
                [p.translation.x, p.translation.y, p.translation.z].map(Some),
            ),
            None => ([None; 4], [None; 3]),
        };
        self.conn
            .prepare_cached(
                "INSERT OR REPLACE INTO images(image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, prior_ty, prior_tz) VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .and_then(|mut s| {
                s.execute(params![
                    image.id.0,
                    image.name,
                    image.camera_id.0,
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                    t[0],
                    t[1],
                    t[2]
                ])
            })
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// All images, by id.
    pub fn images(&self) -> Result<Vec<DbImage>, DatabaseError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, prior_tx, prior_ty, prior_tz FROM images ORDER BY image_id",
            )
            .map_err(|e| self.sql(e))?;
        let rows = stmt
            .query_map([], |r| {
                let mut prior = [None; 7];
                for (k, slot) in prior.iter_mut().enumerate() {
                    *slot = r.get::<_, Option<f64>>(3 + k)?;
                }
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                    prior,
                ))
            })
            .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
            .map_err(|e| self.sql(e))?;
        rows.into_iter()
            .map(|(id, name, camera_id, prior)| {
                let prior_cam_from_world = match prior {
                    [Some(w), Some(x), Some(y), Some(z), Some(tx), Some(ty), Some(tz)] => {
                        quaternion_from_wxyz(w, x, y, z)
                            .map(|q| Rigid3::new(q, Vector3::new(tx, ty, tz)))
                    }
                    _ => None,
                };
                Ok(DbImage {
                    id: ImageId(
                        to_u32(id).ok_or_else(|| self.bad(format!("invalid image id {id}")))?,
                    ),
                    name,
                    camera_id: CameraId(
                        to_u32(camera_id)
                            .ok_or_else(|| self.bad(format!("image {id}: invalid camera id")))?,
                    ),
                    prior_cam_from_world,
                })
            })
            .collect()
    }

    /// The image with this name, if any.
    pub fn image_by_name(&self, name: &str) -> Result<Option<DbImage>, DatabaseError> {
        Ok(self.images()?.into_iter().find(|i| i.name == name))
    }

    // ---- keypoints and descriptors ----

    /// Writes the keypoints of an image (6 columns), replacing any present.
    pub fn write_keypoints(
        &self,
        image_id: ImageId,
        keypoints: &[Keypoint],
    ) -> Result<(), DatabaseError> {
        let mut blob = Vec::with_capacity(keypoints.len() * 24);
        for k in keypoints {
            for v in [k.x, k.y, k.a11, k.a12, k.a21, k.a22] {
                blob.extend_from_slice(&v.to_le_bytes());
            }
        }
        self.write_blob_row("keypoints", image_id, keypoints.len(), 6, &blob)
    }

    /// The keypoints of an image (empty if none stored). 2-column rows (x, y) get an identity
    /// shape; 4-column rows (x, y, scale, orientation) are converted as COLMAP does.
    pub fn read_keypoints(&self, image_id: ImageId) -> Result<Vec<Keypoint>, DatabaseError> {
        let Some((rows, cols, blob)) = self.read_blob_row("keypoints", image_id)? else {
            return Ok(Vec::new());
        };
        decode_keypoints(rows, cols, &blob)
            .map_err(|m| self.bad(format!("keypoints of image {image_id}: {m}")))
    }

    /// Number of keypoints stored for an image (without reading them).
    pub fn num_keypoints(&self, image_id: ImageId) -> Result<usize, DatabaseError> {
        self.count_rows("keypoints", image_id)
    }

    /// Total number of keypoints of all images.
    pub fn total_keypoints(&self) -> Result<usize, DatabaseError> {
        self.sum_rows("SELECT COALESCE(SUM(rows), 0) FROM keypoints")
    }

    /// Writes the descriptors of an image (rows x 128 bytes), replacing any present.
    pub fn write_descriptors(
        &self,
        image_id: ImageId,
        descriptors: &[Descriptor],
    ) -> Result<(), DatabaseError> {
        let blob: Vec<u8> = descriptors.iter().flat_map(|d| d.iter().copied()).collect();
        self.write_blob_row("descriptors", image_id, descriptors.len(), 128, &blob)
    }

    /// The descriptors of an image (empty if none stored).
    pub fn read_descriptors(&self, image_id: ImageId) -> Result<Vec<Descriptor>, DatabaseError> {
        let Some((rows, cols, blob)) = self.read_blob_row("descriptors", image_id)? else {
            return Ok(Vec::new());
        };
        decode_descriptors(rows, cols, &blob)
            .map_err(|m| self.bad(format!("descriptors of image {image_id}: {m}")))
    }

    // ---- matches and two-view geometries ----

    /// Writes the raw matches of a pair (`idx1` in `image1`), replacing any present.
    pub fn write_matches(
        &self,
        image1: ImageId,
        image2: ImageId,
        matches: &[FeatureMatch],
    ) -> Result<(), DatabaseError> {
        let swapped;
        let stored = if image1.0 > image2.0 {
            swapped = swap_matches(matches);
            &swapped[..]
        } else {
            matches
        };
        self.conn
            .prepare_cached(
                "INSERT OR REPLACE INTO matches(pair_id, rows, cols, data) VALUES(?, ?, 2, ?)",
            )
            .and_then(|mut s| {
                s.execute(params![
                    pair_id(image1, image2) as i64,
                    stored.len() as i64,
                    matches_blob(stored)
                ])
            })
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// The raw matches of a pair, `idx1` in `image1` (empty if none stored).
    pub fn read_matches(
        &self,
        image1: ImageId,
        image2: ImageId,
    ) -> Result<Vec<FeatureMatch>, DatabaseError> {
        let row = self
            .conn
            .prepare_cached("SELECT rows, cols, data FROM matches WHERE pair_id = ?")
            .and_then(|mut s| {
                s.query_row([pair_id(image1, image2) as i64], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, i64>(1)?,
                        r.get::<_, Option<Vec<u8>>>(2)?,
                    ))
                })
                .optional()
            })
            .map_err(|e| self.sql(e))?;
        let Some((rows, cols, data)) = row else {
            return Ok(Vec::new());
        };
        let matches = decode_matches(rows, cols, &data.unwrap_or_default())
            .map_err(|m| self.bad(format!("matches of pair ({image1}, {image2}): {m}")))?;
        Ok(if image1.0 > image2.0 {
            swap_matches(&matches)
        } else {
            matches
        })
    }

    /// Writes the two-view geometry of a pair (seen from `image1`), replacing any present.
    pub fn write_two_view_geometry(
        &self,
        image1: ImageId,
        image2: ImageId,
        geometry: &TwoViewGeometry,
    ) -> Result<(), DatabaseError> {
        let inverted;
        let g = if image1.0 > image2.0 {
            inverted = geometry.inverted();
            &inverted
        } else {
            geometry
        };
        let (qvec, tvec) = match &g.cam2_from_cam1 {
            Some(p) => (
                quaternion_to_wxyz(&p.rotation).to_vec(),
                vec![p.translation.x, p.translation.y, p.translation.z],
            ),
            None => (vec![0.0; 4], vec![0.0; 3]),
        };
        self.conn
            .prepare_cached(
                "INSERT OR REPLACE INTO two_view_geometries(pair_id, rows, cols, data, config, F, E, H, qvec, tvec) VALUES(?, ?, 2, ?, ?, ?, ?, ?, ?, ?)",
            )
            .and_then(|mut s| {
                s.execute(params![
                    pair_id(image1, image2) as i64,
                    g.inlier_matches.len() as i64,
                    matches_blob(&g.inlier_matches),
                    g.config.code(),
                    matrix_blob(&g.fundamental.unwrap_or_else(Matrix3::zeros)),
                    matrix_blob(&g.essential.unwrap_or_else(Matrix3::zeros)),
                    matrix_blob(&g.homography.unwrap_or_else(Matrix3::zeros)),
                    f64_blob(&qvec),
                    f64_blob(&tvec)
                ])
            })
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// The two-view geometry of a pair seen from `image1`, if stored.
    pub fn read_two_view_geometry(
        &self,
        image1: ImageId,
        image2: ImageId,
    ) -> Result<Option<TwoViewGeometry>, DatabaseError> {
        let id = pair_id(image1, image2);
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT pair_id, rows, cols, data, config, F, E, H, qvec, tvec FROM two_view_geometries WHERE pair_id = ?",
            )
            .map_err(|e| self.sql(e))?;
        let row = stmt
            .query_row([id as i64], TwoViewGeometryRow::from_row)
            .optional()
            .map_err(|e| self.sql(e))?;
        let Some(raw) = row else { return Ok(None) };
        let g = self.parse_geometry(raw)?;
        Ok(Some(if image1.0 > image2.0 { g.inverted() } else { g }))
    }

    /// Every stored two-view geometry as (id1, id2, geometry) with id1 < id2, by pair id.
    pub fn two_view_geometries(
        &self,
    ) -> Result<Vec<(ImageId, ImageId, TwoViewGeometry)>, DatabaseError> {
        let mut stmt = self
            .conn
            .prepare_cached(
                "SELECT pair_id, rows, cols, data, config, F, E, H, qvec, tvec FROM two_view_geometries ORDER BY pair_id",
            )
            .map_err(|e| self.sql(e))?;
        let raws = stmt
            .query_map([], TwoViewGeometryRow::from_row)
            .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
            .map_err(|e| self.sql(e))?;
        raws.into_iter()
            .map(|raw| {
                let (a, b) = image_ids_of_pair(raw.pair_id);
                Ok((a, b, self.parse_geometry(raw)?))
            })
            .collect()
    }

    /// Pairs with stored raw matches (id1 < id2), by pair id.
    pub fn match_pairs(&self) -> Result<Vec<(ImageId, ImageId)>, DatabaseError> {
        self.pairs("SELECT pair_id FROM matches ORDER BY pair_id")
    }

    /// Pairs with a stored two-view geometry (id1 < id2), by pair id.
    pub fn two_view_geometry_pairs(&self) -> Result<Vec<(ImageId, ImageId)>, DatabaseError> {
        self.pairs("SELECT pair_id FROM two_view_geometries ORDER BY pair_id")
    }

    /// Total raw matches over all pairs.
    pub fn total_matches(&self) -> Result<usize, DatabaseError> {
        self.sum_rows("SELECT COALESCE(SUM(rows), 0) FROM matches")
    }

    /// Total inlier matches over all two-view geometries.
    pub fn total_inlier_matches(&self) -> Result<usize, DatabaseError> {
        self.sum_rows("SELECT COALESCE(SUM(rows), 0) FROM two_view_geometries")
    }

    /// Deletes all matches and two-view geometries (COLMAP's `ClearMatches` +
    /// `ClearTwoViewGeometries`).
    pub fn clear_matches(&self) -> Result<(), DatabaseError> {
        self.conn
            .execute_batch("DELETE FROM matches; DELETE FROM two_view_geometries;")
            .map_err(|e| self.sql(e))
    }

    /// Deletes an image's keypoints, descriptors, matches and two-view geometries, keeping its
    /// row (a photo replaced by new content is extracted and matched again under its id).
    pub fn clear_image_data(&self, image_id: ImageId) -> Result<(), DatabaseError> {
        let id = i64::from(image_id.0);
        let m = MAX_NUM_IMAGES as i64;
        for sql in [
            "DELETE FROM keypoints WHERE image_id = ?1",
            "DELETE FROM descriptors WHERE image_id = ?1",
            "DELETE FROM matches WHERE pair_id % ?2 = ?1 OR pair_id / ?2 = ?1",
            "DELETE FROM two_view_geometries WHERE pair_id % ?2 = ?1 OR pair_id / ?2 = ?1",
        ] {
            let params: &[&dyn rusqlite::ToSql] = if sql.contains("?2") {
                &[&id, &m]
            } else {
                &[&id]
            };
            self.conn.execute(sql, params).map_err(|e| self.sql(e))?;
        }
        Ok(())
    }

    // ---- helpers ----

    fn rowid_u32(&self) -> Result<u32, DatabaseError> {
        let id = self.conn.last_insert_rowid();
        to_u32(id).ok_or_else(|| self.bad(format!("row id {id} out of range")))
    }

    fn pairs(&self, sql: &str) -> Result<Vec<(ImageId, ImageId)>, DatabaseError> {
        let mut stmt = self.conn.prepare_cached(sql).map_err(|e| self.sql(e))?;
        let ids: Vec<i64> = stmt
            .query_map([], |r| r.get(0))
            .and_then(|rows| rows.collect())
            .map_err(|e| self.sql(e))?;
        Ok(ids
            .into_iter()
            .map(|id| image_ids_of_pair(id as u64))
            .collect())
    }

    fn sum_rows(&self, sql: &str) -> Result<usize, DatabaseError> {
        let n: i64 = self
            .conn
            .query_row(sql, [], |r| r.get(0))
            .map_err(|e| self.sql(e))?;
        Ok(n.max(0) as usize)
    }

    fn count_rows(&self, table: &str, image_id: ImageId) -> Result<usize, DatabaseError> {
        let n: Option<i64> = self
            .conn
            .prepare_cached(&format!("SELECT rows FROM {table} WHERE image_id = ?"))
            .and_then(|mut s| s.query_row([image_id.0], |r| r.get(0)).optional())
            .map_err(|e| self.sql(e))?;
        Ok(n.unwrap_or(0).max(0) as usize)
    }

    fn write_blob_row(
        &self,
        table: &str,
        image_id: ImageId,
        rows: usize,
        cols: usize,
        blob: &[u8],
    ) -> Result<(), DatabaseError> {
        self.conn
            .prepare_cached(&format!(
                "INSERT OR REPLACE INTO {table}(image_id, rows, cols, data) VALUES(?, ?, ?, ?)"
            ))
            .and_then(|mut s| s.execute(params![image_id.0, rows as i64, cols as i64, blob]))
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    fn read_blob_row(
        &self,
        table: &str,
        image_id: ImageId,
    ) -> Result<Option<(i64, i64, Vec<u8>)>, DatabaseError> {
        let row = self
            .conn
            .prepare_cached(&format!(
                "SELECT rows, cols, data FROM {table} WHERE image_id = ?"
            ))
            .and_then(|mut s| {
                s.query_row([image_id.0], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, i64>(1)?,
                        r.get::<_, Option<Vec<u8>>>(2)?,
                    ))
                })
                .optional()
            })
            .map_err(|e| self.sql(e))?;
        Ok(row.map(|(rows, cols, data)| (rows, cols, data.unwrap_or_default())))
    }

    fn parse_geometry(&self, raw: TwoViewGeometryRow) -> Result<TwoViewGeometry, DatabaseError> {
        let (a, b) = image_ids_of_pair(raw.pair_id);
        decode_two_view_geometry(&raw)
            .map_err(|m| self.bad(format!("two-view geometry of pair ({a}, {b}): {m}")))
    }
}

/// One `two_view_geometries` row before decoding: the columns as SQLite stores them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TwoViewGeometryRow {
    /// COLMAP's pair id of the two images.
    pub pair_id: u64,
    /// Number of inlier matches.
    pub rows: i64,
    /// Columns of the inlier blob (2).
    pub cols: i64,
    /// Inlier matches, rows x 2 u32.
    pub data: Option<Vec<u8>>,
    /// `TwoViewConfig` code.
    pub config: i64,
    /// F, E, H: 9 f64 each, row-major (empty or NULL for zero).
    pub f: Option<Vec<u8>>,
    /// E (see `f`).
    pub e: Option<Vec<u8>>,
    /// H (see `f`).
    pub h: Option<Vec<u8>>,
    /// `cam2_from_cam1`: 4 f64 (w, x, y, z) and 3 f64.
    pub qvec: Option<Vec<u8>>,
    /// `cam2_from_cam1` translation (see `qvec`).
    pub tvec: Option<Vec<u8>>,
}

impl TwoViewGeometryRow {
    fn from_row(r: &rusqlite::Row) -> rusqlite::Result<Self> {
        Ok(Self {
            pair_id: r.get::<_, i64>(0)? as u64,
            rows: r.get(1)?,
            cols: r.get(2)?,
            data: r.get(3)?,
            config: r.get(4)?,
            f: r.get(5)?,
            e: r.get(6)?,
            h: r.get(7)?,
            qvec: r.get(8)?,
            tvec: r.get(9)?,
        })
    }
}

/// `rows * cols * item` bytes, or an error naming the shape when it is negative or overflows.
fn blob_len(rows: i64, cols: i64, item: usize) -> Result<usize, String> {
    let (Ok(r), Ok(c)) = (usize::try_from(rows), usize::try_from(cols)) else {
        return Err(format!("negative size {rows} x {cols}"));
    };
    r.checked_mul(c)
        .and_then(|n| n.checked_mul(item))
        .ok_or_else(|| format!("size {rows} x {cols} overflows"))
}

/// Decodes a `keypoints` row (rows x 2, 4 or 6 f32). 2-column rows (x, y) get an identity
/// shape; 4-column rows (x, y, scale, orientation) are converted as COLMAP does. The error is a
/// message without the database name.
pub fn decode_keypoints(rows: i64, cols: i64, blob: &[u8]) -> Result<Vec<Keypoint>, String> {
    let len = blob_len(rows, cols, 4)?;
    if ![2, 4, 6].contains(&cols) || blob.len() != len {
        return Err(format!(
            "{rows} x {cols} does not fit a {}-byte f32 blob (2, 4 or 6 columns)",
            blob.len()
        ));
    }
    let v: Vec<f32> = blob
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(v.chunks_exact(cols as usize)
        .map(|r| match r.len() {
            2 => Keypoint {
                x: r[0],
                y: r[1],
                a11: 1.0,
                a12: 0.0,
                a21: 0.0,
                a22: 1.0,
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
                a11: r[2],
                a12: r[3],
                a21: r[4],
                a22: r[5],
            },
        })
        .collect())
}

/// Decodes a `descriptors` row (rows x 128 u8). The error is a message without the database
/// name.
pub fn decode_descriptors(rows: i64, cols: i64, blob: &[u8]) -> Result<Vec<Descriptor>, String> {
    let len = blob_len(rows, cols, 1)?;
    if cols != 128 || blob.len() != len {
        return Err(format!(
            "{rows} x {cols} does not fit a {}-byte blob of 128-byte rows",
            blob.len()
        ));
    }
    Ok(blob
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            d
        })
        .collect())
}

/// Decodes a `matches` blob or the inliers of a `two_view_geometries` row (rows x 2 u32; an
/// empty row may have any column count). The error is a message without the database name.
pub fn decode_matches(rows: i64, cols: i64, blob: &[u8]) -> Result<Vec<FeatureMatch>, String> {
    let len = blob_len(rows, 2, 4);
    if len.is_err() || (rows > 0 && cols != 2) || len != Ok(blob.len()) {
        return Err(format!(
            "{rows} x {cols} does not fit a {}-byte blob of u32 pairs",
            blob.len()
        ));
    }
    Ok(blob
        .chunks_exact(8)
        .map(|c| FeatureMatch {
            idx1: u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            idx2: u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
        })
        .collect())
}

/// Decodes a `two_view_geometries` row (seen from the pair's smaller image id). A missing or
/// zero quaternion gives no relative pose, as COLMAP 3.8 stores for uncalibrated pairs. The
/// error is a message without the database name.
pub fn decode_two_view_geometry(raw: &TwoViewGeometryRow) -> Result<TwoViewGeometry, String> {
    let config = TwoViewConfig::from_code(raw.config)
        .ok_or_else(|| format!("unknown config {}", raw.config))?;
    let inlier_matches = decode_matches(raw.rows, raw.cols, raw.data.as_deref().unwrap_or(&[]))?;
    // COLMAP stores zeros for a matrix it did not estimate: an empty blob or nine +0.0 give
    // None (and are written back as nine +0.0).
    let matrix = |blob: &Option<Vec<u8>>, what: &str| -> Result<Option<Matrix3<f64>>, String> {
        let blob = blob.as_deref().unwrap_or(&[]);
        if blob.is_empty() {
            return Ok(None);
        }
        let v = blob_f64(blob)
            .filter(|v| v.len() == 9)
            .ok_or_else(|| format!("{what} is not 9 f64s"))?;
        if v.iter().all(|x| x.to_bits() == 0) {
            return Ok(None);
        }
        Ok(Some(Matrix3::from_row_slice(&v)))
    };
    let q = blob_f64(raw.qvec.as_deref().unwrap_or(&[])).unwrap_or_default();
    let t = blob_f64(raw.tvec.as_deref().unwrap_or(&[])).unwrap_or_default();
    let cam2_from_cam1 = if q.len() == 4 && t.len() == 3 {
        quaternion_from_wxyz(q[0], q[1], q[2], q[3])
            .map(|r| Rigid3::new(r, Vector3::new(t[0], t[1], t[2])))
    } else {
        None
    };
    Ok(TwoViewGeometry {
        config,
        inlier_matches,
        fundamental: matrix(&raw.f, "F")?,
        essential: matrix(&raw.e, "E")?,
        homography: matrix(&raw.h, "H")?,
        cam2_from_cam1,
        tri_angle: None,
    })
}

/// Decodes a camera `params` blob (f64s) for a model id; checks the id and the count. The
/// error is a message without the database name.
pub fn decode_camera_params(model: i64, blob: &[u8]) -> Result<(CameraModelId, Vec<f64>), String> {
    let model_id = CameraModelId::from_id(i32::try_from(model).unwrap_or(-1))
        .ok_or_else(|| format!("unknown model id {model}"))?;
    let params = blob_f64(blob).ok_or("params blob is not f64s")?;
    if params.len() != model_id.num_params() {
        return Err(format!(
            "{} needs {} params, blob has {}",
            model_id.name(),
            model_id.num_params(),
            params.len()
        ));
    }
    Ok((model_id, params))
}

fn sqlite(path: &Path, source: rusqlite::Error) -> DatabaseError {
    DatabaseError::Sqlite {
        path: path.display().to_string(),
        source,
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> DatabaseError {
    DatabaseError::Invalid {
        path: path.display().to_string(),
        message: message.into(),
    }
}

fn to_u32(v: i64) -> Option<u32> {
    u32::try_from(v).ok()
}

fn f64_blob(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn blob_f64(blob: &[u8]) -> Option<Vec<f64>> {
    if !blob.len().is_multiple_of(8) {
        return None;
    }
    Some(
        blob.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
    )
}

fn matrix_blob(m: &Matrix3<f64>) -> Vec<u8> {
    // Row-major, as COLMAP stores (it transposes its column-major Eigen matrices).
    let mut out = Vec::with_capacity(72);
    for r in 0..3 {
        for c in 0..3 {
            out.extend_from_slice(&m[(r, c)].to_le_bytes());
        }
    }
    out
}

fn matches_blob(matches: &[FeatureMatch]) -> Vec<u8> {
    let mut out = Vec::with_capacity(matches.len() * 8);
    for m in matches {
        out.extend_from_slice(&m.idx1.to_le_bytes());
        out.extend_from_slice(&m.idx2.to_le_bytes());
    }
    out
}

/// Percent-escapes a path for an SQLite URI.
fn uri_escape(path: &Path) -> String {
    let s = path.to_string_lossy();
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        match b {
            b'?' | b'#' | b'%' | b' ' | 128..=255 => out.push_str(&format!("%{b:02X}")),
            _ => out.push(b as char),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_ids_follow_colmap() {
        assert_eq!(pair_id(ImageId(1), ImageId(2)), 2147483649);
        assert_eq!(pair_id(ImageId(2), ImageId(1)), 2147483649);
        for (a, b) in [(1u32, 2u32), (7, 3), (100000, 2147483646)] {
            let (x, y) = image_ids_of_pair(pair_id(ImageId(a), ImageId(b)));
            assert_eq!((x.0, y.0), (a.min(b), a.max(b)));
        }
    }
}
