use dynamixel2::instructions::instruction_id;

use super::packet::{Instruction, Parsed, Parser};
use super::servo::ERR_INSTRUCTION;
use super::table::addr;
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
    let out: Vec<u8> = emu
        .handle(Parsed::Packet(Instruction {
            id,
            instruction,
            params: params.to_vec(),
        }))
        .into_iter()
        .flat_map(|r| r.bytes)
        .collect();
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

/// The error number of the one status packet of a unicast instruction.
fn error_of(emu: &mut Emulator, id: u8, instruction: u8, params: &[u8]) -> u8 {
    let replies = ask(emu, id, instruction, params);
    assert_eq!(replies.len(), 1, "{replies:?}");
    status_of(&replies[0]).1
}

const SYNC_READ_POSITION: [u8; 6] = [132, 0, 4, 0, 1, 2];

#[test]
fn ping_reports_the_model() {
    let mut emu = bus(&[]);
    let replies = ask(&mut emu, 2, instruction_id::PING, &[]);
    assert_eq!(status_of(&replies[0]), (2, 0, vec![0xE8, 0x03, 45]));
    assert!(ask(&mut emu, 7, instruction_id::PING, &[]).is_empty());
    assert_eq!(ask(&mut emu, 0xFE, instruction_id::PING, &[]).len(), 2);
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
        assert_eq!(
            error_of(&mut emu, id, instruction_id::WRITE, &[64, 0, 1]),
            0
        );
    }
    let mut params = vec![116, 0, 4, 0, 1];
    params.extend(2100i32.to_le_bytes());
    params.push(2);
    params.extend(2000i32.to_le_bytes());
    assert!(ask(&mut emu, 0xFE, instruction_id::SYNC_WRITE, &params).is_empty());
    assert_eq!(emu.servos[0].goal(), 2100);
    assert_eq!(emu.servos[1].goal(), 2000);
}

#[test]
fn status_return_level_decides_who_answers() {
    let mut emu = bus(&[]);
    // The level written rules its own status already.
    assert!(ask(&mut emu, 1, instruction_id::WRITE, &[68, 0, 1]).is_empty());
    assert!(ask(&mut emu, 1, instruction_id::WRITE, &[65, 0, 1]).is_empty());
    assert_eq!(
        ask(&mut emu, 1, instruction_id::READ, &[65, 0, 1, 0]).len(),
        1
    );
    assert!(ask(&mut emu, 1, instruction_id::WRITE, &[68, 0, 0]).is_empty());
    assert!(ask(&mut emu, 1, instruction_id::READ, &[65, 0, 1, 0]).is_empty());
    assert_eq!(ask(&mut emu, 1, instruction_id::PING, &[]).len(), 1);
    // Broadcast writes are done but never answered.
    assert!(ask(&mut emu, 0xFE, instruction_id::WRITE, &[65, 0, 0]).is_empty());
    assert_eq!(emu.servos[1].read(65, 1).unwrap(), [0]);
}

#[test]
fn reg_write_waits_for_action() {
    let mut emu = bus(&[]);
    assert_eq!(
        error_of(&mut emu, 2, instruction_id::ACTION, &[]),
        ERR_INSTRUCTION
    );
    assert_eq!(
        error_of(&mut emu, 2, instruction_id::REG_WRITE, &[65, 0, 1]),
        0
    );
    assert_eq!(emu.servos[1].read(65, 1).unwrap(), [0]);
    assert_eq!(
        emu.servos[1].read(addr::REGISTERED_INSTRUCTION, 1).unwrap(),
        [1]
    );
    assert!(ask(&mut emu, 0xFE, instruction_id::ACTION, &[]).is_empty());
    assert_eq!(emu.servos[1].read(65, 1).unwrap(), [1]);
    assert_eq!(
        emu.servos[1].read(addr::REGISTERED_INSTRUCTION, 1).unwrap(),
        [0]
    );
}

#[test]
fn bulk_read_and_bulk_write_reach_each_servo_at_its_address() {
    let mut emu = bus(&[]);
    // ID 1 LED on (1 byte at 65), ID 2 Profile Velocity 77 (4 bytes at 112).
    let mut params = vec![1, 65, 0, 1, 0, 1, 2, 112, 0, 4, 0];
    params.extend(77u32.to_le_bytes());
    assert!(ask(&mut emu, 0xFE, instruction_id::BULK_WRITE, &params).is_empty());
    let replies = ask(
        &mut emu,
        0xFE,
        instruction_id::BULK_READ,
        &[1, 65, 0, 1, 0, 2, 112, 0, 4, 0],
    );
    assert_eq!(status_of(&replies[0]), (1, 0, vec![1]));
    assert_eq!(status_of(&replies[1]), (2, 0, 77u32.to_le_bytes().to_vec()));
}

#[test]
fn fast_sync_read_answers_in_one_packet() {
    let mut emu = bus(&[]);
    let replies = emu.handle(Parsed::Packet(Instruction {
        id: 0xFE,
        instruction: FAST_SYNC_READ,
        params: SYNC_READ_POSITION.to_vec(),
    }));
    assert_eq!(replies.len(), 1);
    let bytes = &replies[0].bytes;
    assert_eq!(bytes.len(), 8 + 2 * (4 + 4));
    assert_eq!(&bytes[4..9], &[0xFE, 17, 0, 0x55, 0]);
    assert_eq!(&bytes[9..14], &[1, 0x00, 0x08, 0, 0]);
    assert_eq!(&bytes[17..19], &[2, 0x00]);
    assert!(
        (replies[0].delay_s - 2.0 * 500e-6).abs() < 1e-12,
        "two Return Delays"
    );
}

#[test]
fn replies_wait_for_their_wire_time_and_return_delay() {
    let mut emu = bus(&[]);
    let replies = emu.handle(Parsed::Packet(Instruction {
        id: 0xFE,
        instruction: instruction_id::SYNC_READ,
        params: SYNC_READ_POSITION.to_vec(),
    }));
    emu.schedule(10.0, 16, replies);
    let due: Vec<f64> = emu.pending.iter().map(|(t, _)| *t).collect();
    // 1 Mbaud: 10 µs a byte. 16 bytes in, then each servo waits 500 µs and sends 15.
    let expected = [
        10.0 + 160e-6 + 500e-6 + 150e-6,
        10.0 + 2.0 * (500e-6 + 150e-6) + 160e-6,
    ];
    for (d, e) in due.iter().zip(expected) {
        assert!((d - e).abs() < 1e-9, "{due:?}");
    }
    assert_eq!(emu.bus_free, due[1]);
}

#[test]
fn a_broadcast_factory_reset_all_is_not_executed() {
    let mut emu = bus(&[]);
    assert!(ask(&mut emu, 0xFE, instruction_id::FACTORY_RESET, &[0xFF]).is_empty());
    assert_eq!(emu.servos[1].id(), 2);
    assert_eq!(
        error_of(&mut emu, 2, instruction_id::FACTORY_RESET, &[0x01]),
        0
    );
    assert_eq!(emu.servos[1].id(), 2);
}

#[test]
fn a_secondary_id_is_obeyed_without_a_reply() {
    let mut emu = bus(&[]);
    for id in [1, 2] {
        assert_eq!(
            error_of(&mut emu, id, instruction_id::WRITE, &[12, 0, 9]),
            0
        );
    }
    assert!(ask(&mut emu, 9, instruction_id::WRITE, &[65, 0, 1]).is_empty());
    assert_eq!(emu.servos[0].read(65, 1).unwrap(), [1]);
    assert_eq!(emu.servos[1].read(65, 1).unwrap(), [1]);
}

proptest::proptest! {
    #![proptest_config(crate::testing::proptest_cases(512))]
    /// Any instruction from outside: no panic, every reply frames and checks out, the ID
    /// stays a valid one.
    #[test]
    fn any_instruction_is_answered_sanely(
        program in proptest::collection::vec(
            (
                proptest::sample::select(vec![1u8, 2, 7, 0xFE]),
                proptest::sample::select(vec![
                    0x01u8, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x10, 0x55, 0x82, 0x83, 0x8A,
                    0x92, 0x93, 0x9A, 0x00, 0xFF,
                ]),
                proptest::collection::vec(proptest::num::u8::ANY, 0..24),
            ),
            1..12,
        ),
    ) {
        let mut emu = bus(&[]);
        for (id, instruction, params) in program {
            for reply in emu.handle(Parsed::Packet(Instruction { id, instruction, params })) {
                let n = reply.bytes.len();
                proptest::prop_assert!(n >= 11, "{:?}", reply.bytes);
                proptest::prop_assert_eq!(&reply.bytes[..4], &[0xFF, 0xFF, 0xFD, 0x00]);
                let crc = dynamixel2::checksum::calculate_checksum(0, &reply.bytes[..n - 2]);
                proptest::prop_assert_eq!(crc.to_le_bytes(), [reply.bytes[n - 2], reply.bytes[n - 1]]);
                proptest::prop_assert!(reply.delay_s >= 0.0 && reply.delay_s < 0.01);
            }
            for s in &emu.servos {
                proptest::prop_assert!(s.id() <= 252);
            }
        }
    }
}

/// A Write of `data` at `address` to `id`, as the host puts it on the wire.
fn write_packet(id: u8, address: u16, data: &[u8]) -> Vec<u8> {
    let mut params = address.to_le_bytes().to_vec();
    params.extend_from_slice(data);
    crate::rig::dynamixel::status::encode(id, instruction_id::WRITE, &params)
}

#[test]
fn goals_that_waited_in_the_pty_while_the_emulator_slept_feed_the_watchdog() {
    let mut emu = bus(&[]);
    let mut parser = Parser::default();
    let arm = [
        write_packet(1, addr::TORQUE_ENABLE, &[1]),
        write_packet(1, addr::BUS_WATCHDOG, &[5]), // 100 ms
    ]
    .concat();
    emu.take_in(&mut parser, &arm);
    // The emulator is descheduled for 150 ms; the host's goal came on time and waited.
    std::thread::sleep(Duration::from_millis(150));
    emu.take_in(
        &mut parser,
        &write_packet(1, addr::GOAL_POSITION, &2100i32.to_le_bytes()),
    );
    assert_eq!(
        emu.servos[0].watchdog(),
        5,
        "a goal that was read is a goal heard"
    );
    // Nothing for longer than the watchdog allows, and it trips.
    std::thread::sleep(Duration::from_millis(150));
    emu.take_in(&mut parser, &[]);
    assert_eq!(emu.servos[0].watchdog(), -1);
}
