//! Renders a synthetic turntable scene, prints the time, and optionally writes the images.
//!
//! `cargo run --release -p sherd-synth --example render_scene -- [ring24|default|tiny|bowl] [OUT_DIR]`

use std::time::Instant;

use sherd_synth::{SceneSpec, SyntheticScene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let spec = match args.get(1).map(String::as_str) {
        Some("default") => SceneSpec::turntable_default(),
        Some("tiny") => SceneSpec::tiny(),
        Some("bowl") => SceneSpec {
            shape: sherd_synth::Shape::BowlFragment,
            ..SceneSpec::ring24()
        },
        _ => SceneSpec::ring24(),
    };
    let start = Instant::now();
    let scene = SyntheticScene::generate(&spec)?;
    let secs = start.elapsed().as_secs_f64();
    let (w, h) = (spec.turntable.camera.width, spec.turntable.camera.height);
    println!(
        "{} views {}x{}, {} faces, texture {}x{}: {:.2} s ({} threads)",
        scene.views.len(),
        w,
        h,
        scene.mesh.num_faces(),
        spec.texture.width,
        spec.texture.height,
        secs,
        rayon::current_num_threads()
    );
    if let Some(dir) = args.get(2) {
        std::fs::create_dir_all(dir)?;
        for (view, img) in scene.views.iter().zip(&scene.images) {
            img.save(std::path::Path::new(dir).join(&view.name))?;
        }
        sherd_raster::io::write_glb(
            std::path::Path::new(dir).join("mesh.glb"),
            &scene.mesh,
            &Default::default(),
        )?;
    }
    Ok(())
}
