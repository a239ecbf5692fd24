//! pushswarm
