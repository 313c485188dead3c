/* Prints the V4L2 ABI facts the board relies on, as the installed kernel headers define them:
 * one "name value" line each. board/tests/v4l2_abi.rs compiles this with the target's C compiler, runs it,
 * and compares every line with the same fact computed from the committed Rust bindings. */
#include <stddef.h>
#include <stdio.h>
#include <linux/videodev2.h>

#define SIZE(t) printf("size %s %zu\n", #t, sizeof(struct t))
#define ALIGN(t) printf("align %s %zu\n", #t, _Alignof(struct t))
#define OFF(t, f) printf("offset %s.%s %zu\n", #t, #f, offsetof(struct t, f))
#define CONST(c) printf("const %s %llu\n", #c, (unsigned long long)(c))
#define IOCTL(c) printf("ioctl %s %llu\n", #c, (unsigned long long)(unsigned long)(c))

int main(void) {
    SIZE(v4l2_capability); ALIGN(v4l2_capability);
    OFF(v4l2_capability, driver); OFF(v4l2_capability, card); OFF(v4l2_capability, capabilities);
    OFF(v4l2_capability, device_caps);
    SIZE(v4l2_fmtdesc); ALIGN(v4l2_fmtdesc);
    OFF(v4l2_fmtdesc, index); OFF(v4l2_fmtdesc, type); OFF(v4l2_fmtdesc, pixelformat);
    SIZE(v4l2_format); ALIGN(v4l2_format);
    OFF(v4l2_format, type); OFF(v4l2_format, fmt);
    SIZE(v4l2_pix_format);
    OFF(v4l2_pix_format, width); OFF(v4l2_pix_format, height); OFF(v4l2_pix_format, pixelformat);
    OFF(v4l2_pix_format, field); OFF(v4l2_pix_format, bytesperline); OFF(v4l2_pix_format, sizeimage);
    SIZE(v4l2_streamparm); ALIGN(v4l2_streamparm);
    OFF(v4l2_streamparm, type); OFF(v4l2_streamparm, parm);
    SIZE(v4l2_captureparm); OFF(v4l2_captureparm, timeperframe);
    SIZE(v4l2_fract); OFF(v4l2_fract, numerator); OFF(v4l2_fract, denominator);
    SIZE(v4l2_requestbuffers); ALIGN(v4l2_requestbuffers);
    OFF(v4l2_requestbuffers, count); OFF(v4l2_requestbuffers, type); OFF(v4l2_requestbuffers, memory);
    SIZE(v4l2_buffer); ALIGN(v4l2_buffer);
    OFF(v4l2_buffer, index); OFF(v4l2_buffer, type); OFF(v4l2_buffer, bytesused); OFF(v4l2_buffer, flags);
    OFF(v4l2_buffer, field); OFF(v4l2_buffer, timestamp); OFF(v4l2_buffer, sequence);
    OFF(v4l2_buffer, memory); OFF(v4l2_buffer, m); OFF(v4l2_buffer, length);
    SIZE(v4l2_queryctrl); ALIGN(v4l2_queryctrl);
    OFF(v4l2_queryctrl, id); OFF(v4l2_queryctrl, type); OFF(v4l2_queryctrl, name);
    OFF(v4l2_queryctrl, minimum); OFF(v4l2_queryctrl, maximum); OFF(v4l2_queryctrl, default_value);
    OFF(v4l2_queryctrl, flags);
    SIZE(v4l2_control); OFF(v4l2_control, id); OFF(v4l2_control, value);
    CONST(V4L2_BUF_TYPE_VIDEO_CAPTURE); CONST(V4L2_MEMORY_MMAP); CONST(V4L2_FIELD_NONE);
    CONST(V4L2_CTRL_TYPE_INTEGER); CONST(V4L2_CTRL_TYPE_BOOLEAN); CONST(V4L2_CTRL_TYPE_MENU);
    CONST(V4L2_CTRL_TYPE_BUTTON); CONST(V4L2_CTRL_TYPE_CTRL_CLASS);
    CONST(V4L2_CTRL_FLAG_NEXT_CTRL); CONST(V4L2_CTRL_FLAG_DISABLED);
    CONST(V4L2_CAP_VIDEO_CAPTURE); CONST(V4L2_CAP_STREAMING); CONST(V4L2_CAP_DEVICE_CAPS);
    CONST(V4L2_BUF_FLAG_ERROR);
    IOCTL(VIDIOC_QUERYCAP); IOCTL(VIDIOC_ENUM_FMT); IOCTL(VIDIOC_S_FMT); IOCTL(VIDIOC_G_PARM);
    IOCTL(VIDIOC_S_PARM); IOCTL(VIDIOC_REQBUFS); IOCTL(VIDIOC_QUERYBUF); IOCTL(VIDIOC_QBUF);
    IOCTL(VIDIOC_DQBUF); IOCTL(VIDIOC_STREAMON); IOCTL(VIDIOC_STREAMOFF); IOCTL(VIDIOC_QUERYCTRL);
    IOCTL(VIDIOC_S_CTRL);
    return 0;
}
