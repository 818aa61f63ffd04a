//! `acoustobots show`: the scenario a run would use, every default filled in.

use crate::scenario::Scenario;
use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ShowArgs {
    /// Scenario file (TOML)
    pub file: PathBuf,
    #[command(flatten)]
    pub set: super::SetArgs,
}

pub fn run(args: &ShowArgs) -> Result<()> {
    let (scenario, _) = Scenario::load_with(&args.file, &args.set.set)?;
    print!("{}", scenario.to_toml()?);
    Ok(())
}
