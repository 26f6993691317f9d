//! Synthetic correspondences with known truth: two-view pairs, absolute-pose problems and
//! multi-view bundle scenes, with Gaussian pixel noise and a fraction of outliers.
//!
//! Camera frame: x right, y down, z forward (COLMAP). Pixels: `u = f * x_d + cx`, where `x_d` is
//! the distorted normalised coordinate (SIMPLE_RADIAL: `x_d = x (1 + k r^2)`).
//! Everything is deterministic for a fixed seed.

use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_raster::{Camera, CameraModelId, Rigid3};

use crate::cameras::{turntable_views, CameraSpec, TurntableSpec};
use crate::SynthError;

/// Adds `point` and its observations `seen` (image, exact pixel), each with Gaussian pixel
/// noise of `noise_px`; a point seen by fewer than two images is left out (and draws no noise).
fn add_observed_point(
    point: Vector3<f64>,
    seen: Vec<(usize, Vector2<f64>)>,
    noise_px: f64,
    rng: &mut ChaCha8Rng,
    points_in_world: &mut Vec<Vector3<f64>>,
    observations: &mut Vec<SynthObservation>,
) {
    if seen.len() < 2 {
        return;
    }
    let point_index = points_in_world.len();
    points_in_world.push(point);
    for (image, pixel) in seen {
        let noise = Vector2::new(normal(rng), normal(rng)) * noise_px;
        observations.push(SynthObservation {
            image,
            point: point_index,
            pixel: pixel + noise,
        });
    }
}

/// Standard normal sample (Box-Muller; `rand_distr` is not a dependency).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn random_rotation(rng: &mut ChaCha8Rng, max_angle: f64) -> UnitQuaternion<f64> {
    let axis = Vector3::new(normal(rng), normal(rng), normal(rng));
    let angle = rng.random_range(-max_angle..=max_angle);
    match nalgebra::Unit::try_new(axis, 1e-12) {
        Some(axis) => UnitQuaternion::from_axis_angle(&axis, angle),
        None => UnitQuaternion::identity(),
    }
}

/// Pixel of a point in the camera frame through the camera's model (sherd-geometry's one
/// projection, every model it supports); `None` behind the camera or within 1e-12 of its plane.
pub fn project_to_pixel(camera: &Camera, point_in_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
    if point_in_cam.z <= 1e-12 {
        return None;
    }
    camera.project(point_in_cam).map(|pixel| pixel.coords)
}

fn in_image(camera: &Camera, pixel: &Vector2<f64>) -> bool {
    pixel.x >= 0.0
        && pixel.y >= 0.0
        && pixel.x <= camera.width as f64
        && pixel.y <= camera.height as f64
}

/// A SIMPLE_PINHOLE camera with the principal point at the image centre.
pub fn simple_pinhole(focal: f64, width: u32, height: u32) -> Camera {
    Camera {
        model: CameraModelId::SimplePinhole,
        width,
        height,
        params: vec![focal, width as f64 / 2.0, height as f64 / 2.0],
    }
}

/// Which kind of scene a two-view sample shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TwoViewScene {
    /// Points in a volume, cameras with a baseline: E and F explain it, H does not.
    General,
    /// All points on one plane, cameras with a baseline: H explains it.
    Planar,
    /// Zero baseline (pure rotation): H explains it, E is undefined.
    PureRotation,
}

/// Options of [`two_view`].
#[derive(Debug, Clone)]
pub struct TwoViewOptions {
    /// Number of correspondences.
    pub num_points: usize,
    /// Standard deviation of the pixel noise.
    pub noise_px: f64,
    /// Fraction of correspondences replaced by uniformly random pixels in image 2.
    pub outlier_ratio: f64,
    /// The kind of scene.
    pub scene: TwoViewScene,
    /// Focal length in pixels (SIMPLE_PINHOLE).
    pub focal: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Seed of the generator.
    pub seed: u64,
}

impl Default for TwoViewOptions {
    fn default() -> Self {
        Self {
            num_points: 200,
            noise_px: 0.5,
            outlier_ratio: 0.2,
            scene: TwoViewScene::General,
            focal: 1000.0,
            width: 1280,
            height: 960,
            seed: 0,
        }
    }
}

/// A two-view problem with its truth.
#[derive(Debug, Clone)]
pub struct TwoViewSample {
    /// The camera shared by both views (SIMPLE_PINHOLE).
    pub camera: Camera,
    /// Camera 1 is the world frame.
    pub cam2_from_cam1: Rigid3,
    /// True points in camera 1's frame.
    pub points_in_cam1: Vec<Vector3<f64>>,
    /// Noisy pixels (outliers included).
    pub pixels1: Vec<Vector2<f64>>,
    /// Noisy pixels in image 2 (outliers included).
    pub pixels2: Vec<Vector2<f64>>,
    /// The same observations in normalised camera coordinates.
    pub normalized1: Vec<Vector2<f64>>,
    /// `pixels2` in normalised camera coordinates.
    pub normalized2: Vec<Vector2<f64>>,
    /// Which correspondences are outliers.
    pub is_outlier: Vec<bool>,
}

fn pixel_to_normalized(camera: &Camera, pixel: &Vector2<f64>) -> Vector2<f64> {
    // Only called on SIMPLE_PINHOLE cameras built by this module.
    let p = &camera.params;
    Vector2::new((pixel.x - p[1]) / p[0], (pixel.y - p[2]) / p[0])
}

/// Generates a two-view sample. Points are placed where both cameras see them.
pub fn two_view(options: &TwoViewOptions) -> TwoViewSample {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let camera = simple_pinhole(options.focal, options.width, options.height);
    let rotation = random_rotation(&mut rng, 0.3);
    let translation = match options.scene {
        TwoViewScene::PureRotation => Vector3::zeros(),
        _ => {
            let t = Vector3::new(1.0, normal(&mut rng) * 0.2, normal(&mut rng) * 0.2);
            t.normalize()
        }
    };
    let cam2_from_cam1 = Rigid3 {
        rotation,
        translation,
    };
    // The plane for the planar scene: through (0,0,6), tilted.
    let plane_normal = Vector3::new(0.2, -0.3, 1.0).normalize();
    let plane_point = Vector3::new(0.0, 0.0, 6.0);
    let mut sample = TwoViewSample {
        camera: camera.clone(),
        cam2_from_cam1,
        points_in_cam1: Vec::new(),
        pixels1: Vec::new(),
        pixels2: Vec::new(),
        normalized1: Vec::new(),
        normalized2: Vec::new(),
        is_outlier: Vec::new(),
    };
    let mut attempts = 0usize;
    while sample.points_in_cam1.len() < options.num_points && attempts < options.num_points * 1000 {
        attempts += 1;
        let ray = Vector3::new(
            rng.random_range(-0.5..0.5) * options.width as f64 / options.focal,
            rng.random_range(-0.5..0.5) * options.height as f64 / options.focal,
            1.0,
        );
        let depth = match options.scene {
            TwoViewScene::Planar => {
                let denom = plane_normal.dot(&ray);
                if denom.abs() < 1e-6 {
                    continue;
                }
                plane_normal.dot(&plane_point) / denom
            }
            _ => rng.random_range(4.0..10.0),
        };
        let point_in_cam1 = ray * depth;
        let point_in_cam2 = cam2_from_cam1
            .transform_point(&Point3::from(point_in_cam1))
            .coords;
        let (Some(pix1), Some(pix2)) = (
            project_to_pixel(&camera, &point_in_cam1),
            project_to_pixel(&camera, &point_in_cam2),
        ) else {
            continue;
        };
        if !in_image(&camera, &pix1) || !in_image(&camera, &pix2) {
            continue;
        }
        let outlier = rng.random::<f64>() < options.outlier_ratio;
        let noisy1 = pix1 + Vector2::new(normal(&mut rng), normal(&mut rng)) * options.noise_px;
        let noisy2 = if outlier {
            Vector2::new(
                rng.random_range(0.0..options.width as f64),
                rng.random_range(0.0..options.height as f64),
            )
        } else {
            pix2 + Vector2::new(normal(&mut rng), normal(&mut rng)) * options.noise_px
        };
        sample.points_in_cam1.push(point_in_cam1);
        sample
            .normalized1
            .push(pixel_to_normalized(&camera, &noisy1));
        sample
            .normalized2
            .push(pixel_to_normalized(&camera, &noisy2));
        sample.pixels1.push(noisy1);
        sample.pixels2.push(noisy2);
        sample.is_outlier.push(outlier);
    }
    sample
}

/// Options of [`absolute_pose`].
#[derive(Debug, Clone)]
pub struct AbsolutePoseOptions {
    /// Number of 2D-3D correspondences.
    pub num_points: usize,
    /// Standard deviation of the pixel noise.
    pub noise_px: f64,
    /// Fraction of observations replaced by uniformly random pixels.
    pub outlier_ratio: f64,
    /// Focal length in pixels (SIMPLE_PINHOLE).
    pub focal: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Seed of the generator.
    pub seed: u64,
}

impl Default for AbsolutePoseOptions {
    fn default() -> Self {
        Self {
            num_points: 100,
            noise_px: 0.5,
            outlier_ratio: 0.3,
            focal: 1000.0,
            width: 1280,
            height: 960,
            seed: 0,
        }
    }
}

/// A 2D-3D problem with its truth.
#[derive(Debug, Clone)]
pub struct AbsolutePoseSample {
    /// The camera (SIMPLE_PINHOLE).
    pub camera: Camera,
    /// The true pose.
    pub cam_from_world: Rigid3,
    /// True points in the world frame.
    pub points_in_world: Vec<Vector3<f64>>,
    /// Noisy observed pixels (outliers included).
    pub pixels: Vec<Vector2<f64>>,
    /// The same observations in normalised camera coordinates.
    pub normalized: Vec<Vector2<f64>>,
    /// Which observations are outliers.
    pub is_outlier: Vec<bool>,
}

/// Generates an absolute-pose sample: a random pose, points in its view at depths 3..12.
pub fn absolute_pose(options: &AbsolutePoseOptions) -> AbsolutePoseSample {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let camera = simple_pinhole(options.focal, options.width, options.height);
    let rotation = random_rotation(&mut rng, std::f64::consts::PI);
    let translation = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * 2.0;
    let cam_from_world = Rigid3 {
        rotation,
        translation,
    };
    let world_from_cam = cam_from_world.inverse();
    let mut sample = AbsolutePoseSample {
        camera: camera.clone(),
        cam_from_world,
        points_in_world: Vec::new(),
        pixels: Vec::new(),
        normalized: Vec::new(),
        is_outlier: Vec::new(),
    };
    while sample.points_in_world.len() < options.num_points {
        let pixel = Vector2::new(
            rng.random_range(0.0..options.width as f64),
            rng.random_range(0.0..options.height as f64),
        );
        let ray = Vector3::new(
            (pixel.x - camera.params[1]) / options.focal,
            (pixel.y - camera.params[2]) / options.focal,
            1.0,
        );
        let point_in_cam = ray * rng.random_range(3.0..12.0);
        let point_in_world = world_from_cam
            .transform_point(&Point3::from(point_in_cam))
            .coords;
        let outlier = rng.random::<f64>() < options.outlier_ratio;
        let observed = if outlier {
            Vector2::new(
                rng.random_range(0.0..options.width as f64),
                rng.random_range(0.0..options.height as f64),
            )
        } else {
            pixel + Vector2::new(normal(&mut rng), normal(&mut rng)) * options.noise_px
        };
        sample.points_in_world.push(point_in_world);
        sample
            .normalized
            .push(pixel_to_normalized(&camera, &observed));
        sample.pixels.push(observed);
        sample.is_outlier.push(outlier);
    }
    sample
}

/// Options of [`bundle_scene`]: cameras on a grid above a rough ground "terrain", looking down,
/// so that each point is seen by a bounded number of cameras however many cameras there are
/// (the sparsity pattern of real reconstructions).
#[derive(Debug, Clone)]
pub struct BundleSceneOptions {
    /// Number of images.
    pub num_images: usize,
    /// Mean number of points per image.
    pub points_per_image: usize,
    /// Standard deviation of the pixel noise.
    pub noise_px: f64,
    /// One camera (intrinsics) shared by all images, or one per image.
    pub shared_camera: bool,
    /// The camera model (any that sherd-geometry projects; others become SIMPLE_RADIAL).
    pub model: CameraModelId,
    /// Seed of the generator.
    pub seed: u64,
}

impl Default for BundleSceneOptions {
    fn default() -> Self {
        Self {
            num_images: 20,
            points_per_image: 200,
            noise_px: 0.5,
            shared_camera: true,
            model: CameraModelId::SimpleRadial,
            seed: 0,
        }
    }
}

/// One observation of a bundle scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthObservation {
    /// Index of the image.
    pub image: usize,
    /// Index of the point.
    pub point: usize,
    /// Noisy pixel.
    pub pixel: Vector2<f64>,
}

/// A multi-view scene with its truth.
#[derive(Debug, Clone)]
pub struct BundleScene {
    /// The cameras (intrinsics).
    pub cameras: Vec<Camera>,
    /// Index into `cameras` for each image.
    pub image_camera: Vec<usize>,
    /// The true pose of each image.
    pub cam_from_world: Vec<Rigid3>,
    /// The true points.
    pub points_in_world: Vec<Vector3<f64>>,
    /// Every observation of every point.
    pub observations: Vec<SynthObservation>,
}

fn camera_for(model: CameraModelId, rng: &mut ChaCha8Rng) -> Camera {
    let (width, height) = (1000u32, 800u32);
    let f = 800.0 * (1.0 + 0.05 * normal(rng));
    let (cx, cy) = (500.0 + 5.0 * normal(rng), 400.0 + 5.0 * normal(rng));
    // Mild distortion of each model's kind; models sherd cannot project become SIMPLE_RADIAL.
    let params = match model {
        CameraModelId::SimplePinhole => vec![f, cx, cy],
        CameraModelId::Pinhole => vec![f, f * 1.01, cx, cy],
        CameraModelId::Radial => vec![f, cx, cy, -0.05, 0.01],
        CameraModelId::OpenCv => vec![f, f * 1.01, cx, cy, -0.05, 0.01, 1e-3, -1e-3],
        CameraModelId::FullOpenCv => vec![
            f,
            f * 1.01,
            cx,
            cy,
            -0.05,
            0.01,
            1e-3,
            -1e-3,
            1e-3,
            0.01,
            0.0,
            0.0,
        ],
        CameraModelId::SimpleRadialFisheye => vec![f, cx, cy, 0.02],
        CameraModelId::RadialFisheye => vec![f, cx, cy, 0.02, -0.005],
        CameraModelId::OpenCvFisheye => vec![f, f * 1.01, cx, cy, 0.02, -0.005, 1e-3, 0.0],
        _ => vec![f, cx, cy, -0.05],
    };
    let model = if model.is_supported() && model != CameraModelId::SimpleRadial {
        model
    } else {
        CameraModelId::SimpleRadial
    };
    Camera {
        model,
        width,
        height,
        params,
    }
}

/// Generates a bundle scene. Images lie on a near-square grid with unit spacing at height 3 above
/// the terrain; each sees a footprint of about 3.75 x 3 units, so tracks have about 10 views.
pub fn bundle_scene(options: &BundleSceneOptions) -> BundleScene {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options.num_images.max(1);
    let cols = (n as f64).sqrt().ceil() as usize;
    let rows = n.div_ceil(cols);
    let mut cameras = Vec::new();
    let mut image_camera = Vec::with_capacity(n);
    let mut cam_from_world = Vec::with_capacity(n);
    if options.shared_camera {
        cameras.push(camera_for(options.model, &mut rng));
    }
    // Looking down: the camera z axis is world -z; camera x is world x, camera y is world -y.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    for i in 0..n {
        if !options.shared_camera {
            cameras.push(camera_for(options.model, &mut rng));
        }
        image_camera.push(if options.shared_camera { 0 } else { i });
        let centre = Vector3::new(
            (i % cols) as f64 + 0.05 * normal(&mut rng),
            (i / cols) as f64 + 0.05 * normal(&mut rng),
            3.0 + 0.1 * normal(&mut rng),
        );
        let cam_from_world_rotation = random_rotation(&mut rng, 0.1) * down;
        cam_from_world.push(Rigid3 {
            rotation: cam_from_world_rotation,
            translation: -(cam_from_world_rotation * centre),
        });
    }
    // Points over the grid plus a margin of one footprint, so the border images see some too.
    let (x_min, x_max) = (-1.5, cols as f64 + 0.5);
    let (y_min, y_max) = (-1.5, rows as f64 + 0.5);
    let area_per_image = 3.75 * 3.0;
    let density = options.points_per_image as f64 / area_per_image;
    let num_points = ((x_max - x_min) * (y_max - y_min) * density).ceil() as usize;
    let mut points_in_world = Vec::with_capacity(num_points);
    let mut observations = Vec::new();
    for _ in 0..num_points {
        let point = Vector3::new(
            rng.random_range(x_min..x_max),
            rng.random_range(y_min..y_max),
            0.3 * normal(&mut rng),
        );
        let mut seen = Vec::new();
        // Only images within the footprint radius can see the point: scan the nearby grid cells.
        let (gx, gy) = (point.x.round() as i64, point.y.round() as i64);
        for dy in -3..=3 {
            for dx in -3..=3 {
                let (cx, cy) = (gx + dx, gy + dy);
                if cx < 0 || cy < 0 || cx >= cols as i64 {
                    continue;
                }
                let image = cy as usize * cols + cx as usize;
                if image >= n {
                    continue;
                }
                let camera = &cameras[image_camera[image]];
                let point_in_cam = cam_from_world[image]
                    .transform_point(&Point3::from(point))
                    .coords;
                if let Some(pixel) = project_to_pixel(camera, &point_in_cam) {
                    if in_image(camera, &pixel) {
                        seen.push((image, pixel));
                    }
                }
            }
        }
        add_observed_point(
            point,
            seen,
            options.noise_px,
            &mut rng,
            &mut points_in_world,
            &mut observations,
        );
    }
    BundleScene {
        cameras,
        image_camera,
        cam_from_world,
        points_in_world,
        observations,
    }
}

/// Options of [`ring_scene`]: a turntable capture of a round object as the mapper sees it
/// (exact correspondences with pixel noise; tracks as long as the views that see a point).
#[derive(Debug, Clone, PartialEq)]
pub struct RingSceneOptions {
    /// The views: rings, views per ring, their distance from the object centre, and the camera
    /// (its field of view and principal point offset included).
    pub turntable: TurntableSpec,
    /// Radius of the object, a bumpy sphere at the origin (units of `turntable.radius`).
    pub object_radius: f64,
    /// Relief: each point lies at `object_radius * (1 + relief * u)`, `u` uniform in [-1, 1].
    pub relief: f64,
    /// Points on the object.
    pub num_points: usize,
    /// Standard deviation of the pixel noise.
    pub noise_px: f64,
    /// Seed of the generator.
    pub seed: u64,
}

impl Default for RingSceneOptions {
    /// Two rings of 12 views at +-15 degrees, 1 unit from an object of radius 0.3 that fills
    /// most of a 1000 x 800 SIMPLE_RADIAL camera (50 degrees across, k = -0.05), principal
    /// point at the centre; 1500 points, 0.5 px noise.
    fn default() -> Self {
        Self {
            turntable: TurntableSpec {
                elevations: 2,
                azimuths: 12,
                min_elevation_deg: -15.0,
                max_elevation_deg: 15.0,
                radius: 1.0,
                azimuth_offset_deg: 0.0,
                camera: CameraSpec {
                    model: CameraModelId::SimpleRadial,
                    width: 1000,
                    height: 800,
                    focal_px: 500.0 / 25f64.to_radians().tan(),
                    distortion: vec![-0.05],
                    principal_point_offset: [0.0, 0.0],
                },
            },
            object_radius: 0.3,
            relief: 0.1,
            num_points: 1500,
            noise_px: 0.5,
            seed: 0,
        }
    }
}

/// Generates a ring scene: the views of [`turntable_views`] (one shared camera) and points on
/// the object, each seen by the views in front of its side of the sphere (a convex object
/// hides its far side) that it projects into. Points seen by fewer than two views are left out.
pub fn ring_scene(options: &RingSceneOptions) -> Result<BundleScene, SynthError> {
    let r = options.object_radius;
    if !(r.is_finite() && r > 0.0 && r < options.turntable.radius) {
        return Err(SynthError::InvalidSpec(format!(
            "object radius {r} must be positive and inside the ring ({})",
            options.turntable.radius
        )));
    }
    if !(options.relief.is_finite() && (0.0..1.0).contains(&options.relief)) {
        return Err(SynthError::InvalidSpec(format!(
            "relief {} must be in [0, 1)",
            options.relief
        )));
    }
    if !(options.noise_px.is_finite() && options.noise_px >= 0.0) {
        return Err(SynthError::InvalidSpec(format!(
            "noise {} px must be finite and >= 0",
            options.noise_px
        )));
    }
    let views = turntable_views(&options.turntable)?;
    let camera = options.turntable.camera.camera()?;
    let centres: Vec<Vector3<f64>> = views.iter().map(|v| v.centre_in_world().coords).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut points_in_world = Vec::with_capacity(options.num_points);
    let mut observations = Vec::new();
    for _ in 0..options.num_points {
        let Some(normal_dir) =
            Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)).try_normalize(1e-12)
        else {
            continue;
        };
        let point = normal_dir * r * (1.0 + options.relief * rng.random_range(-1.0..=1.0));
        let seen: Vec<(usize, Vector2<f64>)> = views
            .iter()
            .enumerate()
            .filter(|(i, _)| normal_dir.dot(&(centres[*i] - point)) > 0.0)
            .filter_map(|(i, view)| {
                let in_cam = view.cam_from_world.transform_point(&Point3::from(point));
                let pixel = camera.project(&in_cam.coords)?.coords;
                in_image(&camera, &pixel).then_some((i, pixel))
            })
            .collect();
        add_observed_point(
            point,
            seen,
            options.noise_px,
            &mut rng,
            &mut points_in_world,
            &mut observations,
        );
    }
    Ok(BundleScene {
        cameras: vec![camera],
        image_camera: vec![0; views.len()],
        cam_from_world: views.iter().map(|v| v.cam_from_world).collect(),
        points_in_world,
        observations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_scene_sees_each_point_from_its_side_with_the_offset_camera() {
        let mut options = RingSceneOptions {
            num_points: 300,
            noise_px: 0.0,
            ..Default::default()
        };
        options.turntable.camera.principal_point_offset = [20.0, -15.0];
        let scene = ring_scene(&options).unwrap();
        assert_eq!(scene.cam_from_world.len(), 24);
        assert_eq!(&scene.cameras[0].params[1..3], &[520.0, 385.0]);
        assert!(scene.points_in_world.len() > 250);
        let mut views = vec![0usize; scene.points_in_world.len()];
        for obs in &scene.observations {
            views[obs.point] += 1;
            // Exact pixels: the point projects where it is observed.
            let p = scene.cam_from_world[obs.image]
                .transform_point(&Point3::from(scene.points_in_world[obs.point]));
            let px = scene.cameras[0].project(&p.coords).unwrap();
            assert!((px.coords - obs.pixel).norm() < 1e-9);
        }
        // Each point is seen from its side only: about a third of the 24 views, never all.
        let mean = views.iter().sum::<usize>() as f64 / views.len() as f64;
        assert!(views.iter().all(|&v| (2..24).contains(&v)), "{views:?}");
        assert!((5.0..14.0).contains(&mean), "{mean}");
        options.object_radius = 2.0;
        assert!(ring_scene(&options).is_err());
    }

    #[test]
    fn two_view_truth_satisfies_epipolar_constraint() {
        let sample = two_view(&TwoViewOptions {
            noise_px: 0.0,
            outlier_ratio: 0.0,
            ..Default::default()
        });
        assert_eq!(sample.points_in_cam1.len(), 200);
        let t = sample.cam2_from_cam1.translation;
        let r = sample.cam2_from_cam1.rotation.to_rotation_matrix();
        let essential = t.cross_matrix() * r.matrix();
        for (a, b) in sample.normalized1.iter().zip(&sample.normalized2) {
            let residual = b.push(1.0).dot(&(essential * a.push(1.0)));
            assert!(residual.abs() < 1e-9, "epipolar residual {residual}");
        }
    }

    #[test]
    fn bundle_scene_tracks_are_bounded_and_reproject() {
        let scene = bundle_scene(&BundleSceneOptions {
            num_images: 100,
            noise_px: 0.0,
            ..Default::default()
        });
        let per_image = scene.observations.len() as f64 / 100.0;
        assert!(per_image > 50.0, "{per_image} observations per image");
        let mut track = vec![0usize; scene.points_in_world.len()];
        for obs in &scene.observations {
            track[obs.point] += 1;
            let cam = &scene.cameras[scene.image_camera[obs.image]];
            let p = scene.cam_from_world[obs.image]
                .transform_point(&Point3::from(scene.points_in_world[obs.point]))
                .coords;
            let pix = project_to_pixel(cam, &p).unwrap();
            assert!((pix - obs.pixel).norm() < 1e-9);
        }
        assert!(track.iter().all(|&t| (2..=49).contains(&t)));
    }
}
