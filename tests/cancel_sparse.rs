//! The sparse chain stops promptly when its [`Control`] is cancelled mid-way, in each step
//! (extraction, matching, verification, mapping), with a `Cancelled` error and no result.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sherd::pipeline::sparse::{run_sparse_with, SparseImage, SparseOptions};
use sherd_io::Control;
use sherd_sift::grey::to_grey;

mod support;
use support::tiny_artefact;

/// Longest time from the cancel to the call's return (issue 18's bar).
const PROMPT: Duration = Duration::from_millis(500);

/// Runs the chain on the tiny scene and cancels it when `step` has done `after` units; returns
/// the steps seen and the time from the cancel to the return.
fn cancel_during(step: &'static str, after: usize) -> (Vec<String>, Duration) {
    let tmp = tempfile::tempdir().unwrap();
    let (_config, scene) = tiny_artefact(tmp.path());
    let camera = scene.views[0].camera.clone();
    let images: Vec<SparseImage> = scene
        .images
        .iter()
        .zip(&scene.views)
        .map(|(img, view)| {
            let grey = to_grey(&image::DynamicImage::ImageRgb8(img.clone()));
            SparseImage::from_grey(view.name.clone(), grey)
        })
        .collect();
    let opts = SparseOptions {
        calibrated: true,
        ..SparseOptions::default()
    };
    let seen: Arc<Mutex<Vec<String>>> = Arc::default();
    let log = seen.clone();
    let (control, cancelled_at) = Control::cancel_when(move |p| {
        let mut seen = log.lock().unwrap();
        if seen.last().map(String::as_str) != Some(p.step) {
            seen.push(p.step.to_string());
        }
        p.step.starts_with(step) && p.done >= after
    });
    let result = run_sparse_with(&images, &camera, &opts, &control);
    let returned = Instant::now();
    let err = match result {
        Ok(r) => panic!(
            "not cancelled during {step}: {} registered",
            r.reconstruction.num_registered_images()
        ),
        Err(e) => e,
    };
    // The typed variant, and the source chain a caller holding it as `dyn Error` walks.
    assert!(
        matches!(err, sherd::pipeline::sparse::SparseError::Cancelled(_))
            && sherd_io::is_cancelled_error(&err),
        "during {step}: not a Cancelled error: {err}"
    );
    let at = *cancelled_at.get().expect("cancelled");
    let steps = seen.lock().unwrap().clone();
    (steps, returned - at)
}

#[test]
fn each_step_of_the_sparse_chain_stops_promptly() {
    std::env::set_var("SHERD_QUIET", "1");
    for (step, after) in [
        ("features", 2),
        ("matching", 3),
        ("verification", 3),
        ("mapping", 4),
    ] {
        let (steps, took) = cancel_during(step, after);
        assert!(
            steps.last().is_some_and(|s| s.starts_with(step)),
            "cancelled in {step}, but the last step reported was {steps:?}"
        );
        assert!(took < PROMPT, "{step}: returned {took:?} after the cancel");
        println!(
            "{step}: returned {:.1} ms after the cancel",
            took.as_secs_f64() * 1e3
        );
    }
}
