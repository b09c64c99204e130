//! Stage `read`, where a recording's bytes come from: a local file, or an
//! object in object storage read through [`remote`](super::remote).
//!
//! In: a path or URL. Out: a [`RecordingFile`] (`Read + Seek`) and its
//! length; the whole of a small file ([`read_small`]).

use std::{
    fs::File,
    io::{self, Read, Seek, SeekFrom},
    path::Path,
};

use super::remote::{self, RemoteReader};

/// The bytes of a recording file, local or remote.
#[derive(Debug)]
pub(crate) enum RecordingFile {
    /// A local file.
    Local(File),
    /// An object in object storage.
    Remote(RemoteReader),
}

impl RecordingFile {
    /// Opens `path` for reads here and there (a summary, indexed chunks).
    pub(crate) fn open(path: &Path) -> io::Result<Self> {
        if remote::is_remote(path) {
            RemoteReader::open(path).map(Self::Remote)
        } else {
            File::open(path).map(Self::Local)
        }
    }

    /// Opens `path` to read it through from the start.
    pub(crate) fn open_streaming(path: &Path) -> io::Result<Self> {
        if remote::is_remote(path) {
            RemoteReader::open_streaming(path).map(Self::Remote)
        } else {
            File::open(path).map(Self::Local)
        }
    }

    /// Fetches `ranges` of a remote object at once, ahead of reading them
    /// (nothing to do for a local file).
    pub(crate) fn prefetch(&self, ranges: &[std::ops::Range<u64>]) -> io::Result<()> {
        match self {
            Self::Local(_) => Ok(()),
            Self::Remote(reader) => reader.prefetch(ranges),
        }
    }

    /// Its length, bytes.
    pub(crate) fn len(&self) -> io::Result<u64> {
        match self {
            Self::Local(file) => Ok(file.metadata()?.len()),
            Self::Remote(reader) => Ok(reader.len()),
        }
    }
}

impl Read for RecordingFile {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Self::Local(file) => file.read(buf),
            Self::Remote(reader) => reader.read(buf),
        }
    }
}

impl Seek for RecordingFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        match self {
            Self::Local(file) => file.seek(to),
            Self::Remote(reader) => reader.seek(to),
        }
    }
}

/// The whole of a small file (a robot file, a returns file, a report), at a
/// local path or a URL.
pub fn read_small(path: &Path) -> io::Result<Vec<u8>> {
    if remote::is_remote(path) {
        remote::Location::parse(&path.to_string_lossy())?.get()
    } else {
        std::fs::read(path)
    }
}

/// [`read_small`] as text.
pub fn read_text(path: &Path) -> io::Result<String> {
    String::from_utf8(read_small(path)?).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}
