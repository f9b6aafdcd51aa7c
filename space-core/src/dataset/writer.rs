//! Writing episodes to an MCAP file, atomically.

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::MessageHeader;

use super::format::{
    self, EPISODE_SCHEMA_NAME, EPISODE_TOPIC, FORMAT_VERSION, POSE_SCHEMA, POSE_SCHEMA_NAME,
    POSE_TOPIC, STEP_SCHEMA, STEP_SCHEMA_NAME, STEP_TOPIC,
};
use super::{Episode, EpisodeMeta};
use crate::{Error, Result};

/// Compression of the MCAP chunks.
///
/// The default is [`ChunkCompression::None`], because reading is what
/// datasets are for: the steps are mostly f64 mantissas, so compression saves
/// little (LZ4 about a quarter of the bytes, Zstd about a third, on the
/// benchmark's 100 × 300 steps) while decompression halves the read rate
/// (about 2.3 M steps/s uncompressed, 1.2 M with LZ4, 0.9 M with Zstd, on one
/// core; see `benches/mcap_read.rs`). Every MCAP reader accepts all three.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum ChunkCompression {
    /// Uncompressed chunks: fastest to read.
    #[default]
    None,
    /// LZ4 frames.
    Lz4,
    /// Zstandard (smallest files, slowest to read of the three).
    Zstd,
}

impl ChunkCompression {
    /// Every compression, in [`ChunkCompression::NAMES`] order.
    pub const ALL: [ChunkCompression; 3] = [Self::None, Self::Lz4, Self::Zstd];

    /// The compressions' names (as serialised and on the command line).
    pub const NAMES: &'static [&'static str] = &["none", "lz4", "zstd"];

    /// The compression's name, e.g. `"lz4"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for ChunkCompression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ChunkCompression {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| Error::UnknownName {
                kind: "chunk compression",
                name: s.into(),
                known: Self::NAMES.join(", "),
            })
    }
}

/// Options for [`DatasetWriter::create_with`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
}

/// Distinguishes temporary files of writers in one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Size of the buffer between the MCAP writer and the file, bytes.
const WRITE_BUFFER: usize = 1 << 20;

/// Writes episodes to one MCAP file.
///
/// The data goes to a temporary file in the target's directory (named
/// `.<name>.tmp-<pid>-<n>`), which [`finish`](Self::finish) syncs and renames
/// over the target, so the target is either absent (or its old version) or
/// complete. Dropping the writer without `finish` removes the temporary file.
///
/// ```
/// use space_core::dataset::{DatasetWriter, Episode};
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("out.mcap");
/// let mut w = DatasetWriter::create(&path).unwrap();
/// w.write_episode(&Episode::default()).unwrap();
/// assert!(!path.exists());
/// w.finish().unwrap();
/// assert!(path.exists());
/// ```
pub struct DatasetWriter {
    path: PathBuf,
    temp_path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    step_channel: u16,
    pose_channel: u16,
    episode_channel: u16,
    step_buf: Vec<u8>,
    pose_buf: Vec<u8>,
    episodes: u64,
    /// Ids of the episodes written so far (they must be unique in a file).
    ids: std::collections::HashSet<u64>,
    /// Log time of the next episode's first step, ns (`None` before the
    /// first episode, which keeps its own clock).
    next_log_ns: Option<u64>,
    failed: bool,
}

/// Log-time gap between one episode's last step and the next one's first,
/// ns: episodes follow each other on the file's one timeline, a second
/// apart so that a viewer shows where one ends.
pub const EPISODE_GAP_NS: u64 = 1_000_000_000;

impl std::fmt::Debug for DatasetWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DatasetWriter")
            .field("path", &self.path)
            .field("temp_path", &self.temp_path)
            .field("episodes", &self.episodes)
            .finish_non_exhaustive()
    }
}

fn mcap_err(path: &Path, what: &str, e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(source) => Error::Io {
            path: path.to_path_buf(),
            source,
        },
        other => Error::Dataset {
            path: path.to_path_buf(),
            reason: format!("{what}: {other}"),
        },
    }
}

impl DatasetWriter {
    /// Starts a dataset at `path` with the default options (uncompressed chunks).
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_with(path, WriterOptions::default())
    }

    /// Starts a dataset at `path` with the given options.
    pub fn create_with(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let name = path.file_name().ok_or_else(|| Error::Dataset {
            path: path.clone(),
            reason: "not a file path (it has no file name)".into(),
        })?;
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".tmp-{}-{n}", std::process::id()));
        let temp_path = dir.join(temp_name);
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp_path)
            .map_err(|source| Error::Io {
                path: temp_path.clone(),
                source,
            })?;
        let mut this = Self {
            path,
            temp_path,
            writer: None,
            step_channel: 0,
            pose_channel: 0,
            episode_channel: 0,
            step_buf: Vec::with_capacity(1024),
            pose_buf: Vec::with_capacity(128),
            episodes: 0,
            ids: std::collections::HashSet::new(),
            next_log_ns: None,
            failed: false,
        };
        // From here on, dropping `this` on an error removes the temporary file.
        let compression = match options.compression {
            ChunkCompression::None => None,
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
        };
        let opts = mcap::WriteOptions::new()
            .compression(compression)
            .library(concat!(
                "space-rs/",
                env!("CARGO_PKG_VERSION"),
                "; ",
                "mcap-rust"
            ))
            // Zstd on the calling thread: no worker pool per writer, and the
            // same bytes for the same episodes.
            .compression_threads(0);
        let p = this.path.clone();
        let mut w = opts
            .create(BufWriter::with_capacity(WRITE_BUFFER, file))
            .map_err(|e| mcap_err(&p, "starting the MCAP file", e))?;
        let setup = |w: &mut mcap::Writer<BufWriter<File>>| -> mcap::McapResult<(u16, u16, u16)> {
            let mut meta = BTreeMap::new();
            meta.insert(
                "space_rs.format_version".to_string(),
                FORMAT_VERSION.to_string(),
            );
            let step_schema = w.add_schema(STEP_SCHEMA_NAME, "ros2msg", STEP_SCHEMA.as_bytes())?;
            let pose_schema = w.add_schema(POSE_SCHEMA_NAME, "ros2msg", POSE_SCHEMA.as_bytes())?;
            let episode_schema = w.add_schema(
                EPISODE_SCHEMA_NAME,
                "jsonschema",
                format::episode_json_schema().as_bytes(),
            )?;
            let step = w.add_channel(step_schema, STEP_TOPIC, "cdr", &meta)?;
            let pose = w.add_channel(pose_schema, POSE_TOPIC, "cdr", &BTreeMap::new())?;
            let episode = w.add_channel(episode_schema, EPISODE_TOPIC, "json", &meta)?;
            Ok((step, pose, episode))
        };
        let ids = setup(&mut w);
        this.writer = Some(w);
        let (s, po, e) = ids.map_err(|e| mcap_err(&p, "writing the schemas", e))?;
        this.step_channel = s;
        this.pose_channel = po;
        this.episode_channel = e;
        Ok(this)
    }

    /// The final path of the dataset.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of episodes written so far.
    pub fn episodes_written(&self) -> u64 {
        self.episodes
    }

    fn invalid(&self, reason: String) -> Error {
        Error::Dataset {
            path: self.path.clone(),
            reason,
        }
    }

    /// Checks an episode before anything of it is written, so a rejected
    /// episode leaves the file as it was.
    fn validate(&self, ep: &Episode) -> Result<()> {
        let m = &ep.meta;
        let id = m.episode_id;
        if self.ids.contains(&id) {
            return Err(self.invalid(format!(
                "episode {id} is already in this file (episode ids must be unique in a dataset)"
            )));
        }
        if !m.control_rate_hz.is_finite() {
            return Err(self.invalid(format!(
                "episode {id}: control_rate_hz is {} (JSON metadata needs finite numbers)",
                m.control_rate_hz
            )));
        }
        for (name, gains) in &m.controller.gains {
            if let Some((i, g)) = gains.iter().enumerate().find(|(_, g)| !g.is_finite()) {
                return Err(self.invalid(format!(
                    "episode {id}: controller gain {name}[{i}] is {g} (JSON metadata needs finite numbers)"
                )));
            }
        }
        if ep.steps.len() > u32::MAX as usize {
            return Err(self.invalid(format!(
                "episode {id}: {} steps, more than an MCAP sequence number can count",
                ep.steps.len()
            )));
        }
        let (nj, nt) = (m.joint_names.len(), m.task_obs_names.len());
        for (i, s) in ep.steps.iter().enumerate() {
            let (j, t) = (s.joint_positions.len(), s.task_obs.len());
            if nj > 0 && j != 0 && j != nj {
                return Err(self.invalid(format!(
                    "episode {id} step {i}: {j} joint positions but meta.joint_names names {nj}"
                )));
            }
            if nt > 0 && t != nt {
                return Err(self.invalid(format!(
                    "episode {id} step {i}: {t} task observations but meta.task_obs_names names {nt}"
                )));
            }
            if j > u32::MAX as usize / 8 || t > u32::MAX as usize / 8 {
                return Err(self.invalid(format!(
                    "episode {id} step {i}: observation vector too long for one message"
                )));
            }
        }
        Ok(())
    }

    /// Appends one episode: its steps, their poses on the pose channel, and
    /// the episode message that marks it complete; then ends the chunk, so a
    /// later crash or truncation cannot damage this episode.
    ///
    /// An episode is rejected (with nothing written) when a step's
    /// `task_obs` length differs from `meta.task_obs_names` (if names are
    /// given), a non-empty `joint_positions` differs from `meta.joint_names`
    /// (if names are given), or a metadata number is not finite.
    pub fn write_episode(&mut self, episode: &Episode) -> Result<()> {
        if self.failed {
            return Err(self.invalid("an earlier write to this dataset failed".into()));
        }
        self.validate(episode)?;
        let (first, last) = self.log_times(episode);
        let meta_json = serde_json::to_vec(&EpisodeMessageRef {
            format_version: FORMAT_VERSION,
            step_count: episode.steps.len() as u64,
            log_time_ns: [first, last],
            meta: &episode.meta,
        })
        .map_err(|source| Error::Json {
            what: format!("episode {} metadata", episode.meta.episode_id),
            source,
        })?;
        let result = self.write_records(episode, &meta_json);
        if result.is_err() {
            self.failed = true;
        }
        result
    }

    /// The log times of `episode`'s first and last steps on the file's one
    /// timeline: the first episode keeps its own clock, each later one
    /// starts [`EPISODE_GAP_NS`] after the previous one's last step, and a
    /// step's log time is its episode's start plus its time since the
    /// episode's first step (its start twice for an episode without steps).
    fn log_times(&self, episode: &Episode) -> (u64, u64) {
        let Some(t0) = episode.steps.first().map(|s| s.timestamp_ns) else {
            let t = self.next_log_ns.unwrap_or(0);
            return (t, t);
        };
        let start = self.next_log_ns.unwrap_or(t0);
        let end = episode
            .steps
            .iter()
            .map(|s| s.timestamp_ns)
            .max()
            .unwrap_or(t0);
        (start, start.saturating_add(end.saturating_sub(t0)))
    }

    fn write_records(&mut self, episode: &Episode, meta_json: &[u8]) -> Result<()> {
        let path = self.path.clone();
        let err = |e| mcap_err(&path, "writing an episode", e);
        let (first, last) = self.log_times(episode);
        let Some(w) = self.writer.as_mut() else {
            return Err(Error::Dataset {
                path: path.clone(),
                reason: "writer already closed".into(),
            });
        };
        let id = episode.meta.episode_id;
        for (i, step) in episode.steps.iter().enumerate() {
            let t0 = episode.steps[0].timestamp_ns;
            let t = first.saturating_add(step.timestamp_ns.saturating_sub(t0));
            format::encode_step(&mut self.step_buf, id, step);
            let header = MessageHeader {
                channel_id: self.step_channel,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &self.step_buf)
                .map_err(err)?;
            format::encode_pose_in_frame(&mut self.pose_buf, t, &step.tcp_to_base);
            let header = MessageHeader {
                channel_id: self.pose_channel,
                ..header
            };
            w.write_to_known_channel(&header, &self.pose_buf)
                .map_err(err)?;
        }
        let header = MessageHeader {
            channel_id: self.episode_channel,
            sequence: self.episodes as u32,
            log_time: last,
            publish_time: last,
        };
        w.write_to_known_channel(&header, meta_json).map_err(err)?;
        // Close the chunk: the episode is now complete on disk (in the OS's
        // buffers; `finish` syncs).
        w.flush().map_err(err)?;
        // Per-episode metadata a viewer can list: the episode's time range
        // on the file's timeline.
        let metadata = mcap::records::Metadata {
            name: format!("episode {id}"),
            metadata: BTreeMap::from([
                ("episode_id".to_string(), id.to_string()),
                ("log_time_start_ns".to_string(), first.to_string()),
                ("log_time_end_ns".to_string(), last.to_string()),
                ("steps".to_string(), episode.steps.len().to_string()),
                ("robot".to_string(), episode.meta.robot.clone()),
                ("task".to_string(), episode.meta.task.clone()),
            ]),
        };
        w.write_metadata(&metadata).map_err(err)?;
        self.episodes += 1;
        self.ids.insert(id);
        self.next_log_ns = Some(last.saturating_add(EPISODE_GAP_NS));
        Ok(())
    }

    /// Writes the MCAP summary and footer, syncs the file, and renames it to
    /// the target path (replacing any file there).
    pub fn finish(mut self) -> Result<()> {
        if self.failed {
            return Err(self.invalid("an earlier write to this dataset failed".into()));
        }
        let Some(mut w) = self.writer.take() else {
            return Err(self.invalid("writer already closed".into()));
        };
        w.finish()
            .map_err(|e| mcap_err(&self.path, "writing the MCAP summary", e))?;
        let file = w.into_inner().into_inner().map_err(|e| Error::Io {
            path: self.temp_path.clone(),
            source: e.into_error(),
        })?;
        let io = |source| Error::Io {
            path: self.temp_path.clone(),
            source,
        };
        file.sync_all().map_err(io)?;
        drop(file);
        fs::rename(&self.temp_path, &self.path).map_err(|source| Error::Io {
            path: self.path.clone(),
            source,
        })?;
        // The rename is done: from here on the temporary file is gone.
        self.temp_path = PathBuf::new();
        sync_dir(&self.path);
        Ok(())
    }
}

/// Makes the rename durable where the platform allows syncing a directory;
/// the dataset is already complete and in place, so failure is ignored.
fn sync_dir(path: &Path) {
    #[cfg(unix)]
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        if self.temp_path.as_os_str().is_empty() {
            return;
        }
        if let Some(w) = self.writer.take() {
            // Close the file before removing it. The MCAP writer's own drop
            // would write a summary first; that is wasted, so hand back the
            // raw stream instead.
            let mut buf = w.into_inner();
            let _ = buf.flush();
        }
        let _ = fs::remove_file(&self.temp_path);
    }
}

/// The episode message, borrowing the metadata (for writing).
#[derive(serde::Serialize)]
struct EpisodeMessageRef<'a> {
    format_version: u32,
    step_count: u64,
    log_time_ns: [u64; 2],
    meta: &'a EpisodeMeta,
}

/// Writes `episodes` to a new dataset at `path` (atomically, replacing any file there).
pub fn write_episodes(path: impl AsRef<Path>, episodes: &[Episode]) -> Result<()> {
    let mut w = DatasetWriter::create(path)?;
    for e in episodes {
        w.write_episode(e)?;
    }
    w.finish()
}
