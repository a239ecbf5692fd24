//! Lockstep: the coordinator's acknowledgement of tick k carries the density of tick k,
//! and the simulator hands it on in frame k, so that an agent has every input of a tick
//! in one message. An acknowledgement whose density is of another tick is refused, and
//! its density goes nowhere.

use protocol::keys::Keys;
use protocol::scenario::parse;
use protocol::{encode, Clock, Density, TickAck};
use simulator::Simulator;

fn simulator() -> (Simulator, Keys) {
    let src = r#"name = "relay"
[time]
tick_s = 0.05
[arena]
x = [-2.0, 2.0]
y = [-2.0, 2.0]
[task]
mode = "goto"
[[robots]]
pose = [0.0, 0.0, 0.0]
goal = [1.0, 0.0]
"#;
    let sc = parse("relay.toml", src).expect("scenario");
    let keys = Keys::new("relay").expect("keys");
    let mut sim = Simulator::new(&sc, keys.clone(), Clock::Lockstep);
    sim.on_alive("agent", "0", true);
    sim.on_alive("coordinator", "0", true);
    (sim, keys)
}

fn density(seq: u64) -> Density {
    Density {
        seq,
        time_s: seq as f64 * 0.05,
        center: [0.4, -0.2],
        sigma_x: 0.1,
        sigma_y: 0.2,
        theta: 0.3,
        mean: [0.1, 0.0],
    }
}

#[test]
fn the_frame_carries_the_density_of_its_acknowledgement() {
    let (mut sim, keys) = simulator();
    let ack = TickAck { seq: 0, time_s: 0.0, task_version: 1, density: Some(density(0)) };
    assert!(sim.on_ack(&keys.tick(), &encode(&ack)));
    sim.ready().expect("every role up, tick 0 acknowledged");
    let f = sim.frame(0.0);
    assert_eq!((f.seq, f.task_version, f.density), (0, 1, Some(density(0))));
}

#[test]
fn a_density_of_another_tick_is_refused_and_not_relayed() {
    let (mut sim, keys) = simulator();
    let ack = TickAck { seq: 0, time_s: 0.0, task_version: 1, density: Some(density(3)) };
    assert!(!sim.on_ack(&keys.tick(), &encode(&ack)), "refused before anything acts on it");
    let good = TickAck { seq: 0, time_s: 0.0, task_version: 1, density: None };
    assert!(sim.on_ack(&keys.tick(), &encode(&good)));
    let f = sim.frame(0.0);
    assert_eq!(f.density, None);
    let stats = sim.stats(1.0, &mut [], &mut []);
    assert_eq!(stats.rejected_messages, 1, "{:?}", stats.rejected_by_reason);
}
