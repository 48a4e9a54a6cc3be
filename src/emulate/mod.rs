//! `quell emulate`: a virtual Dynamixel bus. X-series servos (IDs and models from a profile)
//! answer Protocol 2.0 on a pseudo-terminal, so the hardware path runs, and is tested, without
//! hardware. Faults can be injected; every Sync Write can be logged as a JSON line.

pub mod coupled;
pub mod fault;
pub mod packet;
pub mod pty;
pub mod servo;

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use coupled::SimCoupling;
use dynamixel2::instructions::{instruction_id, packet_id};
use fault::{Fault, FaultKind};
use packet::{Instruction, Parsed, Parser};
use servo::{ERR_CRC, ERR_INSTRUCTION, ERR_LENGTH, VirtualServo, WriteOutcome};

use crate::profile::Profile;
use crate::rig::dynamixel::control;

/// How long the loop waits for bytes before it moves the servos on, ms.
const POLL_MS: i32 = 1;

/// The servos a profile describes, at rest at their home poses.
pub fn servos_of(profile: &Profile) -> Result<Vec<VirtualServo>, String> {
    let mut servos: Vec<VirtualServo> = Vec::new();
    for j in &profile.joints {
        let id =
            j.id.ok_or_else(|| format!("joint {} has no servo id", j.name))?;
        let model = match &j.model {
            Some(name) => control::model_number(name)
                .ok_or_else(|| format!("joint {}: unknown model '{name}'", j.name))?,
            None => control::model_number("XM430-W350").unwrap_or(1020),
        };
        let counts = (j.home_deg / 360.0 * control::COUNTS_PER_REV).round() as i32;
        servos.push(VirtualServo::new(
            id,
            model,
            j.zero_raw + j.direction * counts,
        ));
    }
    Ok(servos)
}

/// The bus: servos, faults and the log.
pub struct Emulator {
    servos: Vec<VirtualServo>,
    faults: Vec<(Fault, bool)>,
    log: Option<Box<dyn Write + Send>>,
    /// With `--sim`: the simulated arm that moves the servos.
    sim: Option<SimCoupling>,
    start: Instant,
    last_step: f64,
    /// Send every received byte straight back (a bus with local echo).
    echo: bool,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("servos", &self.servos)
            .field("faults", &self.faults)
            .finish_non_exhaustive()
    }
}

impl Emulator {
    pub fn new(
        servos: Vec<VirtualServo>,
        faults: Vec<Fault>,
        log: Option<Box<dyn Write + Send>>,
    ) -> Self {
        Self {
            servos,
            faults: faults.into_iter().map(|f| (f, false)).collect(),
            log,
            sim: None,
            start: Instant::now(),
            last_step: 0.0,
            echo: false,
        }
    }

    /// Couples the servos to the simulated arm: its dynamics replace their own ramp.
    pub fn with_sim(mut self, sim: SimCoupling) -> Self {
        self.sim = Some(sim);
        self
    }

    /// Echoes every received byte back before any reply, as a bus with local echo does.
    pub fn with_echo(mut self, echo: bool) -> Self {
        self.echo = echo;
        self
    }

    /// IMU lines the coupled simulator dropped because nobody read them.
    pub fn imu_dropped(&self) -> u64 {
        self.sim.as_ref().map_or(0, SimCoupling::imu_dropped)
    }

    /// Seconds since the emulator started.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn fault_active(&self, kind: FaultKind, id: u8, now: f64) -> bool {
        self.faults
            .iter()
            .any(|(f, _)| f.kind == kind && f.id == id && now >= f.at_s)
    }

    fn log(&mut self, line: serde_json::Value) {
        if let Some(w) = &mut self.log {
            // The log is for tests and curious people; a failing disk must not stop the bus.
            let _ = writeln!(w, "{line}").and_then(|()| w.flush());
        }
    }

    /// Moves the servos on to now: faults that come due, the watchdogs, motion.
    pub fn step(&mut self) {
        let now = self.now();
        let dt = now - self.last_step;
        self.last_step = now;
        for i in 0..self.faults.len() {
            let (f, applied) = self.faults[i];
            if !applied && now >= f.at_s {
                self.faults[i].1 = true;
                if f.kind == FaultKind::HwError
                    && let Some(s) = self.servos.iter_mut().find(|s| s.id == f.id)
                {
                    s.fail_hardware();
                }
                let kind = format!("{:?}", f.kind).to_lowercase();
                self.log(serde_json::json!({"t": now, "event": "fault", "id": f.id, "kind": kind}));
            }
        }
        let mut tripped = Vec::new();
        for s in &mut self.servos {
            if s.step(now, dt) {
                tripped.push(s.id);
            }
        }
        if let Some(sim) = &mut self.sim {
            sim.step(&mut self.servos, now);
        }
        for id in tripped {
            self.log(serde_json::json!({"t": now, "event": "watchdog_trip", "id": id}));
        }
    }

    /// Handles one parsed packet; the bytes to send back.
    pub fn handle(&mut self, parsed: Parsed) -> Vec<u8> {
        let now = self.now();
        match parsed {
            Parsed::BadCrc(id) => self.reply(id, now, |_| Ok(Vec::new()), ERR_CRC),
            Parsed::Packet(p) => self.instruction(p, now),
        }
    }

    /// A status packet from servo `id` (if it exists and answers): `body` gives its
    /// parameters or an error number; `error` forces one.
    fn reply(
        &mut self,
        id: u8,
        now: f64,
        body: impl FnOnce(&mut VirtualServo) -> Result<Vec<u8>, u8>,
        error: u8,
    ) -> Vec<u8> {
        if self.fault_active(FaultKind::Silent, id, now) {
            return Vec::new();
        }
        let corrupt = self.fault_active(FaultKind::Crc, id, now);
        let Some(s) = self.servos.iter_mut().find(|s| s.id == id) else {
            return Vec::new();
        };
        let (err, params) = if error != 0 {
            (error, Vec::new())
        } else {
            match body(s) {
                Ok(p) => (0, p),
                Err(e) => (e, Vec::new()),
            }
        };
        packet::status(id, s.error_byte(err), &params, corrupt)
    }

    fn instruction(&mut self, p: Instruction, now: f64) -> Vec<u8> {
        let broadcast = p.id == packet_id::BROADCAST;
        // Every instruction on the bus feeds the watchdog of the servos it reaches, unless
        // they have gone silent (a dead servo hears nothing).
        for i in 0..self.servos.len() {
            let id = self.servos[i].id;
            if (broadcast || id == p.id) && !self.fault_active(FaultKind::Silent, id, now) {
                self.servos[i].heard(now);
            }
        }
        let u16_at = |i: usize| u16::from_le_bytes([p.params[i], p.params[i + 1]]);
        match p.instruction {
            instruction_id::PING if broadcast => {
                let ids: Vec<u8> = self.servos.iter().map(|s| s.id).collect();
                ids.into_iter()
                    .flat_map(|id| self.reply(id, now, |s| Ok(s.ping()), 0))
                    .collect()
            }
            instruction_id::PING => self.reply(p.id, now, |s| Ok(s.ping()), 0),
            instruction_id::READ if p.params.len() == 4 => {
                let (address, len) = (u16_at(0), u16_at(2));
                self.reply(p.id, now, |s| s.read(address, len), 0)
            }
            instruction_id::WRITE if p.params.len() > 2 && !broadcast => {
                let address = u16_at(0);
                let data = p.params[2..].to_vec();
                let value = data
                    .iter()
                    .rev()
                    .fold(0i64, |v, &b| (v << 8) | i64::from(b));
                self.log(serde_json::json!({
                    "t": now, "event": "write", "id": p.id, "address": address, "value": value
                }));
                self.reply(
                    p.id,
                    now,
                    |s| match s.write(address, &data) {
                        WriteOutcome::Done => Ok(Vec::new()),
                        WriteOutcome::Refused(e) => Err(e),
                    },
                    0,
                )
            }
            instruction_id::SYNC_WRITE if p.params.len() >= 4 => {
                self.sync_write(&p.params, now);
                Vec::new()
            }
            instruction_id::SYNC_READ if p.params.len() >= 4 => {
                let (address, len) = (u16_at(0), u16_at(2));
                // Each servo answers after the one before it in the list: a silent one
                // leaves the rest of the chain waiting, as on the real bus.
                let mut out = Vec::new();
                for &id in &p.params[4..] {
                    let status = self.reply(id, now, |s| s.read(address, len), 0);
                    if status.is_empty() {
                        break;
                    }
                    out.extend(status);
                }
                out
            }
            instruction_id::REBOOT if !broadcast => {
                self.log(serde_json::json!({"t": now, "event": "reboot", "id": p.id}));
                self.reply(
                    p.id,
                    now,
                    |s| {
                        s.reboot();
                        Ok(Vec::new())
                    },
                    0,
                )
            }
            instruction_id::READ
            | instruction_id::WRITE
            | instruction_id::SYNC_WRITE
            | instruction_id::SYNC_READ => self.reply(p.id, now, |_| Ok(Vec::new()), ERR_LENGTH),
            _ => self.reply(p.id, now, |_| Ok(Vec::new()), ERR_INSTRUCTION),
        }
    }

    /// Sync Write: `address`, `len`, then (ID, `len` bytes) per servo. No replies.
    fn sync_write(&mut self, params: &[u8], now: f64) {
        let address = u16::from_le_bytes([params[0], params[1]]);
        let len = usize::from(u16::from_le_bytes([params[2], params[3]]));
        if len == 0 {
            return;
        }
        let mut values = serde_json::Map::new();
        for chunk in params[4..].chunks_exact(len + 1) {
            let (id, data) = (chunk[0], &chunk[1..]);
            let value = data
                .iter()
                .rev()
                .fold(0i64, |v, &b| (v << 8) | i64::from(b));
            // Goal Position is signed.
            let value = if len == 4 {
                i64::from(value as u32 as i32)
            } else {
                value
            };
            values.insert(id.to_string(), value.into());
            if self.fault_active(FaultKind::Silent, id, now) {
                continue;
            }
            if let Some(s) = self.servos.iter_mut().find(|s| s.id == id) {
                let _ = s.write(address, data); // no status packet to carry a refusal
            }
        }
        self.log(serde_json::json!({
            "t": now, "event": "sync_write", "address": address, "goals": values
        }));
    }

    /// Serves the bus on `pty` until `stop` is set.
    pub fn serve(&mut self, pty: &pty::Pty, stop: &AtomicBool) -> std::io::Result<()> {
        let mut parser = Parser::default();
        let mut buf = [0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            let n = pty.read(&mut buf, POLL_MS)?;
            self.step();
            if n > 0 {
                if self.echo {
                    pty.write(&buf[..n])?;
                }
                parser.push(&buf[..n]);
                while let Some(parsed) = parser.next_packet() {
                    let out = self.handle(parsed);
                    if !out.is_empty() {
                        pty.write(&out)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Opens a pty, links `link` to it and serves `emulator` until `stop` is set; the link is
/// removed on the way out.
pub fn run(emulator: &mut Emulator, link: &Path, stop: &AtomicBool) -> std::io::Result<()> {
    let pty = pty::Pty::open()?;
    let _link = pty::Link::create(link, pty.slave_path())?;
    emulator.serve(&pty, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bus(faults: &[&str]) -> Emulator {
        let servos = vec![
            VirtualServo::new(1, 1100, 2048),
            VirtualServo::new(2, 1000, 2048),
        ];
        let faults = faults.iter().map(|f| f.parse().unwrap()).collect();
        Emulator::new(servos, faults, None)
    }

    fn ask(emu: &mut Emulator, id: u8, instruction: u8, params: &[u8]) -> Vec<Parsed> {
        let out = emu.handle(Parsed::Packet(Instruction {
            id,
            instruction,
            params: params.to_vec(),
        }));
        // Status packets frame like instruction packets: the parser reads them back.
        let mut p = Parser::default();
        p.push(&out);
        std::iter::from_fn(|| p.next_packet()).collect()
    }

    fn status_of(parsed: &Parsed) -> (u8, u8, Vec<u8>) {
        match parsed {
            Parsed::Packet(i) => (i.id, i.params[0], i.params[1..].to_vec()),
            Parsed::BadCrc(id) => panic!("bad CRC from {id}"),
        }
    }

    const SYNC_READ_POSITION: [u8; 6] = [132, 0, 4, 0, 1, 2];

    #[test]
    fn ping_reports_the_model() {
        let mut emu = bus(&[]);
        let replies = ask(&mut emu, 2, instruction_id::PING, &[]);
        assert_eq!(status_of(&replies[0]), (2, 0, vec![0xE8, 0x03, 45]));
        assert!(ask(&mut emu, 7, instruction_id::PING, &[]).is_empty());
    }

    #[test]
    fn a_silent_servo_leaves_the_sync_read_chain_waiting() {
        let mut emu = bus(&["silent:1"]);
        emu.step();
        assert!(
            ask(
                &mut emu,
                0xFE,
                instruction_id::SYNC_READ,
                &SYNC_READ_POSITION
            )
            .is_empty()
        );
        let mut emu = bus(&["silent:2"]);
        emu.step();
        let replies = ask(
            &mut emu,
            0xFE,
            instruction_id::SYNC_READ,
            &SYNC_READ_POSITION,
        );
        assert_eq!(replies.len(), 1);
        assert_eq!(
            status_of(&replies[0]),
            (1, 0, 2048i32.to_le_bytes().to_vec())
        );
    }

    #[test]
    fn faults_show_in_the_status_packets() {
        let mut emu = bus(&["crc:2", "hwerror:1"]);
        emu.step();
        let replies = ask(
            &mut emu,
            0xFE,
            instruction_id::SYNC_READ,
            &SYNC_READ_POSITION,
        );
        let (id, error, data) = status_of(&replies[0]);
        assert_eq!((id, error & servo::ALERT, data.len()), (1, servo::ALERT, 4));
        assert_eq!(replies[1], Parsed::BadCrc(2));
        let hw = ask(&mut emu, 1, instruction_id::READ, &[70, 0, 1, 0]);
        assert_eq!(status_of(&hw[0]).2, vec![0x20]);
    }

    #[test]
    fn sync_write_moves_the_goals() {
        let mut emu = bus(&[]);
        for id in [1, 2] {
            let r = ask(&mut emu, id, instruction_id::WRITE, &[64, 0, 1]);
            assert_eq!(status_of(&r[0]).1, 0);
        }
        let mut params = vec![116, 0, 4, 0, 1];
        params.extend(2100i32.to_le_bytes());
        params.push(2);
        params.extend(2000i32.to_le_bytes());
        assert!(ask(&mut emu, 0xFE, instruction_id::SYNC_WRITE, &params).is_empty());
        assert_eq!(emu.servos[0].goal(), 2100);
        assert_eq!(emu.servos[1].goal(), 2000);
    }
}
