//! Bytes off a serial line into lines: CR, LF or CR LF end a line, empty lines are skipped,
//! and garbage — bytes that are not UTF-8, or a run longer than any line of the protocol —
//! comes out as one error instead of being glued to the next good line.

use crate::protocol::MAX_LINE;

/// A line, or the garbage that stood where one should have been.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Framed {
    /// A line without its ending.
    Line(String),
    /// Bytes that make no line (shown lossily, cut to `MAX_LINE`).
    Garbage(String),
}

/// Accumulates bytes and hands out whole lines.
#[derive(Debug, Default)]
pub struct Lines {
    buf: Vec<u8>,
    /// Inside an over-long run: drop bytes until the next line end.
    skipping: bool,
}

impl Lines {
    /// Adds bytes read from the port.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Drops everything buffered (after a reconnect, or to drain a banner).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.skipping = false;
    }

    /// Whether a partial line waits.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// The next whole line (or garbage), if one is buffered.
    pub fn next_framed(&mut self) -> Option<Framed> {
        loop {
            let Some(end) = self.buf.iter().position(|&b| b == b'\n' || b == b'\r') else {
                if self.buf.len() > MAX_LINE {
                    // A run with no line end: garbage, reported once, then skipped to the end.
                    let shown = lossy(&self.buf);
                    self.buf.clear();
                    let first = !self.skipping;
                    self.skipping = true;
                    if first {
                        return Some(Framed::Garbage(shown));
                    }
                }
                return None;
            };
            let raw: Vec<u8> = self.buf.drain(..=end).take(end).collect();
            if std::mem::take(&mut self.skipping) || raw.is_empty() {
                continue;
            }
            if raw.len() > MAX_LINE {
                return Some(Framed::Garbage(lossy(&raw)));
            }
            return Some(match String::from_utf8(raw) {
                Ok(s) if s.chars().all(|c| !c.is_control()) => Framed::Line(s),
                Ok(s) => Framed::Garbage(lossy(s.as_bytes())),
                Err(e) => Framed::Garbage(lossy(e.as_bytes())),
            });
        }
    }
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(&b[..b.len().min(MAX_LINE)]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(l: &mut Lines) -> Vec<Framed> {
        std::iter::from_fn(|| l.next_framed()).collect()
    }

    #[test]
    fn cr_lf_and_bare_endings_split_lines_and_partial_lines_wait() {
        let mut l = Lines::default();
        l.push(b"n,1,2\r\nd\r\nb,5.0");
        assert_eq!(
            all(&mut l),
            [Framed::Line("n,1,2".into()), Framed::Line("d".into())]
        );
        assert!(!l.is_empty());
        l.push(b"2\nH\rE\n");
        assert_eq!(
            all(&mut l),
            [
                Framed::Line("b,5.02".into()),
                Framed::Line("H".into()),
                Framed::Line("E".into())
            ]
        );
        assert!(l.is_empty());
    }

    #[test]
    fn garbage_is_one_error_and_the_next_line_is_clean() {
        let mut l = Lines::default();
        l.push(&[0xff, 0xfe, b'n', b'\r', b'\n', b'd', b'\n']);
        let out = all(&mut l);
        assert!(matches!(out[0], Framed::Garbage(_)), "{out:?}");
        assert_eq!(out[1], Framed::Line("d".into()));
        // A long run without an ending: reported once, skipped to its end.
        l.push(&[b'x'; 300]);
        assert!(matches!(l.next_framed(), Some(Framed::Garbage(_))));
        l.push(&[b'x'; 300]);
        assert_eq!(l.next_framed(), None);
        l.push(b"xx\r\nh,1,2\r\n");
        assert_eq!(all(&mut l), [Framed::Line("h,1,2".into())]);
        // Control characters inside a line.
        l.push(b"n,1\x07,2\n");
        assert!(matches!(l.next_framed(), Some(Framed::Garbage(_))));
    }

    use proptest::prelude::*;

    proptest! {
        // Seeded: every run draws the same cases; a failure shrinks to a small one.
        #![proptest_config(ProptestConfig {
            cases: 4000,
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Whatever bytes come, in whatever slices a serial port delivers them: no panic, every
        /// line bounded and clean, every parser total over it, and a good reply after a line
        /// end comes out whole.
        #[test]
        fn any_bytes_never_panic_and_never_hide_a_good_line(
            noise in proptest::collection::vec(any::<u8>(), 0..400),
            cuts in proptest::collection::vec(1usize..64, 0..32),
        ) {
            let mut l = Lines::default();
            let mut rest = &noise[..];
            let mut cuts = cuts.into_iter().cycle();
            while !rest.is_empty() {
                let k = cuts.next().unwrap_or(rest.len()).min(rest.len());
                l.push(&rest[..k]);
                rest = &rest[k..];
                while let Some(f) = l.next_framed() {
                    if let Framed::Line(s) = f {
                        prop_assert!(s.len() <= MAX_LINE && !s.contains(['\r', '\n']));
                        let _ = crate::protocol::Command::parse(&s);
                        let _ = crate::protocol::Command::ReadProximity.parse_reply(&s);
                    }
                }
            }
            l.push(b"\nn,1,2,3,4,5,6,7,8\r\n");
            let lines: Vec<Framed> = all(&mut l);
            prop_assert_eq!(
                lines.last(),
                Some(&Framed::Line("n,1,2,3,4,5,6,7,8".into()))
            );
        }

        /// Every command's reply parser and the command parser are total over any text.
        #[test]
        fn the_protocol_parsers_are_total_over_any_text(
            chars in proptest::collection::vec(any::<char>(), 0..80),
        ) {
            use crate::protocol::Command;
            let s: String = chars.into_iter().collect();
            let _ = Command::parse(&s);
            for c in Command::EACH {
                let _ = c.parse_reply(&s);
                // And a reply that is the command's own letter with garbage after it.
                let _ = c.parse_reply(&format!("{},{s}", c.reply_letter()));
            }
        }
    }
}
