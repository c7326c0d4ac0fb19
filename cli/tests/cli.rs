//! The `formation` front door as a user meets it: exit codes, messages, output files.

use std::path::PathBuf;
use std::process::Command;

fn formation() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_formation"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
}

/// A fresh folder for one test's output, registered for the independent checker (a folder
/// that ends without a summary.json is counted as skipped there).
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    formation_tests::register_for_check("dir", &d);
    d
}

#[test]
fn check_accepts_the_paper_and_rejects_the_printed_version() {
    let ok = formation()
        .args(["check", "config/paper.yaml"])
        .output()
        .unwrap();
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("OK"));

    let bad = formation()
        .args(["check", "config/paper_as_printed.yaml"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("cycle 2-3-4"), "{err}");
    assert!(err.contains("roll residual 0.785398 rad (pi/4)"), "{err}");
}

#[test]
fn missing_file_and_bad_yaml_are_clear_errors() {
    let out = formation()
        .args(["check", "config/nope.yaml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot read scenario file config/nope.yaml"),
        "{err}"
    );

    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("typo.yaml");
    let text = std::fs::read_to_string("../config/paper.yaml")
        .or_else(|_| {
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/paper.yaml"))
        })
        .unwrap()
        .replace("t_final:", "t_finale:");
    std::fs::write(&f, text).unwrap();
    let out = formation().arg("check").arg(&f).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown field `t_finale`"), "{err}");
    assert!(err.contains("typo.yaml"), "{err}");
}

#[test]
fn simulate_writes_summary_and_trajectory_and_exits_by_the_specs() {
    // One folder per run, kept for the independent checker (`tmp` empties it next time).
    let base = tmp("sim");
    let dir = base.join("paper");
    let out = formation()
        .args(["simulate", "config/paper.yaml", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["mode"], "in_process");
    assert_eq!(summary["scenario"], "paper");
    assert_eq!(summary["ticks"], 3000);
    assert_eq!(summary["all_specs_held"], true);
    for key in [
        "formation",
        "agent_collision",
        "obstacle_collision",
        "workspace_boundary",
        "connectivity",
        "singularity",
    ] {
        assert_eq!(summary["specs"][key]["held"], true, "{key}");
    }
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(csv.starts_with("t,a1_px,a1_py,a1_pz,a1_phi,a1_theta,a1_psi"));
    assert_eq!(csv.lines().count(), 3002);

    // infeasible without the flag: refused; with it: runs, exit 1 (formation not reached)
    let dir = base.join("paper_as_printed");
    let refused = formation()
        .args([
            "simulate",
            "config/paper_as_printed.yaml",
            "--quiet",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    let ran = formation()
        .args([
            "simulate",
            "config/paper_as_printed.yaml",
            "--allow-infeasible",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(ran.status.code(), Some(1));
    let table = String::from_utf8_lossy(&ran.stdout);
    assert!(
        table.contains("STALLED") && table.contains("VIOLATED"),
        "{table}"
    );
}

/// `formation generate` writes a scenario that `check` accepts, the same for the same seed,
/// another for another seed; bad settings are clear errors (exit 2).
#[test]
fn generate_writes_reproducible_valid_scenarios() {
    let dir = tmp("generate");
    std::fs::create_dir_all(&dir).unwrap();
    let gen = |seed: &str, file: &str| {
        let f = dir.join(file);
        let out = formation()
            .args(["generate", "--seed", seed, "--agents", "5-8", "--out"])
            .arg(&f)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read_to_string(&f).unwrap()
    };
    let a = gen("11", "a.yaml");
    assert_eq!(a, gen("11", "b.yaml"));
    assert_ne!(a, gen("12", "c.yaml"));
    let check = formation()
        .arg("check")
        .arg(dir.join("a.yaml"))
        .output()
        .unwrap();
    assert_eq!(
        check.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let bounded = formation()
        .args(["generate", "--seed", "3", "--bounds", "4", "--law", "paper"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&bounded.stdout);
    assert!(
        text.contains("max_force:") && text.contains("law: paper"),
        "{text}"
    );
    for (args, needle) in [
        (vec!["--agents", "1"], "need at least 2"),
        (vec!["--agents", "5-3"], "low end is above the high end"),
        (vec!["--graph", "star"], "unknown graph shape"),
        (vec!["--bounds", "0.5"], "must be above 1 g"),
    ] {
        let out = formation()
            .args(["generate", "--seed", "1"])
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// A tiny campaign end to end: the table, the JSON with every run, the figure; exit 0 since
/// the layer kept every run safe.
#[test]
fn campaign_prints_writes_json_and_draws() {
    let dir = tmp("campaign");
    let out = formation()
        .args([
            "campaign",
            "--seeds",
            "3",
            "--agents",
            "3-5",
            "--t-final",
            "2",
            "--configs",
            "ct,paper,safe",
            "--quiet",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("campaign: 3 scenarios, 9 runs"), "{text}");
    assert!(
        text.contains("every run with the safety layer kept every safety spec"),
        "{text}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 9);
    assert_eq!(json["aggregates"].as_array().unwrap().len(), 3);
    assert!(json["aggregates"][2]["paired_runs"].as_u64().is_some());
    let png = std::fs::read(dir.join("campaign.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(dir.join("campaign.svg").is_file());
}
