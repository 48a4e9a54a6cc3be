//! Real-time scheduling for a thread that must wake on time (the control loop, the virtual bus):
//! on a busy computer a normal thread wakes milliseconds late.

/// Asks for SCHED_FIFO at `priority` and a 1 ns timer slack for the calling thread. Needs
/// CAP_SYS_NICE or an rtprio limit; without them the caller runs at normal priority and says so.
#[cfg(target_os = "linux")]
pub fn request(priority: i32) -> std::io::Result<()> {
    crate::sys::realtime_priority(priority)
}

/// Elsewhere there is no SCHED_FIFO to ask for.
#[cfg(not(target_os = "linux"))]
pub fn request(_priority: i32) -> std::io::Result<()> {
    Err(std::io::ErrorKind::Unsupported.into())
}
