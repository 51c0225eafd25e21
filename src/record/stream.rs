//! Opening a rerun stream for a [`RecordTarget`] and closing it so that a file
//! target is complete (footer written, flushed) before it gets its final name.

use super::RecordTarget;
use crate::error::{Error, Result};
use crate::io;
use rerun::{RecordingStream, RecordingStreamBuilder};
use std::path::{Path, PathBuf};

/// A live recording stream plus, for a file target, where the file is being
/// written and where it goes when complete.
pub(crate) struct Sink {
    pub(crate) rec: RecordingStream,
    /// `(temporary path, final path)` for a file target.
    file: Option<(PathBuf, PathBuf)>,
    /// What the stream goes to, for error messages.
    label: String,
}

/// A recording error, naming where the recording goes.
pub(crate) fn rec_err(label: &str, err: impl std::fmt::Display) -> Error {
    Error::Runtime(format!("recording {label}: {err}"))
}

/// How long finishing a recording file may take: what is still buffered at
/// the end (the writer streams during the run) takes well under a second.
const FILE_FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

/// The label used in error messages for a target.
fn target_label(target: &RecordTarget) -> String {
    match target {
        RecordTarget::Off => "off".into(),
        RecordTarget::File(p) => p.display().to_string(),
        RecordTarget::Spawn => "spawned viewer".into(),
        RecordTarget::Connect(None) => format!("viewer at {}", rerun::DEFAULT_CONNECT_URL),
        RecordTarget::Connect(Some(url)) if url.is_empty() => {
            format!("viewer at {}", rerun::DEFAULT_CONNECT_URL)
        }
        RecordTarget::Connect(Some(url)) => format!("viewer at {url}"),
    }
}

impl Sink {
    /// Open a stream for `target`; `None` for [`RecordTarget::Off`].
    ///
    /// A file target is written to [`io::temp_path`] and renamed by
    /// [`Sink::finish`]. A spawned viewer is bound to 127.0.0.1.
    pub(crate) fn open(
        app_id: &'static str,
        recording_name: &str,
        target: &RecordTarget,
    ) -> Result<Option<Sink>> {
        let label = target_label(target);
        let builder = RecordingStreamBuilder::new(app_id)
            .recording_name(recording_name)
            // The user asked for a recording: ignore a stray `RERUN=off`.
            .enabled(true);
        let (rec, file) = match target {
            RecordTarget::Off => return Ok(None),
            RecordTarget::File(path) => {
                if path.as_os_str().is_empty() {
                    return Err(Error::Runtime("recording: empty .rrd path".into()));
                }
                io::ensure_parent(path)?;
                let temp = io::temp_path(path);
                let rec = builder.save(&temp).map_err(|e| rec_err(&label, e))?;
                (rec, Some((temp, path.clone())))
            }
            RecordTarget::Spawn => {
                let opts = rerun::SpawnOptions {
                    extra_args: vec!["--bind".into(), "127.0.0.1".into()],
                    ..Default::default()
                };
                let rec = builder.spawn_opts(&opts).map_err(|e| {
                    rec_err(
                        &label,
                        format!(
                            "{e} (the viewer comes from `pip install \"rerun-sdk==0.36.*\"`, \
                             and `rerun` must be on PATH)"
                        ),
                    )
                })?;
                (rec, None)
            }
            RecordTarget::Connect(url) => {
                let url = match url.as_deref() {
                    None | Some("") => rerun::DEFAULT_CONNECT_URL.to_owned(),
                    Some(u) => u.to_owned(),
                };
                // A malformed URL is bad input (exit 2); a viewer that is
                // not there is a run-time failure.
                check_viewer_listening(&url, &label)?;
                let rec = builder.connect_grpc_opts(url.clone()).map_err(|e| {
                    crate::Error::arg(
                        "--connect",
                        &url,
                        format!("a viewer URL such as {} ({e})", rerun::DEFAULT_CONNECT_URL),
                    )
                })?;
                (rec, None)
            }
        };
        // Only our own timelines (`sim_time`, `tick`, `epoch`): no wall-clock
        // `log_time` / `log_tick` columns on rows logged with `log`.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        Ok(Some(Sink { rec, file, label }))
    }

    /// The label for error messages.
    pub(crate) fn label(&self) -> &str {
        &self.label
    }

    /// The temporary file being written (file targets only).
    pub(crate) fn temp_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|(t, _)| t.as_path())
    }

    /// Flush everything, finalise the file (footer), close it, and rename it to
    /// its final name. For live targets, flush (bounded wait) and disconnect.
    pub(crate) fn finish(self) -> Result<()> {
        let Sink { rec, file, label } = self;
        match file {
            Some((temp, path)) => {
                // Bounded: when the file writer dies on a write error (a
                // full disk), the SDK's flush can wait for it forever.
                let flushed = rec.flush_with_timeout(FILE_FLUSH_TIMEOUT);
                if let Err(e) = flushed {
                    let _ = std::fs::remove_file(&temp);
                    // Its drop would wait on the same dead writer.
                    std::mem::forget(rec);
                    return Err(rec_err(
                        &label,
                        format!("{e} (is the disk full?); an earlier file there is kept"),
                    ));
                }
                // Writes the footer and closes the file (FileSink defers its
                // finalisation to shutdown).
                rec.finalize_deferred_sinks();
                drop(rec);
                // The file writer only logs a failure at its end (a full
                // disk, say), so the file itself must show it is complete.
                match check_complete(&temp, &label) {
                    // Stopped by Ctrl-C, the recording is complete as far
                    // as the run went, but must not replace a whole one.
                    Ok(()) => io::commit_temp(&temp, &io::name_for_outcome(&path)),
                    Err(e) => {
                        let _ = std::fs::remove_file(&temp);
                        Err(e)
                    }
                }
            }
            None => {
                // A viewer that went away must not hang the run: after a
                // failed flush the stream is not dropped, as its drop would
                // wait for the sender thread, itself stuck on the viewer
                // (the process ends soon after; the OS reclaims it).
                match rec.flush_with_timeout(std::time::Duration::from_secs(10)) {
                    Ok(()) => Ok(()),
                    Err(e) => {
                        std::mem::forget(rec);
                        Err(rec_err(
                            &label,
                            format!("{e} (is the viewer still running?)"),
                        ))
                    }
                }
            }
        }
    }
}

/// Whether the recording at `temp` was written to its end: an `.rrd` ends
/// with the stream footer that the file writer writes last.
fn check_complete(temp: &Path, label: &str) -> Result<()> {
    use rerun::external::re_log_encoding::{Decodable, StreamFooter};
    use std::io::{Read, Seek, SeekFrom};
    let size = StreamFooter::ENCODED_SIZE_BYTES;
    let tail = std::fs::File::open(temp).and_then(|mut f| {
        let len = f.metadata()?.len();
        let mut tail = vec![0u8; size.min(len as usize)];
        f.seek(SeekFrom::Start(len.saturating_sub(size as u64)))?;
        f.read_exact(&mut tail)?;
        Ok(tail)
    });
    match tail {
        Ok(tail) if StreamFooter::from_rrd_bytes(&tail).is_ok() => Ok(()),
        Ok(_) => Err(rec_err(
            label,
            "the recording was not written to its end (is the disk full?); an earlier \
             file there is kept",
        )),
        Err(e) => Err(rec_err(label, format!("the temporary recording file: {e}"))),
    }
}

/// Refuse at once a viewer URL (`rerun+http://HOST:PORT/proxy`) where
/// nothing listens, rather than run the whole simulation into a stream that
/// waits for it. A URL this cannot read is left to the SDK to judge.
fn check_viewer_listening(url: &str, label: &str) -> Result<()> {
    use std::net::{TcpStream, ToSocketAddrs};
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next().unwrap_or(rest);
    let Ok(addrs) = authority.to_socket_addrs() else {
        return Ok(());
    };
    let timeout = std::time::Duration::from_secs(2);
    if addrs
        .into_iter()
        .any(|a| TcpStream::connect_timeout(&a, timeout).is_ok())
    {
        Ok(())
    } else {
        Err(rec_err(
            label,
            format!(
                "no viewer is listening at {authority} (start one with `rerun`, or use \
                 --spawn or --rrd FILE)"
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A finished recording ends with its footer; one cut short (as a full
    /// disk leaves it) does not, and is refused.
    #[test]
    fn a_recording_cut_short_is_not_complete() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.rrd");
        let sink = Sink::open("test", "r", &RecordTarget::File(path.clone()))
            .unwrap()
            .unwrap();
        sink.rec
            .log("p", &rerun::Points3D::new([(0.0, 0.0, 0.0)]))
            .unwrap();
        sink.finish().unwrap();
        check_complete(&path, "r.rrd").unwrap();
        let bytes = std::fs::read(&path).unwrap();
        for cut in [1, 16, bytes.len() / 2] {
            std::fs::write(&path, &bytes[..bytes.len() - cut]).unwrap();
            let err = check_complete(&path, "r.rrd").unwrap_err().to_string();
            assert!(err.contains("not written to its end"), "cut {cut}: {err}");
        }
    }
}
