//! plotters draws text with a font registered once per process: every figure
//! of the project (chair report, chair-emg, chair-bench) uses this one.

use anyhow::{Context, Result};
use std::path::Path;

/// The font a figure is drawn in unless `--font` says otherwise (Debian's
/// `fonts-dejavu-core`).
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Register the TrueType file `font` as plotters' "sans-serif".
pub fn register(font: &Path) -> Result<()> {
    let bytes = std::fs::read(font)
        .with_context(|| format!("reading the font {} (give --font)", font.display()))?;
    // plotters keeps the font for the life of the process.
    plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        Box::leak(bytes.into_boxed_slice()),
    )
    .map_err(|_| anyhow::anyhow!("{} is not a usable TrueType font", font.display()))
}
