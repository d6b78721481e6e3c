//! The one atomic file writer of the workspace: the bytes go to a temporary file named
//! `.wavetex-tmp*` in the target's own folder, are flushed to disk (fsync), and the file is then
//! renamed over the target, so a reader never sees a half-written output and a crash leaves at
//! most a recognisable `.wavetex-tmp*` file behind. Every crate writes its outputs through it.

use std::io::Write;
use std::path::Path;

/// Prefix of the temporary files of [`write_atomic`].
pub const TEMP_PREFIX: &str = ".wavetex-tmp";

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
    fn a_missing_folder_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("no/such/dir/out.bin");
        assert!(write_atomic(&p, b"x").is_err());
    }
}
