//! The coordinator on hand-made frames.

use crate::*;
use ::swarm::consensus;
use ::swarm::potential::{self, Field};
use protocol::{ObjectState, Pose2, RobotState, Twist2};

fn scenario() -> Scenario {
    protocol::scenario::parse(
        "t.toml",
        "name = \"t\"\n[time]\nlimit_s = 1.0\n[arena]\nx = [-1.0, 1.0]\ny = [-1.0, 1.0]\n[task]\nmode = \"goto\"\n[[robots]]\npose = [0.0, 0.0]\ngoal = [0.5, 0.0]\n[[robots]]\npose = [0.0, 0.5]\ngoal = [0.0, 0.5, 1.0]\n",
    )
    .unwrap()
}

fn frame(seq: u64, poses: &[Pose2]) -> WorldFrame {
    WorldFrame {
        contacts: Vec::new(),
        density: None,
        seq,
        time_s: seq as f64 * 0.05,
        task_version: 1,
        robots: poses.iter().enumerate().map(|(i, p)| RobotState::at(i as u32, *p)).collect(),
        objects: vec![],
    }
}

#[test]
fn succeeds_when_every_robot_is_at_its_goal() {
    let mut c = Coordinator::new(scenario());
    assert_eq!(c.initial_task().seq, 0);
    let s = c.step(&frame(3, &[Pose2::new(0.49, 0.0, 0.0), Pose2::new(0.0, 0.5, 0.0)]));
    assert!(s.summary.is_none(), "robot 1's heading is off");
    assert_eq!(s.ack.seq, 4);
    assert_eq!(s.ack.task_version, 1);
    assert!(s.task.is_none(), "the task did not change");
    let s = c.step(&frame(4, &[Pose2::new(0.49, 0.0, 0.0), Pose2::new(0.0, 0.5, 0.95)]));
    let sum = s.summary.expect("done");
    assert!(sum.success);
    assert_eq!(sum.targets[0].reached_at_s, Some(3.0 * 0.05));
    assert_eq!(sum.targets[1].reached_at_s, Some(4.0 * 0.05));
    let done = s.task.expect("the task changed to done");
    assert_eq!((done.kind, done.version, done.seq), (TaskKind::Done, 2, 5));
    assert_eq!(s.ack.task_version, 2);
}

#[test]
fn fails_at_the_time_limit() {
    let mut c = Coordinator::new(scenario());
    let s = c.step(&frame(20, &[Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.0, 0.5, 1.0)]));
    let sum = s.summary.expect("time is up");
    assert!(!sum.success);
    assert!(sum.reason.contains("time limit"));
    assert_eq!(sum.targets[0].reached_at_s, None);
}

fn swarm() -> Scenario {
    protocol::scenario::parse(
        "s.toml",
        "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0], [1.0, 1.0]]\nsigma_x = 0.1\nsigma_y = 0.1\ndelta_path_m = 2.0\ndelta_object_size_m = 0.4\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n[[robots]]\npose = [-0.5, 0.2]\n",
    )
    .unwrap()
}

#[test]
fn swarm_targets_advance_and_the_density_leads_the_mean() {
    let mut c = Coordinator::new(swarm());
    assert!((c.r_man() - 0.25).abs() < 1e-12, "half-diagonal of 0.3 x 0.4");
    let d0 = c.initial_density().expect("a density for tick 0");
    assert_eq!(d0.mean, [-0.5, 0.1]);
    let mut f = frame(10, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0)]);
    f.objects = vec![ObjectState { id: 0, pose: Pose2::new(0.0, 0.0, 0.0), twist: Twist2::default() }];
    let s = c.step(&f);
    let d = s.ack.density.expect("density");
    assert_eq!(d.seq, 11);
    // Behind the object (γ ≈ π), inside 110 % d_att: the magnetic zone pushes +x.
    assert!(d.center[0] > d.mean[0], "{d:?}");
    assert!(s.task.is_none());
    // The object reaches target 1: a new task version with the next target.
    f.seq = 11;
    f.time_s = 0.55;
    f.objects[0].pose = Pose2::new(0.95, 0.02, 0.0);
    let s = c.step(&f);
    let t = s.task.expect("target advanced");
    assert!(matches!(t.kind, TaskKind::Swarm { active: 1, .. }));
    f.seq = 12;
    f.time_s = 0.6;
    f.objects[0].pose = Pose2::new(1.0, 0.95, 0.0);
    let s = c.step(&f);
    let sum = s.summary.expect("all targets reached");
    assert!(sum.success);
    assert_eq!(sum.targets[0].reached_at_s, Some(0.55));
    assert!((sum.metrics.delta_s.unwrap() - 0.6 / 5.0).abs() < 1e-12);
}

/// A beacon is the estimate its agent made answering the previous frame, so it is
/// judged against that frame's mean: exact beacons of a moving swarm give 0.
#[test]
fn consensus_error_compares_beacons_with_the_frame_they_answered() {
    let mut sc = swarm();
    if let protocol::scenario::TaskSpec::Swarm { mean, targets, .. } = &mut sc.task {
        *mean = MeanSource::Consensus;
        *targets = vec![[1.5, 0.0]];
    }
    sc.time.limit_s = 0.1;
    let mut c = Coordinator::new(sc);
    let at = |k: u64, beacon: Option<[f64; 2]>| {
        let x = 0.01 * k as f64;
        let mut f = frame(k, &[Pose2::new(-0.5 + x, 0.0, 0.0), Pose2::new(-0.5 + x, 0.2, 0.0)]);
        f.objects = vec![ObjectState { id: 0, pose: Pose2::new(x, 0.0, 0.0), twist: Twist2::default() }];
        for r in &mut f.robots {
            r.beacon = beacon.map(|m| protocol::Beacon { mean: m, degree: 1, covering: None });
        }
        f
    };
    c.step(&at(0, None));
    c.step(&at(1, Some([-0.5, 0.1]))); // the mean of frame 0
    let s = c.step(&at(2, Some([-0.49, 0.1]))); // the mean of frame 1
    let m = &s.summary.expect("time limit").metrics;
    // Against their own frame's mean they would be 1 cm off, the swarm's motion.
    assert!(m.consensus_error_max_m.unwrap() < 1e-12, "{m:?}");
}

/// With the covering mean the beacons are relative to the object where it was in the
/// frame they answered: exact ones give 0 although the object moves 1 cm a frame (an
/// origin one frame late would put them 7 mm off).
#[test]
fn covering_beacons_are_judged_relative_to_the_object_then() {
    let mut sc = swarm();
    if let protocol::scenario::TaskSpec::Swarm { mean, targets, params, .. } = &mut sc.task {
        *mean = MeanSource::Consensus;
        *targets = vec![[1.5, 0.0]];
        params.robot_field = true;
        params.covering_mean = true;
    }
    sc.time.limit_s = 0.1;
    let mut c = Coordinator::new(sc);
    let field = Field::thesis(c.r_man());
    let place = |k: u64| {
        let x = 0.01 * k as f64;
        ([[-0.5 + x, 0.0], [-0.5 + x, 0.2], [x + 0.2, 0.45]], [x, 0.0])
    };
    let at = |k: u64| {
        let (robots, o) = place(k);
        let poses: Vec<Pose2> = robots.iter().map(|p| Pose2::new(p[0], p[1], 0.0)).collect();
        let mut f = frame(k, &poses);
        f.objects = vec![ObjectState { id: 0, pose: Pose2::new(o[0], o[1], 0.0), twist: Twist2::default() }];
        if k > 0 {
            // The exact average of the signals of frame k − 1.
            let (robots, o) = place(k - 1);
            let v = potential::direction([1.5, 0.0], o);
            let mut avg = [0.0; 5];
            for p in robots {
                let w = potential::covering_weight(p, o, v, &field, potential::COVER_BAND_RAD);
                let r = consensus::covering_signal(p, w, o);
                for i in 0..5 {
                    avg[i] += r[i] / 3.0;
                }
            }
            for r in &mut f.robots {
                let covering = Some([avg[2], avg[3], avg[4]]);
                r.beacon = Some(protocol::Beacon { mean: [avg[0], avg[1]], degree: 2, covering });
            }
        }
        f
    };
    c.step(&at(0));
    c.step(&at(1));
    let s = c.step(&at(2));
    let m = &s.summary.expect("time limit").metrics;
    assert!(m.consensus_error_max_m.unwrap() < 1e-12, "{m:?}");
}

/// `task.stall_s`: an object that creeps (under 1 cm) for that long ends the run as
/// stalled; one that keeps moving does not, and without the setting nothing stalls.
#[test]
fn an_object_that_does_not_move_stalls_the_run() {
    let run = |stall_s: Option<f64>, step_m: f64| {
        let mut sc = swarm();
        if let protocol::scenario::TaskSpec::Swarm { stall_s: s, .. } = &mut sc.task {
            *s = stall_s;
        }
        sc.time.limit_s = 100.0;
        let mut c = Coordinator::new(sc);
        for k in 0..=40 {
            let mut f = frame(k, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0)]);
            let x = step_m * k as f64;
            f.objects = vec![ObjectState { id: 0, pose: Pose2::new(x, 0.0, 0.0), twist: Twist2::default() }];
            if let Some(sum) = c.step(&f).summary {
                return Some((sum.sim_time_s, sum.reason));
            }
        }
        None
    };
    // 0.2 mm a tick: 8 mm in 40 ticks (2 s), under 1 cm.
    let (t, reason) = run(Some(1.5), 0.0002).expect("stalled");
    assert!(
        (t - 1.5).abs() < 1e-9 && reason.starts_with("stalled") && reason.contains("target 1 of 2"),
        "{t} {reason}"
    );
    assert_eq!(run(Some(1.5), 0.001), None, "4 cm in 2 s is moving");
    assert_eq!(run(None, 0.0), None);
    let err = protocol::scenario::parse(
        "s.toml",
        "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0]]\nsigma_x = 0.1\nsigma_y = 0.1\nstall_s = 0.0\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n",
    )
    .unwrap_err();
    assert!(err.to_string().contains("task.stall_s"), "{err}");
}

#[test]
fn the_covering_mean_leaves_out_the_robots_going_round() {
    let three = |covering: bool| {
        let mut sc = swarm();
        if let protocol::scenario::TaskSpec::Swarm { params, .. } = &mut sc.task {
            params.robot_field = true;
            params.covering_mean = covering;
        }
        let mut c = Coordinator::new(sc);
        // Two robots behind the object (target at +x), one in front of it.
        let mut f = frame(10, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0), Pose2::new(0.4, 0.05, 0.0)]);
        f.objects = vec![ObjectState { id: 0, pose: Pose2::new(0.0, 0.0, 0.0), twist: Twist2::default() }];
        c.step(&f).ack.density.expect("density").mean
    };
    // (Σ_cov p + x̄) / (n_cov + 1): the two behind, and all three's mean once.
    let cov = three(true);
    assert!((cov[0] - (-1.2) / 3.0).abs() < 1e-12 && (cov[1] - (0.2 + 0.25 / 3.0) / 3.0).abs() < 1e-12, "{cov:?}");
    let all = three(false);
    assert!((all[0] - (-0.2)).abs() < 1e-12 && (all[1] - 0.25 / 3.0).abs() < 1e-12, "{all:?}");
    // Only meaningful with the per-robot field.
    let err = protocol::scenario::parse(
        "s.toml",
        "name = \"s\"\n[arena]\nx = [-2.0, 2.0]\ny = [-2.0, 2.0]\n[task]\nmode = \"swarm\"\ntargets = [[1.0, 0.0]]\nsigma_x = 0.1\nsigma_y = 0.1\ncovering_mean = true\n[[objects]]\nshape = { kind = \"rectangle\", width = 0.3, height = 0.4 }\npose = [0.0, 0.0, 0.0]\nmass = 0.5\nfloor_friction = 0.3\n[[robots]]\npose = [-0.5, 0.0]\n",
    )
    .unwrap_err();
    assert!(err.to_string().contains("task.covering_mean"), "{err}");
}

/// A lost agent's robot is out of the swarm: the density's mean is the robots' in
/// service, and the loss and the rejoin are listed in the summary, stamped with the
/// frame's time. By the crash schedule, a robot is out while its agent is down.
#[test]
fn a_lost_robot_leaves_the_swarm_mean_and_the_summary_lists_it() {
    let mut sc = swarm();
    sc.robots.push(protocol::scenario::RobotSpec { id: 2, ..sc.robots[0].clone() });
    let mut c = Coordinator::new(sc.clone());
    let at = |k: u64| {
        let mut f = frame(k, &[Pose2::new(-0.5, 0.0, 0.0), Pose2::new(-0.5, 0.2, 0.0), Pose2::new(1.5, -1.5, 0.0)]);
        f.objects = vec![ObjectState::at(0, Pose2::new(0.0, 0.0, 0.0))];
        f
    };
    c.on_agent(2, false); // before the first frame: the start-up, not a loss
    let all = c.step(&at(0)).ack.density.unwrap().mean;
    assert!((all[0] - 0.5 / 3.0).abs() < 1e-12 && (all[1] - (0.2 - 1.5) / 3.0).abs() < 1e-12, "{all:?}");
    c.on_agent(2, false);
    let two = c.step(&at(1)).ack.density.unwrap().mean;
    assert_eq!(two, [-0.5, 0.1], "robot 2 left out");
    c.on_agent(2, true);
    assert_eq!(c.step(&at(2)).ack.density.unwrap().mean, all, "back in");
    let (lost, back) = (AgentEventKind::Lost, AgentEventKind::Rejoined);
    let ev: Vec<_> = c.events.iter().map(|e| (e.robot, e.event, e.time_s)).collect();
    assert_eq!(ev, vec![(2, lost, 0.0), (2, back, 0.05)]);

    // Down by the schedule from 0.05 s to 0.1 s: out of the mean for exactly those frames.
    sc.faults.crashes = vec![protocol::scenario::Crash { robot: 2, at_s: 0.05, restart_s: Some(0.1) }];
    let mut c = Coordinator::new(sc);
    c.step(&at(0));
    c.on_agent(2, false); // the token's news, whenever it comes, is left to the schedule
    let means: Vec<[f64; 2]> = (1..4).map(|k| c.step(&at(k)).ack.density.unwrap().mean).collect();
    assert_eq!(means, vec![[-0.5, 0.1], all, all]);
    let ev: Vec<_> = c.events.iter().map(|e| (e.robot, e.event, e.time_s)).collect();
    assert_eq!(ev, vec![(2, lost, 0.05), (2, back, 0.1)]);
}
