//! Output files are written to a temporary name beside the target and renamed
//! only when complete, so an error or an interrupt never leaves a half-written
//! file under the final name (and never clobbers a good previous one).

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The temporary name used while `path` is being written.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// A temporary name beside `path` that keeps its extension, for writers that
/// choose the format from the extension (e.g. plotters' PNG encoder), which
/// [`temp_path`]'s `.partial-<pid>` suffix would defeat.
pub fn temp_path_keep_ext(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(
            ".{stem}.partial-{}.{}",
            std::process::id(),
            ext.to_string_lossy()
        ),
        None => format!(".{stem}.partial-{}", std::process::id()),
    };
    path.with_file_name(name)
}

/// Create the parent directory of `path` if it does not exist.
pub fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
    }
    Ok(())
}

/// Move a completed temporary file to its final name.
pub fn commit_temp(temp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(temp, path).map_err(|e| Error::io(path, e))
}

/// Write `bytes` to `path` atomically (temp file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    ensure_parent(path)?;
    let temp = temp_path(path);
    std::fs::write(&temp, bytes).map_err(|e| Error::io(&temp, e))?;
    commit_temp(&temp, path)
}

/// Read a whole file, mapping the error to one naming the path.
pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}
