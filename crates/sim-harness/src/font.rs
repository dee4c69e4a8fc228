//! The one font every plot uses: DejaVu Sans from the `dejavu` crate, compiled
//! in, so no plot depends on a system font library.

use std::sync::OnceLock;

use anyhow::{Result, bail};
use plotters::style::FontStyle;

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Register DejaVu Sans as plotters' "sans-serif" (once per process).
pub fn register() -> Result<()> {
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    if !ok {
        bail!("the embedded DejaVu Sans font did not load");
    }
    Ok(())
}
