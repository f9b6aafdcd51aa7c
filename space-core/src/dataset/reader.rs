//! Reading episodes back, strictly or from a damaged file.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::op;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use super::chunk_guard::ChunkGuard;
use super::format::{self, EPISODE_SCHEMA_NAME, FORMAT_VERSION, STEP_SCHEMA_NAME};
use super::{Episode, EpisodeMeta, Step};
use crate::{Error, Result};

/// Bytes read from the file at a time.
const READ_BLOCK: usize = 1 << 20;

/// Largest record (or decompressed chunk) accepted when it exceeds the file
/// size: bounds what a corrupt length field can make the reader allocate.
/// Uncompressed records can never exceed the file, so only compressed chunks
/// of more than this (far above the writer's 1 MiB target) are refused.
const MIN_RECORD_LIMIT: u64 = 256 << 20;

/// What a channel carries, as far as this reader cares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ChannelKind {
    /// No channel with this id has been defined.
    Undefined,
    /// Typed steps.
    Step,
    /// Episode completion messages.
    Episode,
    /// Anything else (the pose channel, channels added by other tools): skipped.
    Other,
}

/// What a schema describes, as far as this reader cares.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SchemaKind {
    Step,
    Episode,
    Other,
}

/// The episode message as read.
#[derive(serde::Deserialize)]
struct EpisodeMessage {
    format_version: u32,
    step_count: u64,
    meta: EpisodeMeta,
}

/// Decoding state, kept apart from the MCAP reader so a record borrowed from
/// the reader can be handled while this is mutated.
#[derive(Default)]
struct State {
    schemas: HashMap<u16, SchemaKind>,
    /// Indexed by channel id.
    channels: Vec<ChannelKind>,
    /// Id and steps of the episode being read, if any step of it was seen.
    pending: Option<(u64, Vec<Step>)>,
    /// Capacity to reserve for the next episode's steps.
    last_len: usize,
    /// Ids of the complete episodes so far → their number in the file.
    ids: HashMap<u64, usize>,
    /// Complete episodes returned so far.
    complete: usize,
    /// Whether any record after the start magic was read.
    seen_record: bool,
}

/// Streams the episodes of a dataset, front to back, checking every CRC.
///
/// Yields each episode once its completion message has been read, and on
/// damage yields one error (naming the file, what is wrong and how many
/// episodes were complete before it) and then ends. Memory is bounded by one
/// episode plus one chunk, not by the file.
///
/// ```
/// use space_core::dataset::{write_episodes, Episode, EpisodeReader};
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("d.mcap");
/// let mut second = Episode::default();
/// second.meta.episode_id = 1; // ids are unique within a file
/// write_episodes(&path, &[Episode::default(), second]).unwrap();
/// let n = EpisodeReader::open(&path).unwrap().map(|e| e.unwrap()).count();
/// assert_eq!(n, 2);
/// ```
pub struct EpisodeReader {
    path: PathBuf,
    source: Box<dyn Read + Send>,
    file_len: u64,
    /// Bytes of the file handed to the MCAP reader so far.
    fed: u64,
    reader: LinearReader,
    /// Checks the records of uncompressed chunks before they are fed.
    guard: ChunkGuard,
    state: State,
    done: bool,
}

impl std::fmt::Debug for EpisodeReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EpisodeReader")
            .field("path", &self.path)
            .field("file_len", &self.file_len)
            .field("bytes_read", &self.fed)
            .field("episodes_read", &self.state.complete)
            .field("done", &self.done)
            .finish_non_exhaustive()
    }
}

/// A damaged-file-tolerant read: the complete episodes before any damage, and
/// the damage, if there was any.
#[derive(Debug)]
#[must_use = "the damage, if any, is in `error`"]
pub struct PartialRead {
    /// Every complete episode before the first damage (all of them when
    /// `error` is `None`), in file order.
    pub episodes: Vec<Episode>,
    /// What was wrong with the file, naming it; `None` when the file was intact.
    pub error: Option<Error>,
}

impl EpisodeReader {
    /// Opens a dataset for streaming. Fails only if the file cannot be opened
    /// or is empty; damage is reported by the iterator.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let file = File::open(&path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        Self::from_source(path, Box::new(file), file_len)
    }

    /// A reader over a dataset already in memory (received over the network,
    /// embedded, or read by other means), reporting errors under `name`.
    /// Fails only if `bytes` is empty; damage is reported by the iterator,
    /// exactly as for [`EpisodeReader::open`].
    ///
    /// ```
    /// use space_core::dataset::{write_episodes, Episode, EpisodeReader};
    /// let dir = tempfile::tempdir().unwrap();
    /// let path = dir.path().join("d.mcap");
    /// write_episodes(&path, &[Episode::default()]).unwrap();
    /// let bytes = std::fs::read(&path).unwrap();
    /// let reader = EpisodeReader::from_bytes("received.mcap", bytes).unwrap();
    /// assert_eq!(reader.map(|e| e.unwrap()).count(), 1);
    /// // Damage is reported under the given name.
    /// let err = EpisodeReader::from_bytes("junk.mcap", b"junk".to_vec())
    ///     .unwrap()
    ///     .next()
    ///     .unwrap()
    ///     .unwrap_err();
    /// assert!(err.to_string().contains("junk.mcap"));
    /// ```
    pub fn from_bytes(name: impl Into<PathBuf>, bytes: Vec<u8>) -> Result<Self> {
        let len = bytes.len() as u64;
        Self::from_source(name.into(), Box::new(std::io::Cursor::new(bytes)), len)
    }

    fn from_source(path: PathBuf, source: Box<dyn Read + Send>, file_len: u64) -> Result<Self> {
        if file_len == 0 {
            return Err(Error::Dataset {
                path,
                reason: "empty file (0 bytes), not an MCAP dataset".into(),
            });
        }
        let limit = file_len.max(MIN_RECORD_LIMIT);
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(usize::try_from(limit).unwrap_or(usize::MAX));
        Ok(Self {
            path,
            source,
            file_len,
            fed: 0,
            reader: LinearReader::new_with_options(options),
            state: State {
                schemas: HashMap::new(),
                channels: Vec::new(),
                pending: None,
                last_len: 0,
                complete: 0,
                seen_record: false,
                ids: HashMap::new(),
            },
            guard: ChunkGuard::default(),
            done: false,
        })
    }

    /// The dataset's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of complete episodes yielded so far.
    pub fn episodes_read(&self) -> usize {
        self.state.complete
    }

    /// An error naming the file, saying what is wrong and where.
    fn damage(&mut self, what: String) -> Error {
        self.done = true;
        Error::Dataset {
            path: self.path.clone(),
            reason: format!(
                "{what} (after {} complete episode{}; {} of {} bytes read)",
                self.state.complete,
                if self.state.complete == 1 { "" } else { "s" },
                self.fed,
                self.file_len
            ),
        }
    }

    fn describe(&self, e: &McapError) -> String {
        if let (Some(at), McapError::UnexpectedEof) = (self.guard.overrun, e) {
            // The reader was fed only the bytes before this record.
            return format!(
                "corrupt chunk: the record at byte {at} runs past the end of its chunk's records"
            );
        }
        match e {
            McapError::BadMagic if !self.state.seen_record => {
                if self.file_len < 8 {
                    format!("not an MCAP file ({} bytes, no MCAP magic)", self.file_len)
                } else {
                    "not an MCAP file (bad magic bytes)".into()
                }
            }
            McapError::BadMagic => "bad MCAP magic bytes at the end: corrupt footer".into(),
            McapError::UnexpectedEof if !self.state.seen_record => format!(
                "truncated or not an MCAP file: it ends ({} bytes) before its first record",
                self.file_len
            ),
            McapError::UnexpectedEof => "truncated: the file ends in the middle of a record".into(),
            McapError::BadChunkCrc { .. } => format!("corrupt chunk: {e}"),
            McapError::BadDataCrc { .. } => format!("corrupt data section: {e}"),
            McapError::BadSummaryCrc { .. } => format!("corrupt summary section: {e}"),
            McapError::BytesAfterEndMagic => {
                "unexpected bytes after the end of the MCAP file".into()
            }
            other => format!("corrupt MCAP structure: {other}"),
        }
    }

    /// Feeds the MCAP reader: a block of at least `need` bytes, or end of
    /// file when the file has fewer left than `need` (the record is cut off,
    /// and there is no point allocating for it).
    fn fill(&mut self, need: usize) -> std::io::Result<()> {
        let left = self.file_len - self.fed;
        if left == 0 || need as u64 > left || self.guard.overrun.is_some() {
            self.reader.notify_read(0);
            return Ok(());
        }
        let want = need
            .max(READ_BLOCK)
            .min(usize::try_from(left).unwrap_or(usize::MAX));
        let buf = &mut self.reader.insert(want)[..want];
        let mut got = 0;
        while got < want {
            match self.source.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        // Never hand over a chunk record that overruns its chunk: the reader
        // gets the bytes before it, then end of file.
        let got = self.guard.scan(&buf[..got]).unwrap_or(got);
        self.fed += got as u64;
        self.reader.notify_read(got);
        Ok(())
    }
}

/// The fields of a schema or channel record that this reader uses.
#[derive(Debug, PartialEq)]
enum Definition<'a> {
    Schema {
        id: u16,
        name: &'a str,
        encoding: &'a str,
    },
    Channel(ChannelDef<'a>),
}

/// A channel record's fields (its metadata is checked but not kept).
#[derive(Debug, PartialEq)]
struct ChannelDef<'a> {
    id: u16,
    schema_id: u16,
    topic: &'a str,
    message_encoding: &'a str,
}

/// Parses a schema or channel record, checking every length prefix against
/// the record before using it. (`mcap::parse_record` reserves whatever a
/// string's length prefix says first, so a corrupt prefix in a few-byte
/// record could make it allocate gigabytes.) Borrows from `data`; allocates
/// nothing.
fn parse_schema_or_channel(opcode: u8, data: &[u8]) -> std::result::Result<Definition<'_>, String> {
    struct Fields<'a>(&'a [u8]);
    impl<'a> Fields<'a> {
        fn take(&mut self, n: usize, what: &str) -> std::result::Result<&'a [u8], String> {
            if n > self.0.len() {
                return Err(format!(
                    "{what} needs {n} bytes but the record has {} left",
                    self.0.len()
                ));
            }
            let (head, rest) = self.0.split_at(n);
            self.0 = rest;
            Ok(head)
        }
        fn u16(&mut self, what: &str) -> std::result::Result<u16, String> {
            let b = self.take(2, what)?;
            Ok(u16::from_le_bytes([b[0], b[1]]))
        }
        /// A `uint32` length and that many bytes.
        fn prefixed(&mut self, what: &str) -> std::result::Result<&'a [u8], String> {
            let b = self.take(4, what)?;
            let len = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            self.take(usize::try_from(len).unwrap_or(usize::MAX), what)
        }
        fn string(&mut self, what: &str) -> std::result::Result<&'a str, String> {
            std::str::from_utf8(self.prefixed(what)?).map_err(|e| format!("{what}: {e}"))
        }
    }
    let mut f = Fields(data);
    if opcode == op::SCHEMA {
        let id = f.u16("schema id")?;
        let name = f.string("schema name")?;
        let encoding = f.string("schema encoding")?;
        f.prefixed("schema data")?;
        return Ok(Definition::Schema { id, name, encoding });
    }
    let id = f.u16("channel id")?;
    let schema_id = f.u16("channel schema id")?;
    let topic = f.string("channel topic")?;
    let message_encoding = f.string("channel message encoding")?;
    let mut metadata = Fields(f.prefixed("channel metadata")?);
    while !metadata.0.is_empty() {
        metadata.string("channel metadata key")?;
        metadata.string("channel metadata value")?;
    }
    Ok(Definition::Channel(ChannelDef {
        id,
        schema_id,
        topic,
        message_encoding,
    }))
}

impl State {
    fn record(&mut self, opcode: u8, data: &[u8]) -> std::result::Result<Option<Episode>, String> {
        self.seen_record = true;
        match opcode {
            op::MESSAGE => self.message(data),
            op::SCHEMA | op::CHANNEL => {
                let rec = parse_schema_or_channel(opcode, data)
                    .map_err(|e| format!("unreadable schema or channel record: {e}"))?;
                match rec {
                    Definition::Schema { id, name, encoding } => {
                        let kind = match name {
                            STEP_SCHEMA_NAME if encoding == "ros2msg" => SchemaKind::Step,
                            EPISODE_SCHEMA_NAME if encoding == "jsonschema" => SchemaKind::Episode,
                            STEP_SCHEMA_NAME | EPISODE_SCHEMA_NAME => {
                                return Err(format!(
                                    "schema {name} has unsupported encoding `{encoding}`"
                                ))
                            }
                            _ => SchemaKind::Other,
                        };
                        self.schemas.insert(id, kind);
                    }
                    Definition::Channel(c) => {
                        let schema = if c.schema_id == 0 {
                            SchemaKind::Other
                        } else {
                            *self.schemas.get(&c.schema_id).ok_or_else(|| {
                                format!(
                                    "channel {} (`{}`) refers to undefined schema {}",
                                    c.id, c.topic, c.schema_id
                                )
                            })?
                        };
                        let kind = match (schema, c.message_encoding) {
                            (SchemaKind::Step, "cdr") => ChannelKind::Step,
                            (SchemaKind::Episode, "json") => ChannelKind::Episode,
                            (SchemaKind::Other, _) => ChannelKind::Other,
                            (_, enc) => {
                                return Err(format!(
                                    "channel `{}` has unsupported message encoding `{enc}`",
                                    c.topic
                                ))
                            }
                        };
                        let id = usize::from(c.id);
                        if self.channels.len() <= id {
                            self.channels.resize(id + 1, ChannelKind::Undefined);
                        }
                        self.channels[id] = kind;
                    }
                }
                Ok(None)
            }
            // Header, chunk and summary records, indexes, attachments, metadata:
            // nothing for the episodes (CRCs were checked by the MCAP reader).
            op::HEADER..=op::DATA_END => Ok(None),
            // Private records (opcode 0x80 and up) may be skipped, as the MCAP
            // spec says; a skipped chunk would still be noticed by the
            // sequence numbers of steps and episodes.
            0x80.. => Ok(None),
            other => Err(format!(
                "unknown MCAP record opcode {other:#04x} (corrupt record header)"
            )),
        }
    }

    fn message(&mut self, data: &[u8]) -> std::result::Result<Option<Episode>, String> {
        // Message record: channel_id u16, sequence u32, log_time u64,
        // publish_time u64, then the payload. Parsed here rather than by
        // `mcap::parse_record`: this runs once per step.
        const HEADER: usize = 2 + 4 + 8 + 8;
        if data.len() < HEADER {
            return Err("message record shorter than its header".into());
        }
        let channel = u16::from_le_bytes([data[0], data[1]]);
        let sequence = u32::from_le_bytes([data[2], data[3], data[4], data[5]]);
        let payload = &data[HEADER..];
        match self
            .channels
            .get(usize::from(channel))
            .copied()
            .unwrap_or(ChannelKind::Undefined)
        {
            ChannelKind::Step => {
                let (id, step) = format::decode_step(payload).map_err(|e| {
                    let n = self.pending.as_ref().map_or(0, |p| p.1.len());
                    format!("undecodable step message (step {n} of the episode being read): {e}")
                })?;
                if let Some((pid, steps)) = &self.pending {
                    if *pid != id {
                        return Err(format!(
                            "a step of episode {id} follows {} steps of episode {pid}, which has no completion message",
                            steps.len()
                        ));
                    }
                }
                let expected = self.pending.as_ref().map_or(0, |p| p.1.len());
                if sequence as usize != expected {
                    return Err(format!(
                        "step {sequence} of episode {id} where step {expected} was expected (steps are missing)"
                    ));
                }
                match &mut self.pending {
                    Some((_, steps)) => steps.push(step),
                    None => {
                        let mut steps = Vec::with_capacity(self.last_len.max(1));
                        steps.push(step);
                        self.pending = Some((id, steps));
                    }
                }
                Ok(None)
            }
            ChannelKind::Episode => {
                let msg: EpisodeMessage = serde_json::from_slice(payload)
                    .map_err(|e| format!("undecodable episode message: {e}"))?;
                if msg.format_version > FORMAT_VERSION {
                    return Err(format!(
                        "episode message has format version {}, this reader knows up to {FORMAT_VERSION}",
                        msg.format_version
                    ));
                }
                let id = msg.meta.episode_id;
                if sequence != self.complete as u32 {
                    return Err(format!(
                        "episode {id} is number {sequence} in the file where number {} was expected (episodes are missing)",
                        self.complete
                    ));
                }
                let steps = match self.pending.take() {
                    None => Vec::new(),
                    Some((pid, steps)) if pid == id => steps,
                    Some((pid, steps)) => {
                        return Err(format!(
                            "completion message of episode {id} follows {} steps of episode {pid}",
                            steps.len()
                        ))
                    }
                };
                if steps.len() as u64 != msg.step_count {
                    return Err(format!(
                        "episode {id} has {} steps but its completion message says {}",
                        steps.len(),
                        msg.step_count
                    ));
                }
                // The writer's rule: named vectors have one value per name
                // (joint positions may also be absent).
                let (nj, nt) = (msg.meta.joint_names.len(), msg.meta.task_obs_names.len());
                let bad = |s: &Step| {
                    let j = s.joint_positions.len();
                    (nj > 0 && j != 0 && j != nj) || (nt > 0 && s.task_obs.len() != nt)
                };
                if let Some((i, s)) = steps.iter().enumerate().find(|(_, s)| bad(s)) {
                    return Err(format!(
                        "episode {id} step {i} has {} joint positions and {} task observations, \
                         but the episode names {nj} joints and {nt} task observations",
                        s.joint_positions.len(),
                        s.task_obs.len()
                    ));
                }
                if let Some(first) = self.ids.insert(id, self.complete) {
                    return Err(format!(
                        "episode id {id} appears twice (episodes number {first} and {} of the file); ids must be unique",
                        self.complete
                    ));
                }
                self.last_len = steps.len();
                self.complete += 1;
                Ok(Some(Episode {
                    meta: msg.meta,
                    steps,
                }))
            }
            ChannelKind::Other => Ok(None),
            ChannelKind::Undefined => Err(format!("message on undefined channel {channel}")),
        }
    }
}

impl Iterator for EpisodeReader {
    type Item = Result<Episode>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        loop {
            let outcome = match self.reader.next_event() {
                None => {
                    self.done = true;
                    let (id, steps) = self.state.pending.take()?;
                    return Some(Err(self.damage(format!(
                        "episode {id} is incomplete: {} steps without a completion message",
                        steps.len()
                    ))));
                }
                Some(Err(e)) => {
                    let what = self.describe(&e);
                    return Some(Err(self.damage(what)));
                }
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    if let Err(e) = self.fill(need) {
                        return Some(Err(self.damage(format!("read failed: {e}"))));
                    }
                    continue;
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    self.state.record(opcode, data)
                }
            };
            match outcome {
                Ok(None) => {}
                Ok(Some(e)) => return Some(Ok(e)),
                Err(what) => return Some(Err(self.damage(what))),
            }
        }
    }
}

impl std::iter::FusedIterator for EpisodeReader {}

/// Reads every episode of a dataset; any damage (truncation, a CRC mismatch,
/// a malformed record, an incomplete episode) is an
/// [`Error::Dataset`] naming the file and what is wrong.
pub fn read_episodes(path: impl AsRef<Path>) -> Result<Vec<Episode>> {
    EpisodeReader::open(path)?.collect()
}

/// Reads every complete episode before any damage, and reports the damage.
///
/// Fails only when the file cannot be opened; an empty, non-MCAP, truncated
/// or corrupt file gives the episodes before the damage (possibly none) and
/// the error in [`PartialRead::error`].
pub fn read_episodes_partial(path: impl AsRef<Path>) -> Result<PartialRead> {
    collect_partial(EpisodeReader::open(path))
}

/// The complete episodes of a reader up to its first error.
pub(crate) fn collect_partial(reader: Result<EpisodeReader>) -> Result<PartialRead> {
    let reader = match reader {
        Ok(r) => r,
        Err(e @ Error::Dataset { .. }) => {
            return Ok(PartialRead {
                episodes: Vec::new(),
                error: Some(e),
            })
        }
        Err(e) => return Err(e),
    };
    let mut episodes = Vec::new();
    for item in reader {
        match item {
            Ok(e) => episodes.push(e),
            Err(e) => {
                return Ok(PartialRead {
                    episodes,
                    error: Some(e),
                })
            }
        }
    }
    Ok(PartialRead {
        episodes,
        error: None,
    })
}

#[cfg(test)]
mod tests {
    use super::super::chunk_guard::GuardAt;
    use super::*;
    use mcap::records::Record;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn schema_and_channel_records_parse_like_mcap() {
        let mut schema = 7u16.to_le_bytes().to_vec();
        for s in ["space_rs_msgs/msg/Step", "ros2msg", "float64 x"] {
            schema.extend(string(s));
        }
        let parsed = parse_schema_or_channel(op::SCHEMA, &schema).unwrap();
        let Ok(Record::Schema { header, .. }) = mcap::parse_record(op::SCHEMA, &schema) else {
            panic!("mcap does not parse the test schema");
        };
        let expected = Definition::Schema {
            id: header.id,
            name: &header.name,
            encoding: &header.encoding,
        };
        assert_eq!(parsed, expected);

        let mut channel = [3u16.to_le_bytes(), 7u16.to_le_bytes()].concat();
        channel.extend(string("/step"));
        channel.extend(string("cdr"));
        let map = [string("k"), string("v"), string("k2"), string("")].concat();
        channel.extend((map.len() as u32).to_le_bytes());
        channel.extend(map);
        let parsed = parse_schema_or_channel(op::CHANNEL, &channel).unwrap();
        let Ok(Record::Channel(c)) = mcap::parse_record(op::CHANNEL, &channel) else {
            panic!("mcap does not parse the test channel");
        };
        let expected = Definition::Channel(ChannelDef {
            id: c.id,
            schema_id: c.schema_id,
            topic: &c.topic,
            message_encoding: &c.message_encoding,
        });
        assert_eq!(parsed, expected);

        // Every truncation is an error, never a panic.
        for n in 0..schema.len() {
            assert!(parse_schema_or_channel(op::SCHEMA, &schema[..n]).is_err());
        }
        for n in 0..channel.len() {
            assert!(parse_schema_or_channel(op::CHANNEL, &channel[..n]).is_err());
        }
    }

    /// A small dataset, its bytes with the chunk CRCs zeroed (MCAP's "not
    /// computed", so that damage inside a chunk reaches the record parsing),
    /// and the (records start, records length) of each of its chunks.
    fn dataset_and_chunks() -> (Vec<Episode>, Vec<u8>, Vec<(usize, usize)>) {
        let episodes: Vec<Episode> = (0..3)
            .map(|id| Episode {
                meta: EpisodeMeta {
                    episode_id: id,
                    ..EpisodeMeta::default()
                },
                steps: vec![Step::default(); 2 + id as usize],
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        super::super::write_episodes(&path, &episodes).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let mut chunks = Vec::new();
        let mut at = 8;
        while at + 9 <= bytes.len() && bytes[at] != op::FOOTER {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            if bytes[at] == op::CHUNK {
                let compression = u32::from_le_bytes(bytes[at + 37..at + 41].try_into().unwrap());
                assert_eq!(compression, 0);
                let records = at + 9 + 32 + 8;
                let n = u64::from_le_bytes(bytes[records - 8..records].try_into().unwrap());
                chunks.push((records, n as usize));
                bytes[at + 9 + 24..at + 9 + 28].fill(0);
            }
            at += 9 + len;
        }
        assert_eq!(chunks.len(), episodes.len());
        (episodes, bytes, chunks)
    }

    #[test]
    fn chunk_guard_passes_valid_files_however_they_are_split() {
        let (_, bytes, _) = dataset_and_chunks();
        for block in [1, 2, 5, 9, 31, 32, 33, 1000, bytes.len()] {
            let mut guard = ChunkGuard::default();
            for piece in bytes.chunks(block) {
                assert_eq!(guard.scan(piece), None, "block {block}");
            }
            assert_eq!(guard.at, GuardAt::Done, "block {block}: footer not reached");
            assert_eq!(guard.overrun, None);
        }
    }

    /// Found by the `mcap_reader` fuzzer: a record inside an uncompressed
    /// chunk whose length runs past the chunk's records underflowed
    /// `mcap`'s `LinearReader` (a panic here, with overflow checks on).
    #[test]
    fn record_overrunning_its_chunk_is_damage_not_a_panic() {
        let (episodes, bytes, chunks) = dataset_and_chunks();
        let (records, n) = chunks[1];
        // Each case: where the first record of chunk 1 claims to end.
        for claimed in [n as u64 - 8, n as u64, u64::MAX - 9] {
            let mut b = bytes.clone();
            b[records + 1..records + 9].copy_from_slice(&claimed.to_le_bytes());
            let reader = EpisodeReader::from_bytes("bad.mcap", b).unwrap();
            let partial = collect_partial(Ok(reader)).unwrap();
            assert_eq!(partial.episodes, episodes[..1], "claimed {claimed}");
            let err = partial.error.unwrap().to_string();
            assert!(
                err.contains("bad.mcap")
                    && err.contains(&format!("record at byte {records} runs past the end")),
                "{err}"
            );
        }
        // Records that end 1 to 8 bytes before the chunk's end: the last
        // header cannot fit.
        let (records, n) = chunks[2];
        let mut b = bytes.clone();
        b[records + 1..records + 9].copy_from_slice(&(n as u64 - 9 - 4).to_le_bytes());
        let partial = collect_partial(EpisodeReader::from_bytes("bad.mcap", b)).unwrap();
        assert_eq!(partial.episodes, episodes[..2]);
        let err = partial.error.unwrap().to_string();
        assert!(
            err.contains(&format!("record at byte {} runs past", records + n - 4)),
            "{err}"
        );
    }

    /// Found by the `mcap_reader` fuzzer (in a file without CRCs): steps
    /// whose task observations did not match the episode's names were
    /// returned, though the writer refuses such an episode.
    #[test]
    fn step_vectors_must_match_the_names() {
        fn record(channel: u16, sequence: u32, payload: &[u8]) -> Vec<u8> {
            let mut r = channel.to_le_bytes().to_vec();
            r.extend(sequence.to_le_bytes());
            r.extend([0; 16]);
            r.extend_from_slice(payload);
            r
        }
        let meta = EpisodeMeta {
            episode_id: 4,
            joint_names: vec!["a".into(), "b".into()],
            task_obs_names: vec!["x".into()],
            ..EpisodeMeta::default()
        };
        let good = Step {
            joint_positions: vec![0.1, 0.2],
            task_obs: vec![1.0],
            ..Step::default()
        };
        let cases = [
            (Vec::new(), vec![1.0], true),
            (vec![0.1, 0.2], vec![1.0], true),
            (vec![0.1], vec![1.0], false),
            (vec![0.1, 0.2], vec![], false),
            (vec![0.1, 0.2], vec![1.0, 2.0], false),
        ];
        for (joints, task, ok) in cases {
            let mut state = State {
                channels: vec![ChannelKind::Step, ChannelKind::Episode],
                ..State::default()
            };
            let last = Step {
                joint_positions: joints,
                task_obs: task,
                ..Step::default()
            };
            for (i, step) in [&good, &last].into_iter().enumerate() {
                let mut payload = Vec::new();
                format::encode_step(&mut payload, 4, step);
                let r = record(0, i as u32, &payload);
                assert!(state.record(op::MESSAGE, &r).unwrap().is_none());
            }
            let end = serde_json::json!({"format_version": 1, "step_count": 2, "meta": meta});
            let r = record(1, 0, end.to_string().as_bytes());
            match state.record(op::MESSAGE, &r) {
                Ok(Some(ep)) => assert!(ok, "{:?} accepted", ep.steps[1]),
                Err(e) => {
                    assert!(!ok, "{e}");
                    assert!(e.contains("episode 4 step 1 has"), "{e}");
                }
                Ok(None) => panic!("no episode"),
            }
        }
    }

    /// Found by the `mcap_reader` fuzzer: a schema name whose length prefix
    /// says 1.9 GB, in a record of a few bytes, made `mcap::parse_record`
    /// reserve 1.9 GB. The length is now checked against the record first.
    #[test]
    fn absurd_string_length_is_an_error_not_an_allocation() {
        let mut schema = 1u16.to_le_bytes().to_vec();
        schema.extend(1_918_989_344u32.to_le_bytes());
        schema.extend_from_slice(b"abcd");
        let err = parse_schema_or_channel(op::SCHEMA, &schema).unwrap_err();
        assert!(err.contains("schema name needs 1918989344 bytes"), "{err}");

        let mut channel = [1u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
        channel.extend(string("/t"));
        channel.extend(string("cdr"));
        let map = [u32::MAX.to_le_bytes().to_vec(), b"key".to_vec()].concat();
        channel.extend((map.len() as u32).to_le_bytes());
        channel.extend(map);
        let err = parse_schema_or_channel(op::CHANNEL, &channel).unwrap_err();
        assert!(err.contains("channel metadata key needs"), "{err}");
    }
}
