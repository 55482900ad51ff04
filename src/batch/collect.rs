//! `sweep collect`: replicate statistics of a study's tables, and the paper's figures from them.
//!
//! For each case, the same table from every finished replicate (the tables the stages name:
//! [`crate::stages::Stage::collected`]) is combined row by row. A text column identical in every
//! replicate and row (a quantity's name), and a numeric one of [`NUMERIC_KEYS`] (the section distance, a
//! size fraction's bounds, a tolerance) identical in every replicate, is a key and is copied; a text column that differs between replicates (a status) is never averaged: it keeps its name
//! and counts the replicates per value (`settled: 2; not settled before the bulk region: 1`); every other
//! column is a measured quantity q and becomes `q_mean` (arithmetic mean), `q_std` (sample standard
//! deviation, n − 1; empty for one replicate) and `q_n` (the replicates whose value is finite, which the
//! mean and deviation are over). An ITZ thickness that did not settle is empty, so `thickness_um_mean`
//! is over the settled replicates (`thickness_um_n` of them); `thickness_lower_bound_um_mean` counts the
//! others at `bulk_from_um` and is a lower bound of the mean over all replicates.
//! The first column must be a key. Rows are matched between replicates by the row-key columns ([`is_row_key`]) that
//! the table has (a distance and its bin, a size fraction, a quantity's name), not by their position:
//! packings that end in a box of their own (settle, where the bed height comes out of the run;
//! `volume_fraction = "jammed"`) give profiles on the same box-independent distance grid (the distance
//! from the wall) that stop at each replicate's own half-box, and so different numbers of rows. The
//! combined table holds every row some replicate has, in the replicates' order, and
//! `replicates_reaching` says how many replicates have that row (all of them up to the smallest half-box);
//! the means are over those, and the charts stop where a row lacks a replicate. Each replicate's normalised
//! values (`_norm`) are over its own bulk; a setting that follows the box (`bulk_from_um`) then differs
//! between replicates and is averaged like a quantity. Bins that do not line up at all (a pair correlation
//! whose range is half each replicate's box) stay separate rows, each with its own replicates, and
//! collect warns.
//!
//! Outputs in `<study out>/collect/`: one CSV per table with the columns `case`, the sweep keys,
//! `replicates`, the key columns, the text columns, then `q_mean`, `q_std`, `q_n` per quantity, then `replicates_reaching`; and `plots/`: each profile quantity
//! against distance, one chart per value of the other axes with one curve per value of an axis, shaded
//! ±1 standard deviation over replicates (the layout of the seed paper's Figs. 4–9); and the per-fraction
//! volume fractions of each case (its Fig. 3).
//!
//! Chart files in `plots/` (`.png` and `.svg`): `<table>_<quantity>_by_<axis>` then `_<other axis>_<value>`
//! for each held axis with two or more values (`profile_area_fraction_norm_by_cement_mix.water_cement_0.4`);
//! and per case `fractions` then `_<key>-<value>` for every key swept over two or more values, in the
//! study's order (`fractions_cement-PCA_mix.water_cement-0.4`, [`case_stem`]; `fractions` alone without
//! such axes), keys and values with every character but ASCII letters, digits, `.` and `-` replaced by
//! `_` (two cases that would then share a name get `_case<n>` on the second). Each chart's title names
//! what it shows and,
//! on its second line, the study, the case's cement, mix and other held values, and the replicates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::base::error::{Error, Result};
use crate::base::io::{cell, ensure_dir, write_atomic};
use crate::batch::study::{Study, display_value};
use crate::render::plot::{Chart, Series, line_chart};
use crate::stages::{PlotSpec, STAGES};

/// Tables combined over replicates: those the registered stages name ([`Stage::collected`]).
pub fn tables() -> impl Iterator<Item = &'static str> {
    STAGES.iter().flat_map(|s| s.collected().iter().copied())
}

/// The charts drawn from them ([`Stage::plots`]), each only when its table is there.
pub fn plots() -> impl Iterator<Item = &'static PlotSpec> {
    STAGES.iter().flat_map(|s| s.plots().iter())
}

const DISTANCE: &str = "distance to the interface (µm)";

/// A CSV read as text.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// Reads a CSV file as text.
pub fn read_table(path: &Path) -> Result<Table> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| Error::InputFile {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let header = reader
        .headers()
        .map_err(|e| Error::InputFile {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?
        .iter()
        .map(String::from)
        .collect();
    let mut rows = Vec::new();
    for r in reader.records() {
        let r = r.map_err(|e| Error::InputFile {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        rows.push(r.iter().map(String::from).collect());
    }
    Ok(Table { header, rows })
}

/// What `collect` does with a column of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// Identical text in every replicate and row of every case: copied.
    Key,
    /// A measured number: `q_mean`, `q_std` and `q_n` (the replicates with a value).
    Number,
    /// Text that differs between replicates (a status): never averaged; the column keeps its name and
    /// holds how many replicates gave each value, `settled: 2; not settled before the bulk region: 1`.
    Text,
}

/// The numeric columns of the collected tables that locate a row rather than measure it (a distance, a
/// bin, a size fraction's bounds, a setting): keys when every replicate has the same values. Every other
/// numeric column is a measured quantity, averaged even where the replicates agree (one replicate, or a
/// 0/1 flag that is the same in all).
pub const NUMERIC_KEYS: [&str; 20] = [
    "time_h",
    "distance_um",
    "distance_min_um",
    "distance_max_um",
    "d_from_um",
    "d_to_um",
    "fraction_min_um",
    "fraction_max_um",
    "gap_min_um",
    "gap_max_um",
    "slab_from_um",
    "slab_to_um",
    "shell_from_um",
    "shell_to_um",
    "layer_from_um",
    "layer_to_um",
    "tolerance",
    "smoothing_um",
    "bulk_from_um",
    "size",
];

/// The settings among [`NUMERIC_KEYS`]: the same in every row of a replicate, so they say nothing of which
/// row a row is (and `bulk_from_um` follows each replicate's box).
const SETTING_KEYS: [&str; 3] = ["tolerance", "smoothing_um", "bulk_from_um"];

/// Whether the column `name` says which row a row is ([`align`]): a text key (`group`, `kind`,
/// `quantity`) or a numeric key that is not a setting. Rows of different replicates with the same values
/// in those columns a table has (and in its first column) are the same row.
fn is_row_key(name: &str) -> bool {
    ["group", "kind", "quantity"].contains(&name)
        || (NUMERIC_KEYS.contains(&name) && !SETTING_KEYS.contains(&name))
}

/// How each column of one case's replicates is combined (see [`ColumnKind`]). None when the replicates
/// differ in shape.
pub fn column_kinds(replicates: &[Table]) -> Option<Vec<ColumnKind>> {
    let first = replicates.first()?;
    if replicates
        .iter()
        .any(|t| t.header != first.header || t.rows.len() != first.rows.len())
    {
        return None;
    }
    let present = vec![vec![true; first.rows.len()]; replicates.len()];
    column_kinds_of(replicates, &present)
}

/// Replicates laid on one set of rows: every row some replicate has, and which replicates have it.
#[derive(Debug, Clone, PartialEq)]
pub struct Aligned {
    /// The replicates, each with every row (a row it lacks holds its row keys and empty cells).
    pub tables: Vec<Table>,
    /// `present[t][r]`: replicate t has row r.
    pub present: Vec<Vec<bool>>,
}

/// The replicates of one table matched row by row on their row-key columns ([`is_row_key`]) and the first column: the
/// rows of the first replicate in its order, each row another replicate adds placed after the row that
/// precedes it there (so a profile that reaches farther adds its rows at the end). None when the headers
/// differ or a replicate holds one row twice.
pub fn align(replicates: &[Table]) -> Option<Aligned> {
    let first = replicates.first()?;
    if replicates.iter().any(|t| t.header != first.header) {
        return None;
    }
    let keys: Vec<usize> = (0..first.header.len())
        .filter(|&c| c == 0 || is_row_key(&first.header[c]))
        .collect();
    let key = |row: &[String]| -> Vec<String> { keys.iter().map(|&c| row[c].clone()).collect() };
    let mut order: Vec<Vec<String>> = Vec::new();
    for t in replicates {
        let mut seen: Vec<Vec<String>> = Vec::with_capacity(t.rows.len());
        let mut at = 0;
        for row in &t.rows {
            let k = key(row);
            if seen.contains(&k) {
                return None;
            }
            match order.iter().position(|o| *o == k) {
                Some(i) => at = i + 1,
                None => {
                    order.insert(at, k.clone());
                    at += 1;
                }
            }
            seen.push(k);
        }
    }
    let mut tables = Vec::with_capacity(replicates.len());
    let mut present = Vec::with_capacity(replicates.len());
    for t in replicates {
        let mut rows = Vec::with_capacity(order.len());
        let mut has = Vec::with_capacity(order.len());
        for k in &order {
            match t.rows.iter().find(|r| key(r) == *k) {
                Some(r) => {
                    rows.push(r.clone());
                    has.push(true);
                }
                None => {
                    let mut r = vec![String::new(); first.header.len()];
                    for (&c, v) in keys.iter().zip(k) {
                        r[c] = v.clone();
                    }
                    rows.push(r);
                    has.push(false);
                }
            }
        }
        tables.push(Table {
            header: t.header.clone(),
            rows,
        });
        present.push(has);
    }
    Some(Aligned { tables, present })
}

/// [`column_kinds`] of aligned replicates, over the rows each has.
pub fn column_kinds_of(replicates: &[Table], present: &[Vec<bool>]) -> Option<Vec<ColumnKind>> {
    let first = replicates.first()?;
    if replicates
        .iter()
        .any(|t| t.header != first.header || t.rows.len() != first.rows.len())
        || present.len() != replicates.len()
    {
        return None;
    }
    // Each row's value in the first replicate that has the row.
    let reference = |r: usize| -> Option<&Vec<String>> {
        (0..replicates.len())
            .find(|&t| present[t][r])
            .map(|t| &replicates[t].rows[r])
    };
    Some(
        (0..first.header.len())
            .map(|c| {
                let cells = || {
                    replicates.iter().zip(present).flat_map(|(t, p)| {
                        t.rows
                            .iter()
                            .zip(p)
                            .filter(|(_, has)| **has)
                            .map(move |(r, _)| &r[c])
                    })
                };
                let same = replicates.iter().zip(present).all(|(t, p)| {
                    t.rows
                        .iter()
                        .enumerate()
                        .all(|(r, row)| !p[r] || reference(r).is_none_or(|b| row[c] == b[c]))
                });
                let numeric = cells().all(|v| v.is_empty() || v.parse::<f64>().is_ok());
                match (same, numeric) {
                    (true, false) => ColumnKind::Key,
                    (true, true) if NUMERIC_KEYS.contains(&first.header[c].as_str()) => {
                        ColumnKind::Key
                    }
                    (_, true) => ColumnKind::Number,
                    (false, false) => ColumnKind::Text,
                }
            })
            .collect(),
    )
}

/// The kinds of two cases merged, so that all cases of a table share their columns: a key only where both
/// have a key, text where either has text. None when they have different column counts.
pub fn merge_kinds(a: &[ColumnKind], b: &[ColumnKind]) -> Option<Vec<ColumnKind>> {
    use ColumnKind::*;
    (a.len() == b.len()).then(|| {
        a.iter()
            .zip(b)
            .map(|(x, y)| match (x, y) {
                (Key, Key) => Key,
                (Text, _) | (_, Text) => Text,
                _ => Number,
            })
            .collect()
    })
}

/// Combines replicates of one table column by column as `kinds` says. None when the replicates differ in
/// shape or the first column is not a key.
pub fn combine(replicates: &[Table], kinds: &[ColumnKind]) -> Option<Table> {
    let first = replicates.first()?;
    column_kinds(replicates)?;
    let present = vec![vec![true; first.rows.len()]; replicates.len()];
    combine_aligned(
        &Aligned {
            tables: replicates.to_vec(),
            present,
        },
        kinds,
    )
}

/// [`combine`] of aligned replicates ([`align`]): each row over the replicates that have it, counted in
/// `replicates_reaching`.
pub fn combine_aligned(aligned: &Aligned, kinds: &[ColumnKind]) -> Option<Table> {
    let (replicates, present) = (&aligned.tables, &aligned.present);
    let first = replicates.first()?;
    if column_kinds_of(replicates, present).is_none() || kinds.len() != first.header.len() {
        return None;
    }
    let ncol = first.header.len();
    if ncol == 0 || kinds[0] != ColumnKind::Key {
        return None;
    }
    let of = |k: ColumnKind| (0..ncol).filter(move |&c| kinds[c] == k);
    let mut header: Vec<String> = vec!["replicates".into()];
    header.extend(of(ColumnKind::Key).map(|c| first.header[c].clone()));
    header.extend(of(ColumnKind::Text).map(|c| first.header[c].clone()));
    for c in of(ColumnKind::Number) {
        let h = &first.header[c];
        header.extend([format!("{h}_mean"), format!("{h}_std"), format!("{h}_n")]);
    }
    // Last, so that the columns of tables written before it keep their places.
    header.push("replicates_reaching".into());
    let rows = (0..first.rows.len())
        .map(|r| {
            let has: Vec<&Table> = replicates
                .iter()
                .zip(present)
                .filter(|(_, p)| p[r])
                .map(|(t, _)| t)
                .collect();
            let mut row = vec![replicates.len().to_string()];
            let reference = has.first().copied().unwrap_or(first);
            row.extend(of(ColumnKind::Key).map(|c| reference.rows[r][c].clone()));
            for c in of(ColumnKind::Text) {
                let mut counts: Vec<(&str, usize)> = Vec::new();
                for t in &has {
                    let v = t.rows[r][c].as_str();
                    match counts.iter_mut().find(|(w, _)| *w == v) {
                        Some((_, n)) => *n += 1,
                        None => counts.push((v, 1)),
                    }
                }
                let parts: Vec<String> = counts.iter().map(|(v, n)| format!("{v}: {n}")).collect();
                row.push(parts.join("; "));
            }
            for c in of(ColumnKind::Number) {
                let values: Vec<f64> = has
                    .iter()
                    .filter_map(|t| t.rows[r][c].parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .collect();
                let (mean, std) = mean_std(&values);
                row.push(cell(mean));
                row.push(cell(std));
                row.push(values.len().to_string());
            }
            row.push(has.len().to_string());
            row
        })
        .collect();
    Some(Table { header, rows })
}

/// Mean and sample standard deviation (None when undefined).
pub fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = values.len();
    if n == 0 {
        return (None, None);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let std = (n > 1)
        .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
    (Some(mean), std)
}

/// What `collect` wrote.
#[derive(Debug, Default)]
pub struct Collected {
    pub tables: Vec<PathBuf>,
    pub plots: Vec<PathBuf>,
    /// Tasks without `done.json`.
    pub missing: Vec<usize>,
}

/// Aggregates the finished tasks of a study into `<out>/collect/`.
pub fn collect(study: &Study) -> Result<Collected> {
    let dir = study.out.join("collect");
    let plot_dir = dir.join("plots");
    let mut result = Collected::default();
    let tasks = study.tasks();
    result.missing = tasks
        .iter()
        .filter(|t| !study.is_done(t.index))
        .map(|t| t.index)
        .collect();
    if result.missing.len() == tasks.len() {
        return Err(Error::Run {
            stage: "collect",
            message: format!(
                "no task of {} has finished: run `spacepack sweep run {} --all` first",
                study.name,
                study.path.display()
            ),
        });
    }
    // A column is a key only if it is one in every case, so that all cases of a table share their columns.
    let mut read: BTreeMap<&str, Vec<(usize, Vec<Table>)>> = BTreeMap::new();
    for case in 0..study.cases() {
        let done: Vec<PathBuf> = tasks
            .iter()
            .filter(|t| t.case == case && study.is_done(t.index))
            .map(|t| study.task_dir(t.index))
            .collect();
        for name in tables() {
            let files: Vec<PathBuf> = done
                .iter()
                .map(|d| d.join(name))
                .filter(|p| p.exists())
                .collect();
            if !files.is_empty() {
                let tables = files
                    .iter()
                    .map(|f| read_table(f))
                    .collect::<Result<Vec<_>>>()?;
                read.entry(name).or_default().push((case, tables));
            }
        }
    }
    // The replicates of each case matched row by row.
    let mut aligned: BTreeMap<&str, Vec<(usize, Option<Aligned>)>> = BTreeMap::new();
    for (name, cases) in &read {
        for (case, tables) in cases {
            let a = align(tables);
            if let Some(a) = &a {
                let rows = a.present.first().map_or(0, |p| p.len());
                let complete = (0..rows)
                    .filter(|&r| a.present.iter().all(|p| p[r]))
                    .count();
                if complete < rows {
                    let advice = if *name == "pair_correlation.csv" {
                        " (the g(r) bins span half each replicate's box: a fixed configuration.r_max_um \
                         lines them up)"
                    } else {
                        ""
                    };
                    tracing::warn!(
                        "case {case} ({}): the replicates' {name} end in boxes of their own: {complete} of \
                         {rows} rows hold every replicate, the others fewer (replicates_reaching){advice}",
                        study.case_label(*case)
                    );
                }
            }
            aligned.entry(name).or_default().push((*case, a));
        }
    }
    // case -> table name -> combined table
    let mut combined: BTreeMap<usize, BTreeMap<&str, Table>> = BTreeMap::new();
    for (name, cases) in &aligned {
        let mut keys: Option<Vec<ColumnKind>> = None;
        for (case, a) in cases {
            let merged = a
                .as_ref()
                .and_then(|a| column_kinds_of(&a.tables, &a.present))
                .and_then(|k| match &keys {
                    None => Some(k),
                    Some(all) => merge_kinds(all, &k),
                });
            match merged {
                Some(k) => keys = Some(k),
                None => tracing::warn!(
                    "case {case} ({}): the replicates' {name} differ in their columns or repeat a row; skipped",
                    study.case_label(*case)
                ),
            }
        }
        let Some(keys) = keys else { continue };
        for (case, a) in cases {
            match a.as_ref().and_then(|a| combine_aligned(a, &keys)) {
                Some(t) => {
                    combined.entry(*case).or_default().insert(name, t);
                }
                None => tracing::warn!(
                    "case {case} ({}): the replicates' {name} differ in shape or in their first column; skipped",
                    study.case_label(*case)
                ),
            }
        }
    }
    if combined.is_empty() {
        let owners: Vec<String> = STAGES
            .iter()
            .filter(|s| !s.collected().is_empty())
            .map(|s| format!("[{}] ({})", s.name(), s.collected().join(", ")))
            .collect();
        return Err(Error::InputFile {
            file: study.path.clone(),
            message: if read.is_empty() {
                format!(
                    "nothing to aggregate: the finished tasks hold none of the tables collect combines, \
                     which the stages {} write; add one of those tables to the study's base scene",
                    owners.join(" and ")
                )
            } else {
                "nothing to aggregate: in every case the replicates' tables differ in shape (see the \
                 warnings above)"
                    .into()
            },
        });
    }
    ensure_dir(&plot_dir)?;
    for name in tables() {
        let parts: Vec<(usize, &Table)> = combined
            .iter()
            .filter_map(|(case, m)| m.get(name).map(|t| (*case, t)))
            .collect();
        if parts.is_empty() {
            continue;
        }
        let path = dir.join(name);
        write_long(&path, study, &parts)?;
        result.tables.push(path);
    }
    result.plots = plot_profiles(study, &combined, &plot_dir)?;
    // A collect owns its folder: tables and charts of an earlier collect that this one did not write
    // (a case or a stage the study no longer has) are removed.
    let written: Vec<&PathBuf> = result.tables.iter().chain(&result.plots).collect();
    for folder in [&dir, &plot_dir] {
        for entry in std::fs::read_dir(folder).map_err(|e| Error::io(folder, e))? {
            let path = entry.map_err(|e| Error::io(folder, e))?.path();
            // Each chart's SVG lies beside its PNG.
            let png = path.with_extension("png");
            if path.is_file() && !written.contains(&&path) && !written.contains(&&png) {
                std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            }
        }
    }
    Ok(result)
}

/// Writes the cases' combined tables one under the other, with the case and its sweep values in front
/// (they share their columns: see [`collect`]).
fn write_long(path: &Path, study: &Study, parts: &[(usize, &Table)]) -> Result<()> {
    let header = &parts[0].1.header;
    write_atomic(path, |w| {
        let mut head = vec!["case".to_string()];
        head.extend(study.axes.iter().map(|(k, _)| k.clone()));
        head.extend(header.iter().cloned());
        let mut csv = csv::Writer::from_writer(&mut *w);
        csv.write_record(&head)?;
        for (case, table) in parts {
            if &table.header != header {
                tracing::warn!(
                    "case {case}: its {} has other columns than case {}'s; left out",
                    path.display(),
                    parts[0].0
                );
                continue;
            }
            let prefix: Vec<String> = std::iter::once(case.to_string())
                .chain(study.case_values(*case).into_iter().map(display_value))
                .collect();
            for row in &table.rows {
                csv.write_record(prefix.iter().chain(row))?;
            }
        }
        csv.flush()
    })
}

fn column(table: &Table, name: &str) -> Option<usize> {
    table.header.iter().position(|h| h == name)
}

/// (x, mean, std) of quantity `q` against column `x`, over the rows where `filter` holds.
fn points(
    table: &Table,
    x: &str,
    q: &str,
    filter: Option<(&str, &str)>,
) -> Option<Vec<(f64, f64, f64)>> {
    let xc = column(table, x)?;
    let m = column(table, &format!("{q}_mean"))?;
    let s = column(table, &format!("{q}_std"));
    let f = match filter {
        Some((c, v)) => Some((column(table, c)?, v)),
        None => None,
    };
    // Only the rows every replicate reaches (up to the smallest half-box of packings in boxes of their own).
    let all = column(table, "replicates").zip(column(table, "replicates_reaching"));
    Some(
        table
            .rows
            .iter()
            .filter(|r| f.is_none_or(|(c, v)| r[c] == v))
            .filter(|r| all.is_none_or(|(n, k)| r[n] == r[k]))
            .filter_map(|r| {
                let xv = r[xc].parse::<f64>().ok()?;
                let mv = r[m].parse::<f64>().ok()?;
                let sv = s.and_then(|s| r[s].parse::<f64>().ok()).unwrap_or(0.0);
                Some((xv, mv, sv))
            })
            .collect(),
    )
}

/// A curve of means with its ±1 standard deviation band; a quantity whose means are all ≥ 0 (a fraction,
/// a density, a length) gets a band that stops at 0 rather than one that promises negative values.
fn series(label: String, points: &[(f64, f64, f64)]) -> Series {
    let floor = if points.iter().all(|p| p.1 >= 0.0) {
        0.0
    } else {
        f64::NEG_INFINITY
    };
    Series {
        label,
        points: points.iter().map(|p| (p.0, p.1)).collect(),
        band: points
            .iter()
            .map(|p| (p.0, (p.1 - p.2).max(floor), p.1 + p.2))
            .collect(),
        dashed: false,
        colour: None,
    }
}

/// A y range that keeps a few extreme points (λ right at a wall, hundreds of µm) from flattening the
/// rest: when the largest mean exceeds 8 × the median, the axis stops at 4 × the median (the chart marks
/// what it cuts). None: fit the data.
fn outlier_cap(series: &[Series]) -> Option<(f64, f64)> {
    let mut ys: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|y| y.is_finite())
        .collect();
    ys.sort_by(f64::total_cmp);
    let median = *ys.get(ys.len() / 2)?;
    let (lo, hi) = (*ys.first()?, *ys.last()?);
    (median > 0.0 && hi > 8.0 * median).then_some((lo.min(0.0), 4.0 * median))
}

fn file_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn plot_profiles(
    study: &Study,
    combined: &BTreeMap<usize, BTreeMap<&str, Table>>,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    // The ITZ tolerance of the base scene's [sections], drawn as 1 ± it on the normalised profiles (unless
    // the study sweeps it, when no one band is the cases').
    let swept = study
        .axes
        .iter()
        .any(|(k, _)| k == "sections.itz_tolerance");
    let tolerance = crate::stages::load_scene(Some(&study.base), &[])
        .ok()
        .and_then(|l| l.table("sections")?.get("itz_tolerance")?.as_float())
        .filter(|_| !swept);
    let table = |case: usize, name: &str| combined.get(&case).and_then(|m| m.get(name));
    // Figs. 4–9: for each axis, curves over its values with the other axes held.
    // Axes with two or more values get their own charts; with none such, the first axis (or, with no
    // axes at all, the one case) is drawn alone.
    let all_single = study.axes.iter().all(|(_, v)| v.len() < 2);
    let no_axis = [("replicates".to_string(), vec![toml::Value::from("all")])];
    let axes: &[(String, Vec<toml::Value>)] = if study.axes.is_empty() {
        &no_axis
    } else {
        &study.axes
    };
    for spec in plots() {
        let q = spec.quantity;
        for (k, (key, values)) in axes.iter().enumerate() {
            if values.len() < 2 && !(all_single && k == 0) {
                continue;
            }
            let mut groups: BTreeMap<Vec<String>, Vec<usize>> = BTreeMap::new();
            for case in 0..study.cases() {
                let others: Vec<String> = study
                    .case_values(case)
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != k && study.axes[*j].1.len() > 1)
                    .map(|(j, v)| format!("{}={}", study.axes[j].0, display_value(v)))
                    .collect();
                groups.entry(others).or_default().push(case);
            }
            for (others, mut cases) in groups {
                // Numeric values in increasing order, whatever order the study lists them in.
                let number = |c: usize| {
                    let v = study.case_values(c).get(k).copied()?;
                    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
                };
                cases.sort_by(|&a, &b| match (number(a), number(b)) {
                    (Some(x), Some(y)) => x.total_cmp(&y),
                    _ => std::cmp::Ordering::Equal,
                });
                // A case keeps its colour in every chart, also where other cases have no curve (P2,
                // which spheres lack).
                let series: Vec<Series> = cases
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &c)| {
                        let pts = points(table(c, spec.table)?, spec.x, q, spec.filter)?;
                        let value = study
                            .case_values(c)
                            .get(k)
                            .map_or("all".into(), |v| display_value(v));
                        Some(Series {
                            colour: Some(i),
                            ..series(format!("{key} = {value}"), &pts)
                        })
                    })
                    .collect();
                if series.is_empty() {
                    continue;
                }
                let held = cases.iter().filter_map(|&c| table(c, spec.table));
                let run = run_line(study, cases[0], Some(k), held)?;
                let family = spec
                    .filter
                    .map_or(q.to_string(), |(_, v)| format!("{q}_{v}"));
                let family = format!("{}_{family}", spec.table.trim_end_matches(".csv"));
                let stem = format!(
                    "{family}_by_{}{}",
                    file_safe(key),
                    others
                        .iter()
                        .map(|o| format!("_{}", file_safe(o)))
                        .collect::<String>()
                );
                let png = dir.join(format!("{stem}.png"));
                let chart = Chart {
                    title: if study.axes.is_empty() {
                        format!("{} (mean ± 1 sd)", sentence(spec.y_label))
                    } else {
                        format!("{}, one curve per {key}", sentence(spec.y_label))
                    },
                    run,
                    x_label: spec.x_label.to_string(),
                    y_label: spec.y_label.to_string(),
                    y_range: if spec.cut_outliers {
                        outlier_cap(&series)
                    } else {
                        None
                    },
                    series,
                    reference_y: q
                        .ends_with("_norm")
                        .then(|| (1.0, "1: the bulk".to_string())),
                    reference_band: tolerance
                        .filter(|_| q.ends_with("_norm"))
                        .map(|t| (1.0 - t, 1.0 + t, format!("1 ± {t} (itz_tolerance)"))),
                    x_log10_unit: None,
                    x_marks: Vec::new(),
                };
                line_chart(&chart, &png, Some(&dir.join(format!("{stem}.svg"))))?;
                written.push(png);
            }
        }
    }
    // Fig. 3: each size fraction's volume fraction against distance, per case.
    let mut stems = std::collections::BTreeSet::new();
    for case in 0..study.cases() {
        let Some(t) = combined
            .get(&case)
            .and_then(|m| m.get("profile_fractions.csv"))
        else {
            continue;
        };
        let (Some(lo), Some(hi)) = (column(t, "d_from_um"), column(t, "d_to_um")) else {
            continue;
        };
        let mut by_fraction: BTreeMap<(String, String), Table> = BTreeMap::new();
        for row in &t.rows {
            by_fraction
                .entry((row[lo].clone(), row[hi].clone()))
                .or_insert_with(|| Table {
                    header: t.header.clone(),
                    rows: Vec::new(),
                })
                .rows
                .push(row.clone());
        }
        let mut entries: Vec<_> = by_fraction.into_iter().collect();
        entries.sort_by(|a, b| {
            let v = |s: &String| s.parse::<f64>().unwrap_or(f64::INFINITY);
            v(&a.0.0).total_cmp(&v(&b.0.0))
        });
        let series: Vec<Series> = entries
            .iter()
            .filter_map(|((a, b), table)| {
                let pts = points(table, "distance_um", "area_fraction", None)?;
                Some(series(format!("{a}–{b} µm"), &pts))
            })
            .collect();
        if series.is_empty() {
            continue;
        }
        let mut stem = case_stem("fractions", study, case);
        if !stems.insert(stem.clone()) {
            // Two cases whose values differ only in characters a file name cannot hold.
            stem = format!("{stem}_case{case}");
            stems.insert(stem.clone());
        }
        let png = dir.join(format!("{stem}.png"));
        let chart = Chart {
            title: "Volume fraction of each size fraction alone (mean ± 1 sd)".into(),
            run: run_line(study, case, None, std::iter::once(t))?,
            x_label: DISTANCE.into(),
            y_label: "volume fraction of the size fraction".into(),
            series,
            reference_y: None,
            reference_band: None,
            y_range: None,
            x_log10_unit: None,
            x_marks: Vec::new(),
        };
        line_chart(&chart, &png, Some(&dir.join(format!("{stem}.svg"))))?;
        written.push(png);
    }
    Ok(written)
}

/// The file stem of a case's chart: `prefix`, then `_<key>-<value>` for each key the study sweeps over
/// two or more values, in the study's order, both made file-safe ([`file_safe`]):
/// `fractions_cement-PCA_mix.water_cement-0.4`; `prefix` alone for a study without such axes.
pub fn case_stem(prefix: &str, study: &Study, case: usize) -> String {
    study
        .axes
        .iter()
        .zip(study.case_values(case))
        .filter(|((_, values), _)| values.len() > 1)
        .fold(prefix.to_string(), |stem, ((key, _), value)| {
            format!(
                "{stem}_{}-{}",
                file_safe(key),
                file_safe(&display_value(value))
            )
        })
}

/// The run line of a collected chart: the study's name; the cement, the mix and the grain of the case's
/// scene ([`crate::scene::LoadedScene::identity`]) and the other swept keys' values, except the axis
/// `vary` that the chart's curves run over; then how many replicates its tables combine (`tables`' column
/// `replicates`): "itz-study-small — PCA, w/c 0.40, 3 replicates".
fn run_line<'t>(
    study: &Study,
    case: usize,
    vary: Option<usize>,
    tables: impl Iterator<Item = &'t Table>,
) -> Result<String> {
    // A part shows a scene key; an axis covers it when the axis is that key, inside it, or above it.
    let covers = |axis: &str, key: &str| {
        axis == key || axis.starts_with(&format!("{key}.")) || key.starts_with(&format!("{axis}."))
    };
    let varied = vary.and_then(|k| study.axes.get(k)).map(|a| a.0.as_str());
    let identity = study.scene(case, study.seed)?.identity();
    let mut parts: Vec<String> = identity
        .iter()
        .filter(|(key, _)| !varied.is_some_and(|a| covers(a, key)))
        .map(|p| p.1.clone())
        .collect();
    for (j, ((key, values), value)) in study.axes.iter().zip(study.case_values(case)).enumerate() {
        if Some(j) != vary
            && values.len() > 1
            && !identity.iter().any(|(shown, _)| covers(key, shown))
        {
            parts.push(format!("{key} = {}", display_value(value)));
        }
    }
    let counts: Vec<usize> = tables
        .filter_map(|t| {
            let c = column(t, "replicates")?;
            t.rows.first()?.get(c)?.parse().ok()
        })
        .collect();
    if let (Some(lo), Some(hi)) = (counts.iter().min(), counts.iter().max()) {
        let n = if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo}–{hi}")
        };
        parts.push(format!("{n} replicate{}", if *hi == 1 { "" } else { "s" }));
    }
    Ok(crate::scene::caption(&study.name, &parts))
}

/// A label as a title: its first letter upper-case ("volume fraction V_V" → "Volume fraction V_V"), unless
/// it is a symbol's: λ⁻³ stays λ⁻³ (Λ is another quantity), and so does any letter outside ASCII.
fn sentence(label: &str) -> String {
    let mut chars = label.chars();
    chars.next().map_or(String::new(), |c| {
        if c.is_ascii() {
            c.to_uppercase().chain(chars).collect()
        } else {
            label.to_string()
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_keeps_a_symbol_as_it_is() {
        assert_eq!(sentence("volume fraction V_V"), "Volume fraction V_V");
        assert_eq!(sentence("λ⁻³ / bulk λ⁻³"), "λ⁻³ / bulk λ⁻³");
        assert_eq!(sentence(""), "");
    }

    fn table(rows: &[[&str; 3]]) -> Table {
        Table {
            header: vec!["distance_um".into(), "tolerance".into(), "phi".into()],
            rows: rows
                .iter()
                .map(|r| r.iter().map(|s| s.to_string()).collect())
                .collect(),
        }
    }

    #[test]
    fn keys_are_copied_and_quantities_get_mean_and_sample_std() {
        let a = table(&[["0.5", "0.05", "0.2"], ["1.5", "0.05", "0.4"]]);
        let b = table(&[["0.5", "0.05", "0.4"], ["1.5", "0.05", ""]]);
        let c = combine(&[a.clone(), b.clone()], &column_kinds(&[a, b]).unwrap()).unwrap();
        assert_eq!(
            c.header,
            vec![
                "replicates",
                "distance_um",
                "tolerance",
                "phi_mean",
                "phi_std",
                "phi_n",
                "replicates_reaching"
            ]
        );
        assert_eq!(c.rows[0][..3], ["2", "0.5", "0.05"]);
        let mean: f64 = c.rows[0][3].parse().unwrap();
        let std: f64 = c.rows[0][4].parse().unwrap();
        assert!((mean - 0.3).abs() < 1e-12);
        assert!((std - 0.02f64.sqrt()).abs() < 1e-12); // sample std of {0.2, 0.4}
        assert_eq!(c.rows[0][5], "2");
        assert_eq!(c.rows[0][6], "2"); // replicates_reaching
        // An empty cell is left out: one value, no standard deviation, and the count says so.
        assert_eq!(c.rows[1][3], "0.4");
        assert_eq!(c.rows[1][4], "");
        assert_eq!(c.rows[1][5], "1");
        // One replicate, or replicates that agree: a measured number is still a quantity, not a key.
        let a = table(&[["0.5", "0.05", "0.2"], ["1.5", "0.05", "0.4"]]);
        let kinds = column_kinds(std::slice::from_ref(&a)).unwrap();
        let one = combine(std::slice::from_ref(&a), &kinds).unwrap();
        assert!(
            one.header.contains(&"phi_mean".to_string()),
            "{:?}",
            one.header
        );
    }

    #[test]
    fn text_columns_are_counted_and_censored_thicknesses_are_kept() {
        let itz = |thickness: &str, status: &str, bound: &str| Table {
            header: [
                "quantity",
                "thickness_um",
                "status",
                "bulk_from_um",
                "thickness_lower_bound_um",
            ]
            .map(String::from)
            .to_vec(),
            rows: vec![
                ["area_fraction", thickness, status, "20", bound]
                    .map(String::from)
                    .to_vec(),
            ],
        };
        let reps = [
            itz("10", "settled", "10"),
            itz("", "not settled before the bulk region", "20"),
            itz("12", "settled", "12"),
        ];
        let kinds = column_kinds(&reps).unwrap();
        use ColumnKind::*;
        assert_eq!(kinds, [Key, Number, Text, Key, Number]);
        let c = combine(&reps, &kinds).unwrap();
        let at = |h: &str| &c.rows[0][c.header.iter().position(|x| x == h).unwrap()];
        assert_eq!(at("replicates"), "3");
        assert_eq!(
            at("status"),
            "settled: 2; not settled before the bulk region: 1"
        );
        assert!(!c.header.iter().any(|h| h.starts_with("status_")));
        // Two of three settled; the lower bound counts the censored one at bulk_from_um.
        assert_eq!(
            (at("thickness_um_mean"), at("thickness_um_n")),
            (&"11".to_string(), &"2".to_string())
        );
        assert_eq!(at("thickness_lower_bound_um_mean"), "14");
        assert_eq!(at("thickness_lower_bound_um_n"), "3");
        // A case where every replicate settled has a key status; merged with this one it is text.
        assert_eq!(
            merge_kinds(&[Key, Key], &[Key, Text]),
            Some(vec![Key, Text])
        );
    }

    #[test]
    fn replicates_that_disagree_on_the_row_key_are_not_combined() {
        let a = table(&[["0.5", "0.05", "0.2"]]);
        let b = table(&[["0.6", "0.05", "0.2"]]);
        let keys = column_kinds(&[a.clone(), b.clone()]).unwrap();
        assert_eq!(keys[0], ColumnKind::Number);
        assert!(combine(&[a, b], &keys).is_none());
    }

    fn study(dir: &Path, axes: Vec<(&str, Vec<toml::Value>)>) -> Study {
        let base = dir.join("base.toml");
        std::fs::write(
            &base,
            "name = \"b\"\nseed = 1\ncement = \"PCA\"\n[mix]\nparticles = 10\nwater_cement = 0.4\n\
             [pack]\nmethod = \"rsa\"\n[sections]\n",
        )
        .unwrap();
        Study {
            name: "small".into(),
            seed: 1,
            path: dir.join("study.toml"),
            base,
            replicates: 3,
            axes: axes.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
            out: dir.join("out"),
        }
    }

    #[test]
    fn a_case_chart_is_named_by_its_values_in_a_safe_form() {
        let dir = tempfile::tempdir().unwrap();
        let s = study(
            dir.path(),
            vec![
                ("cement", vec!["PCA".into(), "PCC".into()]),
                ("mix.water_cement", vec![0.4.into(), 0.6.into()]),
                ("pack.method", vec!["rsa".into(), "a b/c".into()]),
                ("mix.particles", vec![400.into()]),
            ],
        );
        // Cases run through the last axis fastest.
        assert_eq!(
            case_stem("fractions", &s, 0),
            "fractions_cement-PCA_mix.water_cement-0.4_pack.method-rsa"
        );
        let last = case_stem("fractions", &s, 7);
        assert_eq!(
            last,
            "fractions_cement-PCC_mix.water_cement-0.6_pack.method-a_b_c"
        );
        let names: Vec<String> = (0..s.cases())
            .map(|c| case_stem("fractions", &s, c))
            .collect();
        for n in &names {
            assert!(
                n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)),
                "{n}"
            );
        }
        // Every case its own name (a set, so that duplicates anywhere count, not only neighbours).
        let unique: std::collections::BTreeSet<&String> = names.iter().collect();
        assert_eq!(unique.len(), names.len());
        assert_eq!(
            case_stem("fractions", &study(dir.path(), vec![]), 0),
            "fractions"
        );
    }

    #[test]
    fn a_collected_title_names_the_case_and_its_replicates() {
        let dir = tempfile::tempdir().unwrap();
        let s = study(
            dir.path(),
            vec![
                ("cement", vec!["PCA".into(), "PCC".into()]),
                ("mix.water_cement", vec![0.4.into(), 0.6.into()]),
                ("sections.itz_tolerance", vec![0.05.into(), 0.1.into()]),
            ],
        );
        let reps = |n: &str| Table {
            header: vec!["replicates".into(), "distance_um".into()],
            rows: vec![vec![n.into(), "0.5".into()]],
        };
        let (three, two) = (reps("3"), reps("2"));
        // Case 5: PCC, w/c 0.4, tolerance 0.1.
        assert_eq!(
            run_line(&s, 5, None, [&three].into_iter()).unwrap(),
            "small — PCC, w/c 0.40, sections.itz_tolerance = 0.1, 3 replicates"
        );
        // Curves over w/c: the title holds the rest; the replicates as the tables count them.
        assert_eq!(
            run_line(&s, 5, Some(1), [&three, &two].into_iter()).unwrap(),
            "small — PCC, sections.itz_tolerance = 0.1, 2–3 replicates"
        );
        assert_eq!(
            run_line(&s, 5, Some(0), [&reps("1")].into_iter()).unwrap(),
            "small — w/c 0.40, sections.itz_tolerance = 0.1, 1 replicate"
        );
    }

    #[test]
    fn profiles_of_boxes_of_their_own_are_combined_on_the_distance_up_to_where_each_reaches() {
        // Three jammed replicates with half-boxes of 2, 3 and 2.2 µm: profiles on the same grid of bins
        // of 1 µm from the wall, the last one cut at each half-box (its centre and upper edge differ),
        // the bulk from a quarter box.
        let t = |rows: &[[&str; 5]]| Table {
            header: [
                "distance_um",
                "distance_min_um",
                "distance_max_um",
                "phi",
                "bulk_from_um",
            ]
            .map(String::from)
            .to_vec(),
            rows: rows
                .iter()
                .map(|r| r.iter().map(|s| s.to_string()).collect())
                .collect(),
        };
        let reps = [
            t(&[["0.5", "0", "1", "0.2", "1"], ["1.5", "1", "2", "0.5", "1"]]),
            t(&[
                ["0.5", "0", "1", "0.4", "1.5"],
                ["1.5", "1", "2", "0.7", "1.5"],
                ["2.5", "2", "3", "0.6", "1.5"],
            ]),
            t(&[
                ["0.5", "0", "1", "0.3", "1.1"],
                ["1.5", "1", "2", "0.6", "1.1"],
                ["2.1", "2", "2.2", "0.9", "1.1"],
            ]),
        ];
        // By position the rows do not line up: the distance is no key and the table cannot be combined.
        assert!(column_kinds(&reps).is_none());
        let a = align(&reps).unwrap();
        let keys: Vec<&str> = a.tables[0].rows.iter().map(|r| r[0].as_str()).collect();
        assert_eq!(keys, ["0.5", "1.5", "2.1", "2.5"]);
        assert_eq!(
            a.present,
            [
                vec![true, true, false, false],
                vec![true, true, false, true],
                vec![true, true, true, false]
            ]
        );
        let kinds = column_kinds_of(&a.tables, &a.present).unwrap();
        use ColumnKind::*;
        assert_eq!(kinds, [Key, Key, Key, Number, Number]);
        let c = combine_aligned(&a, &kinds).unwrap();
        let col = |h: &str| c.header.iter().position(|x| x == h).unwrap();
        let at = |r: usize, h: &str| c.rows[r][col(h)].clone();
        assert_eq!(
            (0..4)
                .map(|r| at(r, "replicates_reaching"))
                .collect::<Vec<_>>(),
            ["3", "3", "1", "1"]
        );
        assert!((0..4).all(|r| at(r, "replicates") == "3"));
        let num = |r: usize, h: &str| at(r, h).parse::<f64>().unwrap();
        assert!(
            (num(0, "phi_mean") - 0.3).abs() < 1e-12 && (num(1, "phi_mean") - 0.6).abs() < 1e-12
        );
        assert_eq!(
            (at(2, "phi_mean"), at(2, "phi_n")),
            ("0.9".into(), "1".into())
        );
        assert_eq!(
            (at(3, "phi_mean"), at(3, "distance_max_um")),
            ("0.6".into(), "3".into())
        );
        // The bulk follows each box: a quantity, averaged.
        assert!((at(0, "bulk_from_um_mean").parse::<f64>().unwrap() - 1.2).abs() < 1e-12);
        // The charts stop at the smallest half-box.
        let pts = points(&c, "distance_um", "phi", None).unwrap();
        assert_eq!(pts.iter().map(|p| p.0).collect::<Vec<_>>(), [0.5, 1.5]);
        // Replicates that share their rows align to themselves.
        let same = align(&reps[..1]).unwrap();
        assert_eq!(same.tables[0], reps[0]);
        // A row twice in one replicate cannot be matched.
        let twice = t(&[["0.5", "0", "1", "0.2", "1"], ["0.5", "0", "1", "0.3", "1"]]);
        assert!(align(&[twice]).is_none());
    }

    #[test]
    fn bands_of_non_negative_quantities_stop_at_zero_and_outliers_are_cut() {
        let s = series(
            "λ".into(),
            &[(0.5, 400.0, 30.0), (1.5, 10.0, 12.0), (2.5, 9.0, 1.0)],
        );
        assert_eq!(s.band[1], (1.5, 0.0, 22.0));
        assert_eq!(outlier_cap(std::slice::from_ref(&s)), Some((0.0, 40.0)));
        let gaps = series("gap".into(), &[(0.5, -0.1, 0.5), (1.5, 0.2, 0.5)]);
        assert!(gaps.band[0].1 < -0.5);
        assert_eq!(outlier_cap(&[gaps]), None);
    }
}
