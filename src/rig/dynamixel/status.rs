//! Protocol 2.0 packets as they come off the bus: framing, length and CRC checks, byte
//! unstuffing. Our own reader, because `dynamixel2` 0.9.1 panics on a packet whose length field
//! is below 4 (bus.rs:251 underflows, bus.rs:302 slices backwards): our own Ping echoed back is
//! one. Every byte sequence yields a packet, a classified error or "need more bytes", never a
//! panic.
#![allow(
    clippy::indexing_slicing,
    reason = "status packet parser: each byte index follows the check that the packet's declared length has arrived"
)]

use dynamixel2::checksum::calculate_checksum;

/// Every Protocol 2.0 packet starts so.
pub(crate) const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// Header, ID, and the two length bytes: what must be in hand to know a packet's size.
const PREFIX: usize = 7;
/// The STATUS instruction byte: what a servo answers with.
pub(crate) const STATUS: u8 = 0x55;
/// Longest packet accepted (length field), bytes: the whole buffer of a many-servo Sync Read
/// fits in far less; a longer length field is corruption, not a packet to wait for.
pub(crate) const MAX_LENGTH: usize = 1024;

/// One whole packet read off the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Packet {
    /// A servo's answer.
    Status {
        id: u8,
        /// The error byte: alert bit 0x80, error number in the low 7 bits.
        error: u8,
        /// Parameters, unstuffed.
        params: Vec<u8>,
    },
    /// An instruction packet: on a bus quell is the only master of, its own bytes echoed.
    Instruction { id: u8, instruction: u8 },
}

/// A packet that was framed but cannot be trusted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum FrameError {
    /// The length field is too short for any packet, or too long to be one.
    Length {
        id: u8,
        length: usize,
    },
    Crc {
        id: u8,
        message: u16,
        computed: u16,
    },
}

/// Collects bus bytes and cuts them into packets; skips garbage between packets.
#[derive(Debug, Clone, Default)]
pub(crate) struct Framer {
    buf: Vec<u8>,
    /// Bytes dropped as garbage so far (between packets, or resynchronising after an error).
    skipped: u64,
}

impl Framer {
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Forgets everything pending (a new instruction is going out).
    pub fn clear(&mut self) {
        self.buf.clear();
    }

    #[cfg(test)]
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    #[cfg(test)]
    /// Bytes held, waiting for the rest of a packet (bounded by [`MAX_LENGTH`] and a header).
    pub(crate) fn pending(&self) -> usize {
        self.buf.len()
    }

    fn drop_front(&mut self, n: usize, garbage: bool) {
        if garbage {
            self.skipped += n as u64;
        }
        self.buf.drain(..n);
    }

    /// The next whole packet or framing error; `None` until more bytes are needed.
    pub(crate) fn next_packet(&mut self) -> Option<Result<Packet, FrameError>> {
        let start = find_header(&self.buf);
        self.drop_front(start, true);
        if self.buf.len() < PREFIX {
            return None;
        }
        let id = self.buf[4];
        let length = usize::from(u16::from_le_bytes([self.buf[5], self.buf[6]]));
        // Instruction byte and CRC at least; a Status packet needs its error byte too.
        if !(3..=MAX_LENGTH).contains(&length) {
            // Resynchronise past this header: the length may be the corrupt part.
            self.drop_front(HEADER.len(), true);
            return Some(Err(FrameError::Length { id, length }));
        }
        let total = PREFIX + length;
        if self.buf.len() < total {
            return None;
        }
        let message = u16::from_le_bytes([self.buf[total - 2], self.buf[total - 1]]);
        let computed = calculate_checksum(0, &self.buf[..total - 2]);
        if message != computed {
            self.drop_front(HEADER.len(), true);
            return Some(Err(FrameError::Crc {
                id,
                message,
                computed,
            }));
        }
        let instruction = self.buf[7];
        let packet = if instruction != STATUS {
            Packet::Instruction { id, instruction }
        } else if length < 4 {
            self.drop_front(total, true);
            return Some(Err(FrameError::Length { id, length }));
        } else {
            Packet::Status {
                id,
                error: self.buf[8],
                params: unstuff(&self.buf[9..total - 2]),
            }
        };
        self.drop_front(total, false);
        Some(Ok(packet))
    }
}

/// Where a header starts, or where a partial header at the end starts, or the length.
pub(crate) fn find_header(buf: &[u8]) -> usize {
    (0..buf.len())
        .find(|&i| {
            let n = HEADER.len().min(buf.len() - i);
            buf[i..i + n] == HEADER[..n]
        })
        .unwrap_or(buf.len())
}

/// Undoes byte stuffing: the sender puts an extra 0xFD after every FF FF FD in a body.
pub(crate) fn unstuff(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len());
    let mut stuffed_next = false;
    for &b in body {
        if std::mem::take(&mut stuffed_next) && b == 0xFD {
            continue;
        }
        out.push(b);
        stuffed_next = out.ends_with(&[0xFF, 0xFF, 0xFD]);
    }
    out
}

/// Byte stuffing: the virtual bus's status packets, and packets built in tests and fixtures.
pub(crate) fn stuff(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 2);
    for &b in body {
        out.push(b);
        if out.ends_with(&[0xFF, 0xFF, 0xFD]) {
            out.push(0xFD);
        }
    }
    out
}

#[cfg(test)]
/// An instruction packet on the wire: header, `id`, length, `instruction`, stuffed
/// parameters, CRC.
pub(crate) fn encode(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    frame(id, &[instruction], &stuff(params))
}

/// A status packet on the wire (the parameters stuffed, as servos and `dynamixel2` do).
pub(crate) fn encode_status(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    frame(id, &[STATUS, error], &stuff(params))
}

fn frame(id: u8, head: &[u8], body: &[u8]) -> Vec<u8> {
    let mut p = HEADER.to_vec();
    p.push(id);
    p.extend_from_slice(&((head.len() + body.len() + 2) as u16).to_le_bytes());
    p.extend_from_slice(head);
    p.extend_from_slice(body);
    let crc = calculate_checksum(0, &p);
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn all(framer: &mut Framer) -> Vec<Result<Packet, FrameError>> {
        std::iter::from_fn(|| framer.next_packet()).collect()
    }

    #[test]
    fn a_status_packet_is_read_whole_and_unstuffed() {
        // The manual's example: Ping reply from ID 1, XM430-W350 (1020), firmware 38.
        let wire = [
            0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26, 0x65, 0x5D,
        ];
        assert_eq!(encode_status(1, 0, &[0x06, 0x04, 0x26]), wire);
        let mut f = Framer::default();
        f.push(&wire[..5]);
        assert_eq!(f.next_packet(), None);
        f.push(&wire[5..]);
        let status = Packet::Status {
            id: 1,
            error: 0,
            params: vec![0x06, 0x04, 0x26],
        };
        assert_eq!(all(&mut f), vec![Ok(status)]);
        let params = [0xFF, 0xFF, 0xFD, 0x01];
        let wire = encode_status(2, 0x80, &params);
        assert_eq!(wire.len(), 9 + 5 + 2, "one stuffing byte");
        f.push(&[0x00, 0x13]);
        f.push(&wire);
        let status = Packet::Status {
            id: 2,
            error: 0x80,
            params: params.to_vec(),
        };
        assert_eq!(all(&mut f), vec![Ok(status)]);
        assert_eq!(f.skipped(), 2);
    }

    /// The bytes that panic `dynamixel2` 0.9.1 (bus.rs:302): quell's own Ping, echoed.
    #[test]
    fn an_echoed_ping_is_an_instruction_not_a_panic() {
        let ping = encode(1, 0x01, &[]);
        assert_eq!(
            ping,
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]
        );
        let mut f = Framer::default();
        f.push(&ping);
        let echo = Packet::Instruction {
            id: 1,
            instruction: 0x01,
        };
        assert_eq!(all(&mut f), vec![Ok(echo)]);
    }

    #[test]
    fn bad_lengths_and_crcs_are_errors_and_the_stream_resynchronises() {
        let good = encode_status(1, 0, &[7]);
        let mut f = Framer::default();
        // Length 2: shorter than any packet.
        f.push(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x02, 0x00, 0x55, 0x00]);
        let mut bad_crc = good.clone();
        *bad_crc.last_mut().unwrap() ^= 1;
        f.push(&bad_crc);
        f.push(&good);
        let got = all(&mut f);
        assert_eq!(got[0], Err(FrameError::Length { id: 1, length: 2 }));
        assert!(
            matches!(got[1], Err(FrameError::Crc { id: 1, .. })),
            "{got:?}"
        );
        assert_eq!(
            got.last(),
            Some(&Ok(Packet::Status {
                id: 1,
                error: 0,
                params: vec![7]
            }))
        );
        // A huge length field is not waited for.
        f.push(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0xFF, 0xFF]);
        assert_eq!(
            f.next_packet(),
            Some(Err(FrameError::Length {
                id: 1,
                length: 0xFFFF
            }))
        );
        // A status packet without its error byte (length 3, CRC right).
        f.push(&encode(1, STATUS, &[]));
        assert_eq!(
            f.next_packet(),
            Some(Err(FrameError::Length { id: 1, length: 3 }))
        );
    }

    fn status_strategy() -> impl Strategy<Value = (u8, u8, Vec<u8>)> {
        // Bytes near the header values make stuffing and false headers likely.
        let byte = prop_oneof![any::<u8>(), Just(0xFF), Just(0xFD), Just(0x00)];
        (
            0u8..=252,
            any::<u8>(),
            proptest::collection::vec(byte, 0..40),
        )
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(512))]

        /// Arbitrary bus bytes: no panic, bounded memory, every outcome classified.
        #[test]
        fn any_bytes_in_any_chunks_never_panic(
            chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..64), 0..20),
        ) {
            let mut f = Framer::default();
            for chunk in &chunks {
                f.push(chunk);
                while let Some(outcome) = f.next_packet() {
                    if let Ok(Packet::Status { params, .. }) = outcome {
                        prop_assert!(params.len() <= MAX_LENGTH);
                    }
                }
                prop_assert!(f.pending() < MAX_LENGTH + PREFIX);
            }
        }

        /// Valid status packets, split anywhere and with garbage before them, come out exact.
        #[test]
        fn valid_packets_come_out_exactly(
            packets in proptest::collection::vec(status_strategy(), 1..5),
            cut in any::<prop::sample::Index>(),
        ) {
            let mut wire = vec![0x13, 0xFF, 0x00];
            for (id, error, params) in &packets {
                wire.extend(encode_status(*id, *error, params));
            }
            let at = cut.index(wire.len());
            let mut f = Framer::default();
            f.push(&wire[..at]);
            let mut got: Vec<_> = std::iter::from_fn(|| f.next_packet()).collect();
            f.push(&wire[at..]);
            got.extend(std::iter::from_fn(|| f.next_packet()));
            let want: Vec<_> = packets
                .iter()
                .map(|(id, error, params)| Ok(Packet::Status { id: *id, error: *error, params: params.clone() }))
                .collect();
            prop_assert_eq!(got, want);
        }

        /// A mutated valid packet is never taken for different data. A flipped byte outside
        /// the length field is a burst CRC-16 always catches: an error or nothing, never a
        /// status packet. A packet cut short is waited for, never framed. (A flipped length
        /// field or an inserted byte moves the CRC, so only a 2^-16 chance remains: those
        /// cases check only that nothing panics.)
        #[test]
        fn mutated_packets_are_errors_not_wrong_data(
            (id, error, params) in status_strategy(),
            at in any::<prop::sample::Index>(),
            flip in 1u8..=255,
            how in 0u8..3,
        ) {
            let mut wire = encode_status(id, error, &params);
            let i = at.index(wire.len());
            let detected = match how {
                0 => {
                    wire[i] ^= flip;
                    !(5..7).contains(&i)
                }
                1 => {
                    wire.truncate(i);
                    true
                }
                _ => {
                    wire.insert(i, flip);
                    false
                }
            };
            let mut f = Framer::default();
            f.push(&wire);
            for outcome in std::iter::from_fn(|| f.next_packet()) {
                if detected {
                    prop_assert!(!matches!(outcome, Ok(Packet::Status { .. })), "{:?}", outcome);
                }
            }
        }

        #[test]
        fn stuffing_round_trips(body in proptest::collection::vec(prop_oneof![any::<u8>(), Just(0xFF), Just(0xFD)], 0..64)) {
            let stuffed = stuff(&body);
            prop_assert!(!stuffed.windows(4).any(|w| w == HEADER));
            prop_assert_eq!(unstuff(&stuffed), body);
        }
    }
}
