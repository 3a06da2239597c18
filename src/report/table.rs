//! One table model for the summary, rendered to a terminal, to Markdown and to HTML.
//!
//! Invariant: the three renderings show the same cells; the terminal leaves out the
//! columns marked `wide` to stay narrow, and only HTML escapes (every cell, always).

use super::Row;
use crate::stats::improvement_pct;

/// A column of the summary table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// Header in Markdown and HTML.
    pub header: &'static str,
    /// Header in the terminal.
    pub short: &'static str,
    /// Left out of the terminal rendering.
    pub wide: bool,
}

/// A row of cells; `thesis` rows carry the thesis's published figures.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableRow {
    /// One cell per column, already formatted.
    pub cells: Vec<String>,
    /// A row of the thesis's figures (indented in the terminal, italic in HTML).
    pub thesis: bool,
}

/// A table of formatted cells.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Table {
    /// The columns.
    pub columns: Vec<Column>,
    /// The rows.
    pub rows: Vec<TableRow>,
}

const fn col(header: &'static str, short: &'static str, wide: bool) -> Column {
    Column {
        header,
        short,
        wide,
    }
}

/// The summary's columns, in order.
pub(crate) const SUMMARY_COLUMNS: [Column; 16] = [
    col("variant", "variant", false),
    col("agents", "ag", false),
    col("n", "n", false),
    col("failures", "fail", false),
    col("ETC mean", "ETC mean", false),
    col("95 % CI of mean", "CI", true),
    col("std", "std", false),
    col("median", "median", false),
    col("q1", "q1", false),
    col("q3", "q3", false),
    col("IQM", "IQM", true),
    col("improvement", "improv", false),
    col("K-S p", "K-S p", false),
    col("steps / episode", "steps/ep", false),
    col("s / trial", "s/trial", false),
    col("received / agent", "recv", true),
];

const DASH: &str = "–";

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| DASH.to_string(), |x| format!("{x:.prec$}"))
}

/// An improvement in percent with its sign, or a dash.
pub(crate) fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| DASH.to_string(), |x| format!("{x:+.1}%"))
}

/// A p-value: three decimals without trailing zeros from 0.001 up (`1.0`, `0.42`), else
/// scientific with two digits (`4.1e-4`).
pub(crate) fn pval(v: Option<f64>) -> String {
    match v {
        None => DASH.to_string(),
        Some(p) if p >= 1e-3 => {
            let s = format!("{p:.3}");
            let s = s.trim_end_matches('0');
            if s.ends_with('.') {
                format!("{s}0")
            } else {
                s.to_string()
            }
        }
        Some(p) => format!("{p:.1e}"),
    }
}

/// The thesis's improvement for row `r`: its mean against its baseline's thesis mean.
fn thesis_improvement(rows: &[Row], r: &Row) -> Option<f64> {
    let m = r.thesis.as_ref()?.mean?;
    let b = r.baseline.as_ref()?;
    let bm = rows
        .iter()
        .find(|x| &x.variant == b)?
        .thesis
        .as_ref()?
        .mean?;
    Some(improvement_pct(bm, m))
}

/// The summary table of `rows`: one row per variant, and a thesis row under each variant
/// that has the thesis's figures.
pub fn summary(rows: &[Row]) -> Table {
    let mut out = Vec::new();
    for r in rows {
        let e = &r.etc;
        out.push(TableRow {
            cells: vec![
                r.variant.clone(),
                r.agents.to_string(),
                e.n.to_string(),
                r.failures.to_string(),
                format!("{:.2}", e.mean),
                format!("{:.1}–{:.1}", r.ci_mean.0, r.ci_mean.1),
                format!("{:.2}", e.std),
                format!("{:.1}", e.median),
                format!("{:.1}", e.q1),
                format!("{:.1}", e.q3),
                format!("{:.1}", e.iqm),
                pct(r.improvement),
                pval(r.ks_p),
                format!("{:.1}", r.mean_steps),
                format!("{:.3}", r.wall_per_trial),
                format!("{:.0}", r.received),
            ],
            thesis: false,
        });
        if let Some(t) = &r.thesis {
            let blank = String::new;
            out.push(TableRow {
                cells: vec![
                    format!("thesis ({})", t.source),
                    blank(),
                    blank(),
                    t.failures.map_or(DASH.into(), |f| f.to_string()),
                    opt(t.mean, 2),
                    blank(),
                    opt(t.std, 2),
                    opt(t.median, 0),
                    opt(t.q1, 0),
                    opt(t.q3, 0),
                    blank(),
                    pct(thesis_improvement(rows, r)),
                    blank(),
                    blank(),
                    blank(),
                    blank(),
                ],
                thesis: true,
            });
        }
    }
    Table {
        columns: SUMMARY_COLUMNS.to_vec(),
        rows: out,
    }
}

/// Escapes text for HTML element content and attribute values.
/// `s` with Markdown's markup characters backslash-escaped, so a name shows as written.
pub(crate) fn md_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if "\\`*_[]<>#|~".contains(c) {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

pub(crate) fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

impl Table {
    /// Space-aligned columns for a terminal (wide columns left out), thesis rows indented.
    pub fn terminal(&self) -> String {
        let shown: Vec<usize> = (0..self.columns.len())
            .filter(|&i| !self.columns[i].wide)
            .collect();
        let cell = |r: &TableRow, i: usize| -> String {
            match (i, r.thesis) {
                (0, true) => format!("  {}", r.cells[0]),
                _ => r.cells.get(i).cloned().unwrap_or_default(),
            }
        };
        let width = |i: usize| {
            self.rows
                .iter()
                .map(|r| cell(r, i).chars().count())
                .chain([self.columns[i].short.chars().count()])
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = shown.iter().map(|&i| width(i)).collect();
        let line = |cells: Vec<String>| -> String {
            let parts: Vec<String> = cells
                .iter()
                .zip(&widths)
                .enumerate()
                .map(|(k, (c, &w))| {
                    let pad = w.saturating_sub(c.chars().count());
                    if k == 0 {
                        format!("{c}{}", " ".repeat(pad))
                    } else {
                        format!("{}{c}", " ".repeat(pad))
                    }
                })
                .collect();
            format!("{}\n", parts.join(" ").trim_end())
        };
        let mut s = line(
            shown
                .iter()
                .map(|&i| self.columns[i].short.to_string())
                .collect(),
        );
        for r in &self.rows {
            s.push_str(&line(shown.iter().map(|&i| cell(r, i)).collect()));
        }
        s
    }

    /// A Markdown table; thesis rows in italics.
    pub fn markdown(&self) -> String {
        let head: Vec<&str> = self.columns.iter().map(|c| c.header).collect();
        let rule: Vec<&str> = (0..self.columns.len())
            .map(|i| if i == 0 { "---" } else { "---:" })
            .collect();
        let mut s = format!("| {} |\n|{}|\n", head.join(" | "), rule.join("|"));
        for r in &self.rows {
            let cells: Vec<String> = r
                .cells
                .iter()
                .map(|c| {
                    let c = md_escape(c);
                    if r.thesis && !c.is_empty() {
                        format!("*{c}*")
                    } else {
                        c
                    }
                })
                .collect();
            s.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        s
    }

    /// An HTML `<table>`; every cell escaped, thesis rows with class `thesis`.
    pub fn html(&self) -> String {
        let mut s = String::from("<table><tr>");
        for c in &self.columns {
            s.push_str(&format!("<th>{}</th>", html_escape(c.header)));
        }
        s.push_str("</tr>\n");
        for r in &self.rows {
            s.push_str(if r.thesis {
                "<tr class=\"thesis\">"
            } else {
                "<tr>"
            });
            for c in &r.cells {
                s.push_str(&format!("<td>{}</td>", html_escape(c)));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</table>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Table {
        Table {
            columns: vec![
                col("name", "nm", false),
                col("value", "v", false),
                col("x", "x", true),
            ],
            rows: vec![
                TableRow {
                    cells: vec!["a<b>".into(), "1.0".into(), "w".into()],
                    thesis: false,
                },
                TableRow {
                    cells: vec!["thesis (T)".into(), "2".into(), String::new()],
                    thesis: true,
                },
            ],
        }
    }

    #[test]
    fn terminal_aligns_and_leaves_wide_columns_out() {
        let t = table().terminal();
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "nm             v");
        assert_eq!(lines[1], "a<b>         1.0");
        assert_eq!(lines[2], "  thesis (T)   2");
    }

    #[test]
    fn markdown_and_html_show_every_column_and_html_escapes() {
        let m = table().markdown();
        assert!(
            m.starts_with("| name | value | x |\n|---|---:|---:|\n"),
            "{m}"
        );
        assert!(m.contains("| *thesis (T)* | *2* |  |"), "{m}");
        let h = table().html();
        assert!(
            h.contains("<td>a&lt;b&gt;</td>") && !h.contains("a<b>"),
            "{h}"
        );
        assert!(
            h.contains("<tr class=\"thesis\"><td>thesis (T)</td>"),
            "{h}"
        );
    }

    #[test]
    fn p_values_read_as_numbers() {
        assert_eq!(pval(Some(1.0)), "1.0");
        assert_eq!(pval(Some(0.42)), "0.42");
        assert_eq!(pval(Some(0.0785)), "0.079");
        assert_eq!(pval(Some(4.1e-4)), "4.1e-4");
        assert_eq!(pval(None), "–");
    }
}
