//! COLMAP text models: `cameras.txt`, `images.txt`, `points3D.txt`, and for COLMAP 4.x models
//! `rigs.txt` and `frames.txt`. Written with the headers and number formatting of COLMAP 3.8
//! (17 significant digits, `%.17g`), entries sorted by id.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Point2, Point3, Vector3};
use sherd_geometry::pose::{quaternion_from_wxyz, quaternion_to_wxyz};
use sherd_geometry::{Camera, CameraModelId, Rigid3};

use super::format::format_g17;
use super::io::read_to_string;
use super::rig::{Frame, FrameId, Rig, RigId, RigSensor, SensorRef};
use super::{
    CameraId, CameraRecord, Image, ImageId, ModelError, Point2d, Point3d, Point3dId,
    Reconstruction, TrackElement,
};

/// Reads a COLMAP text model from a folder (3.x, or 4.x with `rigs.txt` and `frames.txt`).
pub fn read_text(dir: &Path) -> Result<Reconstruction, ModelError> {
    let cameras = read_to_string(&dir.join("cameras.txt"))?;
    let images = read_to_string(&dir.join("images.txt"))?;
    let points3d = read_to_string(&dir.join("points3D.txt"))?;
    let optional = |name: &str| {
        let path = dir.join(name);
        path.is_file().then(|| read_to_string(&path)).transpose()
    };
    let rigs = optional("rigs.txt")?;
    let frames = optional("frames.txt")?;
    parse_text(
        &TextModelFiles {
            cameras: &cameras,
            images: &images,
            points3d: &points3d,
            rigs: rigs.as_deref(),
            frames: frames.as_deref(),
        },
        dir,
    )
}

/// The contents of the files of a COLMAP text model.
#[derive(Debug, Clone, Copy)]
pub struct TextModelFiles<'a> {
    /// `cameras.txt`.
    pub cameras: &'a str,
    /// `images.txt`.
    pub images: &'a str,
    /// `points3D.txt`.
    pub points3d: &'a str,
    /// `rigs.txt` (COLMAP 4.x), if present.
    pub rigs: Option<&'a str>,
    /// `frames.txt` (COLMAP 4.x), if present.
    pub frames: Option<&'a str>,
}

/// Decodes a COLMAP text model held in memory; errors name the files as if they were in
/// `dir`.
pub fn parse_text(files: &TextModelFiles<'_>, dir: &Path) -> Result<Reconstruction, ModelError> {
    let mut rec = Reconstruction::new();
    for camera in parse_cameras(&dir.join("cameras.txt"), files.cameras)? {
        rec.cameras.insert(camera.id, camera);
    }
    for image in parse_images(&dir.join("images.txt"), files.images)? {
        rec.images.insert(image.id, image);
    }
    for (id, point) in parse_points(&dir.join("points3D.txt"), files.points3d)? {
        rec.points3d.insert(id, point);
    }
    if let Some(text) = files.rigs {
        for rig in parse_rigs(&dir.join("rigs.txt"), text)? {
            rec.rigs.insert(rig.id, rig);
        }
    }
    if let Some(text) = files.frames {
        for frame in parse_frames(&dir.join("frames.txt"), text)? {
            rec.frames.insert(frame.id, frame);
        }
    }
    super::rig::poses_from_frames(&mut rec);
    rec.check()
        .map_err(|message| ModelError::format(dir, message))?;
    Ok(rec)
}

/// Which COLMAP version's text conventions to follow. They differ only in the `POINTS2D` line
/// of `images.txt`: COLMAP 3.8 drops its trailing space, COLMAP 4.x keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextDialect {
    /// COLMAP 3.8: no trailing space on `POINTS2D` lines.
    Colmap38,
    /// COLMAP 4.x: a trailing space on `POINTS2D` lines.
    Colmap4,
}

/// Writes a COLMAP text model into a folder (created if needed), the files committed together, in
/// COLMAP 4.x conventions when the model has rigs and COLMAP 3.8 conventions otherwise.
/// `rigs.txt` and `frames.txt` are written only when the model has rigs.
pub fn write_text(rec: &Reconstruction, dir: &Path) -> Result<(), ModelError> {
    let dialect = if rec.rigs.is_empty() {
        TextDialect::Colmap38
    } else {
        TextDialect::Colmap4
    };
    write_text_dialect(rec, dir, dialect)
}

/// [`write_text`] with an explicit dialect.
pub fn write_text_dialect(
    rec: &Reconstruction,
    dir: &Path,
    dialect: TextDialect,
) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    // All files are committed together: none changes unless every one is complete.
    let mut batch = sherd_io::AtomicBatch::new();
    batch.add(&dir.join("cameras.txt"), cameras_text(rec).as_bytes())?;
    batch.add(
        &dir.join("images.txt"),
        images_text(rec, dialect).as_bytes(),
    )?;
    batch.add(&dir.join("points3D.txt"), points_text(rec).as_bytes())?;
    if !rec.rigs.is_empty() {
        batch.add(&dir.join("rigs.txt"), rigs_text(rec).as_bytes())?;
        batch.add(&dir.join("frames.txt"), frames_text(rec).as_bytes())?;
    }
    Ok(batch.commit()?)
}

/// Data lines of a COLMAP text file: (1-based line number, trimmed text), comments skipped.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// A cursor over the tokens of one line, with errors that name the file and line.
struct Tokens<'a> {
    path: &'a Path,
    line: usize,
    items: std::str::SplitAsciiWhitespace<'a>,
}

impl<'a> Tokens<'a> {
    fn new(path: &'a Path, line: usize, text: &'a str) -> Self {
        Self {
            path,
            line,
            items: text.split_ascii_whitespace(),
        }
    }

    fn err(&self, message: impl Into<String>) -> ModelError {
        ModelError::parse(self.path, self.line, message)
    }

    fn next_str(&mut self, what: &str) -> Result<&'a str, ModelError> {
        self.items
            .next()
            .ok_or_else(|| self.err(format!("missing {what}")))
    }

    fn next<T: std::str::FromStr>(&mut self, what: &str) -> Result<T, ModelError> {
        let s = self.next_str(what)?;
        s.parse()
            .map_err(|_| self.err(format!("invalid {what} '{s}'")))
    }

    fn rest(&mut self) -> Vec<&'a str> {
        self.items.by_ref().collect()
    }

    fn pose(&mut self) -> Result<Option<Rigid3>, ModelError> {
        let q: [f64; 4] = [
            self.next("QW")?,
            self.next("QX")?,
            self.next("QY")?,
            self.next("QZ")?,
        ];
        let t = Vector3::new(self.next("TX")?, self.next("TY")?, self.next("TZ")?);
        Ok(pose_from_parts(q, t))
    }
}

/// A pose from COLMAP's quaternion and translation; `None` when there is no valid rotation
/// (COLMAP 4.x writes images without a pose with a zero or NaN quaternion).
pub(crate) fn pose_from_parts(q: [f64; 4], t: Vector3<f64>) -> Option<Rigid3> {
    let rotation = quaternion_from_wxyz(q[0], q[1], q[2], q[3])?;
    if t.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(Rigid3::new(rotation, t))
}

/// Builds a camera of any COLMAP model, checking only the parameter count (models that
/// `sherd_geometry` cannot project still round-trip).
pub(crate) fn make_camera(
    model: CameraModelId,
    width: u32,
    height: u32,
    params: Vec<f64>,
) -> Result<Camera, String> {
    if params.len() != model.num_params() {
        return Err(format!(
            "camera model {} needs {} parameters, got {}",
            model.name(),
            model.num_params(),
            params.len()
        ));
    }
    // The size guard: every stage that reads this model allocates images of this size.
    if width > 0 && height > 0 {
        sherd_io::check_image_size(width.into(), height.into(), "camera").map_err(|e| e.message)?;
    }
    Ok(Camera {
        model,
        width,
        height,
        params,
    })
}

fn parse_cameras(path: &Path, text: &str) -> Result<Vec<CameraRecord>, ModelError> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text) {
        let mut t = Tokens::new(path, line, l);
        let id = CameraId(t.next("CAMERA_ID")?);
        let name = t.next_str("MODEL")?;
        let model = CameraModelId::from_name(name)
            .ok_or_else(|| t.err(format!("unknown camera model '{name}'")))?;
        let width = t.next("WIDTH")?;
        let height = t.next("HEIGHT")?;
        let mut params = Vec::new();
        for s in t.rest() {
            params.push(
                s.parse::<f64>()
                    .map_err(|_| t.err(format!("invalid camera parameter '{s}'")))?,
            );
        }
        let camera = make_camera(model, width, height, params).map_err(|m| t.err(m))?;
        out.push(CameraRecord { id, camera });
    }
    Ok(out)
}

fn parse_images(path: &Path, text: &str) -> Result<Vec<Image>, ModelError> {
    let mut out = Vec::new();
    // The points line follows its image line directly and may be empty, so it is not
    // filtered like the other data lines (COLMAP reads it with a plain getline).
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    while let Some((line, l)) = lines.next() {
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let mut t = Tokens::new(path, line, l);
        let id = ImageId(t.next("IMAGE_ID")?);
        let pose = t.pose()?;
        let camera_id = CameraId(t.next("CAMERA_ID")?);
        let name = t.rest().join(" ");
        if name.is_empty() {
            return Err(t.err("missing NAME"));
        }
        let (points_line, points_text) = lines.next().unwrap_or((line + 1, ""));
        let items: Vec<&str> = points_text.split_ascii_whitespace().collect();
        if !items.len().is_multiple_of(3) {
            return Err(ModelError::parse(
                path,
                points_line,
                format!(
                    "POINTS2D has {} values, not a multiple of 3 (X, Y, POINT3D_ID)",
                    items.len()
                ),
            ));
        }
        let mut points2d = Vec::with_capacity(items.len() / 3);
        let bad = |what: &str, s: &str| {
            ModelError::parse(path, points_line, format!("invalid {what} '{s}'"))
        };
        for chunk in items.chunks_exact(3) {
            let x: f64 = chunk[0].parse().map_err(|_| bad("X", chunk[0]))?;
            let y: f64 = chunk[1].parse().map_err(|_| bad("Y", chunk[1]))?;
            let id: i64 = chunk[2].parse().map_err(|_| bad("POINT3D_ID", chunk[2]))?;
            points2d.push(Point2d {
                xy: Point2::new(x, y),
                point3d_id: (id >= 0).then_some(Point3dId(id as u64)),
            });
        }
        out.push(Image {
            id,
            name,
            camera_id,
            cam_from_world: pose.unwrap_or_else(Rigid3::identity),
            registered: pose.is_some(),
            points2d,
        });
    }
    Ok(out)
}

fn parse_points(path: &Path, text: &str) -> Result<Vec<(Point3dId, Point3d)>, ModelError> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text) {
        let mut t = Tokens::new(path, line, l);
        let id = Point3dId(t.next("POINT3D_ID")?);
        let xyz = Point3::new(t.next("X")?, t.next("Y")?, t.next("Z")?);
        let color = [t.next("R")?, t.next("G")?, t.next("B")?];
        let error = t.next("ERROR")?;
        let items = t.rest();
        if !items.len().is_multiple_of(2) {
            return Err(t.err("TRACK has an odd number of values (IMAGE_ID, POINT2D_IDX)"));
        }
        let mut track = Vec::with_capacity(items.len() / 2);
        for pair in items.chunks_exact(2) {
            let image_id = pair[0]
                .parse()
                .map_err(|_| t.err(format!("invalid IMAGE_ID '{}'", pair[0])))?;
            let point2d_idx = pair[1]
                .parse()
                .map_err(|_| t.err(format!("invalid POINT2D_IDX '{}'", pair[1])))?;
            track.push(TrackElement {
                image_id: ImageId(image_id),
                point2d_idx,
            });
        }
        out.push((
            id,
            Point3d {
                xyz,
                color,
                error,
                track,
            },
        ));
    }
    Ok(out)
}

fn parse_sensor(t: &mut Tokens) -> Result<SensorRef, ModelError> {
    let kind = t.next_str("SENSOR_TYPE")?.to_string();
    let id = t.next("SENSOR_ID")?;
    Ok(SensorRef { kind, id })
}

fn parse_rigs(path: &Path, text: &str) -> Result<Vec<Rig>, ModelError> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text) {
        let mut t = Tokens::new(path, line, l);
        let id = RigId(t.next("RIG_ID")?);
        let num_sensors: usize = t.next("NUM_SENSORS")?;
        if num_sensors == 0 {
            return Err(t.err("a rig needs at least its reference sensor"));
        }
        let ref_sensor = parse_sensor(&mut t)?;
        // The count comes from the file: cap the preallocation (each sensor takes tokens that
        // the loop below checks exist).
        let mut sensors = Vec::with_capacity((num_sensors - 1).min(1024));
        for _ in 1..num_sensors {
            let sensor = parse_sensor(&mut t)?;
            let has_pose: u8 = t.next("HAS_POSE")?;
            let sensor_from_rig = if has_pose != 0 {
                Some(
                    t.pose()?
                        .ok_or_else(|| t.err("invalid sensor_from_rig pose"))?,
                )
            } else {
                None
            };
            sensors.push(RigSensor {
                sensor,
                sensor_from_rig,
            });
        }
        out.push(Rig {
            id,
            ref_sensor,
            sensors,
        });
    }
    Ok(out)
}

fn parse_frames(path: &Path, text: &str) -> Result<Vec<Frame>, ModelError> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text) {
        let mut t = Tokens::new(path, line, l);
        let id = FrameId(t.next("FRAME_ID")?);
        let rig_id = RigId(t.next("RIG_ID")?);
        let rig_from_world = t
            .pose()?
            .ok_or_else(|| t.err("invalid rig_from_world pose"))?;
        let num: usize = t.next("NUM_DATA_IDS")?;
        let mut data_ids = Vec::with_capacity(num.min(1024));
        for _ in 0..num {
            let sensor = parse_sensor(&mut t)?;
            data_ids.push((sensor, t.next("DATA_ID")?));
        }
        out.push(Frame {
            id,
            rig_id,
            rig_from_world,
            data_ids,
        });
    }
    Ok(out)
}

fn push_pose(line: &mut String, pose: &Rigid3) {
    for v in quaternion_to_wxyz(&pose.rotation)
        .iter()
        .chain(pose.translation.iter())
    {
        line.push_str(&format_g17(*v));
        line.push(' ');
    }
}

fn cameras_text(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Camera list with one line of data per camera:\n");
    s.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let _ = writeln!(s, "# Number of cameras: {}", rec.cameras.len());
    for c in rec.cameras.values() {
        let cam = &c.camera;
        let _ = write!(
            s,
            "{} {} {} {}",
            c.id,
            cam.model.name(),
            cam.width,
            cam.height
        );
        for p in &cam.params {
            s.push(' ');
            s.push_str(&format_g17(*p));
        }
        s.push('\n');
    }
    s
}

fn images_text(rec: &Reconstruction, dialect: TextDialect) -> String {
    let mut s = String::new();
    s.push_str("# Image list with two lines of data per image:\n");
    s.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    s.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    let _ = writeln!(
        s,
        "# Number of images: {}, mean observations per image: {}",
        rec.num_registered_images(),
        format_g17(rec.mean_observations_per_registered_image())
    );
    let mut line = String::new();
    for image in rec.registered_images() {
        line.clear();
        let _ = write!(line, "{} ", image.id);
        push_pose(&mut line, &image.cam_from_world);
        let _ = write!(line, "{} {}", image.camera_id, image.name);
        s.push_str(&line);
        s.push('\n');
        line.clear();
        for p in &image.points2d {
            line.push_str(&format_g17(p.xy.x));
            line.push(' ');
            line.push_str(&format_g17(p.xy.y));
            line.push(' ');
            match p.point3d_id {
                Some(id) => {
                    let _ = write!(line, "{id} ");
                }
                None => line.push_str("-1 "),
            }
        }
        match dialect {
            TextDialect::Colmap38 => s.push_str(line.trim_end_matches(' ')),
            TextDialect::Colmap4 => s.push_str(&line),
        }
        s.push('\n');
    }
    s
}

fn points_text(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# 3D point list with one line of data per point:\n");
    s.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    let _ = writeln!(
        s,
        "# Number of points: {}, mean track length: {}",
        rec.points3d.len(),
        format_g17(rec.mean_track_length())
    );
    for (id, p) in &rec.points3d {
        let _ = write!(
            s,
            "{id} {} {} {} {} {} {} {}",
            format_g17(p.xyz.x),
            format_g17(p.xyz.y),
            format_g17(p.xyz.z),
            p.color[0],
            p.color[1],
            p.color[2],
            format_g17(p.error)
        );
        for e in &p.track {
            let _ = write!(s, " {} {}", e.image_id, e.point2d_idx);
        }
        s.push('\n');
    }
    s
}

fn rigs_text(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Rig calib list with one line of data per calib:\n");
    s.push_str("#   RIG_ID, NUM_SENSORS, REF_SENSOR_TYPE, REF_SENSOR_ID, SENSORS[] as (SENSOR_TYPE, SENSOR_ID, HAS_POSE, [QW, QX, QY, QZ, TX, TY, TZ])\n");
    let _ = writeln!(s, "# Number of rigs: {}", rec.rigs.len());
    let mut line = String::new();
    for rig in rec.rigs.values() {
        line.clear();
        let _ = write!(
            line,
            "{} {} {} {} ",
            rig.id,
            rig.sensors.len() + 1,
            rig.ref_sensor.kind,
            rig.ref_sensor.id
        );
        for sensor in &rig.sensors {
            let _ = write!(line, "{} {} ", sensor.sensor.kind, sensor.sensor.id);
            match &sensor.sensor_from_rig {
                Some(pose) => {
                    line.push_str("1 ");
                    push_pose(&mut line, pose);
                }
                None => line.push_str("0 "),
            }
        }
        s.push_str(line.trim_end_matches(' '));
        s.push('\n');
    }
    s
}

fn frames_text(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Frame list with one line of data per frame:\n");
    s.push_str("#   FRAME_ID, RIG_ID, RIG_FROM_WORLD[QW, QX, QY, QZ, TX, TY, TZ], NUM_DATA_IDS, DATA_IDS[] as (SENSOR_TYPE, SENSOR_ID, DATA_ID)\n");
    let _ = writeln!(s, "# Number of frames: {}", rec.frames.len());
    let mut line = String::new();
    for frame in rec.frames.values() {
        line.clear();
        let _ = write!(line, "{} {} ", frame.id, frame.rig_id);
        push_pose(&mut line, &frame.rig_from_world);
        let _ = write!(line, "{} ", frame.data_ids.len());
        for (sensor, data_id) in &frame.data_ids {
            let _ = write!(line, "{} {} {} ", sensor.kind, sensor.id, data_id);
        }
        s.push_str(line.trim_end_matches(' '));
        s.push('\n');
    }
    s
}
