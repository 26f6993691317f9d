//! The whole selection on a mesh seen by a known HSI camera: descriptors, face buffer, visible
//! surface, rim map, pXRF squares, Raman points.

use crate::camera::HsiCamera;
use crate::descriptors::MeshDescriptors;
use crate::facebuffer::{face_buffer, ray_caster, visible_faces, FaceBuffer};
use crate::labels::LabelImage;
use crate::raman::{RamanCluster, RamanContext, RamanOptions};
use crate::rim::{RimMap, RimOptions};
use crate::xrf::{candidates, select_xrf, vertex_tree, XrfOptions, XrfTarget};
use crate::TargetsError;

/// All options of the selection.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TargetOptions {
    /// Rim map options.
    pub rim: RimOptions,
    /// pXRF selection options.
    pub xrf: XrfOptions,
    /// Raman selection options.
    pub raman: RamanOptions,
}

impl TargetOptions {
    /// The reference's rules for rim and pXRF (for comparisons with it).
    pub fn reference() -> Self {
        Self {
            rim: RimOptions::reference(),
            xrf: crate::xrf::XrfOptions::reference(),
            raman: RamanOptions::reference(),
        }
    }

    /// Checks positive pXRF scales and rim distances, a rim angle in (0, 180) degrees, a finite
    /// non-negative Raman margin and candidate limits of at least 2.
    pub fn validate(&self) -> Result<(), TargetsError> {
        let bad = |m: &str| Err(TargetsError::InvalidOptions(m.to_string()));
        if self.xrf.scales.is_empty() || self.xrf.scales.iter().any(|s| s.is_nan() || *s <= 0.0) {
            return bad("pXRF scales must be positive");
        }
        let positive = |v: f64| v > 0.0;
        if !positive(self.xrf.min_rim_dist_cm) || !positive(self.raman.min_rim_dist_cm) {
            return bad("rim distance must be positive");
        }
        if !positive(self.rim.rim_angle_deg) || self.rim.rim_angle_deg >= 180.0 {
            return bad("rim angle must be in (0, 180) degrees");
        }
        if !(self.raman.margin_px >= 0.0 && self.raman.margin_px.is_finite()) {
            return bad("the Raman margin must be a finite number of pixels >= 0");
        }
        if self.raman.max_pixels_per_blob < 2 || self.xrf.max_candidates == 0 {
            return bad("candidate limits must be at least 2");
        }
        Ok(())
    }
}

/// Result of a selection.
pub struct Selection {
    /// Per-vertex descriptors (cm) the selection ran on.
    pub descriptors: MeshDescriptors,
    /// The HSI camera's face buffer.
    pub buffer: FaceBuffer,
    /// Per face: seen in the face buffer.
    pub visible_face: Vec<bool>,
    /// Number of faces seen.
    pub num_visible_faces: usize,
    /// The rim map.
    pub rim: RimMap,
    /// The pXRF squares, best first.
    pub xrf: Vec<XrfTarget>,
    /// Empty when no label image was given.
    pub raman: Vec<RamanCluster>,
}

/// Runs the selection. `camera` is in the cm frame of `descriptors`; `buffer` may be supplied by
/// another producer (it must match the camera's size), otherwise it is ray cast here.
pub fn select_targets(
    descriptors: MeshDescriptors,
    camera: &HsiCamera,
    labels: Option<&LabelImage>,
    buffer: Option<FaceBuffer>,
    options: &TargetOptions,
) -> Result<Selection, TargetsError> {
    options.validate()?;
    camera.validate()?;
    if let Some(l) = labels {
        if (l.width, l.height) != (camera.width(), camera.height()) {
            return Err(TargetsError::InvalidLabels(format!(
                "label image is {}x{} but the HSI camera is {}x{}",
                l.width,
                l.height,
                camera.width(),
                camera.height()
            )));
        }
    }
    let buffer = match buffer {
        Some(b) if (b.width, b.height) == (camera.width(), camera.height()) => b,
        Some(b) => {
            return Err(TargetsError::InvalidOptions(format!(
                "face buffer is {}x{} but the camera is {}x{}",
                b.width,
                b.height,
                camera.width(),
                camera.height()
            )))
        }
        None => face_buffer(
            &ray_caster(&descriptors.positions_cm, &descriptors.faces)?,
            camera,
        )?,
    };
    let visible_face = visible_faces(&buffer, descriptors.faces.len());
    let num_visible_faces = visible_face.iter().filter(|&&v| v).count();
    if num_visible_faces == 0 {
        return Err(TargetsError::NothingVisible(format!(
            "camera centre at {:?} cm, {} faces",
            camera.centre_in_world().coords.as_slice(),
            descriptors.faces.len()
        )));
    }
    let rim = RimMap::build(
        &descriptors,
        &visible_face,
        &camera.centre_in_world(),
        &options.rim,
    );
    let tree = vertex_tree(&descriptors)
        .ok_or_else(|| TargetsError::InvalidMesh("cannot index the vertices".into()))?;
    let cands = candidates(&descriptors, &visible_face, &options.xrf);
    let xrf = select_xrf(&descriptors, &tree, &cands, &rim, &[], &options.xrf);
    let raman = match labels {
        Some(labels) => RamanContext {
            desc: &descriptors,
            camera,
            buffer: &buffer,
            labels,
            rim: &rim,
            options: &options.raman,
        }
        .select(&xrf),
        None => Vec::new(),
    };
    Ok(Selection {
        descriptors,
        buffer,
        visible_face,
        num_visible_faces,
        rim,
        xrf,
        raman,
    })
}
