//! The `acoustobots` subcommands (the binary in main.rs only parses and dispatches).

pub mod acoustics_cmds;
pub mod evaluate_cmd;
pub mod map_cmd;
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
