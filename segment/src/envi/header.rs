//! ENVI header (`.hdr`) grammar: `key = value` lines, `{...}` lists that may span lines,
//! `;` comments. Keys are case-insensitive (stored lower-case).

use std::path::Path;

use crate::error::{Result, SegmentError};

/// ENVI `data type` codes that we read and write (complex types 6 and 9 are refused).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    /// Code 1: unsigned 8-bit.
    U8,
    /// Code 2: signed 16-bit.
    I16,
    /// Code 3: signed 32-bit.
    I32,
    /// Code 4: 32-bit float.
    F32,
    /// Code 5: 64-bit float.
    F64,
    /// Code 12: unsigned 16-bit.
    U16,
    /// Code 13: unsigned 32-bit.
    U32,
    /// Code 14: signed 64-bit.
    I64,
    /// Code 15: unsigned 64-bit.
    U64,
}

impl DataType {
    /// The type of an ENVI `data type` code; `None` for codes not read (complex, unknown).
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            1 => DataType::U8,
            2 => DataType::I16,
            3 => DataType::I32,
            4 => DataType::F32,
            5 => DataType::F64,
            12 => DataType::U16,
            13 => DataType::U32,
            14 => DataType::I64,
            15 => DataType::U64,
            _ => return None,
        })
    }
    /// The ENVI `data type` code.
    pub fn code(self) -> u32 {
        match self {
            DataType::U8 => 1,
            DataType::I16 => 2,
            DataType::I32 => 3,
            DataType::F32 => 4,
            DataType::F64 => 5,
            DataType::U16 => 12,
            DataType::U32 => 13,
            DataType::I64 => 14,
            DataType::U64 => 15,
        }
    }
    /// Bytes per value.
    pub fn size(self) -> usize {
        match self {
            DataType::U8 => 1,
            DataType::I16 | DataType::U16 => 2,
            DataType::I32 | DataType::U32 | DataType::F32 => 4,
            DataType::F64 | DataType::I64 | DataType::U64 => 8,
        }
    }
}

/// Sample layout of the data file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interleave {
    /// band, line, sample
    Bsq,
    /// line, band, sample
    Bil,
    /// line, sample, band
    Bip,
}

impl Interleave {
    /// The header's `interleave` value (`bsq`, `bil`, `bip`).
    pub fn name(self) -> &'static str {
        match self {
            Interleave::Bsq => "bsq",
            Interleave::Bil => "bil",
            Interleave::Bip => "bip",
        }
    }
}

/// `byte order = 0` is little-endian, `1` big-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// `byte order = 0`.
    Little,
    /// `byte order = 1`.
    Big,
}

/// A parsed ENVI header. `fields` keeps every key/value in file order (lists without braces),
/// so that keys we do not interpret survive a round trip.
#[derive(Debug, Clone, PartialEq)]
pub struct EnviHeader {
    /// Pixels per line.
    pub samples: usize,
    /// Number of lines.
    pub lines: usize,
    /// Number of bands.
    pub bands: usize,
    /// Bytes to skip at the start of the data file.
    pub header_offset: u64,
    /// Type of the stored values.
    pub data_type: DataType,
    /// Sample layout of the data file.
    pub interleave: Interleave,
    /// `None` when the header has no `byte order` key (readers assume little-endian).
    pub byte_order: Option<ByteOrder>,
    /// Centre wavelength of every band, in `wavelength_units`.
    pub wavelength: Option<Vec<f64>>,
    /// The header's `wavelength units` (e.g. `Nanometers`).
    pub wavelength_units: Option<String>,
    /// Full width at half maximum of every band, in `wavelength_units`.
    pub fwhm: Option<Vec<f64>>,
    /// Bad-band list: 1 = good, 0 = bad.
    pub bbl: Option<Vec<f64>>,
    /// `data ignore value`: the value that marks missing pixels.
    pub data_ignore_value: Option<f64>,
    /// 1-based band numbers, as written in the file.
    pub default_bands: Option<Vec<usize>>,
    /// The header's `description`.
    pub description: Option<String>,
    /// Every key (lower-case) and raw value, in file order.
    pub fields: Vec<(String, String)>,
}

impl EnviHeader {
    /// A minimal header for writing.
    pub fn new(samples: usize, lines: usize, bands: usize, data_type: DataType) -> Self {
        EnviHeader {
            samples,
            lines,
            bands,
            header_offset: 0,
            data_type,
            interleave: Interleave::Bsq,
            byte_order: Some(ByteOrder::Little),
            wavelength: None,
            wavelength_units: None,
            fwhm: None,
            bbl: None,
            data_ignore_value: None,
            default_bands: None,
            description: None,
            fields: Vec::new(),
        }
    }

    /// Number of values in the data file.
    pub fn value_count(&self) -> Option<usize> {
        self.samples
            .checked_mul(self.lines)
            .and_then(|v| v.checked_mul(self.bands))
    }

    /// Reads and parses a header file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| SegmentError::io(path, e))?;
        let text = String::from_utf8_lossy(&bytes);
        Self::parse(&text).map_err(|m| SegmentError::file(path, m))
    }

    /// Parses header text. The error is a message without the file name.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let fields = parse_fields(text)?;
        let get = |key: &str| {
            fields
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        };
        let req_usize = |key: &str| -> std::result::Result<usize, String> {
            let v = get(key).ok_or_else(|| format!("header has no `{key}`"))?;
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{key} = {v}` is not a non-negative integer"))
        };
        let samples = req_usize("samples")?;
        let lines = req_usize("lines")?;
        let bands = req_usize("bands")?;
        if samples == 0 || lines == 0 || bands == 0 {
            return Err(format!(
                "empty cube: samples {samples}, lines {lines}, bands {bands}"
            ));
        }
        let header_offset = match get("header offset") {
            Some(v) => v
                .trim()
                .parse::<u64>()
                .map_err(|_| format!("`header offset = {v}` is not an integer"))?,
            None => 0,
        };
        let code_text = get("data type").ok_or("header has no `data type`")?;
        let code: u32 = code_text
            .trim()
            .parse()
            .map_err(|_| format!("`data type = {code_text}` is not an integer"))?;
        let data_type = DataType::from_code(code).ok_or_else(|| {
            format!("unsupported data type {code} (supported: 1, 2, 3, 4, 5, 12, 13, 14, 15)")
        })?;
        let interleave = match get("interleave").map(|s| s.trim().to_ascii_lowercase()) {
            None => Interleave::Bsq,
            Some(s) if s == "bsq" => Interleave::Bsq,
            Some(s) if s == "bil" => Interleave::Bil,
            Some(s) if s == "bip" => Interleave::Bip,
            Some(s) => {
                return Err(format!(
                    "unknown interleave `{s}` (expected bsq, bil or bip)"
                ))
            }
        };
        let byte_order = match get("byte order").map(str::trim) {
            None => None,
            Some("0") => Some(ByteOrder::Little),
            Some("1") => Some(ByteOrder::Big),
            Some(s) => return Err(format!("`byte order = {s}` must be 0 or 1")),
        };
        let float_list = |key: &str| -> std::result::Result<Option<Vec<f64>>, String> {
            match get(key) {
                None => Ok(None),
                Some(v) => split_list(v)
                    .iter()
                    .map(|s| {
                        // NaN or infinite wavelengths would poison band selection downstream.
                        s.parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite())
                            .ok_or_else(|| format!("`{key}` has a non-numeric entry `{s}`"))
                    })
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map(Some),
            }
        };
        let wavelength = float_list("wavelength")?;
        let fwhm = float_list("fwhm")?;
        let bbl = float_list("bbl")?;
        for (key, list) in [("wavelength", &wavelength), ("fwhm", &fwhm), ("bbl", &bbl)] {
            if let Some(l) = list {
                if l.len() != bands {
                    return Err(format!("`{key}` has {} entries for {bands} bands", l.len()));
                }
            }
        }
        let data_ignore_value = match get("data ignore value") {
            None => None,
            Some(v) => Some(
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("`data ignore value = {v}` is not a number"))?,
            ),
        };
        let default_bands = match get("default bands") {
            None => None,
            Some(v) => {
                let mut out = Vec::new();
                for s in split_list(v) {
                    // Some writers store floats here ("70.0").
                    let b = s
                        .parse::<f64>()
                        .ok()
                        .filter(|b| b.fract() == 0.0)
                        .ok_or_else(|| format!("`default bands` has a bad entry `{s}`"))?;
                    // `b < 1.0` alone lets NaN through, and NaN as usize is band 0.
                    if !(b >= 1.0 && b <= bands as f64) {
                        return Err(format!("`default bands` entry {s} is outside 1..={bands}"));
                    }
                    out.push(b as usize);
                }
                Some(out)
            }
        };
        Ok(EnviHeader {
            samples,
            lines,
            bands,
            header_offset,
            data_type,
            interleave,
            byte_order,
            wavelength,
            wavelength_units: get("wavelength units").map(|s| s.trim().to_string()),
            fwhm,
            bbl,
            data_ignore_value,
            default_bands,
            description: get("description").map(|s| s.trim().to_string()),
            fields,
        })
    }

    /// Header text; interpreted keys are written from the struct, other keys from `fields`.
    pub fn to_text(&self) -> String {
        fn list(v: &[f64]) -> String {
            let items: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
            format!("{{{}}}", items.join(", "))
        }
        let mut s = String::from("ENVI\n");
        if let Some(d) = &self.description {
            s += &format!("description = {{{d}}}\n");
        }
        s += &format!(
            "samples = {}\nlines = {}\nbands = {}\nheader offset = {}\nfile type = ENVI Standard\n",
            self.samples, self.lines, self.bands, self.header_offset
        );
        s += &format!(
            "data type = {}\ninterleave = {}\nbyte order = {}\n",
            self.data_type.code(),
            self.interleave.name(),
            match self.byte_order {
                Some(ByteOrder::Big) => 1,
                _ => 0,
            }
        );
        if let Some(v) = self.data_ignore_value {
            s += &format!("data ignore value = {v}\n");
        }
        if let Some(d) = &self.default_bands {
            let items: Vec<String> = d.iter().map(|b| b.to_string()).collect();
            s += &format!("default bands = {{{}}}\n", items.join(", "));
        }
        if let Some(u) = &self.wavelength_units {
            s += &format!("wavelength units = {u}\n");
        }
        if let Some(w) = &self.wavelength {
            s += &format!("wavelength = {}\n", list(w));
        }
        if let Some(w) = &self.fwhm {
            s += &format!("fwhm = {}\n", list(w));
        }
        if let Some(w) = &self.bbl {
            s += &format!("bbl = {}\n", list(w));
        }
        const OWN: [&str; 16] = [
            "description",
            "samples",
            "lines",
            "bands",
            "header offset",
            "file type",
            "data type",
            "interleave",
            "byte order",
            "data ignore value",
            "default bands",
            "wavelength units",
            "wavelength",
            "fwhm",
            "bbl",
            "data file",
        ];
        for (k, v) in &self.fields {
            if OWN.contains(&k.as_str()) {
                continue;
            }
            if v.contains(',') || v.contains('\n') {
                s += &format!("{k} = {{{v}}}\n");
            } else {
                s += &format!("{k} = {v}\n");
            }
        }
        s
    }

    /// Band index (0-based) whose wavelength is nearest to `nm`.
    pub fn nearest_band(&self, nm: f64) -> Option<usize> {
        let w = self.wavelength.as_ref()?;
        let mut best: Option<(usize, f64)> = None;
        for (i, &x) in w.iter().enumerate() {
            let d = (x - nm).abs();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
        best.map(|(i, _)| i)
    }
}

/// Splits the header into (lower-case key, value) pairs; `{...}` values lose their braces.
fn parse_fields(text: &str) -> std::result::Result<Vec<(String, String)>, String> {
    let mut lines = text.lines();
    match lines.next() {
        Some(first) if first.trim_start_matches('\u{feff}').trim() == "ENVI" => {}
        _ => return Err("not an ENVI header (first line is not `ENVI`)".into()),
    }
    let mut fields = Vec::new();
    let mut pending: Option<(String, String)> = None;
    for (no, raw) in lines.enumerate() {
        if let Some((key, mut acc)) = pending.take() {
            if let Some(end) = raw.find('}') {
                acc.push('\n');
                acc.push_str(&raw[..end]);
                fields.push((key, acc.trim().to_string()));
            } else {
                acc.push('\n');
                acc.push_str(raw);
                pending = Some((key, acc));
            }
            continue;
        }
        let line = raw.trim();
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        let Some(eq) = line.find('=') else {
            return Err(format!(
                "line {}: expected `key = value`, got `{line}`",
                no + 2
            ));
        };
        let key = line[..eq].trim().to_ascii_lowercase();
        let value = line[eq + 1..].trim();
        if let Some(rest) = value.strip_prefix('{') {
            if let Some(end) = rest.find('}') {
                fields.push((key, rest[..end].trim().to_string()));
            } else {
                pending = Some((key, rest.to_string()));
            }
        } else {
            fields.push((key, value.to_string()));
        }
    }
    if let Some((key, _)) = pending {
        return Err(format!("`{key}` opens `{{` that is never closed"));
    }
    Ok(fields)
}

/// Items of a brace list, split at commas and whitespace-trimmed; empty items dropped.
fn split_list(v: &str) -> Vec<String> {
    v.split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lists_comments_and_case() {
        let text = "ENVI\n; comment\nSamples = 3\nlines = 2\nbands = 2\nData Type = 12\n\
                    interleave = BIL\nwavelength = {\n 400.5,\n 500 }\nbbl = {1, 0}\n";
        let h = EnviHeader::parse(text).unwrap();
        assert_eq!((h.samples, h.lines, h.bands), (3, 2, 2));
        assert_eq!(h.data_type, DataType::U16);
        assert_eq!(h.interleave, Interleave::Bil);
        assert_eq!(h.byte_order, None);
        assert_eq!(h.wavelength, Some(vec![400.5, 500.0]));
        assert_eq!(h.bbl, Some(vec![1.0, 0.0]));
        let back = EnviHeader::parse(&h.to_text()).unwrap();
        assert_eq!(back.wavelength, h.wavelength);
        assert_eq!(back.interleave, h.interleave);
    }

    #[test]
    fn rejects_bad_headers() {
        assert!(
            EnviHeader::parse("ENVI\nsamples = 3\nlines = 2\nbands = 2\ndata type = 6\n")
                .unwrap_err()
                .contains("unsupported data type 6")
        );
        assert!(
            EnviHeader::parse("ENVI\nlines = 2\nbands = 2\ndata type = 4\n")
                .unwrap_err()
                .contains("samples")
        );
        assert!(EnviHeader::parse("nope\n").is_err());
        assert!(EnviHeader::parse(
            "ENVI\nsamples = 1\nlines = 1\nbands = 2\ndata type = 4\nwavelength = {1,\n"
        )
        .unwrap_err()
        .contains("never closed"));
        assert!(EnviHeader::parse(
            "ENVI\nsamples = 1\nlines = 1\nbands = 2\ndata type = 4\nwavelength = {1}\n"
        )
        .unwrap_err()
        .contains("1 entries for 2 bands"));
    }
}
