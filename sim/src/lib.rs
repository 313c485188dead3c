//! dsn-sim: a synthetic endoscope that renders RGB frames with true depth and true camera pose.
