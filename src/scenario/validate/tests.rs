use super::*;
use crate::scenario::DEFAULT_SCENARIO_TOML;

const LOOSE: &str = include_str!("../../../config/loose.toml");
const TIGHT: &str = include_str!("../../../config/tight.toml");

fn err(text: &str) -> ScenarioError {
    parse(text, "t").expect_err("should not validate")
}

fn err_set(text: &str, sets: &[&str]) -> ScenarioError {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
    parse_with_overrides(text, "t", &sets).expect_err("should not validate")
}

fn ok_set(text: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
    parse_with_overrides(text, "t", &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// The one problem of `e`, or a panic listing them all.
fn only(e: &ScenarioError) -> &Problem {
    assert_eq!(e.problems.len(), 1, "{e}");
    &e.problems[0]
}

fn default_f64(path: &str) -> f64 {
    match schema::find(path).unwrap().default {
        KeyDefault::Float(x) => x,
        d => panic!("{path}: {d:?}"),
    }
}

#[test]
fn shipped_loose_scenario_is_the_paper_example() {
    let s = parse(LOOSE, "config/loose.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.name, "config/loose.toml");
    assert_eq!(s.controller.kind, ControllerKind::Loose);
    assert_eq!((s.orbit.rho0_m, s.orbit.z0_m, s.sail.gamma_deg, s.sail.count), (206.0, 146.0, 35.0, 6));
    let l = &s.controller.loose;
    assert_eq!((l.lambda_z, l.w, l.l_m, l.rule), (2e-4, 1e-5, 100.0, AvoidRule::Index));
    assert_eq!(s.initial.offsets, InitialOffsets::Random { radius_m: 10.0, seed: 1, shape: RandomShape::Disc });
    // The drift-free reading of §5.4's unstated velocity (the literal one
    // is config/loose-literal.toml).
    assert_eq!(s.initial.velocity, InitialVelocity::DriftFree);
    let literal = parse(include_str!("../../../config/loose-literal.toml"), "l").unwrap();
    assert_eq!(literal.initial.velocity, InitialVelocity::Zero);
    assert_eq!(Scenario { name: s.name.clone(), initial: s.initial.clone(), ..literal }, s);
    // One run length for every command: 20000 ticks of 1 s, sim and loop alike.
    assert_eq!((s.run.duration_s, s.run_loop.ticks, s.run_ticks()), (20_000.0, None, 20_000));
    assert_eq!(parse(DEFAULT_SCENARIO_TOML, "d").map(|d| d.controller), Ok(s.controller));
}

#[test]
fn shipped_tight_scenario_is_the_paper_example() {
    let s = parse(TIGHT, "config/tight.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.controller.kind, ControllerKind::Tight);
    let t = &s.controller.tight;
    assert_eq!((t.k_a, t.k_d, t.c, t.d, t.b), (4e5, 3e4, 0.01, 0.03, AvoidGain::Value(0.0171)));
    assert_eq!((s.orbit.rho0_m, s.orbit.z0_m), (206.0, 146.0));
    assert!(matches!(s.initial.offsets, InitialOffsets::Random { shape: RandomShape::Ball, .. }));
}

#[test]
fn minimal_file_takes_every_default_from_the_schema() {
    let s = parse("[sail]\ncount = 3\n", "mini").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.sail.count, 3);
    assert_eq!(s.initial.offsets, InitialOffsets::Given(vec![[0.0; 3]; 3]));
    assert_eq!(s.mission.a_au, default_f64("mission.a_au"));
    assert_eq!(s.mission.mass_kg, 4.7e10);
    assert_eq!(s.sail.mass_kg, default_f64("sail.mass_kg"));
    assert_eq!(s.orbit.rho0_m, default_f64("orbit.rho0_m"));
    assert_eq!(s.dynamics.model, ModelKind::Full);
    assert_eq!(s.dynamics.dt_s, default_f64("dynamics.dt_s"));
    assert_eq!((s.controller.kind, s.controller.control), (ControllerKind::Loose, ControlMode::Sampled));
    assert_eq!(s.controller.loose.lambda_z, default_f64("controller.loose.lambda_z"));
    assert_eq!(s.controller.tight.b, AvoidGain::Value(default_f64("controller.tight.b")));
    assert_eq!(s.controller.tight.phi, default_f64("controller.tight.phi"));
    assert_eq!(s.initial.velocity, InitialVelocity::Zero);
    assert_eq!(s.run.duration_s, 172800.0);
    assert_eq!(s.run.converged_tol_m, default_f64("run.converged_tol_m"));
    // An empty file is the all-defaults scenario.
    let e = parse("", "empty").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e.sail.count, 6);
    assert_eq!(e.initial.offsets, InitialOffsets::Given(vec![[0.0; 3]; 6]));
}

#[test]
fn the_builder_reads_every_schema_key() {
    let mut read = BTreeSet::new();
    for text in ["[initial]\nrandom_radius_m = 5\n", "[sail]\ncount = 1\n[initial]\noffsets_m = [[1, 2, 3]]\n"] {
        let table: Table = text.parse().unwrap();
        let (mut c, mut problems) = (Checked::default(), Vec::new());
        walk(&table, "", &mut c, &mut problems);
        c.fill_defaults(&mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        let _ = build(&c, "t");
        read.extend(c.read.into_inner());
    }
    let unread: Vec<_> = SCHEMA.iter().map(|k| k.path).filter(|p| !read.contains(p)).collect();
    assert!(unread.is_empty(), "keys validated but never put in the Scenario: {unread:?}");
}

#[test]
fn every_allowed_word_builds() {
    for k in SCHEMA {
        let words: Vec<&str> = match k.kind {
            KeyKind::Enum(w) => w.to_vec(),
            KeyKind::FloatOrWord { word, .. } => vec![word],
            _ => continue,
        };
        for w in words {
            ok_set("", &[&format!("{}={w}", k.path)]);
        }
    }
    assert_eq!(ok_set("", &["controller.tight.b=consistent"]).controller.tight.b, AvoidGain::Consistent);
    assert_eq!(ok_set("", &["controller.loose.rule=upper"]).controller.loose.rule, AvoidRule::Upper);
    assert_eq!(ok_set("", &["initial.velocity=drift_free"]).initial.velocity, InitialVelocity::DriftFree);
    assert_eq!(ok_set("", &["controller.control=continuous"]).controller.control, ControlMode::Continuous);
}

#[test]
fn unknown_key_is_reported_with_its_path_and_what_is_allowed() {
    let e = err("[sail]\ncount = 3\nmas_kg = 2500\n");
    let p = only(&e);
    assert_eq!((p.key.as_str(), p.value.as_str()), ("sail.mas_kg", "2500"));
    assert!(p.message.starts_with("unknown key; allowed in [sail]: count, mass_kg, side_m, gamma_deg"), "{p}");
    assert!(p.message.ends_with("(did you mean mass_kg?)"), "{p}");

    let e = err("[controller.tigth]\nc = 1\n");
    let p = only(&e);
    assert_eq!(p.key, "controller.tigth");
    assert!(p.message.contains("unknown section") && p.message.contains("[controller.tight]"), "{p}");

    let e = err("[sial]\ncount = 3\n");
    assert!(only(&e).message.contains("sections: [mission], [sail]"), "{e}");
    let e = err("sail = 3\n");
    assert_eq!(only(&e).message, "must be a section [sail] (a table), got an integer");
}

#[test]
fn every_problem_in_a_file_is_reported_in_schema_order() {
    let text = "\
[sail]
count = 0
mass_kg = -1
color = \"red\"
[dynamics]
model = \"fancy\"
dt_s = 1000
[controller.tight]
phi = -1
[run]
isp_s = \"high\"
";
    let e = err(text);
    let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "sail.count",
            "sail.mass_kg",
            "sail.color",
            "dynamics.model",
            "dynamics.dt_s",
            "controller.tight.phi",
            "run.isp_s"
        ],
        "{e}"
    );
    let text = e.to_string();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "scenario t: 7 problem(s)");
    assert_eq!(lines[1], "  sail.count = 0: must be an integer from 1 to 32");
    assert_eq!(lines[2], "  sail.mass_kg = -1: must be a finite number > 0");
    assert_eq!(lines[4], "  dynamics.model = \"fancy\": expected one of: full | simplified");
    assert_eq!(lines[5], "  dynamics.dt_s = 1000: must be a finite number in (0, 600]");
    assert_eq!(lines[6], "  controller.tight.phi = -1: must be a finite number ≥ 0");
    assert_eq!(lines[7], "  run.isp_s = \"high\": must be a finite number > 0, got a string");
    for p in &e.problems {
        assert!(!p.message.ends_with('.') && !p.message.starts_with(char::is_uppercase), "{p}");
    }
}

#[test]
fn overrides_apply_over_the_file() {
    let s = ok_set(
        LOOSE,
        &[
            "dynamics.model=simplified",
            "sail.count=4",
            "initial.random_radius_m = 2.5",
            "run.duration_s=3600",
            "run.duration_s=7200",
        ],
    );
    assert_eq!((s.dynamics.model, s.sail.count, s.run.duration_s), (ModelKind::Simplified, 4, 7200.0));
    assert!(matches!(s.initial.offsets, InitialOffsets::Random { radius_m: 2.5, .. }));
    // Arrays, and sections the file does not have.
    let s = ok_set("", &["sail.count=2", "initial.offsets_m=[[1,0,0],[0,-1,2.5]]", "controller.tight.k_a=1e5"]);
    assert_eq!(s.initial.offsets, InitialOffsets::Given(vec![[1.0, 0.0, 0.0], [0.0, -1.0, 2.5]]));
    assert_eq!(s.controller.tight.k_a, 1e5);
    // An override is checked like the file.
    let e = err_set(LOOSE, &["sail.mass_kg=-3"]);
    assert_eq!(only(&e).to_string(), "sail.mass_kg = -3: must be a finite number > 0");
}

#[test]
fn bad_overrides_are_reported_with_the_rest() {
    let e = err_set("[sail]\nmass_kg = 0\n", &["junk", "=3", "sail.cont=3", "sial.count=3", "dynamics=3"]);
    assert_eq!(e.problems.len(), 6, "{e}");
    let m: Vec<String> = e.problems.iter().map(ToString::to_string).collect();
    assert!(m[0].starts_with("--set needs KEY=VALUE, got \"junk\""), "{}", m[0]);
    assert!(m[1].starts_with("--set needs KEY=VALUE, got \"=3\""), "{}", m[1]);
    assert!(m[2].starts_with("sail.cont = 3: unknown key in --set; allowed in [sail]:"), "{}", m[2]);
    assert!(m[2].ends_with("(did you mean count?)"), "{}", m[2]);
    assert!(m[3].contains("unknown key in --set; no section [sial]"), "{}", m[3]);
    assert!(m[4].contains("[dynamics] is a section"), "{}", m[4]);
    assert_eq!(m[5], "sail.mass_kg = 0: must be a finite number > 0");
}

/// A --set replaces a value the file got wrong, but not a table the file
/// put where a value belongs: its keys are not in the schema (found by
/// the fuzz test, 2026-12-16).
#[test]
fn a_set_does_not_hide_a_table_where_a_value_belongs() {
    let e = err_set("[sail]\ngamma_deg = {a = 1}\n", &["sail.gamma_deg=35"]);
    let p = only(&e);
    assert_eq!(p.key, "sail.gamma_deg", "{p}");
    assert!(p.to_string().contains("got a table"), "{p}");
    assert!(parse_with_overrides("[sail]\ngamma_deg = \"x\"\n", "t", &["sail.gamma_deg=35".into()]).is_ok());
}

#[test]
fn toml_syntax_error_names_line_and_column() {
    let e = err("[sail]\ncount = 3\nmass_kg = = 2\n");
    let p = only(&e);
    assert!(p.message.starts_with("toml syntax error at line 3, column 11"), "{p}");
    let e = err("[sail]\ncount = 3\ncount = 4\n");
    assert!(only(&e).message.contains("line 3"), "{e}");
    // Override problems are still reported next to a syntax error.
    assert_eq!(err_set("[sail\n", &["nope"]).problems.len(), 2);
}

#[test]
fn nan_and_infinity_are_rejected() {
    let e = err("[sail]\ngamma_deg = nan\nmass_kg = inf\n[mission]\nf0_deg = -inf\n");
    let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(keys, ["mission.f0_deg", "sail.mass_kg", "sail.gamma_deg"], "{e}");
    assert_eq!(e.problems[0].to_string(), "mission.f0_deg = -inf: must be a finite number");
    let e = err_set("", &["controller.tight.b=nan"]);
    assert_eq!(only(&e).key, "controller.tight.b");
    let e = err("[initial]\noffsets_m = [[0, 0, nan]]\n[sail]\ncount = 1\n");
    assert_eq!(only(&e).key, "initial.offsets_m[0]");
}

#[test]
fn numbers_and_types() {
    // An integer is fine for a float key; a float is not an integer.
    assert_eq!(parse("[dynamics]\ndt_s = 2\n[run]\noutput_every_s = 2\n", "t").unwrap().dynamics.dt_s, 2.0);
    assert_eq!(only(&err("[sail]\ncount = 3.0\n")).message, "must be an integer from 1 to 32, got a float");
    assert_eq!(only(&err("[dynamics]\nmodel = 1\n")).message, "expected one of: full | simplified, got an integer");
    assert_eq!(only(&err("[initial]\nseed = -1\n")).message, "must be an integer ≥ 0");
    let s = parse("[initial]\nseed = 9223372036854775807\nrandom_radius_m = 0\n", "t").unwrap();
    assert!(matches!(s.initial.offsets, InitialOffsets::Random { seed: 9_223_372_036_854_775_807, .. }));
    assert_eq!(only(&err("[mission]\ne = 1\n")).message, "must be a finite number in [0, 1)");
    assert!(parse("[mission]\ne = 0\n", "t").is_ok());
}

#[test]
fn offsets_must_match_the_sail_count() {
    let e = err("[sail]\ncount = 3\n[initial]\noffsets_m = [[1, 0, 0], [0, 1, 0]]\n");
    assert_eq!(
        only(&e).to_string(),
        "initial.offsets_m: has 2 entries but sail.count = 3: give one [x, y, z] per sail"
    );
    // The default count (6) counts too.
    let e = err("[initial]\noffsets_m = [[1, 0, 0]]\n");
    assert!(only(&e).message.starts_with("has 1 entry but sail.count = 6"), "{e}");
    // Malformed entries are named by index, and no count problem is added.
    let e = err("[sail]\ncount = 3\n[initial]\noffsets_m = [[1, 0], [0, 1, 0], 7]\n");
    let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(keys, ["initial.offsets_m[0]", "initial.offsets_m[2]"], "{e}");
    assert_eq!(
        only(&err("[initial]\noffsets_m = 3\n")).message,
        format!("must be {}, got an integer", KeyKind::Vec3List.allowed())
    );
}

#[test]
fn cross_field_conflicts() {
    let e = err("[sail]\ncount = 1\n[initial]\noffsets_m = [[1, 0, 0]]\nrandom_radius_m = 5\n");
    assert_eq!(only(&e).to_string(), "initial: give offsets_m or random_radius_m, not both");
    let e = err("[dynamics]\ndt_s = 10\n[run]\noutput_every_s = 5\n");
    assert_eq!(only(&e).to_string(), "run.output_every_s = 5: must be ≥ dynamics.dt_s = 10");
}

#[test]
fn avoid_gain_is_a_number_or_consistent() {
    let s = parse("[controller.tight]\nb = \"consistent\"\n", "t").unwrap();
    assert_eq!(s.controller.tight.b, AvoidGain::Consistent);
    assert_eq!(parse("[controller.tight]\nb = 0\n", "t").unwrap().controller.tight.b, AvoidGain::Value(0.0));
    let e = err("[controller.tight]\nb = \"nope\"\n");
    assert_eq!(only(&e).to_string(), "controller.tight.b = \"nope\": must be a finite number ≥ 0 or \"consistent\"");
    assert_eq!(only(&err("[controller.tight]\nb = -0.1\n")).key, "controller.tight.b");
    assert!(only(&err("[controller.tight]\nb = true\n")).message.ends_with(", got a boolean"));
}

#[test]
fn edit_distance_counts_edits() {
    assert_eq!(edit_distance("mass_kg", "mas_kg"), 1);
    assert_eq!(edit_distance("count", "cont"), 1);
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("kitten", "sitting"), 3);
}

/// One run length for every command, and limits on it: `loop.ticks` may
/// shorten a run but never lengthen it; the ticks and the trajectory rows
/// are bounded (an endless run or an absurd allocation is refused).
#[test]
fn run_length_is_one_rule_with_limits() {
    let s = ok_set("", &["run.duration_s=100", "loop.ticks=40"]);
    assert_eq!(s.run_ticks(), 40);
    assert_eq!(ok_set("", &["run.duration_s=100", "dynamics.dt_s=0.5"]).run_ticks(), 200);
    assert_eq!(ok_set("", &["run.duration_s=0.1"]).run_ticks(), 1);
    let p = only(&err_set("", &["run.duration_s=100", "loop.ticks=101"])).clone();
    assert_eq!((p.key.as_str(), p.value.as_str()), ("loop.ticks", "101"));
    assert!(p.message.contains("100 ticks") && p.message.contains("only shortens"), "{}", p.message);
    for sets in [
        &["dynamics.dt_s=1e-9"][..],
        &["run.duration_s=1e30"],
        &["run.duration_s=1e300", "dynamics.dt_s=600", "run.output_every_s=600"],
    ] {
        let p = only(&err_set("", sets)).clone();
        assert_eq!(p.key, "run.duration_s", "{sets:?}");
        assert!(p.message.contains("at most 1e9 ticks"), "{}", p.message);
    }
    let ok = ok_set("", &["run.duration_s=1e9", "run.output_every_s=6000"]);
    assert_eq!(ok.run_ticks(), MAX_TICKS);
    let p = only(&err_set("", &["run.duration_s=1e6", "run.output_every_s=1", "sail.count=32"])).clone();
    assert_eq!(p.key, "run.output_every_s");
    assert!(p.message.contains("32000032 trajectory rows") && p.message.contains("2e6"), "{}", p.message);
    let p = only(&err_set("", &["loop.peer_timeout_s=1e20"])).clone();
    assert_eq!((p.key.as_str(), p.message.as_str()), ("loop.peer_timeout_s", "must be a finite number in (0, 3600]"));
    assert_eq!(only(&err_set("", &["loop.connect_timeout_s=3601"])).key, "loop.connect_timeout_s");
    // Realtime: a period shorter than the peer timeout, at most 30 days of wall time.
    let p = only(&err_set("", &["loop.rate_hz=1", "loop.peer_timeout_s=1"])).clone();
    assert!(p.key == "loop.rate_hz" && p.message.contains("peer_timeout_s"), "{p}");
    ok_set("", &["loop.rate_hz=1", "loop.peer_timeout_s=1", "loop.mode=lockstep"]);
    let sets = ["run.duration_s=3e6", "run.output_every_s=100", "loop.rate_hz=1"];
    assert!(only(&err_set("", &sets)).message.contains("30 days"));
    ok_set("", &[&sets[..], &["loop.mode=lockstep"]].concat());
}

/// The tight law needs a ring of radius > 0, and eq 41 needs neighbours.
#[test]
fn tight_law_refuses_a_ring_it_cannot_form() {
    let tight = ["controller.kind=tight", "controller.tight.b=consistent"];
    let p = only(&err_set("", &[&tight[..], &["orbit.rho0_m=0"]].concat())).clone();
    assert_eq!((p.key.as_str(), p.value.as_str()), ("orbit.rho0_m", "0"));
    assert!(p.message.contains("controller.kind = \"tight\""), "{}", p.message);
    let p = only(&err_set("", &[&tight[..], &["sail.count=1"]].concat())).clone();
    assert_eq!(p.key, "controller.tight.b");
    assert!(p.message.contains("sail.count ≥ 2"), "{}", p.message);
    // The loose law hovers on a point, and one tight sail with a given b is fine.
    ok_set("", &["orbit.rho0_m=0", "sail.count=1"]);
    ok_set("", &["controller.kind=tight", "sail.count=1", "controller.tight.b=0.01"]);
}

#[test]
fn network_defaults_are_no_faults() {
    let s = ok_set("", &[]);
    let n = &s.network;
    assert_eq!((n.seed, n.delay, n.direction), (5, DelayKind::None, NetworkDirection::Both));
    assert_eq!((n.delay_us, n.delay_max_us, n.delay_log_sigma), (0.0, 0.0, 0.5));
    assert_eq!((n.loss_probability, n.duplicate_probability, n.reorder_probability), (0.0, 0.0, 0.0));
    assert_eq!((n.outage_at_tick, n.outage_s, n.resend_after_us), (0, 0.0, 2000.0));
    assert!(!n.is_active() && !s.has_injection());
    // Its own seed, distinct from every other section's default.
    let seeds: BTreeSet<u64> = SCHEMA
        .iter()
        .filter(|k| k.path.ends_with(".seed") && k.path != "network.seed")
        .filter_map(|k| if let KeyDefault::Seed(s) = k.default { Some(s) } else { None })
        .collect();
    assert!(!seeds.contains(&n.seed), "network.seed's default {} is another section's: {seeds:?}", n.seed);
    let on = ok_set("", &["network.loss_probability=0.5", "network.direction=control", "network.outage_s=0.25"]);
    assert!(on.network.is_active() && on.network.direction == NetworkDirection::Control);
    let off = on.without_injection();
    assert!(!off.network.is_active() && off.network.seed == on.network.seed);
}

#[test]
fn network_keys_are_checked_with_their_field_value_and_range() {
    for (set, key, value, message) in [
        ("network.seed=-1", "network.seed", "-1", "must be an integer ≥ 0"),
        ("network.delay=slow", "network.delay", "\"slow\"", "expected one of: none | fixed | uniform | lognormal"),
        ("network.delay_us=-1", "network.delay_us", "-1", "must be a finite number in [0, 1e7]"),
        ("network.delay_max_us=2e7", "network.delay_max_us", "20000000.0", "must be a finite number in [0, 1e7]"),
        ("network.delay_log_sigma=4", "network.delay_log_sigma", "4", "must be a finite number in [0, 3]"),
        ("network.loss_probability=1.5", "network.loss_probability", "1.5", "must be a finite number in [0, 1]"),
        (
            "network.duplicate_probability=-0.1",
            "network.duplicate_probability",
            "-0.1",
            "must be a finite number in [0, 1]",
        ),
        ("network.reorder_probability=2", "network.reorder_probability", "2", "must be a finite number in [0, 1]"),
        ("network.outage_at_tick=-3", "network.outage_at_tick", "-3", "must be an integer from 0 to 1000000000"),
        ("network.outage_s=4000", "network.outage_s", "4000", "must be a finite number in [0, 3600]"),
        ("network.direction=up", "network.direction", "\"up\"", "expected one of: both | state | control"),
        ("network.resend_after_us=0", "network.resend_after_us", "0", "must be a finite number in (0, 1e7]"),
        ("network.outage_s=inf", "network.outage_s", "inf", "must be a finite number in [0, 3600]"),
        (
            "network.delay_us=\"fast\"",
            "network.delay_us",
            "\"fast\"",
            "must be a finite number in [0, 1e7], got a string",
        ),
    ] {
        let e = err_set("", &[set]);
        let p = only(&e);
        assert_eq!((p.key.as_str(), p.value.as_str(), p.message.as_str()), (key, value, message), "{set}");
    }
    let e = err_set("", &["network.delai=1"]);
    assert!(only(&e).message.contains("(did you mean delay?)"), "{e}");
}

#[test]
fn network_cross_key_problems_name_both_keys() {
    let e = err_set("", &["network.delay=uniform", "network.delay_us=300", "network.delay_max_us=100"]);
    assert_eq!(
        only(&e).to_string(),
        "network.delay_max_us = 100: must be ≥ network.delay_us = 300 for a uniform delay"
    );
    // The same rule for faults, unchanged.
    let e = err_set("", &["faults.delay=uniform", "faults.delay_us=300", "faults.delay_max_us=100"]);
    assert_eq!(only(&e).to_string(), "faults.delay_max_us = 100: must be ≥ faults.delay_us = 300 for a uniform delay");
    // Fixed or lognormal: delay_max_us is not read.
    ok_set("", &["network.delay=lognormal", "network.delay_us=300", "network.delay_max_us=100"]);
    // An outage must start on a tick of the run (here loop.ticks = 100).
    let e = err_set("", &["loop.ticks=100", "network.outage_s=1", "network.outage_at_tick=100"]);
    assert_eq!(
        only(&e).to_string(),
        "network.outage_at_tick = 100: is not a tick of the run (0 to 99): the outage of network.outage_s = 1 s would never start"
    );
    ok_set("", &["loop.ticks=100", "network.outage_s=1", "network.outage_at_tick=99"]);
    ok_set("", &["loop.ticks=100", "network.outage_s=0", "network.outage_at_tick=100"]);
    // Without loop.ticks: run.duration_s / dynamics.dt_s (20000 in loose.toml).
    err_set(DEFAULT_SCENARIO_TOML, &["network.outage_s=1", "network.outage_at_tick=20000"]);
    ok_set(DEFAULT_SCENARIO_TOML, &["network.outage_s=1", "network.outage_at_tick=19999"]);
    // The link acts per message, per tick: not with the continuous law.
    let e = err_set("", &["controller.control=continuous", "network.loss_probability=0.1"]);
    assert_eq!(
        only(&e).to_string(),
        "network: acts once per tick: it needs controller.control = \"sampled\" (the continuous law has no ticks)"
    );
    ok_set("", &["controller.control=continuous", "network.seed=9"]);
}
