//! The one atomic file writer of the workspace: the bytes go to a temporary file named
//! `.wavetex-tmp*` in the target's own folder, are flushed to disk (fsync), and the file is then
//! renamed over the target, so a reader never sees a half-written output and a crash leaves at
//! most a recognisable `.wavetex-tmp*` file behind. Every crate writes its outputs through it.
//! [`clean_stale_temps`] removes such leftovers (older than [`STALE_AFTER`]) at the next run in
//! the same folder.

use std::io::Write;
use std::path::Path;

/// Prefix of the temporary files of [`write_atomic`].
pub const TEMP_PREFIX: &str = ".wavetex-tmp";

/// Age after which a `.wavetex-tmp*` file is taken for the leftover of a killed run: a live
/// writer fsyncs and renames its temporary file well within this.
pub const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(60);

/// Removes the regular files of `dir` named `.wavetex-tmp*` that were last modified at least
/// `older_than` ago (leftovers of a run killed between writing and renaming; a run still writing
/// keeps touching its file). Symlinks and folders are left alone, so is anything without the
/// prefix. Returns the removed paths, sorted. A missing `dir` removes nothing.
pub fn clean_stale_temps(
    dir: &Path,
    older_than: std::time::Duration,
) -> std::io::Result<Vec<std::path::PathBuf>> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let now = std::time::SystemTime::now();
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name();
        if !name.to_string_lossy().starts_with(TEMP_PREFIX) {
            continue;
        }
        // `DirEntry::metadata` does not follow symlinks.
        let Ok(meta) = entry.metadata() else { continue };
        if !meta.file_type().is_file() {
            continue;
        }
        let age = meta
            .modified()
            .ok()
            .and_then(|m| now.duration_since(m).ok());
        if age.is_some_and(|a| a >= older_than) {
            let path = entry.path();
            match std::fs::remove_file(&path) {
                Ok(()) => removed.push(path),
                // Another run removed or renamed it meanwhile.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(e),
            }
        }
    }
    removed.sort();
    Ok(removed)
}

/// Writes `bytes` to `path` atomically (see the module doc). The file gets mode 0644 on Unix
/// (temporary files are created private). Errors are the underlying I/O errors; callers wrap
/// them with the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(TEMP_PREFIX)
        .tempfile_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.persist(path).map_err(|e| e.error)?;
    #[cfg(unix)]
    if let Ok(d) = std::fs::File::open(dir) {
        // Best effort: make the rename itself durable.
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_target_and_leaves_no_temporary() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("out.bin");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.bin")]);
    }

    #[test]
    fn stale_temporaries_are_removed_and_nothing_else() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        let old = d.join(format!("{TEMP_PREFIX}old"));
        let fresh = d.join(format!("{TEMP_PREFIX}fresh"));
        let other = d.join("model.wtex");
        let sub = d.join(format!("{TEMP_PREFIX}dir"));
        for p in [&old, &fresh, &other] {
            std::fs::write(p, b"x").unwrap();
        }
        std::fs::create_dir(&sub).unwrap();
        let past = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        for p in [&old, &other] {
            std::fs::File::options()
                .write(true)
                .open(p)
                .unwrap()
                .set_modified(past)
                .unwrap();
        }
        let removed = clean_stale_temps(d, STALE_AFTER).unwrap();
        assert_eq!(removed, vec![old.clone()]);
        assert!(!old.exists() && fresh.exists() && other.exists() && sub.is_dir());
        // With no minimum age the fresh one goes too.
        let removed = clean_stale_temps(d, std::time::Duration::ZERO).unwrap();
        assert_eq!(removed, vec![fresh.clone()]);
        assert!(clean_stale_temps(&d.join("missing"), STALE_AFTER)
            .unwrap()
            .is_empty());
    }

    #[test]
    fn a_missing_folder_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("no/such/dir/out.bin");
        assert!(write_atomic(&p, b"x").is_err());
    }
}
