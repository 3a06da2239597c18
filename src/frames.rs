//! Writing what an agent sees: grayscale frames as PNG files and contact sheets.

use std::path::Path;

/// Errors writing frames.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// File-system or encoding failure.
    #[error("{}: {message}", path.display())]
    Io {
        /// Path.
        path: std::path::PathBuf,
        /// Cause.
        message: String,
    },
}

/// Writes a `w × h` grayscale image (luminance in [0, 1], row-major) scaled up `scale` times.
pub fn write_gray_png(
    path: &Path,
    w: usize,
    h: usize,
    lum: &[f32],
    scale: usize,
) -> Result<(), FramesError> {
    let err = |m: String| FramesError::Io {
        path: path.to_path_buf(),
        message: m,
    };
    let (sw, sh) = (w * scale, h * scale);
    let mut px = vec![0u8; sw * sh];
    for y in 0..sh {
        for x in 0..sw {
            px[y * sw + x] =
                (lum[(y / scale) * w + x / scale].clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), sw as u32, sh as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(|e| err(e.to_string()))?;
    writer.write_image_data(&px).map_err(|e| err(e.to_string()))
}

/// Writes a contact sheet of `frames` (each `side × side`, luminance in [0, 1]) to `path`:
/// `cols` columns, each tile scaled ×2 with its caption under it, and `note` (e.g. that
/// frames were left out) as a last line.
pub fn write_captioned_sheet(
    path: &Path,
    frames: &[Vec<f32>],
    side: usize,
    cols: usize,
    captions: &[String],
    note: Option<&str>,
) -> Result<(), FramesError> {
    use plotters::prelude::*;
    let err = |m: String| FramesError::Io {
        path: path.to_path_buf(),
        message: m,
    };
    crate::font::register();
    let (scale, gap, caption_h) = (2usize, 6usize, 18usize);
    let tile = side * scale;
    let cols = cols.max(1).min(frames.len().max(1));
    let rows = frames.len().div_ceil(cols).max(1);
    let note_h = if note.is_some() { 24 } else { 0 };
    let w = cols * (tile + gap) + gap;
    let h = rows * (tile + caption_h + gap) + gap + note_h;
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    for (i, f) in frames.iter().enumerate() {
        let ox = gap + (i % cols) * (tile + gap);
        let oy = gap + (i / cols) * (tile + caption_h + gap);
        for y in 0..tile {
            for x in 0..tile {
                let v = (f[(y / scale) * side + x / scale].clamp(0.0, 1.0) * 255.0).round() as u8;
                root.draw_pixel(((ox + x) as i32, (oy + y) as i32), &RGBColor(v, v, v))
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        if let Some(c) = captions.get(i) {
            root.draw_text(c, &font, (ox as i32, (oy + tile + 2) as i32))
                .map_err(|e| err(e.to_string()))?;
        }
    }
    if let Some(n) = note {
        let at = (gap as i32, (h - note_h + 4) as i32);
        root.draw_text(n, &("sans-serif", 15).into_font().color(&RED), at)
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
