//! Reading, parsing and validating a configuration.

use std::path::Path;

use crate::error::ConfigError;
use crate::schema::Config;
use crate::validate;

/// `config/default.toml`, embedded at build time.
pub const DEFAULT_TOML: &str = include_str!("../../../config/default.toml");

/// The embedded default configuration.
pub fn load_default() -> Result<Config, ConfigError> {
    from_toml_str(DEFAULT_TOML, "embedded config/default.toml")
}

/// Read, parse and validate a configuration file. Relative paths in it (`canopen.drive.eds`)
/// are made relative to the file's directory.
pub fn load_file(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut config = from_toml_str(&text, &path.display().to_string())?;
    if let Some(base) = path.parent() {
        crate::drive::resolve_paths(&mut config, base);
    }
    Ok(config)
}

/// Parse and validate configuration text; `origin` names it in messages (a file path).
pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
    let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: parse_message(&e, text),
    })?;
    let issues = validate::check(&config);
    if issues.is_empty() {
        Ok(config)
    } else {
        Err(ConfigError::Invalid {
            origin: origin.to_string(),
            issues,
        })
    }
}

/// toml's message, with the line number made explicit and folded onto one line.
fn parse_message(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().to_string();
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            let snippet = text.lines().nth(line - 1).unwrap_or("").trim();
            format!("line {line} (`{snippet}`): {msg}")
        }
        None => msg,
    }
}
