//! Trajectory generator for air and water (paper Section II-A).
