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
pub mod refine;
pub mod run;
pub mod sparse;
pub mod targets;
pub mod texture;
pub mod watch;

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

/// Value parsers for numeric flags: clap refuses NaN, infinities and out-of-range values before
/// any work, with the flag's name in its message (`invalid value 'NaN' for '--focal <FOCAL>'`).
/// Flags that use them also set `allow_hyphen_values`, so that a negative value reaches the
/// parser (clap would otherwise report `-1` as an unexpected argument, without the flag).
pub mod num {
    fn number(s: &str) -> Result<f64, String> {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("{s} is not a finite number"));
        }
        Ok(v)
    }

    /// A finite number.
    pub fn finite(s: &str) -> Result<f64, String> {
        number(s)
    }

    /// A finite number > 0.
    pub fn positive(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(format!("{s} must be > 0"))
        }
    }

    /// A finite number >= 0.
    pub fn non_negative(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(format!("{s} must be >= 0"))
        }
    }

    /// A finite number in [0, 1].
    pub fn unit(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{s} must be in [0, 1]"))
        }
    }

    /// A finite number in (0, 1].
    pub fn fraction(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if v > 0.0 && v <= 1.0 {
            Ok(v)
        } else {
            Err(format!("{s} must be in (0, 1]"))
        }
    }

    /// A count of at least 1.
    pub fn at_least_one(s: &str) -> Result<usize, String> {
        let v: usize = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number"))?;
        if v >= 1 {
            Ok(v)
        } else {
            Err(format!("{s} must be at least 1"))
        }
    }

    /// An angle in degrees that is a multiple of 90 (a datacube_angle: the cube is turned by
    /// quarter turns).
    pub fn right_angle(s: &str) -> Result<i64, String> {
        let v: i64 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number of degrees"))?;
        if v % 90 == 0 {
            Ok(v)
        } else {
            Err(format!("{s} is not a multiple of 90 degrees"))
        }
    }

    /// A count of at least 1 (u32).
    pub fn at_least_one_u32(s: &str) -> Result<u32, String> {
        let v = at_least_one(s)?;
        u32::try_from(v).map_err(|_| format!("{s} is too large"))
    }
}
