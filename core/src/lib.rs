//! dsn-core
