//! The few operating-system calls `std` does not wrap (feature `std`): the
//! socket's receive buffer and the effective user (the key file's owner must
//! be it) through `nix`, and the receive thread's scheduling class through
//! `libc`, the one call `nix` does not wrap (as in `hal-linux`'s `rt`).

use std::net::UdpSocket;

use nix::sys::socket::{getsockopt, setsockopt, sockopt};

/// Ask for a receive buffer of `bytes`; what the kernel granted. As root
/// (`CAP_NET_ADMIN`) `SO_RCVBUFFORCE` passes `net.core.rmem_max`; otherwise
/// `SO_RCVBUF` asks for it and the kernel caps it at that limit.
pub fn set_receive_buffer(socket: &UdpSocket, bytes: usize) -> std::io::Result<usize> {
    if setsockopt(socket, sockopt::RcvBufForce, &bytes).is_err() {
        setsockopt(socket, sockopt::RcvBuf, &bytes)?;
    }
    Ok(getsockopt(socket, sockopt::RcvBuf)?)
}

/// Put the calling thread on normal scheduling (SCHED_OTHER).
#[allow(unsafe_code)]
pub fn normal_priority() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid sched_param for the call's duration; pid
    // 0 is the calling thread; the pointer is not kept.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The effective user id of the process.
pub fn effective_uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}
