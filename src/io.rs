//! Output files are written to a temporary name beside the target and renamed
//! only when complete, so an error or an interrupt never leaves a half-written
//! file under the final name (and never clobbers a good previous one).

use crate::error::{Error, Result};
use std::path::{Component, Path, PathBuf};

/// Where writing `path` lands: the file a symbolic link at `path` points
/// to (followed to its end), so that an output given as a link replaces the
/// file it names, not the link; `path` itself otherwise. The temporary file
/// goes beside this target, on its file system.
pub fn write_target(path: &Path) -> PathBuf {
    let mut target = path.to_path_buf();
    // Bounded like the OS's own resolution: a loop is left to the write.
    for _ in 0..40 {
        let is_link = std::fs::symlink_metadata(&target).is_ok_and(|m| m.file_type().is_symlink());
        let Some(next) = is_link.then(|| std::fs::read_link(&target).ok()).flatten() else {
            break;
        };
        target = match target.parent() {
            Some(dir) if next.is_relative() => dir.join(next),
            _ => next,
        };
    }
    target
}

/// The temporary name used while `path` is being written. Temporary files
/// of the same output that a killed process left behind are removed (see
/// `remove_abandoned`).
pub fn temp_path(path: &Path) -> PathBuf {
    let path = &write_target(path);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temp = path.with_file_name(framed(&name, ".", &partial_suffix()));
    remove_abandoned(&temp);
    temp
}

/// What a temporary name adds after the output's name (or stem): this
/// process's id, so that two processes writing one output do not collide.
fn partial_suffix() -> String {
    format!("{PARTIAL}{}", std::process::id())
}

/// The mark of a temporary name, before the process id.
const PARTIAL: &str = ".partial-";

/// How old an abandoned temporary file must be before it is removed: a
/// process on another machine sharing the directory is not seen in /proc.
const ABANDONED_AFTER: std::time::Duration = std::time::Duration::from_secs(600);

/// Remove the temporary files beside `temp` that differ from it only in
/// the process id, where that process no longer runs and the file was last
/// written over [`ABANDONED_AFTER`] ago: what a SIGKILL, which nothing can
/// catch, leaves of an output (Linux only; elsewhere nothing is removed).
fn remove_abandoned(temp: &Path) {
    if !cfg!(target_os = "linux") {
        return;
    }
    let own = partial_suffix();
    let (Some(dir), Some(name)) = (temp.parent(), temp.file_name()) else {
        return;
    };
    let name = name.to_string_lossy();
    let Some((head, tail)) = name.split_once(&own) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let other = entry.file_name().to_string_lossy().into_owned();
        let pid = other
            .strip_prefix(head)
            .and_then(|rest| rest.strip_prefix(PARTIAL))
            .and_then(|rest| rest.strip_suffix(tail))
            .filter(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        let Some(pid) = pid else { continue };
        let alive = Path::new("/proc").join(pid).exists();
        let old = entry
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > ABANDONED_AFTER);
        if !alive && old && other != *name {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The longest file name most file systems hold (bytes).
const NAME_MAX: usize = 255;

/// `name`, or where `extra` more bytes would take it past [`NAME_MAX`], its
/// start and a hash of the whole (so that two long names sharing a start
/// still get different temporary names): an output whose own name fits
/// must not fail because its temporary name does not.
fn fit_name(name: &str, extra: usize) -> String {
    use std::hash::{Hash, Hasher};
    if name.len() + extra <= NAME_MAX {
        return name.to_string();
    }
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    name.hash(&mut hasher);
    let tag = format!("~{:016x}", hasher.finish());
    let room = NAME_MAX.saturating_sub(extra + tag.len());
    let cut = (0..=room.min(name.len()))
        .rev()
        .find(|&i| name.is_char_boundary(i))
        .unwrap_or(0);
    format!("{}{tag}", &name[..cut])
}

/// A temporary name beside `path` that keeps its extension, for writers that
/// choose the format from the extension (e.g. plotters' PNG encoder), which
/// [`temp_path`]'s `.partial-<pid>` suffix would defeat.
pub fn temp_path_keep_ext(path: &Path) -> PathBuf {
    let temp = renamed_stem(&write_target(path), ".", &partial_suffix());
    remove_abandoned(&temp);
    temp
}

/// The name an incomplete output goes under (a run stopped by Ctrl-C, a
/// sweep that stopped early): `<stem>.incomplete.<ext>` beside `path`, so
/// that it never replaces a complete output of an earlier command.
pub fn incomplete_name(path: &Path) -> PathBuf {
    renamed_stem(path, "", ".incomplete")
}

/// The name a rejected training's companion output goes under:
/// `<stem>.rejected.<ext>` beside `path`.
pub fn rejected_name(path: &Path) -> PathBuf {
    renamed_stem(path, "", ".rejected")
}

/// `path` with its file stem framed by `prefix` and `suffix`, its extension
/// kept (see [`framed`]).
fn renamed_stem(path: &Path, prefix: &str, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let suffix = match path.extension() {
        Some(ext) => format!("{suffix}.{}", ext.to_string_lossy()),
        None => suffix.to_string(),
    };
    path.with_file_name(framed(&stem, prefix, &suffix))
}

/// `{prefix}{name}{suffix}`, `name` shortened by [`fit_name`] where the
/// frame needs the room.
fn framed(name: &str, prefix: &str, suffix: &str) -> String {
    let name = fit_name(name, prefix.len() + suffix.len());
    format!("{prefix}{name}{suffix}")
}

/// `path`, or its [`incomplete_name`] once Ctrl-C has stopped the command.
pub fn name_for_outcome(path: &Path) -> PathBuf {
    if crate::interrupt::requested() {
        incomplete_name(path)
    } else {
        path.to_path_buf()
    }
}

/// Create the parent directory of `path` if it does not exist.
pub fn ensure_parent(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
    }
    Ok(())
}

/// Why an existing `path` must not be replaced by an output: it is a
/// device, a pipe or a socket (`/dev/null` given as a recording, say), which
/// the rename of [`commit_temp`] would replace by a plain file. `None` for a
/// regular file, a symbolic link or no file at all.
pub fn special_file(path: &Path) -> Option<&'static str> {
    let kind = std::fs::symlink_metadata(path).ok()?.file_type();
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_char_device() || kind.is_block_device() {
            return Some("a device");
        } else if kind.is_fifo() {
            return Some("a named pipe");
        } else if kind.is_socket() {
            return Some("a socket");
        }
    }
    (!kind.is_file() && !kind.is_symlink() && !kind.is_dir()).then_some("a special file")
}

thread_local! {
    /// The completed temporary files an [`all_or_none`] scope holds back:
    /// (temporary, final name).
    static HELD: std::cell::RefCell<Option<Vec<(PathBuf, PathBuf)>>> =
        const { std::cell::RefCell::new(None) };
}

/// Run `write`, holding back the renames of every output it completes
/// (through [`commit_temp`], on this thread), then make them all if it
/// succeeds or remove every temporary file if it fails: a command's set of
/// outputs changes together (a full disk half-way through an eval had left
/// its new eval.json beside the old plots). A scope inside another joins it.
pub fn all_or_none<T>(write: impl FnOnce() -> Result<T>) -> Result<T> {
    let outermost = HELD.with(|h| {
        let mut h = h.borrow_mut();
        h.is_none().then(|| *h = Some(Vec::new())).is_some()
    });
    let result = write();
    if !outermost {
        return result;
    }
    let held = HELD.with(|h| h.borrow_mut().take()).unwrap_or_default();
    let committed = result.and_then(|value| {
        // Every final name is checked before the first rename.
        if let Some((temp, path)) = held.iter().find(|(_, p)| special_file(p).is_some()) {
            return Err(special_file_error(temp, path));
        }
        for (temp, path) in &held {
            rename_into_place(temp, path)?;
        }
        Ok(value)
    });
    if committed.is_err() {
        for (temp, _) in &held {
            let _ = std::fs::remove_file(temp);
        }
    }
    committed
}

fn special_file_error(temp: &Path, path: &Path) -> Error {
    Error::Runtime(format!(
        "{} is {}, not a file: it was left alone, and the output is in {}",
        path.display(),
        special_file(path).unwrap_or("a special file"),
        temp.display()
    ))
}

fn rename_into_place(temp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(temp, path).map_err(|e| Error::write(path, e))
}

/// Move a completed temporary file to its final name, or, inside an
/// [`all_or_none`] scope, hold it back until the scope ends. A special file
/// at the final name (see [`special_file`]) is left alone, and so is the
/// temporary file, whose name the error gives.
pub fn commit_temp(temp: &Path, path: &Path) -> Result<()> {
    let path = &write_target(path);
    let held = HELD.with(|h| match h.borrow_mut().as_mut() {
        Some(held) => {
            held.push((temp.to_path_buf(), path.clone()));
            true
        }
        None => false,
    });
    if held {
        return Ok(());
    }
    if special_file(path).is_some() {
        return Err(special_file_error(temp, path));
    }
    rename_into_place(temp, path)
}

/// Write `bytes` to `path` atomically (temp file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    ensure_parent(path)?;
    let temp = temp_path(path);
    let written = std::fs::write(&temp, bytes)
        .map_err(|e| Error::write(path, e))
        .and_then(|()| commit_temp(&temp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    written
}

/// Read a whole file, mapping the error to one naming the path. A leading
/// UTF-8 byte-order mark (as Windows editors write) is dropped: JSON
/// parsers refuse it with a bare "expected value at line 1 column 1".
pub fn read_to_string(path: &Path) -> Result<String> {
    let mut text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// Where an output path came from, for the message that refuses it.
#[derive(Debug, Clone, Copy)]
pub enum Origin<'a> {
    /// A command-line flag, e.g. `--out`.
    Flag(&'a str),
    /// A field of an input file, e.g. `output.dir` of a scenario.
    Field(&'a Path, &'a str),
}

impl Origin<'_> {
    fn refuse(self, value: &Path, expected: String) -> Error {
        match self {
            Origin::Flag(flag) => Error::arg(flag, value.display(), expected),
            Origin::Field(file, field) => Error::invalid(
                file,
                field,
                format!("{expected}, found {:?}", value.display().to_string()),
            ),
        }
    }
}

/// Refuse an output directory that cannot be created or written, before any
/// work starts (so bad input exits at once and leaves nothing behind): it
/// must be a directory if it exists, and its nearest existing ancestor must
/// be a writable directory.
pub fn check_output_dir(dir: &Path, origin: Origin) -> Result<()> {
    if dir.as_os_str().is_empty() {
        return Err(origin.refuse(dir, "a directory name".into()));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(origin.refuse(dir, "a directory (this is an existing file)".into()));
    }
    check_writable_ancestor(dir, origin)
}

/// Refuse an output file that cannot be written: a file name that is not an
/// existing directory, under a writable directory.
pub fn check_output_file(path: &Path, origin: Origin) -> Result<()> {
    let text = path.as_os_str().to_string_lossy();
    if path.file_name().is_none()
        || text.ends_with('/')
        || text.ends_with(std::path::MAIN_SEPARATOR)
    {
        return Err(origin.refuse(path, "a file name".into()));
    }
    if path.is_dir() {
        return Err(origin.refuse(path, "a file name (this is an existing directory)".into()));
    }
    if let Some(what) = special_file(&write_target(path)) {
        return Err(origin.refuse(
            path,
            format!("a file name (this is {what}, which the output would replace)"),
        ));
    }
    check_writable_ancestor(path.parent().unwrap_or(Path::new(".")), origin)
}

/// Refuse an output that is one of the command's inputs (writing it would
/// destroy the input) or another of its outputs (one would replace the
/// other). `inputs` are (path, what it is, e.g. "the policy file p.json");
/// `outputs` (path, where it came from, what it is), in order: an output
/// is refused against an earlier one, so list those the user names last.
/// Paths are compared as [`resolved`].
pub fn check_distinct(
    inputs: &[(&Path, String)],
    outputs: &[(&Path, Origin, String)],
) -> Result<()> {
    let inputs: Vec<(PathBuf, &str)> = inputs
        .iter()
        .map(|(p, what)| (resolved(p), what.as_str()))
        .collect();
    let mut written: Vec<(PathBuf, &str)> = Vec::new();
    for (path, origin, what) in outputs {
        let r = resolved(path);
        if let Some((_, input)) = inputs.iter().find(|(p, _)| *p == r) {
            return Err(origin.refuse(
                path,
                format!("a path other than {input}, which this command reads"),
            ));
        }
        if let Some((_, other)) = written.iter().find(|(p, _)| *p == r) {
            return Err(origin.refuse(
                path,
                format!("a path other than {other}, which this command also writes"),
            ));
        }
        written.push((r, what.as_str()));
    }
    Ok(())
}

/// `path` made absolute with every existing prefix canonicalised (symbolic
/// links and `..` resolved as the OS would) and the part that does not
/// exist yet appended as written (`.` dropped, `..` taken lexically), so an
/// output that does not exist yet compares equal to another spelling of it.
pub fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in absolute.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => {
                out.push(other);
                if let Ok(canonical) = out.canonicalize() {
                    out = canonical;
                }
            }
        }
    }
    out
}

/// The nearest existing ancestor of `path` (itself included) must be a
/// directory we can create a file in; probed with a file that is removed.
fn check_writable_ancestor(path: &Path, origin: Origin) -> Result<()> {
    let mut probe_dir = path;
    while !probe_dir.as_os_str().is_empty() && !probe_dir.exists() {
        match probe_dir.parent() {
            Some(p) => probe_dir = p,
            None => break,
        }
    }
    let probe_dir = if probe_dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        probe_dir
    };
    if !probe_dir.is_dir() {
        return Err(origin.refuse(
            path,
            format!(
                "a path under a directory ({} is a file)",
                probe_dir.display()
            ),
        ));
    }
    let probe = probe_dir.join(format!(".husky-sim-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(origin.refuse(
            path,
            format!("a writable location ({}: {e})", probe_dir.display()),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_os = "linux")]
    #[test]
    fn temporary_files_a_killed_process_left_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let age = |name: &str, secs: u64| {
            let p = dir.path().join(name);
            let f = std::fs::File::create(&p).unwrap();
            let when = std::time::SystemTime::now() - std::time::Duration::from_secs(secs);
            f.set_modified(when).unwrap();
            p
        };
        // No process has a PID this large (Linux's limit is 2^22); PID 1 runs.
        let dead = age(".a.json.partial-999999999", 3600);
        let recent = age(".a.json.partial-999999998", 10);
        let running = age(".a.json.partial-1", 3600);
        let other_output = age(".b.json.partial-999999999", 3600);
        let png = age(".c.partial-999999999.png", 3600);
        let temp = temp_path(&dir.path().join("a.json"));
        assert!(!dead.exists());
        for kept in [&recent, &running, &other_output, &png] {
            assert!(kept.exists(), "{kept:?} was removed");
        }
        assert!(temp.ends_with(format!(".a.json.partial-{}", std::process::id())));
        temp_path_keep_ext(&dir.path().join("c.png"));
        assert!(!png.exists());
        assert!(other_output.exists());
    }

    #[test]
    fn outputs_of_one_scope_change_together_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.json"), dir.path().join("b.csv"));
        std::fs::write(&a, "old a").unwrap();
        std::fs::write(&b, "old b").unwrap();
        let listing = || {
            let mut names: Vec<String> = std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            names
        };
        // The second output fails: the first keeps its old content too.
        let failed = all_or_none(|| {
            write_atomic(&a, b"new a")?;
            Err::<(), _>(Error::Runtime("disk full".into()))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a");
        assert_eq!(listing(), ["a.json", "b.csv"]);
        // Both complete: renamed together when the scope ends, not before.
        all_or_none(|| {
            write_atomic(&a, b"new a")?;
            all_or_none(|| write_atomic(&b, b"new b"))?;
            assert_eq!(std::fs::read_to_string(&a).unwrap(), "old a");
            assert_eq!(std::fs::read_to_string(&b).unwrap(), "old b");
            Ok(())
        })
        .unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "new b");
        assert_eq!(listing(), ["a.json", "b.csv"]);
        // Outside a scope a write lands at once.
        write_atomic(&a, b"newest a").unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "newest a");
    }

    #[test]
    fn temporary_names_of_long_outputs_fit_and_stay_distinct() {
        let a = format!("{}a.rrd", "r".repeat(249));
        let b = format!("{}b.rrd", "r".repeat(249));
        let names: Vec<String> = [&a, &b]
            .iter()
            .flat_map(|n| [temp_path(Path::new(n)), temp_path_keep_ext(Path::new(n))])
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        for n in &names {
            assert!(n.len() <= NAME_MAX, "{} bytes: {n}", n.len());
            assert!(n.starts_with(".rrrr"), "{n}");
        }
        assert!(names[1].ends_with(".rrd"), "{}", names[1]);
        assert_ne!(names[0], names[2]);
        assert_ne!(names[1], names[3]);
        // A short name is left as it was.
        assert_eq!(fit_name("report.json", 20), "report.json");
        // Multi-byte characters are cut at a character boundary.
        let wide = "é".repeat(200);
        assert!(fit_name(&wide, 20).len() <= NAME_MAX - 20);
    }

    #[test]
    fn resolved_paths_compare_equal_across_spellings() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join("a")).unwrap();
        std::fs::write(d.join("a/p.json"), "{}").unwrap();
        // An existing file, and a file that does not exist yet.
        assert_eq!(
            resolved(&d.join("a/./p.json")),
            resolved(&d.join("a/../a/p.json"))
        );
        assert_eq!(
            resolved(&d.join("a/new/../x.rrd")),
            resolved(&d.join("a/x.rrd"))
        );
        assert_ne!(resolved(&d.join("a/x.rrd")), resolved(&d.join("a/p.json")));
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(d.join("a"), d.join("link")).unwrap();
            assert_eq!(
                resolved(&d.join("link/p.json")),
                resolved(&d.join("a/p.json"))
            );
            assert_eq!(
                resolved(&d.join("link/y.rrd")),
                resolved(&d.join("a/y.rrd"))
            );
        }
    }
}
