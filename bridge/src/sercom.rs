//! Advanced sercom, binary mode: how a PC drives an e-puck (Bluetooth SPP, RFCOMM
//! channel 1) or an e-puck2 (RFCOMM channel 2, or USB serial) through a serial device
//! (firmware `Asercom.c` / `Asercom2.c`, binary branch; byte sequences as GCtronic's ROS
//! drivers send them). A command byte is the negated ASCII letter, its arguments follow
//! as little-endian 16-bit values, a chain of commands ends with a 0 byte, and the robot
//! then answers with the concatenation of the chain's replies, without a header.
//!
//! One exchange per control tick:
//! - e-puck: `BC l l r r` (set speed) `AF` (get encoders) `00` → 4 bytes, the encoders;
//! - e-puck2 (22 bytes, as `epuck_driver_cpp@e-puck2` sends): `F7 <19 actuator bytes>` (set all actuators: the WiFi command's bytes
//!   2..20) `F8` (get all sensors) `00` → 103 bytes, the WiFi sensor layout without the
//!   button.
//!
//! [`Robot`] is the robot's side (a byte-stream parser), for a virtual robot in tests:
//! clients differ in how they split chains across writes, so it takes a stream.
//! Hand-written: no crate speaks sercom.

use crate::epuck2::{self, Command, Sensors};
use crate::lab::Model;

/// −'D': set the wheel speeds, int16 left, right (steps/s).
pub const SET_SPEED: u8 = 0xBC;
/// −'Q': get the step counters → int16 left, right.
pub const GET_ENCODERS: u8 = 0xAF;
/// −0x09 (e-puck2): set every actuator, 19 bytes.
pub const SET_ACTUATORS: u8 = 0xF7;
/// −0x08 (e-puck2): get every sensor → 103 bytes.
pub const GET_SENSORS: u8 = 0xF8;
/// Bytes of the e-puck2's sensor reply.
pub const SENSORS_REPLY_LEN: usize = epuck2::SENSORS_LEN - 1;

/// The request for one tick: set the speeds (clamped to the model's limit) and read the
/// step counters (e-puck) or every sensor (e-puck2).
pub fn exchange(model: Model, left_steps_s: i16, right_steps_s: i16) -> Vec<u8> {
    let lim = model.max_steps_per_s();
    let (l, r) = (left_steps_s.clamp(-lim, lim), right_steps_s.clamp(-lim, lim));
    match model {
        Model::Epuck => {
            let mut b = vec![SET_SPEED];
            b.extend_from_slice(&l.to_le_bytes());
            b.extend_from_slice(&r.to_le_bytes());
            b.extend_from_slice(&[GET_ENCODERS, 0]);
            b
        }
        Model::Epuck2 => {
            let c = Command { left_steps_s: l, right_steps_s: r, ..Command::default() }.encode();
            let mut b = vec![SET_ACTUATORS];
            b.extend_from_slice(&c[2..]);
            b.extend_from_slice(&[GET_SENSORS, 0]);
            b
        }
    }
}

/// Bytes the robot answers [`exchange`] with.
pub fn reply_len(model: Model) -> usize {
    match model {
        Model::Epuck => 4,
        Model::Epuck2 => SENSORS_REPLY_LEN,
    }
}

/// The step counters in a reply to [`exchange`].
pub fn encoders(model: Model, reply: &[u8]) -> Option<[i16; 2]> {
    match model {
        Model::Epuck if reply.len() == 4 => {
            Some([i16::from_le_bytes([reply[0], reply[1]]), i16::from_le_bytes([reply[2], reply[3]])])
        }
        Model::Epuck2 if reply.len() == SENSORS_REPLY_LEN => {
            let mut full = [0u8; epuck2::SENSORS_LEN];
            full[..SENSORS_REPLY_LEN].copy_from_slice(reply);
            Sensors::decode(&full).ok().map(|s| [s.left_steps, s.right_steps])
        }
        _ => None,
    }
}

/// The robot's side of binary sercom: feed it the bytes as they come; it sets speeds
/// and answers each chain at its 0 byte. Knows the commands [`exchange`] sends plus
/// −'E' (get speed); any other byte ends the chain as the firmware's default case does
/// (ignored, no reply).
#[derive(Debug, Clone, Default)]
pub struct Robot {
    pending: Vec<u8>,
    reply: Vec<u8>,
    pub speeds: [i16; 2],
    pub encoders: [i16; 2],
    /// Commands it did not know.
    pub unknown: u64,
}

impl Robot {
    /// Takes bytes; returns what the robot sends back (possibly nothing yet).
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<u8> {
        self.pending.extend_from_slice(bytes);
        let mut out = Vec::new();
        while let Some(&c) = self.pending.first() {
            let args = match c {
                SET_SPEED => 4,
                SET_ACTUATORS => 19,
                _ => 0,
            };
            if self.pending.len() < 1 + args {
                break;
            }
            let a: Vec<u8> = self.pending.drain(..1 + args).skip(1).collect();
            let i16_at = |o: usize| i16::from_le_bytes([a[o], a[o + 1]]);
            match c {
                0 => out.append(&mut self.reply),
                SET_SPEED => self.speeds = [i16_at(0), i16_at(2)],
                SET_ACTUATORS => self.speeds = [i16_at(1), i16_at(3)],
                GET_ENCODERS => self.reply.extend(self.encoders.iter().flat_map(|v| v.to_le_bytes())),
                0xBB => self.reply.extend(self.speeds.iter().flat_map(|v| v.to_le_bytes())),
                GET_SENSORS => {
                    let s =
                        Sensors { left_steps: self.encoders[0], right_steps: self.encoders[1], ..Sensors::default() };
                    self.reply.extend_from_slice(&s.encode()[..SENSORS_REPLY_LEN]);
                }
                _ => self.unknown += 1,
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_e_puck_exchange_is_the_ros_drivers_bytes() {
        // epuck_driver_cpp@master sends `BC lo(L) hi(L) lo(R) hi(R)`; then `AF 00` reads 4 bytes.
        assert_eq!(exchange(Model::Epuck, 212, -212), [0xBC, 0xD4, 0x00, 0x2C, 0xFF, 0xAF, 0x00]);
        // Clamped to the e-puck's 1000 steps/s, the e-puck2's 1100.
        assert_eq!(&exchange(Model::Epuck, 2000, -2000)[1..5], &[0xE8, 0x03, 0x18, 0xFC]);
        let e2 = exchange(Model::Epuck2, 2000, 5);
        assert_eq!((e2.len(), e2[0], e2[20], e2[21]), (22, 0xF7, 0xF8, 0x00));
        assert_eq!(i16::from_le_bytes([e2[2], e2[3]]), 1100);
        assert_eq!(i16::from_le_bytes([e2[4], e2[5]]), 5);
    }

    #[test]
    fn a_robot_answers_each_chain_whatever_the_writes() {
        for model in [Model::Epuck, Model::Epuck2] {
            let mut r = Robot { encoders: [-7, 30_000], ..Robot::default() };
            let b = exchange(model, 300, -400);
            // Split at every byte: nothing comes back before the 0.
            let mut got = Vec::new();
            for (i, x) in b.iter().enumerate() {
                let out = r.feed(&[*x]);
                assert!(i == b.len() - 1 || out.is_empty());
                got.extend(out);
            }
            assert_eq!(r.speeds, [300, -400], "{model:?}");
            assert_eq!(got.len(), reply_len(model));
            assert_eq!(encoders(model, &got), Some([-7, 30_000]));
            // Two chains in one write: two replies in order.
            let twice = [b.clone(), b].concat();
            assert_eq!(r.feed(&twice).len(), 2 * reply_len(model));
        }
        assert_eq!(encoders(Model::Epuck, &[1, 2, 3]), None);
    }
}
