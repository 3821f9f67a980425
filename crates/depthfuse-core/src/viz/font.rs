//! The embedded DejaVu Sans font, registered once with plotters' ab_glyph backend under the
//! family name "sans-serif" (plotters' default), so text works on machines without fonts.

use crate::error::{Error, Result};
use std::sync::OnceLock;

/// DejaVu Sans (license in `assets/DejaVu-LICENSE`).
static DEJAVU_SANS: &[u8] = include_bytes!("../../../../assets/DejaVuSans.ttf");

/// The family name every text style in this module uses.
pub(crate) const FAMILY: &str = "sans-serif";

/// Registers the font on first use; later calls are free.
///
/// # Errors
/// [`Error::Invalid`] if the embedded font does not parse (a broken build, not bad input).
pub(crate) fn ensure() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, DEJAVU_SANS)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Invalid(
            "the embedded DejaVu Sans font could not be loaded".into(),
        ))
    }
}
