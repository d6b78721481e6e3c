//! wavetex-reflectance (under construction).
