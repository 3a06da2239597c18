//! A sweep's points ranked by ETC mean with their bootstrap intervals, and one marginal
//! plot per swept key (see `experiment::config::sweep`).

use super::Row;
use super::table::{Column, Table, TableRow};
use crate::experiment::Experiment;
use crate::experiment::config::sweep::{OWN_POINT, point_of};

const fn col(header: &'static str) -> Column {
    Column {
        header,
        short: header,
        wide: false,
    }
}

/// A sweep point's row, its coordinates, and whether it is the file's own point.
pub(crate) type Point<'a> = (&'a Row, Vec<(String, String)>, bool);

const SWEEP_COLUMNS: [Column; 7] = [
    col("rank"),
    col("point"),
    col("n"),
    col("fail"),
    col("ETC mean"),
    col("95 % CI"),
    col("note"),
];

/// The rows that are sweep points, best (lowest ETC mean) first, with their coordinates
/// and whether each is the file's own point; `None` with fewer than two points.
pub(crate) fn ranked<'a>(exp: &Experiment, rows: &'a [Row]) -> Option<Vec<Point<'a>>> {
    let mut pts: Vec<Point<'a>> = rows
        .iter()
        .filter_map(|r| {
            let v = exp.variants.iter().find(|v| v.name == r.variant)?;
            let own = v.description.as_deref() == Some(OWN_POINT);
            Some((r, point_of(&r.variant)?, own))
        })
        .collect();
    if pts.len() < 2 {
        return None;
    }
    pts.sort_by(|a, b| a.0.etc.mean.total_cmp(&b.0.etc.mean));
    Some(pts)
}

/// The ranking table of a sweep's points; `None` when the experiment is not a sweep.
pub fn sweep_table(exp: &Experiment, rows: &[Row]) -> Option<Table> {
    let pts = ranked(exp, rows)?;
    let rows = pts
        .iter()
        .enumerate()
        .map(|(i, (r, _, own))| TableRow {
            cells: vec![
                (i + 1).to_string(),
                r.variant.clone(),
                r.etc.n.to_string(),
                r.failures.to_string(),
                format!("{:.2}", r.etc.mean),
                format!("{:.1}–{:.1}", r.ci_mean.0, r.ci_mean.1),
                if *own {
                    "the file's own values".into()
                } else {
                    String::new()
                },
            ],
            thesis: false,
        })
        .collect();
    Some(Table {
        columns: SWEEP_COLUMNS.to_vec(),
        rows,
    })
}

/// The swept keys in the points' order, each with its values in first-seen order sorted
/// numerically where they are numbers.
pub(crate) fn keys_and_values(pts: &[Point<'_>]) -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for (_, coords, _) in pts {
        for (k, v) in coords {
            match out.iter_mut().find(|(key, _)| key == k) {
                Some((_, vs)) if !vs.contains(v) => vs.push(v.clone()),
                Some(_) => {}
                None => out.push((k.clone(), vec![v.clone()])),
            }
        }
    }
    for (_, vs) in &mut out {
        if vs.iter().all(|v| v.parse::<f64>().is_ok()) {
            vs.sort_by(|a, b| {
                let (x, y): (f64, f64) = (a.parse().unwrap_or(0.0), b.parse().unwrap_or(0.0));
                x.total_cmp(&y)
            });
        } else {
            vs.sort();
        }
    }
    out
}
