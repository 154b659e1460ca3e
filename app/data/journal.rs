//! The journal of the episode being recorded: every frame is appended (and handed to the OS) as
//! it is driven, and synced to disk every second, so a crash or a kill loses at most the last
//! moment. The next recording into the dataset, or `pitlane dataset recover`, turns the journal
//! into an episode or discards it — explicitly, never silently.
//!
//! File: `<dataset>/.pitlane/journal.bin`, a sequence of records
//! `[kind: u8][len: u32 LE][crc32 of payload: u32 LE][payload]`. Kind 0 is the header (the
//! episode's metadata as JSON, with the episode's id), 1 a frame, 2 "erase the last N frames"
//! (u32). Reading stops at the first incomplete or corrupt record: that is where the process
//! died (or the disk damaged it), and how many bytes were dropped there is reported.
//!
//! A pure file format: what becomes of the episode is `data::lerobot::recover_journal`'s.

use super::episode::{EpisodeMeta, FrameRecord};
use std::io::Write;
use std::path::{Path, PathBuf};

const HEADER: u8 = 0;
const FRAME: u8 = 1;
const ERASE: u8 = 2;
/// Frames between two fsyncs: one second of driving.
const SYNC_EVERY: u32 = 50;

/// Where Pitlane keeps its own files inside a dataset (the journal, the writer's lock).
pub const PITLANE_DIR: &str = ".pitlane";

pub fn journal_path(dataset: &Path) -> PathBuf {
    dataset.join(PITLANE_DIR).join("journal.bin")
}

/// An open journal being written.
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
    since_sync: u32,
}

/// What a journal held when it was read back.
#[derive(Debug)]
pub struct Recovered {
    pub meta: EpisodeMeta,
    pub frames: Vec<FrameRecord>,
    /// Bytes at the end that were dropped: a record cut short (the write the process died in)
    /// or one whose checksum does not match, and everything after it.
    pub dropped_bytes: usize,
    /// The frames were cut at a whole record whose checksum or contents are wrong (damage, not a
    /// torn write).
    pub damaged: bool,
}

impl Journal {
    /// Starts a journal for a new episode; fails if one is already there (recover it first).
    pub fn create(dataset: &Path, meta: &EpisodeMeta) -> std::io::Result<Journal> {
        let path = journal_path(dataset);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = std::fs::OpenOptions::new().write(true).create_new(true).open(&path)?;
        let mut journal = Journal { path, file, since_sync: 0 };
        let header = serde_json::to_vec(meta).map_err(std::io::Error::other)?;
        journal.record(HEADER, &header)?;
        journal.file.sync_all()?;
        Ok(journal)
    }

    fn record(&mut self, kind: u8, payload: &[u8]) -> std::io::Result<()> {
        let mut buf = Vec::with_capacity(payload.len() + 9);
        buf.push(kind);
        buf.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        buf.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
        buf.extend_from_slice(payload);
        // One write per record: what the OS has survives the process.
        self.file.write_all(&buf)
    }

    pub fn frame(&mut self, frame: &FrameRecord) -> std::io::Result<()> {
        self.record(FRAME, &encode_frame(frame))?;
        self.since_sync += 1;
        if self.since_sync >= SYNC_EVERY {
            self.file.sync_data()?;
            self.since_sync = 0;
        }
        Ok(())
    }

    pub fn erase(&mut self, frames: u32) -> std::io::Result<()> {
        self.record(ERASE, &frames.to_le_bytes())?;
        self.file.sync_data()
    }

    /// The episode was saved or discarded: the journal goes.
    pub fn remove(self) -> super::files::Result<()> {
        drop(self.file);
        super::files::remove_file(&self.path)?;
        super::files::sync_dir(self.path.parent().unwrap_or(Path::new(".")))
    }
}

/// Reads the journal of `dataset`, if there is one.
pub fn read(dataset: &Path) -> Result<Option<Recovered>, String> {
    let path = journal_path(dataset);
    let bytes = match std::fs::read(&path) {
        Ok(bytes) => bytes,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(err) => return Err(format!("{}: {err}", path.display())),
    };
    let mut at = 0;
    let mut meta = None;
    let mut frames = Vec::new();
    let mut damaged = false;
    while at + 9 <= bytes.len() {
        let kind = bytes[at];
        let len = u32::from_le_bytes([bytes[at + 1], bytes[at + 2], bytes[at + 3], bytes[at + 4]]) as usize;
        let crc = u32::from_le_bytes([bytes[at + 5], bytes[at + 6], bytes[at + 7], bytes[at + 8]]);
        let Some(payload) = bytes.get(at + 9..at + 9 + len) else { break };
        if crc32fast::hash(payload) != crc {
            damaged = true;
            break;
        }
        match kind {
            HEADER if meta.is_none() => match serde_json::from_slice::<EpisodeMeta>(payload) {
                Ok(m) => meta = Some(m),
                Err(_) => {
                    damaged = true;
                    break;
                }
            },
            FRAME => match decode_frame(payload) {
                Some(frame) => frames.push(frame),
                None => {
                    damaged = true;
                    break;
                }
            },
            ERASE if payload.len() == 4 => {
                let n = u32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]]) as usize;
                frames.truncate(frames.len().saturating_sub(n));
            }
            _ => {
                damaged = true;
                break;
            }
        }
        at += 9 + len;
    }
    let Some(meta) = meta else {
        return Err(format!(
            "{}: the journal has no readable header (seed, driver), so its frames cannot be saved as an episode: `pitlane dataset recover {} --discard` deletes it (or move it away to keep the bytes)",
            path.display(),
            dataset.display()
        ));
    };
    Ok(Some(Recovered { meta, frames, dropped_bytes: bytes.len() - at, damaged }))
}

/// Deletes the journal of `dataset`.
pub fn discard(dataset: &Path) -> super::files::Result<()> {
    let path = journal_path(dataset);
    super::files::remove_file(&path)?;
    super::files::sync_dir(path.parent().unwrap_or(Path::new(".")))
}

fn encode_frame(f: &FrameRecord) -> Vec<u8> {
    let mut out = Vec::with_capacity(f.image_png.len() + 64);
    out.extend_from_slice(&(f.image_png.len() as u32).to_le_bytes());
    out.extend_from_slice(&f.image_png);
    for v in f.state.iter().chain(&f.action) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&f.class.to_le_bytes());
    out.extend_from_slice(&f.reward.to_le_bytes());
    out.extend_from_slice(&f.source.to_le_bytes());
    out.push(u8::from(f.done));
    out.push(u8::from(f.intervention));
    out
}

fn decode_frame(p: &[u8]) -> Option<FrameRecord> {
    let u32_at = |at: usize| p.get(at..at + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let f32_at = |at: usize| u32_at(at).map(f32::from_bits);
    let i64_at = |at: usize| p.get(at..at + 8).and_then(|b| b.try_into().ok()).map(i64::from_le_bytes);
    let png_len = u32_at(0)? as usize;
    let image_png = p.get(4..4 + png_len)?.to_vec();
    let mut at = 4 + png_len;
    let mut floats = [0f32; 10];
    for v in &mut floats {
        *v = f32_at(at)?;
        at += 4;
    }
    let class = i64_at(at)?;
    let reward = f32_at(at + 8)?;
    let source = i64_at(at + 12)?;
    let done = *p.get(at + 20)? != 0;
    let intervention = *p.get(at + 21)? != 0;
    let mut state = [0f32; 7];
    state.copy_from_slice(&floats[..7]);
    let mut action = [0f32; 3];
    action.copy_from_slice(&floats[7..]);
    Some(FrameRecord { image_png, state, action, class, reward, done, source, intervention })
}
