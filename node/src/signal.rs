//! SIGINT/SIGTERM as a value a node's event loop can wait on.

use tokio::sync::watch;

/// Becomes true on the first SIGINT or SIGTERM.
pub type Stop = watch::Receiver<bool>;

/// Installs the handlers; must run inside the tokio runtime.
pub fn stop_on_signals() -> anyhow::Result<Stop> {
    use tokio::signal::unix::{signal, SignalKind};
    let (tx, rx) = watch::channel(false);
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    tokio::spawn(async move {
        tokio::select! {
            _ = term.recv() => {}
            _ = int.recv() => {}
        }
        let _ = tx.send(true);
    });
    Ok(rx)
}

/// Waits until `stop` turns true (forever if its sender is gone without it).
pub async fn stopped(stop: &mut Stop) {
    if stop.wait_for(|s| *s).await.is_err() {
        std::future::pending::<()>().await;
    }
}
