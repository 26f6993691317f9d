//! Dense point clouds and their PLY I/O (binary little-endian written; binary little-endian
//! and ASCII read, including OpenMVS's `view_indices` / `view_weights` lists).

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::MvsError;

/// A point cloud with optional per-point normals, colours and visibility (view indices).
/// Optional attributes are either empty or as long as `positions`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    pub views: Vec<Vec<u32>>,
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Writes a binary little-endian PLY via a temporary file renamed into place.
pub fn write_ply(path: &Path, cloud: &PointCloud) -> Result<(), MvsError> {
    let n = cloud.len();
    let ok = |len: usize| len == 0 || len == n;
    if !ok(cloud.normals.len()) || !ok(cloud.colors.len()) || !ok(cloud.views.len()) {
        return Err(MvsError::bad_file(
            path,
            "point attributes differ in length from the positions",
        ));
    }
    let tmp = tmp_path(path);
    let result = (|| -> std::io::Result<()> {
        let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
        let mut header = format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        );
        if !cloud.normals.is_empty() {
            header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
        }
        if !cloud.colors.is_empty() {
            header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
        }
        if !cloud.views.is_empty() {
            header.push_str("property list uchar uint view_indices\n");
        }
        header.push_str("end_header\n");
        w.write_all(header.as_bytes())?;
        for i in 0..n {
            for v in cloud.positions[i] {
                w.write_all(&v.to_le_bytes())?;
            }
            if let Some(nrm) = cloud.normals.get(i) {
                for v in nrm {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
            if let Some(c) = cloud.colors.get(i) {
                w.write_all(c)?;
            }
            if let Some(vs) = cloud.views.get(i) {
                let count = vs.len().min(255);
                w.write_all(&[count as u8])?;
                for v in &vs[..count] {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
        }
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(MvsError::io(path, e));
    }
    Ok(())
}

pub(crate) fn tmp_path(path: &Path) -> std::path::PathBuf {
    let mut name = path
        .file_name()
        .map(|s| s.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read_le(self, b: &[u8]) -> f64 {
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Self::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Self::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Self::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Self::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Self::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    /// `Some(count type)` for list properties.
    list: Option<Scalar>,
    scalar: Scalar,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads the vertex element of a PLY file: positions always, normals, colours and view lists
/// when present.
pub fn read_ply(path: &Path) -> Result<PointCloud, MvsError> {
    let bytes = std::fs::read(path).map_err(|e| MvsError::io(path, e))?;
    let bad = |m: &str| MvsError::bad_file(path, m.to_string());
    let end = find_subslice(&bytes, b"end_header")
        .ok_or_else(|| bad("not a PLY file (no end_header)"))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text"))?;
    let mut body_start = end + b"end_header".len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("not a PLY file (no 'ply' magic)"));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, _] => format = Some(f.to_string()),
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| bad("bad element count"))?,
                properties: Vec::new(),
            }),
            ["property", "list", ct, it, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before element"))?;
                e.properties.push(Property {
                    name: name.to_string(),
                    list: Some(Scalar::parse(ct).ok_or_else(|| bad("unknown list count type"))?),
                    scalar: Scalar::parse(it).ok_or_else(|| bad("unknown list item type"))?,
                });
            }
            ["property", ty, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before element"))?;
                e.properties.push(Property {
                    name: name.to_string(),
                    list: None,
                    scalar: Scalar::parse(ty).ok_or_else(|| bad("unknown property type"))?,
                });
            }
            _ => {}
        }
    }
    let format = format.ok_or_else(|| bad("missing format line"))?;
    let vertex_index = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| bad("no vertex element"))?;
    let vertex = &elements[vertex_index];
    let find = |n: &str| {
        vertex
            .properties
            .iter()
            .position(|p| p.name == n && p.list.is_none())
    };
    let (xi, yi, zi) = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err(bad("vertex element lacks x, y, z")),
    };
    let normal_idx = match (find("nx"), find("ny"), find("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let color_idx = match (find("red"), find("green"), find("blue")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let views_idx = vertex
        .properties
        .iter()
        .position(|p| p.name == "view_indices" && p.list.is_some());

    let mut cloud = PointCloud::default();
    let n = vertex.count;
    let mut values = vec![0.0f64; vertex.properties.len()];
    let mut list_values: Vec<u32> = Vec::new();
    let push = |values: &[f64], list_values: &[u32], cloud: &mut PointCloud| {
        cloud
            .positions
            .push([values[xi] as f32, values[yi] as f32, values[zi] as f32]);
        if let Some([a, b, c]) = normal_idx {
            cloud
                .normals
                .push([values[a] as f32, values[b] as f32, values[c] as f32]);
        }
        if let Some([a, b, c]) = color_idx {
            cloud
                .colors
                .push([values[a] as u8, values[b] as u8, values[c] as u8]);
        }
        if views_idx.is_some() {
            cloud.views.push(list_values.to_vec());
        }
    };
    match format.as_str() {
        "binary_little_endian" => {
            let mut pos = body_start;
            // Elements before the vertex element must be skipped; only fixed-size ones can be.
            for e in &elements[..vertex_index] {
                if e.properties.iter().any(|p| p.list.is_some()) {
                    return Err(bad(
                        "list element before the vertex element is not supported",
                    ));
                }
                pos += e.count * e.properties.iter().map(|p| p.scalar.size()).sum::<usize>();
            }
            for _ in 0..n {
                list_values.clear();
                for (pi, p) in vertex.properties.iter().enumerate() {
                    if let Some(ct) = p.list {
                        let b = bytes
                            .get(pos..pos + ct.size())
                            .ok_or_else(|| bad("truncated"))?;
                        let count = ct.read_le(b) as usize;
                        pos += ct.size();
                        let sz = p.scalar.size();
                        let b = bytes
                            .get(pos..pos + count * sz)
                            .ok_or_else(|| bad("truncated"))?;
                        if Some(pi) == views_idx {
                            list_values.extend(b.chunks(sz).map(|c| p.scalar.read_le(c) as u32));
                        }
                        pos += count * sz;
                    } else {
                        let sz = p.scalar.size();
                        let b = bytes.get(pos..pos + sz).ok_or_else(|| bad("truncated"))?;
                        values[pi] = p.scalar.read_le(b);
                        pos += sz;
                    }
                }
                push(&values, &list_values, &mut cloud);
            }
        }
        "ascii" => {
            let body =
                std::str::from_utf8(&bytes[body_start..]).map_err(|_| bad("body is not text"))?;
            let mut lines = body.lines().filter(|l| !l.trim().is_empty());
            for e in &elements[..vertex_index] {
                for _ in 0..e.count {
                    lines.next();
                }
            }
            for _ in 0..n {
                let line = lines.next().ok_or_else(|| bad("truncated"))?;
                let mut tok = line.split_whitespace();
                list_values.clear();
                for (pi, p) in vertex.properties.iter().enumerate() {
                    let mut next = || -> Result<f64, MvsError> {
                        tok.next()
                            .and_then(|s| s.parse::<f64>().ok())
                            .ok_or_else(|| bad("bad vertex line"))
                    };
                    if p.list.is_some() {
                        let count = next()? as usize;
                        for _ in 0..count {
                            let v = next()?;
                            if Some(pi) == views_idx {
                                list_values.push(v as u32);
                            }
                        }
                    } else {
                        values[pi] = next()?;
                    }
                }
                push(&values, &list_values, &mut cloud);
            }
        }
        other => return Err(bad(&format!("unsupported PLY format {other}"))),
    }
    if cloud
        .positions
        .iter()
        .any(|p| p.iter().any(|v| !v.is_finite()))
    {
        return Err(bad("non-finite vertex position"));
    }
    Ok(cloud)
}

fn find_subslice(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_round_trip_keeps_every_attribute() {
        let cloud = PointCloud {
            positions: vec![[1.0, 2.0, 3.0], [-4.5, 0.25, 1e6]],
            normals: vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
            colors: vec![[1, 2, 3], [250, 128, 0]],
            views: vec![vec![0, 3, 7], vec![]],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ply");
        write_ply(&path, &cloud).unwrap();
        assert_eq!(read_ply(&path).unwrap(), cloud);
    }

    #[test]
    fn ascii_ply_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty list uchar int view_indices\nend_header\n1 2 3 2 5 6\n4 5 6 0\n",
        )
        .unwrap();
        let c = read_ply(&path).unwrap();
        assert_eq!(c.positions, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(c.views, vec![vec![5, 6], vec![]]);
    }

    #[test]
    fn truncated_ply_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.ply");
        std::fs::write(
            &path,
            b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0",
        )
        .unwrap();
        let err = read_ply(&path).unwrap_err().to_string();
        assert!(err.contains("t.ply") && err.contains("truncated"), "{err}");
    }
}
