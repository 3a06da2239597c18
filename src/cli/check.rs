//! `maces check FILE`: the experiment file validated and printed fully resolved.

use anyhow::{Context, Result};
use std::path::PathBuf;

/// Parses and validates `file` (a sweep limited to `max_variants`), and prints it with every
/// default and preset written out.
pub fn check(file: PathBuf, max_variants: Option<u64>) -> Result<()> {
    let exp = super::load_limited(&file, max_variants)?;
    print!(
        "{}",
        exp.to_toml().context("cannot print the resolved config")?
    );
    Ok(())
}
