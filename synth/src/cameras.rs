//! Turntable camera rings (D5.3 §2: 8 elevations x 24 azimuths over +-45 degrees), every camera
//! looking at the object centre (the world origin) with world +z up.

use nalgebra::{Point3, Vector3};
use sherd_raster::{Camera, CameraModelId, Rigid3};

use crate::SynthError;

/// Intrinsics of the synthetic camera. `distortion` holds the model's parameters after the
/// focal length(s) and principal point (for example `[k]` for SIMPLE_RADIAL, `[k1, k2, p1, p2]`
/// for OPENCV); missing ones are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSpec {
    /// The COLMAP camera model.
    pub model: CameraModelId,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length in pixels (both axes).
    pub focal_px: f64,
    /// Distortion parameters, in COLMAP order.
    pub distortion: Vec<f64>,
    /// Principal point minus the image centre, pixels (real lenses sit a few pixels to a
    /// few percent off; the mapper starts from the centre, as COLMAP does).
    pub principal_point_offset: [f64; 2],
}

impl Default for CameraSpec {
    /// PINHOLE 640 x 480 with a 50 degree horizontal field of view.
    fn default() -> Self {
        Self {
            model: CameraModelId::Pinhole,
            width: 640,
            height: 480,
            focal_px: 320.0 / (25f64.to_radians()).tan(),
            distortion: Vec::new(),
            principal_point_offset: [0.0, 0.0],
        }
    }
}

impl CameraSpec {
    /// The COLMAP camera: principal point at the image centre plus `principal_point_offset`.
    pub fn camera(&self) -> Result<Camera, SynthError> {
        let [dx, dy] = self.principal_point_offset;
        if !(dx.is_finite() && dy.is_finite()) {
            return Err(SynthError::InvalidSpec(format!(
                "principal point offset ({dx}, {dy}) must be finite"
            )));
        }
        let (cx, cy) = (self.width as f64 / 2.0 + dx, self.height as f64 / 2.0 + dy);
        let f = self.focal_px;
        let mut params = if self.model.has_single_focal() {
            vec![f, cx, cy]
        } else {
            vec![f, f, cx, cy]
        };
        let extra = self.model.num_params().saturating_sub(params.len());
        if self.distortion.len() > extra {
            return Err(SynthError::InvalidSpec(format!(
                "{} takes {extra} distortion parameters, got {}",
                self.model.name(),
                self.distortion.len()
            )));
        }
        params.extend(self.distortion.iter().copied());
        params.resize(self.model.num_params(), 0.0);
        let camera = Camera::new(self.model, self.width, self.height, params)?;
        camera.validate()?;
        Ok(camera)
    }
}

/// The ring layout. Defaults: 8 elevations evenly over [-45, 45] degrees, 24 azimuths, radius
/// 0.3 (units of the mesh), the default camera.
#[derive(Debug, Clone, PartialEq)]
pub struct TurntableSpec {
    /// Number of rings (elevations).
    pub elevations: u32,
    /// Views per ring (azimuths).
    pub azimuths: u32,
    /// Elevation of the lowest ring, degrees.
    pub min_elevation_deg: f64,
    /// Elevation of the highest ring, degrees.
    pub max_elevation_deg: f64,
    /// Distance of the cameras from the object centre (mesh units).
    pub radius: f64,
    /// Rotation of the first azimuth, degrees.
    pub azimuth_offset_deg: f64,
    /// The camera of every view.
    pub camera: CameraSpec,
}

impl Default for TurntableSpec {
    fn default() -> Self {
        Self {
            elevations: 8,
            azimuths: 24,
            min_elevation_deg: -45.0,
            max_elevation_deg: 45.0,
            radius: 0.3,
            azimuth_offset_deg: 0.0,
            camera: CameraSpec::default(),
        }
    }
}

/// One synthetic image's camera and pose.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthView {
    /// `el{e}_az{a}.png`, zero-padded, so names sort in capture order.
    pub name: String,
    /// Intrinsics.
    pub camera: Camera,
    /// The pose: world to camera.
    pub cam_from_world: Rigid3,
}

impl SynthView {
    /// Camera centre in world coordinates.
    pub fn centre_in_world(&self) -> Point3<f64> {
        Point3::from(self.cam_from_world.inverse().translation)
    }
}

/// Cameras on the turntable ring, elevation-major (all azimuths of the lowest ring first).
pub fn turntable_views(spec: &TurntableSpec) -> Result<Vec<SynthView>, SynthError> {
    if spec.elevations == 0 || spec.azimuths == 0 {
        return Err(SynthError::InvalidSpec(
            "turntable needs at least one elevation and azimuth".into(),
        ));
    }
    if !(spec.radius.is_finite() && spec.radius > 0.0) {
        return Err(SynthError::InvalidSpec(format!(
            "turntable radius {} must be positive",
            spec.radius
        )));
    }
    let (lo, hi) = (spec.min_elevation_deg, spec.max_elevation_deg);
    if !(lo.abs() < 89.0 && hi.abs() < 89.0 && lo <= hi) {
        return Err(SynthError::InvalidSpec(format!(
            "elevations [{lo}, {hi}] must lie within (-89, 89) degrees"
        )));
    }
    let camera = spec.camera.camera()?;
    let mut views = Vec::with_capacity((spec.elevations * spec.azimuths) as usize);
    for e in 0..spec.elevations {
        let el = if spec.elevations == 1 {
            (lo + hi) / 2.0
        } else {
            lo + (hi - lo) * e as f64 / (spec.elevations - 1) as f64
        }
        .to_radians();
        for a in 0..spec.azimuths {
            let az =
                (spec.azimuth_offset_deg + 360.0 * a as f64 / spec.azimuths as f64).to_radians();
            let centre =
                Point3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * spec.radius;
            let cam_from_world = Rigid3::look_at(&centre, &Point3::origin(), &Vector3::z())
                .ok_or_else(|| SynthError::InvalidSpec("degenerate camera orientation".into()))?;
            views.push(SynthView {
                name: format!("el{e:02}_az{a:03}.png"),
                camera: camera.clone(),
                cam_from_world,
            });
        }
    }
    Ok(views)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_layout_matches_the_spec() {
        let spec = TurntableSpec::default();
        let views = turntable_views(&spec).unwrap();
        assert_eq!(views.len(), 8 * 24);
        let mut min_el = f64::MAX;
        let mut max_el = f64::MIN;
        for v in &views {
            let c = v.centre_in_world();
            assert!((c.coords.norm() - spec.radius).abs() < 1e-12);
            let el = (c.z / spec.radius).asin().to_degrees();
            min_el = min_el.min(el);
            max_el = max_el.max(el);
            // The origin projects to the principal point; world up points up in the image.
            let origin_in_cam = v.cam_from_world.transform_point(&Point3::origin());
            let px = v.camera.project(&origin_in_cam.coords).unwrap();
            assert!((px.x - 320.0).abs() < 1e-9 && (px.y - 240.0).abs() < 1e-9);
            let up_in_cam = v.cam_from_world.rotation * Vector3::z();
            assert!(up_in_cam.y < 0.0);
            assert!(up_in_cam.x.abs() < 1e-12);
        }
        assert!((min_el + 45.0).abs() < 1e-9 && (max_el - 45.0).abs() < 1e-9);
        // Azimuth step: consecutive cameras on a ring are 15 degrees apart around z.
        let (a, b) = (views[0].centre_in_world(), views[1].centre_in_world());
        let step = (a.y.atan2(a.x) - b.y.atan2(b.x)).abs().to_degrees();
        assert!((step - 15.0).abs() < 1e-9);
        assert_eq!(views[0].name, "el00_az000.png");
    }

    #[test]
    fn distortion_models_and_bad_specs() {
        let spec = CameraSpec {
            model: CameraModelId::OpenCv,
            distortion: vec![-0.1, 0.01],
            ..CameraSpec::default()
        };
        let cam = spec.camera().unwrap();
        assert_eq!(cam.params.len(), 8);
        assert_eq!(&cam.params[4..], &[-0.1, 0.01, 0.0, 0.0]);
        let bad = CameraSpec {
            model: CameraModelId::SimpleRadial,
            distortion: vec![0.1, 0.2],
            ..CameraSpec::default()
        };
        assert!(bad.camera().is_err());
        let off = CameraSpec {
            principal_point_offset: [12.0, -8.0],
            ..CameraSpec::default()
        };
        assert_eq!(&off.camera().unwrap().params[2..4], &[332.0, 232.0]);
        let nan = CameraSpec {
            principal_point_offset: [f64::NAN, 0.0],
            ..CameraSpec::default()
        };
        assert!(nan.camera().is_err());
        let ring = TurntableSpec {
            elevations: 0,
            ..TurntableSpec::default()
        };
        assert!(turntable_views(&ring).is_err());
        let ring = TurntableSpec {
            max_elevation_deg: 90.0,
            ..TurntableSpec::default()
        };
        assert!(turntable_views(&ring).is_err());
    }
}
