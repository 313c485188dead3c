//! Text lines for a recorder that writes the Recording layout (see [`crate::recording`]).

use crate::geometry::Pose;

/// The comment line a recorder writes in `trajectory.txt` before the first pose of each new
/// segment (a tracking reset: no pose continuity with the frame before).
pub const RESET_MARK: &str = "# reset";

/// A TUM pose line `t tx ty tz qx qy qz qw` (no newline): the timestamp in seconds with 6 decimals,
/// the translation as given (mm for this crate's poses) and the quaternion (`qw >= 0`) each in the
/// shortest form that reads back to the same `f64`.
pub fn tum_pose_line(timestamp_s: f64, pose: &Pose) -> String {
    TumPose(timestamp_s, pose).to_string()
}

/// [`tum_pose_line`] as a `Display` value, for writing a line without building a `String`
/// (`writeln!(file, "{}", TumPose(t, &pose))`).
#[derive(Clone, Copy, Debug)]
pub struct TumPose<'a>(pub f64, pub &'a Pose);

impl std::fmt::Display for TumPose<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let q = self.1.to_quaternion();
        let t = self.1.t_mm;
        write!(f, "{:.6} {} {} {} {} {} {} {}", self.0, t[0], t[1], t[2], q[0], q[1], q[2], q[3])
    }
}

/// A TUM list line `t file` (no newline): the timestamp in seconds with 6 decimals and the file's
/// path relative to the sequence folder (`/`-separated, no spaces).
pub fn tum_list_line(timestamp_s: f64, file: &str) -> String {
    format!("{timestamp_s:.6} {file}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_line_format() {
        let p = Pose::from_quaternion([0.0, 0.0, -1.0, -1.0], [1.5, -2.0, 0.25]);
        let l = tum_pose_line(1.0 / 3.0, &p);
        let f: Vec<&str> = l.split(' ').collect();
        assert_eq!(f[0], "0.333333");
        assert_eq!(&f[1..4], &["1.5", "-2", "0.25"]);
        let qw: f64 = f[7].parse().unwrap();
        let qz: f64 = f[6].parse().unwrap();
        assert!(qw > 0.0 && qz > 0.0); // the same rotation as -q, written with qw >= 0
        assert_eq!(
            tum_list_line(2.5, "rgb/2.500000.png"),
            "2.500000 rgb/2.500000.png"
        );
    }
}
