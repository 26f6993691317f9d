//! Growing one model call by call as photos arrive (`sherd watch`): the model so far and the
//! current input in, the model with every image that now registers out.
//!
//! Each call rebuilds the tracks from all verified matches (union-find only merges, so every
//! point of the model lies inside one new track) and seeds the mapper with the model's poses,
//! cameras and points, then goes on exactly as the batch mapper's loop: next-best-view,
//! registration, triangulation, local or global BA by COLMAP's growth schedule. With `finish`
//! it ends as the batch mapper ends (the last global refinement, the principal point when the
//! options ask for it). Cost per call: the track rebuild and the seeding are linear in the
//! matches and observations (tens of milliseconds for 200 photos); the rest is what the batch
//! mapper spends on the same registrations.

use super::tracks::build_tracks;
use super::{extend, finish, initialise, to_reconstruction, Growth, MapperInput, MapperOptions};
use super::{Control, State};
use crate::ba::BaError;
use crate::model::{ImageId, Reconstruction};
use std::collections::HashMap;

/// Where a model grown by [`continue_model`] stands between calls: what the batch mapper keeps
/// in its loop besides the model itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelGrowth {
    /// Registered images in registration order (ids of the input images).
    pub order: Vec<ImageId>,
    /// The initial pair (its two-view tracks are triangulated even when
    /// [`MapperOptions::tri_ignore_two_view_tracks`] is set).
    pub initial_pair: Option<(ImageId, ImageId)>,
    /// Registered images and 3D points at the last global BA.
    pub last_global: (usize, usize),
}

/// The model after a [`continue_model`] call.
#[derive(Debug, Clone)]
pub struct ContinuedModel {
    /// Every input image (unregistered ones too), the common and own cameras, the points.
    pub reconstruction: Reconstruction,
    /// What the next call needs.
    pub growth: ModelGrowth,
    /// What the principal point's last refinement decided (`finish` with
    /// [`super::PrincipalPointRefinement::Auto`] only).
    pub principal_point: Option<super::PrincipalPointReport>,
}

/// Grows `model` (the result of the previous call, or an empty reconstruction with a default
/// `growth` to start) with the images of `input` that now register. Images are matched by id;
/// the model's observations must use the keypoints of `input` (an image whose features changed
/// must be removed from the model first). Until a model exists, an initial pair is sought with
/// COLMAP's triangulation angle (its relaxed angle only with `finish`, when no more views will
/// come). `finish`: end with the batch mapper's last refinements.
pub fn continue_model(
    input: &MapperInput,
    model: &Reconstruction,
    growth: &ModelGrowth,
    options: &MapperOptions,
    control: &Control,
    finish_model: bool,
) -> Result<ContinuedModel, BaError> {
    input.validate()?;
    options.validate()?;
    let (tracks, feature_track) = build_tracks(input);
    let mut state = State::new(
        input,
        tracks,
        feature_track,
        vec![false; input.images.len()],
    );
    let index: HashMap<ImageId, usize> = input
        .images
        .iter()
        .enumerate()
        .map(|(i, image)| (image.id, i))
        .collect();
    let seeded = seed(&mut state, model, growth, &index);
    let growth = match seeded {
        Some(g) => Some(g),
        None => initialise(&mut state, options, finish_model)?,
    };
    let Some(mut growth) = growth else {
        return Ok(ContinuedModel {
            reconstruction: to_reconstruction(&state),
            growth: ModelGrowth::default(),
            principal_point: None,
        });
    };
    // New matches may let points of the model take more views, and new tracks be triangulated.
    state.triangulate(options);
    extend(&mut state, &mut growth, options, control)?;
    let mut principal_point = None;
    if finish_model {
        control.check()?;
        principal_point = finish(&mut state, options)?;
    }
    let id = |i: usize| input.images[i].id;
    Ok(ContinuedModel {
        reconstruction: to_reconstruction(&state),
        growth: ModelGrowth {
            order: growth.order.iter().map(|&i| id(i)).collect(),
            initial_pair: Some((id(state.gauge.0), id(state.gauge.1))),
            last_global: growth.last_global,
        },
        principal_point,
    })
}

/// Puts the model's cameras, poses and points into `state`. `None` when the model has fewer
/// than two registered images of the input (nothing to go on from).
fn seed(
    state: &mut State,
    model: &Reconstruction,
    growth: &ModelGrowth,
    index: &HashMap<ImageId, usize>,
) -> Option<Growth> {
    let input = state.input;
    for (c, camera) in state.cameras.iter_mut().enumerate() {
        let id = crate::model::CameraId(c as u32 + 1);
        if let Some(record) = model.cameras.get(&id) {
            let same_kind = record.camera.model == camera.model
                && (record.camera.width, record.camera.height) == (camera.width, camera.height)
                && record.camera.params.len() == camera.params.len();
            if same_kind {
                *camera = record.camera.clone();
            }
        }
    }
    for image in model.images.values().filter(|i| i.registered) {
        if let Some(&i) = index.get(&image.id) {
            state.poses[i] = Some(image.cam_from_world);
        }
    }
    let mut order: Vec<usize> = growth
        .order
        .iter()
        .filter_map(|id| index.get(id).copied())
        .filter(|&i| state.poses[i].is_some())
        .collect();
    // Registered images the growth record does not list (a model read from disk) keep id order.
    let listed: std::collections::HashSet<usize> = order.iter().copied().collect();
    order.extend(
        (0..state.poses.len()).filter(|i| state.poses[*i].is_some() && !listed.contains(i)),
    );
    if order.len() < 2 {
        state.poses.iter_mut().for_each(|p| *p = None);
        return None;
    }
    state.gauge = growth
        .initial_pair
        .and_then(|(a, b)| Some((*index.get(&a)?, *index.get(&b)?)))
        .unwrap_or((order[0], order[1]));
    for point in model.points3d.values() {
        let obs: Vec<(usize, u32)> = point
            .track
            .iter()
            .filter_map(|e| {
                let i = *index.get(&e.image_id)?;
                let k = e.point2d_idx;
                (state.poses[i].is_some() && (k as usize) < input.images[i].keypoints.len())
                    .then_some((i, k))
            })
            .collect();
        // The track most of its observations fall in (after a merge with another, or a
        // feature dropped for a conflict, some may lie elsewhere or nowhere).
        let mut votes: HashMap<u32, usize> = HashMap::new();
        for &(i, k) in &obs {
            if let Some(t) = state.feature_track[i][k as usize] {
                *votes.entry(t).or_default() += 1;
            }
        }
        let Some((t, _)) = votes
            .into_iter()
            .max_by_key(|&(t, n)| (n, std::cmp::Reverse(t)))
        else {
            continue;
        };
        let used: Vec<(usize, u32)> = obs
            .into_iter()
            .filter(|&(i, k)| state.feature_track[i][k as usize] == Some(t))
            .collect();
        let slot = &mut state.points[t as usize];
        if used.len() >= 2 && slot.as_ref().is_none_or(|(_, u)| u.len() < used.len()) {
            *slot = Some((point.xyz.coords, used));
        }
    }
    Some(Growth {
        order,
        last_global: growth.last_global,
    })
}
