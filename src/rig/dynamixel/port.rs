//! [`ServoBus`] on a serial port: `dynamixel2` writes the instruction packets, our own
//! [`Framer`] reads the status packets (it never panics on bus bytes, and tells our own echoed
//! instructions from answers). The port is opened exclusively. Also the Linux USB-serial
//! latency check.
#![allow(
    clippy::indexing_slicing,
    reason = "a ping's reply is received with its 3 data bytes (receive checks the length); a read fills at most the buffer it reads into"
)]

use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dynamixel2::Bus;
use dynamixel2::instructions::{instruction_id, packet_id};
use dynamixel2::serial2::SerialPort;

use super::status::{FrameError, Framer, Packet};
use super::{BusError, Reply, ServoBus};
use crate::rig::port_lock::{self, OpenError};

/// Large enough for a Sync Write of many servos.
const BUFFER_BYTES: usize = 1024;

/// A Protocol 2.0 bus on a serial port.
pub(crate) struct Dxl2Bus {
    /// Writes instructions (and flushes stale input before each).
    bus: Bus<Vec<u8>, Vec<u8>>,
    /// The same open port, for reading with a per-read timeout.
    reader: SerialPort,
    framer: Framer,
    port: String,
    timeout: Duration,
    /// Reads answered only at the second asking.
    retries: u64,
}

impl std::fmt::Debug for Dxl2Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dxl2Bus").field("port", &self.port).finish()
    }
}

impl Dxl2Bus {
    /// Opens `port` exclusively at `baud`; `timeout_ms` bounds the wait for every status
    /// packet. The lock comes first: a port another process holds is refused before its
    /// settings are touched or a byte is sent.
    pub fn open(port: &str, baud: u32, timeout_ms: u32) -> Result<Self, BusError> {
        let io = |detail: String| BusError::Io {
            port: port.to_string(),
            detail,
        };
        let file = port_lock::open_exclusive(Path::new(port)).map_err(|e| match e {
            OpenError::Busy(holders) => BusError::Busy {
                port: port.to_string(),
                detail: port_lock::busy_message(&holders),
            },
            OpenError::Io(e) => io(format!("cannot open it: {e}")),
        })?;
        let mut serial = SerialPort::from(OwnedFd::from(file));
        let configure = |serial: &mut SerialPort| -> std::io::Result<()> {
            let mut settings = serial.get_configuration()?;
            settings.set_raw();
            settings.set_baud_rate(baud)?;
            serial.set_configuration(&settings)
        };
        configure(&mut serial).map_err(|e| io(format!("cannot set it to {baud} baud: {e}")))?;
        let reader = serial
            .try_clone()
            .map_err(|e| io(format!("cannot share it for reading: {e}")))?;
        let bus = Bus::with_buffers(serial, vec![0; BUFFER_BYTES], vec![0; BUFFER_BYTES])
            .map_err(|e| io(format!("cannot read its settings: {e}")))?;
        Ok(Self {
            bus,
            reader,
            framer: Framer::default(),
            port: port.to_string(),
            timeout: Duration::from_millis(u64::from(timeout_ms.max(1))),
            retries: 0,
        })
    }

    /// Runs a read, and runs it once more if its answer was lost or garbled: a USB cable that
    /// drops a byte, or a host that was late to read, should not stop the arm. A servo that
    /// stays silent or keeps sending bad packets fails the second time too, and that error
    /// is the one reported. Reads have no side effects, so asking again is safe.
    fn read_twice<T>(
        &mut self,
        mut read: impl FnMut(&mut Self) -> Result<T, BusError>,
    ) -> Result<T, BusError> {
        match read(self) {
            Err(BusError::Timeout { .. } | BusError::Corrupt { .. }) => {
                self.retries += 1;
                read(self)
            }
            done => done,
        }
    }

    fn io(&self, e: impl std::fmt::Display) -> BusError {
        BusError::Io {
            port: self.port.clone(),
            detail: format!("the port failed ({e}); was the adapter unplugged?"),
        }
    }

    fn send(&mut self, id: u8, instruction: u8, params: &[u8]) -> Result<(), BusError> {
        self.framer.clear();
        self.bus
            .write_instruction(id, instruction, params.len(), |b| b.copy_from_slice(params))
            .map_err(|e| self.io(e))
    }

    /// Reads one status packet from `id` carrying `len` parameter bytes. A signal interrupting
    /// the wait, or a late packet left from an earlier exchange, does not end it: it keeps
    /// reading until the deadline. Our own instruction read back means the bus echoes.
    fn receive(&mut self, id: u8, len: usize) -> Result<Reply, BusError> {
        let deadline = Instant::now() + self.timeout;
        let after_ms = self.timeout.as_millis() as u32;
        let mut buf = [0u8; 256];
        loop {
            while let Some(framed) = self.framer.next_packet() {
                match framed {
                    Ok(Packet::Status {
                        id: from,
                        error,
                        params,
                    }) => {
                        if from != id {
                            continue; // not the answer to this instruction
                        }
                        if error & 0x7F != 0 {
                            return Err(BusError::Status {
                                id,
                                code: error & 0x7F,
                            });
                        }
                        if params.len() != len {
                            continue; // a late answer to an earlier instruction
                        }
                        return Ok(Reply {
                            id,
                            alert: error & 0x80 != 0,
                            data: params,
                        });
                    }
                    Ok(Packet::Instruction { .. }) => {
                        return Err(BusError::Echo {
                            port: self.port.clone(),
                        });
                    }
                    Err(FrameError::Crc {
                        message, computed, ..
                    }) => {
                        return Err(BusError::Corrupt {
                            id,
                            detail: format!(
                                "CRC mismatch: packet says 0x{message:04x}, bytes give 0x{computed:04x}"
                            ),
                        });
                    }
                    Err(FrameError::Length { length, .. }) => {
                        return Err(BusError::Corrupt {
                            id,
                            detail: format!("impossible length field {length}"),
                        });
                    }
                }
            }
            let Some(left) = deadline.checked_duration_since(Instant::now()) else {
                return Err(self.timed_out(id, after_ms));
            };
            let _ = self
                .reader
                .set_read_timeout(left.max(Duration::from_micros(100)));
            match self.reader.read(&mut buf) {
                Ok(0) => {
                    // End of file: the other side of the line is gone.
                    if !Path::new(&self.port).exists() {
                        return Err(self.gone());
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(n) => self.framer.push(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
                    ) => {}
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn gone(&self) -> BusError {
        BusError::Io {
            port: self.port.clone(),
            detail: "the device is gone (was the adapter unplugged?)".into(),
        }
    }

    /// Silence from a port that no longer exists is the port's fault.
    fn timed_out(&self, id: u8, after_ms: u32) -> BusError {
        if Path::new(&self.port).exists() {
            BusError::Timeout { id, after_ms }
        } else {
            self.gone()
        }
    }
}

fn le16(v: u16) -> [u8; 2] {
    v.to_le_bytes()
}

impl ServoBus for Dxl2Bus {
    fn ping(&mut self, id: u8) -> Result<u16, BusError> {
        let r = self.read_twice(|bus| {
            bus.send(id, instruction_id::PING, &[])?;
            bus.receive(id, 3)
        })?;
        Ok(u16::from_le_bytes([r.data[0], r.data[1]]))
    }

    fn read(&mut self, id: u8, address: u16, len: u16) -> Result<Reply, BusError> {
        let [a0, a1] = le16(address);
        let [l0, l1] = le16(len);
        self.read_twice(|bus| {
            bus.send(id, instruction_id::READ, &[a0, a1, l0, l1])?;
            bus.receive(id, usize::from(len))
        })
    }

    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError> {
        let mut params = le16(address).to_vec();
        params.extend_from_slice(data);
        self.send(id, instruction_id::WRITE, &params)?;
        Ok(self.receive(id, 0)?.alert)
    }

    fn sync_write(&mut self, address: u16, ids: &[u8], data: &[u8]) -> Result<(), BusError> {
        if ids.is_empty() {
            return Ok(());
        }
        let len = data.len() / ids.len();
        let mut params = le16(address).to_vec();
        params.extend_from_slice(&le16(len as u16));
        for (id, chunk) in ids.iter().zip(data.chunks(len.max(1))) {
            params.push(*id);
            params.extend_from_slice(chunk);
        }
        self.send(packet_id::BROADCAST, instruction_id::SYNC_WRITE, &params)
    }

    fn sync_read(&mut self, ids: &[u8], address: u16, len: u16) -> Result<Vec<Reply>, BusError> {
        let mut params = le16(address).to_vec();
        params.extend_from_slice(&le16(len));
        params.extend_from_slice(ids);
        self.read_twice(|bus| {
            bus.send(packet_id::BROADCAST, instruction_id::SYNC_READ, &params)?;
            ids.iter()
                .map(|&id| bus.receive(id, usize::from(len)))
                .collect()
        })
    }

    fn retries(&self) -> u64 {
        self.retries
    }
}

/// The USB-serial latency timer of `port`'s adapter, ms, where it has one (Linux FTDI, and
/// the U2D2 is one): `None` for anything else (a pty, a native UART, another OS).
pub(crate) fn latency_timer_ms(port: &Path) -> Option<(PathBuf, u32)> {
    let device = std::fs::canonicalize(port).ok()?;
    let name = device.file_name()?.to_str()?.to_string();
    let file = Path::new("/sys/bus/usb-serial/devices")
        .join(name)
        .join("latency_timer");
    let value = std::fs::read_to_string(&file).ok()?.trim().parse().ok()?;
    Some((file, value))
}

/// A warning when the adapter batches bytes for longer than 1 ms (FTDI's default is 16 ms:
/// every status packet would arrive up to 16 ms late).
pub(crate) fn latency_warning(port: &Path) -> Option<String> {
    let (file, ms) = latency_timer_ms(port)?;
    (ms != 1).then(|| {
        format!(
            "{} has latency_timer = {ms} ms; status packets arrive up to {ms} ms late. \
             Set it to 1 ms: echo 1 | sudo tee {}  (or for good, a udev rule: \
             ACTION==\"add\", SUBSYSTEM==\"usb-serial\", DRIVER==\"ftdi_sio\", ATTR{{latency_timer}}=\"1\")",
            port.display(),
            file.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::io::Write;

    use proptest::prelude::*;

    use super::*;
    use crate::rig::dynamixel::status::encode_status;

    /// A pty pair: the master (the "servo" side) and the slave's path, with the slave fd kept.
    fn pty() -> (File, OwnedFd, String) {
        let (master, slave, path) = crate::sys::open_pty(false).unwrap();
        (File::from(master), slave, path.display().to_string())
    }

    /// What the "servo" answers a Ping with: arbitrary bytes, or a valid reply mutated.
    fn reply() -> impl Strategy<Value = Vec<u8>> {
        let valid = encode_status(1, 0, &[0xE8, 0x03, 45]);
        prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..80),
            (any::<prop::sample::Index>(), 1u8..=255).prop_map(move |(at, flip)| {
                let mut bytes = valid.clone();
                let i = at.index(bytes.len());
                bytes[i] ^= flip;
                bytes
            }),
        ]
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(48))]

        /// Any bytes on a real port as the answer to a Ping: an answer or a classified bus
        /// error naming servo 1, never a panic, never the port's fault.
        #[test]
        fn any_answer_on_the_port_is_classified(answer in reply()) {
            let (mut master, _slave, path) = pty();
            let mut bus = Dxl2Bus::open(&path, 1_000_000, 5).unwrap();
            bus.send(1, instruction_id::PING, &[]).unwrap();
            master.write_all(&answer).unwrap();
            match bus.receive(1, 3) {
                Ok(r) => prop_assert_eq!((r.id, r.data.len()), (1, 3)),
                Err(BusError::Echo { .. }) => {}
                Err(e) => prop_assert_eq!(e.id(), Some(1), "{}", e),
            }
        }
    }

    #[test]
    fn the_answer_is_read_and_an_echo_is_named() {
        let (mut master, _slave, path) = pty();
        let mut bus = Dxl2Bus::open(&path, 1_000_000, 50).unwrap();
        bus.send(1, instruction_id::PING, &[]).unwrap();
        master
            .write_all(&encode_status(1, 0, &[0xE8, 0x03, 45]))
            .unwrap();
        assert_eq!(bus.receive(1, 3).unwrap().data, [0xE8, 0x03, 45]);
        bus.send(1, instruction_id::PING, &[]).unwrap();
        master
            .write_all(&crate::rig::dynamixel::status::encode(
                1,
                instruction_id::PING,
                &[],
            ))
            .unwrap();
        assert!(matches!(bus.receive(1, 3), Err(BusError::Echo { .. })));
        // A second open of the same port is refused before anything is configured or sent.
        let Err(BusError::Busy { .. }) = Dxl2Bus::open(&path, 57_600, 50) else {
            panic!("the port was opened twice");
        };
    }

    /// The "servo" side: reads one instruction packet (10 bytes for a Ping) and answers it.
    fn answer_one_ping(master: &mut File, answer: &[u8]) {
        use std::io::Read;
        let mut ping = [0u8; 10];
        master.read_exact(&mut ping).unwrap();
        master.write_all(answer).unwrap();
    }

    #[test]
    fn a_garbled_answer_is_asked_for_again_and_a_persistent_one_is_reported() {
        let (mut master, _slave, path) = pty();
        let mut bus = Dxl2Bus::open(&path, 1_000_000, 200).unwrap();
        let good = encode_status(1, 0, &[0xE8, 0x03, 45]);
        let mut garbled = good.clone();
        *garbled.last_mut().unwrap() ^= 1;
        let servo = std::thread::spawn(move || {
            answer_one_ping(&mut master, &garbled); // a byte flipped on the cable
            answer_one_ping(&mut master, &good);
            answer_one_ping(&mut master, &garbled); // and now a servo that keeps garbling
            answer_one_ping(&mut master, &garbled);
            master
        });
        assert_eq!(bus.ping(1), Ok(1000));
        assert_eq!(bus.retries(), 1);
        let Err(BusError::Corrupt { id: 1, .. }) = bus.ping(1) else {
            panic!("a servo that keeps garbling its answers was not reported");
        };
        assert_eq!(bus.retries(), 2);
        let _master = servo.join().unwrap();
    }
}
