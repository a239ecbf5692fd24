//! RRT*, thesis §2.2.1.
