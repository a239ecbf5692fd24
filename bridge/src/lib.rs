//! Real robots mapped to the simulator's topics (DESIGN.md §1): the robots' wire
//! protocols as pure encoders and decoders, shared by the bridge's robot links and the
//! simulator's virtual robots. So far: the e-puck2's WiFi packets ([`epuck2`]); the
//! serial link, the NatNet motion capture and the bridge role are still to come (issue 14).

pub mod epuck2;
