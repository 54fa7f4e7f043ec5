//! Arbitrary bytes off the serial line, cut into arbitrary reads: the framing never panics or
//! holds more than a line, and every line parses as a command and as the reply to each command
//! without a panic (the driver's and the emulator's side of the protocol).
#![no_main]

use libfuzzer_sys::fuzz_target;
use somnav_khepera::protocol::MAX_LINE;
use somnav_khepera::{Command, Framed, Lines};

fuzz_target!(|data: &[u8]| {
    // The first byte sets the size of the reads the bytes arrive in (1..=32).
    let Some((&cut, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(cut % 32) + 1;
    let mut lines = Lines::default();
    for part in bytes.chunks(chunk) {
        lines.push(part);
        while let Some(f) = lines.next_framed() {
            let (Framed::Line(l) | Framed::Garbage(l)) = f;
            assert!(l.len() <= 4 * MAX_LINE, "a framed line of {} bytes", l.len());
            if let Ok(c) = Command::parse(&l) {
                // What parses encodes back to a line that parses the same.
                assert_eq!(Command::parse(c.encode().trim_end_matches(['\r', '\n'])), Ok(c));
            }
            // Each line is also read as the reply to every command.
            for asked in &Command::EACH {
                if let Ok(r) = asked.parse_reply(&l) {
                    assert_eq!(asked.parse_reply(r.encode().trim_end_matches(['\r', '\n'])), Ok(r));
                }
            }
        }
    }
});
