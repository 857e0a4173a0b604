//! Whole-system tests for spirit live in `tests/tests/`; this library is intentionally empty.
