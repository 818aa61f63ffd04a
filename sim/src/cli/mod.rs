//! The `acoustobots` subcommands (the binary in main.rs only parses and dispatches).

pub mod acoustics_cmds;
pub mod check_cmd;
pub mod evaluate_cmd;
pub mod map_cmd;
pub mod merge_cmd;
pub mod policy_cmds;
pub mod run_cmd;
pub mod show_cmd;
pub mod stress_cmd;

/// A clap value parser for a number in the range a scenario key has ([`scenario::keys`]), so
/// that a flag and the scenario file share bounds and message.
pub fn key_range(key: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |s: &str| {
        let x: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("expected a number, got `{s}`"))?;
        match scenario::keys::range_of(key) {
            Some(r) => r.check(x),
            None => Ok(x),
        }
    }
}

/// A clap value parser for a finite number in [lo, hi] (`unit` for the message).
pub fn number_in(
    lo: f64,
    hi: f64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |s: &str| {
        let x: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("expected a number, got `{s}`"))?;
        if x.is_finite() && (lo..=hi).contains(&x) {
            Ok(x)
        } else {
            Err(format!(
                "expected a number from {lo} to {hi} {unit}, got {x}"
            ))
        }
    }
}

/// `--set KEY=VALUE`, shared by every command that reads a scenario or a sweep.
#[derive(Debug, Clone, clap::Args)]
pub struct SetArgs {
    /// Change one setting as editing the scenario would (for a sweep, its base scenario,
    /// before the axes; for evaluate, every scenario): KEY is a dotted path as sweep axes use
    /// it (levitation.enabled, robots.0.profile, floor.bumps.*.height), VALUE is TOML (a bare
    /// word is a string); checked like the file, errors naming the flag. Repeatable; the last
    /// of a key counts
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<crate::scenario::Override>,
}
