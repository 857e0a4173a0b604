//! The two Linux scheduling requests a 1 kHz loop can make without privileges: a short EEVDF
//! slice (`sched_setattr` with `sched_runtime` on a normal thread, honoured since Linux 6.12:
//! a thread asking for a 0.1 ms slice gets an earlier virtual deadline and preempts a worker
//! that would otherwise run out its ~3 ms slice) and a 1 ns timer slack (`PR_SET_TIMERSLACK`;
//! a normal thread's sleeps are otherwise rounded up by 50 µs).
//!
//! Written here, with `unsafe`, because no crate in the tree sends either for a normal thread:
//! thread-priority 3.1 passes `sched_runtime` only with SCHED_DEADLINE (root) and hides the
//! fields of what it reads back; rustix and nix have no `sched_setattr`.
#![allow(unsafe_code)]

/// The kernel's `struct sched_attr` (include/uapi/linux/sched/types.h, version 1: 56 bytes).
#[cfg(target_os = "linux")]
#[repr(C)]
#[derive(Default)]
struct SchedAttr {
    size: u32,
    sched_policy: u32,
    sched_flags: u64,
    sched_nice: i32,
    sched_priority: u32,
    sched_runtime: u64,
    sched_deadline: u64,
    sched_period: u64,
    sched_util_min: u32,
    sched_util_max: u32,
}

/// Asks for a fair-class slice of `slice_ns` (the kernel accepts 0.1–100 ms) for the calling
/// thread, keeping its policy (SCHED_OTHER) and nice value. Returns the slice the kernel reports
/// back (0 on kernels before 6.12, which ignore the request), or the OS error.
#[cfg(target_os = "linux")]
pub(crate) fn request_short_slice(slice_ns: u64) -> std::io::Result<u64> {
    let current = current_attr()?;
    if current.sched_policy != libc::SCHED_OTHER as u32 {
        // A real-time thread keeps its policy; a slice means nothing there.
        return Ok(0);
    }
    let wanted = SchedAttr {
        size: size_of::<SchedAttr>() as u32,
        sched_policy: libc::SCHED_OTHER as u32,
        sched_nice: current.sched_nice,
        sched_runtime: slice_ns,
        ..SchedAttr::default()
    };
    // SAFETY: `wanted` is a valid `sched_attr` whose `size` field says how long it is.
    let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, std::ptr::from_ref(&wanted), 0) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(current_attr()?.sched_runtime)
}

/// The calling thread's `sched_attr`.
#[cfg(target_os = "linux")]
fn current_attr() -> std::io::Result<SchedAttr> {
    let mut attr = SchedAttr::default();
    // SAFETY: `attr` is a valid, writable `sched_attr` of the size passed; pid 0 is this thread.
    let r = unsafe {
        libc::syscall(
            libc::SYS_sched_getattr,
            0,
            std::ptr::from_mut(&mut attr),
            size_of::<SchedAttr>() as u32,
            0,
        )
    };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(attr)
}

/// Sets the calling thread's timer slack to 1 ns (the least; 0 would mean "the default").
#[cfg(target_os = "linux")]
pub(crate) fn tight_timer_slack() -> std::io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and touches no memory of ours.
    let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

#[cfg(not(target_os = "linux"))]
pub(crate) fn request_short_slice(_slice_ns: u64) -> std::io::Result<u64> {
    Ok(0)
}

#[cfg(not(target_os = "linux"))]
pub(crate) fn tight_timer_slack() -> std::io::Result<()> {
    Ok(())
}
