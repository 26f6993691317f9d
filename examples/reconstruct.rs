//! Photos in, COLMAP model out, through the library alone, with a progress bar from the
//! chain's progress events (Ctrl-C-style cancellation: `Control::cancel` from any thread).
//!
//! `cargo run --release --example reconstruct -- ../shared/data/sceaux_castle/images sceaux_model`

use indicatif::{ProgressBar, ProgressStyle};
use sherd::pipeline::sparse::{photos_from_folder, run_sparse_with, SparseOptions};
use sherd::sfm::model::{write_model, ModelFormat};
use sherd_io::Control;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [photos, out] = &args[..] else {
        anyhow::bail!("usage: reconstruct PHOTO_FOLDER MODEL_FOLDER");
    };
    let folder = photos_from_folder(photos.as_ref())?;
    let bar = ProgressBar::new(0).with_style(ProgressStyle::with_template(
        "{msg:24} {bar:40} {pos}/{len}",
    )?);
    let events = bar.clone();
    sherd::pipeline::progress::set_sink(|_| {}); // the bar instead of the log lines
    let control = Control::with_observer(move |p| {
        events.set_message(p.step.to_string());
        events.set_length(p.total as u64);
        events.set_position(p.done as u64);
    });
    let result = run_sparse_with(
        &folder.images,
        &folder.camera,
        &SparseOptions::default(),
        &control,
    )?;
    bar.finish();
    std::fs::create_dir_all(out)?;
    write_model(&result.reconstruction, out.as_ref(), ModelFormat::Binary)?;
    let rec = &result.reconstruction;
    println!(
        "{} of {} registered -> {out}",
        rec.num_registered_images(),
        rec.images.len()
    );
    Ok(())
}
