//! The world's errors, and MuJoCo's messages routed through them.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use mujoco_rs::wrappers::mj_auxiliary::MjVfs;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SimError {
    #[error("{path}: cannot read the world: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: MuJoCo refused the world: {message}")]
    Mujoco { path: PathBuf, message: String },
    #[error("{path}: {what}")]
    World { path: PathBuf, what: String },
}

/// The file MuJoCo is working on, for its messages (see [`route_mujoco_messages`]).
pub(super) static MUJOCO_CONTEXT: Mutex<Option<PathBuf>> = Mutex::new(None);

/// Routes MuJoCo's messages through mjslam's error path instead of MuJoCo's own handler, which
/// prints several lines and writes `MUJOCO_LOG.TXT` into the current folder: an error becomes
/// one line `error: FILE: MuJoCo: …` (MuJoCo then ends the process with status 1, as it must),
/// a warning is not printed (MuJoCo counts each kind in `mjData.warning`, which the run's
/// summary reports: `World::warnings`).
///
/// Call it once at the start of the program, before any thread uses MuJoCo (the `mjslam` binary
/// does).
pub fn route_mujoco_messages() {
    // SAFETY: called at program start, before any other thread exists or uses MuJoCo.
    unsafe { mujoco_rs::logging::set_log_handler(on_mujoco_message) }
}

pub(super) fn on_mujoco_message(m: &mujoco_rs::wrappers::mj_logging::MjLogMessage) {
    use mujoco_rs::wrappers::mj_logging::MjtLogLevel;
    let text = [
        m.func().unwrap_or_default(),
        m.subject(),
        m.body().unwrap_or_default(),
    ]
    .iter()
    .filter(|t| !t.is_empty())
    .copied()
    .collect::<Vec<_>>()
    .join(": ")
    .split_whitespace()
    .collect::<Vec<_>>()
    .join(" ");
    // Warnings are counted by kind in mjData.warning, which the summary reports.
    if m.level() == MjtLogLevel::mjLOG_ERROR {
        let context = MUJOCO_CONTEXT
            .lock()
            .ok()
            .and_then(|c| c.as_ref().map(|p| format!("{}: ", p.display())))
            .unwrap_or_default();
        eprintln!(
            "error: {}",
            crate::scenario::one_line(&format!("{context}MuJoCo: {text}"), 2000)
        );
    }
}

/// MuJoCo's whole message for a model it refuses: mujoco-rs reads it into a buffer of 100
/// bytes, which cuts it mid-word, so the model is loaded once more with room for 2000 (the
/// message's length then bounded there). `None` if it loads this time.
pub(super) fn whole_message(path: &Path, vfs: Option<&MjVfs>) -> Option<String> {
    let name = std::ffi::CString::new(path.to_str()?).ok()?;
    let mut buf = vec![0 as std::ffi::c_char; 2000];
    // SAFETY: `name` is a NUL-terminated path, `vfs` a live VFS (or null), and `buf` holds
    // `buf.len()` bytes, which MuJoCo NUL-terminates; a model it returns is deleted at once.
    unsafe {
        let model = mujoco_rs::mujoco_c::mj_loadXML(
            name.as_ptr(),
            vfs.map_or(std::ptr::null(), |v| v.ffi() as *const _),
            buf.as_mut_ptr(),
            buf.len() as std::ffi::c_int,
        );
        if !model.is_null() {
            mujoco_rs::mujoco_c::mj_deleteModel(model);
            return None;
        }
        Some(
            std::ffi::CStr::from_ptr(buf.as_ptr())
                .to_string_lossy()
                .into_owned(),
        )
    }
}

/// MuJoCo refused `path`: its message on one line.
pub(super) fn refused(path: &Path, message: String) -> SimError {
    SimError::Mujoco {
        path: path.to_owned(),
        message: message.split_whitespace().collect::<Vec<_>>().join(" "),
    }
}

pub(super) fn warning_name(i: usize) -> &'static str {
    const NAMES: [&str; 7] = [
        "mjWARN_INERTIA",
        "mjWARN_CONTACTFULL",
        "mjWARN_CNSTRFULL",
        "mjWARN_BADQPOS",
        "mjWARN_BADQVEL",
        "mjWARN_BADQACC",
        "mjWARN_BADCTRL",
    ];
    NAMES.get(i).copied().unwrap_or("mjWARN_UNKNOWN")
}
