//! The layering rule, checked on the dependency graph: `magcal-core` (the math and the file
//! formats) must not depend on the service stack, so another program can embed the estimators
//! and the field model alone.

use std::process::Command;

/// Crates of the service stack that must never appear under `magcal-core`.
const SERVICE_CRATES: [&str; 6] = ["tokio", "sqlx", "axum", "tower", "hyper", "tower-http"];

fn normal_dependencies(package: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let output = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-f",
            "{p}",
            "-p",
        ])
        .arg(package)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        output.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

#[test]
fn core_has_no_service_dependencies() {
    let deps = normal_dependencies("magcal-core");
    assert!(
        deps.iter().any(|d| d == "magcal-core"),
        "the tree lists the package itself: {deps:?}"
    );
    assert!(
        deps.iter().any(|d| d == "satkit"),
        "the tree lists the core's own dependencies: {deps:?}"
    );
    for banned in SERVICE_CRATES {
        assert!(
            !deps.iter().any(|d| d == banned),
            "magcal-core depends on {banned}: {deps:?}"
        );
    }
}

#[test]
fn simulation_has_no_service_dependencies() {
    let deps = normal_dependencies("magcal-sim");
    assert!(deps.iter().any(|d| d == "magcal-core"), "{deps:?}");
    for banned in SERVICE_CRATES {
        assert!(
            !deps.iter().any(|d| d == banned),
            "magcal-sim depends on {banned}: {deps:?}"
        );
    }
}

#[test]
fn the_service_does_depend_on_the_stack() {
    // The check above would pass vacuously if `cargo tree` printed nothing useful.
    let deps = normal_dependencies("magcal");
    assert!(
        deps.iter().any(|d| d == "tokio") && deps.iter().any(|d| d == "sqlx"),
        "{deps:?}"
    );
}
