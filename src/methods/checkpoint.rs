//! Checkpoints of the dynamic packers: the whole state of a compaction written into the run folder, so
//! that an interrupted run (Slurm's time limit, a preemption, Ctrl-C) carries on where it stopped and ends
//! with the same bytes as a run that never stopped.
//!
//! **When.** Every `pack.checkpoint_every_steps` steps (0: never on a schedule); without the key, every
//! [`DEFAULT_EVERY_S`] s of wall time for a run that the budget estimate ([`crate::stages::budget`]) puts
//! above [`LONG_RUN_S`] s, and never for a shorter one. Whatever the key, SIGTERM and SIGINT write one at the
//! end of the step in progress ([`request_stop`], called by the command's signal handler) and the run stops
//! with [`Error::Interrupted`] (exit code 130), leaving no `packing.csv`. A finished or failed run removes
//! its checkpoint.
//!
//! **What.** The rapier world whole (bodies, colliders, broad phase BVH, narrow phase with its contact
//! manifolds and their warm-start impulses, islands: rapier's `serde-serialize` snapshot, which it keeps
//! deterministic across a restore; only its workspaces, rebuilt each step, are left out), the packer's own
//! state around it (time-step rule, walls, attraction, Z-order), the ChaCha stream, the schedule (wall
//! half-edge, feedback factor, hold and jam bookkeeping), the step and the rows of `compaction.csv` so far.
//!
//! **Format** ([`FILE`], little-endian): the 8 bytes [`MAGIC`], the format version (u32, [`FORMAT_VERSION`]),
//! the payload's length (u64), its SHA-256 (32 bytes), then the payload: a postcard [`Header`] (scene
//! SHA-256, the same as `manifest.json`'s `scene_sha256`, method, step, seed) followed by the postcard state.
//! postcard (serde's compact binary format: varint integers, raw little-endian floats, no field names) was
//! chosen over bincode, whose maintainers have stopped it, and MessagePack (rmp-serde), which is larger for
//! the same data; its wire format is stable across its 1.x releases. A file that is not a checkpoint, of
//! another format version, truncated or whose payload does not match its checksum is refused (exit code 2),
//! never decoded; so is a checkpoint of another scene (its SHA-256 differs), naming both.
//!
//! **Resume** ([`Resume`], set per output folder by [`set_resume`]): `spacepack run|pack --resume` continues
//! from the folder's checkpoint, and starts from the beginning, saying so, when there is none; `sweep run`
//! continues a task from its checkpoint when it is of the scene the study now gives the task, and starts
//! afresh otherwise. Without resume a checkpoint left in the folder is removed first.
//!
//! For tests, the environment variable [`STOP_ENV`] = N stops a run like a signal at the end of step N.

use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::base::error::{Error, Result};
use crate::base::io::write_atomic;
use crate::scene::LoadedScene;

/// The checkpoint's name in the run folder.
pub const FILE: &str = "checkpoint.bin";
/// The first bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"SPKCKPT\0";
/// The version of the layout and of the state's fields; a checkpoint of another version is refused.
/// postcard has no field names, so any field added to the state needs a new version: a checkpoint of
/// version 2 (before the spin cap of compacted grains) does not decode with version 3's fields.
/// (2: the simulation holds the shapes of convex grains; 3: and the spin cap of a compaction of grains.)
pub const FORMAT_VERSION: u32 = 3;
/// Runs the budget estimates above this many seconds get wall-time checkpoints by default.
pub const LONG_RUN_S: f64 = 600.0;
/// The wall time between two default checkpoints, s.
pub const DEFAULT_EVERY_S: f64 = 600.0;
/// The environment variable that stops a run at the end of a step, for tests.
pub const STOP_ENV: &str = "SPACEPACK_STOP_AFTER_STEP";
/// Bytes before the payload: magic, version, length, SHA-256.
const PREAMBLE: usize = 8 + 4 + 8 + 32;

/// What a checkpoint says of itself, decoded (after the checksum) before the state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// SHA-256 of the resolved scene (`manifest.json`'s `scene_sha256`).
    pub scene_sha256: String,
    /// The packing method that wrote it.
    pub method: String,
    /// The steps done.
    pub step: u64,
    /// The scene's seed.
    pub seed: u64,
    /// The spacepack version that wrote it.
    pub spacepack_version: String,
}

/// How a run treats the checkpoint in its output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// Remove it and start from the beginning (a run without `--resume`).
    Fresh,
    /// Continue from it (`--resume`); refuse one of another scene; start afresh, saying so, without one.
    Continue,
    /// Continue from it when it is of this scene, else start afresh (`sweep run`).
    ContinueIfSame,
}

static RESUME: Mutex<Vec<(PathBuf, Resume)>> = Mutex::new(Vec::new());
/// Set by a signal: every checkpointing run writes its checkpoint at the end of its step and stops.
static STOP: AtomicBool = AtomicBool::new(false);
/// Runs in this process that would write a checkpoint on [`STOP`].
static ACTIVE: AtomicUsize = AtomicUsize::new(0);

/// Sets how runs into `out` treat its checkpoint (default [`Resume::Fresh`]).
pub fn set_resume(out: &Path, mode: Resume) {
    let mut r = RESUME.lock().unwrap_or_else(|e| e.into_inner());
    r.retain(|(p, _)| p != out);
    r.push((out.to_path_buf(), mode));
}

fn resume_mode(out: &Path) -> Resume {
    let r = RESUME.lock().unwrap_or_else(|e| e.into_inner());
    r.iter()
        .find(|(p, _)| p == out)
        .map_or(Resume::Fresh, |(_, m)| *m)
}

/// Asks every checkpointing run to write its checkpoint and stop (for a signal handler). True when this is
/// the first request and a run will answer it: the handler should then give the runs time to finish
/// (their command exits with code 130); false when it should end the process itself.
pub fn request_stop() -> bool {
    let first = !STOP.swap(true, Ordering::SeqCst);
    first && ACTIVE.load(Ordering::SeqCst) > 0
}

/// Counts a checkpointing run while it lives.
struct Active;

impl Active {
    fn new() -> Active {
        ACTIVE.fetch_add(1, Ordering::SeqCst);
        Active
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        ACTIVE.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Why a checkpoint is written now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Due {
    /// On the schedule: write it and carry on.
    Periodic,
    /// A signal or [`STOP_ENV`]: write it and stop.
    Stop,
}

/// The checkpoints of one dynamic run into its output folder.
pub struct Checkpoints {
    path: PathBuf,
    header: Header,
    every_steps: Option<u64>,
    every_s: Option<f64>,
    stop_after: Option<u64>,
    last: Instant,
    last_step: Option<u64>,
    /// The step the run resumed from.
    pub resumed_from: Option<u64>,
    /// Seconds spent writing checkpoints, and how many, and the size of the last, bytes.
    pub write_s: f64,
    pub written: u64,
    pub bytes: u64,
    /// Held while the run steps (a signal then waits for its checkpoint).
    active: Option<Active>,
}

impl Checkpoints {
    /// The checkpoints of `method` running scene `l` into `out`, every `every_steps` steps (None: the
    /// wall-time default of a run estimated longer than [`LONG_RUN_S`]); and the state to continue from,
    /// when the folder's resume mode and checkpoint say so. Errors (exit code 2) for a checkpoint that is
    /// corrupt, of another format or method, or (with [`Resume::Continue`]) of another scene.
    pub fn open(
        out: &Path,
        l: &LoadedScene,
        method: &'static str,
        every_steps: Option<u64>,
    ) -> Result<(Checkpoints, Option<Vec<u8>>)> {
        let path = out.join(FILE);
        let header = Header {
            scene_sha256: crate::stages::scene_sha256(l),
            method: method.into(),
            step: 0,
            seed: l.seed(),
            spacepack_version: env!("CARGO_PKG_VERSION").into(),
        };
        let every_s = match every_steps {
            Some(_) => None,
            None => crate::stages::budget::estimate(l, Some(&["pack"]))?
                .and_then(|e| e.pack_time_s)
                .filter(|&t| t > LONG_RUN_S)
                .map(|t| {
                    tracing::info!(
                        "the packing is estimated at {t:.0} s: a checkpoint every {DEFAULT_EVERY_S:.0} s of wall time (pack.checkpoint_every_steps sets a step interval; 0 turns them off)"
                    );
                    DEFAULT_EVERY_S
                }),
        };
        let stop_after = std::env::var(STOP_ENV).ok().and_then(|v| v.parse().ok());
        let mut c = Checkpoints {
            path,
            header,
            every_steps: every_steps.filter(|&n| n > 0),
            every_s,
            stop_after,
            last: Instant::now(),
            last_step: None,
            resumed_from: None,
            write_s: 0.0,
            written: 0,
            bytes: 0,
            active: Some(Active::new()),
        };
        let mode = resume_mode(out);
        if mode == Resume::Fresh {
            c.remove()?;
            return Ok((c, None));
        }
        let Some((saved, state)) = read(&c.path)? else {
            tracing::info!(
                "--resume: {} holds no checkpoint: the packing starts from the beginning",
                out.display()
            );
            return Ok((c, None));
        };
        let refuse = |message: String| Error::InputFile {
            file: c.path.clone(),
            message,
        };
        if saved.method != method {
            return Err(refuse(format!(
                "a checkpoint of pack.method = \"{}\", not of \"{method}\": remove it or run without --resume",
                saved.method
            )));
        }
        if saved.scene_sha256 != c.header.scene_sha256 {
            if mode == Resume::ContinueIfSame {
                tracing::info!(
                    "{}: a checkpoint of another scene (SHA-256 {}): the task starts from the beginning",
                    c.path.display(),
                    saved.scene_sha256
                );
                c.remove()?;
                return Ok((c, None));
            }
            let seed = if l.seed_generated {
                format!(
                    "; the scene has no seed, so this run drew one: give the interrupted run's, --set seed={}",
                    saved.seed
                )
            } else {
                String::new()
            };
            return Err(refuse(format!(
                "a checkpoint of another scene: it was written for the resolved scene of SHA-256 {}, this run's is {} (scene.toml and manifest.json's scene_sha256 record the interrupted run's); resume with the same scene and --set overrides, or run without --resume{seed}",
                saved.scene_sha256, c.header.scene_sha256
            )));
        }
        tracing::info!(
            "resuming from the checkpoint of step {} ({})",
            saved.step,
            c.path.display()
        );
        c.resumed_from = Some(saved.step);
        c.last_step = Some(saved.step);
        Ok((c, Some(state)))
    }

    /// Whether a checkpoint is due at the end of `step`.
    pub fn due(&self, step: u64) -> Option<Due> {
        if self.last_step == Some(step) {
            return None;
        }
        if STOP.load(Ordering::SeqCst) || self.stop_after == Some(step) {
            return Some(Due::Stop);
        }
        let periodic = step > 0
            && (self.every_steps.is_some_and(|n| step.is_multiple_of(n))
                || self
                    .every_s
                    .is_some_and(|s| self.last.elapsed().as_secs_f64() >= s));
        periodic.then_some(Due::Periodic)
    }

    /// Writes the checkpoint of the end of `step` with `state`, atomically.
    pub fn write(&mut self, step: u64, state: &impl Serialize) -> Result<()> {
        let t = Instant::now();
        self.header.step = step;
        let header = &self.header;
        let mut length = 0u64;
        // The payload is encoded straight into the file through its hash (no copy of it in memory: 1.3 GB
        // at 10⁶ particles); its length and SHA-256 go into the preamble once it is written.
        write_atomic(&self.path, |w| {
            w.write_all(MAGIC)?;
            w.write_all(&FORMAT_VERSION.to_le_bytes())?;
            w.write_all(&[0; 40])?;
            let mut hashed = Hashed {
                inner: &mut *w,
                hash: Sha256::new(),
                length: 0,
            };
            postcard::to_io(header, &mut hashed).map_err(std::io::Error::other)?;
            postcard::to_io(state, &mut hashed).map_err(std::io::Error::other)?;
            let Hashed {
                hash, length: n, ..
            } = hashed;
            length = n;
            w.seek(std::io::SeekFrom::Start(12))?;
            w.write_all(&n.to_le_bytes())?;
            w.write_all(&hash.finalize())
        })?;
        self.last = Instant::now();
        self.last_step = Some(step);
        self.write_s += t.elapsed().as_secs_f64();
        self.written += 1;
        self.bytes = PREAMBLE as u64 + length;
        tracing::info!(
            "checkpoint of step {step} written ({:.1} MiB, {:.2} s)",
            self.bytes as f64 / 1048576.0,
            t.elapsed().as_secs_f64()
        );
        Ok(())
    }

    /// The error that stops the run after the checkpoint of `step`.
    pub fn stopped(&self, step: u64) -> Error {
        Error::Interrupted {
            message: format!(
                "stopped at the end of step {step}; the checkpoint {} holds it: the same command with --resume carries on (`sweep run` resumes its tasks by itself)",
                self.path.display()
            ),
        }
    }

    /// The run has stopped stepping: a signal from now on ends the process at once.
    pub fn release(&mut self) {
        self.active = None;
    }

    /// Removes the checkpoint (a finished or failed run, or a fresh start).
    pub fn remove(&self) -> Result<()> {
        match std::fs::remove_file(&self.path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(&self.path, e)),
            _ => Ok(()),
        }
    }

    /// What the manifest records: the checkpoints written, their time and the size of the last, the interval.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "written": self.written,
            "write_time_s": self.write_s,
            "last_bytes": self.bytes,
            "every_steps": self.every_steps,
            "every_s": self.every_s,
        })
    }
}

/// A writer that hashes and counts what goes through it.
struct Hashed<'a, W: Write> {
    inner: &'a mut W,
    hash: Sha256,
    length: u64,
}

impl<W: Write> Write for Hashed<'_, W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hash.update(&buf[..n]);
        self.length += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Decodes the state of a checkpoint's payload (after [`read`]); an error (exit code 2) names the file.
pub fn decode<T: serde::de::DeserializeOwned>(path: &Path, state: &[u8]) -> Result<T> {
    postcard::from_bytes(state).map_err(|e| Error::InputFile {
        file: path.to_path_buf(),
        message: format!(
            "the checkpoint's state cannot be decoded ({e}): it is not one this spacepack wrote; remove it or run without --resume"
        ),
    })
}

/// Reads and checks the checkpoint at `path`: its header and the bytes of its state; None when there is
/// no file. A file that is not a checkpoint, of another format version, truncated or not matching its
/// checksum is an error (exit code 2).
pub fn read(path: &Path) -> Result<Option<(Header, Vec<u8>)>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    let refuse = |what: String| Error::InputFile {
        file: path.to_path_buf(),
        message: format!("{what}: the checkpoint is refused; remove it or run without --resume"),
    };
    if bytes.len() < PREAMBLE || &bytes[..8] != MAGIC {
        return Err(refuse("not a spacepack checkpoint".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(refuse(format!(
            "checkpoint format version {version}, and this spacepack reads version {FORMAT_VERSION}"
        )));
    }
    let length = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let payload = &bytes[PREAMBLE..];
    if payload.len() as u64 != length {
        return Err(refuse(format!(
            "truncated or padded: its payload has {} bytes, its header says {length}",
            payload.len()
        )));
    }
    if Sha256::digest(payload).as_slice() != &bytes[20..52] {
        return Err(refuse(
            "corrupt: its payload does not match its SHA-256".into(),
        ));
    }
    let (header, state): (Header, &[u8]) = postcard::take_from_bytes(payload)
        .map_err(|e| refuse(format!("its header cannot be decoded ({e})")))?;
    // The state's bytes, without a second copy of them.
    let start = bytes.len() - state.len();
    let mut bytes = bytes;
    bytes.drain(..start);
    Ok(Some((header, bytes)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            scene_sha256: "ab".repeat(32),
            method: "compaction".into(),
            step: 0,
            seed: 7,
            spacepack_version: "0".into(),
        }
    }

    fn written(dir: &Path) -> PathBuf {
        let mut c = Checkpoints {
            path: dir.join(FILE),
            header: header(),
            every_steps: Some(3),
            every_s: None,
            stop_after: Some(5),
            last: Instant::now(),
            last_step: None,
            resumed_from: None,
            write_s: 0.0,
            written: 0,
            bytes: 0,
            active: Some(Active::new()),
        };
        assert_eq!(c.due(0), None);
        assert_eq!(c.due(2), None);
        assert_eq!(c.due(3), Some(Due::Periodic));
        assert_eq!(c.due(5), Some(Due::Stop));
        c.write(3, &(vec![1.5f64, -0.0, f64::MIN_POSITIVE], 42u64))
            .unwrap();
        // Not twice at the same step (a resumed run starts at the step it was written).
        assert_eq!(c.due(3), None);
        c.path.clone()
    }

    #[test]
    fn a_checkpoint_reads_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = written(dir.path());
        let (h, state) = read(&path).unwrap().unwrap();
        assert_eq!(
            h,
            Header {
                step: 3,
                ..header()
            }
        );
        let (v, n): (Vec<f64>, u64) = decode(&path, &state).unwrap();
        assert_eq!(n, 42);
        let bits: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
        assert_eq!(
            bits,
            [1.5f64, -0.0, f64::MIN_POSITIVE].map(f64::to_bits).to_vec()
        );
        assert!(read(&dir.path().join("none.bin")).unwrap().is_none());
    }

    #[test]
    fn a_truncated_corrupt_or_foreign_checkpoint_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = written(dir.path());
        let good = std::fs::read(&path).unwrap();
        let message = |bytes: &[u8]| {
            std::fs::write(&path, bytes).unwrap();
            let e = read(&path).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            e.to_string()
        };
        assert!(message(&good[..good.len() - 1]).contains("truncated"));
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(message(&flipped).contains("does not match its SHA-256"));
        let mut version = good.clone();
        version[8] = 9;
        assert!(message(&version).contains("format version 9"));
        assert!(message(b"step,box_edge_um\n").contains("not a spacepack checkpoint"));
        // A state of another shape is an error, not a misread.
        std::fs::write(&path, &good).unwrap();
        let (_, state) = read(&path).unwrap().unwrap();
        let e = decode::<(Vec<f64>, u64, String)>(&path, &state).unwrap_err();
        assert_eq!(e.exit_code(), 2);
    }
}
