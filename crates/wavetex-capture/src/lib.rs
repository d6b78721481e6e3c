//! wavetex-capture (under construction).
