//! wavetex-wavelet (under construction).
