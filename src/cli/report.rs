//! `maces report`, `maces compare` and `maces merge`: what is done with results folders.

use anyhow::Result;
use maces::experiment::merge_dirs;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `maces report DIR`: the table of a results folder, and its report files.
pub fn report(dir: PathBuf) -> Result<()> {
    let loaded = maces::report::load_dir(&dir)?;
    for s in &loaded.skipped {
        eprintln!("skipped: {s}");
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
