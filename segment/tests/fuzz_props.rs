//! Property tests of the ENVI reader (header grammar and cube access), the in-`cargo test` half
//! of issue 21 (the `envi_header` fuzz target in `fuzz/` is the long-running half): a header
//! and cube we write read back the same, and mutations of them (truncation, byte flips, lying
//! sizes, huge numbers, NaN/Inf) give `Ok` or `Err`, never a panic, and never one allocation
//! beyond a bound proportional to the input.

use proptest::prelude::*;
use sherd_segment::envi::{
    write_envi, ByteOrder, DataType, EnviCube, EnviHeader, Interleave, OpenOptions,
};

/// Records the largest single allocation (see `bounded`).
#[global_allocator]
static ALLOC: sherd_io::fault::PeakAlloc = sherd_io::fault::PeakAlloc;

/// Runs `f` and fails if one allocation exceeded 1 MiB + 64 bytes per input byte (a cube of
/// u8 values decodes to 8-byte f64s).
fn bounded<T>(input_len: usize, f: impl FnOnce() -> T) -> T {
    let (out, peak) = sherd_io::fault::peak_allocation(f);
    let limit = (1 << 20) + 64 * input_len;
    assert!(
        peak <= limit,
        "an allocation of {peak} bytes for a {input_len}-byte input"
    );
    out
}

fn data_type() -> impl Strategy<Value = DataType> {
    proptest::sample::select(vec![
        DataType::U8,
        DataType::I16,
        DataType::I32,
        DataType::F32,
        DataType::F64,
        DataType::U16,
        DataType::U32,
        DataType::I64,
        DataType::U64,
    ])
}

fn interleave() -> impl Strategy<Value = Interleave> {
    proptest::sample::select(vec![Interleave::Bsq, Interleave::Bil, Interleave::Bip])
}

/// A small header with every interpreted key, and its cube values (0..=255, exact in every
/// data type).
fn cube() -> impl Strategy<Value = (EnviHeader, Vec<f64>)> {
    (
        1usize..5,
        1usize..5,
        1usize..6,
        data_type(),
        interleave(),
        any::<[bool; 2]>(),
    )
        .prop_flat_map(|(s, l, b, dt, il, flags)| {
            (
                proptest::collection::vec(300.0f64..1100.0, b),
                proptest::collection::vec(0u8..=255, s * l * b),
                proptest::collection::vec(1..=b, 0..4),
                0u64..16,
            )
                .prop_map(move |(wl, values, default_bands, offset)| {
                    let mut h = EnviHeader::new(s, l, b, dt);
                    h.interleave = il;
                    h.header_offset = offset;
                    h.byte_order = Some(if flags[0] {
                        ByteOrder::Big
                    } else {
                        ByteOrder::Little
                    });
                    h.wavelength = Some(wl);
                    h.fwhm = flags[1].then(|| vec![2.5; b]);
                    h.bbl = flags[1].then(|| vec![1.0; b]);
                    h.default_bands = (!default_bands.is_empty()).then_some(default_bands);
                    h.data_ignore_value = flags[1].then_some(0.0);
                    h.description = Some("property test".into());
                    h.fields.push(("sensor type".into(), "test".into()));
                    (h, values.into_iter().map(f64::from).collect())
                })
        })
}

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(f64),
    Flip(f64, u8),
    /// Replaces the k-th number of the header text.
    Number(usize, String),
    Insert(f64, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let number = proptest::sample::select(vec![
        "0",
        "-1",
        "1e300",
        "nan",
        "NaN",
        "inf",
        "-inf",
        "4294967295",
        "18446744073709551615",
        "99999999999999999999999",
        "1.5",
        "6",
        "9",
        "255",
    ])
    .prop_map(String::from);
    let insert = proptest::sample::select(vec![
        "{",
        "}",
        "\n",
        "=",
        ";",
        ",",
        "\u{feff}",
        "samples = 0\n",
        "bands = 4294967295\n",
        "default bands = {nan}\n",
        "wavelength = {inf, nan}\n",
    ])
    .prop_map(String::from);
    prop_oneof![
        (0.0f64..1.0).prop_map(Mutation::Truncate),
        (0.0f64..1.0, any::<u8>()).prop_map(|(a, b)| Mutation::Flip(a, b)),
        (0usize..32, number).prop_map(|(k, s)| Mutation::Number(k, s)),
        (0.0f64..1.0, insert).prop_map(|(a, s)| Mutation::Insert(a, s)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let pos = |f: f64, len: usize| ((f * len as f64) as usize).min(len - 1);
    match m {
        Mutation::Truncate(f) => bytes.truncate(pos(*f, bytes.len())),
        Mutation::Flip(f, b) => {
            let i = pos(*f, bytes.len());
            bytes[i] ^= b | 1;
        }
        Mutation::Number(k, s) => {
            let mut spans = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                if bytes[i].is_ascii_digit() {
                    let a = i;
                    while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                        i += 1;
                    }
                    spans.push((a, i));
                } else {
                    i += 1;
                }
            }
            if let Some(&(a, b)) = spans.get(k % spans.len().max(1)) {
                bytes.splice(a..b, s.bytes());
            }
        }
        Mutation::Insert(f, s) => {
            let i = pos(*f, bytes.len());
            bytes.splice(i..i, s.bytes());
        }
    }
}

/// Reads every value through each accessor; indices past the end must give `None`.
fn read_all(cube: &EnviCube) -> Vec<f32> {
    let (ls, ss, bs) = (cube.lines(), cube.samples(), cube.bands());
    assert!(cube.value(ls, 0, 0).is_none() && cube.band(bs).is_none());
    assert!(cube.pixel(0, ss).is_none() && cube.line(ls).is_none());
    for l in 0..ls {
        assert_eq!(cube.line(l).map(|v| v.len()), Some(ss * bs));
    }
    for b in 0..bs {
        assert_eq!(cube.band(b).map(|v| v.len()), Some(ls * ss));
    }
    cube.to_bip_f32()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn header_and_cube_round_trip((h, values) in cube()) {
        let back = EnviHeader::parse(&h.to_text()).unwrap();
        prop_assert_eq!(&back.wavelength, &h.wavelength);
        prop_assert_eq!(&back.default_bands, &h.default_bands);
        prop_assert_eq!((back.samples, back.lines, back.bands), (h.samples, h.lines, h.bands));
        prop_assert_eq!((back.data_type, back.interleave, back.byte_order), (h.data_type, h.interleave, h.byte_order));
        let dir = tempfile::tempdir().unwrap();
        let (hdr, raw) = (dir.path().join("c.hdr"), dir.path().join("c.raw"));
        write_envi(&hdr, &raw, &h, &values).unwrap();
        let cube = EnviCube::open(&hdr, &OpenOptions::default()).unwrap();
        let read: Vec<f64> = read_all(&cube).into_iter().map(f64::from).collect();
        prop_assert_eq!(read, values);
    }

    #[test]
    fn mutated_headers_and_data_never_panic(
        (h, values) in cube(),
        header_muts in proptest::collection::vec(mutation(), 0..4),
        data_cut in proptest::option::of(0.0f64..1.0),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let (hdr, raw) = (dir.path().join("c.hdr"), dir.path().join("c.raw"));
        write_envi(&hdr, &raw, &h, &values).unwrap();
        let mut text = std::fs::read(&hdr).unwrap();
        for m in &header_muts {
            apply(&mut text, m);
        }
        std::fs::write(&hdr, &text).unwrap();
        let mut data = std::fs::read(&raw).unwrap();
        if let Some(f) = data_cut {
            data.truncate((f * data.len() as f64) as usize);
            std::fs::write(&raw, &data).unwrap();
        }
        let parsed = bounded(text.len(), || EnviHeader::parse(&String::from_utf8_lossy(&text)));
        if let Ok(p) = &parsed {
            // Whatever parses has usable numbers.
            for list in [&p.wavelength, &p.fwhm, &p.bbl].into_iter().flatten() {
                prop_assert!(list.iter().all(|v| v.is_finite()) && list.len() == p.bands);
            }
            if let Some(d) = &p.default_bands {
                prop_assert!(d.iter().all(|&b| (1..=p.bands).contains(&b)));
            }
        }
        let opened = bounded(text.len() + data.len(), || EnviCube::open(&hdr, &OpenOptions::default()));
        match opened {
            Ok(cube) => {
                let v = bounded(text.len() + data.len(), || read_all(&cube));
                prop_assert_eq!(v.len(), cube.lines() * cube.samples() * cube.bands());
            }
            Err(e) => prop_assert!(e.to_string().contains("c.")),
        }
    }
}

/// Regressions found by the properties above, kept as plain cases.
#[test]
fn nan_default_band_is_refused() {
    // NaN passed `b < 1.0 || b > bands` and became band 0 (1-based), an underflow downstream.
    let base = "ENVI\nsamples = 2\nlines = 2\nbands = 3\ndata type = 1\n";
    for bad in ["nan", "NaN", "inf", "1.5", "0", "4"] {
        let err =
            EnviHeader::parse(&format!("{base}default bands = {{{bad}, 1, 2}}\n")).unwrap_err();
        assert!(err.contains("default bands"), "{bad}: {err}");
    }
    assert!(EnviHeader::parse(&format!("{base}default bands = {{3.0, 1, 2}}\n")).is_ok());
}

#[test]
fn non_finite_wavelength_is_refused() {
    let base = "ENVI\nsamples = 2\nlines = 2\nbands = 2\ndata type = 1\n";
    for bad in ["nan", "inf", "-inf"] {
        let err = EnviHeader::parse(&format!("{base}wavelength = {{400, {bad}}}\n")).unwrap_err();
        assert!(err.contains("wavelength"), "{bad}: {err}");
    }
}
