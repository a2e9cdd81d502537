//! Stopping cleanly on a signal: SIGINT (Ctrl-C), SIGTERM and SIGHUP (a closed terminal).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A flag that SIGINT, SIGTERM and SIGHUP set, for a process that stops cleanly on them.
/// The handlers are installed whatever the process inherited: a signal ignored by the
/// shell that started it (`cmd &` ignores SIGINT) is handled all the same.
pub fn termination_flag() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    for signal in [SIGINT, SIGTERM, SIGHUP] {
        signal_hook::flag::register(signal, flag.clone())?;
    }
    Ok(flag)
}
