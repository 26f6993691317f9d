//! Shared helpers of the mapper tests: a synthetic scene as mapper input, its truth as a
//! reconstruction, and the errors of a model against it.

use nalgebra::Vector2;
use sherd_sfm::mapper::{MapperImage, MapperInput, MapperPair};
use sherd_sfm::model::{
    compare, CameraId, CompareOptions, Image, ImageId, Point2d, Reconstruction,
};
use sherd_synth::correspondences::BundleScene;

/// The scene as mapper input: one keypoint per observation, every pair of images that share
/// points matched through them (exact correspondences). Image names carry `prefix`.
pub fn input_from_scene(scene: &BundleScene, prefix: &str) -> MapperInput {
    let n = scene.cam_from_world.len();
    let mut keypoints: Vec<Vec<Vector2<f64>>> = vec![Vec::new(); n];
    // Per point: (image, keypoint) of each observation.
    let mut seen: Vec<Vec<(usize, u32)>> = vec![Vec::new(); scene.points_in_world.len()];
    for obs in &scene.observations {
        seen[obs.point].push((obs.image, keypoints[obs.image].len() as u32));
        keypoints[obs.image].push(obs.pixel);
    }
    let mut matches = std::collections::BTreeMap::<(usize, usize), Vec<(u32, u32)>>::new();
    for views in &seen {
        for a in 0..views.len() {
            for b in a + 1..views.len() {
                let ((ia, ka), (ib, kb)) = (views[a], views[b]);
                let (key, m) = if ia < ib {
                    ((ia, ib), (ka, kb))
                } else {
                    ((ib, ia), (kb, ka))
                };
                matches.entry(key).or_default().push(m);
            }
        }
    }
    MapperInput {
        cameras: scene.cameras.clone(),
        images: keypoints
            .into_iter()
            .enumerate()
            .map(|(i, kps)| MapperImage {
                id: ImageId(i as u32 + 1),
                name: format!("{prefix}{i:03}"),
                camera: scene.image_camera[i],
                keypoints: kps,
            })
            .collect(),
        pairs: matches
            .into_iter()
            .filter(|(_, m)| m.len() >= 15)
            .map(|((a, b), m)| MapperPair {
                image1: a,
                image2: b,
                matches: m,
            })
            .collect(),
        prior_focal_length: Vec::new(),
    }
}

/// The true cameras as a reconstruction (names as in [`input_from_scene`]).
pub fn truth(scene: &BundleScene, prefix: &str) -> Reconstruction {
    let mut rec = Reconstruction::new();
    for camera in &scene.cameras {
        rec.add_camera(camera.clone());
    }
    for (i, pose) in scene.cam_from_world.iter().enumerate() {
        let id = ImageId(i as u32 + 1);
        rec.images.insert(
            id,
            Image {
                id,
                name: format!("{prefix}{i:03}"),
                camera_id: CameraId(scene.image_camera[i] as u32 + 1),
                cam_from_world: *pose,
                registered: true,
                points2d: Vec::<Point2d>::new(),
            },
        );
    }
    rec
}

/// Rotation (deg) and centre (fraction of extent) mean errors against the truth.
pub fn errors(truth: &Reconstruction, ours: &Reconstruction) -> (f64, f64) {
    let cmp = compare(truth, ours, &CompareOptions::default()).unwrap();
    (
        cmp.rotation_error_deg.mean,
        cmp.centre_error_rel_extent.mean,
    )
}
