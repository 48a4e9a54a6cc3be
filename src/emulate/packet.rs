//! Protocol 2.0 framing on the device side: instruction packets in (header search, CRC check,
//! byte unstuffing), status packets out (byte stuffing, CRC).
//!
//! A packet: FF FF FD 00, ID, LEN (2 B, LE: everything after it), INSTRUCTION, PARAMS, CRC (2 B,
//! LE, CRC-16/BUYPASS over all bytes before it). Inside the parameters, FF FF FD is sent as
//! FF FF FD FD so a header never appears in a body.
#![allow(
    clippy::indexing_slicing,
    reason = "packet parser: each index follows the check that the header and declared length have arrived; property tests feed it arbitrary bytes"
)]

use crate::rig::dynamixel::status::{HEADER, STATUS, encode_status, find_header, unstuff};
use dynamixel2::checksum::calculate_checksum;

/// Longest body the parser accepts; anything longer is noise.
const MAX_LEN: usize = 4096;

/// One instruction packet, unstuffed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instruction {
    pub id: u8,
    pub instruction: u8,
    pub params: Vec<u8>,
}

/// What the parser found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parsed {
    Packet(Instruction),
    /// A complete packet whose CRC did not match: the ID it was addressed to.
    BadCrc(u8),
}

/// Accumulates bytes and yields packets.
#[derive(Debug, Default)]
pub struct Parser {
    buf: Vec<u8>,
    /// Bytes on the wire of the last packet returned (stuffing included).
    last_len: usize,
}

impl Parser {
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes on the wire of the packet [`Self::next_packet`] returned last.
    pub(crate) fn last_len(&self) -> usize {
        self.last_len
    }

    /// The next complete packet, if any; garbage before a header is dropped. A header whose
    /// packet is incomplete or fails its CRC gives way to a valid packet that starts inside
    /// it, so a stray header in noise cannot swallow the packets after it.
    pub(crate) fn next_packet(&mut self) -> Option<Parsed> {
        loop {
            let start = find_header(&self.buf);
            self.buf.drain(..start);
            let total = match frame_len(&self.buf) {
                Frame::Short => return None,
                Frame::NotAHeader => {
                    self.buf.drain(..1); // not a real header: look further on
                    continue;
                }
                Frame::Len(total) => total,
            };
            let complete = self.buf.len() >= total;
            if !complete || !crc_ok(&self.buf[..total]) {
                let within = self.buf.len().min(total);
                if let Some(next) = (1..within).find(|&i| valid_packet_at(&self.buf[i..])) {
                    self.buf.drain(..next);
                    continue;
                }
                if !complete {
                    return None;
                }
                let id = self.buf[4];
                self.buf.drain(..total);
                self.last_len = total;
                return Some(Parsed::BadCrc(id));
            }
            let packet: Vec<u8> = self.buf.drain(..total).collect();
            self.last_len = total;
            return Some(Parsed::Packet(Instruction {
                id: packet[4],
                instruction: packet[7],
                params: unstuff(&packet[8..total - 2]),
            }));
        }
    }
}

enum Frame {
    /// Too few bytes to tell.
    Short,
    NotAHeader,
    /// A header announcing a packet of this many bytes.
    Len(usize),
}

/// What the bytes at the start of `buf` (a header there) announce.
fn frame_len(buf: &[u8]) -> Frame {
    if buf.len() < 7 {
        return Frame::Short;
    }
    if buf[..4] != HEADER {
        return Frame::NotAHeader;
    }
    let len = usize::from(u16::from_le_bytes([buf[5], buf[6]]));
    if (3..=MAX_LEN).contains(&len) {
        Frame::Len(7 + len)
    } else {
        Frame::NotAHeader
    }
}

fn crc_ok(packet: &[u8]) -> bool {
    let n = packet.len();
    calculate_checksum(0, &packet[..n - 2]) == u16::from_le_bytes([packet[n - 2], packet[n - 1]])
}

/// Whether a complete packet with a good CRC starts at `buf[0]`.
fn valid_packet_at(buf: &[u8]) -> bool {
    match frame_len(buf) {
        Frame::Len(total) => buf.len() >= total && crc_ok(&buf[..total]),
        _ => false,
    }
}

/// A status packet from `id`; `corrupt` flips the CRC (fault injection).
pub fn status(id: u8, error: u8, params: &[u8], corrupt: bool) -> Vec<u8> {
    let mut out = encode_status(id, error, params);
    if corrupt {
        let n = out.len();
        out[n - 2] ^= 0x5a;
        out[n - 1] ^= 0x5a;
    }
    out
}

/// The one status packet of a Fast Sync Read or Fast Bulk Read (ID 0xFE, not stuffed): each
/// servo adds its error, ID, data and the CRC of the packet so far; the last CRC closes it.
#[derive(Debug, Clone)]
pub(crate) struct FastStatus {
    bytes: Vec<u8>,
    corrupt: bool,
    servos: usize,
}

impl FastStatus {
    /// `len_field`: the Length of the whole packet, as its first servo writes it.
    pub fn new(len_field: u16) -> Self {
        let mut bytes = HEADER.to_vec();
        bytes.push(0xFE);
        bytes.extend_from_slice(&len_field.to_le_bytes());
        bytes.push(STATUS);
        Self {
            bytes,
            corrupt: false,
            servos: 0,
        }
    }

    /// One servo's part; `corrupt` spoils the packet's CRC (fault injection).
    pub fn push(&mut self, error: u8, id: u8, data: &[u8], corrupt: bool) {
        self.bytes.push(error);
        self.bytes.push(id);
        self.bytes.extend_from_slice(data);
        self.corrupt |= corrupt;
        self.servos += 1;
        let crc = calculate_checksum(0, &self.bytes);
        self.bytes.extend_from_slice(&crc.to_le_bytes());
    }

    pub fn is_empty(&self) -> bool {
        self.servos == 0
    }

    pub fn into_bytes(mut self) -> Vec<u8> {
        if self.corrupt {
            let n = self.bytes.len();
            self.bytes[n - 2] ^= 0x5a;
        }
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An instruction packet as a host sends it.
    fn instruction(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
        crate::rig::dynamixel::status::encode(id, instruction, params)
    }

    #[test]
    fn the_manuals_ping_example_has_its_crc() {
        // Ping of ID 1, from the Protocol 2.0 manual: FF FF FD 00 01 03 00 01 19 4E.
        assert_eq!(
            instruction(1, 0x01, &[]),
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]
        );
    }

    #[test]
    fn packets_survive_garbage_stuffing_and_splitting() {
        let params = [0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01];
        let mut bytes = vec![0x00, 0xFF, 0x13];
        bytes.extend(instruction(2, 0x03, &params));
        let mut p = Parser::default();
        for chunk in bytes.chunks(3) {
            p.push(chunk);
        }
        assert_eq!(
            p.next_packet(),
            Some(Parsed::Packet(Instruction {
                id: 2,
                instruction: 0x03,
                params: params.to_vec()
            }))
        );
        assert_eq!(p.next_packet(), None);
    }

    #[test]
    fn a_bad_crc_is_reported_with_its_id() {
        let mut bytes = instruction(7, 0x01, &[]);
        let n = bytes.len();
        bytes[n - 1] ^= 1;
        let mut p = Parser::default();
        p.push(&bytes);
        assert_eq!(p.next_packet(), Some(Parsed::BadCrc(7)));
    }

    #[test]
    fn the_manuals_fast_sync_read_example_has_its_crcs() {
        // Protocol 2.0 page, Fast Sync Read of IDs 3, 7, 4 (Present Position 166, 2079, 1023).
        let mut f = FastStatus::new(0x19);
        f.push(0, 3, &166u32.to_le_bytes(), false);
        f.push(0, 7, &2079u32.to_le_bytes(), false);
        f.push(0, 4, &1023u32.to_le_bytes(), false);
        let bytes = f.into_bytes();
        assert_eq!(
            &bytes[..16],
            &[
                0xFF, 0xFF, 0xFD, 0, 0xFE, 0x19, 0, 0x55, 0, 3, 0xA6, 0, 0, 0, 0x84, 0x08
            ]
        );
        assert_eq!(&bytes[22..24], &[0x16, 0xCA]);
        assert_eq!(&bytes[30..], &[0xD1, 0x9E]);
        assert_eq!(bytes.len(), 8 + 3 * (4 + 4));
    }

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]
        /// Any bytes from outside: no panic, and the next valid packet after them still comes
        /// out whole.
        #[test]
        fn garbage_never_panics_and_the_next_packet_comes_through(
            garbage in proptest::collection::vec(proptest::num::u8::ANY, 0..600),
            params in proptest::collection::vec(proptest::num::u8::ANY, 0..40),
            chunk in 1usize..64,
        ) {
            let mut p = Parser::default();
            p.push(&garbage);
            while p.next_packet().is_some() {}
            // A header cut at the end of the garbage may swallow the start of what follows,
            // like on a real line; a second copy must come through.
            let good = instruction(1, 0x03, &params);
            let mut bytes = good.clone();
            bytes.extend_from_slice(&good);
            let mut found = false;
            for c in bytes.chunks(chunk) {
                p.push(c);
                while let Some(parsed) = p.next_packet() {
                    if parsed == Parsed::Packet(Instruction { id: 1, instruction: 0x03, params: params.clone() }) {
                        found = true;
                    }
                }
            }
            proptest::prop_assert!(found);
        }
    }

    #[test]
    fn a_status_packet_stuffs_its_parameters() {
        let s = status(1, 0, &[0xFF, 0xFF, 0xFD], false);
        assert_eq!(&s[9..13], &[0xFF, 0xFF, 0xFD, 0xFD]);
        assert_eq!(u16::from_le_bytes([s[5], s[6]]), 8);
    }
}
