//! `acoustobots show`: the scenario a run would use, every default filled in.

use crate::scenario::{Override, Scenario};
use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ShowArgs {
    /// Scenario file (TOML)
    pub file: PathBuf,
    /// Change one setting first, as `run --set` does (repeatable)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
}

pub fn run(args: &ShowArgs) -> Result<()> {
    let (scenario, _) = Scenario::load_with(&args.file, &args.set)?;
    print!("{}", scenario.to_toml()?);
    Ok(())
}
