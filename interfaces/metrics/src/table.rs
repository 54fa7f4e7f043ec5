//! `metrics.csv`, written with the `csv` crate so a condition name with a comma, a quote or a
//! newline stays one field. One row per step, numbered by the graph's own step; steps a reader
//! did not see are not rows but one explicit gap row each run of them (its `missing` column
//! says how many steps from `step` on are absent), so no row is ever renumbered.

use crate::window::Means;
use std::io::{self, Write};

/// The columns of `metrics.csv`.
pub const CSV_HEADER: [&str; 9] = [
    "step",
    "collisions_100",
    "reward_mean_100",
    "clustering_error_100",
    "forward_frac_100",
    "map_size",
    "condition",
    "seed",
    "missing",
];

/// The columns of a fleet's `metrics.csv` (`[[fleet]]`): a `robot` column before
/// `missing`, each row one robot's step, and the pooled rows of all robots (`robot = all`).
/// A table of one robot keeps [`CSV_HEADER`], byte for byte.
pub const FLEET_HEADER: [&str; 10] = {
    let mut h = [""; 10];
    let mut i = 0;
    while i < 8 {
        h[i] = CSV_HEADER[i];
        i += 1;
    }
    h[8] = "robot";
    h[9] = CSV_HEADER[8];
    h
};

/// Whose rows they are: the condition (the graph's config, an experiment's condition), the
/// seed, and for a fleet's table the robot (`None` in a table of one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Label<'a> {
    /// The `condition` column.
    pub condition: &'a str,
    /// The `seed` column.
    pub seed: u64,
    /// The `robot` column of a fleet's table.
    pub robot: Option<&'a str>,
}

/// A writer of `metrics.csv` rows over any byte sink (a file, a buffer).
pub struct MetricsCsv<W: Write> {
    out: csv::Writer<W>,
    /// Whether it has the `robot` column ([`FLEET_HEADER`]).
    fleet: bool,
}

fn io(e: csv::Error) -> io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => io::Error::other(format!("{other:?}")),
    }
}

impl<W: Write> MetricsCsv<W> {
    /// Starts the table: writes the header, a fleet's ([`FLEET_HEADER`]) if `fleet`.
    pub fn new(out: W, fleet: bool) -> io::Result<MetricsCsv<W>> {
        let mut out = csv::Writer::from_writer(out);
        if fleet {
            out.write_record(FLEET_HEADER).map_err(io)?;
        } else {
            out.write_record(CSV_HEADER).map_err(io)?;
        }
        Ok(MetricsCsv { out, fleet })
    }

    /// Goes on writing rows after those already in the sink (no header).
    pub fn after(out: W, fleet: bool) -> MetricsCsv<W> {
        MetricsCsv {
            out: csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(out),
            fleet,
        }
    }

    /// The row of step `step` (its sliding means `m`).
    pub fn row(&mut self, step: u64, m: &Means, of: &Label) -> io::Result<()> {
        let cells = [
            step.to_string(),
            format!("{:.4}", m.collisions_100),
            format!("{:.6}", m.reward_mean_100),
            format!("{:.6}", m.clustering_error_100),
            format!("{:.4}", m.forward_frac_100),
            m.map_size.to_string(),
        ];
        self.write(&cells, of, "")
    }

    /// The gap row of steps `first..=last`, which are absent from the table.
    pub fn gap(&mut self, first: u64, last: u64, of: &Label) -> io::Result<()> {
        let n = last.saturating_sub(first) + 1;
        let cells = [
            first.to_string(),
            "".into(),
            "".into(),
            "".into(),
            "".into(),
            "".into(),
        ];
        self.write(&cells, of, &n.to_string())
    }

    /// One row: its six cells of numbers, its label and its `missing`.
    fn write(&mut self, cells: &[String; 6], of: &Label, missing: &str) -> io::Result<()> {
        let seed = of.seed.to_string();
        let label = [of.condition, seed.as_str()];
        let robot = self.fleet.then(|| of.robot.unwrap_or(""));
        let row = cells
            .iter()
            .map(String::as_str)
            .chain(label)
            .chain(robot)
            .chain([missing]);
        self.out.write_record(row).map_err(io)
    }

    /// Flushes the rows written so far into the sink.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// The sink, flushed.
    pub fn into_inner(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}

/// Where a `metrics.csv` cut by a crash can go on: the byte length of its whole lines, and the
/// last step they account for (a step row's, or a gap row's last absent step); `None` if it
/// holds no whole row of this format (then it is written afresh).
pub fn resume_point(text: &[u8]) -> Option<(usize, u64)> {
    let whole = text.iter().rposition(|&b| b == b'\n')? + 1;
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(&text[..whole]);
    let head = r.headers().ok()?;
    if head.iter().ne(CSV_HEADER) && head.iter().ne(FLEET_HEADER) {
        return None;
    }
    let columns = head.len();
    let mut last = None;
    for rec in r.records() {
        let rec = rec.ok()?;
        let step: u64 = rec.get(0)?.parse().ok()?;
        let missing: u64 = match rec.get(columns - 1)? {
            "" => 1,
            n => n.parse().ok()?,
        };
        last = Some(step + missing - 1);
    }
    Some((whole, last.unwrap_or(0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn means() -> Means {
        Means {
            collisions_100: 100.0,
            reward_mean_100: -1.0,
            clustering_error_100: 0.5,
            forward_frac_100: 0.0,
            map_size: 100.0,
        }
    }

    const C3: Label = Label {
        condition: "c",
        seed: 3,
        robot: None,
    };

    fn text(f: impl FnOnce(&mut MetricsCsv<Vec<u8>>)) -> String {
        let mut t = MetricsCsv::new(Vec::new(), false).unwrap();
        f(&mut t);
        String::from_utf8(t.into_inner().unwrap()).unwrap()
    }

    #[test]
    fn a_row_and_a_gap_row_worked_by_hand() {
        let s = text(|t| {
            t.row(7, &means(), &C3).unwrap();
            t.gap(8, 257, &C3).unwrap();
            t.row(258, &means(), &C3).unwrap();
        });
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], CSV_HEADER.join(","));
        assert_eq!(lines[1], "7,100.0000,-1.000000,0.500000,0.0000,100,c,3,");
        assert_eq!(lines[2], "8,,,,,,c,3,250");
        assert_eq!(lines[3], "258,100.0000,-1.000000,0.500000,0.0000,100,c,3,");
    }

    #[test]
    fn a_fleets_table_has_a_robot_column_before_missing() {
        let mut t = MetricsCsv::new(Vec::new(), true).unwrap();
        let a = Label {
            robot: Some("a"),
            ..C3
        };
        t.row(7, &means(), &a).unwrap();
        t.gap(
            8,
            9,
            &Label {
                robot: Some("all"),
                ..C3
            },
        )
        .unwrap();
        let s = String::from_utf8(t.into_inner().unwrap()).unwrap();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(
            lines[0],
            "step,collisions_100,reward_mean_100,clustering_error_100,forward_frac_100,\
             map_size,condition,seed,robot,missing"
        );
        assert_eq!(lines[1], "7,100.0000,-1.000000,0.500000,0.0000,100,c,3,a,");
        assert_eq!(lines[2], "8,,,,,,c,3,all,2");
        assert_eq!(resume_point(s.as_bytes()), Some((s.len(), 9)));
    }

    #[test]
    fn a_table_cut_mid_row_goes_on_after_its_last_whole_row() {
        let s = text(|t| {
            t.row(1, &means(), &C3).unwrap();
            t.gap(2, 9, &C3).unwrap();
            t.row(10, &means(), &C3).unwrap();
        });
        let whole = s.len();
        let cut = format!("{s}11,100.00");
        assert_eq!(resume_point(cut.as_bytes()), Some((whole, 10)));
        // Ending in a gap row: its last absent step.
        let g = text(|t| t.gap(1, 250, &C3).unwrap());
        assert_eq!(resume_point(g.as_bytes()), Some((g.len(), 250)));
        // Only the header: nothing accounted for yet; no whole line or another file: none.
        let h = text(|_| {});
        assert_eq!(resume_point(h.as_bytes()), Some((h.len(), 0)));
        assert_eq!(resume_point(b"step,coll"), None);
        assert_eq!(resume_point(b"a,b\n1,2\n"), None);
        // Rows written after one another read back as one table.
        let mut more = MetricsCsv::after(Vec::new(), false);
        more.row(11, &means(), &C3).unwrap();
        let tail = String::from_utf8(more.into_inner().unwrap()).unwrap();
        assert!(tail.starts_with("11,") && !tail.contains("step"), "{tail}");
    }

    #[test]
    fn a_condition_with_a_comma_a_quote_and_a_newline_stays_one_field() {
        let name = "a,b \"c\"\nd";
        let of = Label {
            condition: name,
            seed: 1,
            robot: None,
        };
        let s = text(|t| t.row(1, &means(), &of).unwrap());
        let mut r = csv::Reader::from_reader(s.as_bytes());
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].len(), CSV_HEADER.len());
        assert_eq!(&rows[0][6], name);
        assert_eq!(&rows[0][0], "1");
    }
}
