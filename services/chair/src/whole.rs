//! Files replaced whole: what a batch job's shard, a fleet's summary and
//! the Parquet results are written with.

use anyhow::{Context, Result};
use std::path::Path;

/// Replace `path` whole, through `path.EXT.partial` renamed into place: a
/// writer killed meanwhile (a shard, a batch job's pod) leaves the old file
/// or none, never half of one.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = partial(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

/// Where `path` is written before it is renamed into place: `path.EXT.partial`
/// (also what a file written as it comes goes through, `trial::rows`).
pub fn partial(path: &Path) -> std::path::PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    std::path::PathBuf::from(tmp)
}
