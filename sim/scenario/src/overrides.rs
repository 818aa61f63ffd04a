//! `--set KEY=VALUE`: one setting of a scenario changed from the command line, as a sweep axis
//! changes it (the same dotted key paths, `robots.0.profile`, `floor.bumps.*.height`), the
//! value written in TOML. An override is checked exactly like the file (the range table, then
//! the whole scenario), and its errors name the flag instead of a line.

use crate::keys::{self, set_path, span_of};
use crate::{line_of, syntax_error, Scenario, ScenarioError, Source};
use std::path::Path;
use world::mapper::FloorMap;

/// One `--set KEY=VALUE`.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted key path; array elements by index or all of them with `*`.
    pub key: String,
    pub value: toml::Value,
    /// The flag as given, for messages.
    pub flag: String,
}

impl std::str::FromStr for Override {
    type Err = String;

    /// `KEY=VALUE` with VALUE in TOML (`0.3`, `false`, `"waffle_pi"`, `[1.0, 2.0]`,
    /// `{ rms = 0.001 }`); a bare word that is not TOML is taken as a string (`waffle_pi`).
    fn from_str(s: &str) -> Result<Self, String> {
        let (key, raw) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected KEY=VALUE, e.g. levitation.enabled=false"))?;
        let key = key.trim();
        if key.split('.').count() > keys::MAX_KEY_PARTS {
            return Err(format!(
                "`{s}`: a key path has at most {} parts",
                keys::MAX_KEY_PARTS
            ));
        }
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(format!(
                "`{s}`: `{key}` is not a dotted key path such as robots.0.profile"
            ));
        }
        let raw = raw.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or_else(|| toml::Value::String(raw.into())),
            Err(_) if is_bare_word(raw) => toml::Value::String(raw.into()),
            Err(e) => {
                return Err(format!(
                    "`{s}`: the value is not TOML: {}",
                    e.message().trim()
                ))
            }
        };
        Ok(Self {
            key: key.into(),
            value,
            flag: format!("--set {s}"),
        })
    }
}

/// A word that TOML would not read (`waffle_pi`, `eps-1mm`): meant as a string.
fn is_bare_word(raw: &str) -> bool {
    !raw.is_empty()
        && raw
            .chars()
            .all(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | '/' | ':'))
}

/// Whether the key pattern `pattern` (with `*` for any index) is `path` or encloses it.
pub fn covers(pattern: &str, path: &str) -> bool {
    let pat: Vec<&str> = pattern.split('.').collect();
    let parts: Vec<&str> = path.split('.').collect();
    pat.len() <= parts.len()
        && pat
            .iter()
            .zip(&parts)
            .all(|(p, s)| p == s || (*p == "*" && s.parse::<usize>().is_ok()))
}

/// `robots[0].start` → `robots.0.start`.
pub fn dotted(display: &str) -> String {
    display.replace('[', ".").replace(']', "")
}

impl Scenario {
    /// [`Scenario::load`] with overrides applied.
    pub fn load_with(
        path: &Path,
        overrides: &[Override],
    ) -> Result<(Scenario, FloorMap), ScenarioError> {
        let file = path.display().to_string();
        let text = crate::read_scenario_text(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_str_with(&text, &file, base, overrides)
    }

    /// [`Scenario::from_str`] with overrides applied: each is checked against its key's range
    /// and named by its flag; an error elsewhere names the line of `text` that holds the key.
    pub fn from_str_with(
        text: &str,
        file: &str,
        base: &Path,
        overrides: &[Override],
    ) -> Result<(Scenario, FloorMap), ScenarioError> {
        if overrides.is_empty() {
            return Self::from_str(text, file, base);
        }
        let merged = apply(text, file, overrides)?;
        let (mut scenario, map) =
            Self::from_str(&merged, file, base).map_err(|e| relocate(e, text, file, overrides))?;
        scenario.source = Source::new(file, text, overrides);
        Ok((scenario, map))
    }
}

/// `text` with the overrides set, as TOML text.
pub fn apply(text: &str, file: &str, overrides: &[Override]) -> Result<String, ScenarioError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| syntax_error(&e, text, file))?;
    for o in overrides {
        set_path(&mut table, &o.key, &o.value).map_err(|m| o.error(&o.key, m))?;
    }
    // Checked once all are set: the last --set of a key is the one that counts.
    for (k, o) in overrides.iter().enumerate().rev() {
        if overrides[k + 1..].iter().all(|later| later.key != o.key) {
            keys::check_value(&o.key, &o.value).map_err(|e| o.error(&e.path, e.message))?;
        }
    }
    toml::to_string(&table).map_err(|e| ScenarioError::Override {
        flag: overrides
            .first()
            .map(|o| o.flag.clone())
            .unwrap_or_default(),
        field: overrides.first().map(|o| o.key.clone()).unwrap_or_default(),
        message: e.to_string(),
    })
}

impl Override {
    fn error(&self, path: &str, message: String) -> ScenarioError {
        ScenarioError::Override {
            flag: self.flag.clone(),
            field: crate::display_path(path),
            message,
        }
    }
}

/// An error of the merged scenario, told where the user wrote the key: the flag that set it,
/// or its line in the original file.
fn relocate(e: ScenarioError, text: &str, file: &str, overrides: &[Override]) -> ScenarioError {
    let (field, message) = match e {
        ScenarioError::Invalid { field, message, .. } => (field, message),
        ScenarioError::Syntax { message, .. } => {
            match message.strip_prefix('`').and_then(|m| m.split_once("`: ")) {
                Some((k, m)) => (k.to_string(), m.to_string()),
                None => (String::new(), message),
            }
        }
        other => return other,
    };
    let path = dotted(&field);
    // "unknown field `x`" (serde names no index): an override whose key has an x in it.
    let unknown = message
        .split_once("unknown field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(x, _)| x.to_string());
    // An error at the key, inside it, or about the table holding it; the last --set of a key
    // is the one that counts.
    let named = |o: &&Override| match &unknown {
        Some(x) => o.key.split('.').any(|k| k == x),
        None => covers(&o.key, &path) || (!path.is_empty() && covers(&path, &o.key)),
    };
    if let Some(o) = overrides.iter().rev().find(named) {
        let field = if unknown.is_some() {
            crate::display_path(&o.key)
        } else {
            field
        };
        return ScenarioError::Override {
            flag: o.flag.clone(),
            field,
            message,
        };
    }
    ScenarioError::Invalid {
        file: file.into(),
        line: line_of(text, span_of(text, &path).start),
        field,
        message,
    }
}
