//! Record streaming under every reader in `read`: pulls an MCAP file through
//! the `mcap` crate's sans-io linear reader, a buffer at a time, and hands each
//! record (chunks decompressed) to a visitor.
//!
//! In: a path. Out: parsed [`mcap::records::Record`]s, in file order, and how
//! the file ended (complete, or cut off with the reason).

use std::{fs::File, io::Read, path::Path};

use mcap::{
    McapError,
    records::Record,
    sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions},
};

use super::ReadError;

/// Whether the visitor wants more records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Flow {
    /// Go on with the next record.
    Continue,
    /// Stop reading; the file's remainder is not looked at.
    Stop,
}

/// Where a damaged recording stopped being readable.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Cut {
    /// Bytes of the file read before the problem was found.
    pub offset: u64,
    /// What was wrong there.
    pub reason: String,
}

/// How a scan ended.
#[derive(Debug, Clone, Default)]
pub(crate) struct ScanEnd {
    /// Bytes of the file read.
    pub bytes_read: u64,
    /// Set when the file ended early or held a record that could not be read.
    pub cut: Option<Cut>,
}

/// Streams every record of the MCAP file at `path` to `visit`.
///
/// A file that does not start with the MCAP magic is an error. A problem later
/// in the file (truncation, a corrupt record) ends the scan and is returned in
/// [`ScanEnd::cut`]: every record before it has been visited.
pub(crate) fn scan_records<E: From<ReadError>>(
    path: &Path,
    mut visit: impl FnMut(Record<'_>) -> Result<Flow, E>,
) -> Result<ScanEnd, E> {
    let io_error = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = File::open(path).map_err(io_error)?;
    let options = LinearReaderOptions::default()
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(1 << 32);
    let mut reader = LinearReader::new_with_options(options);
    let mut end = ScanEnd::default();
    let mut records_seen = 0_u64;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(event) => event,
            Err(error) => {
                if records_seen == 0 {
                    return Err(first_record_error(path, end.bytes_read, error).into());
                }
                end.cut = Some(Cut {
                    offset: end.bytes_read,
                    reason: describe(&error),
                });
                return Ok(end);
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let read = loop {
                    match file.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(io_error(e).into()),
                    }
                };
                end.bytes_read += read as u64;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => {
                records_seen += 1;
                let record = match mcap::parse_record(opcode, data) {
                    Ok(record) => record,
                    Err(error) => {
                        end.cut = Some(Cut {
                            offset: end.bytes_read,
                            reason: format!(
                                "record with opcode {opcode:#04x}: {}",
                                describe(&error)
                            ),
                        });
                        return Ok(end);
                    }
                };
                if visit(record)? == Flow::Stop {
                    return Ok(end);
                }
            }
        }
    }
    Ok(end)
}

fn first_record_error(path: &Path, bytes_read: u64, error: McapError) -> ReadError {
    match error {
        McapError::BadMagic | McapError::UnexpectedEof if bytes_read < 8 => ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: if bytes_read == 0 {
                "the file is empty".to_string()
            } else {
                "it does not start with the MCAP magic bytes".to_string()
            },
        },
        McapError::BadMagic => ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: "it does not start with the MCAP magic bytes".to_string(),
        },
        other => ReadError::Mcap {
            path: path.to_path_buf(),
            offset: bytes_read,
            reason: describe(&other),
        },
    }
}

fn describe(error: &McapError) -> String {
    match error {
        McapError::UnexpectedEof => {
            "the file ends in the middle of a record (unfinished recording?)".into()
        }
        McapError::UnexpectedEoc => "a chunk ends in the middle of a record".into(),
        other => other.to_string(),
    }
}
