//! The integration tests, one binary: the command line, the library's
//! calibration on simulated, independent and real recordings, the MCAP
//! files umbmark writes, and damaged inputs. Shared set-up is in [`common`].

mod batch;
mod calibrate;
mod cli;
mod common;
mod drive;
mod exact;
mod faults;
mod fleet;
mod fuzz_regressions;
mod independent;
mod indexed_read;
mod properties;
mod real;
mod rest_to_rest;
mod returns;
mod ros2;
mod ros2_robot;
mod uncertainty;
mod write_back;
