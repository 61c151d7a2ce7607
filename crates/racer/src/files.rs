//! Files the program writes: every result, table and record goes in whole or not at all.

use anyhow::Context;
use std::path::Path;

/// Writes a file under a temporary name and renames it into place, so a reader (the live
/// view, a resumed run, a second pipeline) never sees half of it; the error names the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    racer_rl::files::write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
}
