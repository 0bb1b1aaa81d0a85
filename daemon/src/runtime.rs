//! Pinning, real-time priority and memory locking for the worker thread.

use crate::config::RuntimeConfig;

/// Applies `[runtime]` to the calling thread (and, for memory locking, the process).
pub fn apply(rt: &RuntimeConfig) -> Result<(), String> {
    if let Some(core) = rt.worker_core {
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        let id = ids.iter().find(|c| c.id == core).ok_or_else(|| {
            format!(
                "runtime.worker_core = {core}: this machine has cores {:?}",
                ids.iter().map(|c| c.id).collect::<Vec<_>>()
            )
        })?;
        if !core_affinity::set_for_current(*id) {
            return Err(format!("could not pin the worker to core {core}"));
        }
        tracing::info!(core, "worker pinned");
    }
    if let Some(prio) = rt.sched_fifo_priority {
        let p = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: plain syscall on the calling thread with a valid sched_param.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) };
        if r != 0 {
            return Err(format!(
                "SCHED_FIFO priority {prio}: {} (needs CAP_SYS_NICE or LimitRTPRIO)",
                std::io::Error::last_os_error()
            ));
        }
        tracing::info!(prio, "worker runs SCHED_FIFO");
    }
    if rt.lock_memory {
        // SAFETY: plain syscall.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r != 0 {
            return Err(format!(
                "mlockall: {} (raise LimitMEMLOCK)",
                std::io::Error::last_os_error()
            ));
        }
        tracing::info!("memory locked");
    }
    Ok(())
}
