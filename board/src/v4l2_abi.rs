//! The V4L2 ABI facts the board relies on, computed from the committed bindings it is built with
//! (`board/v4l2-sys`, used through the `v4l` crate): struct sizes and alignments, the offsets of
//! every field the capture and control code reads or writes, the enum and flag values, and the
//! ioctl request numbers.
//!
//! `board/v4l2-sys/abi_probe.c` prints the same facts, in the same `kind name value`
//! lines, as the kernel headers of a machine define them. The `v4l2_abi` test compares the two on
//! the build host; `dsn-board abi` prints this side on a board, so that the comparison can be made
//! on any target (the aarch64 cross check does it under qemu-user).

use core::mem::{align_of, offset_of, size_of};
use v4l::v4l2::vidioc;
use v4l::v4l_sys as sys;

/// One fact: its kind (`size`, `align`, `offset`, `const` or `ioctl`), its name as the C probe
/// writes it, and its value (bytes for sizes and offsets).
pub type Fact = (&'static str, &'static str, u64);

macro_rules! size {
    ($v:ident, $t:ident) => {
        $v.push(("size", stringify!($t), size_of::<sys::$t>() as u64))
    };
}
macro_rules! align {
    ($v:ident, $t:ident) => {
        $v.push(("align", stringify!($t), align_of::<sys::$t>() as u64))
    };
}
macro_rules! off {
    ($v:ident, $t:ident, $c:ident => $f:ident) => {
        $v.push(("offset", concat!(stringify!($t), ".", stringify!($c)), offset_of!(sys::$t, $f) as u64))
    };
    ($v:ident, $t:ident, $f:ident) => {
        off!($v, $t, $f => $f)
    };
}

/// Every fact, in the order the C probe prints them.
pub fn facts() -> Vec<Fact> {
    let mut v: Vec<Fact> = Vec::new();
    size!(v, v4l2_capability);
    align!(v, v4l2_capability);
    off!(v, v4l2_capability, driver);
    off!(v, v4l2_capability, card);
    off!(v, v4l2_capability, capabilities);
    off!(v, v4l2_capability, device_caps);
    size!(v, v4l2_fmtdesc);
    align!(v, v4l2_fmtdesc);
    off!(v, v4l2_fmtdesc, index);
    off!(v, v4l2_fmtdesc, type => type_);
    off!(v, v4l2_fmtdesc, pixelformat);
    size!(v, v4l2_format);
    align!(v, v4l2_format);
    off!(v, v4l2_format, type => type_);
    off!(v, v4l2_format, fmt);
    size!(v, v4l2_pix_format);
    off!(v, v4l2_pix_format, width);
    off!(v, v4l2_pix_format, height);
    off!(v, v4l2_pix_format, pixelformat);
    off!(v, v4l2_pix_format, field);
    off!(v, v4l2_pix_format, bytesperline);
    off!(v, v4l2_pix_format, sizeimage);
    size!(v, v4l2_streamparm);
    align!(v, v4l2_streamparm);
    off!(v, v4l2_streamparm, type => type_);
    off!(v, v4l2_streamparm, parm);
    size!(v, v4l2_captureparm);
    off!(v, v4l2_captureparm, timeperframe);
    size!(v, v4l2_fract);
    off!(v, v4l2_fract, numerator);
    off!(v, v4l2_fract, denominator);
    size!(v, v4l2_requestbuffers);
    align!(v, v4l2_requestbuffers);
    off!(v, v4l2_requestbuffers, count);
    off!(v, v4l2_requestbuffers, type => type_);
    off!(v, v4l2_requestbuffers, memory);
    size!(v, v4l2_buffer);
    align!(v, v4l2_buffer);
    off!(v, v4l2_buffer, index);
    off!(v, v4l2_buffer, type => type_);
    off!(v, v4l2_buffer, bytesused);
    off!(v, v4l2_buffer, flags);
    off!(v, v4l2_buffer, field);
    off!(v, v4l2_buffer, timestamp);
    off!(v, v4l2_buffer, sequence);
    off!(v, v4l2_buffer, memory);
    off!(v, v4l2_buffer, m);
    off!(v, v4l2_buffer, length);
    size!(v, v4l2_queryctrl);
    align!(v, v4l2_queryctrl);
    off!(v, v4l2_queryctrl, id);
    off!(v, v4l2_queryctrl, type => type_);
    off!(v, v4l2_queryctrl, name);
    off!(v, v4l2_queryctrl, minimum);
    off!(v, v4l2_queryctrl, maximum);
    off!(v, v4l2_queryctrl, default_value);
    off!(v, v4l2_queryctrl, flags);
    size!(v, v4l2_control);
    off!(v, v4l2_control, id);
    off!(v, v4l2_control, value);
    let consts: [(&'static str, u64); 14] = [
        ("V4L2_BUF_TYPE_VIDEO_CAPTURE", sys::v4l2_buf_type_V4L2_BUF_TYPE_VIDEO_CAPTURE as u64),
        ("V4L2_MEMORY_MMAP", sys::v4l2_memory_V4L2_MEMORY_MMAP as u64),
        ("V4L2_FIELD_NONE", sys::v4l2_field_V4L2_FIELD_NONE as u64),
        ("V4L2_CTRL_TYPE_INTEGER", sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_INTEGER as u64),
        ("V4L2_CTRL_TYPE_BOOLEAN", sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_BOOLEAN as u64),
        ("V4L2_CTRL_TYPE_MENU", sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_MENU as u64),
        ("V4L2_CTRL_TYPE_BUTTON", sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_BUTTON as u64),
        ("V4L2_CTRL_TYPE_CTRL_CLASS", sys::v4l2_ctrl_type_V4L2_CTRL_TYPE_CTRL_CLASS as u64),
        ("V4L2_CTRL_FLAG_NEXT_CTRL", sys::V4L2_CTRL_FLAG_NEXT_CTRL as u64),
        ("V4L2_CTRL_FLAG_DISABLED", sys::V4L2_CTRL_FLAG_DISABLED as u64),
        ("V4L2_CAP_VIDEO_CAPTURE", sys::V4L2_CAP_VIDEO_CAPTURE as u64),
        ("V4L2_CAP_STREAMING", sys::V4L2_CAP_STREAMING as u64),
        ("V4L2_CAP_DEVICE_CAPS", sys::V4L2_CAP_DEVICE_CAPS as u64),
        ("V4L2_BUF_FLAG_ERROR", sys::V4L2_BUF_FLAG_ERROR as u64),
    ];
    v.extend(consts.iter().map(|&(n, x)| ("const", n, x)));
    // The request numbers as the C probe prints them: the `unsigned long` value, widened.
    let ioctls: [(&'static str, vidioc::_IOC_TYPE); 13] = [
        ("VIDIOC_QUERYCAP", vidioc::VIDIOC_QUERYCAP),
        ("VIDIOC_ENUM_FMT", vidioc::VIDIOC_ENUM_FMT),
        ("VIDIOC_S_FMT", vidioc::VIDIOC_S_FMT),
        ("VIDIOC_G_PARM", vidioc::VIDIOC_G_PARM),
        ("VIDIOC_S_PARM", vidioc::VIDIOC_S_PARM),
        ("VIDIOC_REQBUFS", vidioc::VIDIOC_REQBUFS),
        ("VIDIOC_QUERYBUF", vidioc::VIDIOC_QUERYBUF),
        ("VIDIOC_QBUF", vidioc::VIDIOC_QBUF),
        ("VIDIOC_DQBUF", vidioc::VIDIOC_DQBUF),
        ("VIDIOC_STREAMON", vidioc::VIDIOC_STREAMON),
        ("VIDIOC_STREAMOFF", vidioc::VIDIOC_STREAMOFF),
        ("VIDIOC_QUERYCTRL", vidioc::VIDIOC_QUERYCTRL),
        ("VIDIOC_S_CTRL", vidioc::VIDIOC_S_CTRL),
    ];
    // `_IOC_TYPE` is `c_int` on musl: the bits are the request number either way.
    v.extend(ioctls.iter().map(|&(n, x)| ("ioctl", n, x as u32 as u64)));
    v
}

/// The facts as the C probe prints them: one `kind name value` line each.
pub fn render() -> String {
    facts().iter().map(|(k, n, x)| format!("{k} {n} {x}\n")).collect()
}
