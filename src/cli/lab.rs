//! The lab's part of the command line: the virtual lab's realism flags and `pushswarm lab`.

use clap::{Args, Subcommand};
use std::path::PathBuf;

/// How much a virtual lab is like a real one (`--virtual-lab` only): the motion
/// capture's rate and flaws, the robots' WiFi, their batteries.
#[derive(Args, Clone, Debug)]
pub struct VirtualLabArgs {
    /// Virtual lab: NatNet frames per second (Motive streams 120 by default; 240 and 360
    /// are common).
    #[arg(long, value_name = "HZ", default_value_t = 120.0)]
    pub mocap_hz: f64,
    /// Virtual lab: Gaussian jitter of every streamed position, m.
    #[arg(long, value_name = "M", default_value_t = 0.0002)]
    pub mocap_noise_m: f64,
    /// Virtual lab: Gaussian jitter of every streamed heading, rad.
    #[arg(long, value_name = "RAD", default_value_t = 0.001)]
    pub mocap_noise_rad: f64,
    /// Virtual lab: probability that a NatNet frame is dropped.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub mocap_drop: f64,
    /// Virtual lab: each robot packet's WiFi latency, ms.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub wifi_latency_ms: f64,
    /// Virtual lab: the latency's jitter (standard deviation), ms.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub wifi_jitter_ms: f64,
    /// Virtual lab: probability that a robot packet is lost on the air (TCP resends it
    /// after 200 ms; the packets behind it wait).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub wifi_loss: f64,
    /// Virtual lab: robot ROBOT's battery reads VOLTS (default 4.1 V); repeat per robot.
    #[arg(long, value_name = "ROBOT=VOLTS", value_parser = parse_battery)]
    pub battery: Vec<(u32, f64)>,
    /// Virtual lab: its NatNet command port [default: 1510, as Motive; `run`: a free
    /// port]; with the simulator's --lab, in place of the lab file's port.
    #[arg(long, value_name = "PORT")]
    pub natnet_port: Option<u16>,
}

fn parse_battery(s: &str) -> Result<(u32, f64), String> {
    let (r, v) = s.split_once('=').ok_or_else(|| format!("expected ROBOT=VOLTS, got {s:?}"))?;
    let r = r.trim().parse::<u32>().map_err(|e| format!("robot {r:?}: {e}"))?;
    let v = v.trim().parse::<f64>().map_err(|e| format!("volts {v:?}: {e}"))?;
    Ok((r, v))
}

impl VirtualLabArgs {
    pub fn realism(&self) -> simulator::virtual_lab::Realism {
        simulator::virtual_lab::Realism {
            mocap_hz: self.mocap_hz,
            mocap_noise_m: self.mocap_noise_m,
            mocap_noise_rad: self.mocap_noise_rad,
            mocap_drop: self.mocap_drop,
            wifi_latency_ms: self.wifi_latency_ms,
            wifi_jitter_ms: self.wifi_jitter_ms,
            wifi_loss: self.wifi_loss,
            battery_v: self.battery.clone(),
        }
    }
}

#[derive(Subcommand)]
pub enum LabCmd {
    /// Lists the rigid bodies the motion capture streams (id, name, pose, tracked)
    /// against the lab file (missing, unexpected), reads each robot's sensors and
    /// battery over its own link and, with --jog, moves each robot ~2.5 cm forward and
    /// back, one at a time, checking that its mapped body is the one that moved. A table;
    /// exit 0 only when every robot and object is ready (1 otherwise).
    #[command(after_help = "Examples:
  pushswarm lab check --lab lab.toml
  pushswarm lab check --lab lab.toml --jog")]
    Check {
        /// The lab file.
        #[arg(long, value_name = "FILE")]
        lab: PathBuf,
        /// Move each robot a few centimetres forward and back (slowly, one at a time).
        #[arg(long)]
        jog: bool,
    },
}
