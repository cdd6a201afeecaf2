//! A run folder is written whole or not at all (issue 35): a command writes
//! into a folder beside its destination and renames it into place when it
//! is done. An earlier run folder there is replaced whole (never mixed: a
//! one-mode run after a three-mode run left the old `ticks-none.csv`, a
//! failed `chair run` left the old `summary.json` beside a stub recording);
//! a folder that is not a run folder is refused before anything is written,
//! never deleted.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Files one of the chair's commands leaves in every folder it writes: a
/// folder holding one of them is a run folder and may be replaced.
const RUN_FILES: [&str; 8] = [
    "summary.json",
    "recording.drive",
    "replay.json",
    "trial.csv",
    "trial.json",
    "matrix.json",
    "fleet.csv",
    "fleet.json",
];

/// Whether `dir` (which exists) is a run folder or empty: what may be
/// replaced.
fn replaceable(dir: &Path) -> Result<bool> {
    let mut entries =
        std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    if entries.next().is_none() {
        return Ok(true);
    }
    Ok(RUN_FILES.iter().any(|f| dir.join(f).is_file()))
}

/// Write the run folder `dest` with `fill` (given the folder to write
/// into) and put it in place; an error names `dest` as the user gave it,
/// never the folder it was written in.
pub fn write<T>(dest: &Path, fill: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let folder = Staged::begin(dest)?;
    let value = fill(folder.path()).map_err(|e| folder.told_as_dest(e))?;
    folder.commit()?;
    Ok(value)
}

/// Remove the partial folders `prefix`PID in `parent` whose writer is gone
/// (killed with SIGKILL, the machine's power cut): nobody will finish them.
/// A writer still running keeps its own.
fn remove_abandoned(parent: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(|p| p.strip_suffix(".old").unwrap_or(p).parse::<u32>().ok())
        else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            let path = e.path();
            match std::fs::remove_dir_all(&path) {
                Ok(()) => {
                    tracing::info!(folder = %path.display(), "removed a run folder whose writer is gone")
                }
                Err(err) => {
                    tracing::warn!(folder = %path.display(), error = %err, "could not remove an abandoned run folder")
                }
            }
        }
    }
}

/// A run folder being written: everything goes to [`Staged::path`], and
/// [`Staged::commit`] puts it at its destination. Dropped uncommitted (the
/// command failed), it is removed and the destination is as it was.
#[derive(Debug)]
pub struct Staged {
    dest: PathBuf,
    work: PathBuf,
    committed: bool,
}

impl Staged {
    /// Begin writing the run folder `dest` (as the user gave it). Refused
    /// when `dest` is a file, or a folder that is neither empty nor a run
    /// folder.
    pub fn begin(dest: &Path) -> Result<Staged> {
        if dest.exists() {
            if !dest.is_dir() {
                bail!(
                    "--out {}: it is a file, not a folder; choose a folder for the run",
                    dest.display()
                );
            }
            if !replaceable(dest)? {
                bail!(
                    "--out {}: the folder holds files and is not a run folder (none of {}); \
                     it is never replaced: choose a new or an empty folder",
                    dest.display(),
                    RUN_FILES.join(", ")
                );
            }
        }
        let name = dest
            .file_name()
            .filter(|n| *n != "." && *n != "..")
            .with_context(|| {
                format!(
                    "--out {}: name the run folder itself (for example runs/drive)",
                    dest.display()
                )
            })?;
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .with_context(|| format!("--out {}: creating {}", dest.display(), parent.display()))?;
        let prefix = format!(".{}.partial-", name.to_string_lossy());
        remove_abandoned(&parent, &prefix);
        let work = parent.join(format!("{prefix}{}", std::process::id()));
        if work.exists() {
            std::fs::remove_dir_all(&work)
                .with_context(|| format!("removing the stale {}", work.display()))?;
        }
        std::fs::create_dir(&work).with_context(|| {
            format!(
                "--out {}: creating the folder it is written in, {}",
                dest.display(),
                work.display()
            )
        })?;
        Ok(Staged {
            dest: dest.to_path_buf(),
            work,
            committed: false,
        })
    }

    /// Where the run folder is written until it is committed.
    pub fn path(&self) -> &Path {
        &self.work
    }

    /// `e` with the folder it was written in named as its destination (the
    /// path the user gave).
    pub fn told_as_dest(&self, e: anyhow::Error) -> anyhow::Error {
        let text = format!("{e:#}");
        let work = self.work.display().to_string();
        if text.contains(&work) {
            anyhow::anyhow!(text.replace(&work, &self.dest.display().to_string()))
        } else {
            e
        }
    }

    /// Put the written folder at its destination, replacing an earlier run
    /// folder there whole.
    pub fn commit(mut self) -> Result<()> {
        let old = self.dest.exists().then(|| {
            let mut n = self.work.clone().into_os_string();
            n.push(".old");
            PathBuf::from(n)
        });
        if let Some(old) = &old {
            // Checked again: the folder may have changed while the run ran.
            if !replaceable(&self.dest)? {
                bail!(
                    "--out {}: it was filled with other files while the run was written; \
                     the run is left in {}",
                    self.dest.display(),
                    self.work.display()
                );
            }
            std::fs::rename(&self.dest, old).with_context(|| {
                format!(
                    "--out {}: moving the earlier run aside",
                    self.dest.display()
                )
            })?;
        }
        if let Err(e) = std::fs::rename(&self.work, &self.dest) {
            if let Some(old) = &old {
                let _ = std::fs::rename(old, &self.dest);
            }
            return Err(e).with_context(|| {
                format!(
                    "--out {}: renaming {} into place",
                    self.dest.display(),
                    self.work.display()
                )
            });
        }
        self.committed = true;
        if let Some(old) = &old {
            std::fs::remove_dir_all(old).with_context(|| {
                format!(
                    "--out {}: removing the earlier run {}",
                    self.dest.display(),
                    old.display()
                )
            })?;
        }
        tracing::info!(folder = %self.dest.display(), "run folder written");
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed
            && self.work.exists()
            && let Err(e) = std::fs::remove_dir_all(&self.work)
        {
            tracing::warn!(folder = %self.work.display(), error = %e, "could not remove the unfinished run folder");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn an_earlier_run_folder_is_replaced_whole_and_a_failed_one_changes_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let dest = tmp.path().join("runs/a");
        let s = Staged::begin(&dest).unwrap();
        for f in ["summary.json", "ticks.csv", "ticks-none.csv"] {
            std::fs::write(s.path().join(f), "1").unwrap();
        }
        assert!(
            !dest.exists(),
            "nothing at the destination before the commit"
        );
        s.commit().unwrap();
        assert_eq!(
            files(&dest),
            ["summary.json", "ticks-none.csv", "ticks.csv"]
        );

        // A failed run: the earlier folder as it was, nothing left beside it.
        let s = Staged::begin(&dest).unwrap();
        std::fs::write(s.path().join("summary.json"), "2").unwrap();
        drop(s);
        assert_eq!(
            std::fs::read_to_string(dest.join("summary.json")).unwrap(),
            "1"
        );
        assert_eq!(files(&tmp.path().join("runs")), ["a"]);

        // A one-mode run after a three-mode one: no stale ticks.
        let s = Staged::begin(&dest).unwrap();
        for f in ["summary.json", "ticks.csv"] {
            std::fs::write(s.path().join(f), "3").unwrap();
        }
        s.commit().unwrap();
        assert_eq!(files(&dest), ["summary.json", "ticks.csv"]);
        assert_eq!(files(&tmp.path().join("runs")), ["a"]);
    }

    #[test]
    fn an_error_names_the_destination_not_the_folder_it_was_written_in() {
        let tmp = tempfile::tempdir().unwrap();
        let dest = tmp.path().join("run");
        let e = write(&dest, |out| -> Result<()> {
            anyhow::bail!("writing {}: disk full", out.join("summary.json").display())
        })
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            format!("writing {}: disk full", dest.join("summary.json").display())
        );
        assert!(!dest.exists());
        assert_eq!(files(tmp.path()), Vec::<String>::new());
    }

    #[test]
    fn a_partial_folder_whose_writer_is_gone_is_removed_and_a_live_ones_kept() {
        let tmp = tempfile::tempdir().unwrap();
        // No process has pid 4194304 (past Linux's pid_max); pid 1 runs.
        for gone in [".run.partial-4194304", ".run.partial-4194304.old"] {
            std::fs::create_dir(tmp.path().join(gone)).unwrap();
        }
        std::fs::create_dir(tmp.path().join(".run.partial-1")).unwrap();
        std::fs::create_dir(tmp.path().join(".other.partial-4194304")).unwrap();
        let s = Staged::begin(&tmp.path().join("run")).unwrap();
        s.commit().unwrap();
        assert_eq!(
            files(tmp.path()),
            [".other.partial-4194304", ".run.partial-1", "run"]
        );
    }

    #[test]
    fn a_folder_that_is_no_run_folder_or_a_file_is_refused_and_kept() {
        let tmp = tempfile::tempdir().unwrap();
        let home = tmp.path().join("home");
        std::fs::create_dir(&home).unwrap();
        std::fs::write(home.join("thesis.tex"), "years of work").unwrap();
        let e = Staged::begin(&home).unwrap_err().to_string();
        assert!(
            e.contains("is not a run folder") && e.contains("home"),
            "{e}"
        );
        assert_eq!(files(&home), ["thesis.tex"]);
        assert_eq!(files(tmp.path()), ["home"], "nothing written beside it");

        let file = tmp.path().join("file");
        std::fs::write(&file, "x").unwrap();
        let e = Staged::begin(&file).unwrap_err().to_string();
        assert!(e.contains("is a file"), "{e}");

        // An empty folder is taken.
        let empty = tmp.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        let s = Staged::begin(&empty).unwrap();
        std::fs::write(s.path().join("summary.json"), "{}").unwrap();
        s.commit().unwrap();
        assert_eq!(files(&empty), ["summary.json"]);
    }
}
