//! Plots of a report as PNG files and SVG text (plotters, with a bundled DejaVu Sans font
//! so rendering works on a headless machine without system fonts).
//!
//! Invariant: every figure is drawn by one generic `Figure::draw`, once per backend, so
//! the PNG and the SVG show the same thing.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const W: u32 = 800;
const H: u32 = 480;

/// Sixteen distinct colours: Tableau 10, then six darker hues unlike any of them.
const PALETTE: [RGBColor; 16] = [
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
    RGBColor(0, 0, 128),
    RGBColor(128, 0, 0),
    RGBColor(0, 100, 0),
    RGBColor(75, 0, 130),
    RGBColor(184, 134, 11),
    RGBColor(0, 0, 0),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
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
    crate::font::register();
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

/// The mesh of a chart with numeric axes: x labels with as many decimals as a narrow range
/// needs (integers from a span of 100 up), axis titles.
fn numeric_mesh<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    xdesc: &str,
    ydesc: &str,
) -> DrawResult {
    let r = c.x_range();
    let span = (r.end - r.start).abs();
    let decimals = if span >= 100.0 {
        0
    } else if span >= 10.0 {
        1
    } else {
        2
    };
    c.configure_mesh()
        .x_desc(xdesc)
        .x_label_formatter(&|x| format!("{x:.decimals$}"))
        .y_desc(ydesc)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(e)
}

/// Sums Gaussian kernels centred on `centres` at each point of `at`, with Scott's bandwidth
/// of the sample `x` (scipy's `gaussian_kde` default), normalised by `x`'s size; points
/// outside `support` get 0.
fn kernel_sum(x: &[f64], centres: &[f64], at: &[f64], support: (f64, f64)) -> Vec<f64> {
    let n = x.len().max(1) as f64;
    let sd = if x.len() > 1 {
        crate::stats::std_sample(x)
    } else {
        1.0
    };
    let bw = (sd * n.powf(-0.2)).max(1e-9);
    let norm = 1.0 / (n * bw * (2.0 * std::f64::consts::PI).sqrt());
    at.iter()
        .map(|t| {
            if *t < support.0 || *t > support.1 {
                return 0.0;
            }
            centres
                .iter()
                .map(|v| (-0.5 * ((t - v) / bw).powi(2)).exp())
                .sum::<f64>()
                * norm
        })
        .collect()
}

/// Gaussian kernel density estimate, unbounded: the reference the bounded estimate is
/// tested against.
#[cfg(test)]
fn kde(x: &[f64], at: &[f64]) -> Vec<f64> {
    kernel_sum(x, x, at, (f64::NEG_INFINITY, f64::INFINITY))
}

/// A Gaussian KDE on a bounded support: mass that would fall below `lo` or above `hi` is
/// reflected back in (the boundary-corrected estimate), and the density is 0 outside.
pub(crate) fn kde_bounded(x: &[f64], at: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let mut mirrored: Vec<f64> = x.to_vec();
    mirrored.extend(x.iter().map(|v| 2.0 * lo - v));
    mirrored.extend(x.iter().map(|v| 2.0 * hi - v));
    // The bandwidth and normalisation are the sample's own, not the mirrored set's.
    kernel_sum(x, &mirrored, at, (lo, hi))
}

/// The ETC sample of one variant: the episodes of the solved runs and the count of runs
/// that failed (stopped at the cap).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EtcSample {
    /// Legend name.
    pub name: String,
    /// ETC of every solved run.
    pub solved: Vec<f64>,
    /// Runs that never reached the goal.
    pub failed: usize,
}

impl EtcSample {
    fn n(&self) -> usize {
        self.solved.len() + self.failed
    }
    fn label(&self) -> String {
        match self.failed {
            0 => format!("{} (n = {})", self.name, self.n()),
            f => format!("{} (n = {}, {f} failed)", self.name, self.n()),
        }
    }
}

/// How a variant's density is drawn.
enum Curve {
    /// A kernel density over the solved runs, scaled by the solved fraction.
    Smooth(Vec<f64>),
    /// Every solved run has the same ETC: a point mass there.
    Point(f64),
    /// No solved run.
    Empty,
}

struct Densities<'a> {
    title: &'a str,
    xlabel: &'a str,
    names: Vec<String>,
    hi: f64,
    cap: f64,
    ymax: f64,
    bw: f64,
    grid: Vec<f64>,
    curves: Vec<Curve>,
    hists: Option<Vec<Vec<f64>>>,
    /// Failed fraction per variant, drawn as a bar at the cap (area = fraction).
    failed: Vec<f64>,
    /// Failed runs per variant, written over a bar cut at the top of the chart.
    failed_n: Vec<usize>,
}

fn legend_box<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()
        .map_err(e)
}

impl Figure for Densities<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let mut chart = chart(root, self.title, 80, 0.0..self.hi, 0.0..self.ymax)?;
        numeric_mesh(&mut chart, self.xlabel, "density")?;
        let k = self.names.len().max(1) as f64;
        for (i, name) in self.names.iter().enumerate() {
            let c = color(i);
            let bw = self.bw;
            if let Some(h) = &self.hists {
                chart
                    .draw_series(h[i].iter().enumerate().map(|(b, y)| {
                        Rectangle::new(
                            [(b as f64 * bw, 0.0), ((b + 1) as f64 * bw, *y)],
                            c.mix(0.25).filled(),
                        )
                    }))
                    .map_err(e)?;
            }
            if self.failed[i] > 0.0 {
                // Failures: a solid bar of its own just right of the cap, one slot per variant.
                let slot = 2.6 * bw / k;
                let x0 = self.cap + 0.3 * bw + slot * i as f64;
                let full = self.failed[i] / bw;
                let top = full.min(self.ymax * 0.75);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, 0.0), (x0 + 0.8 * slot, top)],
                        c.filled(),
                    )))
                    .map_err(e)?;
                if top < full {
                    // Cut to keep the densities readable: say how many it stands for.
                    let label = format!("{}", self.failed_n[i]);
                    chart
                        .draw_series(std::iter::once(Text::new(
                            label,
                            (x0, top + self.ymax * 0.03),
                            ("sans-serif", 12).into_font().color(&c),
                        )))
                        .map_err(e)?;
                }
            }
            let line: Vec<(f64, f64)> = match &self.curves[i] {
                Curve::Smooth(d) => self.grid.iter().copied().zip(d.iter().copied()).collect(),
                Curve::Point(x) => vec![(*x, 0.0), (*x, self.ymax * 0.9)],
                Curve::Empty => vec![],
            };
            chart
                .draw_series(LineSeries::new(line, c.stroke_width(2)))
                .map_err(e)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(self.cap, 0.0), (self.cap, self.ymax)],
                BLACK.mix(0.4).stroke_width(1),
            )))
            .map_err(e)?;
        legend_box(&mut chart, SeriesLabelPosition::UpperRight)
    }
}

/// Normalised histograms (optional) plus kernel densities of several ETC samples (thesis
/// Figs 6.2–6.4 and 6.8) on the support `[lo, cap]` (the fewest episodes that can solve, the
/// cap): densities are boundary-corrected, a variant whose solved runs all agree is a point
/// mass, and failed runs are a solid bar beyond the cap. Areas are fractions of all runs.
/// Returns the SVG.
pub fn densities(
    stem: &Path,
    title: &str,
    xlabel: &str,
    series: &[EtcSample],
    support: (f64, f64),
    hist: bool,
) -> Result<String, String> {
    let (lo, cap) = (support.0, support.1.max(support.0 + 1.0));
    let bins = 30usize;
    let bw = cap / bins as f64;
    let hi = cap + 3.0 * bw;
    let grid: Vec<f64> = (0..=300).map(|i| hi * i as f64 / 300.0).collect();
    let curves: Vec<Curve> = series
        .iter()
        .map(|s| {
            let frac = s.solved.len() as f64 / s.n().max(1) as f64;
            match s.solved.as_slice() {
                [] => Curve::Empty,
                [first, rest @ ..] if rest.iter().all(|x| x == first) => Curve::Point(*first),
                v => Curve::Smooth(
                    kde_bounded(v, &grid, lo, cap)
                        .iter()
                        .map(|d| d * frac)
                        .collect(),
                ),
            }
        })
        .collect();
    let hists: Vec<Vec<f64>> = series
        .iter()
        .map(|s| {
            let mut h = vec![0.0; bins];
            for x in &s.solved {
                h[((x / bw) as usize).min(bins - 1)] += 1.0;
            }
            h.iter().map(|c| c / (s.n().max(1) as f64 * bw)).collect()
        })
        .collect();
    let failed: Vec<f64> = series
        .iter()
        .map(|s| s.failed as f64 / s.n().max(1) as f64)
        .collect();
    let mut ymax = 1e-9f64;
    for c in &curves {
        if let Curve::Smooth(d) = c {
            ymax = d.iter().copied().fold(ymax, f64::max);
        }
    }
    if hist {
        ymax = hists.iter().flatten().copied().fold(ymax, f64::max);
    }
    let fig = Densities {
        title,
        xlabel,
        names: series.iter().map(EtcSample::label).collect(),
        hi,
        cap,
        // Head room so the legend in the upper right covers no curve.
        ymax: ymax * 1.45,
        bw,
        grid,
        curves,
        hists: hist.then_some(hists),
        failed,
        failed_n: series.iter().map(|s| s.failed).collect(),
    };
    render(stem, &fig)
}

struct Curves<'a> {
    title: &'a str,
    /// What the axes show.
    xlabel: &'a str,
    ylabel: &'a str,
    names: Vec<String>,
    /// Per series, the x of each point, the line and the band's bounds.
    xs: Vec<Vec<f64>>,
    mean: Vec<Vec<f64>>,
    lower: Vec<Vec<f64>>,
    upper: Vec<Vec<f64>>,
    lo: f64,
    hi: f64,
    /// Where the legend goes (where the curves are not).
    legend: SeriesLabelPosition,
}

impl Figure for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let (x0, x1) = self
            .xs
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            });
        let (x0, x1) = if x0 < x1 { (x0, x1) } else { (1.0, 2.0) };
        let mut chart = chart(root, self.title, 70, x0..x1, self.lo..self.hi)?;
        numeric_mesh(&mut chart, self.xlabel, self.ylabel)?;
        for (i, name) in self.names.iter().enumerate() {
            let c = color(i);
            let xs = &self.xs[i];
            let upper = xs.iter().copied().zip(self.upper[i].iter().copied());
            let lower = xs.iter().copied().zip(self.lower[i].iter().copied()).rev();
            let band: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))
                .map_err(e)?;
            chart
                .draw_series(LineSeries::new(
                    xs.iter().zip(&self.mean[i]).map(|(x, v)| (*x, *v)),
                    c.stroke_width(2),
                ))
                .map_err(e)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend_box(&mut chart, self.legend.clone())
    }
}

/// Reward curves as lines with ±1 std bands clipped to the rewards that occurred (`range`:
/// a mean reward cannot leave them), the y axis fitted with 5 % padding.
fn reward_figure<'a>(
    title: &'a str,
    xlabel: &'a str,
    names: Vec<String>,
    series: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    range: (f64, f64),
) -> Curves<'a> {
    let (mut xs, mut mean, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, m, s) in series {
        let l: Vec<f64> = m
            .iter()
            .zip(&s)
            .map(|(a, b)| (a - b).max(range.0))
            .collect();
        let u: Vec<f64> = m
            .iter()
            .zip(&s)
            .map(|(a, b)| (a + b).min(range.1))
            .collect();
        lo = l.iter().copied().fold(lo, f64::min);
        hi = u.iter().copied().fold(hi, f64::max);
        xs.push(x);
        mean.push(m);
        lower.push(l);
        upper.push(u);
    }
    if !lo.is_finite() || !hi.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = (hi - lo).max(1e-9) * 0.05;
    Curves {
        title,
        xlabel,
        ylabel: "mean episode reward",
        names,
        xs,
        mean,
        lower,
        upper,
        lo: lo - pad,
        hi: hi + pad,
        // Rewards rise to the right: the lower right is where the curves are not.
        legend: SeriesLabelPosition::LowerRight,
    }
}

/// The smallest and largest reward of every series.
fn reward_range(ranges: impl Iterator<Item = (f64, f64)>) -> (f64, f64) {
    ranges.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (lo, hi)| {
        (a.min(lo), b.max(hi))
    })
}

/// Mean episode reward against env steps with a ±1 std band, from each variant's
/// [`StepCurve`](super::StepCurve): for learners whose episodes differ in length.
pub(crate) fn step_curves(
    stem: &Path,
    title: &str,
    series: &[(String, &super::StepCurve)],
) -> Result<String, String> {
    let range = reward_range(series.iter().map(|(_, c)| c.range));
    let lines = series
        .iter()
        .map(|(_, c)| {
            let pts = c.points();
            (
                pts.iter().map(|p| p.0).collect(),
                pts.iter().map(|p| p.1).collect(),
                pts.iter().map(|p| p.2).collect(),
            )
        })
        .collect();
    let names = series
        .iter()
        .map(|(n, c)| format!("{n} ({} runs)", c.runs()))
        .collect();
    render(
        stem,
        &reward_figure(title, "env steps", names, lines, range),
    )
}

/// A performance profile per series: the fraction of its runs whose final return is above
/// each threshold, with a 95 % bootstrap band.
pub(crate) fn profiles(
    stem: &Path,
    title: &str,
    series: &[super::aggregate::Profile],
) -> Result<String, String> {
    let fig = Curves {
        title,
        xlabel: "final return τ",
        ylabel: "fraction of runs with final return > τ",
        names: series.iter().map(|s| s.name.clone()).collect(),
        xs: series.iter().map(|s| s.taus.clone()).collect(),
        mean: series.iter().map(|s| s.fraction.clone()).collect(),
        lower: series.iter().map(|s| s.lower.clone()).collect(),
        upper: series.iter().map(|s| s.upper.clone()).collect(),
        lo: -0.02,
        hi: 1.02,
        // Profiles fall to the right: the upper right is where they are not.
        legend: SeriesLabelPosition::UpperRight,
    };
    render(stem, &fig)
}

/// Mean episode reward per episode with a ±1 std band (thesis Figs 6.5–6.6), from each
/// variant's [`RewardCurve`] (runs padded with their last reward up to the horizon).
pub(crate) fn reward_curves(
    stem: &Path,
    title: &str,
    series: &[(String, &super::RewardCurve)],
) -> Result<String, String> {
    let range = reward_range(series.iter().map(|(_, c)| c.range));
    let lines = series
        .iter()
        .map(|(_, c)| {
            let (m, s) = c.mean_std();
            ((1..=m.len()).map(|k| k as f64).collect(), m, s)
        })
        .collect();
    let names = series
        .iter()
        .map(|(n, c)| format!("{n} ({} runs)", c.runs()))
        .collect();
    render(stem, &reward_figure(title, "episode", names, lines, range))
}

struct Boxes<'a> {
    title: &'a str,
    names: Vec<String>,
    /// Per series: (low whisker, q1, median, q3, high whisker).
    stats: Vec<[f64; 5]>,
    /// Per series: the values beyond the whiskers.
    outliers: Vec<Vec<f64>>,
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
            chart
                .draw_series(
                    self.outliers[i]
                        .iter()
                        .map(|x| Circle::new((*x, y), 3, c.stroke_width(1))),
                )
                .map_err(e)?;
        }
        Ok(())
    }
}

/// Horizontal box plots (Tukey whiskers) of several samples (thesis Fig. 6.7).
pub(crate) fn box_plots(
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
        outliers: series
            .iter()
            .map(|(_, v)| {
                let [lo, _, _, _, hi] = tukey(v);
                v.iter().copied().filter(|x| *x < lo || *x > hi).collect()
            })
            .collect(),
        hi,
    };
    render(stem, &fig)
}

/// One sweep point on a marginal plot: its category (index into the key's values), ETC mean
/// and 95 % interval, and whether it is the marked point.
pub(crate) struct SweepDot {
    pub cat: usize,
    pub mean: f64,
    pub ci: (f64, f64),
    pub marked: bool,
}

struct Marginal<'a> {
    title: &'a str,
    key: &'a str,
    values: &'a [String],
    dots: &'a [SweepDot],
    hi: f64,
}

impl Figure for Marginal<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let n = self.values.len();
        let values = self.values.to_vec();
        let mut chart = chart(root, self.title, 70, -0.5..(n as f64 - 0.5), 0.0..self.hi)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.max(1))
            .x_label_formatter(&|x| {
                let k = x.round();
                if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < values.len() {
                    values[k as usize].clone()
                } else {
                    String::new()
                }
            })
            .x_desc(self.key)
            .y_desc("ETC mean (95 % bootstrap interval)")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(e)?;
        // Points spread across their category so intervals do not overlap.
        let per = |c: usize| self.dots.iter().filter(|d| d.cat == c).count().max(1);
        let mut seen = vec![0usize; n];
        for d in self.dots {
            let k = seen[d.cat];
            seen[d.cat] += 1;
            let x = d.cat as f64 - 0.35 + 0.7 * (k as f64 + 0.5) / per(d.cat) as f64;
            let c = if d.marked { PALETTE[3] } else { PALETTE[0] };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, d.ci.0), (x, d.ci.1)],
                    c.mix(0.5).stroke_width(1),
                )))
                .map_err(e)?;
            let r = if d.marked { 5 } else { 3 };
            chart
                .draw_series(std::iter::once(Circle::new((x, d.mean), r, c.filled())))
                .map_err(e)?;
        }
        // The mean over the points of each value, as a line.
        let line: Vec<(f64, f64)> = (0..n)
            .filter_map(|c| {
                let m: Vec<f64> = self
                    .dots
                    .iter()
                    .filter(|d| d.cat == c)
                    .map(|d| d.mean)
                    .collect();
                (!m.is_empty()).then(|| (c as f64, m.iter().sum::<f64>() / m.len() as f64))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(line, PALETTE[7].stroke_width(2)))
            .map_err(e)?;
        Ok(())
    }
}

/// ETC mean of every sweep point against one swept key's values (a category each), the
/// marked point in red, the mean over the points of each value as a grey line.
pub(crate) fn sweep_marginal(
    stem: &Path,
    title: &str,
    key: &str,
    values: &[String],
    dots: &[SweepDot],
) -> Result<String, String> {
    let hi = dots
        .iter()
        .map(|d| d.ci.1.max(d.mean))
        .fold(1.0f64, f64::max)
        * 1.05;
    render(
        stem,
        &Marginal {
            title,
            key,
            values,
            dots,
            hi,
        },
    )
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
    fn bounded_kde_puts_no_mass_outside_the_support_and_keeps_all_inside() {
        // ETCs near the lowest possible value (the window, 10) and the cap (100).
        let x = [10.0, 11.0, 12.0, 14.0, 20.0, 95.0, 99.0, 100.0];
        let grid: Vec<f64> = (0..=2400).map(|i| i as f64 * 0.05 - 5.0).collect(); // -5 ..= 115
        let d = kde_bounded(&x, &grid, 10.0, 100.0);
        for (t, v) in grid.iter().zip(&d) {
            if *t < 10.0 || *t > 100.0 {
                assert_eq!(*v, 0.0, "mass at {t}");
            }
        }
        let area: f64 = d.iter().sum::<f64>() * 0.05;
        assert!(
            (area - 1.0).abs() < 5e-3,
            "all the mass stays inside: {area}"
        );
        // The plain estimate leaks below the window.
        let plain = kde(&x, &grid);
        let leak: f64 = grid
            .iter()
            .zip(&plain)
            .filter(|(t, _)| **t < 10.0)
            .map(|(_, v)| v * 0.05)
            .sum();
        assert!(leak > 0.01, "{leak}");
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
        let etc = |name: &str, v: &[f64], failed| EtcSample {
            name: name.into(),
            solved: v.to_vec(),
            failed,
        };
        let samples = vec![
            etc("dqn", &a, 0),
            etc("focused", &b, 3),
            etc("flat", &[120.0; 9], 0),
        ];
        let svg = densities(
            &dir.join("d"),
            "ETC",
            "episodes to complete",
            &samples,
            (10.0, 400.0),
            true,
        )
        .unwrap();
        assert!(
            svg.contains("<svg")
                && svg.contains("focused (n = 53, 3 failed)")
                && svg.contains("density")
        );
        let mut curve = super::super::RewardCurve::new(500);
        curve.add(&[10.0, 50.0, 200.0]);
        curve.add(&[20.0, 200.0]);
        let svg = reward_curves(&dir.join("r"), "rewards", &[("dqn".to_string(), &curve)]).unwrap();
        assert!(svg.contains("dqn (2 runs)"));
        let svg = box_plots(&dir.join("b"), "ETC by agents", &s).unwrap();
        assert!(svg.contains("focused (n = 50)"));
        for f in ["d.png", "r.png", "b.png", "d.svg"] {
            assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
