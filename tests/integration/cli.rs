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

#[test]
fn paper_report_has_a_row_per_claim() {
    let v = json(&sailtow(&["paper", "--json", "--sweep-m0-step-deg", "90"]));
    let rows = v.as_array().unwrap();
    let ids: Vec<&str> = rows.iter().map(|r| r["id"].as_str().unwrap()).collect();
    for id in [
        "srp_force",
        "omega3_ratio",
        "gamma_opt",
        "eq19",
        "eq20",
        "eq31",
        "deflection_5y",
        "dv_5y",
        "deflection_8y",
        "wie_single_sail",
        "propellant",
        "linear_in_sails",
    ] {
        assert!(ids.contains(&id), "missing row {id}");
    }
    for r in rows {
        let v = r["verdict"].as_str().unwrap();
        assert!(["reproduced", "reproduced_under_reading", "not_reproduced"].contains(&v));
        assert!(!r["reason"].as_str().unwrap().is_empty());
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
        (vec!["deflect", "--sweep-m0-step-deg", "0"], vec!["--sweep-m0-step-deg", "(0, 360]"]),
        (vec!["deflect", "--isp-s", "abc"], vec!["--isp-s", "abc", "not a number"]),
        (vec!["design", "--z0-m", "146"], vec!["--rho0-m"]),
        (vec!["deflect", "--no-such-flag"], vec!["--no-such-flag"]),
        (vec!["frobnicate"], vec!["frobnicate"]),
    ] {
        let o = sailtow(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        for n in needles {
            assert!(e.contains(n), "{args:?}: stderr lacks {n:?}:\n{e}");
        }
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
