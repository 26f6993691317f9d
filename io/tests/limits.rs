//! The size guard and guarded image decoding.

use sherd_io::limits::{check_buffer, check_image_size, DEFAULT_MAX_IMAGE_PIXELS};

#[test]
fn image_sizes() {
    assert_eq!(check_image_size(8256, 5504, "a.jpg").unwrap(), 8256 * 5504);
    let err = check_image_size(100_000, 100_000, "camera 1 of cameras.bin").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("camera 1 of cameras.bin") && text.contains("--max-image-pixels"));
    assert!(check_image_size(0, 10, "x").is_err());
    assert!(check_image_size(u64::MAX, u64::MAX, "x").is_err());
    const { assert!(DEFAULT_MAX_IMAGE_PIXELS >= 8256 * 5504 * 4) };
}

#[test]
fn buffers() {
    assert!(check_buffer(1000, 4, "x").is_ok());
    assert!(check_buffer(u64::MAX / 2, 4, "x").is_err());
    assert!(check_buffer(40_000_000_000, 1, "--dilate").is_err());
}

#[test]
fn decoding_checks_the_header_first() {
    let dir = tempfile::tempdir().unwrap();
    let ok = dir.path().join("ok.png");
    let img = image::DynamicImage::ImageRgb8(image::RgbImage::new(4, 3));
    sherd_io::write_image(&ok, &img).unwrap();
    assert_eq!(sherd_io::image_size(&ok).unwrap(), (4, 3));
    assert_eq!(sherd_io::decode_image(&ok).unwrap().width(), 4);

    // A PNG header that claims 100000 x 100000 is refused before decoding.
    let bytes = sherd_io::fault::png_claiming(100_000, 100_000);
    let liar = dir.path().join("liar.png");
    std::fs::write(&liar, &bytes).unwrap();
    let err = sherd_io::decode_image(&liar).unwrap_err().to_string();
    assert!(
        err.contains("liar.png") && err.contains("over the limit"),
        "{err}"
    );

    let truncated = dir.path().join("cut.png");
    std::fs::write(&truncated, &std::fs::read(&ok).unwrap()[..30]).unwrap();
    let err = sherd_io::decode_image(&truncated).unwrap_err().to_string();
    assert!(err.contains("cut.png"), "{err}");
}

#[test]
fn inputs_must_be_regular_files() {
    let err = sherd_io::read_input(std::path::Path::new("/dev/zero")).unwrap_err();
    assert!(err.to_string().contains("not a regular file"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    assert!(sherd_io::read_input(dir.path()).is_err());
    let f = dir.path().join("a");
    std::fs::write(&f, b"abc").unwrap();
    assert_eq!(sherd_io::read_input(&f).unwrap(), b"abc");
}
