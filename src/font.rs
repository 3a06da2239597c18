//! The bundled DejaVu Sans, registered once with plotters so text renders on a headless
//! machine without system fonts (plots and contact sheets).

use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font as plotters's "sans-serif" (once per process).
pub(crate) fn register() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled TTF is valid; a failure would show as missing text in the report tests.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}
