//! Dynamixel X-series servos over Protocol 2.0. The rest of quell talks to a [`ServoBus`], our
//! own small interface; [`port::Dxl2Bus`] implements it on the `dynamixel2` crate, and tests or
//! other transports can implement it too. [`servos::Servos`] holds the joints' start-up, unit
//! conversion and fault reporting on top of any bus.

pub mod control;
pub mod port;
pub mod servos;
pub mod status;

use thiserror::Error;

/// A status packet's payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub id: u8,
    /// The alert bit (0x80 of the error byte): read Hardware Error Status for the cause.
    pub alert: bool,
    pub data: Vec<u8>,
}

/// What went wrong on the bus, naming the servo where one is to blame.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
pub enum BusError {
    #[error("no response (timed out after {after_ms} ms)")]
    Timeout { id: u8, after_ms: u32 },
    #[error("corrupt status packet ({detail})")]
    Corrupt { id: u8, detail: String },
    #[error("the servo refused the instruction: {}", control::status_error_name(*code))]
    Status { id: u8, code: u8 },
    #[error("unexpected status packet ({detail})")]
    Malformed { id: u8, detail: String },
    #[error("serial port {port}: {detail}")]
    Io { port: String, detail: String },
    /// Another process holds the port.
    #[error(
        "servo bus {port}: {detail}; quell uses a bus alone, so that two programs never command the same servos"
    )]
    Busy { port: String, detail: String },
    /// Our own instruction came back instead of an answer.
    #[error(
        "servo bus {port}: the bus echoes what quell sends (an RS-485 adapter with local echo, \
         a loopback, or a miswired half-duplex link)"
    )]
    Echo { port: String },
}

impl BusError {
    /// The servo the error is about (none for the port itself).
    pub fn id(&self) -> Option<u8> {
        match self {
            BusError::Timeout { id, .. }
            | BusError::Corrupt { id, .. }
            | BusError::Status { id, .. }
            | BusError::Malformed { id, .. } => Some(*id),
            BusError::Io { .. } | BusError::Busy { .. } | BusError::Echo { .. } => None,
        }
    }
}

/// The instructions quell uses. Multi-byte values are little-endian, as on the wire.
pub(crate) trait ServoBus: Send {
    /// Pings one servo; its model number.
    fn ping(&mut self, id: u8) -> Result<u16, BusError>;
    fn read(&mut self, id: u8, address: u16, len: u16) -> Result<Reply, BusError>;
    /// Writes and waits for the status packet; whether its alert bit was set.
    fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<bool, BusError>;
    /// One broadcast write of `data.len() / ids.len()` bytes at `address` per servo (no reply).
    fn sync_write(&mut self, address: u16, ids: &[u8], data: &[u8]) -> Result<(), BusError>;
    /// One broadcast read of `len` bytes at `address`; the replies in the order of `ids`.
    fn sync_read(&mut self, ids: &[u8], address: u16, len: u16) -> Result<Vec<Reply>, BusError>;
    /// How many reads had to be asked twice (a lost or garbled answer) so far.
    fn retries(&self) -> u64 {
        0
    }
}
