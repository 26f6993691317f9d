//! Texture-poor artefacts (issue 20): a plaster sherd on a black background seen by one
//! classic ring of 16 views. With COLMAP's SIFT thresholds few images register; with the
//! adaptive peak threshold (the default) at least 14 of 16, within 0.5 deg of the truth.

use sherd::demo::{demo_scene_spec, ground_truth_model, DemoOptions};
use sherd::pipeline::sparse::{run_sparse, SparseImage, SparseOptions};
use sherd_sfm::mapper::MapperOptions;
use sherd_sfm::model::compare::{compare, CompareOptions};
use sherd_sift::{GreyImage, SiftExtractionOptions};
use sherd_synth::{Finish, SyntheticScene};

/// The plaster ring as `sherd demo --elevations 1 --azimuths 16 --elevation-range 30 30
/// --finish plaster` builds it (1024 x 768 views), rendered in memory.
fn plaster_ring() -> SyntheticScene {
    let opts = DemoOptions {
        elevations: Some(1),
        azimuths: Some(16),
        elevation_range_deg: Some((30.0, 30.0)),
        finish: Finish::Plaster,
        ..DemoOptions::new("unused")
    };
    SyntheticScene::generate(&demo_scene_spec(&opts)).unwrap()
}

/// Registered images and the worst rotation error (deg) against the truth.
fn reconstruct(scene: &SyntheticScene, extraction: SiftExtractionOptions) -> (usize, f64) {
    let images: Vec<SparseImage> = scene
        .views
        .iter()
        .zip(&scene.images)
        .map(|(view, rgb)| {
            let grey = image::DynamicImage::ImageRgb8(rgb.clone()).to_luma8();
            let (width, height) = grey.dimensions();
            let grey = GreyImage {
                width: width as usize,
                height: height as usize,
                data: grey.into_raw(),
            };
            SparseImage::from_grey(view.name.clone(), grey)
        })
        .collect();
    // A calibrated camera, as the demo gives SfM.
    let opts = SparseOptions {
        extraction,
        calibrated: true,
        mapper: MapperOptions {
            ba_refine_focal_length: false,
            ba_refine_extra_params: false,
            ..Default::default()
        },
        ..SparseOptions::default()
    };
    let result = run_sparse(&images, &scene.views[0].camera, &opts).unwrap();
    let ours = result.reconstruction;
    let registered = ours.num_registered_images();
    if registered < 3 {
        return (registered, f64::INFINITY);
    }
    let truth = ground_truth_model(&scene.views);
    let cmp = compare(&truth, &ours, &CompareOptions::default()).unwrap();
    (registered, cmp.rotation_error_deg.max)
}

#[test]
fn a_plaster_ring_registers_with_the_adaptive_threshold() {
    let scene = plaster_ring();
    let (colmap, _) = reconstruct(&scene, SiftExtractionOptions::colmap());
    let (adaptive, rotation) = reconstruct(&scene, SiftExtractionOptions::default());
    eprintln!("COLMAP's thresholds: {colmap}/16; adaptive: {adaptive}/16, max rotation error {rotation:.3} deg");
    assert!(
        colmap <= 8,
        "the case must be hard at COLMAP's thresholds: {colmap}/16"
    );
    assert!(adaptive >= 14, "{adaptive}/16 registered");
    assert!(rotation <= 0.5, "max rotation error {rotation} deg");
}
