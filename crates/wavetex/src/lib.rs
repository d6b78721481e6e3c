//! wavetex facade (under construction).
