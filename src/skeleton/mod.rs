//! The 17-joint skeleton (DESIGN §2), initial points, bone lengths and
//! forward kinematics.
pub mod init;
pub mod joint;

pub use init::{InitError, InitPoints};
pub use joint::{Joint, JOINT_COUNT};
