//! The benchmark and check subcommands' reports: `bench-coverage`, `bench-force-qp`,
//! `bench-mpc` and `line-tracking` print what `pushswarm::bench` and
//! `pushswarm::line_tracking` measure.

use crate::exit::bad_input;
use std::path::Path;
use std::process::ExitCode;

/// `bench-coverage`: the agent's coverage step for 8 to 1000 robots.
pub fn coverage() -> ExitCode {
    for n in [8usize, 20, 100, 1000] {
        println!("coverage step, {n} robots: {:.1} µs", crate::bench::coverage_step_us(n, 400));
    }
    ExitCode::SUCCESS
}

/// `line-tracking`: thesis §2.4.7's check, its table and figure into `out`.
pub fn line_tracking(offset: f64, out: &Path, condensed: bool) -> ExitCode {
    let solver = if condensed { control::ltv_mpc::QpSolver::Condensed } else { control::ltv_mpc::QpSolver::Clarabel };
    let runs = crate::line_tracking::all(offset, solver);
    print!("{}", crate::line_tracking::table(&runs));
    if let Err(e) = std::fs::create_dir_all(out) {
        return bad_input(e);
    }
    let svg = out.join("line-tracking.svg");
    match crate::line_tracking::svg(&svg, &runs) {
        Ok(()) => {
            println!("figure: {}", svg.display());
            ExitCode::SUCCESS
        }
        Err(e) => bad_input(e),
    }
}

/// `bench-force-qp`: the team force distribution per tick and the contact placement.
pub fn force_qp() -> ExitCode {
    for n in [2usize, 3, 5] {
        let (med, p99) = crate::bench::force_qp_us(n, 20_000, f64::INFINITY, 1.0);
        // The wrench n times over, about 1.5 N per robot: over the grip, the cone program.
        let (bmed, bp99) = crate::bench::force_qp_us(n, 5_000, 1.2, n as f64);
        println!(
            "force distribution (3.22), {n} contacts: unbounded (the NNLS, whose answer stands when no robot is asked beyond its grip) median {med:.2} µs, p99 {p99:.2} µs; \
             beyond a 1.2 N grip (clarabel) median {bmed:.1} µs, p99 {bp99:.1} µs"
        );
    }
    for n in [2usize, 3] {
        let (med, max, evaluated) = crate::bench::placement_s(n, 5);
        println!("contact placement (3.16)-(3.19), {n} robots: median {med:.3} s, max {max:.3} s of 5 ({evaluated} grid placements, 20 refined)");
    }
    ExitCode::SUCCESS
}

/// `bench-mpc [--json]`: clarabel and the condensed solver side by side.
pub fn mpc(json: bool) -> ExitCode {
    let mut rows = Vec::new();
    for horizon in [10usize, 15, 30] {
        let m = crate::bench::mpc_step(horizon, 2000);
        if !json {
            println!(
                "LTV MPC step, horizon {horizon}: clarabel median {:.0} µs, p99 {:.0} µs (solve {:.0} µs, {:.0} iterations); \
                 condensed median {:.0} µs, p99 {:.0} µs (solve {:.0} µs, {:.0} active-set changes); ratio {:.1}x; \
                 largest input difference on the same QPs {:.1e}",
                m.step_median_us,
                m.step_p99_us,
                m.solve_median_us,
                m.iterations_median,
                m.condensed_step_median_us,
                m.condensed_step_p99_us,
                m.condensed_solve_median_us,
                m.condensed_iterations_median,
                m.step_median_us / m.condensed_step_median_us,
                m.max_input_difference
            );
        }
        rows.push(serde_json::json!({"solver": "clarabel", "horizon": horizon, "median_us": m.step_median_us,
            "p99_us": m.step_p99_us, "solve_median_us": m.solve_median_us, "iterations_median": m.iterations_median}));
        rows.push(
            serde_json::json!({"solver": "condensed", "horizon": horizon, "median_us": m.condensed_step_median_us,
            "p99_us": m.condensed_step_p99_us, "solve_median_us": m.condensed_solve_median_us,
            "iterations_median": m.condensed_iterations_median, "max_input_difference": m.max_input_difference}),
        );
    }
    if json {
        println!("{}", serde_json::Value::Array(rows));
    }
    ExitCode::SUCCESS
}
