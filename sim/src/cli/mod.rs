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

/// A shard's folder, `out`/shard-I-of-N, made ready; its old manifest (a shard run again) is
/// removed first, so the folder reads as unfinished until this run ends.
pub fn shard_dir(
    out: Option<&std::path::Path>,
    r: &crate::shard::Resolved,
    file: &std::path::Path,
) -> anyhow::Result<std::path::PathBuf> {
    let Some(out) = out else {
        anyhow::bail!(
            "{}: shard {} ({}) writes a partial result and needs --out DIR (into DIR/{}, for \
             `acoustobots merge DIR`)",
            file.display(),
            r.shard,
            r.from,
            r.shard.dir_name()
        );
    };
    let dir = out.join(r.shard.dir_name());
    crate::cli::run_cmd::prepare_out(&dir, "--out")?;
    match std::fs::remove_file(dir.join(crate::shard::MANIFEST)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            let path = dir.join(crate::shard::MANIFEST);
            anyhow::bail!("removing the old {}: {e}", path.display())
        }
        _ => Ok(dir),
    }
}

/// The `--set` flags as given, KEY=VALUE.
pub fn set_flags(set: &SetArgs) -> Vec<String> {
    let flag = |o: &crate::scenario::Override| o.flag.trim_start_matches("--set ").to_string();
    set.set.iter().map(flag).collect()
}
