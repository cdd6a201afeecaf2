//! An `--out` that would overwrite what the command reads is refused before
//! anything is written (issue 35): a run folder that holds the
//! configuration folder (`chair sim X --out .` in the repository root
//! rewrote `config/chair.toml`), or the drive log it replays (`chair replay
//! RUN --out RUN` destroyed the only recording of a drive), or that lies
//! inside one of them.

use anyhow::Result;
use std::path::{Path, PathBuf};

/// `path` made absolute with its links resolved as far as it exists (the
/// rest appended): a folder yet to be made compares like one that exists.
fn resolved(path: &Path) -> PathBuf {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    // `..` and `.` taken lexically first: a folder yet to be made has no
    // links to resolve through.
    let mut lexical = PathBuf::new();
    for c in absolute.components() {
        match c {
            std::path::Component::ParentDir => {
                lexical.pop();
            }
            std::path::Component::CurDir => {}
            other => lexical.push(other),
        }
    }
    let absolute = lexical;
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(real) = std::fs::canonicalize(existing) {
            let mut p = real;
            for part in rest.iter().rev() {
                p.push(part);
            }
            return p;
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => return absolute,
        }
    }
}

/// Refuse `out` where it holds, is, or lies inside one of `inputs` (what
/// each is, and its path as the user gave it).
pub fn out_apart_from(out: &Path, inputs: &[(&str, &Path)]) -> Result<()> {
    let o = resolved(out);
    for (what, input) in inputs {
        let i = resolved(input);
        if i.starts_with(&o) {
            anyhow::bail!(
                "--out {} holds {what} {}: writing the run folder there would replace it; choose another folder",
                out.display(),
                input.display()
            );
        }
        if o.starts_with(&i) {
            anyhow::bail!(
                "--out {} is inside {what} {}: choose a folder outside it",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_out_that_holds_or_lies_in_an_input_is_refused_and_others_pass() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        let config = root.join("config");
        std::fs::create_dir_all(&config).unwrap();
        let run = root.join("runs/a");
        std::fs::create_dir_all(&run).unwrap();
        let log = run.join("recording.drive");
        std::fs::write(&log, b"x").unwrap();
        let e = out_apart_from(root, &[("the configuration folder", &config)]).unwrap_err();
        assert!(
            e.to_string().contains("holds the configuration folder"),
            "{e}"
        );
        let e = out_apart_from(&run, &[("the drive log", &log)]).unwrap_err();
        assert!(e.to_string().contains("holds the drive log"), "{e}");
        let e = out_apart_from(
            &config.join("new"),
            &[("the configuration folder", &config)],
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("is inside the configuration folder"),
            "{e}"
        );
        // A folder yet to be made, through a path with `..` in it.
        let e = out_apart_from(&root.join("runs/x/../a"), &[("the drive log", &log)]).unwrap_err();
        assert!(e.to_string().contains("holds the drive log"), "{e}");
        out_apart_from(
            &root.join("runs/b"),
            &[
                ("the drive log", &log),
                ("the configuration folder", &config),
            ],
        )
        .unwrap();
    }
}
