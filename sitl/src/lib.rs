//! The AQWUA software-in-the-loop simulator: the world the firmware flies in.
