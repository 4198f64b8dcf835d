//! Property test of the validator: thousands of seeded random mutations of
//! the shipped scenarios (and random `--set` strings) through [`parse`] and
//! [`parse_with_overrides`]. Nothing may panic; every error lists at least
//! one problem, each naming a real key path (or the unknown key's own
//! path), or saying it is a TOML syntax / `--set` problem; every accepted
//! scenario is valid.
//!
//! `SAILTOW_FUZZ_SEED` and `SAILTOW_FUZZ_CASES` change the seed and the
//! number of cases per shipped file (default: a fixed seed, 3000 cases).

use std::collections::BTreeSet;
use std::panic::{AssertUnwindSafe, catch_unwind};

use toml::{Table, Value};

use super::schema::{self, KeyDefault, KeyKind, SCHEMA, SECTIONS};
use super::{ScenarioError, parse, parse_with_overrides};
use crate::rng::Rng;
use crate::scenario::{AvoidGain, InitialOffsets, MAX_SAILS, Scenario};

const LOOSE: &str = include_str!("../../../config/loose.toml");
const TIGHT: &str = include_str!("../../../config/tight.toml");

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.trim().parse().ok()).unwrap_or(default)
}

/// Small helpers over [`Rng`].
struct Gen(Rng);

impl Gen {
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n.max(1) as u64) as usize
    }

    fn chance(&mut self, p: f64) -> bool {
        self.0.uniform() < p
    }

    fn pick<'a, T: ?Sized>(&mut self, xs: &[&'a T]) -> &'a T {
        xs[self.below(xs.len())]
    }

    /// A random character, biased to those that matter to TOML.
    fn char(&mut self) -> char {
        const SPECIAL: &[char] = &[
            '[', ']', '=', '"', '\'', '.', ',', '#', '\n', ' ', '\t', '{', '}', '-', '+', '_', 'e', 'E', '0', '1', '9',
            '\\', '\r', '\u{0}', 'γ', '×', '\u{feff}',
        ];
        match self.below(3) {
            0 => SPECIAL[self.below(SPECIAL.len())],
            1 => char::from(b'a' + self.below(26) as u8),
            _ => char::from_u32(self.below(0x3000) as u32).unwrap_or('?'),
        }
    }

    /// A random identifier (sometimes a near miss of a real key name).
    fn ident(&mut self) -> String {
        if self.chance(0.4) {
            let name = SCHEMA[self.below(SCHEMA.len())].name();
            return self.typo(name);
        }
        let n = 1 + self.below(12);
        (0..n)
            .map(|_| match self.below(5) {
                0 => '_',
                1 => char::from(b'0' + self.below(10) as u8),
                _ => char::from(b'a' + self.below(26) as u8),
            })
            .collect()
    }

    /// `name` with one edit (or, rarely, unchanged).
    fn typo(&mut self, name: &str) -> String {
        let mut c: Vec<char> = name.chars().collect();
        match self.below(4) {
            0 if !c.is_empty() => {
                c.remove(self.below(c.len()));
            }
            1 => {
                let i = self.below(c.len() + 1);
                c.insert(i, char::from(b'a' + self.below(26) as u8));
            }
            2 if c.len() > 1 => {
                let i = self.below(c.len() - 1);
                c.swap(i, i + 1);
            }
            _ => {}
        }
        c.into_iter().collect()
    }

    fn number(&mut self) -> String {
        match self.below(14) {
            0 => "nan".into(),
            1 => self.pick(&["inf", "+inf", "-inf", "-nan", "+nan"]).into(),
            2 => self.pick(&["1e400", "-1e400", "1.7976931348623157e308", "5e-324", "1e-320"]).into(),
            3 => self.pick(&["9223372036854775807", "-9223372036854775808", "9223372036854775808"]).into(),
            4 => self.pick(&["0", "-0", "0.0", "-0.0", "1", "32", "33", "600", "600.0000001"]).into(),
            5 => self.pick(&["0x10", "0o17", "0b101", "1_000", "1__0", "01", "1.", ".5", "1e", "+1"]).into(),
            6 => format!("{}", self.0.next_u64() as i64),
            7 => format!("-{}", self.below(1000)),
            8 => format!("{}", self.below(40)),
            9 => format!("{:e}", self.0.uniform_in(-1.0, 1.0) * 10f64.powi(self.below(600) as i32 - 300)),
            _ => format!("{}", self.0.uniform_in(-1000.0, 1000.0)),
        }
    }

    fn vec3s(&mut self) -> String {
        let n = self.below(8);
        let items: Vec<String> = (0..n)
            .map(|_| {
                let k = if self.chance(0.85) { 3 } else { self.below(5) };
                let xs: Vec<String> = (0..k)
                    .map(|_| if self.chance(0.9) { format!("{}", self.below(50)) } else { self.number() })
                    .collect();
                format!("[{}]", xs.join(", "))
            })
            .collect();
        format!("[{}]", items.join(", "))
    }

    /// A random TOML value (or something that is not one).
    fn value(&mut self) -> String {
        match self.below(12) {
            0..=3 => self.number(),
            4 => {
                let words = [
                    "full",
                    "simplified",
                    "rk4",
                    "loose",
                    "tight",
                    "sampled",
                    "continuous",
                    "index",
                    "upper",
                    "consistent",
                    "disc",
                    "ball",
                    "zero",
                    "drift_free",
                    "realtime",
                    "lockstep",
                    "hold_last",
                    "",
                    "NaN",
                    "1.0",
                    "ünïcødé",
                ];
                let w = self.pick(&words);
                if self.chance(0.2) { format!("'{}'", self.typo(w)) } else { format!("\"{w}\"") }
            }
            5 => self.vec3s(),
            6 => self.pick(&["[]", "[1, 2, 3]", "[\"a\"]", "[[]]", "[[[1]]]", "[1, \"a\"]", "[{a = 1}]"]).into(),
            7 => self.pick(&["{}", "{a = 1}", "{count = 3}", "{ x = { y = 1 } }", "{random_radius_m = 1}"]).into(),
            8 => self.pick(&["true", "false", "1979-05-27T07:32:00Z", "07:32:00", "1979-05-27"]).into(),
            9 => self.pick(&["", "=", "[", "\"unterminated", "'''", "{", "]", "1 2", "\"a\" \"b\""]).into(),
            _ => format!("\"{}\"", self.ident()),
        }
    }

    /// A random `--set` string.
    fn set(&mut self) -> String {
        let key = match self.below(10) {
            0..=4 => SCHEMA[self.below(SCHEMA.len())].path.to_owned(),
            5 => SECTIONS[self.below(SECTIONS.len())].path.to_owned(),
            6 => {
                let p = SCHEMA[self.below(SCHEMA.len())].path;
                self.typo(p)
            }
            7 => format!("{}.{}", SECTIONS[self.below(SECTIONS.len())].path, self.ident()),
            8 => self.pick(&["", " ", ".", "sail..count", "sail.count.x", "nosuch.key", "count", "=", "a=b=c"]).into(),
            _ => self.ident(),
        };
        let key = if self.chance(0.1) { format!(" {key} ") } else { key };
        match self.below(12) {
            0 => key,
            1 => format!("{key}=="),
            _ => format!("{key}={}", self.value()),
        }
    }
}

/// `k = v` lines: (line index, byte offset of '=').
fn key_lines(lines: &[String]) -> Vec<(usize, usize)> {
    lines
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with(['#', '[']))
        .filter_map(|(i, l)| l.find('=').map(|e| (i, e)))
        .collect()
}

fn header_lines(lines: &[String]) -> Vec<usize> {
    lines.iter().enumerate().filter(|(_, l)| l.trim_start().starts_with('[')).map(|(i, _)| i).collect()
}

/// One random mutation of `text`: a character-level one (the text as it
/// comes out), or else a line-level one (lines joined, usually with a
/// final newline).
fn mutate(g: &mut Gen, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let chars: Vec<char> = text.chars().collect();
    let at = g.below(chars.len() + 1);
    let what = g.below(14);
    if let Some(s) = mutate_chars(g, what, chars, at) {
        return s;
    }
    mutate_lines(g, what, &mut lines);
    let mut s = lines.join("\n");
    if g.chance(0.9) {
        s.push('\n');
    }
    s
}

/// Mutations `what` 0 to 3 at character `at`: delete, insert, replace (if
/// `at` is a character), truncate. `None` for any other `what`, or for a
/// replace at the end, which [`mutate_lines`] then takes.
fn mutate_chars(g: &mut Gen, what: usize, mut chars: Vec<char>, at: usize) -> Option<String> {
    match what {
        // Characters: delete, insert, replace.
        0 => {
            let n = (1 + g.below(4)).min(chars.len() - at.min(chars.len()));
            chars.drain(at..at + n);
            Some(chars.into_iter().collect())
        }
        1 => {
            for _ in 0..1 + g.below(3) {
                let c = g.char();
                chars.insert(at, c);
            }
            Some(chars.into_iter().collect())
        }
        2 if at < chars.len() => {
            chars[at] = g.char();
            Some(chars.into_iter().collect())
        }
        // Truncate.
        3 => Some(chars[..at].iter().collect()),
        _ => None,
    }
}

/// Mutations `what` 4 to 13 of the lines (and 2 or 7 where their guard
/// failed): replace a value, duplicate a line, drop or rename a header,
/// rename a key, insert an unknown key or a top-level one, swap two lines.
fn mutate_lines(g: &mut Gen, what: usize, lines: &mut Vec<String>) {
    match what {
        // Replace a value.
        4..=6 => {
            let kl = key_lines(lines);
            if !kl.is_empty() {
                let (i, eq) = kl[g.below(kl.len())];
                let v = g.value();
                lines[i] = format!("{} {v}", &lines[i][..=eq]);
            }
        }
        // Duplicate a line.
        7 if !lines.is_empty() => {
            let i = g.below(lines.len());
            let l = lines[i].clone();
            let j = g.below(lines.len() + 1);
            lines.insert(j, l);
        }
        // Drop a [section] header.
        8 => {
            let h = header_lines(lines);
            if !h.is_empty() {
                lines.remove(h[g.below(h.len())]);
            }
        }
        9 => rename_header(g, lines),
        10 => rename_key(g, lines),
        // Insert an unknown key.
        11 => {
            let j = g.below(lines.len() + 1);
            let l = format!("{} = {}", g.ident(), g.value());
            lines.insert(j, l);
        }
        12 => insert_top_level(g, lines),
        // Swap two lines.
        _ if lines.len() > 1 => {
            let (i, j) = (g.below(lines.len()), g.below(lines.len()));
            lines.swap(i, j);
        }
        _ => {}
    }
}

/// Rename a `[section]` header (to another section, an array of tables, a
/// typo, an unknown subsection or a random name).
fn rename_header(g: &mut Gen, lines: &mut [String]) {
    let h = header_lines(lines);
    if !h.is_empty() {
        let i = h[g.below(h.len())];
        let p = SECTIONS[g.below(SECTIONS.len())].path;
        lines[i] = match g.below(5) {
            0 => format!("[{p}]"),
            1 => format!("[[{p}]]"),
            2 => format!("[{}]", g.typo(p)),
            3 => format!("[{p}.{}]", g.ident()),
            _ => format!("[{}]", g.ident()),
        };
    }
}

/// Rename a key (to another key's name, a dotted or quoted dotted key, a
/// section's name or a random name).
fn rename_key(g: &mut Gen, lines: &mut [String]) {
    let kl = key_lines(lines);
    if !kl.is_empty() {
        let (i, eq) = kl[g.below(kl.len())];
        let k = match g.below(6) {
            0 => SCHEMA[g.below(SCHEMA.len())].name().to_owned(),
            1 => format!("{}.{}", g.ident(), g.ident()),
            2 => format!("\"{}.{}\"", g.ident(), g.ident()),
            3 => SECTIONS[g.below(SECTIONS.len())].path.rsplit('.').next().unwrap_or("x").to_owned(),
            _ => g.ident(),
        };
        lines[i] = format!("{k} {}", &lines[i][eq..]);
    }
}

/// A whole key written as a quoted dotted key at the top level, or a
/// section as an inline table, as the first line.
fn insert_top_level(g: &mut Gen, lines: &mut Vec<String>) {
    let k = SCHEMA[g.below(SCHEMA.len())].path;
    let l = if g.chance(0.5) {
        format!("\"{k}\" = {}", g.value())
    } else {
        format!("{} = {{}}", SECTIONS[g.below(SECTIONS.len())].path)
    };
    lines.insert(0, l);
}

/// `prefix.k`, with `k` quoted if it holds a dot (as the validator spells
/// such a key).
fn join(prefix: &str, k: &str) -> String {
    let k = if k.contains('.') { format!("\"{k}\"") } else { k.to_owned() };
    if prefix.is_empty() { k } else { format!("{prefix}.{k}") }
}

/// Every dotted path of a node in `t` (tables, inline tables and values;
/// nothing inside arrays), as the validator spells it.
fn paths(t: &Table, prefix: &str, out: &mut BTreeSet<String>) {
    for (k, v) in t {
        let p = join(prefix, k);
        if let Value::Table(sub) = v {
            paths(sub, &p, out);
        }
        out.insert(p);
    }
}

/// The dotted paths of the values (not tables) in `t`, with repeats: a
/// quoted key with a dot (`"sail.count" = 3`) would spell the same path as
/// `count = 3` under `[sail]` if its quotes were dropped.
fn leaf_paths(t: &Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            Value::Table(sub) => leaf_paths(sub, &p, out),
            _ => out.push(p),
        }
    }
}

/// An accepted text gives every key once, and only keys of the schema.
fn check_accepted_text(table: &Result<Table, toml::de::Error>) -> Result<(), String> {
    let t = table.as_ref().map_err(|e| format!("accepted text that is not TOML: {e}"))?;
    let mut leaves = Vec::new();
    leaf_paths(t, "", &mut leaves);
    let mut seen = BTreeSet::new();
    for p in leaves {
        if schema::find(&p).is_none() {
            return Err(format!("accepted the unknown key {p}"));
        }
        if !seen.insert(p.clone()) {
            return Err(format!("accepted {p} given twice"));
        }
    }
    Ok(())
}

/// The checks on a rejected input.
fn check_error(table: &Result<Table, toml::de::Error>, sets: &[String], e: &ScenarioError) -> Result<(), String> {
    if e.problems.is_empty() {
        return Err("an error with no problem".into());
    }
    let head = format!("scenario {}: {} problem(s)", e.name, e.problems.len());
    if !e.to_string().starts_with(&head) {
        return Err(format!("the error text does not start with {head:?}"));
    }
    let mut known = BTreeSet::new();
    if let Ok(t) = table {
        paths(t, "", &mut known);
    }
    let set_keys: BTreeSet<&str> = sets.iter().filter_map(|s| s.split_once('=')).map(|(k, _)| k.trim()).collect();
    let mut syntax = 0;
    for p in &e.problems {
        let bad = |why: &str| Err(format!("{why}: {p:?}"));
        if p.message.trim().is_empty() {
            return bad("a problem without a message");
        }
        if p.key.is_empty() {
            if p.message.starts_with("toml syntax error") {
                syntax += 1;
                if table.is_ok() {
                    return bad("a syntax problem for text that parses");
                }
            } else if !p.message.starts_with("--set needs KEY=VALUE") || sets.is_empty() {
                return bad("a problem with no key that is neither a TOML syntax nor a --set problem");
            }
            continue;
        }
        if p.message.ends_with('.') {
            return bad("a message ending with a period");
        }
        let (base, index) = match p.key.split_once('[') {
            Some((b, rest)) => (b, Some(rest)),
            None => (p.key.as_str(), None),
        };
        if let Some(rest) = index {
            let ok = schema::find(base).is_some_and(|s| {
                matches!(s.kind, KeyKind::Vec3List | KeyKind::FloatList { .. } | KeyKind::IntList { .. })
            }) && rest.strip_suffix(']').is_some_and(|n| n.parse::<usize>().is_ok());
            if !ok {
                return bad("an indexed key that is not an element of a list key");
            }
            continue;
        }
        if schema::find(base).is_some() || (schema::is_section(base) && !base.is_empty()) {
            continue;
        }
        // An unknown key: its own path, in the file or in a --set.
        if !p.message.starts_with("unknown") {
            return bad("a key that is not in the schema, and the message does not say it is unknown");
        }
        let in_set = p.message.contains("--set") && set_keys.contains(base);
        if !(in_set || known.contains(base)) {
            return bad("an unknown key that is neither in the file nor in a --set");
        }
    }
    match (table, syntax) {
        (Err(_), 1) | (Ok(_), 0) => Ok(()),
        _ => Err(format!("{syntax} syntax problems, TOML parse {:?}", table.as_ref().map(|_| ()))),
    }
}

/// The checks on an accepted input: every value in its schema range.
fn check_scenario(s: &Scenario) -> Result<(), String> {
    if !(1..=MAX_SAILS).contains(&s.sail.count) {
        return Err(format!("sail.count = {}", s.sail.count));
    }
    let dt = s.dynamics.dt_s;
    if !(dt.is_finite() && dt > 0.0 && dt <= 600.0) {
        return Err(format!("dynamics.dt_s = {dt}"));
    }
    if s.run.output_every_s.partial_cmp(&dt).is_none_or(std::cmp::Ordering::is_lt) {
        return Err(format!("run.output_every_s = {} < dt_s", s.run.output_every_s));
    }
    match &s.initial.offsets {
        InitialOffsets::Given(v) => {
            if v.len() != s.sail.count || !v.iter().flatten().all(|x| x.is_finite()) {
                return Err(format!("initial offsets {v:?} for {} sails", s.sail.count));
            }
        }
        InitialOffsets::Random { radius_m, .. } => {
            if !(radius_m.is_finite() && *radius_m >= 0.0) {
                return Err(format!("initial.random_radius_m = {radius_m}"));
            }
        }
    }
    if let Some(t) = s.run_loop.ticks
        && t == 0
    {
        return Err("loop.ticks = 0".into());
    }
    // Every key that the scenario carries under its own name, against the
    // schema (serde_json writes NaN and ±inf as null, which fails too).
    let j = serde_json::to_value(s).map_err(|e| e.to_string())?;
    for k in SCHEMA {
        let Some(v) = k.path.split('.').try_fold(&j, |v, part| v.get(part)) else { continue };
        if v.is_null() && k.default == KeyDefault::Optional {
            continue;
        }
        let ok = match (k.kind, v) {
            (KeyKind::Float { .. }, v) => v.as_f64().is_some_and(|x| k.kind.admits(x)),
            (KeyKind::FloatOrWord { word, .. }, v) => match &s.controller.tight.b {
                AvoidGain::Value(x) if k.path == "controller.tight.b" => k.kind.admits(*x),
                AvoidGain::Consistent if k.path == "controller.tight.b" => word == "consistent",
                _ => v.as_f64().is_some_and(|x| k.kind.admits(x)),
            },
            (KeyKind::Int { min, max }, v) => v.as_i64().is_some_and(|n| (min..=max).contains(&n)),
            (KeyKind::Enum(words), v) => v.as_str().is_some_and(|w| words.contains(&w)),
            _ => true,
        };
        if !ok {
            return Err(format!("{} = {v} passed validation", k.path));
        }
    }
    Ok(())
}

/// One input through one entry point (whether it was accepted); a panic,
/// or a failed check, is an error naming the input.
fn run_case(text: &str, table: &Result<Table, toml::de::Error>, sets: &[String]) -> Result<bool, String> {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if sets.is_empty() { parse(text, "fuzz") } else { parse_with_overrides(text, "fuzz", sets) }
    }));
    let describe = |why: String| format!("{why}\n--- sets: {sets:?}\n--- text:\n{text}\n---");
    match r {
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(describe(format!("panicked: {msg}")))
        }
        Ok(Ok(s)) => check_accepted_text(table)
            .and_then(|()| check_scenario(&s))
            .map(|()| true)
            .map_err(|w| describe(format!("accepted an invalid scenario: {w}"))),
        Ok(Err(e)) => {
            check_error(table, sets, &e).map(|()| false).map_err(|w| describe(format!("{w}\n--- error: {e}")))
        }
    }
}

fn fuzz(base: &str, stream: u64) -> (usize, usize) {
    let seed = env_u64("SAILTOW_FUZZ_SEED", 0x5a11_70e5);
    let cases = env_u64("SAILTOW_FUZZ_CASES", 3000);
    let mut g = Gen(Rng::stream(seed, stream));
    let (mut ok, mut err) = (0, 0);
    for case in 0..cases {
        let mut text = base.to_owned();
        for _ in 0..1 + g.below(3) {
            text = mutate(&mut g, &text);
        }
        let sets: Vec<String> = (0..1 + g.below(3)).map(|_| g.set()).collect();
        // The text as TOML, once: what the checks compare the problems with.
        let table = text.parse::<Table>();
        for s in [&[][..], &sets[..]] {
            match run_case(&text, &table, s) {
                Ok(true) => ok += 1,
                Ok(false) => err += 1,
                Err(w) => panic!("case {case} (seed {seed:#x}, stream {stream}): {w}"),
            }
        }
    }
    (ok, err)
}

#[test]
fn mutated_loose_scenarios_never_panic_and_every_problem_names_its_key() {
    let (ok, err) = fuzz(LOOSE, 1);
    // The mix must exercise both outcomes.
    assert!(ok > 100 && err > 100, "accepted {ok}, rejected {err}");
}

#[test]
fn mutated_tight_scenarios_never_panic_and_every_problem_names_its_key() {
    let (ok, err) = fuzz(TIGHT, 2);
    assert!(ok > 100 && err > 100, "accepted {ok}, rejected {err}");
}

#[test]
fn random_overrides_alone_never_panic() {
    let mut g = Gen(Rng::stream(env_u64("SAILTOW_FUZZ_SEED", 0x5a11_70e5), 3));
    for case in 0..2000 {
        let sets: Vec<String> = (0..1 + g.below(4)).map(|_| g.set()).collect();
        let text = if g.chance(0.5) { "" } else { "[sail]\ncount = 3\n" };
        if let Err(w) = run_case(text, &text.parse::<Table>(), &sets) {
            panic!("case {case}: {w}");
        }
    }
}

/// Found by the fuzzer: a quoted name with a dot at the top level passed
/// for the key at that path, and silently overrode it.
#[test]
fn a_quoted_dotted_name_is_one_unknown_key_not_a_path() {
    let e = parse("\"sail.count\" = 3\n[sail]\ncount = 6\n", "q").expect_err("must not validate");
    assert_eq!(e.problems.len(), 1, "{e}");
    let p = &e.problems[0];
    assert_eq!((p.key.as_str(), p.value.as_str()), ("\"sail.count\"", "3"));
    assert!(p.message.starts_with("unknown top-level key") && p.message.contains("without quotes"), "{e}");
    let e = parse("[controller]\n\"loose.rule\" = \"upper\"\n", "q").expect_err("must not validate");
    assert_eq!(e.problems[0].key, "controller.\"loose.rule\"", "{e}");
}
