//! Feetech's serial bus protocol (SCS/STS series; the STS3215 of the SO-100/SO-101) as the
//! vendor's SDK (`scservo_sdk`) speaks it: instruction packets `FF FF id len instr params..
//! checksum` with `len` = params + 2 and checksum = !(id + len + instr + params), status packets
//! `FF FF id len error params.. checksum`; words little-endian (the STS series). Broadcast
//! (id 254) instructions (sync write) get no answer; a sync read is answered by each servo in
//! the order asked. Only bytes here: the bus ([`super::bus`]) sends them, the simulated
//! servos ([`super::servo`]) answer them, and tests compare them with the SDK's.

/// The id every servo takes (no answer).
pub const BROADCAST_ID: u8 = 0xFE;
/// The highest servo id.
pub const MAX_ID: u8 = 0xFC;
/// The longest packet the SDK sends or takes.
pub const MAX_PACKET: usize = 250;

/// Instruction codes.
pub mod instruction {
    /// Answer with an empty status.
    pub const PING: u8 = 0x01;
    /// Read `len` bytes from `addr`.
    pub const READ: u8 = 0x02;
    /// Write bytes at `addr`.
    pub const WRITE: u8 = 0x03;
    /// Several servos write at `addr`, no answer.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Several servos answer `len` bytes from `addr`, in turn.
    pub const SYNC_READ: u8 = 0x82;
}

/// Bits of a status packet's error byte.
pub mod error_bits {
    /// Input voltage out of range.
    pub const VOLTAGE: u8 = 1;
    /// The magnetic angle sensor failed.
    pub const ANGLE: u8 = 2;
    /// Too hot.
    pub const OVERHEAT: u8 = 4;
    /// Current too high.
    pub const OVERCURRENT: u8 = 8;
    /// Load too high.
    pub const OVERLOAD: u8 = 32;
}

/// The names of the bits set in a status error byte.
pub fn error_names(error: u8) -> Vec<&'static str> {
    [
        (error_bits::VOLTAGE, "voltage"),
        (error_bits::ANGLE, "angle sensor"),
        (error_bits::OVERHEAT, "overheat"),
        (error_bits::OVERCURRENT, "overcurrent"),
        (error_bits::OVERLOAD, "overload"),
    ]
    .into_iter()
    .filter(|(bit, _)| error & bit != 0)
    .map(|(_, name)| name)
    .collect()
}

/// The STS3215's control table: (address, bytes) of the registers the driver and the
/// simulated servo use, as LeRobot's `STS_SMS_SERIES_CONTROL_TABLE` names them.
pub mod reg {
    /// (address, length in bytes).
    pub type Reg = (u8, u8);
    /// Firmware's major version.
    pub const FIRMWARE_MAJOR: Reg = (0, 1);
    /// Firmware's minor version.
    pub const FIRMWARE_MINOR: Reg = (1, 1);
    /// Model number (777: STS3215).
    pub const MODEL_NUMBER: Reg = (3, 2);
    /// The servo's id.
    pub const ID: Reg = (5, 1);
    /// Baud rate index (0: 1 Mbaud).
    pub const BAUD_RATE: Reg = (6, 1);
    /// Delay before a status packet, 2 us units.
    pub const RETURN_DELAY: Reg = (7, 1);
    /// Lowest goal accepted, ticks.
    pub const MIN_POSITION_LIMIT: Reg = (9, 2);
    /// Highest goal accepted, ticks.
    pub const MAX_POSITION_LIMIT: Reg = (11, 2);
    /// Torque limit at power-on, 0.1 %.
    pub const MAX_TORQUE_LIMIT: Reg = (16, 2);
    /// Current at which the servo protects itself, 6.5 mA units.
    pub const PROTECTION_CURRENT: Reg = (28, 2);
    /// Torque (%) the servo drops to once overloaded.
    pub const OVERLOAD_TORQUE: Reg = (36, 1);
    /// Position loop P gain.
    pub const P_COEFFICIENT: Reg = (21, 1);
    /// Position loop D gain.
    pub const D_COEFFICIENT: Reg = (22, 1);
    /// Position loop I gain.
    pub const I_COEFFICIENT: Reg = (23, 1);
    /// Subtracted from the encoder to give the position (sign bit 11).
    pub const HOMING_OFFSET: Reg = (31, 2);
    /// 0: position servo.
    pub const OPERATING_MODE: Reg = (33, 1);
    /// 1: the motor holds its goal.
    pub const TORQUE_ENABLE: Reg = (40, 1);
    /// Acceleration, 100 steps/s^2 units (0: as fast as it can).
    pub const ACCELERATION: Reg = (41, 1);
    /// Where the servo goes, ticks.
    pub const GOAL_POSITION: Reg = (42, 2);
    /// 0: the EEPROM (limits, offset) may be written; 1: locked.
    pub const LOCK: Reg = (55, 1);
    /// Where the servo is, ticks.
    pub const PRESENT_POSITION: Reg = (56, 2);
    /// Speed, ticks/s (sign bit 15).
    pub const PRESENT_VELOCITY: Reg = (58, 2);
    /// Load, 0.1 % of the stall torque (sign bit 10).
    pub const PRESENT_LOAD: Reg = (60, 2);
    /// Supply voltage, 0.1 V.
    pub const PRESENT_VOLTAGE: Reg = (62, 1);
    /// Temperature, degrees Celsius.
    pub const PRESENT_TEMPERATURE: Reg = (63, 1);
    /// 1 while moving.
    pub const MOVING: Reg = (66, 1);
    /// The control table's size as the simulated servo holds it.
    pub const TABLE_LEN: usize = 72;
}

/// The STS3215's model number.
pub const STS3215_MODEL: u16 = 777;
/// Encoder ticks per turn.
pub const TICKS_PER_TURN: u16 = 4096;

/// Feetech's sign-magnitude encoding: bit `sign_bit` is the sign.
pub fn encode_sign_magnitude(value: i32, sign_bit: u8) -> u16 {
    let magnitude = value.unsigned_abs().min((1 << sign_bit) - 1) as u16;
    if value < 0 {
        magnitude | (1 << sign_bit)
    } else {
        magnitude
    }
}

/// The inverse of [`encode_sign_magnitude`].
pub fn decode_sign_magnitude(raw: u16, sign_bit: u8) -> i32 {
    let magnitude = i32::from(raw & ((1 << sign_bit) - 1));
    if raw & (1 << sign_bit) != 0 {
        -magnitude
    } else {
        magnitude
    }
}

fn checksum(body: &[u8]) -> u8 {
    !body.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// An instruction packet for `id` with `params`.
pub fn packet(id: u8, instr: u8, params: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(params.len() + 6);
    p.extend_from_slice(&[0xFF, 0xFF, id, (params.len() + 2) as u8, instr]);
    p.extend_from_slice(params);
    p.push(checksum(&p[2..]));
    p
}

/// `ping(id)`.
pub fn ping(id: u8) -> Vec<u8> {
    packet(id, instruction::PING, &[])
}

/// `read(id, addr, len)`.
pub fn read(id: u8, addr: u8, len: u8) -> Vec<u8> {
    packet(id, instruction::READ, &[addr, len])
}

/// `write(id, addr, data)`.
pub fn write(id: u8, addr: u8, data: &[u8]) -> Vec<u8> {
    let mut params = vec![addr];
    params.extend_from_slice(data);
    packet(id, instruction::WRITE, &params)
}

/// A sync read of `len` bytes at `addr` from `ids`, answered in that order.
pub fn sync_read(addr: u8, len: u8, ids: &[u8]) -> Vec<u8> {
    let mut params = vec![addr, len];
    params.extend_from_slice(ids);
    packet(BROADCAST_ID, instruction::SYNC_READ, &params)
}

/// A sync write at `addr` of each servo's `data` (all of one length).
pub fn sync_write(addr: u8, data: &[(u8, &[u8])]) -> Vec<u8> {
    let len = data.first().map_or(0, |(_, d)| d.len());
    let mut params = vec![addr, len as u8];
    for (id, d) in data {
        params.push(*id);
        params.extend_from_slice(d);
    }
    packet(BROADCAST_ID, instruction::SYNC_WRITE, &params)
}

/// A word as the STS series sends it (little-endian).
pub fn word(v: u16) -> [u8; 2] {
    v.to_le_bytes()
}

/// A packet read off the bus: an instruction (the simulated servo's side) or a status (the
/// driver's side); `code` is the instruction or the error byte.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// The servo's id.
    pub id: u8,
    /// Instruction (to a servo) or error byte (from one).
    pub code: u8,
    /// The parameters.
    pub params: Vec<u8>,
}

/// A status packet for `id`.
pub fn status(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    packet(id, error, params)
}

/// Why bytes were not a packet.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// The checksum did not match (noise on the bus, or two servos answering at once).
    #[error("packet from id {id}: bad checksum (noise on the bus, or two servos with one id)")]
    Checksum {
        /// The id the packet claimed.
        id: u8,
    },
}

/// Bytes from the bus, cut into packets the way the SDK's `rxPacket` does: skip to a
/// `FF FF` header, drop a header whose id, length or error byte is impossible, wait for the
/// whole packet, check its sum.
#[derive(Debug, Default)]
pub struct PacketBuffer {
    buf: Vec<u8>,
}

impl PacketBuffer {
    /// Adds bytes read.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes held that are not yet a whole packet.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Drops what is held.
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    /// The next whole packet, `Ok(None)` until one has arrived; a packet with a bad sum is
    /// dropped and reported.
    pub fn next_packet(&mut self) -> Result<Option<Packet>, PacketError> {
        loop {
            let Some(start) = self.buf.windows(2).position(|w| w == [0xFF, 0xFF]) else {
                // keep a lone trailing FF: it may begin a header
                let keep = usize::from(self.buf.last() == Some(&0xFF));
                self.buf.drain(..self.buf.len() - keep);
                return Ok(None);
            };
            self.buf.drain(..start);
            if self.buf.len() < 4 {
                return Ok(None);
            }
            let (id, len) = (self.buf[2], usize::from(self.buf[3]));
            if id > 0xFE || !(2..=MAX_PACKET - 4).contains(&len) {
                self.buf.drain(..1);
                continue;
            }
            let total = len + 4;
            if self.buf.len() < total {
                return Ok(None);
            }
            let p: Vec<u8> = self.buf.drain(..total).collect();
            if checksum(&p[2..total - 1]) != p[total - 1] {
                return Err(PacketError::Checksum { id });
            }
            return Ok(Some(Packet {
                id,
                code: p[4],
                params: p[5..total - 1].to_vec(),
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_packet_is_cut_from_noise_and_a_bad_sum_is_refused() {
        let mut b = PacketBuffer::default();
        let good = status(3, 0, &[0x00, 0x08]);
        b.push(&[0x12, 0xFF]);
        b.push(&good[..4]);
        assert_eq!(b.next_packet(), Ok(None));
        b.push(&good[4..]);
        assert_eq!(
            b.next_packet(),
            Ok(Some(Packet {
                id: 3,
                code: 0,
                params: vec![0x00, 0x08]
            }))
        );
        let mut bad = status(4, 0, &[1, 2]);
        *bad.last_mut().unwrap() ^= 0x55;
        b.push(&bad);
        assert_eq!(b.next_packet(), Err(PacketError::Checksum { id: 4 }));
        assert_eq!(b.pending(), 0);
    }

    #[test]
    fn sign_magnitude_round_trips_and_saturates() {
        for v in [-2047, -1, 0, 1, 1500, 2047] {
            assert_eq!(decode_sign_magnitude(encode_sign_magnitude(v, 11), 11), v);
        }
        assert_eq!(encode_sign_magnitude(-1470, 11), 1470 | 0x800);
        assert_eq!(encode_sign_magnitude(5000, 11), 2047);
    }
}
