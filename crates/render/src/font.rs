//! The vendored font (DejaVu Sans, licence in `assets/DejaVu-LICENSE.txt`), registered with
//! plotters once as "sans-serif": without a registered font every text draw fails.

use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the vendored font as plotters' "sans-serif" (once per process).
pub fn ensure_registered() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).is_ok());
    anyhow::ensure!(
        ok,
        "the vendored DejaVuSans.ttf could not be loaded as a font"
    );
    Ok(())
}
