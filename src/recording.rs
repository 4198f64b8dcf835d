//! run.mcap: the run folder as one MCAP recording, for Foxglove and any
//! MCAP reader.
//!
//! Written after the run, from the files the run folder already holds
//! (trajectory.csv, controller_io.csv, events.csv, faults.csv,
//! supervision.csv, intervals.csv, the `.hgrm` files, summary.json): by `sailtow sim` once its files are flushed, and by
//! `finish::finish_run` (run, soak, replay) in the orchestrator after the
//! plant exited. So it is off the tick thread by construction, and a tick
//! still allocates nothing; and what the recording says is exactly what
//! the CSV files say.
//!
//! | topic | schema | one message per | log time |
//! |---|---|---|---|
//! | `/sail/<i>/state` | `sailtow.SailState` | trajectory.csv row of sail i (true state) | simulated |
//! | `/sail/<i>/control` | `sailtow.SailControl` | trajectory.csv row of sail i (applied; the last row: final) | simulated |
//! | `/sail/<i>/sensed_state` | `sailtow.SensedState` | controller_io.csv row of sail i (the state its controller was sent) | simulated |
//! | `/sail/<i>/commanded_control` | `sailtow.CommandedControl` | controller_io.csv row of sail i (what it commanded, null when nothing came; the status) | simulated |
//! | `/formation/poses` | `foxglove.PosesInFrame` | output instant (every sail's finite position) | simulated |
//! | `/events` | `sailtow.Event` | events.csv row | simulated |
//! | `/faults` | `sailtow.Fault` | faults.csv row (loop runs) | simulated (tick · dt) |
//! | `/supervision` | `sailtow.SupervisionEvent` | supervision.csv row (run, soak, replay) | wall, since the orchestrator started |
//! | `/latency/intervals` | `sailtow.LatencyInterval` | intervals.csv row (loop runs) | wall, since the plant's tick loop started |
//! | `/latency/histogram` | `sailtow.LatencyHistogram` | `.hgrm` file (loop runs: round_trip, its co-corrected and complete variants, per sail, state_one_way, sail_compute, tick_lateness), by file name | wall: the end of the plant's tick loop (summary.json `wall_s`), since it started |
//!
//! Sensed and commanded (controller_io.csv, written by the shared tick,
//! `crate::tick::SailIo`), per path:
//!
//! - sim, sampled control, and the plant (run, soak, bench, replay): the
//!   sensed state is what `Tick::begin` sent every controller, the true
//!   state through `[noise]` (bit-equal to the true state without noise;
//!   for a `dropout` what would have been sent). The commanded control
//!   is the one the plant accepted for the tick: in `sim` the law's
//!   output on the sensed state, in the plant the control that arrived in
//!   time. The applied control (`/sail/<i>/control`) is that command, or
//!   `loop.on_late`'s (held or zero) when none came, through the
//!   actuator (`[actuator]` errors, saturation).
//! - A sail that sent nothing this tick: commanded `null`, and the status
//!   says why: `late` (due, not in time), `dropout`, `drop_reply`,
//!   `freeze`, `crash` (injected), `replay_late` (a replay treats the
//!   recording's late control as not sent). In `sim` the law still runs
//!   for an injected-silent sail, and its output is discarded, as the
//!   plant never sees it: sim and lockstep write the same file.
//! - sim, continuous control: the law on the true state at every RK4
//!   stage; `[noise]`, `[actuator]` and `[faults]` are refused, so the
//!   sensed state is the true one and the commanded control (the law at
//!   the step's start) is the applied one; status `continuous`.
//! - The last row: the commands at the final state (status `final`; in
//!   the plant `final_missing`, commanded `null`, for a sail that did not
//!   answer it or a run interrupted); nothing is applied.
//!
//! A topic is written only when its file is in the folder; a last row
//! without its newline (a killed writer) is left out. Every schema
//! is a JSON Schema (schema encoding `jsonschema`), every message JSON
//! (message encoding `json`); a figure that is not finite is written
//! `null`, except in `/formation/poses`, whose coordinates Foxglove's
//! schema requires to be numbers: a sail with a position that is not
//! finite is left out of that instant's poses. The publish time equals
//! the log time. Times are nanoseconds
//! from the clock's origin (t = 0 of the run, or the start named above),
//! not since the Unix epoch. The chunks are not compressed (the `mcap`
//! crate without zstd and lz4).
//!
//! The `/latency/histogram` messages are the plant's whole-run
//! histograms as the `.hgrm` files hold them (HdrHistogram's percentile
//! distribution, values in µs, 5 ticks per half distance); they have no
//! instant of their own, and are logged at the end of the tick loop on
//! the clock of `/latency/intervals` (0 when summary.json has no finite
//! `wall_s`). The per-interval histograms of latency.hlog are not
//! recorded (intervals.csv has their percentiles).

use crate::runfolder::CONTROLLER_IO_FILE;
use crate::tick::IoStatus;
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

/// A sail's state in oxyz: `title`, `description`, `which` ("" or
/// "sensed ") before position and velocity.
fn a_state_schema(title: &str, description: &str, which: &str) -> Value {
    object(
        title,
        description,
        json!({
            "t_s": { "type": "number", "description": "simulated time [s]" },
            "sail": { "type": "integer", "minimum": 0 },
            "position_m": vec3(&format!("{which}position r [m]")),
            "velocity_m_s": vec3(&format!("{which}velocity [m/s]")),
        }),
    )
}

fn state_schema() -> Value {
    a_state_schema("sailtow.SailState", "A sail's true state in oxyz (trajectory.csv)", "")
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

fn sensed_state_schema() -> Value {
    a_state_schema(
        "sailtow.SensedState",
        "The state a sail's controller was sent in oxyz: the true state through [noise] (controller_io.csv)",
        "sensed ",
    )
}

fn commanded_schema() -> Value {
    let statuses: Vec<&str> = IoStatus::ALL.iter().map(|s| s.as_str()).collect();
    object(
        "sailtow.CommandedControl",
        "The control a sail commanded and the plant accepted for the tick, before the on-late policy and the actuator (controller_io.csv); the applied one is /sail/<i>/control",
        json!({
            "t_s": { "type": "number", "description": "simulated time [s]" },
            "sail": { "type": "integer", "minimum": 0 },
            "accel_m_s2": {
                "type": ["array", "null"],
                "items": { "type": ["number", "null"] },
                "minItems": 3,
                "maxItems": 3,
                "description": "commanded acceleration [m/s^2]; null: none came (see status)"
            },
            "status": {
                "type": "string",
                "enum": statuses,
                "description": "how the applied control came about: received (applied = the actuator of it), late, dropout, drop_reply, freeze, crash, replay_late (nothing came: on_late applied), continuous (the law, applied as is), final / final_missing (the last row, not applied)"
            },
            "saturated": { "type": "boolean", "description": "the actuator limited what it was given this tick" },
        }),
    )
}

fn histogram_schema() -> Value {
    let count = || json!({ "type": "integer", "minimum": 0 });
    object(
        "sailtow.LatencyHistogram",
        "A whole-run latency histogram of the plant (a .hgrm file: HdrHistogram's percentile distribution)",
        json!({
            "t_s": { "type": "number", "description": "wall time of the end of the plant's tick loop, since it started (summary.json wall_s) [s]" },
            "histogram": { "type": "string", "description": "its name: the .hgrm file's stem (round_trip, round_trip_sail0, state_one_way, ...)" },
            "percentiles": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "value_us": { "type": "number" },
                        "percentile": { "type": "number", "minimum": 0, "maximum": 1 },
                        "total_count": count(),
                    },
                    "required": ["value_us", "percentile", "total_count"]
                },
                "description": "the distribution: the value at or below which that fraction of the samples lies, and how many they are"
            },
            "mean_us": number(),
            "stddev_us": number(),
            "max_us": number(),
            "total_count": count(),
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
    /// controller_io.csv: sensed state and commanded control.
    ControllerIo,
}

impl Source {
    /// Every source, in the order the recording writes them.
    pub const ALL: [Self; 6] =
        [Self::Trajectory, Self::ControllerIo, Self::Events, Self::Faults, Self::Supervision, Self::Intervals];

    /// Its file in the run folder.
    #[must_use]
    pub fn file(self) -> &'static str {
        match self {
            Self::Trajectory => "trajectory.csv",
            Self::Events => "events.csv",
            Self::Faults => "faults.csv",
            Self::Supervision => "supervision.csv",
            Self::Intervals => "intervals.csv",
            Self::ControllerIo => CONTROLLER_IO_FILE,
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
            Self::ControllerIo => (0..sails)
                .flat_map(|i| {
                    [
                        (format!("/sail/{i}/sensed_state"), sensed_state_schema()),
                        (format!("/sail/{i}/commanded_control"), commanded_schema()),
                    ]
                })
                .collect(),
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
                emit(msg(&format!("/sail/{i}/state"), t, state_json(t, i, &v)))?;
                let row = if final_row { "final" } else { "applied" };
                emit(msg(
                    &format!("/sail/{i}/control"),
                    t,
                    json!({ "t_s": t, "sail": i, "accel_m_s2": [jnum(v[6]), jnum(v[7]), jnum(v[8])], "row": row }),
                ))?;
                // Foxglove's PosesInFrame requires numbers: a position that
                // is not finite has no pose.
                if v[..3].iter().all(|x| x.is_finite()) {
                    self.poses.push(json!({
                        "position": { "x": v[0], "y": v[1], "z": v[2] },
                        "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 }
                    }));
                }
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
            Source::ControllerIo => {
                let c = fields(p, line, l, 13)?;
                let (t, i, v) = sail_row::<6>(p, line, &c, self.sails)?;
                let cmd = [field(p, line, c[8])?, field(p, line, c[9])?, field(p, line, c[10])?];
                let accel = match cmd {
                    [Some(x), Some(y), Some(z)] => json!([jnum(x), jnum(y), jnum(z)]),
                    [None, None, None] => Value::Null,
                    _ => {
                        let what = "a commanded control with some components empty".to_string();
                        return Err(RecordingError::Row { path: p.to_path_buf(), line, what });
                    }
                };
                let Some(status) = IoStatus::ALL.iter().find(|s| s.as_str() == c[11]) else {
                    let what = format!("{:?} is not a status", c[11]);
                    return Err(RecordingError::Row { path: p.to_path_buf(), line, what });
                };
                let saturated = match c[12] {
                    "0" => false,
                    "1" => true,
                    x => {
                        let what = format!("saturated {x:?} is not 0 or 1");
                        return Err(RecordingError::Row { path: p.to_path_buf(), line, what });
                    }
                };
                emit(msg(&format!("/sail/{i}/sensed_state"), t, state_json(t, i, &v)))?;
                emit(msg(
                    &format!("/sail/{i}/commanded_control"),
                    t,
                    json!({ "t_s": t, "sail": i, "accel_m_s2": accel, "status": status.as_str(), "saturated": saturated }),
                ))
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
    sail_row(p, line, &fields(p, line, l, 11)?, sails)
}

/// A per-sail row's time, sail (one of `sails`) and the `N` numbers after
/// them.
fn sail_row<const N: usize>(
    p: &Path,
    line: usize,
    c: &[&str],
    sails: usize,
) -> Result<(f64, usize, [f64; N]), RecordingError> {
    let t = need(p, line, c[0])?;
    let i = int(p, line, c[1])? as usize;
    if i >= sails {
        return Err(RecordingError::Row { path: p.to_path_buf(), line, what: format!("sail {i} of {sails}") });
    }
    let mut v = [0.0; N];
    for (k, x) in v.iter_mut().enumerate() {
        *x = need(p, line, c[k + 2])?;
    }
    Ok((t, i, v))
}

/// A state message: time, sail, position and velocity (`v[..6]`).
fn state_json(t_s: f64, sail: usize, v: &[f64]) -> Value {
    json!({ "t_s": t_s, "sail": sail, "position_m": [jnum(v[0]), jnum(v[1]), jnum(v[2])], "velocity_m_s": [jnum(v[3]), jnum(v[4]), jnum(v[5])] })
}

/// The topic of the `.hgrm` histograms.
pub const HISTOGRAM_TOPIC: &str = "/latency/histogram";

/// A `.hgrm` file as a `/latency/histogram` message at `t_s`: its rows
/// (value µs, percentile, total count; the fourth column, 1/(1−p), is
/// left out) and its footer's mean, standard deviation, max and count.
///
/// # Errors
/// A row or footer that does not parse, named with its line.
pub fn hgrm_message(path: &Path, text: &str, t_s: f64) -> Result<Message, RecordingError> {
    let bad = |line: usize, what: String| RecordingError::Row { path: path.to_path_buf(), line, what };
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut rows = Vec::new();
    let mut footer = BTreeMap::new();
    for (no, l) in text.lines().enumerate() {
        let line = no + 1;
        let t = l.trim();
        if t.is_empty() || t.starts_with("Value") {
            continue;
        }
        if let Some(f) = t.strip_prefix("#[").and_then(|f| f.strip_suffix(']')) {
            for kv in f.split(',') {
                let Some((k, v)) = kv.split_once('=') else { return Err(bad(line, format!("{t:?}: not key = value"))) };
                footer.insert(k.trim().to_string(), v.trim().to_string());
            }
            continue;
        }
        let c: Vec<&str> = t.split_whitespace().collect();
        let num = |k: usize| -> Result<f64, RecordingError> {
            c.get(k).and_then(|x| x.parse().ok()).ok_or_else(|| bad(line, format!("{t:?}: not value percentile count")))
        };
        let count =
            c.get(2).and_then(|x| x.parse::<u64>().ok()).ok_or_else(|| bad(line, format!("{t:?}: no count")))?;
        rows.push(json!({ "value_us": jnum(num(0)?), "percentile": jnum(num(1)?), "total_count": count }));
    }
    let fig = |k: &str| -> Result<f64, RecordingError> {
        footer
            .get(k)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad(0, format!("no {k} in the footer (line 0: the whole file)")))
    };
    let total: u64 = footer
        .get("Total count")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| bad(0, "no Total count in the footer".into()))?;
    let json = json!({
        "t_s": t_s,
        "histogram": name,
        "percentiles": rows,
        "mean_us": jnum(fig("Mean")?),
        "stddev_us": jnum(fig("StdDeviation")?),
        "max_us": jnum(fig("Max")?),
        "total_count": total,
    });
    Ok(Message { topic: HISTOGRAM_TOPIC.into(), time_ns: ns_of_s(t_s), json })
}

/// The `/latency/histogram` topic and its schema.
#[must_use]
pub fn histogram_topic() -> (String, Value) {
    (HISTOGRAM_TOPIC.to_string(), histogram_schema())
}

/// The `/latency/histogram` messages of `dir`: one per `.hgrm` file, by
/// file name, logged at summary.json's `wall_s` (0 when it has none).
///
/// # Errors
/// A file that cannot be read or does not parse.
pub fn histogram_messages(dir: &Path) -> Result<Vec<Message>, RecordingError> {
    let read = |path: &Path| {
        std::fs::read_to_string(path).map_err(|source| RecordingError::Read { path: path.to_path_buf(), source })
    };
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "hgrm") && p.is_file())
            .collect(),
        Err(source) => return Err(RecordingError::Read { path: dir.to_path_buf(), source }),
    };
    if files.is_empty() {
        return Ok(Vec::new());
    }
    files.sort();
    let summary = dir.join(crate::runfolder::SUMMARY_FILE);
    let wall_s = if summary.is_file() {
        serde_json::from_str::<Value>(&read(&summary)?)
            .ok()
            .and_then(|v| v["wall_s"].as_f64())
            .filter(|x| x.is_finite())
    } else {
        None
    };
    let t_s = wall_s.unwrap_or(0.0).max(0.0);
    files.iter().map(|p| hgrm_message(p, &read(p)?, t_s)).collect()
}

/// The `sailtow` metadata record: `meta` and the clocks.
#[must_use]
pub fn metadata(meta: &BTreeMap<String, String>) -> BTreeMap<String, String> {
    let mut m = meta.clone();
    m.insert("log_time".into(), "simulated time for state, control, sensed state, commanded control, poses, events, faults (ns since the run's t = 0); wall time for supervision (ns since the orchestrator started), latency intervals and latency histograms (ns since the plant's tick loop started; a histogram at the loop's end)".into());
    m.insert("publish_time".into(), "equal to log_time".into());
    m.insert("frame_id".into(), FRAME_ID.into());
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
    let hists = histogram_messages(dir)?;
    if !hists.is_empty() {
        out.channel(HISTOGRAM_TOPIC, &histogram_schema())?;
        for m in hists {
            out.write(&m.topic, m.time_ns, &m.json)?;
        }
    }

    out.w.finish().map_err(werr(&out.path))?;
    Ok(out.counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runfolder::{
        CONTROLLER_IO_HEADER, EVENTS_HEADER, FAULTS_HEADER, INTERVALS_HEADER, SUPERVISION_HEADER, TRAJECTORY_HEADER,
    };

    /// A JSON type as Foxglove's JSON Schemas name them.
    fn is(v: &Value, ty: &str) -> bool {
        match ty {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_u64() || v.is_i64(),
            _ => false,
        }
    }

    /// `foxglove.PosesInFrame` as Foxglove publishes its JSON Schema
    /// (foxglove/foxglove-sdk, schemas/jsonschema/PosesInFrame.json),
    /// transcribed: (path, type, required keys with their types).
    /// A node of the transcription: its path, its type, its required keys
    /// with their types.
    type Node = (&'static str, &'static str, &'static [(&'static str, &'static str)]);

    const FOXGLOVE_POSES_IN_FRAME: &[Node] = &[
        ("", "object", &[("timestamp", "object"), ("frame_id", "string"), ("poses", "array")]),
        // Not required by Foxglove's schema, but typed: sec, nsec integers ≥ 0.
        ("timestamp", "object", &[]),
        ("poses[]", "object", &[("position", "object"), ("orientation", "object")]),
        ("poses[].position", "object", &[("x", "number"), ("y", "number"), ("z", "number")]),
        ("poses[].orientation", "object", &[("x", "number"), ("y", "number"), ("z", "number"), ("w", "number")]),
    ];

    /// A message checked structurally against [`FOXGLOVE_POSES_IN_FRAME`].
    fn check_poses_in_frame(v: &Value) {
        for (path, ty, required) in FOXGLOVE_POSES_IN_FRAME {
            let nodes: Vec<&Value> = match *path {
                "" => vec![v],
                "timestamp" => vec![&v["timestamp"]],
                _ => {
                    let poses = v["poses"].as_array().expect("poses is an array");
                    match path.strip_prefix("poses[]").unwrap() {
                        "" => poses.iter().collect(),
                        key => poses.iter().map(|p| &p[&key[1..]]).collect(),
                    }
                }
            };
            for n in nodes {
                assert!(is(n, ty), "{path} is not {ty}: {v}");
                for (k, kty) in *required {
                    assert!(is(&n[*k], kty), "{path}.{k} is not a {kty}: {v}");
                }
            }
        }
        let ts = &v["timestamp"];
        assert!(
            is(&ts["sec"], "integer") && is(&ts["nsec"], "integer") && ts["nsec"].as_u64().unwrap() < 1_000_000_000
        );
    }

    /// Our schema says what Foxglove's says: the same required keys and
    /// types at every level of the transcription.
    fn check_poses_schema(s: &Value) {
        let req = |n: &Value| -> Vec<String> {
            let mut r: Vec<String> =
                n["required"].as_array().unwrap().iter().map(|x| x.as_str().unwrap().into()).collect();
            r.sort();
            r
        };
        assert_eq!(s["title"], "foxglove.PosesInFrame");
        for (path, ty, required) in FOXGLOVE_POSES_IN_FRAME {
            let node = match *path {
                "" => s,
                "timestamp" => &s["properties"]["timestamp"],
                "poses[]" => &s["properties"]["poses"]["items"],
                p => &s["properties"]["poses"]["items"]["properties"][p.strip_prefix("poses[].").unwrap()],
            };
            assert_eq!(node["type"], *ty, "{path}");
            if !required.is_empty() {
                let mut want: Vec<String> = required.iter().map(|(k, _)| (*k).to_string()).collect();
                want.sort();
                assert_eq!(req(node), want, "{path}");
                for (k, kty) in *required {
                    assert_eq!(node["properties"][*k]["type"], *kty, "{path}.{k}");
                }
            }
        }
        let ts = &s["properties"]["timestamp"]["properties"];
        assert_eq!(
            (&ts["sec"]["type"], &ts["nsec"]["type"], &ts["nsec"]["maximum"]),
            (&json!("integer"), &json!("integer"), &json!(999_999_999))
        );
        assert_eq!(s["properties"]["poses"]["items"]["title"], "foxglove.Pose");
    }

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
        let io = format!(
            "{CONTROLLER_IO_HEADER}\n0,0,1.5,2,3,0,0,0,0.2,0,0,received,1\n0,1,4,5,6,0,0,0,,,,drop_reply,0\n1,0,1,2,3,0,0,0,0.1,0,0,final,0\n1,1,4,5,NaN,0,0,0,,,,final_missing,0\n"
        );
        std::fs::write(d.join(CONTROLLER_IO_FILE), io).unwrap();
        let mut h = crate::measure::new_histogram();
        for ns in [10_000, 20_000, 30_000, 1_000_000] {
            h.record(ns).unwrap();
        }
        std::fs::write(d.join("round_trip.hgrm"), crate::measure::hgrm(&h)).unwrap();
        std::fs::write(d.join("tick_lateness.hgrm"), crate::measure::hgrm(&crate::measure::new_histogram())).unwrap();
        std::fs::write(d.join(crate::runfolder::SUMMARY_FILE), r#"{"wall_s": 2.5}"#).unwrap();
        let counts = write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap();
        let bytes = std::fs::read(d.join(RECORDING_FILE)).unwrap();
        let mut seen = TopicCounts::new();
        let mut last_fault_ns = Vec::new();
        let mut hists = Vec::new();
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
            if m.channel.topic == "/formation/poses" {
                check_poses_schema(&serde_json::from_slice(&schema.data).unwrap());
                check_poses_in_frame(&v);
                let n = v["poses"].as_array().unwrap().len();
                assert_eq!(n, if m.log_time == 0 { 2 } else { 1 }, "a position that is not finite has no pose: {v}");
            }
            if m.channel.topic == "/sail/0/sensed_state" && m.log_time == 0 {
                assert_eq!(schema.name, "sailtow.SensedState");
                assert_eq!(v["position_m"], json!([1.5, 2.0, 3.0]));
            }
            if m.channel.topic.ends_with("/commanded_control") {
                assert_eq!(schema.name, "sailtow.CommandedControl");
                let want = match (v["sail"].as_u64().unwrap(), m.log_time) {
                    (0, 0) => {
                        json!({ "t_s": 0.0, "sail": 0, "accel_m_s2": [0.2, 0.0, 0.0], "status": "received", "saturated": true })
                    }
                    (1, 0) => {
                        json!({ "t_s": 0.0, "sail": 1, "accel_m_s2": null, "status": "drop_reply", "saturated": false })
                    }
                    (0, _) => {
                        json!({ "t_s": 1.0, "sail": 0, "accel_m_s2": [0.1, 0.0, 0.0], "status": "final", "saturated": false })
                    }
                    _ => {
                        json!({ "t_s": 1.0, "sail": 1, "accel_m_s2": null, "status": "final_missing", "saturated": false })
                    }
                };
                assert_eq!(v, want);
            }
            if m.channel.topic == HISTOGRAM_TOPIC {
                assert_eq!(m.log_time, 2_500_000_000, "at the end of the tick loop (summary.json wall_s)");
                hists.push(v.clone());
            }
            *seen.entry(m.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(seen, counts);
        let expect: TopicCounts = [
            ("/events", 1),
            ("/faults", 2),
            ("/formation/poses", 2),
            ("/latency/intervals", 1),
            ("/latency/histogram", 2),
            ("/sail/0/commanded_control", 2),
            ("/sail/0/control", 2),
            ("/sail/0/sensed_state", 2),
            ("/sail/0/state", 2),
            ("/sail/1/commanded_control", 2),
            ("/sail/1/control", 2),
            ("/sail/1/sensed_state", 2),
            ("/sail/1/state", 2),
            ("/supervision", 1),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        assert_eq!(counts, expect);
        // The sensed state has the true state's shape.
        let keys = |s: Value| s["properties"].as_object().unwrap().keys().cloned().collect::<Vec<_>>();
        assert_eq!(keys(state_schema()), keys(sensed_state_schema()));
        // The histograms by file name, as their .hgrm files say.
        assert_eq!(
            (hists[0]["histogram"].as_str(), hists[1]["histogram"].as_str()),
            (Some("round_trip"), Some("tick_lateness"))
        );
        assert_eq!((&hists[0]["total_count"], &hists[1]["total_count"]), (&json!(4), &json!(0)));
        let p = hists[0]["percentiles"].as_array().unwrap();
        assert_eq!(p.last().unwrap()["percentile"], json!(1.0));
        assert_eq!(p.last().unwrap()["total_count"], json!(4));
        assert!((p.last().unwrap()["value_us"].as_f64().unwrap() - 1000.0).abs() < 1.0, "{p:?}");
        assert!((hists[0]["max_us"].as_f64().unwrap() - 1000.0).abs() < 1.0);
        assert!(hists[1]["percentiles"].as_array().unwrap().is_empty());
        // A fault's time is tick · dt.
        assert_eq!(last_fault_ns, vec![(2_000_000_000, json!(0)), (2_000_000_000, Value::Null)]);
        // A torn last row (a killed writer) is left out.
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n1,0,late,0\n2,0,la")).unwrap();
        assert_eq!(write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap()["/faults"], 1);
        // A malformed row is named with its line.
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n1,0,late,0\nx,0,late,0\n")).unwrap();
        let e = write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap_err().to_string();
        assert!(e.contains("faults.csv: line 3"), "{e}");
        std::fs::write(d.join("faults.csv"), format!("{FAULTS_HEADER}\n")).unwrap();
        std::fs::write(
            d.join(CONTROLLER_IO_FILE),
            format!("{CONTROLLER_IO_HEADER}\n0,0,1,2,3,0,0,0,0.2,,0,received,0\n"),
        )
        .unwrap();
        let e = write_run_mcap(&d, 2, 2.0, &BTreeMap::new()).unwrap_err().to_string();
        assert!(e.contains("controller_io.csv: line 2") && e.contains("some components empty"), "{e}");
        std::fs::remove_dir_all(d).unwrap();
    }
}
