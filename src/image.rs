//! RGB pictures of environments: a pixel buffer with the few shapes Gymnasium's pygame
//! renderers draw (filled polygons, filled circles, lines), and their files (PNG, an
//! animated GIF, a captioned contact sheet).
//!
//! Shapes are drawn in pygame's coordinates (y down) and [`Image::flip_vertical`] turns the
//! picture as Gymnasium's renderers do at the end. No anti-aliasing: edges are the pixel
//! centres inside the shape.

use crate::frames::FramesError;
use std::path::Path;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// A `w × h` RGB picture, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub w: usize,
    /// Height in pixels.
    pub h: usize,
    /// Pixels, row-major.
    pub px: Vec<Rgb>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> FramesError {
    FramesError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl Image {
    /// A picture filled with `bg`.
    pub fn new(w: usize, h: usize, bg: Rgb) -> Self {
        Image {
            w,
            h,
            px: vec![bg; w * h],
        }
    }

    /// A grayscale picture (luminance in [0, 1]) scaled up `scale` times.
    pub fn from_gray(w: usize, h: usize, lum: &[f32], scale: usize) -> Self {
        let (sw, sh) = (w * scale, h * scale);
        let mut img = Image::new(sw, sh, [0, 0, 0]);
        for y in 0..sh {
            for x in 0..sw {
                let v = (lum[(y / scale) * w + x / scale].clamp(0.0, 1.0) * 255.0).round() as u8;
                img.px[y * sw + x] = [v, v, v];
            }
        }
        img
    }

    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.px[y as usize * self.w + x as usize] = c;
        }
    }

    /// Fills the polygon with these corners (any simple polygon; even-odd rule).
    pub fn fill_polygon(&mut self, pts: &[(f64, f64)], c: Rgb) {
        if pts.len() < 3 {
            return;
        }
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        let (y0, y1) = (
            lo.floor().max(0.0) as i64,
            hi.ceil().min(self.h as f64) as i64,
        );
        let mut xs = Vec::new();
        for y in y0..y1 {
            let yc = y as f64 + 0.5;
            xs.clear();
            for i in 0..pts.len() {
                let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
                if (a.1 <= yc) != (b.1 <= yc) {
                    xs.push(a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0));
                }
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                let (from, to) = (
                    (pair[0] - 0.5).ceil() as i64,
                    (pair[1] - 0.5).floor() as i64,
                );
                for x in from..=to {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Fills the circle of radius `r` around (`cx`, `cy`).
    pub fn fill_circle(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A one-pixel line from `a` to `b`.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: Rgb) {
        let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            self.put(x.round() as i64, y.round() as i64, c);
        }
    }

    /// A filled axis-aligned rectangle `[x0, x1) × [y0, y1)`.
    pub fn fill_rect(&mut self, (x0, y0): (usize, usize), (x1, y1): (usize, usize), c: Rgb) {
        for y in y0..y1.min(self.h) {
            for x in x0..x1.min(self.w) {
                self.px[y * self.w + x] = c;
            }
        }
    }

    /// Turns the picture upside down (pygame's `flip(surf, False, True)`).
    pub fn flip_vertical(&mut self) {
        let w = self.w;
        for y in 0..self.h / 2 {
            let (top, bottom) = self.px.split_at_mut((self.h - 1 - y) * w);
            top[y * w..(y + 1) * w].swap_with_slice(&mut bottom[..w]);
        }
    }

    /// The picture shrunk by an integer factor (each pixel the mean of its block).
    pub fn shrunk(&self, k: usize) -> Image {
        let k = k.max(1);
        let (w, h) = (self.w / k, self.h / k);
        let mut out = Image::new(w.max(1), h.max(1), [255, 255, 255]);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for dy in 0..k {
                    for dx in 0..k {
                        let p = self.px[(y * k + dy) * self.w + x * k + dx];
                        for (s, v) in sum.iter_mut().zip(p) {
                            *s += u32::from(v);
                        }
                    }
                }
                let n = (k * k) as u32;
                out.px[y * w + x] = sum.map(|s| ((s + n / 2) / n) as u8);
            }
        }
        out
    }

    /// Writes the picture as an RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), FramesError> {
        let file = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
        let mut enc =
            png::Encoder::new(std::io::BufWriter::new(file), self.w as u32, self.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| io_err(path, e))?;
        let bytes: Vec<u8> = self.px.iter().flatten().copied().collect();
        writer.write_image_data(&bytes).map_err(|e| io_err(path, e))
    }
}

/// Writes `frames` (all of one size) as an animated GIF looping forever, `delay_cs`
/// hundredths of a second per frame; each frame's palette holds its own colours
/// (quantised by the encoder when a frame has more than 256).
pub fn write_gif(path: &Path, frames: &[Image], delay_cs: u16) -> Result<(), FramesError> {
    let Some(first) = frames.first() else {
        return Err(io_err(path, "no frames to write"));
    };
    let (w, h) = (first.w, first.h);
    if w > u16::MAX as usize || h > u16::MAX as usize || frames.iter().any(|f| (f.w, f.h) != (w, h))
    {
        return Err(io_err(path, "frames of different or oversized sizes"));
    }
    let file = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &[])
        .map_err(|e| io_err(path, e))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| io_err(path, e))?;
    for f in frames {
        let mut palette: Vec<Rgb> = Vec::new();
        let mut index = Vec::with_capacity(f.px.len());
        let mut many = false;
        for p in &f.px {
            let i = match palette.iter().position(|q| q == p) {
                Some(i) => i,
                None if palette.len() < 256 => {
                    palette.push(*p);
                    palette.len() - 1
                }
                None => {
                    many = true;
                    break;
                }
            };
            index.push(i as u8);
        }
        let mut frame = if many {
            let bytes: Vec<u8> = f.px.iter().flatten().copied().collect();
            gif::Frame::from_rgb_speed(w as u16, h as u16, &bytes, 10)
        } else {
            let flat: Vec<u8> = palette.iter().flatten().copied().collect();
            gif::Frame::from_palette_pixels(w as u16, h as u16, index, flat, None)
        };
        frame.delay = delay_cs;
        enc.write_frame(&frame).map_err(|e| io_err(path, e))?;
    }
    Ok(())
}

/// Writes a contact sheet of `tiles` (all of one size): `cols` columns, each tile with its
/// caption under it, and a `title` line on top.
pub fn write_sheet(
    path: &Path,
    tiles: &[Image],
    cols: usize,
    captions: &[String],
    title: &str,
) -> Result<(), FramesError> {
    use plotters::prelude::*;
    let err = |e: String| io_err(path, e);
    crate::font::register();
    let (tw, th) = tiles.first().map_or((1, 1), |t| (t.w, t.h));
    let (gap, caption_h, title_h) = (6usize, 18usize, 24usize);
    let cols = cols.max(1).min(tiles.len().max(1));
    let rows = tiles.len().div_ceil(cols).max(1);
    let w = cols * (tw + gap) + gap;
    let h = title_h + rows * (th + caption_h + gap) + gap;
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    root.draw_text(
        title,
        &("sans-serif", 16).into_font().color(&BLACK),
        (gap as i32, 4),
    )
    .map_err(|e| err(e.to_string()))?;
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    for (i, t) in tiles.iter().enumerate() {
        let ox = gap + (i % cols) * (tw + gap);
        let oy = title_h + gap + (i / cols) * (th + caption_h + gap);
        for y in 0..t.h {
            for x in 0..t.w {
                let [r, g, b] = t.px[y * t.w + x];
                root.draw_pixel(((ox + x) as i32, (oy + y) as i32), &RGBColor(r, g, b))
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        if let Some(c) = captions.get(i) {
            root.draw_text(c, &font, (ox as i32, (oy + th + 2) as i32))
                .map_err(|e| err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_cover_the_pixels_inside_them() {
        let mut img = Image::new(20, 10, [255, 255, 255]);
        img.fill_polygon(&[(2.0, 2.0), (8.0, 2.0), (8.0, 6.0), (2.0, 6.0)], [0, 0, 0]);
        let black = img.px.iter().filter(|p| **p == [0, 0, 0]).count();
        assert_eq!(black, 6 * 4, "a 6 × 4 rectangle");
        img.fill_circle(15.0, 5.0, 2.0, [255, 0, 0]);
        assert_eq!(img.px[5 * 20 + 15], [255, 0, 0]);
        assert_eq!(img.px[5 * 20 + 18], [255, 255, 255], "outside the radius");
        img.flip_vertical();
        assert_eq!(img.px[(9 - 5) * 20 + 15], [255, 0, 0]);
        assert_eq!(img.px[(9 - 2) * 20 + 2], [0, 0, 0], "row 2 is now row 7");
        let small = img.shrunk(2);
        assert_eq!((small.w, small.h), (10, 5));
    }
}
