//! COLMAP binary models (`cameras.bin`, `images.bin`, `points3D.bin`), little endian:
//!
//! - cameras: u64 count; per camera u32 id, i32 model id, u64 width, u64 height, f64 params.
//! - images: u64 count; per image u32 id, f64 qw qx qy qz, f64 tx ty tz, u32 camera id,
//!   NUL-terminated name, u64 point count, per point f64 x, f64 y, u64 point3D id (-1 if none).
//! - points3D: u64 count; per point u64 id, f64 x y z, u8 r g b, f64 error, u64 track length,
//!   per element u32 image id, u32 point2D index.
//!
//! Reading then writing a file we wrote gives the same bytes (entries are sorted by id).

use std::path::Path;

use nalgebra::{Point2, Point3, Vector3};
use sherd_geometry::pose::quaternion_to_wxyz;
use sherd_geometry::{CameraModelId, Rigid3};

use super::text::{make_camera, pose_from_parts};
use super::{
    CameraId, CameraRecord, Image, ImageId, ModelError, Point2d, Point3d, Point3dId,
    Reconstruction, TrackElement,
};

/// Reads a COLMAP binary model from a folder.
pub fn read_binary(dir: &Path) -> Result<Reconstruction, ModelError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read(&path).map_err(|e| ModelError::io(&path, e))
    };
    let cameras = read("cameras.bin")?;
    let images = read("images.bin")?;
    let points3d = read("points3D.bin")?;
    parse_binary(
        &BinaryModelFiles {
            cameras: &cameras,
            images: &images,
            points3d: &points3d,
        },
        dir,
    )
}

/// The contents of the three files of a COLMAP binary model.
#[derive(Debug, Clone, Copy)]
pub struct BinaryModelFiles<'a> {
    /// `cameras.bin`.
    pub cameras: &'a [u8],
    /// `images.bin`.
    pub images: &'a [u8],
    /// `points3D.bin`.
    pub points3d: &'a [u8],
}

/// Decodes a COLMAP binary model held in memory; errors name the files as if they were in
/// `dir`.
pub fn parse_binary(
    files: &BinaryModelFiles<'_>,
    dir: &Path,
) -> Result<Reconstruction, ModelError> {
    let mut rec = Reconstruction::new();
    let path = dir.join("cameras.bin");
    let bytes = files.cameras;
    let mut r = Reader::new(&path, bytes);
    for _ in 0..r.count(24)? {
        let id = CameraId(r.u32()?);
        let model_id = r.i32()?;
        let model = CameraModelId::from_id(model_id)
            .ok_or_else(|| r.err(format!("unknown camera model id {model_id}")))?;
        let width = r.dimension()?;
        let height = r.dimension()?;
        let mut params = Vec::with_capacity(model.num_params());
        for _ in 0..model.num_params() {
            params.push(r.f64()?);
        }
        let camera = make_camera(model, width, height, params).map_err(|m| r.err(m))?;
        rec.cameras.insert(id, CameraRecord { id, camera });
    }
    r.finish()?;

    let path = dir.join("images.bin");
    let bytes = files.images;
    let mut r = Reader::new(&path, bytes);
    for _ in 0..r.count(73)? {
        let id = ImageId(r.u32()?);
        let q = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
        let t = Vector3::new(r.f64()?, r.f64()?, r.f64()?);
        let pose = pose_from_parts(q, t);
        let camera_id = CameraId(r.u32()?);
        let name = r.c_string()?;
        let n = r.count(24)?;
        let mut points2d = Vec::with_capacity(n);
        for _ in 0..n {
            let xy = Point2::new(r.f64()?, r.f64()?);
            let pid = r.u64()?;
            points2d.push(Point2d {
                xy,
                point3d_id: (pid != u64::MAX).then_some(Point3dId(pid)),
            });
        }
        rec.images.insert(
            id,
            Image {
                id,
                name,
                camera_id,
                cam_from_world: pose.unwrap_or_else(Rigid3::identity),
                registered: pose.is_some(),
                points2d,
            },
        );
    }
    r.finish()?;

    let path = dir.join("points3D.bin");
    let bytes = files.points3d;
    let mut r = Reader::new(&path, bytes);
    for _ in 0..r.count(43)? {
        let id = Point3dId(r.u64()?);
        let xyz = Point3::new(r.f64()?, r.f64()?, r.f64()?);
        let color = [r.u8()?, r.u8()?, r.u8()?];
        let error = r.f64()?;
        let n = r.count(8)?;
        let mut track = Vec::with_capacity(n);
        for _ in 0..n {
            track.push(TrackElement {
                image_id: ImageId(r.u32()?),
                point2d_idx: r.u32()?,
            });
        }
        rec.points3d.insert(
            id,
            Point3d {
                xyz,
                color,
                error,
                track,
            },
        );
    }
    r.finish()?;
    rec.check()
        .map_err(|message| ModelError::format(dir, message))?;
    Ok(rec)
}

/// Writes a COLMAP binary model into a folder (created if needed); the three files are
/// committed together (none changes unless all are complete). Only registered images are
/// written, as COLMAP does.
pub fn write_binary(rec: &Reconstruction, dir: &Path) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    let mut batch = sherd_io::AtomicBatch::new();

    let mut b = Vec::with_capacity(8 + rec.cameras.len() * 64);
    put_u64(&mut b, rec.cameras.len() as u64);
    for c in rec.cameras.values() {
        b.extend_from_slice(&c.id.0.to_le_bytes());
        b.extend_from_slice(&(c.camera.model as i32).to_le_bytes());
        put_u64(&mut b, u64::from(c.camera.width));
        put_u64(&mut b, u64::from(c.camera.height));
        for p in &c.camera.params {
            b.extend_from_slice(&p.to_le_bytes());
        }
    }
    batch.add(&dir.join("cameras.bin"), &b)?;

    let mut b = Vec::with_capacity(
        8 + rec
            .registered_images()
            .map(|i| 80 + i.name.len() + 24 * i.points2d.len())
            .sum::<usize>(),
    );
    put_u64(&mut b, rec.num_registered_images() as u64);
    for image in rec.registered_images() {
        if image.name.as_bytes().contains(&0) {
            return Err(ModelError::format(
                &dir.join("images.bin"),
                format!("image {} has a NUL byte in its name", image.id),
            ));
        }
        b.extend_from_slice(&image.id.0.to_le_bytes());
        for v in quaternion_to_wxyz(&image.cam_from_world.rotation)
            .iter()
            .chain(image.cam_from_world.translation.iter())
        {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&image.camera_id.0.to_le_bytes());
        b.extend_from_slice(image.name.as_bytes());
        b.push(0);
        put_u64(&mut b, image.points2d.len() as u64);
        for p in &image.points2d {
            b.extend_from_slice(&p.xy.x.to_le_bytes());
            b.extend_from_slice(&p.xy.y.to_le_bytes());
            put_u64(&mut b, p.point3d_id.map_or(u64::MAX, |id| id.0));
        }
    }
    batch.add(&dir.join("images.bin"), &b)?;

    let mut b = Vec::with_capacity(
        8 + rec
            .points3d
            .values()
            .map(|p| 43 + 8 * p.track.len())
            .sum::<usize>(),
    );
    put_u64(&mut b, rec.points3d.len() as u64);
    for (id, p) in &rec.points3d {
        put_u64(&mut b, id.0);
        for v in p.xyz.iter() {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&p.color);
        b.extend_from_slice(&p.error.to_le_bytes());
        put_u64(&mut b, p.track.len() as u64);
        for e in &p.track {
            b.extend_from_slice(&e.image_id.0.to_le_bytes());
            b.extend_from_slice(&e.point2d_idx.to_le_bytes());
        }
    }
    batch.add(&dir.join("points3D.bin"), &b)?;
    Ok(batch.commit()?)
}

fn put_u64(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}

/// A bounds-checked little-endian cursor; errors name the file and the byte offset.
struct Reader<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(path: &'a Path, bytes: &'a [u8]) -> Self {
        Self {
            path,
            bytes,
            pos: 0,
        }
    }

    fn err(&self, message: impl Into<String>) -> ModelError {
        ModelError::format(
            self.path,
            format!("at byte {}: {}", self.pos, message.into()),
        )
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], ModelError> {
        let end = self.pos + N;
        let slice = self
            .bytes
            .get(self.pos..end)
            .ok_or_else(|| self.err("file is truncated"))?;
        let mut out = [0u8; N];
        out.copy_from_slice(slice);
        self.pos = end;
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, ModelError> {
        Ok(self.take::<1>()?[0])
    }

    fn u32(&mut self) -> Result<u32, ModelError> {
        Ok(u32::from_le_bytes(self.take()?))
    }

    fn i32(&mut self) -> Result<i32, ModelError> {
        Ok(i32::from_le_bytes(self.take()?))
    }

    fn u64(&mut self) -> Result<u64, ModelError> {
        Ok(u64::from_le_bytes(self.take()?))
    }

    fn f64(&mut self) -> Result<f64, ModelError> {
        Ok(f64::from_le_bytes(self.take()?))
    }

    /// A count of records of at least `min_size` bytes each; rejects counts the remaining
    /// bytes cannot hold, so a corrupt count cannot trigger a huge allocation.
    fn count(&mut self, min_size: usize) -> Result<usize, ModelError> {
        let n = self.u64()?;
        let left = (self.bytes.len() - self.pos) as u64;
        if n.saturating_mul(min_size as u64) > left {
            return Err(self.err(format!(
                "count {n} needs at least {} bytes, only {left} left (corrupt or truncated)",
                n.saturating_mul(min_size as u64)
            )));
        }
        Ok(n as usize)
    }

    fn dimension(&mut self) -> Result<u32, ModelError> {
        let v = self.u64()?;
        u32::try_from(v).map_err(|_| self.err(format!("image dimension {v} is too large")))
    }

    fn c_string(&mut self) -> Result<String, ModelError> {
        let rest = &self.bytes[self.pos..];
        let len = rest
            .iter()
            .position(|&b| b == 0)
            .ok_or_else(|| self.err("image name is not NUL-terminated"))?;
        let name = std::str::from_utf8(&rest[..len])
            .map_err(|_| self.err("image name is not UTF-8"))?
            .to_string();
        self.pos += len + 1;
        Ok(name)
    }

    fn finish(&self) -> Result<(), ModelError> {
        if self.pos != self.bytes.len() {
            return Err(self.err(format!(
                "{} unexpected trailing bytes",
                self.bytes.len() - self.pos
            )));
        }
        Ok(())
    }
}
