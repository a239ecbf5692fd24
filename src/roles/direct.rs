//! A robot reached directly over its own link, with no bridge in between: what the
//! guardian, `pushswarm stop` and `pushswarm lab check` use. Blocking (std sockets and
//! `serialport`), so that it works in a process that runs nothing else: the guardian
//! must not depend on a runtime that may be what failed.
//!
//! An e-puck2 serves one WiFi client at a time: while another process holds its link,
//! a connection is accepted by the kernel but not answered, so every exchange here
//! waits for the robot's reply, within a patience.

use bridge::epuck2::{self, Command, Request, Sensors};
use bridge::lab::{Lab, Link, Model, RobotLink};
use bridge::sercom;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// One robot's link, open.
pub enum DirectLink {
    Wifi(std::net::TcpStream),
    Serial { port: Box<dyn serialport::SerialPort>, model: Model },
}

impl DirectLink {
    /// Opens robot `link`'s link, retrying until `patience` runs out (a robot whose
    /// previous client has just died frees its link a moment later).
    pub fn open(link: &RobotLink, patience: Duration) -> Result<Self, String> {
        let t0 = Instant::now();
        loop {
            let attempt = match &link.link {
                Link::Wifi(addr) => {
                    std::net::TcpStream::connect_timeout(addr, patience.min(Duration::from_millis(500)))
                        .map_err(|e| format!("{addr}: {e}"))
                        .map(|s| {
                            let _ = s.set_nodelay(true);
                            DirectLink::Wifi(s)
                        })
                }
                Link::Serial { device, baud } => serialport::new(device, *baud)
                    .timeout(Duration::from_millis(300))
                    .open()
                    .map_err(|e| format!("{device}: {e}"))
                    .map(|port| DirectLink::Serial { port, model: link.model }),
            };
            match attempt {
                Ok(l) => return Ok(l),
                Err(e) if t0.elapsed() >= patience => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// Sets the wheel speeds (steps/s) and reads the robot's sensors, waiting at most
    /// `patience` for its answer. A serial e-puck (1) answers its step counters only.
    pub fn exchange(&mut self, left: i16, right: i16, patience: Duration) -> Result<Reading, String> {
        match self {
            DirectLink::Wifi(s) => {
                let c = Command {
                    request: Request { image: false, sensors: true },
                    left_steps_s: left,
                    right_steps_s: right,
                    ..Command::default()
                };
                s.set_write_timeout(Some(patience)).map_err(|e| e.to_string())?;
                s.write_all(&c.encode()).map_err(|e| format!("sending: {e}"))?;
                let t0 = Instant::now();
                let mut id = [0u8; 1];
                loop {
                    let left_t = patience.saturating_sub(t0.elapsed()).max(Duration::from_millis(1));
                    s.set_read_timeout(Some(left_t)).map_err(|e| e.to_string())?;
                    s.read_exact(&mut id).map_err(|e| no_answer(&e))?;
                    match id[0] {
                        epuck2::SENSORS_ID => {
                            let mut b = [0u8; epuck2::SENSORS_LEN];
                            s.read_exact(&mut b).map_err(|e| no_answer(&e))?;
                            let sensors = Sensors::decode(&b).map_err(|e| e.to_string())?;
                            return Ok(Reading::of(&sensors));
                        }
                        epuck2::IMAGE_ID => {
                            let mut b = vec![0u8; epuck2::IMAGE_LEN];
                            s.read_exact(&mut b).map_err(|e| no_answer(&e))?;
                        }
                        epuck2::ACK_ID => {}
                        other => return Err(format!("a reply id {other:#04x} that is not the e-puck2's")),
                    }
                }
            }
            DirectLink::Serial { port, model } => {
                let _ = port.set_timeout(patience);
                port.write_all(&sercom::exchange(*model, left, right)).map_err(|e| format!("sending: {e}"))?;
                let mut reply = vec![0u8; sercom::reply_len(*model)];
                port.read_exact(&mut reply).map_err(|e| no_answer(&e))?;
                let steps = sercom::encoders(*model, &reply).ok_or("a reply that is not sercom's")?;
                let battery_v = match model {
                    Model::Epuck2 => {
                        let mut full = [0u8; epuck2::SENSORS_LEN];
                        full[..reply.len()].copy_from_slice(&reply);
                        Sensors::decode(&full).ok().map(|s| s.battery_v())
                    }
                    Model::Epuck => None,
                };
                Ok(Reading { steps, battery_v, proximity: None })
            }
        }
    }

    /// Zero speeds, acknowledged.
    pub fn stop(&mut self, patience: Duration) -> Result<Reading, String> {
        self.exchange(0, 0, patience)
    }
}

fn no_answer(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
            "no answer (is another client, a bridge, still connected to it?)".into()
        }
        _ => format!("the link failed: {e}"),
    }
}

/// What a robot answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Motor step counters, left and right.
    pub steps: [i16; 2],
    /// Battery, V (e-puck2 only).
    pub battery_v: Option<f64>,
    /// The eight IR proximity readings (e-puck2 over WiFi).
    pub proximity: Option<[u16; 8]>,
}

impl Reading {
    fn of(s: &Sensors) -> Self {
        Self { steps: [s.left_steps, s.right_steps], battery_v: Some(s.battery_v()), proximity: Some(s.proximity) }
    }
}

/// A robot's answer to a direct exchange and how long it took, or why it gave none.
pub type Answer = Result<(Reading, Duration), String>;

/// Zero speeds to every robot of `lab`, each over its own link, all at once, in the lab
/// file's order; each robot's answer and how long it took, or why it did not answer.
pub fn stop_all(lab: &Lab, patience: Duration) -> Vec<(u32, Answer)> {
    let handles: Vec<_> = lab
        .robots
        .iter()
        .cloned()
        .map(|r| {
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let res = DirectLink::open(&r, patience).and_then(|mut l| {
                    let left = patience.saturating_sub(t0.elapsed()).max(Duration::from_millis(50));
                    l.stop(left)
                });
                (r.id, res.map(|reading| (reading, t0.elapsed())))
            })
        })
        .collect();
    handles.into_iter().map(|h| h.join().unwrap_or((u32::MAX, Err("the stop thread panicked".into())))).collect()
}
