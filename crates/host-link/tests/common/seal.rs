//! A setpoint datagram sealed with a key: shared by host-link's tests and
//! xtask's host tests (`#[path]`-included there).

use host_link::codec::{self, Command, Key, Mode, Setpoint};

/// A setpoint of session `session_id` at host time `t_s` s, of `mode` with
/// `values`, sealed with `key`.
pub fn seal(
    session_id: u64,
    key: &Key,
    sequence: u32,
    t_s: f64,
    command: Command,
    mode: Mode,
    values: [f64; 6],
) -> [u8; codec::SETPOINT_LEN] {
    let mut b = [0u8; codec::SETPOINT_LEN];
    codec::encode_setpoint(
        &Setpoint {
            session_id,
            sequence,
            host_time_us: (t_s * 1e6).round() as u64,
            mode,
            command,
            values,
        },
        key,
        &mut b,
    );
    b
}
