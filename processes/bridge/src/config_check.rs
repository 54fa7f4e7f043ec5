//! `somnav-bridge --check-config FILE`: a user's Zenoh config read by Zenoh itself, as the
//! bridge will open it, before the graph starts — so `somnav check` refuses json5 that Zenoh
//! refuses, and can tell whether the config lets strangers in. Prints one JSON line:
//! `{"listen": [...], "connect": [...], "mtls": bool, "usrpwd": bool}`, or the error (exit 2).

use std::path::Path;
use std::process::ExitCode;

/// Reads `file` as the bridge would and prints what `somnav check` judges it by.
pub fn run(file: &Path) -> ExitCode {
    match summary(file) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(2)
        }
    }
}

/// The endpoints (each mode's, flattened), whether TLS checks the peer's certificate
/// (`enable_mtls`), whether user-password authentication is on and whether it scouts by
/// multicast.
fn summary(file: &Path) -> Result<serde_json::Value, String> {
    // Zenoh's message, without the place in Zenoh's source it appends.
    let c = zenoh::Config::from_file(file).map_err(|e| {
        let text = e.to_string();
        text.split(" at /")
            .next()
            .unwrap_or(&text)
            .trim_end_matches('.')
            .to_string()
    })?;
    let json = |key: &str| -> serde_json::Value {
        c.get_json(key)
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or(serde_json::Value::Null)
    };
    let endpoints = |key: &str| -> Vec<String> {
        let mut out = Vec::new();
        flatten(&json(key), &mut out);
        out
    };
    Ok(serde_json::json!({
        "listen": endpoints("listen/endpoints"),
        "connect": endpoints("connect/endpoints"),
        "mtls": json("transport/link/tls/enable_mtls") == serde_json::Value::Bool(true),
        "usrpwd": !json("transport/auth/usrpwd/user").is_null(),
        // Zenoh scouts by multicast unless the file says not to.
        "multicast": json("scouting/multicast/enabled") != serde_json::Value::Bool(false),
    }))
}

/// The strings of a value: a list, or a mode-dependent table of lists (`{ peer: [...] }`).
fn flatten(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| flatten(x, out)),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> std::path::PathBuf {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let f = std::env::temp_dir().join(format!(
            "somnav-zcheck-{}-{}.json5",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::write(&f, text).unwrap();
        f
    }

    #[test]
    fn a_zenoh_config_is_read_by_zenoh_and_summed_up() {
        let s = summary(&file(
            r#"{ mode: "peer", listen: { endpoints: ["tcp/0.0.0.0:7447"] },
                 connect: { endpoints: { peer: ["tls/10.0.0.2:7447"] } },
                 transport: { auth: { usrpwd: { user: "robot", password: "x" } } } }"#,
        ))
        .unwrap();
        assert_eq!(s["listen"], serde_json::json!(["tcp/0.0.0.0:7447"]));
        assert_eq!(s["connect"], serde_json::json!(["tls/10.0.0.2:7447"]));
        assert_eq!(
            (s["mtls"].clone(), s["usrpwd"].clone()),
            (false.into(), true.into())
        );
        let s = summary(&file(
            r#"{ listen: { endpoints: ["tls/0.0.0.0:7447"] },
                 transport: { link: { tls: { enable_mtls: true } } } }"#,
        ))
        .unwrap();
        assert_eq!(
            (s["mtls"].clone(), s["usrpwd"].clone()),
            (true.into(), false.into())
        );
        // Multicast scouting: on unless the file turns it off.
        assert_eq!(s["multicast"], true);
        let s = summary(&file(r#"{ scouting: { multicast: { enabled: false } } }"#)).unwrap();
        assert_eq!(s["multicast"], false);
    }

    #[test]
    fn json5_zenoh_refuses_is_refused_with_its_reason() {
        for bad in ["{ mode: ", "{ mode: \"king\" }", "{ no_such_key: 1 }"] {
            assert!(summary(&file(bad)).is_err(), "{bad}");
        }
    }
}
