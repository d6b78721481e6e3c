//! [`TexelViews`]: the one layout of per-texel, per-view values from unwrapping to the coders.
//!
//! View-major (`data[view * n_texels + texel]`): unwrapping solves one view at a time and writes
//! whole rows; the reflectance fit, the residual and the renderer read whole views; the coders'
//! per-texel view sequences are strided reads of it (the surface layout transforms them per
//! texel; the patch layout gathers one patch block at a time).

/// Values of every texel in every view: `data[view * n_texels + texel]`, linear RGB.
#[derive(Debug, Clone, PartialEq)]
pub struct TexelViews {
    /// Number of views.
    pub n_views: usize,
    /// Number of texels.
    pub n_texels: usize,
    /// The values, view-major.
    pub data: Vec<[f32; 3]>,
}

impl TexelViews {
    /// All zeros.
    pub fn zeros(n_views: usize, n_texels: usize) -> Self {
        Self {
            n_views,
            n_texels,
            data: vec![[0.0; 3]; n_views * n_texels],
        }
    }
    /// Flat index of `(view, texel)`.
    pub fn index(&self, view: usize, texel: usize) -> usize {
        view * self.n_texels + texel
    }
    /// Value of `texel` in `view`.
    pub fn get(&self, view: usize, texel: usize) -> [f32; 3] {
        self.data[view * self.n_texels + texel]
    }
    /// Values of `view`.
    pub fn view(&self, view: usize) -> &[[f32; 3]] {
        &self.data[view * self.n_texels..(view + 1) * self.n_texels]
    }
    /// Values of `view`, mutable.
    pub fn view_mut(&mut self, view: usize) -> &mut [[f32; 3]] {
        &mut self.data[view * self.n_texels..(view + 1) * self.n_texels]
    }
}
