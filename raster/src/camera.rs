//! COLMAP camera models: parameter layout, projection, unprojection, Jacobians.
//!
//! Conventions follow COLMAP: the centre of the top-left pixel is (0.5, 0.5); parameters are
//! stored in COLMAP's order (`f, cx, cy, k` for SIMPLE_RADIAL, and so on).

use crate::RasterError;

/// COLMAP's camera model ids (the numbers stored in `cameras.bin`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CameraModelId {
    SimplePinhole = 0,
    Pinhole = 1,
    SimpleRadial = 2,
    Radial = 3,
    OpenCv = 4,
    OpenCvFisheye = 5,
    FullOpenCv = 6,
    Fov = 7,
    SimpleRadialFisheye = 8,
    RadialFisheye = 9,
    ThinPrismFisheye = 10,
}

impl CameraModelId {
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

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == name)
    }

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
}

/// A camera: model, image size in pixels and COLMAP-ordered parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub model: CameraModelId,
    pub width: u32,
    pub height: u32,
    pub params: Vec<f64>,
}

impl Camera {
    /// Builds a camera, checking the parameter count.
    pub fn new(
        model: CameraModelId,
        width: u32,
        height: u32,
        params: Vec<f64>,
    ) -> Result<Self, RasterError> {
        if params.len() != model.num_params() {
            return Err(RasterError::InvalidCamera(format!(
                "{} needs {} parameters, got {}",
                model.name(),
                model.num_params(),
                params.len()
            )));
        }
        Ok(Self {
            model,
            width,
            height,
            params,
        })
    }
}
