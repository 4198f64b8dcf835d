use super::{json, sailtow, scratch};

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn design_json_has_every_key_and_consistent_values() {
    let v = json(&sailtow(&["design", "--rho0-m", "206", "--z0-m", "146", "--lambda-z", "2e-4", "--json"]));
    for k in [
        "omega3_rad_s",
        "fc0_m_s2",
        "period_s",
        "beta",
        "srp_force_1au_n",
        "srp_force_at_a_n",
        "gamma_opt_deg",
        "stable_natural",
        "rho0_min_natural_m",
        "tow_accel_m_s2",
        "eig_uncontrolled",
        "eig_controlled",
        "eig_numeric_uncontrolled",
        "eig_numeric_controlled",
    ] {
        assert!(v.get(k).is_some(), "missing key {k}");
    }
    let w = v["omega3_rad_s"].as_f64().unwrap();
    let r0 = 206f64.hypot(146.0);
    let mu = 6.674e-11 * 4.7e10;
    assert!((w * w * r0.powi(3) / mu - 1.0).abs() < 1e-12);
    assert_eq!(v["stable_natural"], false);
    assert_eq!(v["eig_numeric_controlled"].as_array().unwrap().len(), 6);
    // −λz appears among the controlled eigenvalues.
    let has = v["eig_controlled"].as_array().unwrap().iter().any(|p| (p[0].as_f64().unwrap() + 2e-4).abs() < 1e-15);
    assert!(has);
}

#[test]
fn design_table_is_readable() {
    let o = sailtow(&["design", "--rho0-m", "500", "--z0-m", "100"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("ω3 (eq 11)") && s.contains("natural stability (eq 20) yes"), "{s}");
}

#[test]
fn deflect_json_csv_and_plot() {
    let d = scratch("deflect");
    let csv = d.join("series.csv");
    let svg = d.join("deflection.svg");
    let v = json(&sailtow(&[
        "deflect",
        "--tow-years",
        "1",
        "--coast-years",
        "0.5",
        "--isp-s",
        "3000",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]));
    for k in [
        "deflection_tow_end_m",
        "deflection_end_m",
        "along_tow_end_m",
        "along_end_m",
        "transverse_tow_end_m",
        "transverse_end_m",
        "int_at_tow_end_m_s",
        "dv_tow_end_m_s",
        "impulse_per_sail_n_s",
        "propellant_per_sail_kg",
    ] {
        assert!(v[k].is_number(), "missing or non-numeric key {k}: {v}");
    }
    assert!(v["deflection_end_m"].as_f64().unwrap() > v["deflection_tow_end_m"].as_f64().unwrap());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t_day,"));
    // One row per day for 1.5 years, plus t = 0 and the tow end.
    let rows = lines.count();
    assert!((548..=550).contains(&rows), "{rows} rows");
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert!(plot.starts_with("<svg") && plot.contains("|Δr|"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn deflect_sweep_reports_min_and_max() {
    let v = json(&sailtow(&[
        "deflect",
        "--tow-years",
        "0.5",
        "--coast-years",
        "0.2",
        "--sweep-m0-step-deg",
        "120",
        "--json",
    ]));
    let runs = v["sweep"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    let ends: Vec<f64> = runs.iter().map(|r| r["deflection_end_m"].as_f64().unwrap()).collect();
    let lo = ends.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ends.iter().copied().fold(0.0, f64::max);
    assert_eq!(v["sweep"]["min"]["deflection_end_m"].as_f64().unwrap(), lo);
    assert_eq!(v["sweep"]["max"]["deflection_end_m"].as_f64().unwrap(), hi);
}

/// `sailtow paper --json`: every row has the fields of issue 17, a verdict
/// that follows from its numbers, and no row says reproduced outside its
/// tolerance.
#[test]
fn paper_report_rows_carry_their_numbers_and_verdicts_follow_them() {
    let v = json(&sailtow(&["paper", "--json", "--sweep-m0-step-deg", "90"]));
    let rows = v.as_array().unwrap();
    let ids: Vec<&str> = rows.iter().map(|r| r["id"].as_str().unwrap()).collect();
    for id in [
        "srp_force",
        "srp_cancels_gravity",
        "omega3_ratio",
        "gamma_opt",
        "eq4",
        "eq19",
        "eq20",
        "eq31",
        "deflection_5y",
        "dv_5y",
        "deflection_8y",
        "ratio_to_wie",
        "wie_single_sail",
        "propellant",
        "propellant_per_year",
        "loose_jumps",
        "tight_b",
        "tight_ring_radius",
        "steady_control_z",
        "steady_control_along_z",
        "linear_in_sails",
    ] {
        assert!(ids.contains(&id), "missing row {id}");
    }
    let mut distinct = ids.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), ids.len(), "duplicate row ids: {ids:?}");
    for r in rows {
        let id = r["id"].as_str().unwrap();
        for key in ["id", "claim", "paper_value", "computed_value", "unit", "tolerance", "verdict", "reading"] {
            assert!(r.get(key).is_some(), "{id}: no {key}");
        }
        assert!(!r["claim"].as_str().unwrap().is_empty(), "{id}: empty claim");
        assert!(!r["reading"].as_str().unwrap().is_empty(), "{id}: empty reading");
        assert!(!r["unit"].as_str().unwrap().is_empty(), "{id}: empty unit");
        let paper = r["paper_value"].as_f64().unwrap_or_else(|| panic!("{id}: paper_value not a number"));
        let tol = r["tolerance"].as_f64().unwrap_or_else(|| panic!("{id}: tolerance not a number"));
        assert!(tol >= 0.0, "{id}: tolerance {tol}");
        let verdict = r["verdict"].as_str().unwrap();
        assert!(
            ["reproduced", "reproduced_under_reading", "explained_by", "not_reproduced"].contains(&verdict),
            "{id}: verdict {verdict}"
        );
        let kind = r["reading_kind"].as_str().unwrap();
        match r["computed_value"].as_f64() {
            None => {
                assert!(r["computed_value"].is_null(), "{id}: computed_value neither a number nor null");
                assert_eq!(verdict, "not_reproduced", "{id}: nothing computed, yet {verdict}");
                assert!(!r["note"].as_str().unwrap().is_empty(), "{id}: not computable without a reason");
            }
            Some(c) => {
                let err = ((c - paper) / paper).abs();
                let within = err <= tol;
                let expected = match (within, kind) {
                    (false, _) => "not_reproduced",
                    (true, "literal") => "reproduced",
                    (true, "a_priori") => "reproduced_under_reading",
                    (true, "solved_from_paper") => "explained_by",
                    (true, k) => panic!("{id}: reading kind {k} with a computed value"),
                };
                assert_eq!(verdict, expected, "{id}: computed {c}, paper {paper}, rel. err {err:e}, tol {tol:e}");
                if verdict.starts_with("reproduced") {
                    assert!(err <= tol, "{id}: says {verdict} at rel. err {err:e} > tol {tol:e}");
                }
            }
        }
        for a in r["alternatives"].as_array().unwrap() {
            assert!(!a["reading"].as_str().unwrap().is_empty(), "{id}: an alternative without a reading");
        }
    }
}

#[test]
fn bad_values_name_flag_value_and_range_with_status_2() {
    for (args, needles) in [
        (vec!["design", "--rho0-m", "206", "--z0-m", "146", "--mass-kg", "-1"], vec!["--mass-kg", "-1", "> 0"]),
        (vec!["design", "--rho0-m", "206", "--z0-m", "0"], vec!["--z0-m", "0", "> 0"]),
        (vec!["design", "--rho0-m", "206", "--z0-m", "-5"], vec!["--z0-m", "-5"]),
        (vec!["design", "--rho0-m", "NaN", "--z0-m", "146"], vec!["--rho0-m", "NaN", "finite"]),
        (vec!["deflect", "--e", "1.2"], vec!["--e", "1.2", "[0, 1)"]),
        (vec!["deflect", "--e", "1"], vec!["--e", "[0, 1)"]),
        (vec!["deflect", "--tow-direction", "sideways"], vec!["--tow-direction", "sideways", "along_full"]),
        (vec!["deflect", "--tow-magnitude", "big"], vec!["--tow-magnitude", "big", "zgrav | gravmag | srp"]),
        (vec!["deflect", "--sails", "0"], vec!["--sails", "1 to 1000"]),
        (vec!["deflect", "--gamma-deg", "90"], vec!["--gamma-deg", "[0, 90)"]),
        (vec!["deflect", "--tow-years", "inf"], vec!["--tow-years", "inf"]),
        (vec!["deflect", "--sweep-m0-step-deg", "0"], vec!["--sweep-m0-step-deg", "[0.1, 360]"]),
        (vec!["deflect", "--isp-s", "abc"], vec!["--isp-s", "abc", "not a number"]),
        (vec!["design", "--z0-m", "146"], vec!["--rho0-m"]),
        (vec!["deflect", "--no-such-flag"], vec!["--no-such-flag"]),
        (vec!["frobnicate"], vec!["frobnicate"]),
        (vec!["sail", "--run-id", "r1", "--sail", "1,1"], vec!["--sail", "'1'", "named twice"]),
        (vec!["sail", "--run-id", "r1", "--sail", "0,9"], vec!["--sail", "'9'", "0 to 5"]),
        (vec!["run", "--set", "loop.sail_processes=two"], vec!["loop.sail_processes", "two", "per_sail | one"]),
    ] {
        let o = sailtow(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        for n in needles {
            assert!(e.contains(n), "{args:?}: stderr lacks {n:?}:\n{e}");
        }
    }
}

/// The inputs of issue 16 that panicked, aborted, ran without end or were
/// accepted and then ignored: each exits 2 at once, naming the key or
/// flag, the value and what is allowed (or why the mode cannot honour it).
#[test]
fn out_of_range_runs_and_choices_a_mode_cannot_honour_exit_2() {
    let tight_at_0 = ["controller.kind=tight", "controller.tight.b=consistent", "orbit.rho0_m=0"];
    let continuous = "controller.control=continuous";
    for (args, needles) in [
        (vec!["run", "--set", "loop.peer_timeout_s=1e20"], vec!["loop.peer_timeout_s", "(0, 3600]"]),
        (vec!["sim", "--set", "loop.connect_timeout_s=inf"], vec!["loop.connect_timeout_s", "inf"]),
        (vec!["deflect", "--output-step-days", "1e-6"], vec!["--output-step-days", "at most 200000"]),
        (vec!["deflect", "--tow-years", "1e300"], vec!["--tow-years", "1e300", "[0, 100]"]),
        (vec!["deflect", "--coast-years", "101"], vec!["--coast-years", "101", "[0, 100]"]),
        (vec!["deflect", "--sweep-m0-step-deg", "1e-9"], vec!["--sweep-m0-step-deg", "1e-9", "3600 runs"]),
        (vec!["deflect", "--jobs", "2"], vec!["--jobs", "--sweep-m0-step-deg"]),
        (vec!["sim", "--set", "dynamics.dt_s=1e-9"], vec!["run.duration_s", "2e13 ticks", "at most 1e9"]),
        (vec!["sim", "--set", "run.duration_s=1e30"], vec!["run.duration_s", "1e30", "at most 1e9"]),
        (vec!["sim", "--set", "loop.ticks=20001"], vec!["loop.ticks", "20001", "20000 ticks"]),
        (
            vec!["sim", "--set", "run.output_every_s=1", "--set", "run.duration_s=1e6"],
            vec!["run.output_every_s", "6000006 trajectory rows", "2e6"],
        ),
        (
            vec!["sim", "--set", tight_at_0[0], "--set", tight_at_0[1], "--set", tight_at_0[2]],
            vec!["orbit.rho0_m", "tight"],
        ),
        (
            vec![
                "sim",
                "--set",
                "controller.kind=tight",
                "--set",
                "controller.tight.b=consistent",
                "--set",
                "sail.count=1",
            ],
            vec!["controller.tight.b", "sail.count ≥ 2"],
        ),
        (vec!["bench", "--duration-s", "-1"], vec!["--duration-s", "-1", "(0, 3600]"]),
        (vec!["bench", "--duration-s", "nan"], vec!["--duration-s", "nan", "(0, 3600]"]),
        (vec!["bench", "--duration-s", "0.001"], vec!["--duration-s", "at least 10"]),
        (vec!["bench", "--rounds", "0"], vec!["--rounds", "1..=100"]),
        (vec!["bench", "--deadline-fraction", "2"], vec!["--deadline-fraction", "2", "(0, 1]"]),
        (vec!["bench", "--lockstep-ticks", "0"], vec!["--lockstep-ticks", "20..=100000000"]),
        (vec!["bench", "--rate-hz", "1000,0"], vec!["--rate-hz", "[1, 100000]"]),
        (vec!["run", "--set", "loop.rate_hz=0.1"], vec!["loop.rate_hz", "0.1", "[1, 100000]"]),
        (
            vec!["run", "--set", "loop.peer_timeout_s=0.01", "--set", "loop.rate_hz=10"],
            vec!["loop.rate_hz", "peer_timeout_s"],
        ),
        (
            vec!["run", "--set", "run.duration_s=1e9", "--set", "run.output_every_s=1e4", "--set", "loop.rate_hz=1"],
            vec!["loop.rate_hz", "30 days"],
        ),
        (vec!["run", "--set", continuous], vec!["controller.control", "sailtow run", "samples by construction"]),
        (vec!["soak", "--duration", "1s", "--set", continuous], vec!["controller.control", "sailtow soak"]),
        (vec!["bench", "--set", continuous], vec!["controller.control", "sailtow bench"]),
        (vec!["montecarlo", "--loop", "--set", continuous], vec!["controller.control", "montecarlo --loop"]),
        (vec!["montecarlo", "--loop", "--jobs", "2"], vec!["--jobs", "--loop"]),
        (vec!["plant", "--run-id", "r1", "--out", "/nonexistent-x", "--set", continuous], vec!["sailtow-plant"]),
        (vec!["soak", "--duration", "10s", "--report-every", "20s"], vec!["--report-every", "--duration"]),
        (vec!["soak", "--duration", "1e12"], vec!["--duration", "at most 1000000000"]),
    ] {
        let t0 = std::time::Instant::now();
        let o = sailtow(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        for n in needles {
            assert!(e.contains(n), "{args:?}: stderr lacks {n:?}:\n{e}");
        }
        assert!(t0.elapsed() < std::time::Duration::from_secs(5), "{args:?} took {:?}", t0.elapsed());
    }
}

#[test]
fn unwritable_output_is_a_clear_error() {
    let o = sailtow(&["deflect", "--tow-years", "0.1", "--coast-years", "0", "--csv", "/nonexistent-dir/x.csv"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("/nonexistent-dir/x.csv"), "{}", stderr(&o));
}

#[test]
fn help_and_version_exit_zero() {
    assert!(sailtow(&["--help"]).status.success());
    assert!(sailtow(&["--version"]).status.success());
    assert!(sailtow(&["deflect", "--help"]).status.success());
}

/// The main job's default (config/loose.toml, drift-free initial velocity)
/// holds its formation for the whole 20000 s: no avoidance ever fires. The
/// literal reading (config/loose-literal.toml, zero velocity) drifts apart.
#[test]
fn the_default_formation_holds_and_the_literal_reading_drifts_apart() {
    let d = scratch("holds");
    let run = |name: &str, file: Option<&str>| {
        let dir = d.join(name);
        let mut args = vec!["sim".to_string(), "--quiet".into(), "--out".into(), dir.display().to_string()];
        args.extend(file.map(|f| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(f).display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = sailtow(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        (s["avoidance_triggers"].as_u64().unwrap(), s["max_target_error_m"].as_f64().unwrap())
    };
    // Measured 2026-12-16: 0 triggers and 11.8 m; 1 trigger and 249.2 m.
    let (triggers, error_m) = run("default", None);
    assert_eq!(triggers, 0, "the default formation fired avoidance ({error_m} m off target)");
    assert!(error_m < 20.0, "the default formation strays {error_m} m from its targets");
    let (triggers, error_m) = run("literal", Some("config/loose-literal.toml"));
    assert!(triggers >= 1 && error_m > 100.0, "the literal reading: {triggers} triggers, {error_m} m");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn sim_writes_the_run_folder_and_is_deterministic() {
    let d = scratch("sim");
    let run = |name: &str, extra: &[&str]| {
        let dir = d.join(name);
        let mut args = vec!["sim", "--quiet", "--out", dir.to_str().unwrap(), "--set", "run.duration_s=3600"];
        for e in extra {
            args.extend(["--set", *e]);
        }
        let o = sailtow(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        (dir, s)
    };
    let (dir, s) = run("a", &[]);
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert_eq!(text.lines().next().unwrap(), "t_s,sail,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,fx_m_s2,fy_m_s2,fz_m_s2");
    // 61 output times (every 60 s from 0 to 3600) × 6 sails.
    assert_eq!(text.lines().count(), 1 + 61 * 6);
    assert!(std::fs::read_to_string(dir.join("events.csv")).unwrap().starts_with("t_s,kind,i,j,distance_m"));
    for k in [
        "min_pair_distance_m",
        "min_pair_distance_t_s",
        "avoidance_triggers",
        "dv_ctrl_m_s",
        "propellant_kg",
        "final_altitude_error_m",
        "final_radius_m",
        "max_target_error_m",
        "converged_after_s",
        "trajectory_hash",
    ] {
        assert!(s.get(k).is_some(), "summary lacks {k}");
    }
    assert_eq!(s["dv_ctrl_m_s"].as_array().unwrap().len(), 6);
    for f in ["formation_xy.svg", "formation_side.svg", "pair_distances.svg", "control.svg"] {
        assert!(std::fs::read_to_string(dir.join(f)).unwrap().starts_with("<svg"), "{f}");
    }
    let (_, again) = run("b", &[]);
    assert_eq!(s["trajectory_hash"], again["trajectory_hash"]);
    let (_, other) = run("c", &["initial.seed=7"]);
    assert_ne!(s["trajectory_hash"], other["trajectory_hash"]);
    let (_, simp) = run("d", &["dynamics.model=simplified"]);
    assert_ne!(s["trajectory_hash"], simp["trajectory_hash"]);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn tight_sim_with_consistent_b_converges_onto_the_targets() {
    let d = scratch("tight");
    let o = sailtow(&[
        "sim",
        "config/tight.toml",
        "--quiet",
        "--out",
        d.to_str().unwrap(),
        "--set",
        "controller.tight.b=consistent",
        "--set",
        "run.duration_s=4000",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert!(s["converged_after_s"].as_f64().is_some_and(|t| t > 0.0 && t < 4000.0), "{}", s["converged_after_s"]);
    assert!(s["max_target_error_m"].as_f64().unwrap() < 1.0);
    assert!((s["tight_b"].as_f64().unwrap() - 0.01567).abs() < 1e-5);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn design_tight_reports_the_consistent_b() {
    let v = json(&sailtow(&["design", "tight", "--json"]));
    assert!((v["consistent_b"].as_f64().unwrap() - 0.01567).abs() < 1e-5);
    assert!((v["ring_radius_for_b_m"].as_f64().unwrap() - 226.57).abs() < 0.01);
    assert!(v["consistent_b_max_real_eig_per_s"].as_f64().unwrap() < 0.0);
}

#[test]
fn host_check_reports_the_machine() {
    let v = json(&sailtow(&["host-check", "--json"]));
    assert!(v["kernel"].as_str().is_some_and(|k| !k.is_empty()));
    assert!(v["cpus_usable"].as_u64().unwrap() >= 1);
    assert!(v["timer_slack_ns"].is_number());
    assert!(!v["notes"].as_array().unwrap().is_empty());
    // The DAMON threads it counts are those /proc lists, and a note says so.
    let kdamonds = std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(Result::ok)
        .filter_map(|e| std::fs::read_to_string(e.path().join("comm")).ok())
        .filter(|c| c.starts_with("kdamond"))
        .count() as u64;
    assert_eq!(v["kdamonds_running"].as_u64(), Some(kdamonds));
    let noted = v["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("kdamond"));
    assert_eq!(noted, kdamonds > 0);
    // The idle driver and the guest's halt-poll window are what sysfs says.
    let sys = |p: &str| std::fs::read_to_string(p).ok().map(|s| s.trim().to_string());
    let driver = sys("/sys/devices/system/cpu/cpuidle/current_driver");
    assert_eq!(v["cpuidle_driver"].as_str().map(str::to_string), driver);
    let poll_ns = sys("/sys/module/haltpoll/parameters/guest_halt_poll_ns").and_then(|s| s.parse::<u64>().ok());
    assert_eq!(v["guest_halt_poll_ns"].as_u64(), poll_ns);
    let never_polls = driver.as_deref() == Some("haltpoll") && poll_ns == Some(0);
    // Another test may hold a CPU latency request of 0 µs meanwhile, and
    // then the note says that idle CPUs poll for it instead.
    let noted = v["notes"].as_array().unwrap().iter().any(|n| {
        let n = n.as_str().unwrap();
        n.contains("never polls") || n.contains("a CPU latency request of 0 µs in force")
    });
    assert_eq!(noted, never_polls);
    // The machine's CPU latency target is what the device reads back, for
    // root only: a request in [0, 2000000000] µs.
    // SAFETY: geteuid has no arguments.
    if unsafe { libc::geteuid() } == 0 && std::path::Path::new("/dev/cpu_dma_latency").exists() {
        let us = v["cpu_latency_target_us"].as_i64().unwrap();
        assert!((0..=2_000_000_000).contains(&us), "{us}");
    } else {
        assert!(v["cpu_latency_target_us"].is_null());
    }
    // A guest is one whose CPU says so (cpuinfo's `hypervisor` flag), and
    // one without a cpuidle driver gets the note on the default idle.
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap();
    let guest =
        cpuinfo.lines().filter(|l| l.starts_with("flags")).any(|l| l.split_whitespace().any(|f| f == "hypervisor"));
    assert_eq!(v["hypervisor"].is_string(), guest, "{}", v["hypervisor"]);
    let default_idle = guest && matches!(driver.as_deref(), None | Some("none"));
    let noted = v["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("default idle"));
    assert_eq!(noted, default_idle);
}

#[test]
fn montecarlo_aggregates_seeds_and_any_one_can_be_rerun() {
    let d = scratch("mc");
    let o = sailtow(&[
        "montecarlo",
        "--seeds",
        "4",
        "--first-seed",
        "10",
        "--out",
        d.to_str().unwrap(),
        "--set",
        "run.duration_s=1200",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["runs"], 4);
    let csv = std::fs::read_to_string(d.join("montecarlo.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), vec!["10", "11", "12", "13"]);
    // The columns: seed, five figures, the trajectory hash, the status.
    assert!(rows.iter().all(|r| r.len() == 9 && r[8] == "ok"), "{csv}");
    let hashes: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[7]).collect();
    assert_eq!(hashes.len(), 4, "each seed gives its own trajectory");
    // Seed 12 re-run alone gives the same bits.
    let one = d.join("one");
    let o = sailtow(&[
        "sim",
        "--quiet",
        "--out",
        one.to_str().unwrap(),
        "--set",
        "run.duration_s=1200",
        "--set",
        "initial.seed=12",
    ]);
    assert!(o.status.success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["trajectory_hash"].as_str().unwrap(), rows[2][7]);
    assert!(d.join("min_pair_distance.svg").exists() && d.join("min_pair_distance_hist.svg").exists());
    std::fs::remove_dir_all(d).unwrap();
}
