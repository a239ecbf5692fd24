use agent::solo::Solo;

#[test]
#[ignore]
fn print_plan() {
    let path = std::env::var("SCENARIO").unwrap_or("../scenarios/thesis/ch2-s1.toml".into());
    let sc = protocol::scenario::load(std::path::Path::new(&path)).unwrap();
    let mut s = Solo::new(0, 0, &sc, (0.05, 0.15)).unwrap();
    let t0 = std::time::Instant::now();
    let plan = s.debug_plan(
        sc.objects[0].pose,
        match sc.task {
            protocol::scenario::TaskSpec::Push { target, .. } => target,
            _ => panic!(),
        },
    );
    eprintln!("planned in {:.2} s: {} segments", t0.elapsed().as_secs_f64(), plan.len());
    for seg in plan {
        eprintln!(
            "side {} start {:.3?} end {:.3?} n {} pre {}",
            seg.side,
            seg.start,
            seg.path.last().unwrap(),
            seg.path.len(),
            seg.preemptive
        );
    }
}
