//! The data section of a run configuration: reader and condition settings, from TOML.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::conditions::ConditionConfig;
use crate::error::{DataError, Result};
use crate::reader::ReaderConfig;

/// `[reader]` and `[conditions]` (with `[conditions.augment]`); every field has the paper's
/// default, so an empty file is the paper's setting.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Reader settings.
    pub reader: ReaderConfig,
    /// Condition builder settings.
    pub conditions: ConditionConfig,
}

impl DataConfig {
    /// Parses and validates a TOML file; errors name the file and the offending field.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(crate::error::io_error(path))?;
        let config: Self = toml::from_str(&text).map_err(|e| DataError::Invalid {
            what: path.display().to_string(),
            message: e.to_string(),
        })?;
        config
            .conditions
            .validate()
            .map_err(|e| DataError::Invalid {
                what: path.display().to_string(),
                message: e.to_string(),
            })?;
        Ok(config)
    }

    /// The configuration as TOML (what a run records as its resolved config).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("data config serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditions::ConditionMode;

    #[test]
    fn toml_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.toml");
        std::fs::write(&path, "[conditions]\nmode = \"official\"\nwindow = 60\n").unwrap();
        let c = DataConfig::read(&path).unwrap();
        assert_eq!(c.conditions.mode, ConditionMode::Official);
        assert_eq!(c.conditions.window, 60);
        assert_eq!(c.reader, ReaderConfig::default());
        let back: DataConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
        std::fs::write(&path, "[conditions]\nwindw = 60\n").unwrap();
        let e = DataConfig::read(&path).unwrap_err().to_string();
        assert!(e.contains("d.toml") && e.contains("windw"), "{e}");
        std::fs::write(&path, "[conditions.augment]\nscale = [1.2, 0.8]\n").unwrap();
        let e = DataConfig::read(&path).unwrap_err().to_string();
        assert!(e.contains("augment.scale"), "{e}");
    }
}
