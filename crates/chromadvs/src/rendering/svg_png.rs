//! SVG to PNG with resvg and a bundled font (DejaVu Sans), so text renders the same on every machine.

use crate::error::{Error, Result};
use crate::io::atomic::write_atomic;
use crate::io::output::Outputs;
use std::path::Path;
use std::sync::{Arc, OnceLock};

/// The font database holding the bundled DejaVu Sans as the sans-serif family (built once).
fn fonts() -> Arc<resvg::usvg::fontdb::Database> {
    static DB: OnceLock<Arc<resvg::usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = resvg::usvg::fontdb::Database::new();
        db.load_font_data(dejavu::sans::regular().to_vec());
        db.load_font_data(dejavu::sans::bold().to_vec());
        db.set_sans_serif_family("DejaVu Sans");
        db.set_serif_family("DejaVu Sans");
        db.set_monospace_family("DejaVu Sans");
        Arc::new(db)
    })
    .clone()
}

/// Rasterises `svg` to RGBA PNG bytes at `scale` (1 = the SVG's own pixel size).
pub fn svg_to_png_bytes(svg: &str, scale: f32) -> Result<Vec<u8>> {
    let opts = resvg::usvg::Options {
        font_family: "DejaVu Sans".into(),
        fontdb: fonts(),
        ..Default::default()
    };
    let tree = resvg::usvg::Tree::from_str(svg, &opts).map_err(|e| Error::External(format!("SVG: {e}")))?;
    let size = tree.size().to_int_size();
    let (w, h) = (
        ((size.width() as f32) * scale).ceil() as u32,
        ((size.height() as f32) * scale).ceil() as u32,
    );
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w.max(1), h.max(1))
        .ok_or_else(|| Error::External(format!("cannot make a {w}x{h} image")))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| Error::External(format!("PNG encoding: {e}")))
}

/// Writes `svg` as `path`: SVG text for `.svg`, a PNG (rendered at 2× for sharpness) for `.png`.
pub fn save_svg_as(svg: &str, path: &Path, outputs: &Outputs) -> Result<()> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("svg") => write_atomic(path, svg.as_bytes(), outputs),
        Some("png") => write_atomic(path, &svg_to_png_bytes(svg, 2.0)?, outputs),
        _ => Err(Error::param(
            "-o/--output",
            format!("{}: a plot is written as .svg or .png", path.display()),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_renders_with_the_bundled_font() {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="120" height="40">
            <text x="5" y="30" font-family="sans-serif" font-size="24" fill="black">QE 18%</text></svg>"#;
        let png = svg_to_png_bytes(svg, 1.0).unwrap();
        let img = image::load_from_memory(&png).unwrap().to_luma8();
        assert_eq!((img.width(), img.height()), (120, 40));
        let dark = img.pixels().filter(|p| p.0[0] < 128).count();
        assert!(dark > 100, "the text left {dark} dark pixels: no font?");
        let blank = r#"<svg xmlns="http://www.w3.org/2000/svg" width="120" height="40"></svg>"#;
        let img = image::load_from_memory(&svg_to_png_bytes(blank, 1.0).unwrap())
            .unwrap()
            .to_luma8();
        assert_eq!(img.pixels().filter(|p| p.0[0] < 128).count(), 0);
    }
}
