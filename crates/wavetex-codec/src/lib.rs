//! wavetex-codec (under construction).
