//! V4L2 controls by name: list them and set them (the `dsn-board ctl` maintenance command).
//!
//! Used on the box to adjust a camera, and by the VM test to drive vivid's error-injection
//! controls ("Disconnect", "Inject V4L2_BUF_FLAG_ERROR", ...) from the guest's init script.

use crate::sys as ffi;
use std::io;
use std::os::raw::c_int;
use std::path::Path;
use v4l::v4l2;
use v4l::v4l_sys as sys;

/// A control's type, as far as this module can set it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlKind {
    /// An integer with a range.
    Integer,
    /// On or off.
    Boolean,
    /// One item of a menu, by index.
    Menu,
    /// An action; any value presses it.
    Button,
    /// A type this module only lists (64-bit, string, compound, ...).
    Other(u32),
}

/// One control a device offers.
#[derive(Clone, Debug)]
pub struct ControlInfo {
    /// The V4L2 control id.
    pub id: u32,
    /// Its name as the driver gives it.
    pub name: String,
    /// Its type.
    pub kind: ControlKind,
    /// Smallest value.
    pub minimum: i32,
    /// Largest value.
    pub maximum: i32,
    /// Default value.
    pub default: i32,
    /// Flags (`V4L2_CTRL_FLAG_*`).
    pub flags: u32,
}

/// Why a control operation failed.
#[derive(Debug)]
pub enum CtlError {
    /// The device could not be opened or an ioctl failed.
    Io(io::Error),
    /// No control has this name.
    NoSuchControl(String),
    /// The control's type cannot be set here.
    Unsupported(String),
    /// The value is not an integer or is out of range.
    BadValue(String),
}

impl core::fmt::Display for CtlError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CtlError::Io(e) => write!(f, "{e}"),
            CtlError::NoSuchControl(n) => write!(f, "no control named {n:?}"),
            CtlError::Unsupported(n) => write!(f, "control {n:?} has a type that cannot be set"),
            CtlError::BadValue(s) => write!(f, "bad value: {s}"),
        }
    }
}

impl std::error::Error for CtlError {}

impl From<io::Error> for CtlError {
    fn from(e: io::Error) -> Self {
        CtlError::Io(e)
    }
}

struct Fd(c_int);

impl Drop for Fd {
    fn drop(&mut self) {
        let _ = v4l2::close(self.0);
    }
}

fn open(path: &Path) -> io::Result<Fd> {
    use std::os::unix::ffi::OsStrExt;
    if path.as_os_str().as_bytes().contains(&0) {
        return Err(io::Error::from_raw_os_error(libc::EINVAL));
    }
    v4l2::open(path, libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC).map(Fd)
}

/// Lists the device's controls (disabled ones and class headings are left out).
pub fn list(path: &Path) -> Result<Vec<ControlInfo>, CtlError> {
    let fd = open(path)?;
    let mut out = Vec::new();
    let mut id = 0u32;
    for _ in 0..4096 {
        let mut q: sys::v4l2_queryctrl = ffi::zeroed();
        q.id = id | sys::V4L2_CTRL_FLAG_NEXT_CTRL;
        if ffi::ioctl(fd.0, ffi::VIDIOC_QUERYCTRL, &mut q).is_err() {
            break;
        }
        id = q.id;
        if q.flags & sys::V4L2_CTRL_FLAG_DISABLED != 0
            || q.type_ == sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_CTRL_CLASS
        {
            continue;
        }
        let end = q.name.iter().position(|&b| b == 0).unwrap_or(q.name.len());
        let kind = match q.type_ {
            sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_INTEGER => ControlKind::Integer,
            sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_BOOLEAN => ControlKind::Boolean,
            sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_MENU => ControlKind::Menu,
            sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_BUTTON => ControlKind::Button,
            t => ControlKind::Other(t),
        };
        out.push(ControlInfo {
            id: q.id,
            name: String::from_utf8_lossy(&q.name[..end]).into_owned(),
            kind,
            minimum: q.minimum,
            maximum: q.maximum,
            default: q.default_value,
            flags: q.flags,
        });
    }
    Ok(out)
}

/// Sets the control called `name` (case-insensitive) to `value` (ignored for buttons).
/// Returns the control that was set.
pub fn set(path: &Path, name: &str, value: i32) -> Result<ControlInfo, CtlError> {
    let controls = list(path)?;
    let c = controls
        .into_iter()
        .find(|c| c.name.eq_ignore_ascii_case(name))
        .ok_or_else(|| CtlError::NoSuchControl(name.to_string()))?;
    let value = match c.kind {
        ControlKind::Button => 1,
        ControlKind::Other(_) => return Err(CtlError::Unsupported(c.name)),
        _ if value < c.minimum || value > c.maximum => {
            return Err(CtlError::BadValue(format!(
                "{value} is outside {}..={} for {:?}",
                c.minimum, c.maximum, c.name
            )))
        }
        _ => value,
    };
    let fd = open(path)?;
    let mut v = sys::v4l2_control { id: c.id, value };
    ffi::ioctl(fd.0, ffi::VIDIOC_S_CTRL, &mut v)?;
    Ok(c)
}

/// Parses `NAME=VALUE` (the value an integer; `NAME` alone means 1, for buttons).
pub fn parse_assignment(s: &str) -> Result<(&str, i32), CtlError> {
    match s.rsplit_once('=') {
        None => Ok((s.trim(), 1)),
        Some((n, v)) => {
            let v = v.trim();
            let value = match v {
                "true" | "on" => 1,
                "false" | "off" => 0,
                _ => v
                    .parse()
                    .map_err(|_| CtlError::BadValue(format!("{v:?} in {s:?}")))?,
            };
            Ok((n.trim(), value))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments() {
        assert_eq!(parse_assignment("Disconnect").unwrap(), ("Disconnect", 1));
        assert_eq!(
            parse_assignment("Percentage of Dropped Buffers=50")
                .unwrap()
                .1,
            50
        );
        assert_eq!(parse_assignment("Wrap Sequence Number=on").unwrap().1, 1);
        assert!(parse_assignment("Gain=lots").is_err());
    }

    #[test]
    fn missing_device_is_an_error_not_a_panic() {
        assert!(matches!(
            list(Path::new("/nonexistent/video9")),
            Err(CtlError::Io(_))
        ));
        assert!(matches!(
            set(Path::new("/dev/null"), "Gain", 1),
            Err(CtlError::NoSuchControl(_))
        ));
    }
}
