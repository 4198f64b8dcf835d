//! TOML text (+ `--set KEY=VALUE` overrides) → checked values → [`Scenario`].
//!
//! The text is parsed into a [`toml::Table`], the overrides are applied,
//! and the table is walked against [`SCHEMA`]; every problem is collected
//! (unknown section or key, wrong type, out of range, bad word, cross-field
//! conflicts) before anything is built. Defaults come from [`SCHEMA`] only.
//! Pure: the caller reads the file.
//!
//! ```
//! let s = sailtow::scenario::parse("[sail]\ncount = 3\n", "mini").unwrap();
//! assert_eq!(s.sail.count, 3);
//! assert_eq!(s.orbit.rho0_m, 206.0); // default
//! let e = sailtow::scenario::parse("[sail]\nmass_kg = -1\n", "bad").unwrap_err();
//! assert_eq!(e.to_string(), "scenario bad: 1 problem(s)\n  sail.mass_kg = -1: must be a finite number > 0");
//! ```

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use toml::{Table, Value};

use super::schema::{self, KeyDefault, KeyKind, KeySpec, SCHEMA, fmt_num};
use super::{
    ActuatorSection, AvoidGain, AvoidRule, ControlMode, ControllerKind, ControllerSection, DelayKind, DynamicsSection,
    FaultsSection, InitialOffsets, InitialSection, InitialVelocity, LoopMode, LoopSection, LooseSection, Mission,
    ModelKind, NetworkDirection, NetworkSection, NoiseSection, OnLate, OnSailExit, OrbitSection, PerturbationKind,
    PerturbationSection, RandomShape, RunSection, SailProcesses, SailSection, Scenario, SupervisionSection,
    TightSection,
};
use super::{MAX_REALTIME_S, MAX_TICKS, MAX_TRAJECTORY_ROWS};

/// One thing wrong with a scenario.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// Dotted key path (`"sail.mass_kg"`, `"initial.offsets_m[2]"`); `""`
    /// for a problem with the whole text (TOML syntax).
    pub key: String,
    /// The value as written (TOML notation); `""` when there is none to show.
    pub value: String,
    /// What is wrong or what is allowed, lower-case, no trailing period.
    pub message: String,
}

impl Problem {
    fn new(key: impl Into<String>, value: impl Into<String>, message: impl Into<String>) -> Self {
        Self { key: key.into(), value: value.into(), message: message.into() }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.key.is_empty(), self.value.is_empty()) {
            (true, _) => write!(f, "{}", self.message),
            (false, true) => write!(f, "{}: {}", self.key, self.message),
            (false, false) => write!(f, "{} = {}: {}", self.key, self.value, self.message),
        }
    }
}

/// A scenario that does not validate: every problem found, in schema order.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", render(.name, .problems))]
pub struct ScenarioError {
    /// The scenario's name (file path or "loose (embedded)").
    pub name: String,
    /// Everything wrong with it (never empty).
    pub problems: Vec<Problem>,
}

fn render(name: &str, problems: &[Problem]) -> String {
    let mut s = format!("scenario {name}: {} problem(s)", problems.len());
    for p in problems {
        s.push_str("\n  ");
        s.push_str(&p.to_string());
    }
    s
}

/// Parse and validate a scenario file's text; `name` says where it came
/// from (it is kept in [`Scenario::name`] and in errors).
///
/// # Errors
/// Every problem with the text, each with its key path and value.
pub fn parse(text: &str, name: &str) -> Result<Scenario, ScenarioError> {
    parse_with_overrides(text, name, &[])
}

/// As [`parse`], after applying `overrides`, each `"KEY=VALUE"` with a
/// dotted key path (`dynamics.model=simplified`, `sail.count=4`,
/// `initial.offsets_m=[[1,0,0],[0,1,0]]`). VALUE is read as a TOML value,
/// or else taken as a string. Later overrides of the same key win.
///
/// # Errors
/// Every problem with the text and the overrides.
pub fn parse_with_overrides(text: &str, name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    let mut problems = Vec::new();
    let table = match text.parse::<Table>() {
        Ok(t) => Some(t),
        Err(e) => {
            problems.push(syntax_problem(text, &e));
            None
        }
    };
    let sets: Vec<(&'static KeySpec, Value)> =
        overrides.iter().filter_map(|o| parse_override(o).map_err(|p| problems.push(p)).ok()).collect();
    let fail = |problems| ScenarioError { name: name.to_owned(), problems };
    let Some(mut table) = table else { return Err(fail(problems)) };
    for (spec, value) in sets {
        // A table where the schema has a value (`gamma_deg = {a = 1}`)
        // gives the file keys the schema lacks; a --set of the value does
        // not make them go away, so the file's table is reported.
        if let Some(existing) = get_path(&table, spec.path).filter(|v| v.is_table()) {
            let _ = check_value(spec, existing, &mut problems);
        }
        set_path(&mut table, spec.path, value);
    }
    let mut checked = Checked::default();
    let mut found = Vec::new();
    walk(&table, "", &mut checked, &mut found);
    checked.fill_defaults(&mut found);
    found.sort_by_key(|p| schema::order(p.key.split('[').next().unwrap_or("")));
    problems.extend(found);
    cross_check(&checked, &mut problems);
    if problems.is_empty() { Ok(build(&checked, name)) } else { Err(fail(problems)) }
}

/// A TOML syntax error, with its line and column (1-based).
fn syntax_problem(text: &str, e: &toml::de::Error) -> Problem {
    let message = e.message().trim().to_owned();
    let at = e.span().map(|span| {
        let before = text.get(..span.start).unwrap_or(text);
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        format!(" at line {line}, column {col}")
    });
    Problem::new("", "", format!("toml syntax error{}: {message}", at.unwrap_or_default()))
}

/// `KEY=VALUE` → the key's spec and the value.
fn parse_override(raw: &str) -> Result<(&'static KeySpec, Value), Problem> {
    let bad = || Problem::new("", "", format!("--set needs KEY=VALUE, got {raw:?} (e.g. --set sail.count=4)"));
    let (key, value) = raw.split_once('=').ok_or_else(bad)?;
    let (key, value) = (key.trim(), value.trim());
    if key.is_empty() {
        return Err(bad());
    }
    let Some(spec) = schema::find(key) else {
        let (section, name) = key.rsplit_once('.').unwrap_or(("", key));
        let hint = if schema::is_section(key) {
            format!("[{key}] is a section; --set takes a key: {}", schema::allowed_in(key).join(", "))
        } else if schema::is_section(section) {
            unknown_hint(section, name)
        } else {
            format!("no section [{section}]; sections: {}", schema::allowed_in("").join(", "))
        };
        return Err(Problem::new(key, value, format!("unknown key in --set; {hint}")));
    };
    let value = value.parse::<Value>().unwrap_or_else(|_| Value::String(value.to_owned()));
    Ok((spec, value))
}

/// Put `value` at the dotted `path`, making tables on the way. Where a
/// section on the way is not a table the walk reports that, so leave it.
/// The value at dotted `path` in `table`, if there is one.
fn get_path<'a>(table: &'a Table, path: &str) -> Option<&'a Value> {
    let (parents, last) = path.rsplit_once('.').unwrap_or(("", path));
    let mut t = table;
    for p in parents.split('.').filter(|p| !p.is_empty()) {
        t = t.get(p)?.as_table()?;
    }
    t.get(last)
}

fn set_path(table: &mut Table, path: &str, value: Value) {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().unwrap_or(path);
    let mut t = table;
    for p in parts {
        let entry = t.entry(p.to_owned()).or_insert_with(|| Value::Table(Table::new()));
        let Some(next) = entry.as_table_mut() else { return };
        t = next;
    }
    t.insert(last.to_owned(), value);
}

/// "allowed in [sail]: count, mass_kg, … (did you mean mass_kg?)"
fn unknown_hint(section: &str, name: &str) -> String {
    let place = if section.is_empty() { "sections".to_owned() } else { format!("allowed in [{section}]") };
    let s = format!("{place}: {}", schema::allowed_in(section).join(", "));
    let near = schema::names_in(section)
        .into_iter()
        .map(|c| (edit_distance(c, name), c))
        .filter(|&(d, c)| d <= 2 && d < c.len())
        .min();
    match near {
        Some((_, c)) => format!("{s} (did you mean {c}?)"),
        None => s,
    }
}

/// Levenshtein distance, for "did you mean".
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// A checked value of one key.
#[derive(Debug, Clone, PartialEq)]
enum Val {
    Float(f64),
    Int(i64),
    Word(String),
    Bool(bool),
    Seed(u64),
    Vec3s(Vec<[f64; 3]>),
    Vec3([f64; 3]),
    Floats(Vec<f64>),
    Ints(Vec<i64>),
}

/// The checked values, by key path: the valid ones given, then defaults.
#[derive(Debug, Default)]
struct Checked {
    vals: BTreeMap<&'static str, Val>,
    /// Keys present in the table (valid or not).
    given: BTreeSet<&'static str>,
    /// Keys the builder has read (a test checks it reads them all).
    read: RefCell<BTreeSet<&'static str>>,
}

impl Checked {
    fn fill_defaults(&mut self, problems: &mut Vec<Problem>) {
        for k in SCHEMA {
            if self.given.contains(k.path) {
                continue;
            }
            let v = match k.default {
                KeyDefault::Required => {
                    problems.push(Problem::new(k.path, "", format!("is required: {}", k.kind.allowed())));
                    continue;
                }
                KeyDefault::Optional => continue,
                KeyDefault::Float(x) => Val::Float(x),
                KeyDefault::Int(n) => Val::Int(n),
                KeyDefault::Word(w) => Val::Word(w.to_owned()),
                KeyDefault::Bool(b) => Val::Bool(b),
                KeyDefault::Seed(s) => Val::Seed(s),
                KeyDefault::Vec3(v) => Val::Vec3(v),
            };
            self.vals.insert(k.path, v);
        }
    }

    fn get(&self, path: &'static str) -> Option<&Val> {
        assert!(schema::find(path).is_some(), "bug: {path} is not in the scenario schema");
        self.read.borrow_mut().insert(path);
        self.vals.get(path)
    }

    fn bug(path: &str, v: Option<&Val>) -> ! {
        panic!("bug: scenario key {path} is missing or of another kind after validation: {v:?}")
    }

    fn float(&self, path: &'static str) -> f64 {
        self.opt_float(path).unwrap_or_else(|| Self::bug(path, None))
    }

    fn opt_float(&self, path: &'static str) -> Option<f64> {
        match self.get(path) {
            Some(Val::Float(x)) => Some(*x),
            None => None,
            v => Self::bug(path, v),
        }
    }

    fn flag(&self, path: &'static str) -> bool {
        match self.get(path) {
            Some(Val::Bool(b)) => *b,
            v => Self::bug(path, v),
        }
    }

    fn int(&self, path: &'static str) -> i64 {
        match self.get(path) {
            Some(Val::Int(n)) => *n,
            v => Self::bug(path, v),
        }
    }

    fn opt_int(&self, path: &'static str) -> Option<i64> {
        match self.get(path) {
            Some(Val::Int(n)) => Some(*n),
            None => None,
            v => Self::bug(path, v),
        }
    }

    fn word(&self, path: &'static str) -> &str {
        match self.get(path) {
            Some(Val::Word(w)) => w,
            v => Self::bug(path, v),
        }
    }

    fn seed(&self, path: &'static str) -> u64 {
        match self.get(path) {
            Some(Val::Seed(s)) => *s,
            v => Self::bug(path, v),
        }
    }

    fn opt_vec3s(&self, path: &'static str) -> Option<&[[f64; 3]]> {
        match self.get(path) {
            Some(Val::Vec3s(v)) => Some(v),
            None => None,
            v => Self::bug(path, v),
        }
    }

    fn vec3(&self, path: &'static str) -> [f64; 3] {
        match self.get(path) {
            Some(Val::Vec3(v)) => *v,
            v => Self::bug(path, v),
        }
    }

    fn opt_floats(&self, path: &'static str) -> Option<Vec<f64>> {
        match self.get(path) {
            Some(Val::Floats(v)) => Some(v.clone()),
            None => None,
            v => Self::bug(path, v),
        }
    }

    fn opt_sails(&self, path: &'static str) -> Option<Vec<usize>> {
        match self.get(path) {
            Some(Val::Ints(v)) => Some(v.iter().map(|n| usize::try_from(*n).unwrap_or(usize::MAX)).collect()),
            None => None,
            v => Self::bug(path, v),
        }
    }

    fn tick(&self, path: &'static str) -> u64 {
        u64::try_from(self.int(path)).unwrap_or_else(|_| Self::bug(path, None))
    }

    /// A float or its word (for `FloatOrWord` keys).
    fn float_or_word(&self, path: &'static str) -> Result<f64, &str> {
        match self.get(path) {
            Some(Val::Float(x)) => Ok(*x),
            Some(Val::Word(w)) => Err(w),
            v => Self::bug(path, v),
        }
    }
}

/// "a string", "an integer", …
fn a_type(v: &Value) -> String {
    let t = v.type_str();
    let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
    format!("{article} {t}")
}

/// The value as written, for messages (tables are not shown).
fn written(v: &Value) -> String {
    if v.is_table() { String::new() } else { v.to_string() }
}

/// Walk `table` (at dotted `prefix`) against the schema.
fn walk(table: &Table, prefix: &str, out: &mut Checked, problems: &mut Vec<Problem>) {
    for (k, v) in table {
        // A quoted name with a dot (`"sail.count" = 3`) is one key, not a
        // path: it must not pass for (or silently override) `count` in [sail].
        if k.contains('.') {
            let path = if prefix.is_empty() { format!("\"{k}\"") } else { format!("{prefix}.\"{k}\"") };
            let what = if prefix.is_empty() { "unknown top-level key" } else { "unknown key" };
            problems.push(Problem::new(
                &path,
                written(v),
                format!("{what}; a quoted name is one key, not a dotted path: write {k} without quotes"),
            ));
            continue;
        }
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        if let Some(spec) = schema::find(&path) {
            out.given.insert(spec.path);
            if let Some(val) = check_value(spec, v, problems) {
                out.vals.insert(spec.path, val);
            }
        } else if schema::is_section(&path) {
            match v.as_table() {
                Some(t) => walk(t, &path, out, problems),
                None => problems.push(Problem::new(
                    &path,
                    written(v),
                    format!("must be a section [{path}] (a table), got {}", a_type(v)),
                )),
            }
        } else {
            let what = match (v.is_table(), prefix.is_empty()) {
                (true, _) => "unknown section",
                (false, true) => "unknown top-level key",
                (false, false) => "unknown key",
            };
            problems.push(Problem::new(&path, written(v), format!("{what}; {}", unknown_hint(prefix, k))));
        }
    }
}

/// A number from a TOML integer or float.
fn number(v: &Value) -> Option<f64> {
    match v {
        #[allow(clippy::cast_precision_loss)] // the user wrote an integer for a float key
        Value::Integer(n) => Some(*n as f64),
        Value::Float(x) => Some(*x),
        _ => None,
    }
}

/// Check one value against its key; `None` (and a problem) if it does not fit.
fn check_value(spec: &'static KeySpec, v: &Value, problems: &mut Vec<Problem>) -> Option<Val> {
    let path = spec.path;
    let allowed = spec.kind.allowed();
    let mut fail = |msg: String| {
        problems.push(Problem::new(path, written(v), msg));
        None
    };
    let got = || format!(", got {}", a_type(v));
    match (spec.kind, v) {
        (KeyKind::Float { .. }, _) => match number(v) {
            Some(x) if spec.kind.admits(x) => Some(Val::Float(x)),
            Some(_) => fail(format!("must be {allowed}")),
            None => fail(format!("must be {allowed}{}", got())),
        },
        (KeyKind::FloatOrWord { word, .. }, _) => match (number(v), v.as_str()) {
            (Some(x), _) if spec.kind.admits(x) => Some(Val::Float(x)),
            (_, Some(s)) if s == word => Some(Val::Word(word.to_owned())),
            (Some(_), _) | (_, Some(_)) => fail(format!("must be {allowed}")),
            _ => fail(format!("must be {allowed}{}", got())),
        },
        (KeyKind::Int { min, max }, Value::Integer(n)) => {
            if (min..=max).contains(n) {
                Some(Val::Int(*n))
            } else {
                fail(format!("must be {allowed}"))
            }
        }
        (KeyKind::Int { .. }, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::Enum(words), Value::String(s)) => {
            if words.contains(&s.as_str()) {
                Some(Val::Word(s.clone()))
            } else {
                fail(format!("expected {allowed}"))
            }
        }
        (KeyKind::Enum(_), _) => fail(format!("expected {allowed}{}", got())),
        (KeyKind::Bool, Value::Boolean(b)) => Some(Val::Bool(*b)),
        (KeyKind::Bool, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::Seed, Value::Integer(n)) => match u64::try_from(*n) {
            Ok(s) => Some(Val::Seed(s)),
            Err(_) => fail(format!("must be {allowed}")),
        },
        (KeyKind::Seed, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::Vec3List, Value::Array(items)) => check_vec3_list(path, items, problems),
        (KeyKind::Vec3List, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::Vec3, Value::Array(a)) => {
            let n: Vec<f64> = a.iter().filter_map(number).filter(|x| x.is_finite()).collect();
            match <[f64; 3]>::try_from(n) {
                Ok(p) if a.len() == 3 => Some(Val::Vec3(p)),
                _ => fail(format!("must be {allowed}")),
            }
        }
        (KeyKind::Vec3, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::FloatList { lo, hi }, Value::Array(items)) => {
            check_float_list(path, KeyKind::Float { lo, hi }, items, problems)
        }
        (KeyKind::FloatList { .. }, _) => fail(format!("must be {allowed}{}", got())),
        (KeyKind::IntList { min, max }, Value::Array(items)) => check_int_list(path, min, max, items, problems),
        (KeyKind::IntList { .. }, _) => fail(format!("must be {allowed}{}", got())),
    }
}

/// A `Vec3List` value: each item must be `[x, y, z]`, 3 finite numbers;
/// one problem per bad item (`path[i]`), and `None` if any is bad.
fn check_vec3_list(path: &str, items: &[Value], problems: &mut Vec<Problem>) -> Option<Val> {
    let mut out = Vec::with_capacity(items.len());
    let mut ok = true;
    for (i, item) in items.iter().enumerate() {
        let xyz = item.as_array().filter(|a| a.len() == 3).and_then(|a| {
            let n: Vec<f64> = a.iter().filter_map(number).filter(|x| x.is_finite()).collect();
            <[f64; 3]>::try_from(n).ok()
        });
        match xyz {
            Some(p) => out.push(p),
            None => {
                ok = false;
                problems.push(Problem::new(
                    format!("{path}[{i}]"),
                    written(item),
                    "must be [x, y, z]: 3 finite numbers",
                ));
            }
        }
    }
    ok.then_some(Val::Vec3s(out))
}

/// A `FloatList` value: each item must fit `elem` (the list's `Float`
/// kind); one problem per bad item (`path[i]`), and `None` if any is bad.
fn check_float_list(path: &str, elem: KeyKind, items: &[Value], problems: &mut Vec<Problem>) -> Option<Val> {
    let mut out = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        match number(item) {
            Some(x) if elem.admits(x) => out.push(x),
            _ => problems.push(Problem::new(
                format!("{path}[{i}]"),
                written(item),
                format!("must be {}", elem.allowed()),
            )),
        }
    }
    (out.len() == items.len()).then_some(Val::Floats(out))
}

/// An `IntList` value: each item must be an integer in `min ..= max`; one
/// problem per bad item (`path[i]`), and `None` if any is bad.
fn check_int_list(path: &str, min: i64, max: i64, items: &[Value], problems: &mut Vec<Problem>) -> Option<Val> {
    let mut out = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        match item.as_integer() {
            Some(n) if (min..=max).contains(&n) => out.push(n),
            _ => problems.push(Problem::new(
                format!("{path}[{i}]"),
                written(item),
                format!("must be an integer from {min} to {max}"),
            )),
        }
    }
    (out.len() == items.len()).then_some(Val::Ints(out))
}

/// Problems that involve more than one key (each key already valid).
fn cross_check(c: &Checked, problems: &mut Vec<Problem>) {
    let (offsets, radius) = ("initial.offsets_m", "initial.random_radius_m");
    if c.given.contains(offsets) && c.given.contains(radius) {
        problems.push(Problem::new("initial", "", "give offsets_m or random_radius_m, not both"));
    }
    if let (Some(Val::Vec3s(v)), Some(Val::Int(n))) = (c.vals.get(offsets), c.vals.get("sail.count"))
        && i64::try_from(v.len()) != Ok(*n)
    {
        problems.push(Problem::new(
            offsets,
            "",
            format!(
                "has {} {} but sail.count = {n}: give one [x, y, z] per sail",
                v.len(),
                if v.len() == 1 { "entry" } else { "entries" }
            ),
        ));
    }
    cross_check_injection(c, problems);
    if let (Some(Val::Float(first)), Some(Val::Float(max))) =
        (c.vals.get("supervision.restart_backoff_s"), c.vals.get("supervision.restart_backoff_max_s"))
        && max < first
    {
        problems.push(Problem::new(
            "supervision.restart_backoff_max_s",
            fmt_num(*max),
            format!("must be ≥ supervision.restart_backoff_s = {}", fmt_num(*first)),
        ));
    }
    if let (Some(Val::Float(every)), Some(Val::Float(dt))) =
        (c.vals.get("run.output_every_s"), c.vals.get("dynamics.dt_s"))
        && every < dt
    {
        problems.push(Problem::new(
            "run.output_every_s",
            fmt_num(*every),
            format!("must be ≥ dynamics.dt_s = {}", fmt_num(*dt)),
        ));
    }
    cross_check_run_length(c, problems);
    cross_check_tight(c, problems);
}

/// The run's length, one rule for every command: `run.duration_s /
/// dynamics.dt_s` ticks (at most [`MAX_TICKS`]), or the first `loop.ticks`
/// of them (never more); its trajectory rows at most [`MAX_TRAJECTORY_ROWS`].
fn cross_check_run_length(c: &Checked, problems: &mut Vec<Problem>) {
    let (Some(Val::Float(duration)), Some(Val::Float(dt))) =
        (c.vals.get("run.duration_s"), c.vals.get("dynamics.dt_s"))
    else {
        return;
    };
    let ticks = (duration / dt).round().max(1.0);
    if ticks > MAX_TICKS as f64 {
        problems.push(Problem::new(
            "run.duration_s",
            fmt_num(*duration),
            format!(
                "is {} ticks of dynamics.dt_s = {} s; a run has at most {} ticks (raise dynamics.dt_s or shorten the run)",
                fmt_num(ticks),
                fmt_num(*dt),
                fmt_num(MAX_TICKS as f64)
            ),
        ));
        return;
    }
    let mut ticks = ticks as u64;
    if let Some(Val::Int(n)) = c.vals.get("loop.ticks") {
        let n = u64::try_from(*n).unwrap_or(0);
        if n > ticks {
            problems.push(Problem::new(
                "loop.ticks",
                n.to_string(),
                format!(
                    "is more than the run's run.duration_s / dynamics.dt_s = {} s / {} s = {ticks} ticks: \
                     loop.ticks only shortens a run (every command runs the same ticks); lower it or raise run.duration_s",
                    fmt_num(*duration),
                    fmt_num(*dt)
                ),
            ));
            return;
        }
        ticks = n;
    }
    cross_check_realtime(c, ticks, problems);
    if let (Some(Val::Float(every)), Some(Val::Int(sails))) =
        (c.vals.get("run.output_every_s"), c.vals.get("sail.count"))
    {
        let every_steps = (every / dt).round().max(1.0) as u64;
        let rows = (ticks / every_steps + 1).saturating_mul(u64::try_from(*sails).unwrap_or(0));
        if rows > MAX_TRAJECTORY_ROWS {
            problems.push(Problem::new(
                "run.output_every_s",
                fmt_num(*every),
                format!(
                    "gives {rows} trajectory rows ({ticks} ticks, an output every {every_steps}, {sails} sails); \
                     at most {} are allowed (raise run.output_every_s or shorten the run)",
                    fmt_num(MAX_TRAJECTORY_ROWS as f64)
                ),
            ));
        }
    }
}

/// A realtime run: a period shorter than the sails' `loop.peer_timeout_s`
/// (else they take the plant for gone between two ticks), and at most
/// [`MAX_REALTIME_S`] of wall time.
fn cross_check_realtime(c: &Checked, ticks: u64, problems: &mut Vec<Problem>) {
    let (Some(Val::Word(mode)), Some(Val::Float(rate)), Some(Val::Float(peer))) =
        (c.vals.get("loop.mode"), c.vals.get("loop.rate_hz"), c.vals.get("loop.peer_timeout_s"))
    else {
        return;
    };
    if mode != "realtime" {
        return;
    }
    if 1.0 / rate >= *peer {
        problems.push(Problem::new(
            "loop.rate_hz",
            fmt_num(*rate),
            format!(
                "its period {} s is not shorter than loop.peer_timeout_s = {} s: the sails would take the plant for gone between two ticks",
                fmt_num(1.0 / rate),
                fmt_num(*peer)
            ),
        ));
    }
    let wall_s = ticks as f64 / rate;
    if wall_s > MAX_REALTIME_S {
        problems.push(Problem::new(
            "loop.rate_hz",
            fmt_num(*rate),
            format!(
                "{ticks} ticks at this rate take {} s of wall time; a realtime run lasts at most {} s (30 days): raise the rate or shorten the run",
                fmt_num(wall_s),
                fmt_num(MAX_REALTIME_S)
            ),
        ));
    }
}

/// The tight law needs a ring: its targets sit on radius `orbit.rho0_m`,
/// and eq 39's avoidance divides by the distance between them; eq 41
/// balances the neighbours' avoidance, which one sail does not have.
fn cross_check_tight(c: &Checked, problems: &mut Vec<Problem>) {
    if c.vals.get("controller.kind") != Some(&Val::Word("tight".into())) {
        return;
    }
    if let Some(Val::Float(rho0)) = c.vals.get("orbit.rho0_m")
        && *rho0 <= 0.0
    {
        problems.push(Problem::new(
            "orbit.rho0_m",
            fmt_num(*rho0),
            "must be > 0 with controller.kind = \"tight\": its targets are a ring of this radius, and at 0 they coincide (eq 39 divides by their distance)",
        ));
    }
    if let Some(Val::Int(1)) = c.vals.get("sail.count")
        && c.vals.get("controller.tight.b") == Some(&Val::Word("consistent".into()))
    {
        problems.push(Problem::new(
            "controller.tight.b",
            "\"consistent\"",
            "needs sail.count ≥ 2: eq 41 balances the other sails' avoidance, and one sail has none (give a number)",
        ));
    }
}

/// Whether a key of this section other than its seed was given.
fn injection_given(c: &Checked, prefix: &str) -> bool {
    c.given.iter().any(|k| k.starts_with(prefix) && !k.ends_with(".seed"))
}

/// Injection keys that involve the sail count or another key.
fn cross_check_injection(c: &Checked, problems: &mut Vec<Problem>) {
    let Some(Val::Int(n)) = c.vals.get("sail.count") else { return };
    let n = *n;
    for path in ["noise.position_sigma_per_sail_m", "noise.velocity_sigma_per_sail_m_s", "noise.dropout_per_sail"] {
        if let Some(Val::Floats(v)) = c.vals.get(path)
            && i64::try_from(v.len()) != Ok(n)
        {
            problems.push(Problem::new(
                path,
                "",
                format!("has {} entries but sail.count = {n}: give one per sail", v.len()),
            ));
        }
    }
    for path in [
        "faults.delay_sails",
        "faults.drop_sails",
        "faults.freeze_sails",
        "faults.crash_sails",
        "faults.lost_notify_sails",
    ] {
        if let Some(Val::Ints(v)) = c.vals.get(path) {
            for (i, s) in v.iter().enumerate() {
                if *s >= n {
                    problems.push(Problem::new(
                        format!("{path}[{i}]"),
                        s.to_string(),
                        format!("names sail {s} but sail.count = {n}: sails are 0 to {}", n - 1),
                    ));
                }
            }
        }
    }
    if c.vals.get("controller.control") == Some(&Val::Word("continuous".into())) {
        for (section, active) in [
            ("noise", injection_given(c, "noise.")),
            ("actuator", injection_given(c, "actuator.")),
            ("faults", injection_given(c, "faults.")),
            ("network", injection_given(c, "network.")),
        ] {
            if active {
                problems.push(Problem::new(
                    section,
                    "",
                    "acts once per tick: it needs controller.control = \"sampled\" (the continuous law has no ticks)",
                ));
            }
        }
    }
    for (kind, lo_key, hi_key) in [
        ("faults.delay", "faults.delay_us", "faults.delay_max_us"),
        ("network.delay", "network.delay_us", "network.delay_max_us"),
    ] {
        if let (Some(Val::Word(d)), Some(Val::Float(lo)), Some(Val::Float(hi))) =
            (c.vals.get(kind), c.vals.get(lo_key), c.vals.get(hi_key))
            && d == "uniform"
            && hi < lo
        {
            problems.push(Problem::new(
                hi_key,
                fmt_num(*hi),
                format!("must be ≥ {lo_key} = {} for a uniform delay", fmt_num(*lo)),
            ));
        }
    }
    cross_check_outage(c, problems);
    if let (Some(Val::Word(k)), Some(Val::Vec3(d))) =
        (c.vals.get("perturbation.kind"), c.vals.get("perturbation.direction"))
        && (k == "constant" || k == "sinusoid")
        && d.iter().all(|x| *x == 0.0)
    {
        problems.push(Problem::new(
            "perturbation.direction",
            "[0, 0, 0]",
            format!("must not be all zero for a {k} perturbation"),
        ));
    }
}

/// An outage must start on a tick of the run: `network.outage_at_tick`
/// below the run's ticks (`loop.ticks`, else `run.duration_s /
/// dynamics.dt_s`), or it would silently never happen.
fn cross_check_outage(c: &Checked, problems: &mut Vec<Problem>) {
    let (Some(Val::Float(outage_s)), Some(Val::Int(at)), Some(Val::Float(duration)), Some(Val::Float(dt))) = (
        c.vals.get("network.outage_s"),
        c.vals.get("network.outage_at_tick"),
        c.vals.get("run.duration_s"),
        c.vals.get("dynamics.dt_s"),
    ) else {
        return;
    };
    if *outage_s <= 0.0 {
        return;
    }
    let ticks = match c.vals.get("loop.ticks") {
        Some(Val::Int(n)) => *n,
        _ => super::duration_ticks(*duration, *dt) as i64,
    };
    if *at >= ticks {
        problems.push(Problem::new(
            "network.outage_at_tick",
            at.to_string(),
            format!(
                "is not a tick of the run (0 to {}): the outage of network.outage_s = {} s would never start",
                ticks - 1,
                fmt_num(*outage_s)
            ),
        ));
    }
}

/// The validated scenario from checked values (every key valid, defaults in).
/// Sections are read in schema order, each by its own step below.
fn build(c: &Checked, name: &str) -> Scenario {
    let mission = build_mission(c);
    let sail = build_sail(c);
    let orbit = OrbitSection { rho0_m: c.float("orbit.rho0_m"), z0_m: c.float("orbit.z0_m") };
    let dynamics = build_dynamics(c);
    let controller = build_controller(c);
    let initial = build_initial(c, sail.count);
    let run = build_run(c);
    let run_loop = build_loop(c);
    let supervision = build_supervision(c);
    let noise = build_noise(c);
    let actuator = build_actuator(c);
    let perturbation = build_perturbation(c);
    let faults = build_faults(c);
    let network = build_network(c);
    Scenario {
        name: name.to_owned(),
        mission,
        sail,
        orbit,
        dynamics,
        controller,
        initial,
        run,
        run_loop,
        supervision,
        noise,
        actuator,
        perturbation,
        faults,
        network,
    }
}

/// A word that passed validation but that the builder does not handle: a
/// bug (words are those of the schema's `Enum` lists; a test builds every one).
fn unknown_word(path: &str, w: &str) -> ! {
    panic!("bug: {path} = {w:?} passed validation but is not handled")
}

/// `[mission]`.
fn build_mission(c: &Checked) -> Mission {
    Mission {
        a_au: c.float("mission.a_au"),
        e: c.float("mission.e"),
        i_deg: c.float("mission.i_deg"),
        argp_deg: c.float("mission.argp_deg"),
        raan_deg: c.float("mission.raan_deg"),
        mass_kg: c.float("mission.mass_kg"),
        radius_m: c.float("mission.radius_m"),
        f0_deg: c.float("mission.f0_deg"),
    }
}

/// `[sail]`.
fn build_sail(c: &Checked) -> SailSection {
    SailSection {
        count: usize::try_from(c.int("sail.count")).unwrap_or_else(|_| Checked::bug("sail.count", None)),
        mass_kg: c.float("sail.mass_kg"),
        side_m: c.float("sail.side_m"),
        gamma_deg: c.float("sail.gamma_deg"),
    }
}

/// `[dynamics]`.
fn build_dynamics(c: &Checked) -> DynamicsSection {
    let model = match c.word("dynamics.model") {
        "full" => ModelKind::Full,
        "simplified" => ModelKind::Simplified,
        w => unknown_word("dynamics.model", w),
    };
    // RK4 is the only integrator: nothing to carry.
    match c.word("dynamics.integrator") {
        "rk4" => {}
        w => unknown_word("dynamics.integrator", w),
    }
    DynamicsSection { model, dt_s: c.float("dynamics.dt_s") }
}

/// `[controller]`, `[controller.loose]` and `[controller.tight]`.
fn build_controller(c: &Checked) -> ControllerSection {
    let kind = match c.word("controller.kind") {
        "loose" => ControllerKind::Loose,
        "tight" => ControllerKind::Tight,
        w => unknown_word("controller.kind", w),
    };
    let control = match c.word("controller.control") {
        "continuous" => ControlMode::Continuous,
        "sampled" => ControlMode::Sampled,
        w => unknown_word("controller.control", w),
    };
    let model = match c.word("controller.model") {
        "simplified" => ModelKind::Simplified,
        "full" => ModelKind::Full,
        w => unknown_word("controller.model", w),
    };
    let rule = match c.word("controller.loose.rule") {
        "index" => AvoidRule::Index,
        "upper" => AvoidRule::Upper,
        w => unknown_word("controller.loose.rule", w),
    };
    let loose = LooseSection {
        lambda_z: c.float("controller.loose.lambda_z"),
        w: c.float("controller.loose.w"),
        l_m: c.float("controller.loose.l_m"),
        rule,
    };
    let b = match c.float_or_word("controller.tight.b") {
        Ok(b) => AvoidGain::Value(b),
        Err("consistent") => AvoidGain::Consistent,
        Err(w) => unknown_word("controller.tight.b", w),
    };
    let tight = TightSection {
        c: c.float("controller.tight.c"),
        d: c.float("controller.tight.d"),
        b,
        k_a: c.float("controller.tight.k_a"),
        k_d: c.float("controller.tight.k_d"),
        p: c.float("controller.tight.p"),
        f_eps: c.float("controller.tight.f_eps"),
        phi: c.float("controller.tight.phi"),
    };
    ControllerSection { kind, control, model, loose, tight }
}

/// `[initial]`; with neither offsets nor a radius every sail starts at its
/// nominal place (`sail_count` zero offsets).
fn build_initial(c: &Checked, sail_count: usize) -> InitialSection {
    let seed = c.seed("initial.seed");
    let shape = match c.word("initial.random_shape") {
        "disc" => RandomShape::Disc,
        "ball" => RandomShape::Ball,
        w => unknown_word("initial.random_shape", w),
    };
    let offsets = match (c.opt_vec3s("initial.offsets_m"), c.opt_float("initial.random_radius_m")) {
        (Some(v), None) => InitialOffsets::Given(v.to_vec()),
        (None, Some(radius_m)) => InitialOffsets::Random { radius_m, seed, shape },
        (None, None) => InitialOffsets::Given(vec![[0.0; 3]; sail_count]),
        (Some(_), Some(_)) => Checked::bug("initial.offsets_m", None),
    };
    let velocity = match c.word("initial.velocity") {
        "zero" => InitialVelocity::Zero,
        "drift_free" => InitialVelocity::DriftFree,
        w => unknown_word("initial.velocity", w),
    };
    InitialSection { offsets, velocity }
}

/// `[run]`.
fn build_run(c: &Checked) -> RunSection {
    RunSection {
        duration_s: c.float("run.duration_s"),
        output_every_s: c.float("run.output_every_s"),
        isp_s: c.float("run.isp_s"),
        close_approach_m: c.float("run.close_approach_m"),
        converged_tol_m: c.float("run.converged_tol_m"),
        tick_log: c.flag("run.tick_log"),
    }
}

/// `[loop]`.
fn build_loop(c: &Checked) -> LoopSection {
    LoopSection {
        mode: match c.word("loop.mode") {
            "realtime" => LoopMode::Realtime,
            "lockstep" => LoopMode::Lockstep,
            w => unknown_word("loop.mode", w),
        },
        rate_hz: c.float("loop.rate_hz"),
        deadline_fraction: c.float("loop.deadline_fraction"),
        on_late: match c.word("loop.on_late") {
            "hold_last" => OnLate::HoldLast,
            "zero" => OnLate::Zero,
            w => unknown_word("loop.on_late", w),
        },
        ticks: c.opt_int("loop.ticks").map(|n| n as u64),
        connect_timeout_s: c.float("loop.connect_timeout_s"),
        peer_timeout_s: c.float("loop.peer_timeout_s"),
        max_control_m_s2: c.float("loop.max_control_m_s2"),
        sail_processes: match c.word("loop.sail_processes") {
            "per_sail" => SailProcesses::PerSail,
            "one" => SailProcesses::One,
            w => unknown_word("loop.sail_processes", w),
        },
    }
}

/// `[supervision]`.
fn build_supervision(c: &Checked) -> SupervisionSection {
    SupervisionSection {
        on_sail_exit: match c.word("supervision.on_sail_exit") {
            "restart" => OnSailExit::Restart,
            "abort" => OnSailExit::Abort,
            w => unknown_word("supervision.on_sail_exit", w),
        },
        max_restarts: c.int("supervision.max_restarts") as u64,
        restart_backoff_s: c.float("supervision.restart_backoff_s"),
        restart_backoff_max_s: c.float("supervision.restart_backoff_max_s"),
    }
}

/// `[noise]`.
fn build_noise(c: &Checked) -> NoiseSection {
    NoiseSection {
        seed: c.seed("noise.seed"),
        position_sigma_m: c.float("noise.position_sigma_m"),
        velocity_sigma_m_s: c.float("noise.velocity_sigma_m_s"),
        position_bias_m: c.vec3("noise.position_bias_m"),
        velocity_bias_m_s: c.vec3("noise.velocity_bias_m_s"),
        position_quantum_m: c.float("noise.position_quantum_m"),
        velocity_quantum_m_s: c.float("noise.velocity_quantum_m_s"),
        dropout: c.float("noise.dropout"),
        position_sigma_per_sail_m: c.opt_floats("noise.position_sigma_per_sail_m"),
        velocity_sigma_per_sail_m_s: c.opt_floats("noise.velocity_sigma_per_sail_m_s"),
        dropout_per_sail: c.opt_floats("noise.dropout_per_sail"),
    }
}

/// `[actuator]`.
fn build_actuator(c: &Checked) -> ActuatorSection {
    ActuatorSection {
        seed: c.seed("actuator.seed"),
        scale_sigma: c.float("actuator.scale_sigma"),
        additive_sigma_m_s2: c.float("actuator.additive_sigma_m_s2"),
        max_accel_m_s2: c.opt_float("actuator.max_accel_m_s2"),
    }
}

/// `[perturbation]`.
fn build_perturbation(c: &Checked) -> PerturbationSection {
    PerturbationSection {
        seed: c.seed("perturbation.seed"),
        kind: match c.word("perturbation.kind") {
            "none" => PerturbationKind::None,
            "constant" => PerturbationKind::Constant,
            "sinusoid" => PerturbationKind::Sinusoid,
            "random_walk" => PerturbationKind::RandomWalk,
            w => unknown_word("perturbation.kind", w),
        },
        f_pm_m_s2: c.float("perturbation.f_pm_m_s2"),
        direction: c.vec3("perturbation.direction"),
        period_s: c.float("perturbation.period_s"),
        walk_sigma_m_s2: c.float("perturbation.walk_sigma_m_s2"),
        srp_efficiency: c.float("perturbation.srp_efficiency"),
        beta_error: c.float("perturbation.beta_error"),
        mass_error: c.float("perturbation.mass_error"),
    }
}

/// `[faults]`.
fn build_faults(c: &Checked) -> FaultsSection {
    FaultsSection {
        seed: c.seed("faults.seed"),
        delay: match c.word("faults.delay") {
            "none" => DelayKind::None,
            "fixed" => DelayKind::Fixed,
            "uniform" => DelayKind::Uniform,
            "lognormal" => DelayKind::Lognormal,
            w => unknown_word("faults.delay", w),
        },
        delay_us: c.float("faults.delay_us"),
        delay_max_us: c.float("faults.delay_max_us"),
        delay_log_sigma: c.float("faults.delay_log_sigma"),
        delay_sails: c.opt_sails("faults.delay_sails"),
        drop_probability: c.float("faults.drop_probability"),
        drop_sails: c.opt_sails("faults.drop_sails"),
        freeze_sails: c.opt_sails("faults.freeze_sails"),
        freeze_at_tick: c.tick("faults.freeze_at_tick"),
        freeze_ticks: c.tick("faults.freeze_ticks"),
        crash_sails: c.opt_sails("faults.crash_sails"),
        crash_at_tick: c.tick("faults.crash_at_tick"),
        clock_jitter_us: c.float("faults.clock_jitter_us"),
        lost_notify_sails: c.opt_sails("faults.lost_notify_sails"),
        lost_state_notify: c.flag("faults.lost_state_notify"),
    }
}

/// `[network]`.
fn build_network(c: &Checked) -> NetworkSection {
    NetworkSection {
        seed: c.seed("network.seed"),
        delay: match c.word("network.delay") {
            "none" => DelayKind::None,
            "fixed" => DelayKind::Fixed,
            "uniform" => DelayKind::Uniform,
            "lognormal" => DelayKind::Lognormal,
            w => unknown_word("network.delay", w),
        },
        delay_us: c.float("network.delay_us"),
        delay_max_us: c.float("network.delay_max_us"),
        delay_log_sigma: c.float("network.delay_log_sigma"),
        loss_probability: c.float("network.loss_probability"),
        duplicate_probability: c.float("network.duplicate_probability"),
        reorder_probability: c.float("network.reorder_probability"),
        outage_at_tick: c.tick("network.outage_at_tick"),
        outage_s: c.float("network.outage_s"),
        direction: match c.word("network.direction") {
            "both" => NetworkDirection::Both,
            "state" => NetworkDirection::State,
            "control" => NetworkDirection::Control,
            w => unknown_word("network.direction", w),
        },
        resend_after_us: c.float("network.resend_after_us"),
    }
}

#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod tests;
