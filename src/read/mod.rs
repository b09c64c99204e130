//! Stage `read`: MCAP recordings in, typed samples out.
//!
//! In: the path of an MCAP file. Out: a [`RecordingSummary`] (channels,
//! metadata, attachments; what `umbmark info` prints), the [`Selection`] of the
//! encoder and ground-truth channels, and a stream of [`Sample`]s from them.
//! This is the only stage that knows MCAP records and message encodings on
//! the input side; it streams, never loading a whole file.

mod protobuf;
mod scan;

use std::{
    collections::{BTreeMap, HashMap},
    fmt,
    path::{Path, PathBuf},
};

use mcap::records::Record;

pub use scan::Cut;
use scan::{Flow, scan_records};

use crate::samples::Sample;

/// Schema name of the wheel-encoder messages of umbmark's input contract.
pub const WHEEL_ENCODERS_SCHEMA: &str = "umbmark.WheelEncoders";
/// Schema name of the ground-truth messages of umbmark's input contract.
pub const POSE_IN_FRAME_SCHEMA: &str = "foxglove.PoseInFrame";

/// Topics umbmark writes start with this; they are never chosen as inputs
/// unless asked for by name.
pub const OWN_TOPIC_PREFIX: &str = "/umbmark/";

/// What can go wrong while reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is not an MCAP file at all.
    #[error("{path} is not an MCAP file: {reason}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Why not.
        reason: String,
    },
    /// The file's first records could not be read.
    #[error("{path}: unreadable MCAP at byte {offset}: {reason}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Bytes read before the problem.
        offset: u64,
        /// What was wrong.
        reason: String,
    },
    /// No channel (or no channel on the requested topic) carries the role's schema.
    #[error("{path}: no {role} channel{}; channels in the file: {}", topic_note(.topic), list(.candidates))]
    NoChannel {
        /// The file.
        path: PathBuf,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The topic asked for, if any.
        topic: Option<String>,
        /// Every channel of the file, as `topic (schema)`.
        candidates: Vec<String>,
    },
    /// Several channels could serve the role and none was chosen.
    #[error("{path}: {} channels could be the {role} channel, choose one with {}: {}", .candidates.len(), .role.flag(), list(.candidates))]
    AmbiguousChannel {
        /// The file.
        path: PathBuf,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The matching channels, as `topic (schema)`.
        candidates: Vec<String>,
    },
    /// A folder given as input holds no recording.
    #[error(
        "{path}: no recordings in this folder (looked for *.mcap files and rosbag2 folders with metadata.yaml)"
    )]
    NoRecordings {
        /// The folder.
        path: PathBuf,
    },
    /// The requested topic exists but its schema is not one umbmark reads for the role.
    #[error(
        "{path}: topic {topic} has schema {schema:?}, which umbmark cannot read as {role} (expected {expected})"
    )]
    UnsupportedSchema {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name and message encoding.
        schema: String,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The schemas umbmark reads for the role.
        expected: &'static str,
    },
}

fn topic_note(topic: &Option<String>) -> String {
    topic
        .as_ref()
        .map(|t| format!(" on topic {t}"))
        .unwrap_or_default()
}

fn list(items: &[String]) -> String {
    if items.is_empty() {
        "none".to_string()
    } else {
        items.join(", ")
    }
}

/// `pub type Result` of the read stage.
pub type Result<T> = std::result::Result<T, ReadError>;

/// The part a channel plays for umbmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Wheel-encoder readings.
    WheelEncoder,
    /// Ground-truth poses.
    GroundTruth,
}

impl Role {
    fn flag(self) -> &'static str {
        match self {
            Role::WheelEncoder => "--encoders TOPIC",
            Role::GroundTruth => "--ground-truth TOPIC",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Role::WheelEncoder => "wheel-encoder",
            Role::GroundTruth => "ground-truth",
        })
    }
}

/// One channel of a recording and what it holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelSummary {
    /// Channel id in the file.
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

    fn label(&self) -> String {
        let schema = if self.schema_name.is_empty() {
            "no schema"
        } else {
            &self.schema_name
        };
        format!("{} ({schema})", self.topic)
    }

    fn kind(&self) -> Option<ChannelKind> {
        match (
            self.schema_name.as_str(),
            self.schema_encoding.as_str(),
            self.message_encoding.as_str(),
        ) {
            (WHEEL_ENCODERS_SCHEMA, "protobuf", "protobuf") => Some(ChannelKind::WheelEncoders),
            (POSE_IN_FRAME_SCHEMA, "protobuf", "protobuf") => Some(ChannelKind::PoseInFrame),
            _ => None,
        }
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
    /// The file.
    pub path: PathBuf,
    /// Header profile.
    pub profile: String,
    /// Header library.
    pub library: String,
    /// Channels, by id.
    pub channels: Vec<ChannelSummary>,
    /// Ids of the schemas, ascending.
    pub schema_ids: Vec<u16>,
    /// Metadata records in file order: name and key/value pairs.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Attachments in file order.
    pub attachments: Vec<AttachmentSummary>,
    /// Messages in the file.
    pub message_count: u64,
    /// Earliest message log time, ns.
    pub start_time_ns: Option<u64>,
    /// Latest message log time, ns.
    pub end_time_ns: Option<u64>,
    /// Bytes of the file read.
    pub bytes_read: u64,
    /// Set when the file is damaged or unfinished: where reading stopped.
    pub cut: Option<Cut>,
}

impl RecordingSummary {
    /// The key/value pairs of the last metadata record named `name`.
    pub fn metadata_record(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .rev()
            .find(|(record_name, _)| record_name == name)
            .map(|(_, values)| values)
    }
}

/// Name of the file that makes a folder a rosbag2 recording.
pub const ROSBAG2_METADATA: &str = "metadata.yaml";

/// The recordings among `paths`: files as given; folders searched
/// recursively for `*.mcap` files, a folder holding a rosbag2
/// `metadata.yaml` being one recording. Each folder's finds are sorted by
/// path; a folder without any is an error.
pub fn find_recordings(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut found: Vec<PathBuf> = Vec::new();
    for path in paths {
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
            } else if !is_dir && entry.path().extension().is_some_and(|e| e == "mcap") {
                in_folder.push(entry.path().to_path_buf());
            }
        }
        if in_folder.is_empty() {
            return Err(ReadError::NoRecordings { path: path.clone() });
        }
        found.extend(in_folder);
    }
    let mut seen = std::collections::BTreeSet::new();
    found.retain(|p| seen.insert(p.clone()));
    Ok(found)
}

/// Reads the whole recording once and says what it holds.
pub fn summarize(path: &Path) -> Result<RecordingSummary> {
    let mut summary = RecordingSummary {
        path: path.to_path_buf(),
        profile: String::new(),
        library: String::new(),
        channels: Vec::new(),
        schema_ids: Vec::new(),
        metadata: Vec::new(),
        attachments: Vec::new(),
        message_count: 0,
        start_time_ns: None,
        end_time_ns: None,
        bytes_read: 0,
        cut: None,
    };
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    let end = scan_records(path, |record| {
        match record {
            Record::Header(header) => {
                summary.profile = header.profile;
                summary.library = header.library;
            }
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(channel) => {
                let (schema_name, schema_encoding) =
                    schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                channels.entry(channel.id).or_insert(ChannelSummary {
                    id: channel.id,
                    topic: channel.topic,
                    schema_name,
                    schema_encoding,
                    message_encoding: channel.message_encoding,
                    message_count: 0,
                    first_log_time_ns: None,
                    last_log_time_ns: None,
                });
            }
            Record::Message { header, .. } => {
                summary.message_count += 1;
                let t = header.log_time;
                summary.start_time_ns = Some(summary.start_time_ns.map_or(t, |s| s.min(t)));
                summary.end_time_ns = Some(summary.end_time_ns.map_or(t, |e| e.max(t)));
                if let Some(channel) = channels.get_mut(&header.channel_id) {
                    channel.message_count += 1;
                    channel.first_log_time_ns =
                        Some(channel.first_log_time_ns.map_or(t, |s| s.min(t)));
                    channel.last_log_time_ns =
                        Some(channel.last_log_time_ns.map_or(t, |e| e.max(t)));
                }
            }
            Record::Metadata(metadata) => summary.metadata.push((metadata.name, metadata.metadata)),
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
        Ok(Flow::Continue)
    })?;
    summary.channels = channels.into_values().collect();
    summary.schema_ids = schemas.keys().copied().collect();
    summary.schema_ids.sort_unstable();
    summary.bytes_read = end.bytes_read;
    summary.cut = end.cut;
    Ok(summary)
}

/// Streams every record of the file, chunks opened, to `visit`: for
/// copying a recording. Returns where a damaged file stopped being readable.
pub fn for_each_record<E: From<ReadError>>(
    path: &Path,
    mut visit: impl FnMut(Record<'_>) -> std::result::Result<(), E>,
) -> std::result::Result<Option<Cut>, E> {
    let end = scan_records(path, |record| visit(record).map(|()| Flow::Continue))?;
    Ok(end.cut)
}

/// Decodes one message of a selected channel into a sample.
pub fn decode_sample(
    kind: ChannelKind,
    data: &[u8],
    log_time_ns: i64,
) -> std::result::Result<Sample, String> {
    protobuf::decode(kind, data, log_time_ns)
}

/// How a selected channel's messages are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelKind {
    /// `umbmark.WheelEncoders`, protobuf.
    WheelEncoders,
    /// `foxglove.PoseInFrame`, protobuf.
    PoseInFrame,
}

impl ChannelKind {
    fn role(self) -> Role {
        match self {
            ChannelKind::WheelEncoders => Role::WheelEncoder,
            ChannelKind::PoseInFrame => Role::GroundTruth,
        }
    }
}

/// A channel chosen for a role.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SelectedChannel {
    /// Topic name.
    pub topic: String,
    /// The channel ids on that topic (a file may declare a topic more than once).
    pub ids: Vec<u16>,
    /// How its messages decode.
    pub kind: ChannelKind,
}

/// The encoder and ground-truth channels a run reads.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Selection {
    /// The wheel-encoder channel.
    pub encoders: SelectedChannel,
    /// The ground-truth channel.
    pub ground_truth: SelectedChannel,
}

/// Which topics to use when a file holds several candidates.
#[derive(Debug, Clone, Default)]
pub struct SelectOptions {
    /// Topic of the wheel-encoder channel.
    pub encoders_topic: Option<String>,
    /// Topic of the ground-truth channel.
    pub ground_truth_topic: Option<String>,
}

/// Chooses the encoder and ground-truth channels of a recording.
pub fn select_channels(summary: &RecordingSummary, options: &SelectOptions) -> Result<Selection> {
    Ok(Selection {
        encoders: select_role(
            summary,
            Role::WheelEncoder,
            options.encoders_topic.as_deref(),
        )?,
        ground_truth: select_role(
            summary,
            Role::GroundTruth,
            options.ground_truth_topic.as_deref(),
        )?,
    })
}

/// Chooses the channel for one role: by topic when one is given, else the one
/// topic whose schema fits.
pub fn select_role(
    summary: &RecordingSummary,
    role: Role,
    topic: Option<&str>,
) -> Result<SelectedChannel> {
    let all = || summary.channels.iter().map(ChannelSummary::label).collect();
    let fits = |c: &&ChannelSummary| c.kind().is_some_and(|k| k.role() == role);
    let mut by_topic: BTreeMap<&str, Vec<&ChannelSummary>> = BTreeMap::new();
    match topic {
        Some(topic) => {
            let on_topic: Vec<_> = summary
                .channels
                .iter()
                .filter(|c| c.topic == topic)
                .collect();
            let Some(first) = on_topic.first() else {
                return Err(ReadError::NoChannel {
                    path: summary.path.clone(),
                    role,
                    topic: Some(topic.to_string()),
                    candidates: all(),
                });
            };
            if !on_topic.iter().any(fits) {
                return Err(ReadError::UnsupportedSchema {
                    path: summary.path.clone(),
                    topic: topic.to_string(),
                    schema: format!("{} / {}", first.schema_name, first.message_encoding),
                    role,
                    expected: match role {
                        Role::WheelEncoder => "umbmark.WheelEncoders (protobuf)",
                        Role::GroundTruth => "foxglove.PoseInFrame (protobuf)",
                    },
                });
            }
            by_topic.insert(topic, on_topic.into_iter().filter(|c| fits(c)).collect());
        }
        None => {
            // umbmark's own channels (in files it wrote) are never inputs.
            let ours = |c: &&ChannelSummary| c.topic.starts_with(OWN_TOPIC_PREFIX);
            for channel in summary.channels.iter().filter(fits).filter(|c| !ours(c)) {
                by_topic.entry(&channel.topic).or_default().push(channel);
            }
        }
    }
    let mut topics = by_topic.into_iter();
    match (topics.next(), topics.len()) {
        (None, _) => Err(ReadError::NoChannel {
            path: summary.path.clone(),
            role,
            topic: None,
            candidates: all(),
        }),
        (Some((topic, channels)), 0) => Ok(SelectedChannel {
            topic: topic.to_string(),
            ids: channels.iter().map(|c| c.id).collect(),
            kind: channels[0].kind().expect("filtered on kind"),
        }),
        (Some(first), _) => {
            let mut candidates: Vec<String> = first.1.iter().map(|c| c.label()).collect();
            candidates.extend(topics.flat_map(|(_, cs)| cs.into_iter().map(ChannelSummary::label)));
            Err(ReadError::AmbiguousChannel {
                path: summary.path.clone(),
                role,
                candidates,
            })
        }
    }
}

/// Counts of what a sample pass read and could not use.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SampleStats {
    /// Encoder messages decoded.
    pub encoder_messages: u64,
    /// Ground-truth messages decoded.
    pub pose_messages: u64,
    /// Messages on the selected channels that did not decode, skipped.
    pub undecodable_messages: u64,
    /// The first of those: what was wrong, with its log time.
    pub first_undecodable: Option<String>,
    /// Bytes of the file read.
    pub bytes_read: u64,
    /// Set when the file is damaged or unfinished: where reading stopped.
    pub cut: Option<Cut>,
    /// The world frame the ground truth is given in (of its first message).
    pub ground_truth_frame: Option<String>,
}

/// Streams the samples of the selected channels, in file order, to `on_sample`.
///
/// Messages on other channels are not decoded. A message on a selected
/// channel that does not decode is skipped and counted in the returned stats.
pub fn read_samples(
    path: &Path,
    selection: &Selection,
    mut on_sample: impl FnMut(Sample),
) -> Result<SampleStats> {
    let mut kinds: HashMap<u16, ChannelKind> = HashMap::new();
    for channel in [&selection.encoders, &selection.ground_truth] {
        for &id in &channel.ids {
            kinds.insert(id, channel.kind);
        }
    }
    let mut stats = SampleStats::default();
    let end = scan_records(path, |record| {
        let Record::Message { header, data } = record else {
            return Ok(Flow::Continue);
        };
        let Some(&kind) = kinds.get(&header.channel_id) else {
            return Ok(Flow::Continue);
        };
        let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
        match protobuf::decode(kind, &data, log_time_ns) {
            Ok(sample) => {
                match sample {
                    Sample::Encoder(_) => stats.encoder_messages += 1,
                    Sample::Pose(_) => {
                        stats.pose_messages += 1;
                        if stats.ground_truth_frame.is_none() {
                            stats.ground_truth_frame = protobuf::frame_id(kind, &data);
                        }
                    }
                }
                on_sample(sample);
            }
            Err(reason) => {
                stats.undecodable_messages += 1;
                if stats.first_undecodable.is_none() {
                    let topic = match kind.role() {
                        Role::WheelEncoder => &selection.encoders.topic,
                        Role::GroundTruth => &selection.ground_truth.topic,
                    };
                    stats.first_undecodable =
                        Some(format!("{topic} at log time {log_time_ns} ns: {reason}"));
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    stats.bytes_read = end.bytes_read;
    stats.cut = end.cut;
    Ok(stats)
}
