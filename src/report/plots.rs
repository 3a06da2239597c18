//! Plots of a report as PNG files and SVG text (plotters, with a bundled DejaVu Sans font
//! so rendering works on a headless machine without system fonts).
//!
//! Invariant: every figure is drawn by one generic `Figure::draw`, once per backend, so
//! the PNG and the SVG show the same thing.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const W: u32 = 800;
const H: u32 = 480;

const PALETTE: [RGBColor; 10] = [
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

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled TTF is valid; a failure would show as missing text in the report tests.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type DrawResult = Result<(), String>;

fn e<T: std::fmt::Debug>(x: T) -> String {
    format!("{x:?}")
}

/// A figure that can draw itself on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

/// Renders `fig` to `<stem>.png` and `<stem>.svg`; returns the SVG text.
fn render(stem: &Path, fig: &impl Figure) -> Result<String, String> {
    register_font();
    let png = stem.with_extension("png");
    {
        let root = BitMapBackend::new(&png, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        fig.draw(&root)?;
        root.present().map_err(e)?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        fig.draw(&root)?;
        root.present().map_err(e)?;
    }
    std::fs::write(stem.with_extension("svg"), &svg).map_err(e)?;
    Ok(svg)
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A captioned chart over `x` × `y` with the report's margins.
fn chart<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    y_area: u32,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<Chart<'a, DB>, String> {
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x, y)
        .map_err(e)
}

/// The mesh of a chart with numeric axes: integer x labels, axis titles.
fn numeric_mesh<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    xdesc: &str,
    ydesc: &str,
) -> DrawResult {
    c.configure_mesh()
        .x_desc(xdesc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(ydesc)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(e)
}

/// Gaussian kernel density estimate with Scott's bandwidth (scipy's `gaussian_kde` default).
pub fn kde(x: &[f64], at: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let sd = if x.len() > 1 {
        crate::stats::std_sample(x)
    } else {
        1.0
    };
    let bw = (sd * n.powf(-0.2)).max(1e-9);
    let norm = 1.0 / (n * bw * (2.0 * std::f64::consts::PI).sqrt());
    at.iter()
        .map(|t| {
            x.iter()
                .map(|v| (-0.5 * ((t - v) / bw).powi(2)).exp())
                .sum::<f64>()
                * norm
        })
        .collect()
}

struct Densities<'a> {
    title: &'a str,
    xlabel: &'a str,
    names: Vec<String>,
    hi: f64,
    ymax: f64,
    bw: f64,
    grid: Vec<f64>,
    curves: Vec<Vec<f64>>,
    hists: Option<Vec<Vec<f64>>>,
}

fn legend_box<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> DrawResult {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)
}

impl Figure for Densities<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let mut chart = chart(root, self.title, 80, 0.0..self.hi, 0.0..self.ymax)?;
        numeric_mesh(&mut chart, self.xlabel, "density")?;
        for (i, name) in self.names.iter().enumerate() {
            let c = color(i);
            if let Some(h) = &self.hists {
                let bw = self.bw;
                chart
                    .draw_series(h[i].iter().enumerate().map(|(b, y)| {
                        Rectangle::new(
                            [(b as f64 * bw, 0.0), ((b + 1) as f64 * bw, *y)],
                            c.mix(0.25).filled(),
                        )
                    }))
                    .map_err(e)?;
            }
            chart
                .draw_series(LineSeries::new(
                    self.grid
                        .iter()
                        .copied()
                        .zip(self.curves[i].iter().copied()),
                    c.stroke_width(2),
                ))
                .map_err(e)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend_box(&mut chart)
    }
}

/// Normalised histograms (optional) plus kernel densities of several samples
/// (thesis Figs 6.2–6.4 and 6.8); returns the SVG.
pub fn densities(
    stem: &Path,
    title: &str,
    xlabel: &str,
    series: &[(String, Vec<f64>)],
    hist: bool,
) -> Result<String, String> {
    let all: Vec<f64> = series.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    let hi = all.iter().copied().fold(1.0f64, f64::max) * 1.05;
    let bins = 30usize;
    let bw = hi / bins as f64;
    let grid: Vec<f64> = (0..=200).map(|i| hi * i as f64 / 200.0).collect();
    let curves: Vec<Vec<f64>> = series.iter().map(|(_, v)| kde(v, &grid)).collect();
    let hists: Vec<Vec<f64>> = series
        .iter()
        .map(|(_, v)| {
            let mut h = vec![0.0; bins];
            for x in v {
                h[((x / bw) as usize).min(bins - 1)] += 1.0;
            }
            h.iter().map(|c| c / (v.len().max(1) as f64 * bw)).collect()
        })
        .collect();
    let mut ymax = curves.iter().flatten().copied().fold(1e-9, f64::max);
    if hist {
        ymax = hists.iter().flatten().copied().fold(ymax, f64::max);
    }
    let fig = Densities {
        title,
        xlabel,
        names: series
            .iter()
            .map(|(n, v)| format!("{n} (n = {})", v.len()))
            .collect(),
        hi,
        ymax: ymax * 1.1,
        bw,
        grid,
        curves,
        hists: hist.then_some(hists),
    };
    render(stem, &fig)
}

struct Curves<'a> {
    title: &'a str,
    names: Vec<String>,
    mean: Vec<Vec<f64>>,
    std: Vec<Vec<f64>>,
    lo: f64,
    hi: f64,
}

impl Figure for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let len = self.mean.iter().map(|m| m.len()).max().unwrap_or(1);
        let mut chart = chart(root, self.title, 70, 1.0..len as f64, self.lo..self.hi)?;
        numeric_mesh(&mut chart, "episode", "mean episode reward")?;
        for (i, name) in self.names.iter().enumerate() {
            let c = color(i);
            let (m, s) = (&self.mean[i], &self.std[i]);
            let upper: Vec<(f64, f64)> = m
                .iter()
                .zip(s)
                .enumerate()
                .map(|(k, (a, b))| ((k + 1) as f64, a + b))
                .collect();
            let lower: Vec<(f64, f64)> = m
                .iter()
                .zip(s)
                .enumerate()
                .map(|(k, (a, b))| ((k + 1) as f64, a - b))
                .rev()
                .collect();
            let band: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))
                .map_err(e)?;
            chart
                .draw_series(LineSeries::new(
                    m.iter().enumerate().map(|(k, v)| ((k + 1) as f64, *v)),
                    c.stroke_width(2),
                ))
                .map_err(e)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend_box(&mut chart)
    }
}

/// Mean episode reward per episode with a ±1 std band (thesis Figs 6.5–6.6). Each trial's
/// rewards are padded with its last reward up to `horizon` episodes.
pub fn reward_curves(
    stem: &Path,
    title: &str,
    series: &[(String, Vec<Vec<f64>>)],
    horizon: usize,
) -> Result<String, String> {
    let mut mean = Vec::new();
    let mut std = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, runs) in series {
        let len = runs
            .iter()
            .map(|r| r.len())
            .max()
            .unwrap_or(1)
            .min(horizon)
            .max(1);
        let mut m = Vec::with_capacity(len);
        let mut s = Vec::with_capacity(len);
        for k in 0..len {
            let col: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.get(k).or(r.last()).copied())
                .collect();
            let mu = crate::stats::mean(&col);
            let sd = crate::stats::std_pop(&col);
            lo = lo.min(mu - sd);
            hi = hi.max(mu + sd);
            m.push(mu);
            s.push(sd);
        }
        mean.push(m);
        std.push(s);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = (hi - lo).max(1e-9) * 0.05;
    let fig = Curves {
        title,
        names: series
            .iter()
            .map(|(n, r)| format!("{n} ({} runs)", r.len()))
            .collect(),
        mean,
        std,
        lo: lo - pad,
        hi: hi + pad,
    };
    render(stem, &fig)
}

struct Boxes<'a> {
    title: &'a str,
    names: Vec<String>,
    /// Per series: (low whisker, q1, median, q3, high whisker).
    stats: Vec<[f64; 5]>,
    hi: f64,
}

/// Tukey box statistics: quartiles (numpy linear) and whiskers at the most extreme values
/// within 1.5 IQR of the box.
fn tukey(v: &[f64]) -> [f64; 5] {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return [0.0; 5];
    }
    let q = |p| crate::stats::quantile_sorted(&s, p);
    let (q1, med, q3) = (q(0.25), q(0.5), q(0.75));
    let iqr = q3 - q1;
    let lo = s
        .iter()
        .copied()
        .find(|x| *x >= q1 - 1.5 * iqr)
        .unwrap_or(q1);
    let hi = s
        .iter()
        .rev()
        .copied()
        .find(|x| *x <= q3 + 1.5 * iqr)
        .unwrap_or(q3);
    [lo, q1, med, q3, hi]
}

impl Figure for Boxes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let n = self.names.len();
        let label_w = self
            .names
            .iter()
            .map(|s| s.chars().count())
            .max()
            .unwrap_or(4) as u32
            * 8
            + 20;
        let names = self.names.clone();
        let mut chart = chart(
            root,
            self.title,
            label_w.min(360),
            0.0..self.hi,
            -0.5..(n as f64 - 0.5),
        )?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(n.max(1))
            .y_label_formatter(&|y| {
                let k = y.round();
                if (y - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                    names[n - 1 - k as usize].clone()
                } else {
                    String::new()
                }
            })
            .x_desc("episodes to complete")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(e)?;
        for (i, st) in self.stats.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            let c = color(i);
            let [lo, q1, med, q3, hi] = *st;
            let h = 0.3;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(q1, y - h), (q3, y + h)],
                    c.mix(0.3).filled(),
                )))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(q1, y - h), (q3, y + h)],
                    c.stroke_width(1),
                )))
                .map_err(e)?;
            let lines = [
                vec![(med, y - h), (med, y + h)],
                vec![(lo, y), (q1, y)],
                vec![(q3, y), (hi, y)],
                vec![(lo, y - h / 2.0), (lo, y + h / 2.0)],
                vec![(hi, y - h / 2.0), (hi, y + h / 2.0)],
            ];
            for l in lines {
                chart
                    .draw_series(std::iter::once(PathElement::new(l, c.stroke_width(2))))
                    .map_err(e)?;
            }
        }
        Ok(())
    }
}

/// Horizontal box plots (Tukey whiskers) of several samples (thesis Fig. 6.7).
pub fn box_plots(
    stem: &Path,
    title: &str,
    series: &[(String, Vec<f64>)],
) -> Result<String, String> {
    let hi = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(1.0f64, f64::max)
        * 1.05;
    let fig = Boxes {
        title,
        names: series
            .iter()
            .map(|(n, v)| format!("{n} (n = {})", v.len()))
            .collect(),
        stats: series.iter().map(|(_, v)| tukey(v)).collect(),
        hi,
    };
    render(stem, &fig)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tukey_whiskers_stay_within_the_data() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 100.0];
        let [lo, q1, med, q3, hi] = tukey(&v);
        assert_eq!((lo, q1, med, q3), (1.0, 2.25, 3.5, 4.75));
        assert_eq!(hi, 5.0, "100 is an outlier beyond 1.5 IQR");
    }

    #[test]
    fn kde_integrates_to_one() {
        let x = [100.0, 120.0, 150.0, 300.0, 310.0];
        let grid: Vec<f64> = (0..=2000).map(|i| i as f64 * 0.5 - 200.0).collect();
        let d = kde(&x, &grid);
        let area: f64 = d.iter().sum::<f64>() * 0.5;
        assert!((area - 1.0).abs() < 1e-3, "{area}");
    }

    #[test]
    fn figures_render_to_png_and_svg() {
        let dir = std::env::temp_dir().join(format!("maces-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a: Vec<f64> = (0..50).map(|i| 100.0 + (i * 7 % 40) as f64).collect();
        let b: Vec<f64> = (0..50).map(|i| 200.0 + (i * 11 % 90) as f64).collect();
        let s = vec![
            ("dqn".to_string(), a.clone()),
            ("focused".to_string(), b.clone()),
        ];
        let svg = densities(&dir.join("d"), "ETC", "episodes to complete", &s, true).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("focused (n = 50)") && svg.contains("density")
        );
        let runs = vec![(
            "dqn".to_string(),
            vec![vec![10.0, 50.0, 200.0], vec![20.0, 200.0]],
        )];
        let svg = reward_curves(&dir.join("r"), "rewards", &runs, 500).unwrap();
        assert!(svg.contains("dqn (2 runs)"));
        let svg = box_plots(&dir.join("b"), "ETC by agents", &s).unwrap();
        assert!(svg.contains("focused (n = 50)"));
        for f in ["d.png", "r.png", "b.png", "d.svg"] {
            assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
