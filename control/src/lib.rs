//! Robot controllers for pushing (thesis §2.4): the error model of a second-order
//! unicycle about a reference, its exact discretisation, and the linear time-varying MPC
//! with the linear pushing constraint and convex obstacle constraints, solved by clarabel.
//! Pure math: no I/O, no clock, no transport. The NMPC for wheel slip (§2.3) and the
//! MPC with contact forces (§2.4.6) are meant to sit beside [`ltv_mpc`], sharing
//! [`error_model`], [`discretize`] and [`reference`].

pub mod condensed;
pub mod discretize;
pub mod dual_qp;
pub mod error_model;
pub mod ltv_mpc;
pub mod nmpc;
pub mod qp_pattern;
pub mod reference;
