//! `sherd demo`: a synthetic scene through every stage, compared with its ground truth.

use std::path::PathBuf;

use clap::Args;

#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(short, long, default_value = "sherd-demo")]
    pub output: PathBuf,
    /// Random seed of the synthetic scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A tiny scene (seconds), for a quick look.
    #[arg(long)]
    pub small: bool,
    /// Exit with an error when a check misses its bar.
    #[arg(long)]
    pub strict: bool,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let report = sherd::demo::run(&sherd::demo::DemoOptions {
        output: args.output.clone(),
        seed: args.seed,
        small: args.small,
    })?;
    print!("{}", report.table());
    println!("outputs in {}", args.output.display());
    let missed = report.checks.iter().filter(|c| !c.ok).count();
    if missed > 0 {
        println!(
            "{missed} of {} checks missed their bar (marked NO above)",
            report.checks.len()
        );
        if args.strict {
            anyhow::bail!("{missed} demo checks missed their bar");
        }
    } else {
        println!("all {} checks met their bar", report.checks.len());
    }
    Ok(())
}
