//! Rerun's file sink keeps an index entry (the manifest of the RRD footer) in memory for every
//! chunk it writes, for the whole run (Rerun issue 12623): a logger that streams for hours
//! would grow without bound. So the logger streams its file without the footer, in flat
//! memory, and a clean stop rewrites the file once with it — what `rerun rrd optimize` adds —
//! so the stock `rerun rrd verify` passes and the viewer gets its random-access index. After a
//! kill -9 the footer-less stream is what is left: valid, every complete batch readable, and
//! `rerun rrd optimize` repairs it.

use rerun::external::re_build_info::CrateVersion;
use rerun::external::re_log_encoding::{DecoderApp, Encoder, EncodingOptions};
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

/// Rewrites the recording `path` (written without a footer) with its footer, atomically: the
/// new file goes to `.<name>.tmp` beside it and replaces it only when complete. Returns the
/// number of messages copied.
pub fn add_footer(path: &Path) -> Result<u64, String> {
    let fail = |what: &str, e: &dyn std::fmt::Display| {
        format!(
            "{}: cannot {what} ({e}); the recording is complete but has no footer: \
             `rerun rrd optimize {} -o FIXED.rrd` adds it",
            path.display(),
            path.display()
        )
    };
    let name = path
        .file_name()
        .map_or("run.rrd".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let input = std::fs::File::open(path).map_err(|e| fail("read it", &e))?;
    let output = std::fs::File::create(&tmp).map_err(|e| fail("create the copy", &e))?;
    let copy = || -> Result<u64, String> {
        let mut enc = Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            BufWriter::new(output),
        )
        .map_err(|e| fail("start the copy", &e))?;
        let mut n = 0;
        for msg in DecoderApp::decode_lazy(BufReader::new(input)) {
            let msg = msg.map_err(|e| fail("decode it", &e))?;
            enc.append(&msg).map_err(|e| fail("write the copy", &e))?;
            n += 1;
        }
        enc.finish().map_err(|e| fail("write the footer", &e))?;
        let mut w = enc.into_inner().map_err(|e| fail("finish the copy", &e))?;
        w.flush().map_err(|e| fail("flush the copy", &e))?;
        w.into_inner()
            .map_err(|e| fail("flush the copy", &e.into_error()))?
            .sync_all()
            .map_err(|e| fail("sync the copy", &e))?;
        Ok(n)
    };
    match copy() {
        Ok(n) => {
            std::fs::rename(&tmp, path).map_err(|e| fail("put the copy in place", &e))?;
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}
