//! TurtleBot3 robots: profiles, base_ctrl, the backend trait and the simulated backend.
