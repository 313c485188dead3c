//! dsn-quantize
