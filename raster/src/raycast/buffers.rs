//! Per-pixel buffers of a mesh seen by a view: face ids with barycentrics, depth, masks,
//! normals. Rows are cast in parallel (rayon); nothing is allocated per pixel.

use rayon::prelude::*;

use super::{caster::Hit, dilate::dilate_disk, view::View, RayCaster};

/// Face id (-1 where no hit), barycentrics (u, v) of the hit and camera-frame depth (0 where
/// no hit), row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceBuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Hit face index per pixel, -1 where no hit.
    pub face: Vec<i32>,
    /// Barycentrics (u, v) of the hit per pixel (see [`Hit`](crate::raycast::Hit)).
    pub barycentric: Vec<[f32; 2]>,
    /// Camera-frame depth (z) of the hit per pixel, 0 where no hit.
    pub depth: Vec<f32>,
}

/// Camera-frame depth (z) per pixel, 0 where no hit.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Depth per pixel, row-major, top row first.
    pub depth: Vec<f32>,
}

/// A binary mask: 255 inside, 0 outside.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskBuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// One byte per pixel, row-major, top row first.
    pub data: Vec<u8>,
}

/// Unit normals per pixel, zero where no hit.
#[derive(Debug, Clone, PartialEq)]
pub struct NormalBuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Normal per pixel, row-major, top row first.
    pub normals: Vec<[f32; 3]>,
}

/// The frame normals are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalFrame {
    /// The world (model) frame.
    #[default]
    World,
    /// The camera frame of the view (`cam_from_world` applied).
    Camera,
}

/// Which normal a normal map shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalKind {
    /// Interpolated vertex normals where the mesh has them, else the face normal.
    #[default]
    Shading,
    /// The geometric face normal (winding p0, p1, p2).
    Face,
}

impl MaskBuffer {
    /// Number of pixels set.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&m| m != 0).count()
    }

    /// Whether pixel (col, row) is set; false outside the image.
    pub fn get(&self, col: u32, row: u32) -> bool {
        col < self.width
            && row < self.height
            && self.data[row as usize * self.width as usize + col as usize] != 0
    }

    /// The mask grown by a disk of `radius` pixels (a pixel is set if a set pixel lies within
    /// Euclidean distance `radius`).
    pub fn dilated(&self, radius: u32) -> MaskBuffer {
        MaskBuffer {
            width: self.width,
            height: self.height,
            data: dilate_disk(
                &self.data,
                self.width as usize,
                self.height as usize,
                radius,
            ),
        }
    }

    /// The outline: set pixels with at least one 4-neighbour unset (or on the image border).
    pub fn outline(&self) -> MaskBuffer {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut data = vec![0u8; w * h];
        data.par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(row, out)| {
                for (col, o) in out.iter_mut().enumerate() {
                    let at = |c: usize, r: usize| self.data[r * w + c] != 0;
                    if !at(col, row) {
                        continue;
                    }
                    let edge = col == 0
                        || row == 0
                        || col + 1 == w
                        || row + 1 == h
                        || !at(col - 1, row)
                        || !at(col + 1, row)
                        || !at(col, row - 1)
                        || !at(col, row + 1);
                    if edge {
                        *o = 255;
                    }
                }
            });
        MaskBuffer {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

impl FaceBuffer {
    /// The mask of pixels where a face was hit.
    pub fn mask(&self) -> MaskBuffer {
        MaskBuffer {
            width: self.width,
            height: self.height,
            data: self
                .face
                .iter()
                .map(|&f| if f >= 0 { 255 } else { 0 })
                .collect(),
        }
    }

    /// The depth channel as a [`DepthBuffer`].
    pub fn depth_buffer(&self) -> DepthBuffer {
        DepthBuffer {
            width: self.width,
            height: self.height,
            depth: self.depth.clone(),
        }
    }
}

impl RayCaster {
    /// Casts one ray per pixel and maps each result through `pixel`, row-parallel.
    fn cast_rows<T, F>(&self, view: &impl View, pixel: F) -> Vec<T>
    where
        T: Send + Copy + Default,
        F: Fn(Option<Hit>) -> T + Sync,
    {
        let (w, h) = (view.width() as usize, view.height() as usize);
        let mut out = vec![T::default(); w * h];
        if w == 0 {
            return out;
        }
        out.par_chunks_mut(w).enumerate().for_each(|(row, line)| {
            for (col, o) in line.iter_mut().enumerate() {
                let (origin, dir) = view.ray_in_world(col as u32, row as u32);
                *o = pixel(self.closest_hit(&origin, &dir, 0.0, f64::INFINITY));
            }
        });
        debug_assert_eq!(out.len(), h * w);
        out
    }

    /// Face ids, barycentrics and depth for every pixel of the view.
    pub fn face_buffer(&self, view: &impl View) -> FaceBuffer {
        #[derive(Clone, Copy)]
        struct Px(i32, [f32; 2], f32);
        impl Default for Px {
            fn default() -> Self {
                Px(-1, [0.0; 2], 0.0)
            }
        }
        let pixels = self.cast_rows(view, |hit| match hit {
            Some(h) => Px(h.face as i32, [h.u as f32, h.v as f32], h.t as f32),
            None => Px::default(),
        });
        FaceBuffer {
            width: view.width(),
            height: view.height(),
            face: pixels.iter().map(|p| p.0).collect(),
            barycentric: pixels.iter().map(|p| p.1).collect(),
            depth: pixels.iter().map(|p| p.2).collect(),
        }
    }

    /// Camera-frame depth of every pixel (0 where nothing is hit).
    pub fn depth_buffer(&self, view: &impl View) -> DepthBuffer {
        DepthBuffer {
            width: view.width(),
            height: view.height(),
            depth: self.cast_rows(view, |hit| hit.map_or(0.0, |h| h.t as f32)),
        }
    }

    /// Where the mesh covers the image, grown by a disk of `dilate_radius` pixels (0: none).
    pub fn mask(&self, view: &impl View, dilate_radius: u32) -> MaskBuffer {
        let mask = MaskBuffer {
            width: view.width(),
            height: view.height(),
            data: self.cast_rows(view, |hit| if hit.is_some() { 255u8 } else { 0 }),
        };
        if dilate_radius == 0 {
            mask
        } else {
            mask.dilated(dilate_radius)
        }
    }

    /// The outline of the mesh's mask in the view.
    pub fn silhouette(&self, view: &impl View) -> MaskBuffer {
        self.mask(view, 0).outline()
    }

    /// Unit normals of the visible surface (zero where nothing is hit).
    pub fn normal_buffer(
        &self,
        view: &impl View,
        frame: NormalFrame,
        kind: NormalKind,
    ) -> NormalBuffer {
        let rotation = view.cam_from_world().rotation;
        let normals = self.cast_rows(view, |hit| {
            let Some(h) = hit else {
                return [0.0f32; 3];
            };
            let n_world = match kind {
                NormalKind::Shading => self.shading_normal(&h),
                NormalKind::Face => self.face_normal(h.face),
            };
            let n = match frame {
                NormalFrame::World => n_world,
                NormalFrame::Camera => rotation * n_world,
            };
            [n.x as f32, n.y as f32, n.z as f32]
        });
        NormalBuffer {
            width: view.width(),
            height: view.height(),
            normals,
        }
    }
}
