//! `wavetex fit DIR --dump OUT` (under construction).
