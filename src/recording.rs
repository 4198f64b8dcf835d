//! run.mcap: the run folder as one MCAP recording, for Foxglove and any
//! MCAP reader.
//!
//! Written after the run, from the files the run folder already holds
//! (trajectory.csv, events.csv, faults.csv, supervision.csv,
//! intervals.csv): by `sailtow sim` once its files are flushed, and by
//! `finish::finish_run` (run, soak, replay) in the orchestrator after the
//! plant exited. So it is off the tick thread by construction, and a tick
//! still allocates nothing; and what the recording says is exactly what
//! the CSV files say.
//!
//! | topic | schema | one message per | log time |
//! |---|---|---|---|
//! | `/sail/<i>/state` | `sailtow.SailState` | trajectory.csv row of sail i (true state) | simulated |
//! | `/sail/<i>/control` | `sailtow.SailControl` | trajectory.csv row of sail i (applied; the last row: final) | simulated |
//! | `/formation/poses` | `foxglove.PosesInFrame` | output instant (every sail's position) | simulated |
//! | `/events` | `sailtow.Event` | events.csv row | simulated |
//! | `/faults` | `sailtow.Fault` | faults.csv row (loop runs) | simulated (tick · dt) |
//! | `/supervision` | `sailtow.SupervisionEvent` | supervision.csv row (run, soak, replay) | wall, since the orchestrator started |
//! | `/latency/intervals` | `sailtow.LatencyInterval` | intervals.csv row (loop runs) | wall, since the plant's tick loop started |
//!
//! A topic is written only when its file is in the folder; a last row
//! without its newline (a killed writer) is left out. Every schema
//! is a JSON Schema (schema encoding `jsonschema`), every message JSON
//! (message encoding `json`); a figure that is not finite is written
//! `null`. The publish time equals the log time. Times are nanoseconds
//! from the clock's origin (t = 0 of the run, or the start named above),
//! not since the Unix epoch. The chunks are not compressed (the `mcap`
//! crate without zstd and lz4).
//!
//! Not recorded (nothing in the run folder holds them yet): the sensed
//! states (after `[noise]`) and the commanded controls of each tick (the
//! trajectory's control columns are the applied accelerations).

use mcap::records::{MessageHeader, Metadata};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The recording's file name in a run folder.
pub const RECORDING_FILE: &str = "run.mcap";

/// The frame of every position (the paper's oxyz: asteroid-centred, x
/// along the asteroid's radius from the Sun, z along the orbit normal).
pub const FRAME_ID: &str = "oxyz";

/// Why run.mcap could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A run-folder file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// run.mcap could not be created.
    #[error("cannot create {}", path.display())]
    Create {
        /// run.mcap.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A row of a run-folder file is malformed.
    #[error("{}: line {line}: {what}", path.display())]
    Row {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// The MCAP file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// run.mcap.
        path: PathBuf,
        /// The writer's error.
        source: mcap::McapError,
    },
}

/// How many messages each topic got.
pub type TopicCounts = BTreeMap<String, u64>;

/// Seconds as nanoseconds from the clock's origin (a time before it, or
/// one that is not a number, as 0).
#[must_use]
pub fn ns_of_s(t_s: f64) -> u64 {
    (t_s * 1e9).round() as u64
}

fn number() -> Value {
    json!({ "type": ["number", "null"] })
}

fn vec3(what: &str) -> Value {
    json!({ "type": "array", "items": { "type": ["number", "null"] }, "minItems": 3, "maxItems": 3, "description": what })
}

fn object(title: &str, description: &str, props: Value) -> Value {
    let required: Vec<String> = props.as_object().map(|m| m.keys().cloned().collect()).unwrap_or_default();
    json!({ "title": title, "description": description, "type": "object", "properties": props, "required": required })
}

fn state_schema() -> Value {
    object(
        "sailtow.SailState",
        "A sail's true state in oxyz (trajectory.csv)",
        json!({
            "t_s": { "type": "number", "description": "simulated time [s]" },
            "sail": { "type": "integer", "minimum": 0 },
            "position_m": vec3("position r [m]"),
            "velocity_m_s": vec3("velocity [m/s]"),
        }),
    )
}

fn control_schema() -> Value {
    object(
        "sailtow.SailControl",
        "A sail's control acceleration (trajectory.csv's f columns)",
        json!({
            "t_s": { "type": "number", "description": "simulated time [s]" },
            "sail": { "type": "integer", "minimum": 0 },
            "accel_m_s2": vec3("control acceleration [m/s^2]"),
            "row": {
                "type": "string",
                "enum": ["applied", "final"],
                "description": "applied: held over the step from t_s; final: the last row, the commands at the final state (not applied)"
            },
        }),
    )
}

/// `foxglove.PosesInFrame`, one of Foxglove's well-known schemas, as its
/// JSON Schema defines it (timestamp, frame_id, poses of position and
/// orientation): the 3-D panel draws it.
fn poses_schema() -> Value {
    let xyz = |title: &str, keys: &[&str]| {
        let props: serde_json::Map<String, Value> =
            keys.iter().map(|k| ((*k).to_string(), json!({ "type": "number" }))).collect();
        json!({ "title": title, "type": "object", "properties": props, "required": keys })
    };
    json!({
        "title": "foxglove.PosesInFrame",
        "description": "An array of timestamped poses for an object or reference frame in 3D space",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "title": "time",
                "properties": {
                    "sec": { "type": "integer", "minimum": 0 },
                    "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
                },
                "description": "Timestamp of pose"
            },
            "frame_id": { "type": "string", "description": "Frame of reference for pose position and orientation" },
            "poses": {
                "type": "array",
                "items": {
                    "title": "foxglove.Pose",
                    "type": "object",
                    "properties": {
                        "position": xyz("foxglove.Vector3", &["x", "y", "z"]),
                        "orientation": xyz("foxglove.Quaternion", &["x", "y", "z", "w"])
                    },
                    "required": ["position", "orientation"]
                },
                "description": "Poses in 3D space"
            }
        },
        "required": ["timestamp", "frame_id", "poses"]
    })
}

fn event_schema() -> Value {
    object(
        "sailtow.Event",
        "A formation event (events.csv)",
        json!({
            "t_s": { "type": "number", "description": "simulated time [s]" },
            "kind": { "type": "string", "enum": ["avoidance", "close_approach"] },
            "i": { "type": "integer" },
            "j": { "type": "integer" },
            "distance_m": number(),
        }),
    )
}

fn fault_schema() -> Value {
    object(
        "sailtow.Fault",
        "An injected fault or a late or saturated control (faults.csv)",
        json!({
            "tick": { "type": "integer", "minimum": 0 },
            "t_s": { "type": "number", "description": "simulated time of the tick, tick * dt [s]" },
            "sail": { "type": ["integer", "null"], "description": "null: the plant" },
            "kind": { "type": "string" },
            "value": number(),
        }),
    )
}

fn supervision_schema() -> Value {
    object(
        "sailtow.SupervisionEvent",
        "A process exit or restart (supervision.csv)",
        json!({
            "t_wall_s": { "type": "number", "description": "wall time since the orchestrator started [s]" },
            "process": { "type": "string" },
            "event": { "type": "string" },
            "detail": { "type": "string" },
        }),
    )
}

fn interval_schema() -> Value {
    let count = || json!({ "type": "integer", "minimum": 0 });
    object(
        "sailtow.LatencyInterval",
        "One report period of a loop run (intervals.csv): counts in the interval, ticks so far, the round trip percentiles of the ticks whose controls all came in it (null when none did)",
        json!({
            "t_s": { "type": "number", "description": "wall time since the plant's tick loop started [s]" },
            "interval_s": { "type": "number" },
            "ticks": count(),
            "interval_ticks": count(),
            "interval_incomplete": count(),
            "interval_missed": count(),
            "interval_late": count(),
            "rtt_p50_us": number(),
            "rtt_p99_us": number(),
            "rtt_max_us": number(),
        }),
    )
}

/// The lines of a run-folder CSV after its header (None: no such file).
/// A last line without its newline is left out: a process killed while
/// it wrote (a wall limit's SIGKILL) leaves a torn row, and the recording
/// of such a run still holds every whole one.
fn csv_rows(dir: &Path, name: &str) -> Result<Option<(PathBuf, Vec<String>)>, RecordingError> {
    let path = dir.join(name);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|source| RecordingError::Read { path: path.clone(), source })?;
    let whole = text.rfind('\n').map_or("", |end| &text[..end]);
    let rows = whole.lines().skip(1).filter(|l| !l.is_empty()).map(str::to_string).collect();
    Ok(Some((path, rows)))
}

/// A field as a number (`NaN`, `inf` as Rust writes them); empty: None.
fn field(path: &Path, line: usize, s: &str) -> Result<Option<f64>, RecordingError> {
    if s.is_empty() {
        return Ok(None);
    }
    s.parse().map(Some).map_err(|_| RecordingError::Row {
        path: path.to_path_buf(),
        line,
        what: format!("{s:?} is not a number"),
    })
}

fn need(path: &Path, line: usize, s: &str) -> Result<f64, RecordingError> {
    field(path, line, s)?.ok_or_else(|| RecordingError::Row {
        path: path.to_path_buf(),
        line,
        what: "an empty field".into(),
    })
}

fn int(path: &Path, line: usize, s: &str) -> Result<u64, RecordingError> {
    s.parse().map_err(|_| RecordingError::Row { path: path.to_path_buf(), line, what: format!("{s:?} is not a count") })
}

fn fields<'a>(path: &Path, line: usize, l: &'a str, n: usize) -> Result<Vec<&'a str>, RecordingError> {
    let c: Vec<&str> = l.splitn(n, ',').collect();
    if c.len() == n {
        Ok(c)
    } else {
        Err(RecordingError::Row { path: path.to_path_buf(), line, what: format!("{l:?} has not {n} fields") })
    }
}

/// A JSON number (`null` when not finite, as serde_json writes it).
fn jnum(x: f64) -> Value {
    json!(x)
}

/// The MCAP writer with its channels, one sequence per channel.
struct Out {
    w: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channels: BTreeMap<String, (u16, u32)>,
    counts: TopicCounts,
}

/// The write error of `path`.
fn werr(path: &Path) -> impl FnOnce(mcap::McapError) -> RecordingError + '_ {
    move |source| RecordingError::Write { path: path.to_path_buf(), source }
}

impl Out {
    fn channel(&mut self, topic: &str, schema: &Value) -> Result<(), RecordingError> {
        let name = schema["title"].as_str().unwrap_or(topic).to_string();
        let data = serde_json::to_vec(schema).unwrap_or_default();
        let schema_id = self.w.add_schema(&name, "jsonschema", &data).map_err(werr(&self.path))?;
        let id = self.w.add_channel(schema_id, topic, "json", &BTreeMap::new()).map_err(werr(&self.path))?;
        self.channels.insert(topic.to_string(), (id, 0));
        self.counts.insert(topic.to_string(), 0);
        Ok(())
    }

    fn write(&mut self, topic: &str, time_ns: u64, msg: &Value) -> Result<(), RecordingError> {
        let Some((id, seq)) = self.channels.get_mut(topic) else { return Ok(()) };
        let header = MessageHeader { channel_id: *id, sequence: *seq, log_time: time_ns, publish_time: time_ns };
        *seq += 1;
        let data = serde_json::to_vec(msg).unwrap_or_default();
        self.w.write_to_known_channel(&header, &data).map_err(werr(&self.path))?;
        *self.counts.entry(topic.to_string()).or_default() += 1;
        Ok(())
    }
}

/// A run-folder file that the recording (and the live view,
/// [`crate::live`]) turns into messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// trajectory.csv: state, control and poses.
    Trajectory,
    /// events.csv.
    Events,
    /// faults.csv (loop runs).
    Faults,
    /// supervision.csv (run, soak, replay).
    Supervision,
    /// intervals.csv (loop runs).
    Intervals,
}

impl Source {
    /// Every source, in the order the recording writes them.
    pub const ALL: [Self; 5] = [Self::Trajectory, Self::Events, Self::Faults, Self::Supervision, Self::Intervals];

    /// Its file in the run folder.
    #[must_use]
    pub fn file(self) -> &'static str {
        match self {
            Self::Trajectory => "trajectory.csv",
            Self::Events => "events.csv",
            Self::Faults => "faults.csv",
            Self::Supervision => "supervision.csv",
            Self::Intervals => "intervals.csv",
        }
    }

    /// The topics its rows become, with their schemas, for `sails` sails.
    #[must_use]
    pub fn topics(self, sails: usize) -> Vec<(String, Value)> {
        match self {
            Self::Trajectory => {
                let mut t = Vec::with_capacity(2 * sails + 1);
                for i in 0..sails {
                    t.push((format!("/sail/{i}/state"), state_schema()));
                    t.push((format!("/sail/{i}/control"), control_schema()));
                }
                t.push(("/formation/poses".into(), poses_schema()));
                t
            }
            Self::Events => vec![("/events".into(), event_schema())],
            Self::Faults => vec![("/faults".into(), fault_schema())],
            Self::Supervision => vec![("/supervision".into(), supervision_schema())],
            Self::Intervals => vec![("/latency/intervals".into(), interval_schema())],
        }
    }
}

/// One message: its topic, its log time [ns from the clock's origin] and
/// its JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The topic.
    pub topic: String,
    /// The log time [ns].
    pub time_ns: u64,
    /// The message.
    pub json: Value,
}

/// Where a decoded message goes.
pub type Emit<'a> = dyn FnMut(Message) -> Result<(), RecordingError> + 'a;

/// Turns the rows of the run-folder files into messages, row by row (a
/// whole file for the recording, the rows written so far for the live
/// view). The formation's poses of an output instant are emitted when
/// the next instant's first row comes, or at [`Decoder::end`].
#[derive(Debug)]
pub struct Decoder {
    sails: usize,
    dt_s: f64,
    poses: Vec<Value>,
    pose_t: Option<f64>,
}

impl Decoder {
    /// A decoder for `sails` sails and a tick of `dt_s` (a fault's time is
    /// tick · dt).
    #[must_use]
    pub fn new(sails: usize, dt_s: f64) -> Self {
        Self { sails, dt_s, poses: Vec::with_capacity(sails), pose_t: None }
    }

    /// Row `line` (1 is the header) `l` of `src`'s file `path`. `final_row`:
    /// a trajectory row that is its sail's last (the commands at the final
    /// state; the live view cannot know it and passes false).
    ///
    /// # Errors
    /// A malformed row, named with its line; what `emit` returns.
    pub fn row(
        &mut self,
        src: Source,
        path: &Path,
        line: usize,
        l: &str,
        final_row: bool,
        emit: &mut Emit<'_>,
    ) -> Result<(), RecordingError> {
        let p = path;
        let msg =
            |topic: &str, t_s: f64, json: Value| Message { topic: topic.to_string(), time_ns: ns_of_s(t_s), json };
        match src {
            Source::Trajectory => {
                let (t, i, v) = trajectory_row(p, line, l, self.sails)?;
                if let Some(pt) = self.pose_t.filter(|pt| *pt != t) {
                    emit(self.poses_message(pt))?;
                }
                self.pose_t = Some(t);
                emit(msg(
                    &format!("/sail/{i}/state"),
                    t,
                    json!({ "t_s": t, "sail": i, "position_m": [jnum(v[0]), jnum(v[1]), jnum(v[2])], "velocity_m_s": [jnum(v[3]), jnum(v[4]), jnum(v[5])] }),
                ))?;
                let row = if final_row { "final" } else { "applied" };
                emit(msg(
                    &format!("/sail/{i}/control"),
                    t,
                    json!({ "t_s": t, "sail": i, "accel_m_s2": [jnum(v[6]), jnum(v[7]), jnum(v[8])], "row": row }),
                ))?;
                self.poses.push(json!({
                    "position": { "x": jnum(v[0]), "y": jnum(v[1]), "z": jnum(v[2]) },
                    "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 }
                }));
                Ok(())
            }
            Source::Events => {
                let c = fields(p, line, l, 5)?;
                let t = need(p, line, c[0])?;
                let m = json!({ "t_s": t, "kind": c[1], "i": int(p, line, c[2])?, "j": int(p, line, c[3])?, "distance_m": jnum(need(p, line, c[4])?) });
                emit(msg("/events", t, m))
            }
            Source::Faults => {
                let c = fields(p, line, l, 4)?;
                let k = int(p, line, c[0])?;
                let sail = if c[1] == "plant" { Value::Null } else { json!(int(p, line, c[1])?) };
                let t = k as f64 * self.dt_s;
                let m = json!({ "tick": k, "t_s": t, "sail": sail, "kind": c[2], "value": jnum(need(p, line, c[3])?) });
                emit(msg("/faults", t, m))
            }
            Source::Supervision => {
                let c = fields(p, line, l, 4)?;
                let t = need(p, line, c[0])?;
                let detail = c[3].strip_prefix('"').and_then(|d| d.strip_suffix('"')).unwrap_or(c[3]);
                emit(msg("/supervision", t, json!({ "t_wall_s": t, "process": c[1], "event": c[2], "detail": detail })))
            }
            Source::Intervals => {
                let c = fields(p, line, l, 10)?;
                let t = need(p, line, c[0])?;
                let opt = |s: &str| field(p, line, s).map(|x| x.map_or(Value::Null, jnum));
                let m = json!({
                    "t_s": t,
                    "interval_s": jnum(need(p, line, c[1])?),
                    "ticks": int(p, line, c[2])?,
                    "interval_ticks": int(p, line, c[3])?,
                    "interval_incomplete": int(p, line, c[4])?,
                    "interval_missed": int(p, line, c[5])?,
                    "interval_late": int(p, line, c[6])?,
                    "rtt_p50_us": opt(c[7])?,
                    "rtt_p99_us": opt(c[8])?,
                    "rtt_max_us": opt(c[9])?,
                });
                emit(msg("/latency/intervals", t, m))
            }
        }
    }

    /// The poses of the last output instant, once trajectory.csv ends.
    ///
    /// # Errors
    /// What `emit` returns.
    pub fn end(&mut self, emit: &mut Emit<'_>) -> Result<(), RecordingError> {
        match self.pose_t.take() {
            Some(t) => emit(self.poses_message(t)),
            None => Ok(()),
        }
    }

    fn poses_message(&mut self, t_s: f64) -> Message {
        let ns = ns_of_s(t_s);
        let json = json!({
            "timestamp": { "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 },
            "frame_id": FRAME_ID,
            "poses": std::mem::take(&mut self.poses),
        });
        Message { topic: "/formation/poses".into(), time_ns: ns, json }
    }
}

/// A trajectory.csv row: time, sail, position, velocity, control.
fn trajectory_row(p: &Path, line: usize, l: &str, sails: usize) -> Result<(f64, usize, [f64; 9]), RecordingError> {
    let c = fields(p, line, l, 11)?;
    let t = need(p, line, c[0])?;
    let i = int(p, line, c[1])? as usize;
    if i >= sails {
        return Err(RecordingError::Row { path: p.to_path_buf(), line, what: format!("sail {i} of {sails}") });
    }
    let mut v = [0.0; 9];
    for (k, x) in v.iter_mut().enumerate() {
        *x = need(p, line, c[k + 2])?;
    }
    Ok((t, i, v))
}

/// The `sailtow` metadata record: `meta` and the clocks.
#[must_use]
pub fn metadata(meta: &BTreeMap<String, String>) -> BTreeMap<String, String> {
    let mut m = meta.clone();
    m.insert("log_time".into(), "simulated time for state, control, poses, events, faults (ns since the run's t = 0); wall time for supervision (ns since the orchestrator started) and latency intervals (ns since the plant's tick loop started)".into());
    m.insert("publish_time".into(), "equal to log_time".into());
    m.insert("frame_id".into(), FRAME_ID.into());
    m.insert("not_recorded".into(), "sensed states; commanded controls per tick".into());
    m
}

/// Write `dir`/run.mcap from the run folder's files (see the module
/// docs): `sails` sails, `dt_s` the tick (a fault's time is tick · dt),
/// `meta` written as the metadata record `sailtow` (with the clocks).
/// Returns the messages per topic.
///
/// # Errors
/// A file that cannot be read or has a malformed row; a write error.
pub fn write_run_mcap(
    dir: &Path,
    sails: usize,
    dt_s: f64,
    meta: &BTreeMap<String, String>,
) -> Result<TopicCounts, RecordingError> {
    let path = dir.join(RECORDING_FILE);
    let file = File::create(&path).map_err(|source| RecordingError::Create { path: path.clone(), source })?;
    let w = mcap::WriteOptions::new().compression(None).create(BufWriter::new(file)).map_err(werr(&path))?;
    let mut out = Out { w, path, channels: BTreeMap::new(), counts: TopicCounts::new() };
    out.w.write_metadata(&Metadata { name: "sailtow".into(), metadata: metadata(meta) }).map_err(werr(&out.path))?;

    let mut dec = Decoder::new(sails, dt_s);
    for src in Source::ALL {
        let Some((p, rows)) = csv_rows(dir, src.file())? else { continue };
        for (topic, schema) in src.topics(sails) {
            out.channel(&topic, &schema)?;
        }
        // The last row of each sail is the final row (the commands at the
        // final state).
        let mut last = vec![usize::MAX; sails];
        if src == Source::Trajectory {
            for (no, l) in rows.iter().enumerate() {
                last[trajectory_row(&p, no + 2, l, sails)?.1] = no;
            }
        }
        let mut emit = |m: Message| out.write(&m.topic, m.time_ns, &m.json);
        for (no, l) in rows.iter().enumerate() {
            let final_row = src == Source::Trajectory && last.contains(&no);
            dec.row(src, &p, no + 2, l, final_row, &mut emit)?;
        }
        dec.end(&mut emit)?;
    }

    out.w.finish().map_err(werr(&out.path))?;
    Ok(out.counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runfolder::{EVENTS_HEADER, FAULTS_HEADER, INTERVALS_HEADER, SUPERVISION_HEADER, TRAJECTORY_HEADER};

    #[test]
    fn the_recording_reads_back_with_one_message_per_row_and_json_everywhere() {
        let d = std::env::temp_dir().join(format!("sailtow-recording-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let traj = format!(
            "{TRAJECTORY_HEADER}\n0,0,1,2,3,0,0,0,0.1,0,0\n0,1,4,5,6,0,0,0,0,0.2,0\n1,0,1,2,3,0,0,0,0.1,0,0\n1,1,4,5,NaN,0,0,0,0,0.2,0\n"
        );
        std::fs::write(d.join("trajectory.csv"), traj).unwrap();
        std::fs::write(d.join("events.csv"), format!("{EVENTS_HEADER}\n0.5,avoidance,0,1,99.5\n")).unwrap();
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n1,0,late,0\n1,plant,clock_jitter,1.5\n"))
            .unwrap();
        std::fs::write(d.join("supervision.csv"), format!("{SUPERVISION_HEADER}\n0.250,sail 1,restart,\"a, b\"\n"))
            .unwrap();
        std::fs::write(d.join("intervals.csv"), format!("{INTERVALS_HEADER}\n1.0,1.0,2,2,0,0,0,,,\n")).unwrap();
        let counts = write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap();
        let bytes = std::fs::read(d.join(RECORDING_FILE)).unwrap();
        let mut seen = TopicCounts::new();
        let mut last_fault_ns = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().expect("a schema");
            assert_eq!((schema.encoding.as_str(), m.channel.message_encoding.as_str()), ("jsonschema", "json"));
            let _: Value = serde_json::from_slice(&schema.data).unwrap();
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(m.log_time, m.publish_time);
            if m.channel.topic == "/faults" {
                last_fault_ns.push((m.log_time, v["sail"].clone()));
            }
            if m.channel.topic == "/sail/1/state" && v["t_s"] == json!(1.0) {
                assert!(v["position_m"][2].is_null(), "NaN is written null: {v}");
            }
            if m.channel.topic == "/sail/0/control" {
                assert_eq!(v["row"], if v["t_s"] == json!(1.0) { "final" } else { "applied" });
            }
            if m.channel.topic == "/supervision" {
                assert_eq!(v["detail"], "a, b");
            }
            *seen.entry(m.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(seen, counts);
        let expect: TopicCounts = [
            ("/events", 1),
            ("/faults", 2),
            ("/formation/poses", 2),
            ("/latency/intervals", 1),
            ("/sail/0/control", 2),
            ("/sail/0/state", 2),
            ("/sail/1/control", 2),
            ("/sail/1/state", 2),
            ("/supervision", 1),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        assert_eq!(counts, expect);
        // A fault's time is tick · dt.
        assert_eq!(last_fault_ns, vec![(2_000_000_000, json!(0)), (2_000_000_000, Value::Null)]);
        // A torn last row (a killed writer) is left out.
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n1,0,late,0\n2,0,la")).unwrap();
        assert_eq!(write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap()["/faults"], 1);
        // A malformed row is named with its line.
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n1,0,late,0\nx,0,late,0\n")).unwrap();
        let e = write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap_err().to_string();
        assert!(e.contains("faults.csv: line 3"), "{e}");
        std::fs::remove_dir_all(d).unwrap();
    }
}
