//! The processes of a Zenoh rehearsal: found beside this executable, each with
//! its stderr in its own log file (or, verbose, on this terminal), stopped with
//! SIGTERM and reaped.

use anyhow::{Context, Result};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Where the children's stderr goes: their INFO lines would bury the status
/// line, so by default a file each under one directory.
pub struct Logs {
    /// `None`: inherit this process's stderr.
    dir: Option<PathBuf>,
}

impl Logs {
    /// Log files under `out/logs` (created, its path printed once), or the
    /// terminal when `verbose`.
    pub fn new(out: &Path, verbose: bool) -> Result<Self> {
        if verbose {
            return Ok(Logs { dir: None });
        }
        let dir = out.join("logs");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        eprintln!("process logs: {}", dir.display());
        Ok(Logs { dir: Some(dir) })
    }

    /// Points `cmd`'s stderr at `dir/<name>.log` (uncoloured), or leaves it on the terminal.
    fn attach(&self, cmd: &mut Command, name: &str) -> Result<()> {
        if let Some(dir) = &self.dir {
            let path = dir.join(format!("{name}.log"));
            let file =
                File::create(&path).with_context(|| format!("creating {}", path.display()))?;
            cmd.stderr(file).env("NO_COLOR", "1");
        }
        Ok(())
    }
}

/// A running child, named for messages (`hhma-uuv f0/uuv1`).
pub struct Proc {
    pub name: String,
    pub child: Child,
}

impl Proc {
    /// Starts `cmd` (stdin closed) with its stderr in `logs` as `log`.log.
    pub fn spawn(name: String, cmd: &mut Command, logs: &Logs, log: &str) -> Result<Self> {
        logs.attach(cmd, log)?;
        let child = cmd
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {}", Path::new(cmd.get_program()).display()))?;
        Ok(Proc { name, child })
    }

    /// Asks the child to stop (SIGTERM: a clean shutdown, not a kill).
    pub fn terminate(&mut self) {
        let pid = self.child.id() as libc::pid_t;
        // SAFETY: kill(2) on the pid of a child we own and have not reaped.
        unsafe {
            libc::kill(pid, libc::SIGTERM);
        }
    }

    /// Waits up to `grace` for the child to exit, then kills it; its exit status.
    pub fn reap(&mut self, grace: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + grace;
        loop {
            match self.child.try_wait() {
                Ok(Some(s)) => return Some(s),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    let _ = self.child.kill();
                    return self.child.wait().ok();
                }
            }
        }
    }
}

/// A sibling binary of this executable (cargo puts all of a workspace's
/// binaries in one directory).
pub fn sibling(name: &str) -> Result<PathBuf> {
    let me = std::env::current_exe().context("locating the hhma executable")?;
    let p = me.with_file_name(name);
    if !p.is_file() {
        anyhow::bail!(
            "{} not found next to {} (build every binary: cargo build --workspace)",
            p.display(),
            me.display()
        );
    }
    Ok(p)
}
