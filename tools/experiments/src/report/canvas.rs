//! One PNG figure: plotters draws into an RGB buffer, the png crate encodes it, the file is
//! written atomically. The font is compiled in, so a figure looks the same on every machine.

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans.LICENSE`).
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The family every text of a figure uses.
pub const SANS: &str = "sans-serif";

/// Distinct line colours (the "tab10" palette), in legend order.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of the `i`-th series.
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn register_font() -> anyhow::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok =
        *DONE.get_or_init(|| plotters::style::register_font(SANS, FontStyle::Normal, FONT).is_ok());
    anyhow::ensure!(ok, "the compiled-in font could not be loaded");
    Ok(())
}

/// The drawing area of a figure.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws a `width` × `height` figure with `draw` and writes it to `path` as PNG.
pub fn png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&Area) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    register_font()?;
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root).with_context(|| format!("drawing {}", path.display()))?;
        root.present().map_err(plot_err)?;
    }
    somnav_metrics::atomic_write(path, |out| {
        let mut enc = png::Encoder::new(out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(&rgb).map_err(std::io::Error::other)?;
        w.finish().map_err(std::io::Error::other)
    })?;
    Ok(())
}

/// A plotters error as an anyhow error (plotters' errors borrow nothing but are not `Sync`
/// for every backend).
pub fn plot_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_a_png_of_its_size_with_what_was_drawn() {
        let dir = std::env::temp_dir().join(format!("somnav-canvas-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.png");
        png(&path, (40, 30), |root| {
            root.draw(&Rectangle::new([(0, 0), (19, 29)], RED.filled()))
                .map_err(plot_err)?;
            root.draw(&Text::new("x", (25, 5), (SANS, 12)))
                .map_err(plot_err)
        })
        .unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (40, 30));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        // Left half red, the far right white except where the text is.
        assert_eq!(&buf[..3], &[255, 0, 0]);
        let px = |x: usize, y: usize| &buf[(y * 40 + x) * 3..(y * 40 + x) * 3 + 3];
        assert_eq!(px(39, 29), &[255, 255, 255]);
        let inked = (25..35)
            .flat_map(|x| (5..20).map(move |y| (x, y)))
            .any(|(x, y)| px(x, y) != [255, 255, 255]);
        assert!(inked, "the text was drawn");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
