//! The instructions of Protocol 2.0 as an X-series servo carries them out: who hears them,
//! who answers (Status Return Level, broadcast, Secondary ID), and what each one does.
#![allow(
    clippy::indexing_slicing,
    reason = "servo indices come from searching the bus's own servo list; parameters are indexed after their length is checked per instruction"
)]

use dynamixel2::instructions::{instruction_id, packet_id};

use super::fault::FaultKind;
use super::packet::{self, Instruction, Parsed};
use super::servo::{ERR_CRC, ERR_INSTRUCTION, ERR_LENGTH, VirtualServo, WriteOutcome, error_name};
use super::{Emulator, FAST_BULK_READ, FAST_SYNC_READ, Reply, log_value};

/// Control Table Backup (X430/540 firmware 45 and later).
pub(crate) const CONTROL_TABLE_BACKUP: u8 = 0x20;

/// Which Status Return Level a reply needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Ping: always answered.
    Ping,
    /// Read, Sync/Bulk Read: answered from level 1.
    Read,
    /// Everything else: answered at level 2 only.
    Other,
}

impl Emulator {
    /// Handles one parsed packet: the replies, in the order they go on the wire.
    pub fn handle(&mut self, parsed: Parsed) -> Vec<Reply> {
        let now = self.now();
        self.quiet.clear();
        match parsed {
            Parsed::BadCrc(id) => match self.index_of(id) {
                Some(i) => self.status(i, id, now, Kind::Other, ERR_CRC, &[]),
                None => None,
            }
            .into_iter()
            .collect(),
            Parsed::Packet(p) => self.instruction(p, now),
        }
    }

    /// Whether a servo understands the host: Protocol 2.0 at the host's bit rate.
    fn hears(&self, s: &VirtualServo) -> bool {
        s.speaks_protocol_2() && self.host_baud.is_none_or(|b| b == s.baud())
    }

    /// The servo with this ID that hears the host.
    fn index_of(&self, id: u8) -> Option<usize> {
        self.servos
            .iter()
            .position(|s| s.id() == id && self.hears(s))
    }

    /// Servo `i`'s status packet, sent as `id`, if it answers this kind of instruction.
    fn status(
        &self,
        i: usize,
        id: u8,
        now: f64,
        kind: Kind,
        error: u8,
        params: &[u8],
    ) -> Option<Reply> {
        let s = &self.servos[i];
        let level = s.status_return_level();
        let answers = match kind {
            Kind::Ping => true,
            Kind::Read => level >= 1,
            Kind::Other => level >= 2,
        };
        if !answers || self.quiet.contains(&i) || self.fault_active(FaultKind::Silent, id, now) {
            return None;
        }
        let corrupt = self.fault_active(FaultKind::Crc, id, now);
        Some(Reply {
            delay_s: s.return_delay_s(),
            bytes: packet::status(id, s.error_byte(error), params, corrupt),
        })
    }

    /// Servo `i`'s answer to a read: data or an error.
    fn read_status(&self, i: usize, now: f64, address: u16, len: u16) -> Option<Reply> {
        let id = self.servos[i].id();
        match self.servos[i].read(address, len) {
            Ok(data) => self.status(i, id, now, Kind::Read, 0, &data),
            Err(e) => self.status(i, id, now, Kind::Read, e, &[]),
        }
    }

    fn instruction(&mut self, p: Instruction, now: f64) -> Vec<Reply> {
        let broadcast = p.id == packet_id::BROADCAST;
        // The servos this instruction is for: every one on a broadcast.
        let targets: Vec<usize> = (0..self.servos.len())
            .filter(|&i| {
                let s = &self.servos[i];
                self.hears(s) && (broadcast || s.id() == p.id || s.secondary_id() == Some(p.id))
            })
            .collect();
        // Reached through its Secondary ID, a servo does the work but never answers.
        self.quiet = targets
            .iter()
            .copied()
            .filter(|&i| self.servos[i].id() != p.id && !broadcast)
            .collect();
        // Every instruction on the bus feeds the watchdog of the servos it reaches, unless
        // they have gone silent (a dead servo hears nothing).
        for &i in &targets {
            if !self.fault_active(FaultKind::Silent, self.servos[i].id(), now) {
                self.servos[i].heard(now);
            }
        }
        let unicast = |replies: Option<Reply>| replies.into_iter().collect::<Vec<_>>();
        let u16_at = |i: usize| u16::from_le_bytes([p.params[i], p.params[i + 1]]);
        match p.instruction {
            instruction_id::PING => targets
                .iter()
                .filter_map(|&i| {
                    let id = self.servos[i].id();
                    self.status(i, id, now, Kind::Ping, 0, &self.servos[i].ping())
                })
                .collect(),
            // A read sent to everyone is not executed.
            instruction_id::READ if broadcast => Vec::new(),
            instruction_id::READ => {
                let Some(&i) = targets.first() else {
                    return Vec::new();
                };
                if p.params.len() != 4 {
                    return unicast(self.status(i, p.id, now, Kind::Read, ERR_LENGTH, &[]));
                }
                unicast(self.read_status(i, now, u16_at(0), u16_at(2)))
            }
            instruction_id::WRITE | instruction_id::REG_WRITE => {
                self.write_like(&p, &targets, broadcast, now)
            }
            instruction_id::ACTION => {
                let mut out = Vec::new();
                for &i in &targets {
                    let id = self.servos[i].id();
                    let error = match self.servos[i].action() {
                        None => ERR_INSTRUCTION, // Action without Reg Write
                        Some((address, data, outcome)) => {
                            self.log_write(now, id, address, &data, outcome);
                            outcome.result().err().unwrap_or(0)
                        }
                    };
                    if !broadcast {
                        out.extend(self.status(i, id, now, Kind::Other, error, &[]));
                    }
                }
                out
            }
            instruction_id::REBOOT
            | instruction_id::FACTORY_RESET
            | instruction_id::CLEAR
            | CONTROL_TABLE_BACKUP => self.maintenance(&p, &targets, broadcast, now),
            instruction_id::SYNC_WRITE if broadcast && p.params.len() >= 4 => {
                self.sync_write(&p.params, now);
                Vec::new()
            }
            instruction_id::BULK_WRITE if broadcast => {
                self.bulk_write(&p.params, now);
                Vec::new()
            }
            instruction_id::SYNC_READ | FAST_SYNC_READ if broadcast && p.params.len() >= 4 => {
                let (address, len) = (u16_at(0), u16_at(2));
                let reads: Vec<(u8, u16, u16)> =
                    p.params[4..].iter().map(|&id| (id, address, len)).collect();
                self.chain_read(&reads, p.instruction == FAST_SYNC_READ, now)
            }
            instruction_id::BULK_READ | FAST_BULK_READ if broadcast => {
                let reads: Vec<(u8, u16, u16)> = p
                    .params
                    .chunks_exact(5)
                    .map(|c| {
                        (
                            c[0],
                            u16::from_le_bytes([c[1], c[2]]),
                            u16::from_le_bytes([c[3], c[4]]),
                        )
                    })
                    .collect();
                self.chain_read(&reads, p.instruction == FAST_BULK_READ, now)
            }
            // Sync and bulk instructions need the broadcast ID and their parameters; anything
            // else is unknown. Either way only a servo addressed alone can say so.
            _ if broadcast => Vec::new(),
            _ => targets
                .first()
                .and_then(|&i| self.status(i, p.id, now, Kind::Other, ERR_INSTRUCTION, &[]))
                .into_iter()
                .collect(),
        }
    }

    /// Write and Reg Write: `address`, then the data.
    fn write_like(
        &mut self,
        p: &Instruction,
        targets: &[usize],
        broadcast: bool,
        now: f64,
    ) -> Vec<Reply> {
        let mut out = Vec::new();
        for &i in targets {
            let id = self.servos[i].id();
            let error = if p.params.len() < 3 {
                ERR_LENGTH
            } else {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let data = &p.params[2..];
                if p.instruction == instruction_id::REG_WRITE {
                    self.servos[i].reg_write(address, data);
                    self.log(serde_json::json!({
                        "t": now, "event": "reg_write", "id": id, "address": address,
                        "value": log_value(data)
                    }));
                    0
                } else {
                    let outcome = self.servos[i].write(address, data);
                    self.log_write(now, id, address, data, outcome);
                    outcome.result().err().unwrap_or(0)
                }
            };
            // The status goes out from the ID the packet was sent to (an ID write included).
            if !broadcast {
                out.extend(self.status(i, id, now, Kind::Other, error, &[]));
            }
        }
        out
    }

    /// Reboot, Factory Reset, Clear and Control Table Backup: the status first, then the
    /// reboot or reset.
    fn maintenance(
        &mut self,
        p: &Instruction,
        targets: &[usize],
        broadcast: bool,
        now: f64,
    ) -> Vec<Reply> {
        let mut out = Vec::new();
        for &i in targets {
            let id = self.servos[i].id();
            let result = match p.instruction {
                instruction_id::REBOOT => {
                    self.log(serde_json::json!({"t": now, "event": "reboot", "id": id}));
                    Ok(())
                }
                instruction_id::FACTORY_RESET => match p.params.as_slice() {
                    // The manual: a broadcast Reset All is not executed.
                    [0xFF] if broadcast => continue,
                    &[option] => {
                        self.log(serde_json::json!({
                            "t": now, "event": "factory_reset", "id": id, "option": option
                        }));
                        Ok(())
                    }
                    _ => Err(ERR_LENGTH),
                },
                instruction_id::CLEAR => {
                    let r = self.servos[i].clear(&p.params);
                    if r.is_ok() {
                        self.log(serde_json::json!({"t": now, "event": "clear", "id": id}));
                    }
                    r
                }
                _ => {
                    let r = self.servos[i].backup(&p.params);
                    if r.is_ok() {
                        self.log(serde_json::json!({
                            "t": now, "event": "backup", "id": id, "option": p.params[0]
                        }));
                    }
                    r.map(|_| ())
                }
            };
            let error = result.err().unwrap_or(0);
            if !broadcast {
                out.extend(self.status(i, id, now, Kind::Other, error, &[]));
            }
            if error == 0 {
                let s = &mut self.servos[i];
                match p.instruction {
                    instruction_id::REBOOT => s.reboot(),
                    instruction_id::FACTORY_RESET => {
                        let _ = s.factory_reset(p.params[0]);
                    }
                    CONTROL_TABLE_BACKUP if p.params[0] == 0x02 => s.reboot(),
                    _ => {}
                }
            }
        }
        out
    }

    /// Sync Read, Bulk Read and their fast forms: (ID, address, length) per servo. Each servo
    /// answers after the one before it: a silent one leaves the rest of the chain waiting, as
    /// on the real bus. The fast forms build one status packet together.
    fn chain_read(&self, reads: &[(u8, u16, u16)], fast: bool, now: f64) -> Vec<Reply> {
        if !fast {
            let mut out = Vec::new();
            for &(id, address, len) in reads {
                let Some(reply) = self
                    .index_of(id)
                    .and_then(|i| self.read_status(i, now, address, len))
                else {
                    break;
                };
                out.push(reply);
            }
            return out;
        }
        let len_field = reads
            .iter()
            .map(|&(_, _, len)| usize::from(len) + 4)
            .sum::<usize>()
            + 1;
        let Ok(len_field) = u16::try_from(len_field) else {
            return Vec::new();
        };
        let mut fast_status = packet::FastStatus::new(len_field);
        let mut delay_s = 0.0;
        for &(id, address, len) in reads {
            let Some(i) = self.index_of(id) else { break };
            let s = &self.servos[i];
            if s.status_return_level() < 1 || self.fault_active(FaultKind::Silent, id, now) {
                break;
            }
            let (error, data) = match s.read(address, len) {
                Ok(data) => (0, data),
                Err(e) => (e, vec![0; usize::from(len)]),
            };
            delay_s += s.return_delay_s();
            let corrupt = self.fault_active(FaultKind::Crc, id, now);
            fast_status.push(s.error_byte(error), id, &data, corrupt);
        }
        if fast_status.is_empty() {
            return Vec::new();
        }
        vec![Reply {
            delay_s,
            bytes: fast_status.into_bytes(),
        }]
    }

    /// Sync Write: `address`, `len`, then (ID, `len` bytes) per servo. No replies, so a
    /// refusal shows only in the log.
    fn sync_write(&mut self, params: &[u8], now: f64) {
        let address = u16::from_le_bytes([params[0], params[1]]);
        let len = usize::from(u16::from_le_bytes([params[2], params[3]]));
        if len == 0 {
            return;
        }
        let mut values = serde_json::Map::new();
        let mut refused = serde_json::Map::new();
        for chunk in params[4..].chunks_exact(len + 1) {
            let (id, data) = (chunk[0], &chunk[1..]);
            values.insert(id.to_string(), log_value(data).into());
            if self.fault_active(FaultKind::Silent, id, now) {
                continue;
            }
            if let Some(i) = self.index_of(id)
                && let WriteOutcome::Refused(e) = self.servos[i].write(address, data)
            {
                refused.insert(id.to_string(), error_name(e).into());
            }
        }
        let mut line = serde_json::json!({
            "t": now, "event": "sync_write", "address": address, "goals": values
        });
        if !refused.is_empty() {
            line["refused"] = refused.into();
        }
        self.log(line);
    }

    /// Bulk Write: (ID, address, length, data) per servo. No replies.
    fn bulk_write(&mut self, mut params: &[u8], now: f64) {
        let mut writes = Vec::new();
        while params.len() >= 5 {
            let id = params[0];
            let address = u16::from_le_bytes([params[1], params[2]]);
            let len = usize::from(u16::from_le_bytes([params[3], params[4]]));
            let Some(data) = params.get(5..5 + len) else {
                break; // a cut packet: the rest is not there to write
            };
            let mut entry = serde_json::json!({
                "id": id, "address": address, "value": log_value(data)
            });
            if !self.fault_active(FaultKind::Silent, id, now)
                && let Some(i) = self.index_of(id)
                && let WriteOutcome::Refused(e) = self.servos[i].write(address, data)
            {
                entry["refused"] = error_name(e).into();
            }
            writes.push(entry);
            params = &params[5 + len..];
        }
        self.log(serde_json::json!({"t": now, "event": "bulk_write", "writes": writes}));
    }
}
