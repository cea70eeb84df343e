//! Around the pipeline, not part of it: point-cloud files, saved dictionaries, scores
//! and synthetic inputs. Nothing in the pipeline imports these modules.

#[cfg(feature = "io")]
pub mod io;
pub mod metrics;
#[cfg(feature = "serde")]
pub mod persist;
pub mod synthetic;

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`: a failed
/// write leaves an existing file as it was.
#[cfg(any(feature = "io", feature = "serde"))]
pub(crate) fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> crate::error::Result<()> {
    use std::io::Write as _;
    write_atomically_with(path, |temporary| {
        std::fs::File::create(temporary)
            .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
            .map_err(|e| crate::error::Error::io("write", temporary, e))
    })
}

/// [`write_atomically`] with the temporary file written by `write` (given its path).
#[cfg(any(feature = "io", feature = "serde"))]
pub(crate) fn write_atomically_with(
    path: &std::path::Path,
    write: impl FnOnce(&std::path::Path) -> crate::error::Result<()>,
) -> crate::error::Result<()> {
    use crate::error::Error;
    let name = path.file_name().ok_or_else(|| Error::invalid("path", path.display(), "must name a file"))?;
    let mut temporary = name.to_os_string();
    temporary.push(format!(".{}.tmp", std::process::id()));
    let temporary = path.with_file_name(temporary);
    let replaced = write(&temporary)
        .and_then(|()| std::fs::rename(&temporary, path).map_err(|e| Error::io("rename", path, e)));
    if replaced.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    replaced
}
