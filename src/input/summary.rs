//! What a recording holds, from one streaming pass: channels, metadata,
//! attachments, time span; and where its files are (one MCAP file, or the
//! files a rosbag2 folder's `metadata.yaml` lists, in order).
//!
//! In: paths. Out: [`RecordingSummary`]s, the recordings under folders, and
//! every record of a recording for copying.

use std::{
    collections::{BTreeMap, BTreeSet, HashMap},
    path::{Path, PathBuf},
};

use mcap::records::Record;

use super::{
    ReadError, Result,
    ros2::{self, BagInfo},
    scan::{Cut, Flow, scan_records},
    select::ChannelKind,
};

/// Name of the file that makes a folder a rosbag2 recording.
pub const ROSBAG2_METADATA: &str = "metadata.yaml";

/// One channel of a recording and what it holds. Channels of the files of
/// a rosbag2 folder with the same topic, schema and encodings are one.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelSummary {
    /// Channel id in the (first) file.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Schema name; empty for schemaless channels.
    pub schema_name: String,
    /// Schema encoding; empty for schemaless channels.
    pub schema_encoding: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages on the channel.
    pub message_count: u64,
    /// Log time of the channel's first message, ns.
    pub first_log_time_ns: Option<u64>,
    /// Log time of the channel's last message, ns.
    pub last_log_time_ns: Option<u64>,
}

impl ChannelSummary {
    /// Messages per second over the channel's log-time span, if it has one.
    pub fn rate_hz(&self) -> Option<f64> {
        let (first, last) = (self.first_log_time_ns?, self.last_log_time_ns?);
        (self.message_count > 1 && last > first)
            .then(|| (self.message_count - 1) as f64 / ((last - first) as f64 * 1e-9))
    }

    /// `topic (schema, message encoding)`, for messages: what a channel is
    /// and how it is encoded, so that one umbmark cannot read says why.
    pub fn label(&self) -> String {
        let schema = if self.schema_name.is_empty() {
            "no schema"
        } else {
            &self.schema_name
        };
        let encoding = if self.message_encoding.is_empty() {
            "no message encoding"
        } else {
            &self.message_encoding
        };
        format!("{} ({schema}, {encoding})", self.topic)
    }

    /// How umbmark would decode the channel, if it can.
    pub fn kind(&self) -> Option<ChannelKind> {
        ChannelKind::of(
            &self.schema_name,
            &self.schema_encoding,
            &self.message_encoding,
        )
    }
}

/// An attachment of a recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AttachmentSummary {
    /// Attachment name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Size in bytes.
    pub size_bytes: u64,
    /// Log time, ns.
    pub log_time_ns: u64,
}

/// What a recording holds, from one streaming pass over it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordingSummary {
    /// The recording, as given (a file or a rosbag2 folder).
    pub path: PathBuf,
    /// Its MCAP files, in order.
    pub files: Vec<PathBuf>,
    /// What the rosbag2 `metadata.yaml` says, for a bag folder.
    pub bag: Option<BagInfo>,
    /// Header profile (of the first file).
    pub profile: String,
    /// Header library (of the first file).
    pub library: String,
    /// Channels, by first appearance.
    pub channels: Vec<ChannelSummary>,
    /// Metadata records in file order: name and key/value pairs.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Attachments in file order.
    pub attachments: Vec<AttachmentSummary>,
    /// Messages in the recording.
    pub message_count: u64,
    /// Earliest message log time, ns.
    pub start_time_ns: Option<u64>,
    /// Latest message log time, ns.
    pub end_time_ns: Option<u64>,
    /// Bytes read.
    pub bytes_read: u64,
    /// Set when a file is damaged or unfinished: where reading stopped.
    pub cut: Option<Cut>,
    /// Chunks skipped because they were corrupt.
    pub corrupt_chunks: Vec<Cut>,
    /// Per file, its chunk index and channels when its summary section has
    /// them (`None` for a file read without one): which chunks need not be
    /// opened, and what lets the chunks of the wanted channels be read
    /// apart and decoded in parallel.
    #[serde(skip)]
    pub(crate) indexes: Vec<Option<super::chunks::FileIndex>>,
}

impl RecordingSummary {
    /// A summary of nothing yet.
    pub(super) fn empty(path: &Path, files: Vec<PathBuf>, bag: Option<BagInfo>) -> Self {
        Self {
            path: path.to_path_buf(),
            files,
            bag,
            profile: String::new(),
            library: String::new(),
            channels: Vec::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            message_count: 0,
            start_time_ns: None,
            end_time_ns: None,
            bytes_read: 0,
            cut: None,
            corrupt_chunks: Vec::new(),
            indexes: Vec::new(),
        }
    }

    /// Whether file `file`'s index says the chunk at `offset` holds no
    /// message on a topic that is `wanted` (so it need not be opened).
    pub(crate) fn chunk_lacks(
        &self,
        file: usize,
        offset: u64,
        wanted: impl Fn(&str) -> bool,
    ) -> bool {
        self.indexes
            .get(file)
            .and_then(Option::as_ref)
            .is_some_and(|index| index.chunk_lacks(offset, wanted))
    }

    /// The key/value pairs of the last metadata record named `name`.
    pub fn metadata_record(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .rev()
            .find(|(record_name, _)| record_name == name)
            .map(|(_, values)| values)
    }
}

/// The MCAP files of a recording: the file itself, or the files a rosbag2
/// folder's `metadata.yaml` lists (with what it says).
pub fn recording_files(path: &Path) -> Result<(Vec<PathBuf>, Option<BagInfo>)> {
    if !path.is_dir() {
        return Ok((vec![path.to_path_buf()], None));
    }
    let metadata = path.join(ROSBAG2_METADATA);
    let text = std::fs::read_to_string(&metadata).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => ReadError::NoRecordings {
            path: path.to_path_buf(),
        },
        _ => ReadError::Io {
            path: metadata.clone(),
            source,
        },
    })?;
    let info = ros2::bag_info(path, &text).map_err(|reason| ReadError::Bag {
        path: metadata,
        reason,
    })?;
    Ok((info.files.clone(), Some(info)))
}

/// The recordings among `paths`: files as given; folders searched
/// recursively for `*.mcap` files, a folder holding a rosbag2
/// `metadata.yaml` being one recording. Each folder's finds are sorted by
/// path; a folder without any is an error.
pub fn find_recordings(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut found: Vec<PathBuf> = Vec::new();
    for path in paths {
        if super::remote::is_remote(path) {
            found.extend(find_remote(path)?);
            continue;
        }
        let metadata = std::fs::metadata(path).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if !metadata.is_dir() || path.join(ROSBAG2_METADATA).is_file() {
            found.push(path.clone());
            continue;
        }
        let mut in_folder = Vec::new();
        let mut walk = walkdir::WalkDir::new(path).sort_by_file_name().into_iter();
        while let Some(entry) = walk.next() {
            let entry = entry.map_err(|e| ReadError::Io {
                path: e.path().map_or_else(|| path.clone(), Path::to_path_buf),
                source: e
                    .into_io_error()
                    .unwrap_or_else(|| std::io::Error::other("walk failed")),
            })?;
            let is_dir = entry.file_type().is_dir();
            if is_dir && entry.depth() > 0 && entry.path().join(ROSBAG2_METADATA).is_file() {
                in_folder.push(entry.path().to_path_buf());
                walk.skip_current_dir();
            } else if !is_dir && is_recording_file(entry.path()) {
                in_folder.push(entry.path().to_path_buf());
            }
        }
        if in_folder.is_empty() {
            return Err(ReadError::NoRecordings { path: path.clone() });
        }
        found.extend(in_folder);
    }
    let mut seen = BTreeSet::new();
    found.retain(|p| seen.insert(p.clone()));
    Ok(found)
}

/// The recordings at a URL: the object itself when its name is a
/// recording's, else the recordings under it as a prefix (`s3://bucket/bags/`).
fn find_remote(url: &Path) -> Result<Vec<PathBuf>> {
    if is_recording_file(url) {
        return Ok(vec![url.to_path_buf()]);
    }
    let io = |source| ReadError::Io {
        path: url.to_path_buf(),
        source,
    };
    let text = url.to_string_lossy();
    let prefix = format!("{}/", text.trim_end_matches('/'));
    let location = super::remote::Location::parse(&prefix).map_err(io)?;
    let found: Vec<PathBuf> = location
        .list(&RECORDING_SUFFIXES)
        .map_err(io)?
        .into_iter()
        .map(PathBuf::from)
        .collect();
    if found.is_empty() {
        return Err(ReadError::NoRecordings {
            path: url.to_path_buf(),
        });
    }
    Ok(found)
}

/// File names umbmark takes for MCAP files in folders: `*.mcap`, and
/// rosbag2's file-compressed `*.mcap.zstd` (or `.zst`).
const RECORDING_SUFFIXES: [&str; 3] = [".mcap", ".mcap.zstd", ".mcap.zst"];

fn is_recording_file(path: &Path) -> bool {
    path.file_name()
        .map(|n| n.to_string_lossy())
        .is_some_and(|n| RECORDING_SUFFIXES.iter().any(|s| n.ends_with(s)))
}

/// The name of a recording without its suffix: `run` of `run.mcap`,
/// `run.mcap.zstd` or a rosbag2 folder `run`.
pub fn recording_stem(path: &Path) -> String {
    let name = path.file_name().map_or_else(
        || "recording".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    RECORDING_SUFFIXES
        .iter()
        .rev()
        .find_map(|s| name.strip_suffix(s).filter(|stem| !stem.is_empty()))
        .map(str::to_string)
        .unwrap_or_else(|| {
            path.file_stem()
                .map_or(name.clone(), |s| s.to_string_lossy().into_owned())
        })
}

/// What a damaged recording could not give: where a file stopped being
/// readable, and the corrupt chunks skipped.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Damage {
    /// The first cut.
    pub cut: Option<Cut>,
    /// The corrupt chunks.
    pub corrupt_chunks: Vec<Cut>,
}

impl Damage {
    /// Whether nothing was lost.
    pub fn is_empty(&self) -> bool {
        self.cut.is_none() && self.corrupt_chunks.is_empty()
    }

    /// One line per problem.
    pub fn describe(&self) -> Vec<String> {
        self.cut
            .iter()
            .chain(&self.corrupt_chunks)
            .map(|c| format!("{} at byte {}: {}", c.file.display(), c.offset, c.reason))
            .collect()
    }
}

/// Streams every record of every file of the recording, chunks opened, to
/// `visit` with the file's index: for copying a recording. Returns what a
/// damaged file could not give (the files after it are still read).
pub fn for_each_record<E: From<ReadError>>(
    path: &Path,
    mut visit: impl FnMut(usize, Record<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<Damage, E> {
    let (files, _) = recording_files(path)?;
    let mut damage = Damage::default();
    for (index, file) in files.iter().enumerate() {
        let end = scan_records(file, |record| visit(index, record).map(|()| Flow::Continue))?;
        damage.cut = damage.cut.take().or(end.cut);
        damage.corrupt_chunks.extend(end.corrupt_chunks);
    }
    Ok(damage)
}

/// Reads the whole recording once and says what it holds.
pub fn summarize(path: &Path) -> Result<RecordingSummary> {
    let (files, bag) = recording_files(path)?;
    let mut summary = RecordingSummary::empty(path, files.clone(), bag);
    summary.indexes = vec![None; files.len()];
    // Channels are one across files when topic, schema and encodings agree.
    type Content = (String, String, String, String);
    let mut by_content: HashMap<Content, usize> = HashMap::new();
    for (index, file) in files.iter().enumerate() {
        let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
        let mut channels: HashMap<u16, usize> = HashMap::new();
        let end = scan_records(file, |record| {
            match record {
                Record::Header(header) if index == 0 => {
                    summary.profile = header.profile;
                    summary.library = header.library;
                }
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                Record::Channel(channel) => {
                    let (schema_name, schema_encoding) =
                        schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                    let content = (
                        channel.topic.clone(),
                        schema_name.clone(),
                        schema_encoding.clone(),
                        channel.message_encoding.clone(),
                    );
                    let at = *by_content.entry(content).or_insert_with(|| {
                        summary.channels.push(ChannelSummary {
                            id: channel.id,
                            topic: channel.topic,
                            schema_name,
                            schema_encoding,
                            message_encoding: channel.message_encoding,
                            message_count: 0,
                            first_log_time_ns: None,
                            last_log_time_ns: None,
                        });
                        summary.channels.len() - 1
                    });
                    channels.insert(channel.id, at);
                }
                Record::Message { header, .. } => {
                    summary.message_count += 1;
                    let t = header.log_time;
                    summary.start_time_ns = Some(summary.start_time_ns.map_or(t, |s| s.min(t)));
                    summary.end_time_ns = Some(summary.end_time_ns.map_or(t, |e| e.max(t)));
                    if let Some(&at) = channels.get(&header.channel_id) {
                        let channel = &mut summary.channels[at];
                        channel.message_count += 1;
                        channel.first_log_time_ns =
                            Some(channel.first_log_time_ns.map_or(t, |s| s.min(t)));
                        channel.last_log_time_ns =
                            Some(channel.last_log_time_ns.map_or(t, |e| e.max(t)));
                    }
                }
                Record::Metadata(metadata) => {
                    summary.metadata.push((metadata.name, metadata.metadata))
                }
                Record::Attachment { header, data, .. } => {
                    summary.attachments.push(AttachmentSummary {
                        name: header.name,
                        media_type: header.media_type,
                        size_bytes: data.len() as u64,
                        log_time_ns: header.log_time,
                    })
                }
                _ => {}
            }
            Ok::<_, ReadError>(Flow::Continue)
        })?;
        summary.bytes_read += end.bytes_read;
        summary.cut = summary.cut.take().or(end.cut);
        summary.corrupt_chunks.extend(end.corrupt_chunks);
    }
    Ok(summary)
}

/// What a file's summary section says, when it has one that lists its
/// schemas and channels.
struct IndexedFile {
    summary: mcap::Summary,
    metadata: Vec<(String, BTreeMap<String, String>)>,
}

/// Reads the summary section of `file` (seeking; nothing else is read) and
/// the metadata records it indexes.
fn read_indexed(file: &Path) -> Option<IndexedFile> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek, SeekFrom};
    let mut handle = super::file::RecordingFile::open(file).ok()?;
    let size = handle.len().ok()?;
    let options = SummaryReaderOptions::default()
        .with_file_size(size)
        .with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX));
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let read = handle.read(reader.insert(need)).ok()?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = handle.seek(to).ok()?;
                reader.notify_seeked(at);
            }
        }
    }
    let summary = reader.finish()?;
    // Without statistics or channels the summary cannot stand in for a pass.
    let stats = summary.stats.as_ref()?;
    if summary.channels.len() as u32 != stats.channel_count {
        return None;
    }
    let mut metadata = Vec::new();
    let mut indexes = summary.metadata_indexes.clone();
    indexes.sort_by_key(|m| m.offset);
    for index in &indexes {
        let length = usize::try_from(index.length)
            .ok()
            .filter(|&l| l as u64 <= size)?;
        let mut record = vec![0; length];
        handle.seek(SeekFrom::Start(index.offset)).ok()?;
        handle.read_exact(&mut record).ok()?;
        let (opcode, body) = (record[0], record.get(9..)?);
        match mcap::parse_record(opcode, body).ok()? {
            Record::Metadata(m) => metadata.push((m.name, m.metadata)),
            _ => return None,
        }
    }
    if metadata.len() as u32 != stats.metadata_count {
        return None;
    }
    Some(IndexedFile { summary, metadata })
}

/// What a recording holds, from the summary sections of its files when they
/// have them (a few seeks), else from a pass over the recording. Per-channel
/// log-time spans are not known from a summary; `umbmark info` uses
/// [`summarize`].
pub fn quick_summary(path: &Path) -> Result<RecordingSummary> {
    let (files, bag) = recording_files(path)?;
    let indexed: Option<Vec<IndexedFile>> = files.iter().map(|f| read_indexed(f)).collect();
    let Some(indexed) = indexed else {
        return summarize(path);
    };
    let mut summary = RecordingSummary::empty(path, files.clone(), bag);
    // The header is the first record: reading it costs one small read.
    scan_records(&files[0], |record| {
        if let Record::Header(header) = record {
            summary.profile = header.profile;
            summary.library = header.library;
        }
        Ok::<_, ReadError>(Flow::Stop)
    })?;
    type Content = (String, String, String, String);
    let mut by_content: HashMap<Content, usize> = HashMap::new();
    for file in indexed {
        let stats = file.summary.stats.clone().unwrap_or_default();
        if stats.message_count > 0 {
            summary.message_count += stats.message_count;
            let (a, b) = (stats.message_start_time, stats.message_end_time);
            summary.start_time_ns = Some(summary.start_time_ns.map_or(a, |s| s.min(a)));
            summary.end_time_ns = Some(summary.end_time_ns.map_or(b, |e| e.max(b)));
        }
        let mut ids: Vec<_> = file.summary.channels.keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            let channel = &file.summary.channels[&id];
            let (schema_name, schema_encoding) = channel
                .schema
                .as_ref()
                .map(|s| (s.name.clone(), s.encoding.clone()))
                .unwrap_or_default();
            let content = (
                channel.topic.clone(),
                schema_name.clone(),
                schema_encoding.clone(),
                channel.message_encoding.clone(),
            );
            let count = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
            let at = *by_content.entry(content).or_insert_with(|| {
                summary.channels.push(ChannelSummary {
                    id,
                    topic: channel.topic.clone(),
                    schema_name,
                    schema_encoding,
                    message_encoding: channel.message_encoding.clone(),
                    message_count: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                });
                summary.channels.len() - 1
            });
            summary.channels[at].message_count += count;
        }
        summary
            .indexes
            .push(super::chunks::FileIndex::of(&file.summary));
        summary.metadata.extend(file.metadata);
        summary
            .attachments
            .extend(
                file.summary
                    .attachment_indexes
                    .iter()
                    .map(|a| AttachmentSummary {
                        name: a.name.clone(),
                        media_type: a.media_type.clone(),
                        size_bytes: a.data_size,
                        log_time_ns: a.log_time,
                    }),
            );
    }
    Ok(summary)
}
