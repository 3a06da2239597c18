//! `maces check FILE`: the experiment file validated and printed fully resolved.

use anyhow::{Context, Result};
use std::path::PathBuf;

/// Parses and validates `file`, and prints it with every default and preset written out.
pub fn check(file: PathBuf) -> Result<()> {
    let exp = super::load(&file)?;
    print!(
        "{}",
        exp.to_toml().context("cannot print the resolved config")?
    );
    Ok(())
}
