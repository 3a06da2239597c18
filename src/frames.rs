//! Writing what an agent sees: grayscale frames as PNG files and contact sheets.

use std::path::Path;

/// Errors writing frames.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// File-system failure.
    #[error("{path}: {message}")]
    Io {
        /// Path.
        path: String,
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
        path: path.display().to_string(),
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

/// Lays `frames` (each `side × side`) out in a grid of `cols` columns with a 2-pixel gap.
pub fn contact_sheet(frames: &[Vec<f32>], side: usize, cols: usize) -> (usize, usize, Vec<f32>) {
    let cols = cols.max(1).min(frames.len().max(1));
    let rows = frames.len().div_ceil(cols).max(1);
    let gap = 2;
    let (w, h) = (cols * (side + gap) - gap, rows * (side + gap) - gap);
    let mut out = vec![1.0f32; w * h];
    for (i, f) in frames.iter().enumerate() {
        let (ox, oy) = ((i % cols) * (side + gap), (i / cols) * (side + gap));
        for y in 0..side {
            out[(oy + y) * w + ox..(oy + y) * w + ox + side]
                .copy_from_slice(&f[y * side..(y + 1) * side]);
        }
    }
    (w, h, out)
}
