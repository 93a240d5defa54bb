//! The last test binary of a `cargo test` run (cargo runs integration tests by name): prints which
//! tests skipped what and why in this run, as recorded by `chromadvs::test_skips::skip`. With
//! `CHROMADVS_REQUIRE_NO_SKIPS=1` (CI) any skip fails the run. A plain harness, so its output is
//! not captured.

fn main() {
    let run = std::os::unix::process::parent_id();
    let skips = chromadvs::test_skips::skips_of_run(run);
    chromadvs::test_skips::forget_run(run);
    if skips.is_empty() {
        println!("\ntest-skip summary: nothing was skipped in this run");
        return;
    }
    println!("\ntest-skip summary: {} check(s) skipped in this run:", skips.len());
    for (test, reason) in &skips {
        println!("  SKIPPED {test}: {reason}");
    }
    if std::env::var("CHROMADVS_REQUIRE_NO_SKIPS").as_deref() == Ok("1") {
        eprintln!("CHROMADVS_REQUIRE_NO_SKIPS=1: CI must skip nothing");
        std::process::exit(1);
    }
}
