//! Subcommand groups of the `sherd` CLI. Only this layer prints; libraries return errors.

mod db_work;
pub mod demo;
pub mod features;
pub mod hsi;
pub mod mesh;
pub mod model;
pub mod mvs;
pub mod prep;
pub mod raster;
pub mod run;
pub mod sparse;
pub mod targets;
pub mod texture;

/// Sets up `tracing` to stderr; `RUST_LOG` overrides the level chosen by `-v`.
pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Routes the pipeline's progress lines ([`sherd::pipeline::progress::line`]) above `multi`'s
/// bars when stderr is a terminal; otherwise they stay plain stderr lines (the bars are hidden
/// then, so the lines are all a piped run shows).
pub fn install_progress_sink(multi: &indicatif::MultiProgress) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        let multi = multi.clone();
        sherd::pipeline::progress::set_sink(move |text| {
            if multi.println(text).is_err() {
                eprintln!("{text}");
            }
        });
    }
}

/// A progress bar on stderr for long work (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg:>12} [{bar:40}] {pos}/{len} ({elapsed}, eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}
