//! Surface finishes of the hard cases D5.3 §3 names ("highly reflective, transparent, or very
//! dark areas"): plain plaster and dark glaze on a black background, polished (glossy) stone.
//! Each sets the texture's colour and contrast and the renderer's highlight, background and
//! sensor noise; the shape, cameras and seeds stay the scene's.

use crate::SceneSpec;

/// How the artefact's surface looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Finish {
    /// The default: matte terracotta, rich multi-scale texture, dark grey background.
    #[default]
    Terracotta,
    /// Pale plaster on a black background: a near-uniform albedo (5 % of the default's
    /// texture amplitude) with a few faint marks, a weak sheen.
    Plaster,
    /// Black glaze on a black background: a dark albedo with low-contrast texture and a few
    /// faint marks, strong sharp highlights that move with the light.
    DarkGlaze,
    /// Polished stone: the default texture at half contrast under strong, sharp highlights.
    Polished,
}

impl Finish {
    /// Every finish, the default first.
    pub const ALL: [Finish; 4] = [
        Finish::Terracotta,
        Finish::Plaster,
        Finish::DarkGlaze,
        Finish::Polished,
    ];

    /// The finish's name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Finish::Terracotta => "terracotta",
            Finish::Plaster => "plaster",
            Finish::DarkGlaze => "dark-glaze",
            Finish::Polished => "polished",
        }
    }

    /// Sets `spec`'s texture colour and contrast, highlight, background and noise (and no
    /// painted regions for plaster and glaze).
    pub fn apply(self, spec: &mut SceneSpec) {
        if matches!(self, Finish::Plaster | Finish::DarkGlaze) {
            // Painted regions would give the plain surfaces the contrast they lack.
            spec.num_regions = 0;
        }
        let (texture, render) = (&mut spec.texture, &mut spec.render);
        // Sensor noise of about one grey level: what makes a low threshold find noise.
        let noise = 1.0;
        match self {
            Finish::Terracotta => {}
            Finish::Plaster => {
                texture.base_colour = [226.0, 220.0, 206.0];
                texture.contrast = 0.3;
                texture.mark_contrast = 0.15;
                texture.blobs /= 8;
                texture.strokes /= 8;
                render.background = [0, 0, 0];
                render.specular = 0.12;
                render.shininess = 12.0;
                render.noise_sigma = noise;
            }
            Finish::DarkGlaze => {
                texture.base_colour = [30.0, 26.0, 24.0];
                texture.contrast = 0.12;
                texture.mark_contrast = 0.3;
                texture.blobs /= 8;
                texture.strokes /= 8;
                render.background = [0, 0, 0];
                render.specular = 0.9;
                render.shininess = 80.0;
                render.noise_sigma = noise;
            }
            Finish::Polished => {
                texture.contrast = 0.5;
                texture.mark_contrast = 0.5;
                render.specular = 0.8;
                render.shininess = 120.0;
                render.noise_sigma = noise;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SyntheticScene;

    /// Mean and standard deviation of the albedo's grey level over the object's pixels of the
    /// first view (the texture, without the shading).
    fn albedo_mean_and_std(finish: Finish) -> (f64, f64) {
        let mut spec = SceneSpec::tiny();
        spec.turntable.elevations = 1;
        spec.turntable.azimuths = 1;
        finish.apply(&mut spec);
        let (mesh, regions) = spec.textured_mesh().unwrap();
        let caster = sherd_raster::raycast::RayCaster::new(&mesh).unwrap();
        let renderer = crate::Renderer::new(&caster, &mesh, Some(&regions)).unwrap();
        let view = &crate::turntable_views(&spec.turntable).unwrap()[0];
        let layers = renderer.render_layers(view, &spec.render).unwrap();
        let grey: Vec<f64> = layers
            .albedo
            .iter()
            .zip(&layers.faces)
            .filter(|(_, &f)| f != u32::MAX)
            .map(|(a, _)| 255.0 * (a[0] + a[1] + a[2]) as f64 / 3.0)
            .collect();
        let mean = grey.iter().sum::<f64>() / grey.len() as f64;
        let var = grey.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / grey.len() as f64;
        (mean, var.sqrt())
    }

    #[test]
    fn finishes_change_brightness_and_texture_as_named() {
        let (base_mean, base_texture) = albedo_mean_and_std(Finish::Terracotta);
        let (plaster_mean, plaster_texture) = albedo_mean_and_std(Finish::Plaster);
        let (glaze_mean, glaze_texture) = albedo_mean_and_std(Finish::DarkGlaze);
        assert!(
            plaster_mean > base_mean + 40.0,
            "{plaster_mean} {base_mean}"
        );
        assert!(glaze_mean < base_mean * 0.5, "{glaze_mean} {base_mean}");
        assert!(
            plaster_texture < base_texture * 0.3,
            "{plaster_texture} {base_texture}"
        );
        assert!(
            glaze_texture < base_texture * 0.3,
            "{glaze_texture} {base_texture}"
        );
    }

    #[test]
    fn highlights_move_with_the_camera_fixed_light() {
        let mut spec = SceneSpec::tiny();
        spec.turntable.elevations = 1;
        spec.turntable.azimuths = 2;
        Finish::Polished.apply(&mut spec);
        spec.render.noise_sigma = 0.0;
        let glossy = SyntheticScene::generate(&spec).unwrap();
        spec.render.specular = 0.0;
        let matte = SyntheticScene::generate(&spec).unwrap();
        // The brightest pixel gained by the highlight, in each view, sits somewhere else on the
        // surface: compare the faces under the largest gain.
        let brightest_face = |v: usize| {
            let (i, _) = glossy.images[v]
                .pixels()
                .zip(matte.images[v].pixels())
                .map(|(g, m)| g[1] as i32 - m[1] as i32)
                .enumerate()
                .max_by_key(|&(_, d)| d)
                .unwrap();
            glossy.face_buffers[v][i]
        };
        let gain = |v: usize| {
            glossy.images[v]
                .pixels()
                .zip(matte.images[v].pixels())
                .map(|(g, m)| g[1] as i32 - m[1] as i32)
                .max()
                .unwrap()
        };
        assert!(gain(0) > 10 && gain(1) > 10, "{} {}", gain(0), gain(1));
        assert!(gain(0).max(gain(1)) > 60, "{} {}", gain(0), gain(1));
        assert_ne!(brightest_face(0), brightest_face(1));
    }
}
