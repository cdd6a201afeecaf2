//! The resolved configuration of a run, written into its folder: chair.toml
//! with every override applied, the scenario with its own, and iceoryx2.toml.
//! The services of a run start from these files (no `--set` re-serialised
//! into their command lines), and a run folder says exactly what ran.

use anyhow::{Context, Result};
use chair_config::ChairConfig;
use onboard::params::ControlModeParam;
use sim::load::RunConfig;
use sim::scenario::Scenario;
use std::path::{Path, PathBuf};

/// The folder of a mode's resolved configuration: `config/` for the primary
/// mode, `config-MODE/` for the others (like `ticks.csv`).
pub fn folder(rc: &RunConfig, mode: ControlModeParam) -> String {
    if rc.scenario.modes.first() == Some(&mode) {
        "config".into()
    } else {
        format!("config-{}", mode.name())
    }
}

/// Write `chair` (and `scenario`) into `dir` as `chair.toml` (`scenario.toml`),
/// with `iceoryx2.toml` copied from `config_dir`; returns the scenario file's path.
pub fn write(
    dir: &Path,
    config_dir: &Path,
    chair: &ChairConfig,
    scenario: Option<(&Scenario, &Path)>,
) -> Result<Option<PathBuf>> {
    supervision::write_resolved(dir, config_dir, chair)?;
    let Some((scenario, origin)) = scenario else {
        return Ok(None);
    };
    let mut scenario = scenario.clone();
    // A recorded torque profile stays where it is: its path made absolute.
    if let Some(path) = scenario.user.recorded_path_mut() {
        let base = origin.parent().unwrap_or(Path::new("."));
        let full = std::fs::canonicalize(base.join(&*path))
            .with_context(|| format!("torque profile {path}"))?;
        *path = full.display().to_string();
    }
    let file = dir.join("scenario.toml");
    let text = toml::to_string(&scenario).context("scenario as TOML")?;
    std::fs::write(&file, format!("{}{text}", supervision::RESOLVED_HEADER))
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(Some(file))
}

#[cfg(test)]
mod tests {
    use super::*;
    use chair_config::ConfigDir;

    fn repo_config() -> ConfigDir {
        ConfigDir(PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config"
        )))
    }

    /// What is written reads back equal, bit for bit (floats round-trip).
    #[test]
    fn the_resolved_files_load_back_as_the_configuration_that_ran() {
        let dir = repo_config();
        let o: Vec<chair_config::Override> = [
            "control.k_p=123.456789",
            "scenario.seed=42",
            "scenario.duration_s=3.3",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        let rc = sim::load::load_run(&dir, "uphill-effort", &o).unwrap();
        let out = tempfile::tempdir().unwrap();
        let scenario_file = write(
            out.path(),
            &dir.0,
            &rc.chair,
            Some((&rc.scenario, &rc.scenario_path)),
        )
        .unwrap()
        .unwrap();
        let again = sim::load::load_run(
            &ConfigDir(out.path().to_path_buf()),
            scenario_file.to_str().unwrap(),
            &[],
        )
        .unwrap();
        assert_eq!(again.chair, rc.chair);
        assert_eq!(again.scenario, rc.scenario);
        assert!(out.path().join("iceoryx2.toml").exists());
    }
}
