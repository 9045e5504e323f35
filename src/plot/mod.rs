//! PNG figures: concentration fields (grayscale, as in the paper) and simple line/point charts.
//!
//! Everything is rendered with plotters' bitmap backend and an embedded DejaVu Sans font
//! (`assets/DejaVuSans.ttf`, Bitstream Vera / DejaVu licence, see `assets/FONT-LICENSE.txt`), so no
//! system fonts are needed. Every function returns `Err(String)` naming the output path instead of
//! panicking; non-finite data points are skipped. Files are written atomically: the image is rendered
//! to a hidden temporary `.png` next to the target and renamed over it, so a reader never sees a
//! half-written figure. Missing parent directories are created.
//!
//! * `chart`: log–log and linear line/point charts ([`loglog_png`], [`lines_png`]).
//! * `field`: concentration fields as images ([`field_png`], [`field_series_png`]).
//! * `ternary`: the ternary phase diagram on its triangle ([`ternary_png`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

mod chart;
mod field;
mod ternary;

pub(crate) use chart::{lines_png, loglog_png};
pub use chart::{LogLogSeries, PowerLaw};
pub(crate) use field::field_series_png;
pub(crate) use ternary::{ternary_png, TernaryFigure};

/// The embedded font (DejaVu Sans).
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Family name under which the font is registered (plotters' default family).
const FONT: &str = "sans-serif";
/// Largest image we agree to allocate (pixels); 3 bytes per pixel.
const MAX_PIXELS: u64 = 1 << 26;

/// Register the embedded font once (idempotent; called at the start of every public fn).
fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Register under the generic family names too, so any default style plotters picks resolves.
        // A failure here cannot happen with the embedded font; if it did, text drawing would return
        // an error (FontUnavailable), which surfaces as a clean Err.
        for family in [FONT, "serif", "monospace"] {
            let _ = plotters::style::register_font(family, FontStyle::Normal, FONT_BYTES);
        }
    });
}

// ---------------------------------------------------------------------------------------------
// Output
// ---------------------------------------------------------------------------------------------

type Root<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Render `draw` onto a `size` bitmap (initially black: `draw` must fill it) and write it to `path` as
/// PNG, atomically
/// (temporary sibling file with a `.png` extension, so plotters' encoder picks PNG, then rename).
fn write_png<F>(path: &Path, size: (u32, u32), draw: F) -> Result<(), String>
where
    F: FnOnce(&Root<'_>) -> Result<(), String>,
{
    let name = path
        .file_name()
        .ok_or_else(|| format!("figure {}: path has no file name", path.display()))?
        .to_string_lossy()
        .into_owned();
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| {
            format!(
                "figure {}: cannot create directory {}: {e}",
                path.display(),
                parent.display()
            )
        })?;
    }
    let tmp = tmp_path(path, &name);
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        draw(&root)?;
        root.present().map_err(|e| format!("encoding PNG: {e}"))
        // `root` is dropped here; after a failed draw its Drop may still write `tmp`, removed below.
    })();
    let result = result.and_then(|()| {
        std::fs::rename(&tmp, path)
            .map_err(|e| format!("renaming {} into place: {e}", tmp.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|e| format!("figure {}: {e}", path.display()))
}

fn tmp_path(path: &Path, name: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp.png", std::process::id()))
}

#[cfg(test)]
mod test_util {
    //! Shared by the chart and field tests: reading back the PNGs they write.

    use std::path::Path;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

    /// Checks the file is a PNG and returns (width, height) from its IHDR chunk.
    pub(super) fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(bytes.len() > 33, "{} too short", path.display());
        assert_eq!(bytes[..8], PNG_SIGNATURE, "{} is not a PNG", path.display());
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    /// Decodes a PNG into (width, height, RGB bytes row by row from the top).
    pub(super) fn read_rgb(path: &Path) -> (usize, usize, Vec<u8>) {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => panic!("{}: unexpected colour type {other:?}", path.display()),
        };
        let (w, h) = (info.width as usize, info.height as usize);
        let rgb = buf[..w * h * channels]
            .chunks(channels)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        (w, h, rgb)
    }

    /// Names of the files in `dir` (to check no temporary file is left behind).
    pub(super) fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}
