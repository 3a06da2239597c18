//! `maces report`, `maces compare` and `maces merge`: what is done with results folders.

use anyhow::Result;
use maces::experiment::merge_dirs;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `maces report DIR [--peer LABEL=PATH]… [--variant NAME]… [--out DIR]`: the table of a
/// results folder (or of some of its variants), and its report files, with other libraries'
/// runs beside the variants.
pub fn report(
    dir: PathBuf,
    peers: &[String],
    variants: &[String],
    out: Option<PathBuf>,
) -> Result<()> {
    let mut loaded = maces::report::load_dir(&dir)?;
    if !variants.is_empty() {
        loaded = loaded.only(variants).map_err(anyhow::Error::msg)?;
    }
    let dir = out.unwrap_or(dir);
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::anyhow!("cannot make {}: {e}", dir.display()))?;
    for s in &loaded.skipped {
        eprintln!("skipped: {s}");
    }
    for arg in peers {
        let (label, path) = maces::report::parse_peer_arg(arg).map_err(anyhow::Error::msg)?;
        loaded.add_peer(maces::report::read_peer(&label, &path)?);
    }
    print_and_write_report(&dir, &loaded)
}

/// `maces compare A B`: two results folders side by side.
pub fn compare(a: PathBuf, b: PathBuf) -> Result<()> {
    let la = maces::report::load_dir(&a)?;
    let lb = maces::report::load_dir(&b)?;
    for (tag, l) in [("A", &la), ("B", &lb)] {
        for s in &l.skipped {
            eprintln!("skipped in {tag}: {s}");
        }
    }
    for d in maces::report::config_differences(&la.experiment, &lb.experiment) {
        eprintln!("warning: the configs differ: {d}");
    }
    print!("{}", maces::report::compare_table(&la, &lb));
    Ok(())
}

/// `maces merge DIRS --out OUT`: the shards of one experiment joined into one folder.
pub fn merge(dirs: Vec<PathBuf>, out: PathBuf) -> Result<()> {
    let m = merge_dirs(&dirs, &out)?;
    for d in &m.dropped {
        eprintln!("left out: {d}");
    }
    for (v, n) in &m.trials {
        println!("{v}: {n} trial(s)");
    }
    println!("merged {} folder(s) into {}", dirs.len(), out.display());
    Ok(())
}

/// Prints the summary table of `loaded` and writes its report files into `dir`.
pub(crate) fn print_and_write_report(dir: &Path, loaded: &maces::report::LoadedDir) -> Result<()> {
    let t = Instant::now();
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    print!("{}", maces::report::terminal_table(&rows));
    if let Some(t) = maces::report::sweep_table(&loaded.experiment, &rows) {
        print!("sweep points, best first\n{}", t.terminal());
    }
    if let Some(t) = maces::report::peer_table(loaded) {
        print!(
            "beside other libraries (final mean: the last goal-window episodes of each run)\n{}",
            t.terminal()
        );
    }
    let files = maces::report::write_report(dir, loaded, &rows)?;
    eprintln!(
        "wrote {} and {} ({} plot files) in {:.2} s",
        files.markdown.display(),
        files.html.display(),
        files.plots.len(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
