//! The plots' font: DejaVu Sans from the `dejavu` crate, compiled in, so no
//! plot depends on a system font library.

use std::sync::OnceLock;

use plotters::style::FontStyle;

use crate::Error;

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Register DejaVu Sans as plotters' "sans-serif" (once per process).
pub(crate) fn register() -> Result<(), Error> {
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    if ok { Ok(()) } else { Err(Error::Font) }
}
