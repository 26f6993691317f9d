//! ENVI write/read round trips over every data type, interleave and byte order, and clear
//! errors on bad input (lying headers, unknown types, truncated data, NaN, bad masks).
#![allow(clippy::needless_range_loop)]

use sherd_segment::envi::{
    write_envi, ByteOrder, DataType, EnviCube, EnviHeader, Interleave, OpenOptions,
};
use sherd_segment::hdbscan::{HdbscanParams, MstAlgorithm};
use sherd_segment::mask::{mask_from_array, Mask};
use sherd_segment::recipe::{cluster_cube, ClusterOptions, CubeData, Recipe};
use sherd_segment::SegmentError;

fn values(n: usize, dt: DataType) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let v = (i * 37 % 251) as f64;
            match dt {
                DataType::F32 | DataType::F64 => v * 0.5 - 60.0,
                DataType::I16 | DataType::I32 | DataType::I64 => v - 100.0,
                _ => v,
            }
        })
        .collect()
}

#[test]
fn every_type_interleave_and_byte_order_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    let (s, l, b) = (5, 3, 4);
    for dt in [
        DataType::U8,
        DataType::I16,
        DataType::I32,
        DataType::F32,
        DataType::F64,
        DataType::U16,
        DataType::U32,
        DataType::I64,
        DataType::U64,
    ] {
        for il in [Interleave::Bsq, Interleave::Bil, Interleave::Bip] {
            for bo in [ByteOrder::Little, ByteOrder::Big] {
                let mut h = EnviHeader::new(s, l, b, dt);
                h.interleave = il;
                h.byte_order = Some(bo);
                h.header_offset = 7;
                h.wavelength = Some(vec![400.0, 500.0, 600.0, 700.0]);
                let v = values(s * l * b, dt);
                let hdr = tmp.path().join("c.hdr");
                let dat = tmp.path().join("c.raw");
                write_envi(&hdr, &dat, &h, &v).unwrap();
                let c = EnviCube::open(&hdr, &OpenOptions::default()).unwrap();
                assert_eq!(c.header.interleave, il);
                for li in 0..l {
                    for si in 0..s {
                        for bi in 0..b {
                            assert_eq!(
                                c.value(li, si, bi).unwrap(),
                                v[(li * s + si) * b + bi],
                                "{dt:?} {il:?} {bo:?}"
                            );
                        }
                    }
                }
                assert_eq!(c.nearest_band_checked(550.1), Some(2));
            }
        }
    }
}

trait Nearest {
    fn nearest_band_checked(&self, nm: f64) -> Option<usize>;
}
impl Nearest for EnviCube {
    fn nearest_band_checked(&self, nm: f64) -> Option<usize> {
        self.header.nearest_band(nm)
    }
}

fn err_text<T>(r: Result<T, SegmentError>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_files_give_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let hdr = tmp.path().join("x.hdr");
    let dat = tmp.path().join("x.raw");
    let h = EnviHeader::new(4, 4, 3, DataType::U16);
    write_envi(&hdr, &dat, &h, &values(48, DataType::U16)).unwrap();
    // Header lies: more lines than the file holds.
    let text = std::fs::read_to_string(&hdr)
        .unwrap()
        .replace("lines = 4", "lines = 9");
    std::fs::write(&hdr, &text).unwrap();
    let e = err_text(EnviCube::open(&hdr, &OpenOptions::default()));
    assert!(e.contains("truncated") && e.contains("x.raw"), "{e}");
    // Unknown data type.
    std::fs::write(&hdr, text.replace("data type = 12", "data type = 6")).unwrap();
    let e = err_text(EnviCube::open(&hdr, &OpenOptions::default()));
    assert!(
        e.contains("unsupported data type 6") && e.contains("x.hdr"),
        "{e}"
    );
    // Missing data file.
    std::fs::remove_file(&dat).unwrap();
    std::fs::write(&hdr, text.replace("lines = 9", "lines = 4")).unwrap();
    let e = err_text(EnviCube::open(&hdr, &OpenOptions::default()));
    assert!(e.contains("no data file"), "{e}");
}

#[test]
fn bad_pixels_and_masks_give_clear_errors() {
    let (rows, cols, bands) = (20, 20, 6);
    let mut bip: Vec<f32> = (0..rows * cols * bands)
        .map(|i| (i % 13) as f32 + 1.0)
        .collect();
    let cube = |bip: &[f32]| -> Vec<f32> { bip.to_vec() };
    let data = cube(&bip);
    let c = CubeData {
        bip: &data,
        lines: rows,
        samples: cols,
        bands,
        bbl: None,
        ignore_value: None,
    };
    let opts = ClusterOptions::for_recipe(Recipe::Reference);
    // Wrong-size mask.
    let small = Mask::full(10, 20);
    let e = err_text(cluster_cube(&c, Some(&small), &opts));
    assert!(e.contains("mask is 10 x 20"), "{e}");
    assert!(mask_from_array(&[true; 5], rows, cols).is_err());
    // Empty mask, and a mask that erodes below 100 pixels (the reference's rule).
    let empty = Mask {
        rows,
        cols,
        data: vec![false; rows * cols],
    };
    let e = err_text(cluster_cube(&c, Some(&empty), &opts));
    assert!(e.contains("at least 100"), "{e}");
    // NaN / inf pixels are left out of the mask rather than poisoning the features.
    bip[0] = f32::NAN;
    bip[bands * 7 + 2] = f32::INFINITY;
    let data = cube(&bip);
    let c = CubeData {
        bip: &data,
        lines: rows,
        samples: cols,
        bands,
        bbl: None,
        ignore_value: None,
    };
    let out = cluster_cube(&c, None, &opts).unwrap();
    assert!(!out.mask.data[0] && !out.mask.data[7]);
    assert_eq!(out.n_masked, rows * cols - 2);
    // Non-finite points into HDBSCAN directly: an error, not a panic.
    let e = err_text(sherd_segment::hdbscan::hdbscan(
        &[0.0, f64::NAN, 1.0, 2.0],
        2,
        &Default::default(),
    ));
    assert!(e.contains("non-finite"), "{e}");
    // Finite but huge coordinates: squared distances would overflow (Boruvka used to panic).
    let big: Vec<f64> = (0..200).map(|i| i as f64 * 1e200).collect();
    for algorithm in [MstAlgorithm::Prim, MstAlgorithm::Boruvka] {
        let p = HdbscanParams {
            algorithm,
            ..Default::default()
        };
        let e = err_text(sherd_segment::hdbscan::hdbscan(&big, 2, &p));
        assert!(e.contains("overflow"), "{e}");
    }
    // All points identical: a valid input, the same labels from both trees.
    let same = vec![1.5; 300];
    let single = |algorithm| HdbscanParams {
        algorithm,
        allow_single_cluster: true,
        ..Default::default()
    };
    let a = sherd_segment::hdbscan::hdbscan(&same, 3, &single(MstAlgorithm::Prim)).unwrap();
    let b = sherd_segment::hdbscan::hdbscan(&same, 3, &single(MstAlgorithm::Boruvka)).unwrap();
    assert_eq!(a, b);
}
