//! The two things the console asks of the operating system for its CPU budget: its own CPU time
//! (what the frame pacer measures; per thread for benchmarks) and a lower scheduling priority for its threads (so the robot
//! stack beside it wins). Unix only; elsewhere both are unavailable and say so.

/// CPU time this process has used, all threads (s), or `None` where it cannot be read.
pub fn process_cpu_secs() -> Option<f64> {
    #[cfg(unix)]
    {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ProcessCPUTime);
        Some(t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// CPU time the calling thread has used (s), or `None` where it cannot be read: the UI
/// thread's own work, apart from the ingest, zenoh and rasteriser threads beside it.
pub fn thread_cpu_secs() -> Option<f64> {
    #[cfg(unix)]
    {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
        Some(t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Lowers the calling thread's priority to `nice` (0–19) for itself and every thread it starts
/// from now on (Linux threads inherit it): the GUI, its render threads (Mesa's software
/// rasteriser starts its workers from the thread that creates the device) and the link. A
/// process may always lower its own priority; raising it back needs privileges. Returns the
/// nice value in force.
pub fn lower_thread_priority(nice: i32) -> Result<i32, String> {
    if !(0..=19).contains(&nice) {
        return Err(format!("--gui-nice must lie in 0–19, got {nice}"));
    }
    #[cfg(unix)]
    {
        let current = rustix::process::getpriority_process(None)
            .map_err(|e| format!("reading the console's priority: {e}"))?;
        if nice <= current {
            return Ok(current);
        }
        rustix::process::setpriority_process(None, nice)
            .map_err(|e| format!("lowering the console's priority to nice {nice}: {e}"))?;
        Ok(nice)
    }
    #[cfg(not(unix))]
    {
        Err("lowering the console's priority is implemented for Unix only".into())
    }
}
