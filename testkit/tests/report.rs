//! The skip report as `cargo test` shows it. A child run of this binary runs one test whose
//! shared folder does not exist: outside CI the skip and the exit summary reach stderr although
//! libtest captures the test's output; under CI the test fails, naming what is missing.

use std::process::{Command, Output};

const CHILD: &str = "child_needs_a_missing_shared_folder";
const MISSING: &str = "/nonexistent/placed-testkit-shared";

#[test]
#[ignore = "run as a child process, in the environment it needs, by the tests below"]
fn child_needs_a_missing_shared_folder() {
    let found = placed_testkit::shared("golden").is_some();
    assert!(!found, "{MISSING} exists");
}

fn run_child(ci: Option<&str>) -> Output {
    let mut c = Command::new(std::env::current_exe().unwrap());
    c.args([CHILD, "--exact", "--ignored"])
        .env("PLACED_SHARED", MISSING);
    match ci {
        Some(v) => c.env("CI", v),
        None => c.env_remove("CI"),
    };
    c.output().unwrap()
}

#[test]
fn outside_ci_a_skip_is_written_past_the_capture_and_counted_at_exit() {
    let o = run_child(None);
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{out}\n{err}");
    let reason = format!(
        "../shared not found: PLACED_SHARED={MISSING} is not a directory (set PLACED_SHARED to \
         the shared folder)"
    );
    assert!(
        err.contains(&format!("placed-testkit: SKIP {CHILD}: {reason}\n")),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "placed-testkit: 1 test skipped in report: {reason}: {CHILD}\n"
        )),
        "{err}"
    );
    assert!(out.contains("test result: ok. 1 passed"), "{out}");
}

#[test]
fn under_ci_a_missing_shared_folder_fails_the_test_and_names_it() {
    for ci in ["true", "1"] {
        let o = run_child(Some(ci));
        let all = format!(
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!o.status.success(), "CI={ci}: {all}");
        assert!(
            all.contains(&format!(
                "../shared not found: PLACED_SHARED={MISSING} is not a directory"
            )),
            "CI={ci}: {all}"
        );
        assert!(
            all.contains("set PLACED_SHARED to the shared folder"),
            "CI={ci}: {all}"
        );
        assert!(
            all.contains("test result: FAILED. 0 passed; 1 failed"),
            "CI={ci}: {all}"
        );
        assert!(!all.contains("skipped in"), "CI={ci}: {all}");
    }
}

#[test]
fn ci_false_is_not_ci() {
    let o = run_child(Some("false"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("1 test skipped in report"), "{err}");
}

#[test]
fn a_program_that_is_not_installed_is_not_found() {
    let me = std::env::current_exe().unwrap();
    assert!(placed_testkit::command_succeeds(
        me.to_str().unwrap(),
        &["--list"]
    ));
    assert!(!placed_testkit::command_succeeds(
        "placed-testkit-no-such-program",
        &[]
    ));
    assert!(!placed_testkit::command_succeeds(
        me.to_str().unwrap(),
        &["--no-such-flag"]
    ));
}
