//! The lab's keys for a graph on several hosts (`somnav keys init`): a certificate authority
//! of the lab's own and, for each host, a certificate it signed and its key. The bridges use
//! them for Zenoh's TLS with mutual authentication, so only a host holding a certificate of
//! the lab's CA joins the graph — no Zenoh json5 written by hand.
//!
//! The folder `DIR` holds the CA (`ca.pem`, `ca.key`: the key stays on the machine that made
//! it) and one folder per host, `DIR/<host>/` (`ca.pem`, `cert.pem`, `key.pem`): the folder
//! copied to that host, to the same path. Folders are 0700, keys 0600; a folder another user
//! owns or may write (or a link) is refused for making keys and for using them, and a key
//! others can read, or a file others may replace, is refused ([`check_host`]).

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The CA's certificate in `DIR` and in each host's folder.
pub const CA_CERT: &str = "ca.pem";
/// The CA's private key, in `DIR` only.
pub const CA_KEY: &str = "ca.key";
/// A host's certificate in its folder.
pub const CERT: &str = "cert.pem";
/// A host's private key in its folder.
pub const KEY: &str = "key.pem";
/// How long the certificates are valid, in years from the start of the year they are made.
const YEARS: i32 = 10;
/// The largest PEM file read (a certificate or key is a few hundred bytes).
const MAX_PEM: u64 = 64 * 1024;

/// The files of one host's TLS, as its bridge's Zenoh config names them.
#[derive(Debug, Clone, PartialEq)]
pub struct HostKeys {
    /// The lab CA's certificate: the only issuer a peer's certificate is accepted from.
    pub ca: PathBuf,
    /// The host's certificate (it is both the server's and the client's of mutual TLS).
    pub cert: PathBuf,
    /// Its private key.
    pub key: PathBuf,
}

impl HostKeys {
    /// The files of `host` under the keys folder `dir` (`DIR/<host>/…`).
    pub fn of(dir: &Path, host: &str) -> HostKeys {
        let d = dir.join(host);
        HostKeys {
            ca: d.join(CA_CERT),
            cert: d.join(CERT),
            key: d.join(KEY),
        }
    }
}

/// What [`init`] made: the folder and, per host, the names its certificate is valid for.
#[derive(Debug)]
pub struct Made {
    /// The keys folder.
    pub dir: PathBuf,
    /// Each host and the names (DNS names and IP addresses) in its certificate.
    pub hosts: Vec<(String, Vec<String>)>,
}

/// Makes the lab's CA and a certificate and key for each of `hosts` in `dir` (created 0700).
/// Each certificate is valid for its host's name, `localhost`, `127.0.0.1` and `::1`, and the
/// names in `addresses` (`(host, name)`: the addresses the other hosts dial it at). Refuses a
/// `dir` that holds a CA already: a lab's CA is never overwritten.
pub fn init(dir: &Path, hosts: &[String], addresses: &[(String, String)]) -> Result<Made, String> {
    if hosts.is_empty() {
        return Err("--hosts: name the hosts, e.g. --hosts robot,learner".into());
    }
    for h in hosts {
        somnav_node::port::graph_name(h).map_err(|_| {
            format!("--hosts: '{h}' is no host name; use 1-64 letters, digits, '-' or '_'")
        })?;
    }
    for (i, h) in hosts.iter().enumerate() {
        if hosts[..i].contains(h) {
            return Err(format!("--hosts: '{h}' is named twice"));
        }
    }
    for (h, a) in addresses {
        if !hosts.contains(h) {
            return Err(format!(
                "--address {h}={a}: '{h}' is not one of --hosts ({})",
                hosts.join(", ")
            ));
        }
        if !crate::hosts::address(a) && bare(a).parse::<std::net::Ipv6Addr>().is_err() {
            return Err(format!(
                "--address {h}={a}: '{a}' is no address; a host name, an IPv4 or an IPv6 address"
            ));
        }
    }
    if dir.join(CA_KEY).exists() || dir.join(CA_CERT).exists() {
        return Err(format!(
            "{} holds a lab CA already ({CA_CERT}); a CA is never overwritten: give another \
             folder, or remove this one to make the lab's keys anew",
            dir.display()
        ));
    }
    trusted(dir)?;
    private_dir(dir)?;
    let (ca_params, ca_key) = authority(dir)?;
    let ca_cert = ca_params
        .self_signed(&ca_key)
        .map_err(|e| format!("cannot make the lab's CA: {e}"))?;
    write_new(&dir.join(CA_CERT), ca_cert.pem().as_bytes(), 0o644)?;
    write_new(&dir.join(CA_KEY), ca_key.serialize_pem().as_bytes(), 0o600)?;
    let issuer = Issuer::new(ca_params, ca_key);
    let mut made = Vec::new();
    for host in hosts {
        let mut names = vec![
            host.clone(),
            "localhost".into(),
            "127.0.0.1".into(),
            "::1".into(),
        ];
        for (h, a) in addresses {
            if h == host && !names.iter().any(|n| n == bare(a)) {
                names.push(bare(a).to_string());
            }
        }
        let key = KeyPair::generate().map_err(|e| format!("cannot make {host}'s key: {e}"))?;
        let cert = host_params(host, &names)?
            .signed_by(&key, &issuer)
            .map_err(|e| format!("cannot sign {host}'s certificate: {e}"))?;
        let files = HostKeys::of(dir, host);
        trusted(&dir.join(host))?;
        private_dir(&dir.join(host))?;
        write_new(&files.ca, ca_cert.pem().as_bytes(), 0o644)?;
        write_new(&files.cert, cert.pem().as_bytes(), 0o644)?;
        write_new(&files.key, key.serialize_pem().as_bytes(), 0o600)?;
        made.push((host.clone(), names));
    }
    Ok(Made {
        dir: dir.to_path_buf(),
        hosts: made,
    })
}

/// An address without the brackets of an IPv6 one (`[::1]` is `::1` in a certificate).
fn bare(a: &str) -> &str {
    a.strip_prefix('[')
        .and_then(|a| a.strip_suffix(']'))
        .unwrap_or(a)
}

/// The CA's parameters (a CA that signs host certificates only: path length 0) and its key.
fn authority(dir: &Path) -> Result<(CertificateParams, KeyPair), String> {
    let key = KeyPair::generate().map_err(|e| format!("cannot make the CA's key: {e}"))?;
    let mut p = CertificateParams::new(Vec::<String>::new())
        .map_err(|e| format!("cannot make the lab's CA: {e}"))?;
    let label = dir
        .file_name()
        .map_or_else(|| "lab".into(), |n| n.to_string_lossy().into_owned());
    p.distinguished_name
        .push(DnType::CommonName, format!("somnav lab CA ({label})"));
    p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut p);
    Ok((p, key))
}

/// A host's certificate parameters: its name as common name, `names` as subject alternative
/// names, for both ends of a TLS link (mutual authentication).
fn host_params(host: &str, names: &[String]) -> Result<CertificateParams, String> {
    let mut p = CertificateParams::new(names.to_vec())
        .map_err(|e| format!("cannot make {host}'s certificate: {e}"))?;
    p.distinguished_name.push(DnType::CommonName, host);
    p.is_ca = IsCa::ExplicitNoCa;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    validity(&mut p);
    Ok(p)
}

/// Valid from the start of this year for [`YEARS`] years.
fn validity(p: &mut CertificateParams) {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    // The year is all a certificate's validity needs here (the days are of no account).
    let year = 1970 + (secs / 31_556_952) as i32;
    p.not_before = rcgen::date_time_ymd(year, 1, 1);
    p.not_after = rcgen::date_time_ymd(year + YEARS, 1, 1);
}

/// Refuses a keys folder another user could swap files in — one they own or may write, a
/// link, or one below such a folder — as ssh refuses such a `~/.ssh`: whoever can replace
/// `ca.pem` there decides who joins the graph.
fn trusted(dir: &Path) -> Result<(), String> {
    let refusal = somnav_node::shared_dir::path_refusal(dir)
        .map_err(|e| format!("cannot look at {} ({e})", dir.display()))?;
    match refusal {
        None => Ok(()),
        Some((at, why)) => Err(format!(
            "{} is no place for the lab's keys: {} is not safe, {why}; keep the keys in a              folder of your own that only you may write (e.g. ~/somnav-keys)",
            dir.display(),
            at.display()
        )),
    }
}

/// Creates `dir` (and its parents) with mode 0700 for the folder itself; an existing one is
/// kept as it is.
fn private_dir(dir: &Path) -> Result<(), String> {
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| format!("cannot create {} ({e})", dir.display()))
}

/// Writes a new file with `mode` (never over an existing one, never through a symlink).
fn write_new(path: &Path, bytes: &[u8], mode: u32) -> Result<(), String> {
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .map_err(|e| format!("cannot write {} ({e})", path.display()))
}

/// Checks the keys of `host` under `dir` before its bridge uses them: their folder one no
/// other user may write ([`trusted`]); each file there a regular file of PEM text (not a
/// link) that no other user owns or may write; the key the user's own and readable by
/// nobody else.
pub fn check_host(dir: &Path, host: &str) -> Result<HostKeys, String> {
    let files = HostKeys::of(dir, host);
    let fix = format!(
        "make the lab's keys with `somnav keys init {} --hosts {host},…` and copy {} to this \
         machine",
        dir.display(),
        dir.join(host).display()
    );
    trusted(&dir.join(host))?;
    for (file, label, private) in [
        (&files.ca, "CERTIFICATE", false),
        (&files.cert, "CERTIFICATE", false),
        (&files.key, "PRIVATE KEY", true),
    ] {
        let meta = std::fs::symlink_metadata(file)
            .map_err(|e| format!("{}: {e}; {fix}", file.display()))?;
        if !meta.is_file() || meta.len() > MAX_PEM {
            return Err(format!(
                "{} is no PEM file (not a regular file of at most {MAX_PEM} bytes: a link is \
                 not taken either); {fix}",
                file.display()
            ));
        }
        // Whoever may replace the CA or a certificate, or read the key, decides who joins.
        if let Some(why) = somnav_node::shared_dir::file_refusal(file, private)
            .map_err(|e| format!("{}: {e}; {fix}", file.display()))?
        {
            return Err(why);
        }
        let text = std::fs::read_to_string(file)
            .map_err(|e| format!("cannot read {} ({e}); {fix}", file.display()))?;
        if !text.contains(&format!("-----BEGIN {label}-----")) {
            return Err(format!(
                "{} holds no {} in PEM; {fix}",
                file.display(),
                label.to_lowercase()
            ));
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests;
