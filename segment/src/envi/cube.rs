//! Memory-mapped ENVI cubes: band, pixel and line access in any interleave and data type.

use std::path::{Path, PathBuf};

use super::header::{ByteOrder, DataType, EnviHeader, Interleave};
use crate::error::{Result, SegmentError};

/// Options for opening a cube.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// Overrides (or supplies) the header's byte order.
    pub byte_order: Option<ByteOrder>,
    /// The data file; by default found next to the header (same stem, no extension or
    /// `.raw`, `.img`, `.dat`, `.bsq`, `.bil`, `.bip`).
    pub data_path: Option<PathBuf>,
}

/// An opened cube. Values are decoded on access; the file stays memory-mapped.
pub struct EnviCube {
    /// The parsed header.
    pub header: EnviHeader,
    /// The `.hdr` file.
    pub header_path: PathBuf,
    /// The data file (memory-mapped).
    pub data_path: PathBuf,
    /// The byte order in use (the header's, the override, or little-endian when missing).
    pub byte_order: ByteOrder,
    /// Things the caller may want to tell the user (missing byte order, trailing bytes).
    pub warnings: Vec<String>,
    map: memmap2::Mmap,
}

impl EnviCube {
    /// Opens `header_path` and maps its data file. Checks the file is large enough.
    pub fn open(header_path: &Path, opts: &OpenOptions) -> Result<Self> {
        let header = EnviHeader::read(header_path)?;
        let data_path = match &opts.data_path {
            Some(p) => p.clone(),
            None => find_data_file(header_path, &header)?,
        };
        let mut warnings = Vec::new();
        let byte_order = match (opts.byte_order, header.byte_order) {
            (Some(b), _) => b,
            (None, Some(b)) => b,
            (None, None) => {
                warnings.push(format!(
                    "{}: no `byte order` in the header; assuming little-endian",
                    header_path.display()
                ));
                ByteOrder::Little
            }
        };
        let file = std::fs::File::open(&data_path).map_err(|e| SegmentError::io(&data_path, e))?;
        // SAFETY: the map is read-only; a file truncated by another process while mapped
        // would fault, which is the usual memmap caveat for read-only inputs.
        let map =
            unsafe { memmap2::Mmap::map(&file) }.map_err(|e| SegmentError::io(&data_path, e))?;
        let need = header
            .value_count()
            .and_then(|n| n.checked_mul(header.data_type.size()))
            .and_then(|n| n.checked_add(header.header_offset as usize))
            .ok_or_else(|| SegmentError::file(header_path, "cube size overflows"))?;
        if map.len() < need {
            return Err(SegmentError::file(
                &data_path,
                format!(
                    "truncated: {} bytes, but the header ({} samples x {} lines x {} bands of {} bytes + offset {}) needs {need}",
                    map.len(),
                    header.samples,
                    header.lines,
                    header.bands,
                    header.data_type.size(),
                    header.header_offset
                ),
            ));
        }
        if map.len() > need {
            warnings.push(format!(
                "{}: {} bytes after the cube data are ignored",
                data_path.display(),
                map.len() - need
            ));
        }
        Ok(EnviCube {
            header,
            header_path: header_path.to_path_buf(),
            data_path,
            byte_order,
            warnings,
            map,
        })
    }

    /// Pixels per line (the header's `samples`).
    pub fn samples(&self) -> usize {
        self.header.samples
    }
    /// Number of lines (the header's `lines`).
    pub fn lines(&self) -> usize {
        self.header.lines
    }
    /// Number of bands (the header's `bands`).
    pub fn bands(&self) -> usize {
        self.header.bands
    }

    /// Linear value index in the file for (line, sample, band).
    #[inline]
    fn index(&self, line: usize, sample: usize, band: usize) -> usize {
        let h = &self.header;
        match h.interleave {
            Interleave::Bsq => (band * h.lines + line) * h.samples + sample,
            Interleave::Bil => (line * h.bands + band) * h.samples + sample,
            Interleave::Bip => (line * h.samples + sample) * h.bands + band,
        }
    }

    #[inline]
    fn decode(&self, idx: usize) -> f64 {
        let dt = self.header.data_type;
        let s = dt.size();
        let off = self.header.header_offset as usize + idx * s;
        let b = &self.map[off..off + s];
        decode_value(b, dt, self.byte_order)
    }

    /// One value; panics never: indices out of range give `None`.
    pub fn value(&self, line: usize, sample: usize, band: usize) -> Option<f64> {
        if line >= self.lines() || sample >= self.samples() || band >= self.bands() {
            return None;
        }
        Some(self.decode(self.index(line, sample, band)))
    }

    /// One band as a lines x samples image, row-major.
    pub fn band(&self, band: usize) -> Option<Vec<f64>> {
        if band >= self.bands() {
            return None;
        }
        let mut out = Vec::with_capacity(self.lines() * self.samples());
        for l in 0..self.lines() {
            for s in 0..self.samples() {
                out.push(self.decode(self.index(l, s, band)));
            }
        }
        Some(out)
    }

    /// One spectrum.
    pub fn pixel(&self, line: usize, sample: usize) -> Option<Vec<f64>> {
        if line >= self.lines() || sample >= self.samples() {
            return None;
        }
        Some(
            (0..self.bands())
                .map(|b| self.decode(self.index(line, sample, b)))
                .collect(),
        )
    }

    /// One line as samples x bands, row-major.
    pub fn line(&self, line: usize) -> Option<Vec<f64>> {
        if line >= self.lines() {
            return None;
        }
        let mut out = vec![0.0; self.samples() * self.bands()];
        for b in 0..self.bands() {
            for s in 0..self.samples() {
                out[s * self.bands() + b] = self.decode(self.index(line, s, b));
            }
        }
        Some(out)
    }

    /// The whole cube as f32 in (line, sample, band) order, walking the file sequentially.
    pub fn to_bip_f32(&self) -> Vec<f32> {
        let (ls, ss, bs) = (self.lines(), self.samples(), self.bands());
        let mut out = vec![0.0f32; ls * ss * bs];
        let mut idx = 0usize;
        match self.header.interleave {
            Interleave::Bsq => {
                for b in 0..bs {
                    for l in 0..ls {
                        for s in 0..ss {
                            out[(l * ss + s) * bs + b] = self.decode(idx) as f32;
                            idx += 1;
                        }
                    }
                }
            }
            Interleave::Bil => {
                for l in 0..ls {
                    for b in 0..bs {
                        for s in 0..ss {
                            out[(l * ss + s) * bs + b] = self.decode(idx) as f32;
                            idx += 1;
                        }
                    }
                }
            }
            Interleave::Bip => {
                for v in out.iter_mut() {
                    *v = self.decode(idx) as f32;
                    idx += 1;
                }
            }
        }
        out
    }
}

#[inline]
fn decode_value(b: &[u8], dt: DataType, order: ByteOrder) -> f64 {
    macro_rules! get {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            match order {
                ByteOrder::Little => <$t>::from_le_bytes(a) as f64,
                ByteOrder::Big => <$t>::from_be_bytes(a) as f64,
            }
        }};
    }
    match dt {
        DataType::U8 => b[0] as f64,
        DataType::I16 => get!(i16, 2),
        DataType::U16 => get!(u16, 2),
        DataType::I32 => get!(i32, 4),
        DataType::U32 => get!(u32, 4),
        DataType::F32 => get!(f32, 4),
        DataType::F64 => get!(f64, 8),
        DataType::I64 => get!(i64, 8),
        DataType::U64 => get!(u64, 8),
    }
}

fn encode_value(v: f64, dt: DataType, order: ByteOrder, out: &mut Vec<u8>) {
    macro_rules! put {
        ($t:ty) => {{
            let x = v as $t;
            match order {
                ByteOrder::Little => out.extend_from_slice(&x.to_le_bytes()),
                ByteOrder::Big => out.extend_from_slice(&x.to_be_bytes()),
            }
        }};
    }
    match dt {
        DataType::U8 => out.push(v as u8),
        DataType::I16 => put!(i16),
        DataType::U16 => put!(u16),
        DataType::I32 => put!(i32),
        DataType::U32 => put!(u32),
        DataType::F32 => put!(f32),
        DataType::F64 => put!(f64),
        DataType::I64 => put!(i64),
        DataType::U64 => put!(u64),
    }
}

/// The data file next to a header: the `data file` key, else the header path without
/// `.hdr`, else with one of the usual extensions.
pub fn find_data_file(header_path: &Path, header: &EnviHeader) -> Result<PathBuf> {
    if let Some((_, v)) = header.fields.iter().find(|(k, _)| k == "data file") {
        let p = header_path.with_file_name(v.trim());
        if p.is_file() {
            return Ok(p);
        }
    }
    let stem = header_path.with_extension("");
    if stem.is_file() && stem != header_path {
        return Ok(stem);
    }
    for ext in [
        "raw", "img", "dat", "bsq", "bil", "bip", "RAW", "IMG", "DAT",
    ] {
        let p = header_path.with_extension(ext);
        if p.is_file() {
            return Ok(p);
        }
    }
    Err(SegmentError::file(
        header_path,
        "no data file next to the header (tried the stem and .raw/.img/.dat/.bsq/.bil/.bip)",
    ))
}

/// Writes a cube (values in line, sample, band order) with the header's data type,
/// interleave and byte order; both files go through a temporary name and a rename.
pub fn write_envi(
    header_path: &Path,
    data_path: &Path,
    header: &EnviHeader,
    bip: &[f64],
) -> Result<()> {
    let (ls, ss, bs) = (header.lines, header.samples, header.bands);
    if header.value_count() != Some(bip.len()) {
        return Err(SegmentError::InvalidInput(format!(
            "{}: {} values for a {ss} x {ls} x {bs} cube",
            data_path.display(),
            bip.len()
        )));
    }
    let order = header.byte_order.unwrap_or(ByteOrder::Little);
    let dt = header.data_type;
    let mut bytes = Vec::with_capacity(header.header_offset as usize + bip.len() * dt.size());
    bytes.resize(header.header_offset as usize, 0);
    let at = |l: usize, s: usize, b: usize| bip[(l * ss + s) * bs + b];
    match header.interleave {
        Interleave::Bsq => {
            for b in 0..bs {
                for l in 0..ls {
                    for s in 0..ss {
                        encode_value(at(l, s, b), dt, order, &mut bytes);
                    }
                }
            }
        }
        Interleave::Bil => {
            for l in 0..ls {
                for b in 0..bs {
                    for s in 0..ss {
                        encode_value(at(l, s, b), dt, order, &mut bytes);
                    }
                }
            }
        }
        Interleave::Bip => {
            for &v in bip {
                encode_value(v, dt, order, &mut bytes);
            }
        }
    }
    crate::io_util::write_atomic(data_path, &bytes)?;
    crate::io_util::write_atomic(header_path, header.to_text().as_bytes())
}
