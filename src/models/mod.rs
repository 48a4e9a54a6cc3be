//! Models of the hardware quell drives, pure code below both the profiles that are checked
//! against them and the rigs that run them: the flexible arm's physics (`arm`, which the
//! simulator integrates) and the MPU6050's registers and settings (`mpu6050`).

pub mod arm;
pub mod mpu6050;
