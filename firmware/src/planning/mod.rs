//! Motion planning for air and water (paper Section III).
