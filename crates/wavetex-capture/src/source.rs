//! What reading a capture may touch, and how much of it: the capture-reading options
//! ([`ReadParams`]), the confinement of every path to the capture folder ([`Root`]), and the rule
//! for names that become output file names ([`check_file_name`]).
//!
//! - **Confinement.** Every file a `capture.json` names (images, white reference, mesh, and the
//!   object masks found beside the images) must lie inside the folder of the document after
//!   symlinks are resolved (`canonicalize`), unless [`ReadParams::allow_outside_paths`] is set
//!   (`--allow-outside-paths` on the commands that read captures). A path that leaves it is
//!   refused with the JSON field that named it.
//! - **Regular files only**, each under a size cap: a FIFO, a device (`/dev/zero`) or a folder is
//!   refused before it is read ([`wavetex_geometry::mesh::open_regular`]).
//! - **Requested sizes** are checked before anything is allocated: views per document, pixels per
//!   view and pixels over all views (both images of every view are held in memory).
//! - **Names** of views become file names (`render` writes `NAME.png` into `-o`): a name must be a
//!   plain file name, so nothing is ever written outside the output folder.

use std::path::{Component, Path, PathBuf};

use wavetex_geometry::mesh::MeshLoadParams;

use crate::CaptureError;

/// Most views one document may hold: the model's conditions section holds at most 65,536.
pub const MAX_VIEWS: usize = 1 << 16;

/// Default of [`ReadParams::max_view_pixels`]: 2^28 pixels (16,384 x 16,384) per view.
pub const DEFAULT_MAX_VIEW_PIXELS: u64 = 1 << 28;

/// Default of [`ReadParams::max_total_pixels`]: 2^30 pixels over all views (each pixel of a
/// view costs 26 bytes decoded: two linear RGB images with validity).
pub const DEFAULT_MAX_TOTAL_PIXELS: u64 = 1 << 30;

/// Default of [`ReadParams::max_image_bytes`]: 1 GiB per image file.
pub const DEFAULT_MAX_IMAGE_BYTES: u64 = 1 << 30;

/// Default of [`ReadParams::max_json_bytes`]: 64 MiB for `capture.json` or a views document
/// (65,536 views of about 1 KB each).
pub const DEFAULT_MAX_JSON_BYTES: u64 = 64 << 20;

/// Longest accepted view name, in bytes (a file name is at most 255 bytes on common file
/// systems; an extension is appended).
pub const MAX_NAME_BYTES: usize = 200;

/// Options of reading a capture (or a views document): confinement and size limits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadParams {
    /// Read files outside the capture folder (after resolving symlinks). Off by default.
    pub allow_outside_paths: bool,
    /// Most views in one document (at most [`MAX_VIEWS`], the model's limit).
    pub max_views: usize,
    /// Most pixels (width x height) of one view's camera.
    pub max_view_pixels: u64,
    /// Most pixels over all views of a document.
    pub max_total_pixels: u64,
    /// Largest image file read, in bytes.
    pub max_image_bytes: u64,
    /// Largest JSON document read, in bytes.
    pub max_json_bytes: u64,
    /// Mesh file size cap and the most corners of one polygon.
    pub mesh: MeshLoadParams,
    /// Most bytes of decoded view images a capture holds
    /// ([`crate::capture::decoded_image_bytes`]); over it, no view's images are held and each
    /// view is decoded again where it is used ([`crate::View::images`]). Unlimited by default.
    pub max_held_image_bytes: u64,
    /// Decode every view's images when the capture is opened, so that a damaged image is an
    /// error and a suspicious one a warning before any work (the default). Off, no view's
    /// images are held or read at open: each view is first decoded where it is used (an error
    /// then names its file) and the content checks are not made. For the processes of a
    /// chunked build, each of which uses only its chunk's views (`wavetex capture check` makes
    /// the checks once).
    pub read_images_at_open: bool,
    /// Most bytes the views being unwrapped or re-solved at one time may take together
    /// ([`crate::unwrap::view_work_bytes`] each): fewer views are processed at once than
    /// there are worker threads when they would take more (at least one). Unlimited by default.
    pub max_view_work_bytes: u64,
    /// Most bytes the build's arrays of one value per texel and view may take at their peak,
    /// estimated as [`crate::unwrap::TEXEL_VIEW_PEAK_BYTES`] per texel-view once the atlas is
    /// laid out: over it, unwrapping is refused before it starts
    /// ([`crate::unwrap::check_texel_view_budget`]). Unlimited by default.
    pub max_texel_view_bytes: u64,
    /// Where [`ReadParams::max_texel_view_bytes`] comes from, for its error (e.g. "three
    /// quarters of --memory").
    pub texel_view_room: String,
}

impl Default for ReadParams {
    fn default() -> Self {
        ReadParams {
            allow_outside_paths: false,
            max_views: MAX_VIEWS,
            max_view_pixels: DEFAULT_MAX_VIEW_PIXELS,
            max_total_pixels: DEFAULT_MAX_TOTAL_PIXELS,
            max_image_bytes: DEFAULT_MAX_IMAGE_BYTES,
            max_json_bytes: DEFAULT_MAX_JSON_BYTES,
            mesh: MeshLoadParams::default(),
            max_held_image_bytes: u64::MAX,
            read_images_at_open: true,
            max_view_work_bytes: u64::MAX,
            max_texel_view_bytes: u64::MAX,
            texel_view_room: "the caller's limit".into(),
        }
    }
}

/// Why `name` cannot be a file name, or `Ok` when it can: not empty, not `.` or `..`, no path
/// separator (`/`, `\`), no NUL or other control character, no drive or stream colon, not the
/// prefix of the workspace's temporary files, at most [`MAX_NAME_BYTES`] bytes.
pub fn check_file_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("empty name".into());
    }
    if name == "." || name == ".." {
        return Err(format!("{name:?} is not a file name"));
    }
    if let Some(c) = name
        .chars()
        .find(|&c| matches!(c, '/' | '\\' | ':') || c.is_control())
    {
        return Err(format!(
            "{name:?} is not a plain file name: it holds {c:?} (no path separators, colons, NUL or control characters)"
        ));
    }
    if name.starts_with(wavetex_codec::atomic::TEMP_PREFIX) {
        return Err(format!(
            "{name:?} starts with {:?}, the prefix of temporary files",
            wavetex_codec::atomic::TEMP_PREFIX
        ));
    }
    if name.len() > MAX_NAME_BYTES {
        return Err(format!(
            "name is {} bytes long, over the limit of {MAX_NAME_BYTES}",
            name.len()
        ));
    }
    Ok(())
}

/// `dir/NAME.ext` for a name that passes [`check_file_name`], and never anything outside `dir`
/// (the result's parent is `dir` itself). The error says why the name is refused.
pub fn join_file_name(dir: &Path, name: &str, ext: &str) -> Result<PathBuf, String> {
    check_file_name(name)?;
    let file = if ext.is_empty() {
        name.to_string()
    } else {
        format!("{name}.{ext}")
    };
    let path = dir.join(&file);
    // Belt and braces: one normal component was added.
    match Path::new(&file).components().collect::<Vec<_>>()[..] {
        [Component::Normal(_)] => Ok(path),
        _ => Err(format!("{file:?} is not a plain file name")),
    }
}

/// The folder every file read for a document must lie in, or none when outside paths are
/// allowed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Root {
    /// The canonical folder; `None`: no confinement.
    dir: Option<PathBuf>,
}

impl Root {
    /// Confinement to `dir` (canonicalized here), or none when `allow_outside` is set. `doc` is
    /// the document whose folder `dir` is (for the error).
    pub fn new(doc: &Path, dir: &Path, allow_outside: bool) -> Result<Root, CaptureError> {
        if allow_outside {
            return Ok(Root { dir: None });
        }
        let d = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        let canon = d.canonicalize().map_err(|cause| CaptureError::Io {
            path: doc.to_path_buf(),
            cause: std::io::Error::new(
                cause.kind(),
                format!("cannot resolve its folder {}: {cause}", d.display()),
            ),
        })?;
        Ok(Root { dir: Some(canon) })
    }

    /// No confinement (a capture made in memory, or outside paths allowed).
    pub fn unconfined() -> Root {
        Root { dir: None }
    }

    /// The canonical folder, when confined.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The path to read for `path`, named by field `json_path` of `doc`: its canonical form
    /// when confined (so what is checked is what is read), refused when it lies outside the
    /// folder; `path` itself when unconfined. A path that does not resolve (missing file) is an
    /// I/O error naming the field.
    pub fn resolve(
        &self,
        doc: &Path,
        json_path: &str,
        path: &Path,
    ) -> Result<PathBuf, CaptureError> {
        let Some(root) = &self.dir else {
            return Ok(path.to_path_buf());
        };
        let canon = path.canonicalize().map_err(|cause| {
            CaptureError::in_field(
                doc,
                json_path,
                CaptureError::Io {
                    path: path.to_path_buf(),
                    cause,
                },
            )
        })?;
        if canon.starts_with(root) {
            Ok(canon)
        } else {
            Err(CaptureError::Outside {
                file: doc.to_path_buf(),
                json_path: json_path.to_string(),
                path: path.to_path_buf(),
                resolved: canon,
                root: root.clone(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_with_separators_dots_nul_or_the_temp_prefix_are_refused() {
        for bad in [
            "",
            ".",
            "..",
            "../../x",
            "/abs",
            "a/b",
            "a\\b",
            "nul\0byte",
            "c:x",
            "line\nbreak",
            ".wavetex-tmpABC",
        ] {
            assert!(check_file_name(bad).is_err(), "{bad:?} accepted");
            assert!(join_file_name(Path::new("/out"), bad, "png").is_err());
        }
        assert!(check_file_name(&"x".repeat(MAX_NAME_BYTES + 1)).is_err());
        for good in ["000", "view 3", "novel-12_a", ".hidden", "..x", "vue_é"] {
            check_file_name(good).unwrap();
            let p = join_file_name(Path::new("/out"), good, "png").unwrap();
            assert_eq!(p.parent(), Some(Path::new("/out")), "{good:?}");
        }
    }

    #[test]
    fn confinement_refuses_paths_and_symlinks_that_leave_the_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let cap = tmp.path().join("cap");
        std::fs::create_dir_all(cap.join("sub")).unwrap();
        std::fs::write(cap.join("sub/in.png"), b"x").unwrap();
        std::fs::write(tmp.path().join("out.png"), b"x").unwrap();
        let doc = cap.join("capture.json");
        let root = Root::new(&doc, &cap, false).unwrap();
        assert!(root.resolve(&doc, "mesh", &cap.join("sub/in.png")).is_ok());
        assert!(root
            .resolve(&doc, "mesh", &cap.join("sub/../sub/in.png"))
            .is_ok());
        let e = root
            .resolve(&doc, "views[0].filtered", &cap.join("../out.png"))
            .unwrap_err();
        assert_eq!(e.kind(), "outside");
        let msg = e.to_string();
        assert!(
            msg.contains("views[0].filtered") && msg.contains("capture.json"),
            "{msg}"
        );
        let abs = tmp.path().join("out.png");
        assert_eq!(
            root.resolve(&doc, "mesh", &abs).unwrap_err().kind(),
            "outside"
        );
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(&abs, cap.join("link.png")).unwrap();
            let e = root
                .resolve(&doc, "mesh", &cap.join("link.png"))
                .unwrap_err();
            assert_eq!(e.kind(), "outside", "{e}");
        }
        let e = root
            .resolve(&doc, "views[2].unfiltered", &cap.join("missing.png"))
            .unwrap_err();
        assert_eq!(e.kind(), "io");
        assert!(e.to_string().contains("views[2].unfiltered"), "{e}");
        // Allowed: the path itself comes back.
        let open = Root::new(&doc, &cap, true).unwrap();
        assert_eq!(open.resolve(&doc, "mesh", &abs).unwrap(), abs);
    }
}
