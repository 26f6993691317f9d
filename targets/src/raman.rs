//! Raman target selection per spectral cluster (reference spec §7), from a label image of cluster
//! ids. Pixel constants of the reference (defined on a 512-px cube) are scaled to the label
//! image's size, and every pixel quantity is in the label image's own frame (spec §11.9).

use nalgebra::{Point3, Vector3};

use crate::camera::HsiCamera;
use crate::descriptors::MeshDescriptors;
use crate::facebuffer::{hit, interpolate_scalar, interpolate_vector, FaceBuffer};
use crate::labels::{chamfer_distance, components, Component, LabelImage, Mask};
use crate::rim::RimMap;
use crate::xrf::XrfTarget;

/// Raman options; pixel values are for a 512-px image and are scaled with the label image.
#[derive(Debug, Clone, PartialEq)]
pub struct RamanOptions {
    /// Targets per cluster at most, reused pXRF targets included. Default 3.
    pub max_per_cluster: usize,
    /// A cluster with fewer targets found is skipped. Default 2.
    pub min_per_cluster: usize,
    /// Connected parts of a cluster with fewer pixels are dropped (not scaled). Default 10.
    pub min_blob_px: usize,
    /// Half the side of a Raman spot (cm): targets stay at least `2.1 * half_size_cm` apart.
    /// Default 0.35.
    pub half_size_cm: f64,
    /// Smallest distance between targets (cm), also to earlier clusters' and reused pXRF
    /// targets. Default 0.8.
    pub gap_cm: f64,
    /// Distance to the rim (cm) below which the graded rim deficit penalises a pixel. Default 1.
    pub min_rim_dist_cm: f64,
    /// Weight of the rim deficit in the score. Default 2.
    pub weight_rim: f64,
    /// Weight of the closeness to other clusters in the score. Default 1.
    pub weight_other: f64,
    /// Distance to another cluster (pixels, scaled) below which a pixel is penalised. Default 16.
    pub other_gap_px: f64,
    /// Score added per pixel of distance from the blob's centroid (scaled). Default 0.03.
    pub centre_pull_per_px: f64,
    /// Interior pixels scored per blob at most (evenly subsampled; not scaled). Default 80.
    pub max_pixels_per_blob: usize,
    /// Interior pixels are those at least this fraction of the blob's largest inside depth (and
    /// at least 1 pixel) inside it. Default 0.4.
    pub interior_fraction: f64,
    /// Closing size (pixels, scaled to odd) of a cluster when pXRF targets are assigned to it.
    /// Default 15.
    pub xrf_close_px: usize,
    /// Closing size (pixels, scaled to odd) of the other clusters before their distance is taken.
    /// Default 7.
    pub other_close_px: usize,
    /// Closing size (pixels, scaled to odd) of a blob before its inside depth is taken. Default 5.
    pub blob_close_px: usize,
    /// Every target (and every pXRF target a cluster claims) lies at least this many pixels of
    /// the label image inside its cluster (the closed blob), so that an error of the HSI pose
    /// or of the cluster boundary this large still leaves it on the cluster's material. In the
    /// label image's own pixels (not scaled: it stands for a measured registration error).
    /// The reference: 0.
    pub margin_px: f64,
    /// When the blobs give fewer targets than wanted (blobs too thin for the margin, specks),
    /// split the largest blob along its axis and place the others there. The reference: off.
    pub split_when_short: bool,
}

impl Default for RamanOptions {
    fn default() -> Self {
        Self {
            max_per_cluster: 3,
            min_per_cluster: 2,
            min_blob_px: 10,
            half_size_cm: 0.35,
            gap_cm: 0.8,
            min_rim_dist_cm: 1.0,
            weight_rim: 2.0,
            weight_other: 1.0,
            other_gap_px: 16.0,
            centre_pull_per_px: 0.03,
            max_pixels_per_blob: 80,
            interior_fraction: 0.4,
            xrf_close_px: 15,
            other_close_px: 7,
            blob_close_px: 5,
            margin_px: DEFAULT_MARGIN_PX,
            split_when_short: true,
        }
    }
}

/// Default [`RamanOptions::margin_px`]: twice the about one pixel that cluster boundaries and a
/// guided HSI registration (sub-pixel residuals) are off by.
pub const DEFAULT_MARGIN_PX: f64 = 2.0;

impl RamanOptions {
    /// The reference's rules: no margin inside the cluster.
    pub fn reference() -> Self {
        Self {
            margin_px: 0.0,
            split_when_short: false,
            ..Self::default()
        }
    }
}

/// Where a Raman target comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RamanSource {
    /// A pXRF target that projects into the cluster, reused.
    Xrf,
    /// Found by the cluster's own search.
    Auto,
}

/// One Raman target.
#[derive(Debug, Clone, PartialEq)]
pub struct RamanTarget {
    /// 1-based rank in its cluster.
    pub rank: usize,
    /// Where it comes from.
    pub source: RamanSource,
    /// The pXRF target's rank, for a reused one.
    pub xrf_rank: Option<usize>,
    /// Surface point (mesh frame, cm).
    pub point_cm: Point3<f64>,
    /// Unit surface normal there.
    pub normal: Vector3<f64>,
    /// Pixel (x = column, y = row, continuous) in the label image.
    pub pixel: Option<[f64; 2]>,
    /// Pixel count of the blob or sub-blob it came from.
    pub n_px: Option<usize>,
    /// Face hit (searched targets).
    pub face: Option<u32>,
    /// Distance to the rim (cm); `None` when there is no rim.
    pub rim_dist_cm: Option<f64>,
    /// Score of the pick (lower is better); `None` for fallbacks and reused targets.
    pub score: Option<f64>,
}

impl RamanTarget {
    /// `Rank N (XRF)` or `Rank N (auto)`.
    pub fn label(&self) -> String {
        match self.source {
            RamanSource::Xrf => format!("Rank {} (XRF)", self.rank),
            RamanSource::Auto => format!("Rank {} (auto)", self.rank),
        }
    }
}

/// One cluster's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct RamanCluster {
    /// Position in the extracted list (largest first).
    pub cluster: usize,
    /// The id in the label image.
    pub label_id: u16,
    /// Its colour in the cluster image (the `sherd_segment` palette).
    pub color: [u8; 3],
    /// Pixels of the cluster (small parts dropped).
    pub n_px: usize,
    /// True when the cluster got no targets (see `reason`).
    pub skipped: bool,
    /// Why it was skipped, short.
    pub reason: Option<String>,
    /// Why it was skipped, in a sentence.
    pub detail: Option<String>,
    /// Faces its pixels see.
    pub n_faces: Option<usize>,
    /// Vertices of those faces.
    pub n_verts: Option<usize>,
    /// Its targets, by rank.
    pub targets: Vec<RamanTarget>,
    /// Faces mapped by the cluster's pixels (for PLY painting).
    pub faces: Vec<u32>,
    /// Its pixels in the label image.
    pub mask: Mask,
}

/// The colour the cluster image gives label `label_id` (1-based) when `num_labels` clusters
/// exist: the same palette as `sherd_segment`'s cluster PNG, so reports and images agree.
pub fn label_color(label_id: u16, num_labels: usize) -> [u8; 3] {
    let colors = sherd_segment::postprocess::palette(num_labels.max(label_id as usize));
    colors
        .get((label_id as usize).saturating_sub(1))
        .copied()
        .unwrap_or([0, 0, 0])
}

/// Extracted cluster masks, largest first (ties by id); components under `min_blob_px` dropped.
pub fn extract_clusters(labels: &LabelImage, min_blob_px: usize) -> Vec<(u16, Mask)> {
    let (w, h) = (labels.width as usize, labels.height as usize);
    let mut ids: Vec<u16> = labels.labels.iter().cloned().filter(|&l| l != 0).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut out = Vec::new();
    for id in ids {
        let mut m = Mask::new(w, h);
        for (d, &l) in m.data.iter_mut().zip(&labels.labels) {
            *d = l == id;
        }
        let mut kept = Mask::new(w, h);
        for comp in components(&m)
            .iter()
            .filter(|c| c.pixels.len() >= min_blob_px)
        {
            for &(r, c) in &comp.pixels {
                kept.data[r as usize * w + c as usize] = true;
            }
        }
        if kept.any() {
            out.push((id, kept));
        }
    }
    out.sort_by(|a, b| b.1.count().cmp(&a.1.count()).then(a.0.cmp(&b.0)));
    out
}

fn scaled_odd(k: usize, f: f64) -> usize {
    let s = (k as f64 * f).round().max(1.0) as usize;
    if s.is_multiple_of(2) {
        s + 1
    } else {
        s
    }
}

/// Everything the per-cluster search needs.
pub struct RamanContext<'a> {
    /// Mesh descriptors (cm).
    pub desc: &'a MeshDescriptors,
    /// The HSI camera.
    pub camera: &'a HsiCamera,
    /// The camera's face buffer (the label image's size).
    pub buffer: &'a FaceBuffer,
    /// The cluster label image.
    pub labels: &'a LabelImage,
    /// The rim map.
    pub rim: &'a RimMap,
    /// Raman options.
    pub options: &'a RamanOptions,
}

/// A chosen surface point: point, face, barycentrics, pixel (x, y), score.
type Pick = (Point3<f64>, u32, [f64; 3], (f64, f64), Option<f64>);

struct Candidate {
    pixels: Vec<(u32, u32)>,
    centroid: (f64, f64),
}

impl RamanContext<'_> {
    fn scale(&self) -> f64 {
        self.labels.width.max(self.labels.height) as f64 / 512.0
    }

    /// Surface point through a pixel, accepted only if its face belongs to the cluster's face
    /// set and the face's centre projects into the cluster (face-buffer consistency).
    fn pixel_hit(
        &self,
        col: u32,
        row: u32,
        face_in_cluster: &[bool],
        label_id: u16,
    ) -> Option<(Point3<f64>, u32, [f64; 3])> {
        let hit = hit(
            self.buffer,
            self.camera,
            &self.desc.positions_cm,
            &self.desc.faces,
            col,
            row,
        )?;
        if !face_in_cluster[hit.face as usize] {
            return None;
        }
        let f = self.desc.faces[hit.face as usize];
        let centre = Point3::from(
            f.iter().fold(Vector3::zeros(), |a, &v| {
                a + self.desc.positions_cm[v as usize].coords
            }) / 3.0,
        );
        let (u, v) = self.camera.project(&centre)?;
        let (cu, cv) = (u.floor(), v.floor());
        if cu < 0.0 || cv < 0.0 || cu >= self.labels.width as f64 || cv >= self.labels.height as f64
        {
            return None;
        }
        if self.labels.get(cu as u32, cv as u32) != label_id {
            return None;
        }
        Some((hit.point_in_world, hit.face, hit.bary))
    }

    fn normal_at(&self, face: u32, bary: &[f64; 3]) -> Vector3<f64> {
        let n = interpolate_vector(&self.desc.normals, &self.desc.faces[face as usize], bary);
        n / (n.norm() + 1e-20)
    }

    /// Runs the whole Raman stage: XRF reuse, then the per-cluster search, largest cluster first.
    pub fn select(&self, xrf: &[XrfTarget]) -> Vec<RamanCluster> {
        let opts = self.options;
        let f = self.scale();
        let (w, h) = (self.labels.width as usize, self.labels.height as usize);
        let clusters = extract_clusters(self.labels, opts.min_blob_px);
        let num_labels = clusters
            .iter()
            .map(|(id, _)| *id as usize)
            .max()
            .unwrap_or(0);
        let reuse = self.assign_xrf(&clusters, xrf, scaled_odd(opts.xrf_close_px, f));
        let mut placed: Vec<Point3<f64>> = Vec::new();
        let mut out = Vec::new();
        let nf = self.desc.faces.len();
        for (ci, (id, mask)) in clusters.iter().enumerate() {
            let mut face_in = vec![false; nf];
            for (p, _) in mask.data.iter().enumerate().filter(|(_, m)| **m) {
                let fi = self.buffer.face[p];
                if fi >= 0 && (fi as usize) < nf {
                    face_in[fi as usize] = true;
                }
            }
            let faces: Vec<u32> = (0..nf as u32).filter(|&f| face_in[f as usize]).collect();
            let mut rec = RamanCluster {
                cluster: ci,
                label_id: *id,
                color: label_color(*id, num_labels),
                n_px: mask.count(),
                skipped: true,
                reason: None,
                detail: None,
                n_faces: None,
                n_verts: None,
                targets: Vec::new(),
                faces: faces.clone(),
                mask: mask.clone(),
            };
            if faces.is_empty() {
                rec.reason = Some("no 3d faces".into());
                rec.detail = Some("no pixel of the cluster sees the mesh".into());
                out.push(rec);
                continue;
            }
            let mut verts: Vec<u32> = faces
                .iter()
                .flat_map(|&f| self.desc.faces[f as usize])
                .collect();
            verts.sort_unstable();
            verts.dedup();
            rec.n_faces = Some(faces.len());
            rec.n_verts = Some(verts.len());
            let reused: Vec<RamanTarget> = reuse[ci].clone();
            let n_remaining = opts.max_per_cluster.saturating_sub(reused.len());
            let mut auto = Vec::new();
            if n_remaining > 0 {
                let mut other = Mask::new(w, h);
                for (cj, (_, m)) in clusters.iter().enumerate() {
                    if cj != ci {
                        for (o, &b) in other.data.iter_mut().zip(&m.data) {
                            *o |= b;
                        }
                    }
                }
                let d_other = other
                    .any()
                    .then(|| chamfer_distance(&other.close(scaled_odd(opts.other_close_px, f))));
                let mut avoid = placed.clone();
                avoid.extend(reused.iter().map(|t| t.point_cm));
                auto =
                    self.find_targets(mask, *id, &face_in, d_other.as_deref(), &avoid, n_remaining);
            }
            let mut targets: Vec<RamanTarget> = reused.into_iter().chain(auto).collect();
            targets.truncate(opts.max_per_cluster);
            if targets.len() < opts.min_per_cluster {
                rec.reason = Some("insufficient components".into());
                rec.detail = Some(format!(
                    "{} safe target(s) found, {} needed: no other pixel maps to a consistent surface point {} cm from the targets",
                    targets.len(),
                    opts.min_per_cluster,
                    opts.gap_cm
                ));
                out.push(rec);
                continue;
            }
            for (i, t) in targets.iter_mut().enumerate() {
                t.rank = i + 1;
            }
            placed.extend(targets.iter().map(|t| t.point_cm));
            rec.skipped = false;
            rec.targets = targets;
            out.push(rec);
        }
        out
    }

    /// XRF targets that project into a cluster (closed mask, nearest painted pixel wins).
    fn assign_xrf(
        &self,
        clusters: &[(u16, Mask)],
        xrf: &[XrfTarget],
        close_px: usize,
    ) -> Vec<Vec<RamanTarget>> {
        let mut out = vec![Vec::new(); clusters.len()];
        if xrf.is_empty() {
            return out;
        }
        let margin = self.options.margin_px;
        // Per cluster: the closed mask, the distance to it, and (with a margin) the depth of
        // each pixel inside it.
        let prepared: Vec<(Mask, Vec<f32>, Option<Vec<f32>>)> = clusters
            .iter()
            .map(|(_, m)| {
                let closed = m.close(close_px);
                let depth = (margin > 0.0).then(|| inside_depth(&closed));
                (closed, chamfer_distance(m), depth)
            })
            .collect();
        let w = self.labels.width as usize;
        for t in xrf {
            let Some((u, v)) = self.camera.project(&t.point_cm) else {
                continue;
            };
            let (c, r) = (u.floor(), v.floor());
            if c < 0.0 || r < 0.0 || c >= self.labels.width as f64 || r >= self.labels.height as f64
            {
                continue;
            }
            let idx = r as usize * w + c as usize;
            let mut best: Option<(usize, f32)> = None;
            // Stricter than the reference: a pixel of another cluster never adopts the point;
            // the closing only bridges unlabelled holes (specular pixels).
            let under = self.labels.labels[idx];
            for (ci, (closed, dt, depth)) in prepared.iter().enumerate() {
                let label_ok = under == 0 || under == clusters[ci].0;
                let deep = depth.as_ref().is_none_or(|d| d[idx] as f64 >= margin);
                if label_ok && deep && closed.data[idx] && best.is_none_or(|(_, d)| dt[idx] < d) {
                    best = Some((ci, dt[idx]));
                }
            }
            if let Some((ci, _)) = best {
                out[ci].push(RamanTarget {
                    rank: 0,
                    source: RamanSource::Xrf,
                    xrf_rank: Some(t.rank),
                    point_cm: t.point_cm,
                    normal: t.normal,
                    pixel: Some([u, v]),
                    n_px: None,
                    face: None,
                    rim_dist_cm: t.rim_dist_cm,
                    score: None,
                });
            }
        }
        out
    }

    /// Blob candidates: 8-connected components, largest first; the largest split along its main
    /// axis when there are fewer blobs than targets needed.
    fn candidates(&self, mask: &Mask, n_points: usize) -> Vec<Candidate> {
        let mut blobs: Vec<Component> = components(mask);
        blobs.sort_by_key(|b| std::cmp::Reverse(b.pixels.len()));
        if blobs.is_empty() {
            return Vec::new();
        }
        let mut out = Vec::new();
        if blobs.len() < n_points {
            let need = n_points - blobs.len() + 1;
            let big = blobs.remove(0);
            out.extend(split_along_axis(&big, need));
        }
        out.extend(blobs.into_iter().map(|b| Candidate {
            centroid: b.centroid,
            pixels: b.pixels,
        }));
        out
    }

    fn find_targets(
        &self,
        mask: &Mask,
        label_id: u16,
        face_in: &[bool],
        d_other: Option<&[f32]>,
        excluded: &[Point3<f64>],
        n_points: usize,
    ) -> Vec<RamanTarget> {
        let opts = self.options;
        let f = self.scale();
        let gap = opts.gap_cm.max(2.1 * opts.half_size_cm);
        let (w, h) = (mask.width, mask.height);
        let mut chosen: Vec<RamanTarget> = Vec::new();
        let mut queue = self.candidates(mask, n_points);
        let mut split_pass = false;
        loop {
            for cand in std::mem::take(&mut queue) {
                if chosen.len() >= n_points {
                    break;
                }
                // Interior filter: keep pixels deep inside the (closed) candidate.
                let mut img = Mask::new(w, h);
                for &(r, c) in &cand.pixels {
                    img.data[r as usize * w + c as usize] = true;
                }
                let closed = img.close(scaled_odd(opts.blob_close_px, f));
                let depth = inside_depth(&closed);
                let depths: Vec<f32> = cand
                    .pixels
                    .iter()
                    .map(|&(r, c)| depth[r as usize * w + c as usize])
                    .collect();
                let max_depth = depths
                    .iter()
                    .cloned()
                    .filter(|d| d.is_finite())
                    .fold(0.0f32, f32::max) as f64;
                // Chamfer depths are sums of the two step lengths, so `0.4 * max` often equals a
                // depth exactly (e.g. 4a = 0.4 * 10a); a small tolerance decides such ties the same
                // way whatever the float rounding of the sums.
                let thr = max_depth.min((1.0f64).max(opts.interior_fraction * max_depth)) - 1e-3;
                // The margin: a blob too thin to hold a target that far inside gives none.
                if opts.margin_px > 0.0 && max_depth < opts.margin_px {
                    continue;
                }
                let thr = thr.max(opts.margin_px - 1e-3);
                let mut core: Vec<(u32, u32)> = cand
                    .pixels
                    .iter()
                    .zip(&depths)
                    .filter(|(_, &d)| d as f64 >= thr)
                    .map(|(p, _)| *p)
                    .collect();
                if core.is_empty() {
                    core = cand.pixels.clone();
                }
                if core.len() > opts.max_pixels_per_blob {
                    let m = opts.max_pixels_per_blob;
                    core = (0..m)
                        .map(|i| {
                            core[(i as f64 * (core.len() - 1) as f64 / (m - 1) as f64) as usize]
                        })
                        .collect();
                }
                struct Scored {
                    flat: f64,
                    rim_def: f64,
                    oth_def: f64,
                    point: Point3<f64>,
                    face: u32,
                    bary: [f64; 3],
                    pixel: (u32, u32),
                }
                let mut scored: Vec<Scored> = Vec::new();
                for &(r, c) in &core {
                    let Some((point, face, bary)) = self.pixel_hit(c, r, face_in, label_id) else {
                        continue;
                    };
                    let hl = interpolate_scalar(
                        &self.desc.curvature_local,
                        &self.desc.faces[face as usize],
                        &bary,
                    );
                    let pull = (opts.centre_pull_per_px / f)
                        * ((r as f64 - cand.centroid.0).hypot(c as f64 - cand.centroid.1));
                    let rim_def = self.rim.deficit(&point, opts.min_rim_dist_cm);
                    let oth_def = d_other.map_or(0.0, |d| {
                        (1.0 - d[r as usize * w + c as usize] as f64 / (opts.other_gap_px * f))
                            .max(0.0)
                    });
                    scored.push(Scored {
                        flat: hl + pull,
                        rim_def,
                        oth_def,
                        point,
                        face,
                        bary,
                        pixel: (r, c),
                    });
                }
                let avoid_ok = |p: &Point3<f64>, chosen: &[RamanTarget]| {
                    chosen.iter().all(|t| (t.point_cm - p).norm() >= gap)
                        && excluded.iter().all(|e| (e - p).norm() >= gap)
                };
                let mut pick: Option<Pick> = None;
                if !scored.is_empty() {
                    let lo = scored.iter().map(|s| s.flat).fold(f64::INFINITY, f64::min);
                    let hi = scored
                        .iter()
                        .map(|s| s.flat)
                        .fold(f64::NEG_INFINITY, f64::max);
                    let rng = (hi - lo).max(1e-9);
                    let mut order: Vec<(f64, usize)> = scored
                        .iter()
                        .enumerate()
                        .map(|(i, s)| {
                            (
                                (s.flat - lo) / rng
                                    + opts.weight_rim * s.rim_def
                                    + opts.weight_other * s.oth_def,
                                i,
                            )
                        })
                        .collect();
                    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    for (score, i) in order {
                        let s = &scored[i];
                        if avoid_ok(&s.point, &chosen) {
                            pick = Some((
                                s.point,
                                s.face,
                                s.bary,
                                (s.pixel.1 as f64 + 0.5, s.pixel.0 as f64 + 0.5),
                                Some(score),
                            ));
                            break;
                        }
                    }
                }
                if pick.is_none() {
                    // Fallback of the reference: the centroid, then pixels nearest to it.
                    let (cy, cx) = cand.centroid;
                    let mut order: Vec<(f64, (u32, u32))> = cand
                        .pixels
                        .iter()
                        .map(|&(r, c)| ((r as f64 - cy).powi(2) + (c as f64 - cx).powi(2), (r, c)))
                        .collect();
                    order.sort_by(|a, b| a.0.total_cmp(&b.0));
                    let first =
                        std::iter::once((cy.floor().max(0.0) as u32, cx.floor().max(0.0) as u32));
                    for (r, c) in first.chain(order.into_iter().map(|o| o.1)) {
                        if r as usize >= h || c as usize >= w || !mask.at(c as usize, r as usize) {
                            continue;
                        }
                        if (depth[r as usize * w + c as usize] as f64) < opts.margin_px - 1e-3 {
                            continue;
                        }
                        if let Some((point, face, bary)) = self.pixel_hit(c, r, face_in, label_id) {
                            if avoid_ok(&point, &chosen) {
                                pick = Some((
                                    point,
                                    face,
                                    bary,
                                    (c as f64 + 0.5, r as f64 + 0.5),
                                    None,
                                ));
                            }
                            break;
                        }
                    }
                }
                let Some((point, face, bary, pixel, score)) = pick else {
                    continue;
                };
                chosen.push(RamanTarget {
                    rank: chosen.len() + 1,
                    source: RamanSource::Auto,
                    xrf_rank: None,
                    point_cm: point,
                    normal: self.normal_at(face, &bary),
                    pixel: Some([pixel.0, pixel.1]),
                    n_px: Some(cand.pixels.len()),
                    face: Some(face),
                    rim_dist_cm: self.rim.distance(&point),
                    score,
                });
            }
            // Blobs too thin for the margin (or specks) gave no target: the largest blob, split
            // along its axis, can still hold the others (each piece's target keeps the gap).
            if chosen.len() >= n_points || split_pass || !opts.split_when_short {
                break;
            }
            split_pass = true;
            let mut blobs = components(mask);
            blobs.sort_by_key(|b| std::cmp::Reverse(b.pixels.len()));
            let Some(big) = blobs.first() else { break };
            queue = split_along_axis(big, n_points - chosen.len() + 1);
        }
        chosen
    }
}

/// Per pixel: the chamfer distance to the nearest pixel outside `mask` (0 outside it).
fn inside_depth(mask: &Mask) -> Vec<f32> {
    let outside = Mask {
        width: mask.width,
        height: mask.height,
        data: mask.data.iter().map(|b| !b).collect(),
    };
    chamfer_distance(&outside)
}

/// Splits a blob into `need` pieces along its principal axis (equal projection ranges). Unlike
/// the reference, the last piece is closed so no pixel is dropped (spec §11.15).
fn split_along_axis(blob: &Component, need: usize) -> Vec<Candidate> {
    let n = blob.pixels.len() as f64;
    let (my, mx) = blob.centroid;
    let (mut syy, mut sxx, mut sxy) = (0.0, 0.0, 0.0);
    for &(r, c) in &blob.pixels {
        let (dy, dx) = (r as f64 - my, c as f64 - mx);
        syy += dy * dy;
        sxx += dx * dx;
        sxy += dx * dy;
    }
    let (syy, sxx, sxy) = (syy / n, sxx / n, sxy / n);
    // Major axis of the 2x2 covariance [[syy, sxy], [sxy, sxx]] in (row, col).
    let theta = 0.5 * (2.0 * sxy).atan2(syy - sxx);
    let axis = (theta.cos(), theta.sin());
    let proj: Vec<f64> = blob
        .pixels
        .iter()
        .map(|&(r, c)| r as f64 * axis.0 + c as f64 * axis.1)
        .collect();
    let lo = proj.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = proj.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    // Bin edges as numpy's linspace computes them (k * step + lo), compared as the reference
    // does (edges[k] <= x < edges[k + 1]), so pixels on an edge go to the same piece.
    let step = (hi - lo) / need as f64;
    let edges: Vec<f64> = (0..need).map(|k| k as f64 * step + lo).collect();
    let mut pieces: Vec<Vec<(u32, u32)>> = vec![Vec::new(); need];
    for (p, &x) in blob.pixels.iter().zip(&proj) {
        let k = edges.iter().rposition(|&e| e <= x).unwrap_or(0);
        pieces[k].push(*p);
    }
    pieces
        .into_iter()
        .filter(|p| !p.is_empty())
        .map(|pixels| {
            let k = pixels.len() as f64;
            let (sr, sc) = pixels
                .iter()
                .fold((0.0, 0.0), |(a, b), &(r, c)| (a + r as f64, b + c as f64));
            Candidate {
                centroid: (sr / k, sc / k),
                pixels,
            }
        })
        .collect()
}
