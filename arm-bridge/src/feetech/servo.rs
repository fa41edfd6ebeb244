//! Simulated STS3215 servos on one bus: each a control table as the real servo's, answering
//! instruction packets as it does (ping, read, write, sync read, sync write). Position is
//! the encoder minus the homing offset; the EEPROM part (limits, offset, id, mode) takes
//! writes only while unlocked (Lock = 0); goals are clamped to the position limits. No I/O
//! and no physics here: [`super::server`] moves the encoders from the simulated arm and
//! reads the goals.

use super::protocol::{
    decode_sign_magnitude, instruction, reg, status, Packet, BROADCAST_ID, STS3215_MODEL, TICKS_PER_TURN,
};

/// The first address of the RAM part (the EEPROM part is below it).
const RAM_START: u8 = reg::TORQUE_ENABLE.0;
/// Registers the servo computes: written by it, not by the host.
const READ_ONLY: std::ops::Range<u8> = reg::PRESENT_POSITION.0..reg::TABLE_LEN as u8;

/// One simulated servo.
#[derive(Debug, Clone)]
pub struct Servo {
    table: [u8; reg::TABLE_LEN],
    /// The magnetic encoder's raw reading, ticks (0..4095).
    pub encoder: u16,
}

impl Servo {
    /// A servo as it leaves the factory, set to `id`: limits 0..4095, no homing offset,
    /// torque off, EEPROM locked, 12 V, 30 degrees.
    pub fn new(id: u8) -> Self {
        let mut s = Self {
            table: [0; reg::TABLE_LEN],
            encoder: 2048,
        };
        s.put(reg::FIRMWARE_MAJOR, 3);
        s.put(reg::FIRMWARE_MINOR, 10);
        s.put(reg::MODEL_NUMBER, STS3215_MODEL);
        s.put(reg::ID, u16::from(id));
        s.put(reg::MAX_POSITION_LIMIT, TICKS_PER_TURN - 1);
        s.put(reg::MAX_TORQUE_LIMIT, 1000);
        s.put(reg::P_COEFFICIENT, 32);
        s.put(reg::LOCK, 1);
        s.put(reg::PRESENT_VOLTAGE, 120);
        s.put(reg::PRESENT_TEMPERATURE, 30);
        s.refresh();
        s
    }

    /// A register's value (words little-endian).
    pub fn get(&self, (addr, len): reg::Reg) -> u16 {
        let a = usize::from(addr);
        match len {
            1 => u16::from(self.table[a]),
            _ => u16::from_le_bytes([self.table[a], self.table[a + 1]]),
        }
    }

    fn put(&mut self, (addr, len): reg::Reg, v: u16) {
        let a = usize::from(addr);
        match len {
            1 => self.table[a] = v as u8,
            _ => self.table[a..a + 2].copy_from_slice(&v.to_le_bytes()),
        }
    }

    /// The servo's id.
    pub fn id(&self) -> u8 {
        self.table[usize::from(reg::ID.0)]
    }

    /// Whether its motor holds the goal.
    pub fn torque_enabled(&self) -> bool {
        self.get(reg::TORQUE_ENABLE) != 0
    }

    /// Position: the encoder less the homing offset, within a turn.
    pub fn position(&self) -> u16 {
        let offset = decode_sign_magnitude(self.get(reg::HOMING_OFFSET), 11);
        (i32::from(self.encoder) - offset).rem_euclid(i32::from(TICKS_PER_TURN)) as u16
    }

    /// The encoder reading at which the position is `position`.
    pub fn encoder_at(&self, position: u16) -> u16 {
        let offset = decode_sign_magnitude(self.get(reg::HOMING_OFFSET), 11);
        (i32::from(position) + offset).rem_euclid(i32::from(TICKS_PER_TURN)) as u16
    }

    /// The goal, within the position limits.
    pub fn goal(&self) -> u16 {
        let (lo, hi) = (
            self.get(reg::MIN_POSITION_LIMIT),
            self.get(reg::MAX_POSITION_LIMIT),
        );
        let g = self.get(reg::GOAL_POSITION);
        if lo <= hi {
            g.clamp(lo, hi)
        } else {
            g
        }
    }

    /// Sets the encoder and what follows from it (position, moving).
    pub fn set_encoder(&mut self, encoder: u16, load_permille: i32) {
        let before = self.position();
        self.encoder = encoder % TICKS_PER_TURN;
        self.refresh();
        let moving = self.position().abs_diff(before) > 1;
        self.put(reg::MOVING, u16::from(moving));
        self.put(
            reg::PRESENT_LOAD,
            super::protocol::encode_sign_magnitude(load_permille.clamp(-1000, 1000), 10),
        );
    }

    fn refresh(&mut self) {
        let p = self.position();
        self.put(reg::PRESENT_POSITION, p);
    }

    /// Writes `data` at `addr`; returns whether that turned the torque off.
    fn write(&mut self, addr: u8, data: &[u8]) -> bool {
        let was_on = self.torque_enabled();
        let locked = self.get(reg::LOCK) != 0;
        for (i, b) in data.iter().enumerate() {
            let a = addr.saturating_add(i as u8);
            if usize::from(a) >= reg::TABLE_LEN || READ_ONLY.contains(&a) {
                continue;
            }
            if a < RAM_START && locked {
                continue;
            }
            self.table[usize::from(a)] = *b;
        }
        if !self.torque_enabled() {
            // a limp servo's goal follows it, as the real one's reads back
            let p = self.position();
            self.put(reg::GOAL_POSITION, p);
        }
        self.refresh();
        was_on && !self.torque_enabled()
    }

    fn read(&self, addr: u8, len: u8) -> Option<Vec<u8>> {
        let (a, n) = (usize::from(addr), usize::from(len));
        self.table.get(a..a + n).map(<[u8]>::to_vec)
    }
}

/// What a bus of simulated servos did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCounts {
    /// Instruction packets taken.
    pub packets: u64,
    /// Sync writes of the goal position.
    pub goal_writes: u64,
    /// Sync reads.
    pub sync_reads: u64,
    /// Packets for ids no servo has, or instructions it does not know.
    pub ignored: u64,
    /// Times a servo holding its goal had its torque turned off (the arm would drop there).
    pub torque_drops: u64,
}

/// The servos on one bus.
#[derive(Debug, Clone)]
pub struct ServoBus {
    /// The servos.
    pub servos: Vec<Servo>,
    /// What happened.
    pub counts: BusCounts,
    /// A servo that neither hears nor answers (its cable pulled): for tests of the driver.
    pub silent: Option<u8>,
}

impl ServoBus {
    /// Servos with `ids`.
    pub fn new(ids: &[u8]) -> Self {
        Self {
            servos: ids.iter().map(|&id| Servo::new(id)).collect(),
            counts: BusCounts::default(),
            silent: None,
        }
    }

    fn servo_mut(&mut self, id: u8) -> Option<&mut Servo> {
        let silent = self.silent;
        self.servos
            .iter_mut()
            .find(|s| s.id() == id && Some(id) != silent)
    }

    /// Answers one instruction packet: the bytes the servos send back (none for a broadcast
    /// or an id nobody has).
    pub fn handle(&mut self, p: &Packet) -> Vec<u8> {
        self.counts.packets += 1;
        let mut out = Vec::new();
        match (p.id, p.code, p.params.as_slice()) {
            (BROADCAST_ID, instruction::SYNC_WRITE, [addr, len, rest @ ..]) if *len > 0 => {
                if *addr == reg::GOAL_POSITION.0 {
                    self.counts.goal_writes += 1;
                }
                let mut drops = 0;
                for chunk in rest.chunks_exact(usize::from(*len) + 1) {
                    if let Some(s) = self.servo_mut(chunk[0]) {
                        drops += u64::from(s.write(*addr, &chunk[1..]));
                    }
                }
                self.counts.torque_drops += drops;
            }
            (BROADCAST_ID, instruction::SYNC_READ, [addr, len, ids @ ..]) => {
                self.counts.sync_reads += 1;
                for id in ids {
                    if let Some(data) = self
                        .servos
                        .iter()
                        .find(|s| s.id() == *id && Some(*id) != self.silent)
                        .and_then(|s| s.read(*addr, *len))
                    {
                        out.extend(status(*id, 0, &data));
                    }
                }
            }
            (id, code, params) if id != BROADCAST_ID => {
                let Some(s) = self.servo_mut(id) else {
                    self.counts.ignored += 1;
                    return out;
                };
                match (code, params) {
                    (instruction::PING, []) => out = status(id, 0, &[]),
                    (instruction::READ, [addr, len]) => {
                        if let Some(data) = s.read(*addr, *len) {
                            out = status(id, 0, &data);
                        }
                    }
                    (instruction::WRITE, [addr, data @ ..]) => {
                        let dropped = s.write(*addr, data);
                        // a new id answers under it
                        out = status(s.id(), 0, &[]);
                        self.counts.torque_drops += u64::from(dropped);
                    }
                    _ => self.counts.ignored += 1,
                }
            }
            _ => self.counts.ignored += 1,
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::protocol::{self as p, PacketBuffer};
    use super::*;

    fn ask(bus: &mut ServoBus, bytes: &[u8]) -> Vec<p::Packet> {
        let mut b = PacketBuffer::default();
        b.push(bytes);
        let request = b.next_packet().unwrap().unwrap();
        b.push(&bus.handle(&request));
        std::iter::from_fn(|| b.next_packet().unwrap()).collect()
    }

    #[test]
    fn the_servos_answer_as_the_sts3215_does() {
        let mut bus = ServoBus::new(&[1, 2]);
        assert_eq!(ask(&mut bus, &p::ping(2)).len(), 1);
        assert!(ask(&mut bus, &p::ping(9)).is_empty(), "no servo 9");
        let model = ask(&mut bus, &p::read(1, reg::MODEL_NUMBER.0, 2));
        assert_eq!(model[0].params, 777u16.to_le_bytes());
        // the offset is EEPROM: refused while locked, taken once unlocked
        let offset = p::encode_sign_magnitude(-100, 11).to_le_bytes();
        ask(&mut bus, &p::write(1, reg::HOMING_OFFSET.0, &offset));
        assert_eq!(bus.servos[0].position(), 2048);
        ask(&mut bus, &p::write(1, reg::LOCK.0, &[0]));
        ask(&mut bus, &p::write(1, reg::HOMING_OFFSET.0, &offset));
        assert_eq!(bus.servos[0].position(), 2148);
        ask(
            &mut bus,
            &p::write(1, reg::MAX_POSITION_LIMIT.0, &3000u16.to_le_bytes()),
        );
        // goals are clamped to the limits; sync read answers in the order asked
        ask(&mut bus, &p::write(1, reg::TORQUE_ENABLE.0, &[1]));
        let goals = [(1u8, 3500u16.to_le_bytes()), (2, 1000u16.to_le_bytes())];
        let goals: Vec<(u8, &[u8])> = goals.iter().map(|(i, g)| (*i, &g[..])).collect();
        assert!(ask(&mut bus, &p::sync_write(reg::GOAL_POSITION.0, &goals)).is_empty());
        assert_eq!(bus.servos[0].goal(), 3000);
        // servo 2's torque is off: its goal follows it
        assert_eq!(bus.servos[1].goal(), 2048);
        let answers = ask(&mut bus, &p::sync_read(reg::PRESENT_POSITION.0, 2, &[2, 1]));
        assert_eq!(answers.iter().map(|a| a.id).collect::<Vec<_>>(), [2, 1]);
        assert_eq!(answers[1].params, 2148u16.to_le_bytes());
    }
}
