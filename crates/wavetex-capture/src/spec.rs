//! The `capture.json` document (`wavetex-capture/1`) and the `heldout.json` view list: a serde
//! model of the JSON ([`CaptureDoc`], [`ViewsDoc`]: read here, written by `wavetex synth`), and
//! validation into typed, checked values ([`CaptureSpec`], [`ViewSpec`]).
//!
//! Shape errors (missing field, wrong type) come from serde with the JSON path of the field;
//! semantic errors (non-rigid pose, non-positive focal length, unknown light type, ...) are found
//! here and carry the same kind of path, e.g. `views[3].camera.fx`.
//!
//! The separation kind ([`SeparationKind`]: `circular`, `linear` or `none`; `separation` of the
//! document, overridden per view) says which images a view has: `circular` and `linear` need
//! `filtered` (through crossed polarizers), `linear` may add `parallel` (parallel polarizers),
//! `none` has the unfiltered photograph alone. A document without `separation` reads as before
//! (`circular`).

use std::path::{Path, PathBuf};

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};
use wavetex_geometry::{Camera, Light};

use crate::checks::Warning;
use crate::source::{check_file_name, ReadParams};
use crate::CaptureError;

/// The only format string this reader accepts.
pub const FORMAT: &str = "wavetex-capture/1";

/// Largest accepted image side, in pixels (guards allocations driven by the JSON).
pub const MAX_IMAGE_SIDE: u32 = 1 << 15;

/// How stored integer pixel values map to linear radiance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// IEC 61966-2-1 transfer curve.
    Srgb,
    /// Values are linear already.
    Linear,
}

/// How a view's diffuse and specular reflection can be told apart: which filters were in front of
/// the light and the camera (`separation` in `capture.json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeparationKind {
    /// Crossed circular polarizers: `filtered` is the diffuse up to the white-reference gain.
    #[default]
    Circular,
    /// Crossed linear polarizers (`filtered`), optionally also a photograph through parallel
    /// linear polarizers (`parallel`).
    Linear,
    /// No filters: the unfiltered photograph alone (`filtered` absent).
    None,
}

impl SeparationKind {
    /// The spelling in `capture.json`.
    pub fn name(self) -> &'static str {
        match self {
            SeparationKind::Circular => "circular",
            SeparationKind::Linear => "linear",
            SeparationKind::None => "none",
        }
    }

    /// Parses the spelling of `capture.json` (`None` for an unknown word).
    pub fn parse(s: &str) -> Option<SeparationKind> {
        match s {
            "circular" => Some(SeparationKind::Circular),
            "linear" => Some(SeparationKind::Linear),
            "none" => Some(SeparationKind::None),
            _ => None,
        }
    }

    /// Whether views of this kind have a filtered (crossed-polarizer) photograph.
    pub fn has_filtered(self) -> bool {
        self != SeparationKind::None
    }
}

/// Where the diffuse gain comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum GainSource {
    /// Two images of a white target, without and with the filters (absolute paths).
    WhiteReference {
        /// Unfiltered white image.
        unfiltered: PathBuf,
        /// Filtered white image.
        filtered: PathBuf,
    },
    /// `filtered_gain` given in the JSON.
    Given([f64; 3]),
    /// Neither: a capture whose views are all of kind `none` has no filtered photograph to
    /// scale (the gain is 1).
    Unused,
}

/// One validated view: camera, light and the paths (resolved against the capture folder) of its images.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSpec {
    /// View name (unique within the document).
    pub name: String,
    /// Pinhole camera.
    pub camera: Camera,
    /// Light of this view.
    pub light: Light,
    /// Unfiltered image path.
    pub unfiltered: PathBuf,
    /// The view's separation kind (its own `separation`, else the document's).
    pub separation: SeparationKind,
    /// Filtered (crossed polarizers) image path; `None` for kind `none`.
    pub filtered: Option<PathBuf>,
    /// Parallel-polarizer image path (kind `linear` only, optional).
    pub parallel: Option<PathBuf>,
    /// Turntable angle in degrees, if given.
    pub turntable_deg: Option<f64>,
}

/// A validated `capture.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureSpec {
    /// Path of the `capture.json` file.
    pub file: PathBuf,
    /// The capture folder.
    pub dir: PathBuf,
    /// Mesh path (resolved).
    pub mesh: PathBuf,
    /// Pixel encoding of integer images.
    pub encoding: Encoding,
    /// Gain source.
    pub gain: GainSource,
    /// Linear RGB radiance behind the object (`background`; black when not given): what a
    /// rendering is composited over where it does not cover a pixel fully, when scored.
    pub background: [f64; 3],
    /// The document's separation kind (`separation`, default circular); each view may
    /// override it ([`ViewSpec::separation`]).
    pub separation: SeparationKind,
    /// Angle of the camera-side linear polarizer's transmission axis in the image for the
    /// crossed photographs, degrees from the image's +x axis toward +y (`analyzer_deg`, default
    /// 0; meaningful for kind `linear`).
    pub analyzer_deg: f64,
    /// Views in capture order (never empty).
    pub views: Vec<ViewSpec>,
    /// What looked wrong in the document but did not stop it (duplicate keys, a single view).
    pub warnings: Vec<Warning>,
}

/// The `capture.json` document as written on disk: the one serde model that both reads
/// ([`parse_capture`] validates it into a [`CaptureSpec`]) and writes (`wavetex synth`) captures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaptureDoc {
    /// Always [`FORMAT`].
    pub format: String,
    /// Mesh path, relative to the document's folder.
    pub mesh: String,
    /// `"srgb"` (default) or `"linear"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoding: Option<String>,
    /// White-reference images.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub white_reference: Option<WhiteDoc>,
    /// Diffuse gain given directly (instead of a white reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filtered_gain: Option<Vec<f64>>,
    /// Linear RGB behind the object (default black).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background: Option<Vec<f64>>,
    /// `"circular"` (default), `"linear"` or `"none"` ([`SeparationKind`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separation: Option<String>,
    /// Transmission axis of the camera's polarizer for the crossed (`filtered`) photographs,
    /// degrees from the image's +x axis toward +y (kind `linear`; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analyzer_deg: Option<f64>,
    /// The views.
    pub views: Vec<ViewDoc>,
}

/// `white_reference` of a [`CaptureDoc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WhiteDoc {
    /// Unfiltered white image path.
    pub unfiltered: String,
    /// Filtered white image path.
    pub filtered: String,
}

/// A document holding only `views[]` (`heldout.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewsDoc {
    /// Separation kind of the views that do not give their own (default circular).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separation: Option<String>,
    /// The views.
    pub views: Vec<ViewDoc>,
}

/// One view of a [`CaptureDoc`] or [`ViewsDoc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewDoc {
    /// View name.
    pub name: String,
    /// Camera.
    pub camera: CameraDoc,
    /// Light.
    pub light: LightDoc,
    /// Unfiltered image path.
    pub unfiltered: String,
    /// Filtered (crossed polarizers) image path; absent for kind `none`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filtered: Option<String>,
    /// Parallel-polarizer image path (kind `linear` only, optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parallel: Option<String>,
    /// This view's separation kind, overriding the document's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separation: Option<String>,
    /// Turntable angle in degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turntable_deg: Option<f64>,
}

/// A camera as written in a view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDoc {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length x (pixels).
    pub fx: f64,
    /// Focal length y (pixels).
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// 4 x 4 row-major rigid transform.
    pub world_to_camera: Vec<Vec<f64>>,
}

/// A light intensity: one number for all channels, or one per channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum IntensityDoc {
    /// The same for R, G and B.
    Scalar(f64),
    /// Per channel.
    Rgb(Vec<f64>),
}

/// A light as written in a view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightDoc {
    /// `"point"` or `"directional"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Point light position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Vec<f64>>,
    /// Directional light direction (toward the light).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Vec<f64>>,
    /// Intensity (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intensity: Option<IntensityDoc>,
}

impl From<&Camera> for CameraDoc {
    fn from(c: &Camera) -> Self {
        let m = c.world_to_camera.to_homogeneous();
        CameraDoc {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            world_to_camera: (0..4)
                .map(|r| (0..4).map(|col| m[(r, col)]).collect())
                .collect(),
        }
    }
}

impl From<&Light> for LightDoc {
    fn from(l: &Light) -> Self {
        match *l {
            Light::Point {
                position,
                intensity,
            } => LightDoc {
                kind: "point".into(),
                position: Some(vec![position.x, position.y, position.z]),
                direction: None,
                intensity: Some(IntensityDoc::Rgb(intensity.to_vec())),
            },
            Light::Directional {
                direction,
                intensity,
            } => LightDoc {
                kind: "directional".into(),
                position: None,
                direction: Some(vec![direction.x, direction.y, direction.z]),
                intensity: Some(IntensityDoc::Rgb(intensity.to_vec())),
            },
        }
    }
}

/// Reads a JSON document (a regular file of at most `max_bytes`) and lists its duplicate keys
/// (as warnings: serde_json keeps the last value of a repeated key, silently).
fn read_json(
    file: &Path,
    max_bytes: u64,
) -> Result<(serde_json::Value, Vec<Warning>), CaptureError> {
    use std::io::Read;
    let mut f = wavetex_geometry::mesh::open_regular(file, max_bytes)
        .map_err(|e| crate::image::open_error(file, e))?;
    let mut text = String::new();
    f.read_to_string(&mut text)
        .map_err(|source| CaptureError::Io {
            path: file.to_path_buf(),
            cause: source,
        })?;
    let text = mark_non_finite(&text);
    let value = serde_json::from_str(&text).map_err(|e| CaptureError::Decode {
        path: file.to_path_buf(),
        message: format!("invalid JSON: {e}"),
    })?;
    let mut dups = Vec::new();
    // The text parsed as a value above, so this second pass cannot fail on syntax.
    let _ = serde::de::DeserializeSeed::deserialize(
        DupScan {
            path: String::new(),
            out: &mut dups,
        },
        &mut serde_json::Deserializer::from_str(&text),
    );
    let warnings = dups
        .into_iter()
        .map(|path| Warning {
            field: path,
            message: "duplicate key: only its last value is used".into(),
        })
        .collect();
    Ok((value, warnings))
}

/// A pass over a JSON text that records the JSON path of every key repeated in its object.
struct DupScan<'a> {
    path: String,
    out: &'a mut Vec<String>,
}

impl<'de> serde::de::DeserializeSeed<'de> for DupScan<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for DupScan<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let mut seen = std::collections::HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = if self.path.is_empty() {
                key.clone()
            } else {
                format!("{}.{key}", self.path)
            };
            if !seen.insert(key) {
                self.out.push(path.clone());
            }
            map.next_value_seed(DupScan {
                path,
                out: &mut *self.out,
            })?;
        }
        Ok(())
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let mut i = 0usize;
        loop {
            let seed = DupScan {
                path: format!("{}[{i}]", self.path),
                out: &mut *self.out,
            };
            if seq.next_element_seed(seed)?.is_none() {
                return Ok(());
            }
            i += 1;
        }
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
}

/// Prefix of the string that replaces a non-finite number token in the JSON text.
const NON_FINITE: &str = "__wavetex_non_finite__:";

/// Replaces number-like tokens that are not finite (`NaN`, `Infinity`, `-Infinity` as some writers
/// emit them, or a literal such as `1e999` that overflows) by a marker string, so that the schema
/// check reports them with their JSON path instead of failing the whole parse.
fn mark_non_finite(text: &str) -> std::borrow::Cow<'_, str> {
    let b = text.as_bytes();
    let mut out: Option<String> = None;
    let (mut i, mut last, mut in_str) = (0usize, 0usize, false);
    while i < b.len() {
        let c = b[i];
        if in_str {
            match c {
                b'\\' => i += 1,
                b'"' => in_str = false,
                _ => {}
            }
            i += 1;
            continue;
        }
        if c == b'"' {
            in_str = true;
            i += 1;
            continue;
        }
        if c == b'-' || c == b'N' || c == b'I' || c.is_ascii_digit() {
            let start = i;
            while i < b.len()
                && (b[i].is_ascii_alphanumeric() || matches!(b[i], b'+' | b'-' | b'.'))
            {
                i += 1;
            }
            let tok = &text[start..i];
            let bad = matches!(tok, "NaN" | "Infinity" | "-Infinity" | "-NaN")
                || tok.parse::<f64>().is_ok_and(|v| !v.is_finite());
            if bad {
                let o = out.get_or_insert_with(|| String::with_capacity(text.len() + 32));
                o.push_str(&text[last..start]);
                o.push('"');
                o.push_str(NON_FINITE);
                o.push_str(tok);
                o.push('"');
                last = i;
            }
            continue;
        }
        i += 1;
    }
    match out {
        None => std::borrow::Cow::Borrowed(text),
        Some(mut o) => {
            o.push_str(&text[last..]);
            std::borrow::Cow::Owned(o)
        }
    }
}

fn from_value<T: serde::de::DeserializeOwned>(
    file: &Path,
    value: serde_json::Value,
) -> Result<T, CaptureError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        let msg = e.into_inner().to_string();
        let msg = match msg.find(NON_FINITE) {
            Some(k) => {
                let tok: String = msg[k + NON_FINITE.len()..]
                    .chars()
                    .take_while(|&c| c != '"')
                    .collect();
                format!("not finite: {tok}")
            }
            None => msg,
        };
        CaptureError::invalid(file, path, msg)
    })
}

/// Reads and validates a `capture.json` with the default [`ReadParams`].
pub fn parse_capture(file: &Path) -> Result<CaptureSpec, CaptureError> {
    parse_capture_with(file, &ReadParams::default())
}

/// Reads and validates a `capture.json` within the limits of `params` (the number of views and
/// their pixel counts are checked here, before any image is read).
pub fn parse_capture_with(file: &Path, params: &ReadParams) -> Result<CaptureSpec, CaptureError> {
    let (value, mut warnings) = read_json(file, params.max_json_bytes)?;
    // The format is checked before the schema, so a future format is reported as such.
    match value.get("format") {
        Some(serde_json::Value::String(s)) if s == FORMAT => {}
        Some(serde_json::Value::String(s)) => {
            return Err(CaptureError::unsupported(
                file,
                "format",
                format!("unknown format {s:?}, expected {FORMAT:?}"),
            ))
        }
        Some(other) => {
            return Err(CaptureError::invalid(
                file,
                "format",
                format!("expected a string, got {other}"),
            ))
        }
        None => return Err(CaptureError::invalid(file, "format", "missing field")),
    }
    check_view_count(file, &value, params)?;
    let raw: CaptureDoc = from_value(file, value)?;
    debug_assert_eq!(raw.format, FORMAT);
    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    let encoding = match raw.encoding.as_deref() {
        None | Some("srgb") => Encoding::Srgb,
        Some("linear") => Encoding::Linear,
        Some(other) => {
            return Err(CaptureError::unsupported(
                file,
                "encoding",
                format!("unknown encoding {other:?}, expected \"srgb\" or \"linear\""),
            ))
        }
    };
    let separation = parse_kind(file, "separation", raw.separation.as_deref())?.unwrap_or_default();
    if raw.mesh.is_empty() {
        return Err(CaptureError::invalid(file, "mesh", "empty mesh path"));
    }
    let background = match &raw.background {
        Some(b) => non_negative3(file, "background", b)?,
        None => [0.0; 3],
    };
    let views = validate_views(file, &dir, raw.views, separation, params)?;
    let analyzer_deg = match raw.analyzer_deg {
        None => 0.0,
        Some(a) => {
            let a = finite(file, "analyzer_deg", a)?;
            if !views.iter().any(|v| v.separation == SeparationKind::Linear) {
                return Err(CaptureError::invalid(
                    file,
                    "analyzer_deg",
                    "given, but no view has separation \"linear\" (the angle is that of the \
                     crossed linear polarizer on the camera)",
                ));
            }
            a
        }
    };
    let any_filtered = views.iter().any(|v| v.filtered.is_some());
    let gain = match (&raw.white_reference, &raw.filtered_gain) {
        (Some(w), _) => GainSource::WhiteReference {
            unfiltered: dir.join(non_empty_path(
                file,
                "white_reference.unfiltered",
                &w.unfiltered,
            )?),
            filtered: dir.join(non_empty_path(
                file,
                "white_reference.filtered",
                &w.filtered,
            )?),
        },
        (None, Some(g)) => GainSource::Given(positive3(file, "filtered_gain", g)?),
        (None, None) if !any_filtered => GainSource::Unused,
        (None, None) => {
            return Err(CaptureError::invalid(
                file,
                "white_reference",
                "neither `white_reference` nor `filtered_gain` is given; one is required \
                 (only a capture with separation \"none\" has no filtered photograph to scale)",
            ))
        }
    };
    if views.len() == 1 {
        warnings.push(Warning {
            field: "views".into(),
            message: "a single view: every texel is observed in one view at most, so the \
                      specular fit has one sample per texel"
                .into(),
        });
    }
    Ok(CaptureSpec {
        file: file.to_path_buf(),
        mesh: dir.join(&raw.mesh),
        dir,
        encoding,
        gain,
        background,
        separation,
        analyzer_deg,
        views,
        warnings,
    })
}

/// Parses an optional separation kind at `json_path`.
fn parse_kind(
    file: &Path,
    json_path: &str,
    s: Option<&str>,
) -> Result<Option<SeparationKind>, CaptureError> {
    match s {
        None => Ok(None),
        Some(s) => SeparationKind::parse(s).map(Some).ok_or_else(|| {
            CaptureError::unsupported(
                file,
                json_path,
                format!("unknown separation {s:?}, expected \"circular\", \"linear\" or \"none\""),
            )
        }),
    }
}

/// Reads and validates the `views[]` of a document with the capture view schema (`heldout.json`)
/// with the default [`ReadParams`]. Image paths are resolved against the document's folder.
pub fn load_views(file: &Path) -> Result<Vec<ViewSpec>, CaptureError> {
    load_views_with(file, &ReadParams::default())
}

/// [`load_views`] within the limits of `params`.
pub fn load_views_with(file: &Path, params: &ReadParams) -> Result<Vec<ViewSpec>, CaptureError> {
    let (value, _) = read_json(file, params.max_json_bytes)?;
    check_view_count(file, &value, params)?;
    let raw: ViewsDoc = from_value(file, value)?;
    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    let kind = parse_kind(file, "separation", raw.separation.as_deref())?.unwrap_or_default();
    validate_views(file, &dir, raw.views, kind, params)
}

/// Refuses more than `params.max_views` (at most [`crate::source::MAX_VIEWS`]) views before the
/// document is converted.
fn check_view_count(
    file: &Path,
    value: &serde_json::Value,
    params: &ReadParams,
) -> Result<(), CaptureError> {
    let max = params.max_views.min(crate::source::MAX_VIEWS);
    match value.get("views").and_then(|v| v.as_array()) {
        Some(v) if v.len() > max => Err(CaptureError::Limit {
            path: file.to_path_buf(),
            message: format!(
                "views: {} views, over the limit of {max} (a model holds at most {})",
                v.len(),
                crate::source::MAX_VIEWS
            ),
        }),
        _ => Ok(()),
    }
}

fn non_empty_path<'a>(file: &Path, json_path: &str, p: &'a str) -> Result<&'a str, CaptureError> {
    if p.is_empty() {
        Err(CaptureError::invalid(file, json_path, "empty path"))
    } else if p.contains('\0') {
        Err(CaptureError::invalid(
            file,
            json_path,
            "path holds a NUL byte",
        ))
    } else {
        Ok(p)
    }
}

fn validate_views(
    file: &Path,
    dir: &Path,
    raw: Vec<ViewDoc>,
    kind: SeparationKind,
    params: &ReadParams,
) -> Result<Vec<ViewSpec>, CaptureError> {
    if raw.is_empty() {
        return Err(CaptureError::invalid(file, "views", "no views"));
    }
    let mut names = std::collections::HashSet::new();
    let mut out = Vec::with_capacity(raw.len());
    let mut total_pixels: u64 = 0;
    for (i, v) in raw.into_iter().enumerate() {
        let p = format!("views[{i}]");
        if let Err(why) = check_file_name(&v.name) {
            return Err(CaptureError::invalid(
                file,
                format!("{p}.name"),
                format!("{why} (view names become output file names)"),
            ));
        }
        let pixels = u64::from(v.camera.width) * u64::from(v.camera.height);
        if pixels > params.max_view_pixels {
            return Err(CaptureError::Limit {
                path: file.to_path_buf(),
                message: format!(
                    "{p}.camera: {} x {} = {pixels} pixels, over the limit of {} per view",
                    v.camera.width, v.camera.height, params.max_view_pixels
                ),
            });
        }
        total_pixels += pixels;
        if total_pixels > params.max_total_pixels {
            return Err(CaptureError::Limit {
                path: file.to_path_buf(),
                message: format!(
                    "{p}.camera: views[0..={i}] hold {total_pixels} pixels, over the limit of {} over all views",
                    params.max_total_pixels
                ),
            });
        }
        if !names.insert(v.name.clone()) {
            return Err(CaptureError::invalid(
                file,
                format!("{p}.name"),
                format!("duplicate view name {:?}", v.name),
            ));
        }
        let camera = validate_camera(file, &format!("{p}.camera"), &v.camera)?;
        let light = validate_light(file, &format!("{p}.light"), &v.light)?;
        if let Some(t) = v.turntable_deg {
            if !t.is_finite() {
                return Err(CaptureError::invalid(
                    file,
                    format!("{p}.turntable_deg"),
                    "not finite",
                ));
            }
        }
        let unfiltered = dir.join(non_empty_path(
            file,
            &format!("{p}.unfiltered"),
            &v.unfiltered,
        )?);
        let own = parse_kind(file, &format!("{p}.separation"), v.separation.as_deref())?;
        let separation = own.unwrap_or(kind);
        let declared = if own.is_some() {
            format!("{p}.separation")
        } else {
            "separation".to_string()
        };
        let filtered = match (&v.filtered, separation.has_filtered()) {
            (Some(f), true) => Some(dir.join(non_empty_path(file, &format!("{p}.filtered"), f)?)),
            (None, true) => {
                return Err(CaptureError::invalid(
                    file,
                    format!("{p}.filtered"),
                    format!(
                        "missing with {declared} {:?}: the crossed-polarizer photograph is \
                         required (declare \"separation\": \"none\" for a view without \
                         filters, and build it with --separation color or multiview)",
                        separation.name()
                    ),
                ))
            }
            (Some(_), false) => {
                return Err(CaptureError::invalid(
                    file,
                    format!("{p}.filtered"),
                    format!(
                        "given with {declared} \"none\" (a view without filters); remove it \
                         or declare the view's polarizers (\"circular\" or \"linear\")"
                    ),
                ))
            }
            (None, false) => None,
        };
        let parallel = match (&v.parallel, separation) {
            (None, _) => None,
            (Some(f), SeparationKind::Linear) => {
                Some(dir.join(non_empty_path(file, &format!("{p}.parallel"), f)?))
            }
            (Some(_), other) => {
                return Err(CaptureError::invalid(
                    file,
                    format!("{p}.parallel"),
                    format!(
                        "a parallel-polarizer photograph belongs to separation \"linear\", \
                         but {declared} is {:?}",
                        other.name()
                    ),
                ))
            }
        };
        out.push(ViewSpec {
            name: v.name,
            camera,
            light,
            unfiltered,
            separation,
            filtered,
            parallel,
            turntable_deg: v.turntable_deg,
        });
    }
    Ok(out)
}

fn finite(file: &Path, path: &str, x: f64) -> Result<f64, CaptureError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(CaptureError::invalid(
            file,
            path,
            format!("not finite: {x}"),
        ))
    }
}

fn vec3(file: &Path, path: &str, v: &[f64]) -> Result<[f64; 3], CaptureError> {
    if v.len() != 3 {
        return Err(CaptureError::invalid(
            file,
            path,
            format!("expected 3 numbers, got {}", v.len()),
        ));
    }
    let mut o = [0.0; 3];
    for (k, (dst, &x)) in o.iter_mut().zip(v).enumerate() {
        *dst = finite(file, &format!("{path}[{k}]"), x)?;
    }
    Ok(o)
}

fn positive3(file: &Path, path: &str, v: &[f64]) -> Result<[f64; 3], CaptureError> {
    let o = vec3(file, path, v)?;
    for (k, &x) in o.iter().enumerate() {
        if x <= 0.0 {
            return Err(CaptureError::invalid(
                file,
                format!("{path}[{k}]"),
                format!("must be positive, got {x}"),
            ));
        }
    }
    Ok(o)
}

fn non_negative3(file: &Path, path: &str, v: &[f64]) -> Result<[f64; 3], CaptureError> {
    let o = vec3(file, path, v)?;
    for (k, &x) in o.iter().enumerate() {
        if x < 0.0 {
            return Err(CaptureError::invalid(
                file,
                format!("{path}[{k}]"),
                format!("must not be negative, got {x}"),
            ));
        }
    }
    Ok(o)
}

/// Tolerance on `R^T R = I` and on the last row of `world_to_camera`.
const RIGID_TOL: f64 = 1e-4;

fn validate_camera(file: &Path, p: &str, c: &CameraDoc) -> Result<Camera, CaptureError> {
    for (name, v) in [("width", c.width), ("height", c.height)] {
        if v == 0 || v > MAX_IMAGE_SIDE {
            return Err(CaptureError::invalid(
                file,
                format!("{p}.{name}"),
                format!("must be in 1..={MAX_IMAGE_SIDE}, got {v}"),
            ));
        }
    }
    for (name, v) in [("fx", c.fx), ("fy", c.fy)] {
        let v = finite(file, &format!("{p}.{name}"), v)?;
        if v <= 0.0 {
            return Err(CaptureError::invalid(
                file,
                format!("{p}.{name}"),
                format!("focal length must be positive, got {v}"),
            ));
        }
    }
    finite(file, &format!("{p}.cx"), c.cx)?;
    finite(file, &format!("{p}.cy"), c.cy)?;
    let wp = format!("{p}.world_to_camera");
    let m = &c.world_to_camera;
    if m.len() != 4 || m.iter().any(|r| r.len() != 4) {
        return Err(CaptureError::invalid(
            file,
            &wp,
            "expected a 4x4 row-major matrix (4 rows of 4 numbers)",
        ));
    }
    for (i, row) in m.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            finite(file, &format!("{wp}[{i}][{j}]"), x)?;
        }
    }
    let last = [0.0, 0.0, 0.0, 1.0];
    for (j, (&x, &e)) in m[3].iter().zip(&last).enumerate() {
        if (x - e).abs() > RIGID_TOL {
            return Err(CaptureError::invalid(
                file,
                format!("{wp}[3][{j}]"),
                format!("not rigid: last row must be [0, 0, 0, 1], got {:?}", m[3]),
            ));
        }
    }
    let r = Matrix3::from_fn(|i, j| m[i][j]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if err > RIGID_TOL || det <= 0.0 {
        return Err(CaptureError::invalid(
            file,
            &wp,
            format!(
                "not rigid: rotation part must be orthonormal with determinant +1 \
                 (|R^T R - I| = {err:.3e}, det = {det:.6})"
            ),
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let iso = Isometry3::from_parts(Translation3::new(m[0][3], m[1][3], m[2][3]), rot);
    // The model stores camera centres as f32 (the conditions section): refuse here what the
    // build would refuse there.
    let centre = iso.inverse_transform_point(&Point3::origin());
    if centre.iter().any(|&x| !(x as f32).is_finite()) {
        return Err(CaptureError::invalid(
            file,
            &wp,
            format!(
                "the translation puts the camera centre at ({:e}, {:e}, {:e}), beyond the \
                 range of f32 (|x| <= {:e}) that the model stores",
                centre.x,
                centre.y,
                centre.z,
                f32::MAX
            ),
        ));
    }
    Ok(Camera {
        width: c.width,
        height: c.height,
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
        world_to_camera: iso,
    })
}

/// `v` unchanged if every component fits in an f32 (as the model stores lights), else an error
/// naming `path[k]`.
fn f32_range(file: &Path, path: &str, v: [f64; 3]) -> Result<[f64; 3], CaptureError> {
    match v.iter().position(|&x| !(x as f32).is_finite()) {
        None => Ok(v),
        Some(k) => Err(CaptureError::invalid(
            file,
            format!("{path}[{k}]"),
            format!(
                "{:e} is beyond the range of f32 (|x| <= {:e}) that the model stores",
                v[k],
                f32::MAX
            ),
        )),
    }
}

fn validate_light(file: &Path, p: &str, l: &LightDoc) -> Result<Light, CaptureError> {
    let intensity = match &l.intensity {
        None => [1.0; 3],
        Some(IntensityDoc::Scalar(x)) => {
            let x = finite(file, &format!("{p}.intensity"), *x)?;
            [x; 3]
        }
        Some(IntensityDoc::Rgb(v)) => vec3(file, &format!("{p}.intensity"), v)?,
    };
    let intensity = f32_range(file, &format!("{p}.intensity"), intensity)?;
    if intensity.iter().any(|&x| x < 0.0) {
        return Err(CaptureError::invalid(
            file,
            format!("{p}.intensity"),
            format!("must be non-negative, got {intensity:?}"),
        ));
    }
    match l.kind.as_str() {
        "point" => {
            let pos = l.position.as_deref().ok_or_else(|| {
                CaptureError::invalid(file, format!("{p}.position"), "missing for a point light")
            })?;
            let pos = vec3(file, &format!("{p}.position"), pos)?;
            let pos = f32_range(file, &format!("{p}.position"), pos)?;
            Ok(Light::Point {
                position: Point3::new(pos[0], pos[1], pos[2]),
                intensity,
            })
        }
        "directional" => {
            let d = l.direction.as_deref().ok_or_else(|| {
                CaptureError::invalid(
                    file,
                    format!("{p}.direction"),
                    "missing for a directional light",
                )
            })?;
            let d = vec3(file, &format!("{p}.direction"), d)?;
            let v = Vector3::new(d[0], d[1], d[2]);
            if v.norm() < 1e-12 {
                return Err(CaptureError::invalid(
                    file,
                    format!("{p}.direction"),
                    "zero direction",
                ));
            }
            Ok(Light::Directional {
                direction: Unit::new_normalize(v),
                intensity,
            })
        }
        other => Err(CaptureError::unsupported(
            file,
            format!("{p}.type"),
            format!("unknown light type {other:?}, expected \"point\" or \"directional\""),
        )),
    }
}
