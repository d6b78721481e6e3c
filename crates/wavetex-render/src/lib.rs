//! wavetex-render (under construction).
