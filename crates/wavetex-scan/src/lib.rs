//! Geometry acquisition for wavetex (the paper's section 2): range scans of an object on a
//! turntable are aligned into one frame ([`mod@align`]), and the colour camera is calibrated from
//! checkerboard photographs ([`calibrate`]).
//!
//! Inputs are the `wavetex-scans/1` set (`scans.json` + PLY point clouds, [`io`]) and a
//! calibration set (`calib.json` + board images). Results are written in the same schema
//! (`sensor_to_world` filled in) and as a camera JSON.

pub mod align;
pub mod calibrate;
pub mod error;
pub mod io;
pub mod kdtree;
pub mod merge;
pub mod relate;
pub mod simplify;
pub mod synth;
pub mod truth;

pub use align::{align, AlignParams, Alignment, ScanAlignment};
pub use error::{Result, ScanError};
pub use io::{Scan, ScansFile};
pub use kdtree::KdTree;
