//! Stage `output`: files out, each complete or absent. Every file is
//! written to a temporary file beside its destination and renamed into
//! place only when complete, so no partial output ever carries the final
//! name; no output may overwrite an input.
//!
//! In: rendered bytes, calibrations and the input recordings. Out: files:
//! [`write_file`] for reports and plots, [`mcap_copy`] for MCAP copies,
//! [`encode`] for the messages in them, [`annotated`] for the calibrated
//! copies of the inputs.

pub mod annotated;
pub mod encode;
pub mod mcap_copy;
mod odometry_stream;

use std::{
    fs,
    io::Write,
    path::{Path, PathBuf},
};

/// What can go wrong while writing.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum WriteError {
    /// A file or folder could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("cannot write MCAP {path}: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    /// The output would overwrite an input.
    #[error("refusing to write {path}: it is one of the inputs")]
    WouldOverwriteInput { path: PathBuf },
}

/// What can stop the outputs of a run.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum OutputError {
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// An input recording could not be read again for its copy.
    #[error(transparent)]
    Read(#[from] crate::input::ReadError),
    /// A lap's samples could not be read back.
    #[error(transparent)]
    Calibrate(#[from] crate::calibrate::CalibrateError),
    /// The wheel source gave no sample: a copy would have no odometry.
    #[error(
        "{}: no wheel sample could be read from {topic}{}; nothing was written",
        .path.display(),
        .reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default()
    )]
    NoWheelSamples {
        path: PathBuf,
        topic: String,
        /// What the skipped messages said, if any.
        reason: Option<String>,
    },
    /// A figure could not be drawn.
    #[error("cannot draw {figure}: {source}")]
    Render {
        /// The figure.
        figure: String,
        /// What the plotting library said.
        source: crate::report::plots::PlotError,
    },
}

/// The result of writing a run's outputs.
pub type OutputResult<T> = std::result::Result<T, OutputError>;

/// `pub type Result` of the write stage.
pub type Result<T> = std::result::Result<T, WriteError>;

/// A file being written: a temporary file in the destination's folder,
/// renamed to the destination by [`AtomicFile::commit`] and deleted if
/// dropped before.
pub struct AtomicFile {
    destination: PathBuf,
    temp: tempfile::NamedTempFile,
}

impl AtomicFile {
    /// Starts writing `destination`, creating its folder if needed.
    pub fn create(destination: &Path) -> Result<Self> {
        let io = |source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        };
        let folder = destination
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(folder).map_err(io)?;
        let name = destination
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".partial");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(fs::Permissions::from_mode(0o644));
        }
        let temp = builder.tempfile_in(folder).map_err(io)?;
        Ok(Self {
            destination: destination.to_path_buf(),
            temp,
        })
    }

    /// The file to write into.
    pub fn file(&mut self) -> &mut fs::File {
        self.temp.as_file_mut()
    }

    /// The final path.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Flushes the file to disk and renames it into place.
    pub fn commit(self) -> Result<PathBuf> {
        let io = |source| WriteError::Io {
            path: self.destination.clone(),
            source,
        };
        self.temp.as_file().sync_all().map_err(io)?;
        let destination = self.destination.clone();
        self.temp
            .persist(&destination)
            .map_err(|e| WriteError::Io {
                path: destination.clone(),
                source: e.error,
            })?;
        Ok(destination)
    }
}

/// Writes `bytes` to `destination` atomically.
pub fn write_file(destination: &Path, bytes: &[u8]) -> Result<PathBuf> {
    let mut file = AtomicFile::create(destination)?;
    file.file()
        .write_all(bytes)
        .map_err(|source| WriteError::Io {
            path: destination.to_path_buf(),
            source,
        })?;
    file.commit()
}

/// Refuses an output path that is one of the inputs (also through links).
pub fn refuse_input(output: &Path, inputs: &[PathBuf]) -> Result<()> {
    let canonical = |p: &Path| fs::canonicalize(p).ok();
    let out = canonical(output);
    for input in inputs {
        if input == output || (out.is_some() && canonical(input) == out) {
            return Err(WriteError::WouldOverwriteInput {
                path: output.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// The options of every MCAP file umbmark writes: chunked, zstd, full
/// summary and indexes, single-threaded compression (byte-identical output).
pub fn mcap_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(concat!("umbmark/", env!("CARGO_PKG_VERSION")))
}
