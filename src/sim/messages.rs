//! MuJoCo's own messages (warnings such as a full contact arena, and its fatal errors) routed to
//! stderr with a `mujoco:` prefix, so that they never mix with a command's JSON on stdout; a
//! message that repeats (one per step of a long episode) is printed a few times, then counted.

use mujoco_rs::prelude::*;
use std::collections::BTreeMap;
use std::sync::Mutex;

/// Times one message (its text without its numbers) is printed before it is only
/// counted.
pub const REPEATS_SHOWN: usize = 3;

static SEEN: Mutex<BTreeMap<String, usize>> = Mutex::new(BTreeMap::new());

/// Sends MuJoCo's messages to [`print`] from now on. Call once, before any simulation.
pub fn route_to_stderr() {
    // SAFETY: called at the start of the program, before any thread uses MuJoCo.
    unsafe { mujoco_rs::logging::set_log_handler(print) };
}

/// Prints one MuJoCo message to stderr unless it was printed [`REPEATS_SHOWN`] times already.
/// An error is always printed: MuJoCo ends the process after it.
fn print(m: &MjLogMessage) {
    let text = m.subject().trim();
    match m.level() {
        MjtLogLevel::mjLOG_ERROR => {
            let body = m.body().map_or(String::new(), |b| format!("\n{b}"));
            eprintln!("mujoco: fatal error (MuJoCo ends the process): {text}{body}");
        }
        MjtLogLevel::mjLOG_WARNING => {
            // The same message with other numbers (a contact count, the time) is a repeat.
            let key: String = text.chars().filter(|c| !c.is_ascii_digit()).collect();
            let n = SEEN.lock().map_or(0, |mut seen| {
                let c = seen.entry(key).or_insert(0);
                *c += 1;
                *c
            });
            if n <= REPEATS_SHOWN {
                let more = if n == REPEATS_SHOWN { " (repeats are not shown)" } else { "" };
                eprintln!("mujoco: warning: {text}{more}");
            }
        }
        _ => {}
    }
}
