//! umbmark calibrates the odometry of differential-drive robots from MCAP
//! recordings of the UMBmark test (Borenstein & Feng, 1996).
//!
//! The pipeline, one module per stage (`ARCHITECTURE.md` has them all):
//!
//! ```text
//! input  ->  odometry, laps  ->  calibrate  ->  report
//! (MCAP in)                      |             \-> output (files, MCAP out)
//!                                recording -> assemble -> UMBmark -> read back -> figures
//! ```
//!
//! [`calibrate::calibrate`] runs the stages over the recordings of one run;
//! [`batch`] runs batches of runs; [`simulate`] makes recordings with known
//! truth.
//!
//! ```
//! use umbmark::calibrate::umbmark::{Figures, ReturnError};
//!
//! // Centres of gravity of the first test vector (L = 4 m, b = 0.34 m).
//! let at = |x_m, y_m| ReturnError { x_m, y_m, theta_rad: 0.0 };
//! let figures = Figures::compute(&[at(-0.209948, -0.230509)], &[at(-0.031341, 0.031342)], 4.0, 0.34);
//! assert!((figures.e_d - 1.000949).abs() < 1e-6);
//! assert!((figures.e_b - 1.009694).abs() < 1e-6);
//! ```
#![warn(missing_docs)]

pub mod batch;
pub mod calibrate;
pub mod check;
pub mod config;
pub mod diagnostics;
pub mod fleet;
pub mod input;
pub mod interrupt;
pub mod laps;
pub mod math;
pub mod odometry;
pub mod output;
pub mod report;
pub mod samples;
pub mod simulate;

/// Transport types generated from `schemas/` (protobuf). Converted to
/// [`samples`] types at the edge, in `read` and `write`.
#[allow(missing_docs)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/umbmark.rs"));
}
