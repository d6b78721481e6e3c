//! The summary printed by `wavetex capture check`: sizes of the capture and atlas, observation
//! coverage, gain and the share of negative specular values.

use serde::Serialize;

use crate::capture::Capture;
use crate::unwrap::Unwrapped;

/// Patch count of one size class.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ClassCount {
    /// Patch side in texels.
    pub size: u32,
    /// Number of patches of that size.
    pub patches: usize,
}

/// Summary of a capture and its unwrapping (serialised with the JSON keys of `--json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Number of views.
    pub views: usize,
    /// Image width (first view).
    pub width: u32,
    /// Image height (first view).
    pub height: u32,
    /// Valid triangles of the mesh.
    pub triangles: usize,
    /// Degenerate triangles dropped while loading.
    pub dropped_triangles: usize,
    /// The forced patch size, or the most common class size.
    pub patch_size: u32,
    /// Atlas texels.
    pub texels: usize,
    /// Fraction of texel-views observed (weight > 0).
    pub observed_fraction: f64,
    /// Separation kind of the views (`circular`, `linear`, `none`, or `mixed`).
    pub separation: String,
    /// Views with a parallel-polarizer photograph.
    pub parallel_views: usize,
    /// Diffuse gain per channel.
    pub gain: [f64; 3],
    /// Fraction of observed specular channel values that are negative.
    pub negative_specular_fraction: f64,
    /// Atlas texels per mean object pixel per view.
    pub texels_per_object_pixel: f64,
    /// Patch counts per size class.
    pub classes: Vec<ClassCount>,
}

/// Builds the summary; `mean_object_pixels` is the mean object pixel count per view.
pub fn summarize(capture: &Capture, unwrapped: &Unwrapped, mean_object_pixels: f64) -> Summary {
    let (width, height) = capture.image_size();
    let classes: Vec<ClassCount> = unwrapped
        .atlas
        .class_histogram()
        .into_iter()
        .map(|(size, patches)| ClassCount { size, patches })
        .collect();
    let patch_size = unwrapped.params.atlas.patch_size.unwrap_or_else(|| {
        classes
            .iter()
            .max_by_key(|c| (c.patches, std::cmp::Reverse(c.size)))
            .map(|c| c.size)
            .unwrap_or(0)
    });
    Summary {
        views: capture.views.len(),
        width,
        height,
        triangles: capture.mesh.triangles.len(),
        dropped_triangles: capture.mesh.dropped_degenerate,
        patch_size,
        texels: unwrapped.atlas.texel_count,
        observed_fraction: unwrapped.observed_fraction(),
        separation: capture
            .uniform_separation()
            .map_or("mixed", |k| k.name())
            .to_string(),
        parallel_views: capture
            .views
            .iter()
            .filter(|v| v.parallel.is_some())
            .count(),
        gain: capture.gain,
        negative_specular_fraction: unwrapped.negative_specular_fraction(),
        texels_per_object_pixel: if mean_object_pixels > 0.0 {
            unwrapped.atlas.texels_per_object_pixel(mean_object_pixels)
        } else {
            0.0
        },
        classes,
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "views                       {}", self.views)?;
        writeln!(
            f,
            "image size                  {} x {}",
            self.width, self.height
        )?;
        writeln!(
            f,
            "triangles                   {} ({} degenerate dropped)",
            self.triangles, self.dropped_triangles
        )?;
        let classes: Vec<String> = self
            .classes
            .iter()
            .map(|c| format!("{}x{}: {}", c.size, c.size, c.patches))
            .collect();
        writeln!(
            f,
            "patch size                  {} (patches {})",
            self.patch_size,
            classes.join(", ")
        )?;
        writeln!(f, "texels (capture mesh)       {}", self.texels)?;
        writeln!(
            f,
            "texels per object pixel     {:.2}",
            self.texels_per_object_pixel
        )?;
        writeln!(
            f,
            "observed texel-views        {:.1}%",
            100.0 * self.observed_fraction
        )?;
        let kind = match (self.separation.as_str(), self.parallel_views) {
            ("circular", _) => "circular (crossed circular polarizers)".to_string(),
            ("linear", 0) => "linear (crossed linear polarizers)".to_string(),
            ("linear", n) => {
                format!("linear (crossed linear polarizers; parallel in {n} views)")
            }
            ("none", _) => {
                "none (unfiltered only: build with --separation color or multiview)".to_string()
            }
            (other, _) => format!("{other} (views of different kinds)"),
        };
        writeln!(f, "separation                  {kind}")?;
        writeln!(
            f,
            "gain (r, g, b)              {:.4}, {:.4}, {:.4}",
            self.gain[0], self.gain[1], self.gain[2]
        )?;
        write!(
            f,
            "negative specular           {:.2}%",
            100.0 * self.negative_specular_fraction
        )
    }
}
