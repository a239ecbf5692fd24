//! A* over pushes, thesis Algorithms 1–2.
