//! The embedded font for text in plots and figures.
//!
//! plotters is built with its `ab_glyph` feature (no system font lookup); the font must be
//! registered once per process before any text is drawn. DejaVu Sans comes from the `dejavu`
//! crate (DejaVu fonts licence, a permissive Bitstream Vera derivative).

use std::sync::OnceLock;

use plotters::style::FontStyle;

use super::ReportError;

/// The family name plots and figures use; the SVG files name it too (viewers fall back to
/// their own sans-serif face).
pub(crate) const FAMILY: &str = "sans-serif";

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Registers DejaVu Sans (regular and bold) as [`FAMILY`]; idempotent and thread-safe.
pub(crate) fn ensure_font() -> Result<(), ReportError> {
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font(FAMILY, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(ReportError::Plot {
            what: "registering the embedded DejaVu Sans font".into(),
        })
    }
}
