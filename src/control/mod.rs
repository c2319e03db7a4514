//! Control maths: the paper's discrete PID, the three loops (velocity,
//! curvature, steering), linear-system tools and the frequency-domain design.

pub mod curvature;
pub mod design;
pub mod lti;
pub mod metrics;
pub mod pid;
pub mod smith;
pub mod steering;
pub mod velocity;
