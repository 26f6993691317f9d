//! COLMAP camera models: parameter layout, projection, unprojection, Jacobians.
//!
//! Conventions follow COLMAP: the centre of the top-left pixel is (0.5, 0.5); parameters are
//! stored in COLMAP's order (`f, cx, cy, k` for SIMPLE_RADIAL, and so on). A pixel is
//! `(f_x x_d + c_x, f_y y_d + c_y)` where `(x_d, y_d)` is the distorted normalised point.

mod distortion;
mod ortho;

use nalgebra::{Matrix2x3, Matrix3, Point2, SMatrix, Unit, Vector2, Vector3};

use crate::GeometryError;
use distortion::Family;
pub use ortho::OrthoCamera;

/// COLMAP's camera model ids (the numbers stored in `cameras.bin`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CameraModelId {
    /// `SIMPLE_PINHOLE`: `f, cx, cy`.
    SimplePinhole = 0,
    /// `PINHOLE`: `fx, fy, cx, cy`.
    Pinhole = 1,
    /// `SIMPLE_RADIAL`: `f, cx, cy, k`.
    SimpleRadial = 2,
    /// `RADIAL`: `f, cx, cy, k1, k2`.
    Radial = 3,
    /// `OPENCV`: `fx, fy, cx, cy, k1, k2, p1, p2`.
    OpenCv = 4,
    /// `OPENCV_FISHEYE`: `fx, fy, cx, cy, k1, k2, k3, k4`.
    OpenCvFisheye = 5,
    /// `FULL_OPENCV`: `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6`.
    FullOpenCv = 6,
    /// `FOV`: `fx, fy, cx, cy, omega` (projection not implemented here).
    Fov = 7,
    /// `SIMPLE_RADIAL_FISHEYE`: `f, cx, cy, k`.
    SimpleRadialFisheye = 8,
    /// `RADIAL_FISHEYE`: `f, cx, cy, k1, k2`.
    RadialFisheye = 9,
    /// `THIN_PRISM_FISHEYE`: `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1` (projection not
    /// implemented here).
    ThinPrismFisheye = 10,
}

impl CameraModelId {
    /// Every COLMAP model, in id order (supported or not).
    pub const ALL: [CameraModelId; 11] = [
        Self::SimplePinhole,
        Self::Pinhole,
        Self::SimpleRadial,
        Self::Radial,
        Self::OpenCv,
        Self::OpenCvFisheye,
        Self::FullOpenCv,
        Self::Fov,
        Self::SimpleRadialFisheye,
        Self::RadialFisheye,
        Self::ThinPrismFisheye,
    ];

    /// The models whose projection this crate implements.
    pub const SUPPORTED: [CameraModelId; 9] = [
        Self::SimplePinhole,
        Self::Pinhole,
        Self::SimpleRadial,
        Self::Radial,
        Self::OpenCv,
        Self::OpenCvFisheye,
        Self::FullOpenCv,
        Self::SimpleRadialFisheye,
        Self::RadialFisheye,
    ];

    /// COLMAP's model name, as in `cameras.txt`.
    pub fn name(self) -> &'static str {
        match self {
            Self::SimplePinhole => "SIMPLE_PINHOLE",
            Self::Pinhole => "PINHOLE",
            Self::SimpleRadial => "SIMPLE_RADIAL",
            Self::Radial => "RADIAL",
            Self::OpenCv => "OPENCV",
            Self::OpenCvFisheye => "OPENCV_FISHEYE",
            Self::FullOpenCv => "FULL_OPENCV",
            Self::Fov => "FOV",
            Self::SimpleRadialFisheye => "SIMPLE_RADIAL_FISHEYE",
            Self::RadialFisheye => "RADIAL_FISHEYE",
            Self::ThinPrismFisheye => "THIN_PRISM_FISHEYE",
        }
    }

    /// The model with COLMAP name `name` (as in `cameras.txt`, e.g. `"SIMPLE_RADIAL"`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == name)
    }

    /// The model with COLMAP's numeric id `id` (as in `cameras.bin`).
    pub fn from_id(id: i32) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| *m as i32 == id)
    }

    /// Number of parameters COLMAP stores for this model.
    pub fn num_params(self) -> usize {
        match self {
            Self::SimplePinhole => 3,
            Self::Pinhole => 4,
            Self::SimpleRadial => 4,
            Self::Radial => 5,
            Self::OpenCv => 8,
            Self::OpenCvFisheye => 8,
            Self::FullOpenCv => 12,
            Self::Fov => 5,
            Self::SimpleRadialFisheye => 4,
            Self::RadialFisheye => 5,
            Self::ThinPrismFisheye => 12,
        }
    }

    /// Whether projection, unprojection and Jacobians are implemented for this model.
    pub fn is_supported(self) -> bool {
        Self::SUPPORTED.contains(&self)
    }

    /// True for models with a single focal length (`f`) rather than `fx, fy`.
    pub fn has_single_focal(self) -> bool {
        matches!(
            self,
            Self::SimplePinhole
                | Self::SimpleRadial
                | Self::Radial
                | Self::SimpleRadialFisheye
                | Self::RadialFisheye
        )
    }

    /// Indices of the focal length parameters (`[0]` for `f`, `[0, 1]` for `fx, fy`).
    pub fn focal_indices(self) -> &'static [usize] {
        if self.has_single_focal() {
            &[0]
        } else {
            &[0, 1]
        }
    }

    /// Indices of the principal point parameters (`cx, cy`).
    pub fn principal_point_indices(self) -> &'static [usize] {
        if self.has_single_focal() {
            &[1, 2]
        } else {
            &[2, 3]
        }
    }

    /// Indices of the distortion parameters (everything after the principal point).
    pub fn extra_indices(self) -> std::ops::Range<usize> {
        self.extra_start()..self.num_params()
    }

    /// COLMAP's parameter names, comma separated (as in its `params_info`).
    pub fn params_info(self) -> &'static str {
        match self {
            Self::SimplePinhole => "f, cx, cy",
            Self::Pinhole => "fx, fy, cx, cy",
            Self::SimpleRadial => "f, cx, cy, k",
            Self::Radial => "f, cx, cy, k1, k2",
            Self::OpenCv => "fx, fy, cx, cy, k1, k2, p1, p2",
            Self::OpenCvFisheye => "fx, fy, cx, cy, k1, k2, k3, k4",
            Self::FullOpenCv => "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6",
            Self::Fov => "fx, fy, cx, cy, omega",
            Self::SimpleRadialFisheye => "f, cx, cy, k",
            Self::RadialFisheye => "f, cx, cy, k1, k2",
            Self::ThinPrismFisheye => "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1",
        }
    }

    /// Index of the first extra (distortion) parameter.
    pub(crate) fn extra_start(self) -> usize {
        if self.has_single_focal() {
            3
        } else {
            4
        }
    }

    /// Distortion family and the mapping of extra parameters into it. Unsupported models map
    /// to no distortion; `Camera::new` and `Camera::validate` reject them before use.
    fn family(self) -> Family {
        match self {
            Self::SimplePinhole | Self::Pinhole | Self::Fov | Self::ThinPrismFisheye => {
                Family::None
            }
            Self::SimpleRadial => Family::Brown(&[0]),
            Self::Radial => Family::Brown(&[0, 1]),
            Self::OpenCv => Family::Brown(&[0, 1, 6, 7]),
            // FULL_OPENCV stores k1, k2, p1, p2, k3, k4, k5, k6.
            Self::FullOpenCv => Family::Brown(&[0, 1, 6, 7, 2, 3, 4, 5]),
            Self::SimpleRadialFisheye => Family::Fisheye(&[0]),
            Self::RadialFisheye => Family::Fisheye(&[0, 1]),
            Self::OpenCvFisheye => Family::Fisheye(&[0, 1, 2, 3]),
        }
    }
}

/// Most parameters of any model (FULL_OPENCV, THIN_PRISM_FISHEYE).
pub const MAX_CAMERA_PARAMS: usize = 12;

/// Residual of the iterative undistortion, in pixels.
const UNDISTORT_TOLERANCE_PX: f64 = 1e-11;

/// A projection with its analytic Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionJacobians {
    /// The projected pixel (COLMAP convention: top-left pixel centre at (0.5, 0.5)).
    pub pixel: Point2<f64>,
    /// d pixel / d point_in_cam.
    pub d_pixel_d_point: Matrix2x3<f64>,
    /// d pixel / d params; only the first `model.num_params()` columns are meaningful (the
    /// others are zero).
    pub d_pixel_d_params: SMatrix<f64, 2, MAX_CAMERA_PARAMS>,
}

/// (fx, fy) of `params` laid out for `model`; both equal `f` for single-focal models.
fn focal_of(model: CameraModelId, params: &[f64]) -> (f64, f64) {
    if model.has_single_focal() {
        (params[0], params[0])
    } else {
        (params[0], params[1])
    }
}

/// Principal point of `params` laid out for `model`.
fn principal_point_of(model: CameraModelId, params: &[f64]) -> Point2<f64> {
    let i = model.extra_start() - 2;
    Point2::new(params[i], params[i + 1])
}

/// Projection with analytic Jacobians of a camera-frame point by `model` with COLMAP-ordered
/// `params` (a bundle adjuster's parameter block); `None` if the point is not in front of the
/// camera. The one projection sherd has: [`Camera::project_with_jacobians`] is this with the
/// camera's own parameters. `model` must be supported and `params` must have
/// `model.num_params()` values ([`Camera::validate`] checks both).
pub fn project_params_with_jacobians(
    model: CameraModelId,
    params: &[f64],
    point_in_cam: &Vector3<f64>,
) -> Option<ProjectionJacobians> {
    let p = point_in_cam;
    if p.z.is_nan() || p.z <= 0.0 {
        return None;
    }
    let inv_z = 1.0 / p.z;
    let xy = Point2::new(p.x * inv_z, p.y * inv_z);
    let family = model.family();
    let start = model.extra_start();
    let d = family.distort(&params[start..], xy);
    let (fx, fy) = focal_of(model, params);
    let c = principal_point_of(model, params);
    let pixel = Point2::new(fx * d.point.x + c.x, fy * d.point.y + c.y);

    // d xy / d point_in_cam for the perspective division.
    let d_xy_d_point = Matrix2x3::new(
        inv_z,
        0.0,
        -p.x * inv_z * inv_z,
        0.0,
        inv_z,
        -p.y * inv_z * inv_z,
    );
    let focal = nalgebra::Matrix2::new(fx, 0.0, 0.0, fy);
    let d_pixel_d_point = focal * d.d_point * d_xy_d_point;

    let mut d_params = SMatrix::<f64, 2, MAX_CAMERA_PARAMS>::zeros();
    if model.has_single_focal() {
        d_params.set_column(0, &d.point.coords);
    } else {
        d_params.set_column(0, &Vector2::new(d.point.x, 0.0));
        d_params.set_column(1, &Vector2::new(0.0, d.point.y));
    }
    d_params.set_column(start - 2, &Vector2::new(1.0, 0.0));
    d_params.set_column(start - 1, &Vector2::new(0.0, 1.0));
    for (i, &g) in family.map().iter().enumerate() {
        let col = d.d_coeffs[g];
        d_params.set_column(start + i, &Vector2::new(fx * col.x, fy * col.y));
    }
    Some(ProjectionJacobians {
        pixel,
        d_pixel_d_point,
        d_pixel_d_params: d_params,
    })
}

/// Normalised image point (z = 1 plane) of a pixel for `model` with COLMAP-ordered `params`,
/// distortion removed by Newton iterations with the analytic Jacobian (residual below 1e-11 px
/// where the distortion is invertible). [`Camera::cam_from_img`] is this with its parameters.
pub fn cam_from_img_params(
    model: CameraModelId,
    params: &[f64],
    pixel: Point2<f64>,
) -> Point2<f64> {
    let (fx, fy) = focal_of(model, params);
    let c = principal_point_of(model, params);
    let distorted = Point2::new((pixel.x - c.x) / fx, (pixel.y - c.y) / fy);
    let tolerance = UNDISTORT_TOLERANCE_PX / fx.abs().max(fy.abs());
    model
        .family()
        .undistort(&params[model.extra_start()..], distorted, tolerance)
}

/// A camera: model, image size in pixels and COLMAP-ordered parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// The camera model, which fixes the layout of `params`.
    pub model: CameraModelId,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Parameters in COLMAP's order for `model` (see [`CameraModelId::params_info`]); focal
    /// lengths and principal point in pixels.
    pub params: Vec<f64>,
}

impl Camera {
    /// Builds a camera, checking the model is supported, the parameter count, that parameters
    /// are finite, focal lengths positive and the size non-zero.
    pub fn new(
        model: CameraModelId,
        width: u32,
        height: u32,
        params: Vec<f64>,
    ) -> Result<Self, GeometryError> {
        let camera = Self {
            model,
            width,
            height,
            params,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Checks a camera built field by field: what `new` checks.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let model = self.model;
        if !model.is_supported() {
            return Err(GeometryError::InvalidCamera(format!(
                "camera model {} is not supported (supported: {})",
                model.name(),
                CameraModelId::SUPPORTED.map(|m| m.name()).join(", ")
            )));
        }
        if self.params.len() != model.num_params() {
            return Err(GeometryError::InvalidCamera(format!(
                "{} needs {} parameters ({}), got {}",
                model.name(),
                model.num_params(),
                model.params_info(),
                self.params.len()
            )));
        }
        if let Some(i) = self.params.iter().position(|p| !p.is_finite()) {
            return Err(GeometryError::InvalidCamera(format!(
                "{} parameter {i} is not finite ({})",
                model.name(),
                self.params[i]
            )));
        }
        // The size guard: images and buffers of this size are allocated from this camera.
        if self.width > 0 && self.height > 0 {
            sherd_io::check_image_size(self.width.into(), self.height.into(), "camera")
                .map_err(|e| GeometryError::InvalidCamera(e.message))?;
        }
        let (fx, fy) = self.focal_lengths();
        // A negative focal length mirrors the image: no lens gives one, and COLMAP's
        // bogus-parameter check refuses it too.
        if !(fx > 0.0 && fy > 0.0) {
            return Err(GeometryError::InvalidCamera(format!(
                "{} focal length ({fx}, {fy}) must be positive",
                model.name()
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(GeometryError::InvalidCamera(format!(
                "{} size {}x{} must be positive",
                model.name(),
                self.width,
                self.height
            )));
        }
        Ok(())
    }

    /// COLMAP's initial camera when nothing is known: SIMPLE_RADIAL, f = 1.2 max(w, h),
    /// principal point at the centre, no distortion.
    pub fn colmap_default(width: u32, height: u32) -> Self {
        Self {
            model: CameraModelId::SimpleRadial,
            width,
            height,
            params: vec![
                1.2 * width.max(height) as f64,
                width as f64 / 2.0,
                height as f64 / 2.0,
                0.0,
            ],
        }
    }

    /// Builds the pinhole camera of a calibration matrix (`PINHOLE`, or `SIMPLE_PINHOLE` when
    /// fx == fy). Skew is ignored.
    pub fn from_calibration_matrix(
        width: u32,
        height: u32,
        k: &Matrix3<f64>,
    ) -> Result<Self, GeometryError> {
        let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
        if fx == fy {
            Self::new(
                CameraModelId::SimplePinhole,
                width,
                height,
                vec![fx, cx, cy],
            )
        } else {
            Self::new(CameraModelId::Pinhole, width, height, vec![fx, fy, cx, cy])
        }
    }

    /// (fx, fy); both equal `f` for single-focal models.
    pub fn focal_lengths(&self) -> (f64, f64) {
        focal_of(self.model, &self.params)
    }

    /// Principal point (cx, cy) in pixels.
    pub fn principal_point(&self) -> Point2<f64> {
        principal_point_of(self.model, &self.params)
    }

    /// The distortion parameters (everything after the principal point).
    pub fn extra_params(&self) -> &[f64] {
        &self.params[self.model.extra_start()..]
    }

    /// The calibration matrix K (focal lengths and principal point; distortion not included).
    pub fn calibration_matrix(&self) -> Matrix3<f64> {
        let (fx, fy) = self.focal_lengths();
        let c = self.principal_point();
        Matrix3::new(fx, 0.0, c.x, 0.0, fy, c.y, 0.0, 0.0, 1.0)
    }

    /// True if the model has no distortion (its pixels follow K exactly).
    pub fn is_pinhole(&self) -> bool {
        matches!(self.model.family(), Family::None)
    }

    /// Pixel of a normalised image point (on the z = 1 plane), distortion applied.
    pub fn img_from_cam(&self, xy: Point2<f64>) -> Point2<f64> {
        let d = self.model.family().distort(self.extra_params(), xy);
        let (fx, fy) = self.focal_lengths();
        let c = self.principal_point();
        Point2::new(fx * d.point.x + c.x, fy * d.point.y + c.y)
    }

    /// Normalised image point (z = 1 plane) of a pixel, distortion removed by Newton iterations
    /// with the analytic Jacobian (residual below 1e-11 px where the distortion is invertible).
    pub fn cam_from_img(&self, pixel: Point2<f64>) -> Point2<f64> {
        cam_from_img_params(self.model, &self.params, pixel)
    }

    /// Pixel of a camera-frame point; `None` if it is not in front of the camera.
    pub fn project(&self, point_in_cam: &Vector3<f64>) -> Option<Point2<f64>> {
        if point_in_cam.z.is_nan() || point_in_cam.z <= 0.0 {
            return None;
        }
        let xy = Point2::new(
            point_in_cam.x / point_in_cam.z,
            point_in_cam.y / point_in_cam.z,
        );
        let pixel = self.img_from_cam(xy);
        (pixel.x.is_finite() && pixel.y.is_finite()).then_some(pixel)
    }

    /// Unit viewing ray (camera frame) through a pixel.
    pub fn ray_in_cam(&self, pixel: Point2<f64>) -> Unit<Vector3<f64>> {
        let xy = self.cam_from_img(pixel);
        Unit::new_normalize(Vector3::new(xy.x, xy.y, 1.0))
    }

    /// Projection of a camera-frame point with its Jacobians w.r.t. the point and the
    /// parameters; `None` if the point is not in front of the camera.
    pub fn project_with_jacobians(
        &self,
        point_in_cam: &Vector3<f64>,
    ) -> Option<ProjectionJacobians> {
        project_params_with_jacobians(self.model, &self.params, point_in_cam)
    }

    /// Rescales the camera for an image resized by (scale_x, scale_y), as COLMAP's
    /// `Camera::Rescale`: the new size is rounded, the principal point and focal lengths are
    /// scaled by the effective ratio new/old size (single focal lengths by the mean ratio);
    /// distortion parameters are unchanged.
    pub fn rescaled(&self, scale_x: f64, scale_y: f64) -> Result<Self, GeometryError> {
        if !(scale_x > 0.0 && scale_y > 0.0 && scale_x.is_finite() && scale_y.is_finite()) {
            return Err(GeometryError::InvalidCamera(format!(
                "rescale factors must be positive and finite, got ({scale_x}, {scale_y})"
            )));
        }
        let new_width = (scale_x * self.width as f64).round();
        let new_height = (scale_y * self.height as f64).round();
        if !(1.0..=u32::MAX as f64).contains(&new_width)
            || !(1.0..=u32::MAX as f64).contains(&new_height)
        {
            return Err(GeometryError::InvalidCamera(format!(
                "rescaling {}x{} by ({scale_x}, {scale_y}) gives an empty or oversized image",
                self.width, self.height
            )));
        }
        self.rescaled_to(new_width as u32, new_height as u32)
    }

    /// Rescales the camera to a new image size (COLMAP's `Camera::Rescale(width, height)`).
    pub fn rescaled_to(&self, new_width: u32, new_height: u32) -> Result<Self, GeometryError> {
        self.validate()?;
        if new_width == 0 || new_height == 0 || self.width == 0 || self.height == 0 {
            return Err(GeometryError::InvalidCamera(format!(
                "cannot rescale {}x{} to {new_width}x{new_height}",
                self.width, self.height
            )));
        }
        sherd_io::check_image_size(new_width.into(), new_height.into(), "rescaled camera")
            .map_err(|e| GeometryError::InvalidCamera(e.message))?;
        let sx = new_width as f64 / self.width as f64;
        let sy = new_height as f64 / self.height as f64;
        let mut params = self.params.clone();
        let start = self.model.extra_start();
        params[start - 2] *= sx;
        params[start - 1] *= sy;
        if self.model.has_single_focal() {
            params[0] *= (sx + sy) / 2.0;
        } else {
            params[0] *= sx;
            params[1] *= sy;
        }
        Ok(Self {
            model: self.model,
            width: new_width,
            height: new_height,
            params,
        })
    }
}
