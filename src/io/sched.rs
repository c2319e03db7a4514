//! The operating system's scheduler, asked for what the loop and the
//! serial readers need (an I/O-edge concern, shared by `app` and `io`).

/// Ask the scheduler for a short time slice for the calling thread (the
/// loop's), so that on a loaded machine it runs within a fraction of a
/// millisecond of waking instead of after another task's whole slice.
/// Linux's EEVDF scheduler (6.12 and later) takes a custom slice for normal
/// (SCHED_OTHER) threads from `sched_attr.sched_runtime`, without privileges;
/// elsewhere this does nothing. Returns whether the request was taken.
pub fn request_short_slice() -> bool {
    #[cfg(target_os = "linux")]
    {
        /// `struct sched_attr` (include/uapi/linux/sched/types.h).
        #[repr(C)]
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
        /// The shortest slice the kernel accepts (0.1 ms).
        const SLICE_NS: u64 = 100_000;
        let attr = SchedAttr {
            size: std::mem::size_of::<SchedAttr>() as u32,
            sched_policy: 0, // SCHED_OTHER
            sched_flags: 0,
            sched_nice: 0,
            sched_priority: 0,
            sched_runtime: SLICE_NS,
            sched_deadline: 0,
            sched_period: 0,
            sched_util_min: 0,
            sched_util_max: 0,
        };
        // SAFETY: sched_setattr(pid 0 = this thread, a valid, fully
        // initialised sched_attr whose size field is its size, flags 0); the
        // kernel only reads the struct.
        let rc =
            unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0u32) };
        rc == 0
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}
