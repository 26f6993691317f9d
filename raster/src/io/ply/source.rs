//! Value sources for PLY bodies: binary slices (either endianness) and ASCII tokens.
//!
//! The whole file is read into memory first and decoded from slices (no per-value I/O calls).
//! Measured (criterion, `cargo bench -p sherd-raster --bench io`, release, shared 2-core
//! machine under load): the 24 MB OpenMVS cloud (340,670 points with view lists) in ~0.10 s,
//! the 256k-face OpenMVS mesh in ~0.02 s. A fixed-record fast path was not needed for the
//! 0.2 s bar and was not tried.

use super::header::ScalarType;

pub(crate) trait Source {
    /// The next value as f64 (exact for every PLY integer type).
    fn value(&mut self, ty: ScalarType) -> Result<f64, String>;
    /// Skips one value of the given type.
    fn skip(&mut self, ty: ScalarType) -> Result<(), String>;
    /// The next value as a list length.
    fn count(&mut self, ty: ScalarType) -> Result<usize, String> {
        let v = self.value(ty)?;
        if v < 0.0 || v.fract() != 0.0 {
            return Err(format!("invalid list length {v}"));
        }
        Ok(v as usize)
    }
    /// Skips `n` values; binary sources do it in O(1).
    fn skip_n(&mut self, ty: ScalarType, n: usize) -> Result<(), String> {
        for _ in 0..n {
            self.skip(ty)?;
        }
        Ok(())
    }
}

pub(crate) struct BinarySource<'a> {
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
}

impl<'a> BinarySource<'a> {
    pub(crate) fn new(data: &'a [u8], big_endian: bool) -> Self {
        Self {
            data,
            pos: 0,
            big_endian,
        }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let end = self.pos + N;
        let bytes: [u8; N] = self
            .data
            .get(self.pos..end)
            .and_then(|s| s.try_into().ok())
            .ok_or_else(|| "unexpected end of file (truncated body)".to_string())?;
        self.pos = end;
        Ok(bytes)
    }
}

macro_rules! decode {
    ($self:ident, $t:ty) => {{
        let b = $self.take::<{ std::mem::size_of::<$t>() }>()?;
        if $self.big_endian {
            <$t>::from_be_bytes(b) as f64
        } else {
            <$t>::from_le_bytes(b) as f64
        }
    }};
}

impl Source for BinarySource<'_> {
    #[inline]
    fn value(&mut self, ty: ScalarType) -> Result<f64, String> {
        Ok(match ty {
            ScalarType::I8 => decode!(self, i8),
            ScalarType::U8 => decode!(self, u8),
            ScalarType::I16 => decode!(self, i16),
            ScalarType::U16 => decode!(self, u16),
            ScalarType::I32 => decode!(self, i32),
            ScalarType::U32 => decode!(self, u32),
            ScalarType::F32 => decode!(self, f32),
            ScalarType::F64 => decode!(self, f64),
        })
    }

    #[inline]
    fn skip(&mut self, ty: ScalarType) -> Result<(), String> {
        self.skip_n(ty, 1)
    }

    #[inline]
    fn skip_n(&mut self, ty: ScalarType, n: usize) -> Result<(), String> {
        let bytes = n
            .checked_mul(ty.size())
            .filter(|&b| b <= self.remaining())
            .ok_or_else(|| "unexpected end of file (truncated body)".to_string())?;
        self.pos += bytes;
        Ok(())
    }
}

pub(crate) struct AsciiSource<'a> {
    tokens: std::str::SplitAsciiWhitespace<'a>,
}

impl<'a> AsciiSource<'a> {
    pub(crate) fn new(text: &'a str) -> Self {
        Self {
            tokens: text.split_ascii_whitespace(),
        }
    }

    fn token(&mut self) -> Result<&'a str, String> {
        self.tokens
            .next()
            .ok_or_else(|| "unexpected end of file (truncated body)".to_string())
    }
}

impl Source for AsciiSource<'_> {
    fn value(&mut self, ty: ScalarType) -> Result<f64, String> {
        let tok = self.token()?;
        let v: f64 = tok
            .parse()
            .map_err(|_| format!("'{tok}' is not a number"))?;
        if !ty.is_float() && v.fract() != 0.0 {
            return Err(format!("'{tok}' is not an integer"));
        }
        Ok(v)
    }

    fn skip(&mut self, _ty: ScalarType) -> Result<(), String> {
        self.token().map(|_| ())
    }
}
