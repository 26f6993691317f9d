//! Makes large photos (45 MP by default) from a folder of small ones, for memory and time
//! measurements of the sparse stage at the D5.3 photo size: each source photo gives crops of one
//! size (the same zoom, so one camera) at two offsets (top-left and bottom-right), upsampled to
//! WIDTHxHEIGHT with a bilinear filter and written as JPEG quality 90.
//! Usage: make_large_photos SRC_DIR OUT_DIR [COUNT=20] [WIDTH=8256] [HEIGHT=5504]

use std::path::PathBuf;

use image::codecs::jpeg::JpegEncoder;
use image::imageops::FilterType;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: make_large_photos SRC_DIR OUT_DIR [COUNT] [WIDTH] [HEIGHT]".into());
    }
    let (src, out) = (PathBuf::from(&args[1]), PathBuf::from(&args[2]));
    let arg = |i: usize, default: u32| -> Result<u32, Box<dyn std::error::Error>> {
        Ok(args
            .get(i)
            .map(|s| s.parse())
            .transpose()?
            .unwrap_or(default))
    };
    let (count, width, height) = (arg(3, 20)? as usize, arg(4, 8256)?, arg(5, 5504)?);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&src)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| matches!(x.to_ascii_lowercase().as_str(), "jpg" | "jpeg"))
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(format!("{}: no JPEG photos", src.display()).into());
    }
    std::fs::create_dir_all(&out)?;
    let mut written = 0;
    'outer: for corner in 0..2 {
        for p in &paths {
            if written == count {
                break 'outer;
            }
            let img = image::open(p)?.to_rgb8();
            // The largest crop of the target aspect that leaves a margin of 8% for the shift.
            let cw = (img.width() as f64 * 0.92) as u32;
            let ch = ((cw as f64 * height as f64 / width as f64) as u32).min(img.height());
            let (x0, y0) = if corner == 0 {
                (0, 0)
            } else {
                (img.width() - cw, img.height() - ch)
            };
            let crop = image::imageops::crop_imm(&img, x0, y0, cw, ch).to_image();
            let big = image::imageops::resize(&crop, width, height, FilterType::Triangle);
            let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("photo");
            let name = out.join(format!("{stem}_{corner}.jpg"));
            let mut file = std::io::BufWriter::new(std::fs::File::create(&name)?);
            JpegEncoder::new_with_quality(&mut file, 90).encode_image(&big)?;
            eprintln!("{}", name.display());
            written += 1;
        }
    }
    Ok(())
}
