//! MAVLink 2 link (stub).
