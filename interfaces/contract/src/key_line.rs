//! The line of a config key named by its dotted path (`processes.motor.backoff_ms`), for the
//! refusals of a value that parses but is out of range (in a graph config or an experiment
//! file): those are checked on the parsed value, which keeps no place, and said as `<path> =
//! <value> …`. Found by reading the TOML text as a person would: the key in its table's
//! `[header]` section, or dotted at the top.

/// The 1-based line where the key `path` is written in `src`, if it can be found.
pub fn key_line(src: &str, path: &str) -> Option<usize> {
    let parts: Vec<&str> = path.split('.').collect();
    // The key itself, else the key of the inline table that holds it (`kohonen = { rows =
    // 0 }`), in its `[table]` section: the longest table first.
    for len in (1..=parts.len()).rev() {
        for split in (0..len).rev() {
            let (table, key) = (parts[..split].join("."), parts[split..len].join("."));
            if let Some(l) = in_section(src, &table, &key) {
                return Some(l);
            }
        }
    }
    // Not written itself (a default, checked against a key that is): its table's header.
    (1..=parts.len())
        .rev()
        .find_map(|len| header_line(src, &parts[..len].join(".")))
}

/// The line of the `[table]` header.
fn header_line(src: &str, table: &str) -> Option<usize> {
    src.lines()
        .position(|l| {
            let t = l.trim();
            t.starts_with('[') && t.trim_start_matches('[').split(']').next() == Some(table)
        })
        .map(|i| i + 1)
}

/// The path of the key a refusal names at its start (`robot.radius = 0.1 …`,
/// `khepera.port = "/dev/null": …`), if it starts with one.
pub fn key_of(message: &str) -> Option<&str> {
    // A table named as its header (`[processes.logr]: no such process`).
    if let Some(rest) = message.strip_prefix('[') {
        return rest
            .split_once(']')
            .map(|(t, _)| t)
            .filter(|t| !t.contains(' '));
    }
    let end = message.find([' ', ':'])?;
    let key = &message[..end];
    let is_key = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
    // A dotted path says itself; a single word only as `word = …` or `word: …`.
    let said = key.contains('.') || message[end..].trim_start().starts_with(['=', ':']);
    (is_key && said).then_some(key)
}

/// The line of `key = …` in the section of `[table]` (the top of the file for ""), before
/// the next header.
fn in_section(src: &str, table: &str, key: &str) -> Option<usize> {
    let mut inside = table.is_empty();
    for (i, line) in src.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            let name = t.trim_start_matches('[').split(']').next().unwrap_or("");
            inside = !table.is_empty() && name.trim() == table;
            continue;
        }
        if inside
            && let Some(rest) = t.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "world = \"w.toml\"\nrate_hz = 0\n\n[processes.motor]\n\
                       backoff_ms = 9\n[robot]\nradius = 0.1\n[khepera]\nport = \"/dev/null\"\n\
                       [zenoh]\nsensory_map.kohonen.rows = 0\n";

    #[test]
    fn a_key_is_found_in_its_section_or_dotted_at_the_top() {
        assert_eq!(key_line(SRC, "rate_hz"), Some(2));
        assert_eq!(key_line(SRC, "processes.motor.backoff_ms"), Some(5));
        assert_eq!(key_line(SRC, "robot.radius"), Some(7));
        assert_eq!(key_line(SRC, "khepera.port"), Some(9));
        // Dotted inside another table's section: that table's key, not the top's.
        assert_eq!(key_line(SRC, "zenoh.sensory_map.kohonen.rows"), Some(11));
        assert_eq!(key_line(SRC, "sensory_map.kohonen.rows"), None);
        // Not written (a default out of range, or another table's key).
        assert_eq!(key_line(SRC, "robot.port"), Some(6));
        assert_eq!(key_line(SRC, "radius"), None);
        // In an inline table: the line of the key that holds it.
        let inline = "[sensory_map]\nkohonen = { rows = 100, cols = 100 }\n";
        assert_eq!(key_line(inline, "sensory_map.kohonen.rows"), Some(2));
    }

    #[test]
    fn a_refusal_names_its_key_first() {
        assert_eq!(key_of("rate_hz = 0 is out of range"), Some("rate_hz"));
        assert_eq!(
            key_of("khepera.port = \"/dev/null\": it is a character device"),
            Some("khepera.port")
        );
        assert_eq!(key_of("khepera.port: no such file"), Some("khepera.port"));
        assert_eq!(
            key_of("sensory_map.kohonen.rows and cols must be >= 1"),
            Some("sensory_map.kohonen.rows")
        );
        assert_eq!(key_of("at most 512 neurons"), None);
        assert_eq!(
            key_of("[processes.logr]: no such process"),
            Some("processes.logr")
        );
        assert_eq!(key_line("[processes.logr]\n", "processes.logr"), Some(1));
        assert_eq!(
            key_line("x = 1\n[processes.logr]\n", "processes.logr.any"),
            Some(2)
        );
    }
}
