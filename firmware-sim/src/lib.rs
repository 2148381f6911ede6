//! MAVLink software-in-the-loop harness (filled by the SITL issue).
