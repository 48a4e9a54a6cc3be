//! Real-time scheduling for a thread that must wake on time (the control loop, the virtual bus):
//! on a busy computer a normal thread wakes milliseconds late.

/// Asks for SCHED_FIFO at `priority` and a 1 ns timer slack for the calling thread. Needs
/// CAP_SYS_NICE or an rtprio limit; without them the caller runs at normal priority and says so.
#[cfg(target_os = "linux")]
pub fn request(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscalls on the calling thread (pid 0) with a valid parameter.
    let ok = unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong);
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    };
    if ok {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Elsewhere there is no SCHED_FIFO to ask for.
#[cfg(not(target_os = "linux"))]
pub fn request(_priority: i32) -> std::io::Result<()> {
    Err(std::io::ErrorKind::Unsupported.into())
}
