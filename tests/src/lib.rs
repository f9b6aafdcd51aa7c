//! Integration tests live under tests/.
#![forbid(unsafe_code)]
