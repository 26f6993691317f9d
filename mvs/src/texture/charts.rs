//! Charts: connected faces with the same view. Each chart's vertices get their own copies
//! (split where charts meet) with their pixel coordinates in the chart's view.

use std::collections::VecDeque;

use sherd_raster::Mesh;

use super::labeling::Adjacency;
use crate::View;

pub(crate) struct Chart {
    /// The view the chart is cut from; `None` for the faces that no view sees.
    pub view: Option<u32>,
    pub faces: Vec<u32>,
    /// Pixel rectangle `[x0, y0, x1, y1]` (x1, y1 exclusive) of the view's image that holds the
    /// chart and its gutter.
    pub rect: [u32; 4],
}

/// A vertex of the output mesh: an input vertex in one chart.
pub(crate) struct SplitVertex {
    pub original: u32,
    pub chart: u32,
    /// Pixel coordinates in the chart's view (COLMAP convention); zero for unseen charts.
    pub pixel: [f64; 2],
}

pub(crate) struct Charts {
    pub charts: Vec<Chart>,
    /// Chart of every input face.
    pub face_chart: Vec<u32>,
    pub vertices: Vec<SplitVertex>,
    /// The input faces in their order, on split vertices.
    pub faces: Vec<[u32; 3]>,
}

pub(crate) fn build_charts(
    mesh: &Mesh,
    views: &[View],
    labels: &[Option<u32>],
    adjacency: &Adjacency,
    padding: u32,
) -> Charts {
    let num_faces = mesh.faces.len();
    let mut face_chart = vec![u32::MAX; num_faces];
    let mut charts: Vec<Chart> = Vec::new();
    let mut queue = VecDeque::new();
    for seed in 0..num_faces {
        let Some(view) = labels[seed] else {
            continue;
        };
        if face_chart[seed] != u32::MAX {
            continue;
        }
        let id = charts.len() as u32;
        let mut faces = Vec::new();
        face_chart[seed] = id;
        queue.push_back(seed as u32);
        while let Some(f) = queue.pop_front() {
            faces.push(f);
            for &g in adjacency.of(f as usize) {
                if face_chart[g as usize] == u32::MAX && labels[g as usize] == Some(view) {
                    face_chart[g as usize] = id;
                    queue.push_back(g);
                }
            }
        }
        charts.push(Chart {
            view: Some(view),
            faces,
            rect: [0; 4],
        });
    }
    let unseen: Vec<u32> = (0..num_faces as u32)
        .filter(|&f| labels[f as usize].is_none())
        .collect();
    if !unseen.is_empty() {
        let id = charts.len() as u32;
        for &f in &unseen {
            face_chart[f as usize] = id;
        }
        charts.push(Chart {
            view: None,
            faces: unseen,
            rect: [0; 4],
        });
    }

    // Split vertices: a stamp per input vertex remembers its copy in the current chart.
    let mut stamp = vec![u32::MAX; mesh.positions.len()];
    let mut copy = vec![0u32; mesh.positions.len()];
    let mut vertices = Vec::new();
    let mut faces = vec![[0u32; 3]; num_faces];
    for (ci, chart) in charts.iter_mut().enumerate() {
        let view = chart.view.map(|v| &views[v as usize]);
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for &f in &chart.faces {
            let mut out = [0u32; 3];
            for (k, &v) in mesh.faces[f as usize].iter().enumerate() {
                if stamp[v as usize] != ci as u32 {
                    stamp[v as usize] = ci as u32;
                    copy[v as usize] = vertices.len() as u32;
                    let pixel = view
                        .and_then(|view| {
                            view.project(&mesh.positions[v as usize].coords.cast::<f64>())
                        })
                        .map_or([0.0; 2], |(u, v, _)| [u, v]);
                    for d in 0..2 {
                        lo[d] = lo[d].min(pixel[d]);
                        hi[d] = hi[d].max(pixel[d]);
                    }
                    vertices.push(SplitVertex {
                        original: v,
                        chart: ci as u32,
                        pixel,
                    });
                }
                out[k] = copy[v as usize];
            }
            faces[f as usize] = out;
        }
        if let Some(view) = view {
            let (w, h) = (view.camera.width as f64, view.camera.height as f64);
            let pad = padding as f64;
            chart.rect = [
                (lo[0].floor() - pad).clamp(0.0, w) as u32,
                (lo[1].floor() - pad).clamp(0.0, h) as u32,
                (hi[0].ceil() + pad).clamp(0.0, w) as u32,
                (hi[1].ceil() + pad).clamp(0.0, h) as u32,
            ];
        }
    }
    Charts {
        charts,
        face_chart,
        vertices,
        faces,
    }
}
