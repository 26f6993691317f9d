//! PLY header: format line, elements and their properties, comments.

/// The scalar types PLY allows (both the old `uchar` and the sized `uint8` spellings).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ScalarType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarType {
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

    pub(crate) fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    pub(crate) fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PropKind {
    Scalar(ScalarType),
    List { count: ScalarType, item: ScalarType },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Property {
    pub name: String,
    pub kind: PropKind,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Element {
    pub name: String,
    pub count: usize,
    pub props: Vec<Property>,
}

impl Element {
    /// Smallest number of bytes one record can take in a binary body (lists count as empty);
    /// used to reject headers whose counts cannot fit in the file.
    pub(crate) fn min_record_bytes(&self) -> usize {
        self.props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(t) => t.size(),
                PropKind::List { count, .. } => count.size(),
            })
            .sum()
    }
}

/// Body encodings PLY defines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// `format ascii 1.0`: whitespace-separated text.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Header {
    pub format: PlyFormat,
    pub elements: Vec<Element>,
    pub comments: Vec<String>,
    /// Byte offset of the body (just after the `end_header` line).
    pub body_offset: usize,
}

/// Parses the header at the start of `data`. Errors are messages without the file name.
pub(crate) fn parse_header(data: &[u8]) -> Result<Header, String> {
    if !data.starts_with(b"ply") {
        return Err("not a PLY file (missing 'ply' magic)".into());
    }
    let mut pos = 0;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    let mut line_no = 0;
    loop {
        let rest = &data[pos..];
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            return Err("header is not terminated by 'end_header'".into());
        };
        line_no += 1;
        let raw = &rest[..nl];
        pos += nl + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| format!("header line {line_no} is not text"))?
            .trim_end_matches('\r');
        let mut words = line.split_ascii_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword {
            "ply" if line_no == 1 => {}
            "format" => {
                format = Some(match words.next() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyFormat::BinaryBigEndian,
                    other => return Err(format!("unknown PLY format {other:?}")),
                });
            }
            "comment" | "obj_info" => {
                comments.push(line[keyword.len()..].trim().to_string());
            }
            "element" => {
                let name = words
                    .next()
                    .ok_or_else(|| format!("header line {line_no}: element without a name"))?;
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| {
                        format!("header line {line_no}: element {name} has no valid count")
                    })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            "property" => {
                let element = elements
                    .last_mut()
                    .ok_or_else(|| format!("header line {line_no}: property before any element"))?;
                let bad = || format!("header line {line_no}: malformed property '{line}'");
                let first = words.next().ok_or_else(bad)?;
                let kind = if first == "list" {
                    let count = words.next().and_then(ScalarType::parse).ok_or_else(bad)?;
                    let item = words.next().and_then(ScalarType::parse).ok_or_else(bad)?;
                    if count.is_float() {
                        return Err(format!(
                            "header line {line_no}: list count type must be an integer"
                        ));
                    }
                    PropKind::List { count, item }
                } else {
                    PropKind::Scalar(ScalarType::parse(first).ok_or_else(bad)?)
                };
                let name = words.next().ok_or_else(bad)?;
                element.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            "end_header" => break,
            other => return Err(format!("header line {line_no}: unknown keyword '{other}'")),
        }
    }
    let format = format.ok_or("header has no 'format' line")?;
    Ok(Header {
        format,
        elements,
        comments,
        body_offset: pos,
    })
}
