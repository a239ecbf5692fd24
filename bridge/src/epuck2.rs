//! The e-puck2's WiFi protocol (GCtronic firmware `socket_e-puck2.c`; byte layouts as the
//! GCtronic ROS driver `epuck2_driver_cpp.cpp@e-puck2_wifi` and `unifr_api_epuck`'s
//! `epuck_wifi.py` encode and decode them), as pure encoders and decoders: no socket
//! here, so the bridge's robot links and the simulator's virtual robots share them.
//!
//! The robot is a TCP server on port 1000. The PC sends 21-byte command packets
//! ([`Command`], first byte `0x80`); after each one the robot answers by the request
//! byte: an empty acknowledgement (`0x03`), sensors (`0x02` + 104 bytes, [`Sensors`]),
//! or a camera image (`0x01` + 38 400 bytes) before the sensors.
//!
//! Hand-written: no crate speaks this protocol; it is two fixed little-endian layouts.

/// The robot's TCP port.
pub const PORT: u16 = 1000;
/// First byte of a command packet.
pub const COMMAND_ID: u8 = 0x80;
/// Bytes of a command packet.
pub const COMMAND_LEN: usize = 21;
/// Reply ids.
pub const IMAGE_ID: u8 = 0x01;
pub const SENSORS_ID: u8 = 0x02;
pub const ACK_ID: u8 = 0x03;
/// Bytes of a sensor packet after its id.
pub const SENSORS_LEN: usize = 104;
/// Bytes of a camera image after its id: 160 × 120 RGB565.
pub const IMAGE_LEN: usize = 160 * 120 * 2;
/// The firmware's motor speed limit (`MOTOR_SPEED_LIMIT`, e-puck2 main processor
/// `motors.h`), steps/s.
pub const MAX_STEPS_PER_S: i16 = 1100;

/// What a command asks the robot to answer with (byte 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Request {
    pub image: bool,
    pub sensors: bool,
}

/// A command packet (PC → robot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Command {
    pub request: Request,
    /// Byte 2: bit0 calibrate the IR proximity, bit1 on-board obstacle avoidance, bit2
    /// bytes 3..6 set the encoders (steps) instead of the speeds.
    pub settings: u8,
    /// Wheel speeds, steps/s (clamped to ±[`MAX_STEPS_PER_S`] when encoded).
    pub left_steps_s: i16,
    pub right_steps_s: i16,
    /// Byte 7: bit0 LED1, bit1 LED3, bit2 LED5, bit3 LED7, bit4 body LED, bit5 front LED.
    pub leds: u8,
    /// LED2, LED4, LED6, LED8 as r, g, b in 0..=100.
    pub rgb: [[u8; 3]; 4],
    /// Byte 20: bit0..4 melodies and tones, bit5 stop the sound.
    pub sound: u8,
}

/// Bit 5 of the sound byte: stop any sound (what a clean stop sends).
pub const SOUND_STOP: u8 = 0x20;

/// Why bytes are not a command packet.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("a command packet is {COMMAND_LEN} bytes, got {0}")]
    Length(usize),
    #[error("a command packet starts with 0x80, got {0:#04x}")]
    Id(u8),
    #[error("a sensor packet is {SENSORS_LEN} bytes after its id, got {0}")]
    SensorLength(usize),
}

/// A wheel speed in steps/s from rad/s: one step is 2π / `steps_per_rev` rad, rounded
/// to whole steps/s and clamped to ±`limit`.
pub fn steps_per_s(rad_s: f64, steps_per_rev: u32, limit: i16) -> i16 {
    let s = (rad_s / std::f64::consts::TAU * f64::from(steps_per_rev)).round();
    let lim = f64::from(limit.max(0));
    s.clamp(-lim, lim) as i16
}

/// The inverse of [`steps_per_s`]: rad/s of a speed in steps/s.
pub fn rad_per_s(steps_s: i16, steps_per_rev: u32) -> f64 {
    f64::from(steps_s) * std::f64::consts::TAU / f64::from(steps_per_rev)
}

impl Command {
    /// Wheel speeds from rad/s ([`steps_per_s`]), clamped to the firmware's limit.
    pub fn wheels(left_rad_s: f64, right_rad_s: f64, steps_per_rev: u32) -> Self {
        let steps = |w: f64| steps_per_s(w, steps_per_rev, MAX_STEPS_PER_S);
        Self {
            request: Request { image: false, sensors: true },
            left_steps_s: steps(left_rad_s),
            right_steps_s: steps(right_rad_s),
            ..Self::default()
        }
    }

    /// Zero speeds and the sound stopped, no answer asked beyond the acknowledgement:
    /// the stop the bridge's safety sends.
    pub fn stop() -> Self {
        Self { sound: SOUND_STOP, ..Self::default() }
    }

    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        b[0] = COMMAND_ID;
        b[1] = u8::from(self.request.image) | (u8::from(self.request.sensors) << 1);
        b[2] = self.settings;
        let clamp = |s: i16| s.clamp(-MAX_STEPS_PER_S, MAX_STEPS_PER_S);
        b[3..5].copy_from_slice(&clamp(self.left_steps_s).to_le_bytes());
        b[5..7].copy_from_slice(&clamp(self.right_steps_s).to_le_bytes());
        b[7] = self.leds;
        for (i, c) in self.rgb.iter().enumerate() {
            b[8 + 3 * i..11 + 3 * i].copy_from_slice(c);
        }
        b[20] = self.sound;
        b
    }

    /// Decodes a command packet (what a virtual robot receives).
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        if b.len() != COMMAND_LEN {
            return Err(PacketError::Length(b.len()));
        }
        if b[0] != COMMAND_ID {
            return Err(PacketError::Id(b[0]));
        }
        let mut rgb = [[0u8; 3]; 4];
        for (i, c) in rgb.iter_mut().enumerate() {
            c.copy_from_slice(&b[8 + 3 * i..11 + 3 * i]);
        }
        Ok(Self {
            request: Request { image: b[1] & 1 != 0, sensors: b[1] & 2 != 0 },
            settings: b[2],
            left_steps_s: i16::from_le_bytes([b[3], b[4]]),
            right_steps_s: i16::from_le_bytes([b[5], b[6]]),
            leds: b[7],
            rgb,
            sound: b[20],
        })
    }

    /// The reply ids the robot sends for this command, in order.
    pub fn replies(&self) -> &'static [u8] {
        match (self.request.image, self.request.sensors) {
            (false, false) => &[ACK_ID],
            (false, true) => &[SENSORS_ID],
            (true, false) => &[IMAGE_ID],
            (true, true) => &[IMAGE_ID, SENSORS_ID],
        }
    }
}

/// A sensor packet (robot → PC), after its id byte: the main processor's "get all
/// sensors" layout, little-endian.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sensors {
    /// Raw accelerometer x, y, z.
    pub acc: [i16; 3],
    pub acc_magnitude: f32,
    /// Degrees, 0..360 and 0..180.
    pub orientation_deg: f32,
    pub inclination_deg: f32,
    /// Raw gyroscope x, y, z.
    pub gyro: [i16; 3],
    pub magnetometer: [f32; 3],
    pub temperature_c: i8,
    /// Calibrated proximity and ambient light of the eight IR sensors.
    pub proximity: [u16; 8],
    pub ambient: [u16; 8],
    /// Time-of-flight distance, mm.
    pub tof_mm: u16,
    pub microphones: [u16; 4],
    /// Motor step counters (they wrap).
    pub left_steps: i16,
    pub right_steps: i16,
    /// Raw battery ADC (volts = raw / 819.2).
    pub battery_raw: u16,
    pub sd_ok: u8,
    /// TV remote: toggle, address, data.
    pub remote: [u8; 3],
    pub selector: u8,
    pub ground_proximity: [u16; 3],
    pub ground_ambient: [u16; 3],
    pub button: u8,
}

/// Battery ADC counts per volt: raw / 819.2 = V (the e-puck2 ROS driver's
/// raw / (4096 · (330/550) / 3.0)).
pub const BATTERY_COUNTS_PER_V: f64 = 819.2;

impl Sensors {
    /// The battery's voltage, V.
    pub fn battery_v(&self) -> f64 {
        f64::from(self.battery_raw) / BATTERY_COUNTS_PER_V
    }

    /// The raw reading of `volts`.
    pub fn battery_raw_of(volts: f64) -> u16 {
        (volts * BATTERY_COUNTS_PER_V).round().clamp(0.0, f64::from(u16::MAX)) as u16
    }

    pub fn encode(&self) -> [u8; SENSORS_LEN] {
        let mut b = [0u8; SENSORS_LEN];
        let mut w = Writer { b: &mut b, at: 0 };
        self.acc.iter().for_each(|v| w.put(&v.to_le_bytes()));
        w.put(&self.acc_magnitude.to_le_bytes());
        w.put(&self.orientation_deg.to_le_bytes());
        w.put(&self.inclination_deg.to_le_bytes());
        self.gyro.iter().for_each(|v| w.put(&v.to_le_bytes()));
        self.magnetometer.iter().for_each(|v| w.put(&v.to_le_bytes()));
        w.put(&self.temperature_c.to_le_bytes());
        self.proximity.iter().chain(&self.ambient).for_each(|v| w.put(&v.to_le_bytes()));
        w.put(&self.tof_mm.to_le_bytes());
        self.microphones.iter().for_each(|v| w.put(&v.to_le_bytes()));
        w.put(&self.left_steps.to_le_bytes());
        w.put(&self.right_steps.to_le_bytes());
        w.put(&self.battery_raw.to_le_bytes());
        w.put(&[self.sd_ok]);
        w.put(&self.remote);
        w.put(&[self.selector]);
        self.ground_proximity.iter().chain(&self.ground_ambient).for_each(|v| w.put(&v.to_le_bytes()));
        w.put(&[self.button]);
        debug_assert_eq!(w.at, SENSORS_LEN - 1, "byte 103 is unused");
        b
    }

    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        if b.len() != SENSORS_LEN {
            return Err(PacketError::SensorLength(b.len()));
        }
        let i16_at = |o: usize| i16::from_le_bytes([b[o], b[o + 1]]);
        let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        Ok(Self {
            acc: [i16_at(0), i16_at(2), i16_at(4)],
            acc_magnitude: f32_at(6),
            orientation_deg: f32_at(10),
            inclination_deg: f32_at(14),
            gyro: [i16_at(18), i16_at(20), i16_at(22)],
            magnetometer: [f32_at(24), f32_at(28), f32_at(32)],
            temperature_c: b[36] as i8,
            proximity: std::array::from_fn(|i| u16_at(37 + 2 * i)),
            ambient: std::array::from_fn(|i| u16_at(53 + 2 * i)),
            tof_mm: u16_at(69),
            microphones: std::array::from_fn(|i| u16_at(71 + 2 * i)),
            left_steps: i16_at(79),
            right_steps: i16_at(81),
            battery_raw: u16_at(83),
            sd_ok: b[85],
            remote: [b[86], b[87], b[88]],
            selector: b[89],
            ground_proximity: std::array::from_fn(|i| u16_at(90 + 2 * i)),
            ground_ambient: std::array::from_fn(|i| u16_at(96 + 2 * i)),
            button: b[102],
        })
    }
}

/// LED2's colour that stamps motion-capture frame `n` into a command (r = n mod 100,
/// g = ⌊n/100⌋ mod 100, b = 1): what `pushswarm bridge --stamp-frames` sends, so the
/// virtual lab can time a command from the frame it answers.
pub fn latency_stamp(n: i32) -> [u8; 3] {
    let n = n.rem_euclid(10_000);
    [(n % 100) as u8, (n / 100) as u8, 1]
}

/// The frame number mod 10 000 a command is stamped with, if it is.
pub fn read_latency_stamp(c: &Command) -> Option<i32> {
    let [r, g, b] = c.rgb[0];
    (b == 1 && r < 100 && g < 100).then_some(i32::from(r) + 100 * i32::from(g))
}

/// Writes consecutive fields into a packet.
struct Writer<'a> {
    b: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.b[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The packet `unifr_api_epuck` sends for L = 212, R = −212 steps/s, body LED on,
    /// LED2 = (10, 20, 30), sensors requested (captured against a stand-in server; the
    /// research notes' §1.2).
    #[test]
    fn a_command_encodes_as_the_reference_client_sends_it() {
        let c = Command {
            request: Request { image: false, sensors: true },
            left_steps_s: 212,
            right_steps_s: -212,
            leds: 0x10,
            rgb: [[10, 20, 30], [0; 3], [0; 3], [0; 3]],
            ..Command::default()
        };
        let hex = "80 02 00 d4 00 2c ff 10 0a 14 1e 00 00 00 00 00 00 00 00 00 00";
        let want: Vec<u8> = hex.split(' ').map(|h| u8::from_str_radix(h, 16).unwrap()).collect();
        assert_eq!(c.encode().to_vec(), want);
        assert_eq!(Command::decode(&want), Ok(c));
        assert_eq!(c.replies(), &[SENSORS_ID]);
    }

    #[test]
    fn wheel_speeds_are_whole_steps_clamped_to_the_firmware_limit() {
        // 1000 steps per turn: 2π rad/s is 1000 steps/s; 0.5 step rounds away from 0.
        let c = Command::wheels(std::f64::consts::TAU, -std::f64::consts::TAU * 0.2125, 1000);
        assert_eq!((c.left_steps_s, c.right_steps_s), (1000, -213));
        let fast = Command::wheels(100.0, -100.0, 1000);
        assert_eq!((fast.left_steps_s, fast.right_steps_s), (MAX_STEPS_PER_S, -MAX_STEPS_PER_S));
        // Even a hand-built packet cannot ask for more.
        let raw = Command { left_steps_s: i16::MAX, ..Command::default() }.encode();
        assert_eq!(i16::from_le_bytes([raw[3], raw[4]]), MAX_STEPS_PER_S);
        let stop = Command::stop().encode();
        assert_eq!((stop[1], &stop[3..7], stop[20]), (0, &[0u8; 4][..], SOUND_STOP));
        assert_eq!(Command::stop().replies(), &[ACK_ID]);
    }

    #[test]
    fn bad_command_bytes_are_refused() {
        assert_eq!(Command::decode(&[0x80; 20]), Err(PacketError::Length(20)));
        let mut b = Command::stop().encode();
        b[0] = 0x81;
        assert_eq!(Command::decode(&b), Err(PacketError::Id(0x81)));
        assert_eq!(Sensors::decode(&[0; 103]), Err(PacketError::SensorLength(103)));
    }

    /// Every field at its documented offset (research notes §1.3): a wrong offset or width
    /// moves a marker.
    #[test]
    fn sensor_fields_sit_at_their_offsets() {
        let s = Sensors {
            acc: [1, -2, 3],
            acc_magnitude: 9.81,
            orientation_deg: 90.0,
            inclination_deg: 45.0,
            gyro: [-4, 5, -6],
            magnetometer: [0.5, -0.25, 0.125],
            temperature_c: -7,
            proximity: std::array::from_fn(|i| 100 + i as u16),
            ambient: std::array::from_fn(|i| 200 + i as u16),
            tof_mm: 1234,
            microphones: [11, 12, 13, 14],
            left_steps: -30000,
            right_steps: 30000,
            battery_raw: 3300,
            sd_ok: 1,
            remote: [1, 2, 3],
            selector: 15,
            ground_proximity: [301, 302, 303],
            ground_ambient: [401, 402, 403],
            button: 1,
        };
        let b = s.encode();
        assert_eq!(b.len(), SENSORS_LEN);
        assert_eq!(i16::from_le_bytes([b[2], b[3]]), -2);
        assert_eq!(f32::from_le_bytes([b[10], b[11], b[12], b[13]]), 90.0);
        assert_eq!(b[36] as i8, -7);
        assert_eq!(u16::from_le_bytes([b[37], b[38]]), 100);
        assert_eq!(u16::from_le_bytes([b[53], b[54]]), 200);
        assert_eq!(u16::from_le_bytes([b[69], b[70]]), 1234);
        assert_eq!(i16::from_le_bytes([b[79], b[80]]), -30000);
        assert_eq!(i16::from_le_bytes([b[81], b[82]]), 30000);
        assert_eq!(u16::from_le_bytes([b[83], b[84]]), 3300);
        assert_eq!((b[85], b[89], b[102], b[103]), (1, 15, 1, 0));
        assert_eq!(u16::from_le_bytes([b[96], b[97]]), 401);
        assert_eq!(Sensors::decode(&b), Ok(s));
    }
}
