//! The arm's physics: a two-link planar arm in a vertical plane with a flexible joint at each
//! servo, its equations of motion (Lagrange), static sag, and linearised modes.
//!
//! Coordinates: θ₁ the absolute angle of link 1 from the horizontal, θ₂ the angle of link 2
//! relative to link 1. The servos hold angles q₁, q₂ (same conventions); a torsional spring kᵢ
//! and damper cᵢ act across each joint between the servo and its link:
//!
//! ```text
//! T = ½ θ̇ᵀ M(θ₂) θ̇,   M = [[a₁ + a₂ + 2b cos θ₂, a₂ + b cos θ₂], [a₂ + b cos θ₂, a₂]]
//!     a₁ = m₁L₁²/3 + (m₂ + m_t)L₁²,  a₂ = m₂L₂²/3 + m_tL₂²,  b = L₁L₂(m₂/2 + m_t)
//! V = g (A sin θ₁ + B sin(θ₁ + θ₂)) + ½ Σ kᵢ(θᵢ − qᵢ)²,
//!     A = L₁(m₁/2 + m₂ + m_t),  B = L₂(m₂/2 + m_t)
//! M θ̈ + [−b sin θ₂ (2θ̇₁θ̇₂ + θ̇₂²), b sin θ₂ θ̇₁²] + ∇V = −C(θ̇ − q̇)
//! ```
//! (uniform rods for the links, a point mass m_t at the tip).
#![allow(
    clippy::indexing_slicing,
    reason = "2-joint model: fixed-size nalgebra matrices and [f64; 2] arrays indexed by joint"
)]

use nalgebra::{Matrix2, Matrix4, Vector2};

/// Physical parameters of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    pub lengths: [f64; 2],
    pub masses: [f64; 2],
    pub tip_mass: f64,
    pub stiffness: [f64; 2],
    pub damping: [f64; 2],
    pub gravity: f64,
    // Derived inertia and gravity constants (see the module docs).
    a1: f64,
    a2: f64,
    b: f64,
    big_a: f64,
    big_b: f64,
}

/// One linearised mode.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LinearMode {
    /// Undamped natural frequency |λ|/2π, Hz.
    pub freq_hz: f64,
    /// Damping ratio −Re λ/|λ|.
    pub damping: f64,
}

/// Upper bounds, over every pose, on how fast the arm moves by itself: what the integrator's
/// step must resolve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FastestRates {
    /// The stiffest mode's frequency, Hz.
    pub mode_hz: f64,
    /// The quickest damper's decay rate, 1/s.
    pub damper_per_s: f64,
}

/// Positions and velocities of the links (rad, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkState {
    pub theta: [f64; 2],
    pub omega: [f64; 2],
}

impl Arm {
    /// The arm of these links (m, kg), tip mass (kg), joint springs (N·m/rad) and dampers
    /// (N·m·s/rad), under this gravity (m/s²).
    pub fn new(
        lengths: [f64; 2],
        masses: [f64; 2],
        tip_mass: f64,
        stiffness: [f64; 2],
        damping: [f64; 2],
        gravity: f64,
    ) -> Self {
        let [l1, l2] = lengths;
        let [m1, m2] = masses;
        let mt = tip_mass;
        Self {
            lengths,
            masses,
            tip_mass: mt,
            stiffness,
            damping,
            gravity,
            a1: m1 * l1 * l1 / 3.0 + (m2 + mt) * l1 * l1,
            a2: m2 * l2 * l2 / 3.0 + mt * l2 * l2,
            b: l1 * l2 * (m2 / 2.0 + mt),
            big_a: l1 * (m1 / 2.0 + m2 + mt),
            big_b: l2 * (m2 / 2.0 + mt),
        }
    }

    pub(crate) fn mass_matrix(&self, theta2: f64) -> Matrix2<f64> {
        let c = self.b * theta2.cos();
        Matrix2::new(
            self.a1 + self.a2 + 2.0 * c,
            self.a2 + c,
            self.a2 + c,
            self.a2,
        )
    }

    /// ∂V_gravity/∂θ.
    pub(crate) fn gravity_torque(&self, theta: [f64; 2]) -> [f64; 2] {
        let c12 = (theta[0] + theta[1]).cos();
        [
            self.gravity * (self.big_a * theta[0].cos() + self.big_b * c12),
            self.gravity * self.big_b * c12,
        ]
    }

    /// Link accelerations θ̈ with the servos at `q` moving at `q_dot`.
    pub fn acceleration(&self, s: &LinkState, q: [f64; 2], q_dot: [f64; 2]) -> [f64; 2] {
        let [t1, t2] = s.theta;
        let [w1, w2] = s.omega;
        let h = self.b * t2.sin();
        let g = self.gravity_torque(s.theta);
        let rhs = Vector2::new(
            h * (2.0 * w1 * w2 + w2 * w2)
                - g[0]
                - self.stiffness[0] * (t1 - q[0])
                - self.damping[0] * (w1 - q_dot[0]),
            -h * w1 * w1
                - g[1]
                - self.stiffness[1] * (t2 - q[1])
                - self.damping[1] * (w2 - q_dot[1]),
        );
        // The mass matrix is symmetric positive definite: solve the 2 × 2 system directly.
        let m = self.mass_matrix(t2);
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        [
            (m[(1, 1)] * rhs[0] - m[(0, 1)] * rhs[1]) / det,
            (m[(0, 0)] * rhs[1] - m[(1, 0)] * rhs[0]) / det,
        ]
    }

    /// Kinetic + gravitational + spring energy with the servos at `q`.
    pub fn energy(&self, s: &LinkState, q: [f64; 2]) -> f64 {
        let w = Vector2::new(s.omega[0], s.omega[1]);
        let kinetic = 0.5 * (w.transpose() * self.mass_matrix(s.theta[1]) * w)[(0, 0)];
        let [t1, t2] = s.theta;
        let gravity = self.gravity * (self.big_a * t1.sin() + self.big_b * (t1 + t2).sin());
        let spring = 0.5
            * (self.stiffness[0] * (t1 - q[0]).powi(2) + self.stiffness[1] * (t2 - q[1]).powi(2));
        kinetic + gravity + spring
    }

    /// Tip position in the arm's plane (m), origin at the shoulder, y up.
    pub fn tip(&self, theta: [f64; 2]) -> [f64; 2] {
        let [l1, l2] = self.lengths;
        let a = theta[0] + theta[1];
        [
            l1 * theta[0].cos() + l2 * a.cos(),
            l1 * theta[0].sin() + l2 * a.sin(),
        ]
    }

    /// Tip acceleration in the plane (m/s²).
    pub(crate) fn tip_acceleration(&self, s: &LinkState, alpha: [f64; 2]) -> [f64; 2] {
        let [l1, l2] = self.lengths;
        let (t1, a) = (s.theta[0], s.theta[0] + s.theta[1]);
        let (w1, wa) = (s.omega[0], s.omega[0] + s.omega[1]);
        let (d1, da) = (alpha[0], alpha[0] + alpha[1]);
        let (s1, c1) = t1.sin_cos();
        let (sa, ca) = a.sin_cos();
        [
            l1 * (-d1 * s1 - w1 * w1 * c1) + l2 * (-da * sa - wa * wa * ca),
            l1 * (d1 * c1 - w1 * w1 * s1) + l2 * (da * ca - wa * wa * sa),
        ]
    }

    /// The static equilibrium the links sag to with the servos holding `q` (Newton on
    /// k(θ − q) + ∇V_g(θ) = 0, from the unsagged pose).
    pub fn equilibrium(&self, q: [f64; 2]) -> [f64; 2] {
        let mut theta = q;
        for _ in 0..50 {
            let g = self.gravity_torque(theta);
            let residual = Vector2::new(
                self.stiffness[0] * (theta[0] - q[0]) + g[0],
                self.stiffness[1] * (theta[1] - q[1]) + g[1],
            );
            let step = self
                .stiffness_matrix(theta)
                .lu()
                .solve(&residual)
                .unwrap_or_else(Vector2::zeros);
            theta = [theta[0] - step[0], theta[1] - step[1]];
            if step.norm() < 1e-14 {
                break;
            }
        }
        theta
    }

    /// The smallest eigenvalue the mass matrix can have at any pose, bounded below: for a 2 × 2
    /// SPD matrix λ_min = det / λ_max ≥ det / trace, and over cos θ₂ ∈ [−1, 1] the determinant
    /// a₁a₂ − b² cos² θ₂ is at least a₁a₂ − b² (> 0 for any positive m₂), the trace at most
    /// a₁ + 2a₂ + 2b.
    fn least_inertia(&self) -> f64 {
        (self.a1 * self.a2 - self.b * self.b) / (self.a1 + 2.0 * self.a2 + 2.0 * self.b)
    }

    /// Bounds on the fastest free motion: ω² ≤ ‖K‖ / λ_min(M), with ‖K‖ at most the stiffer
    /// spring plus the gravity Hessian's norm (≤ g(A + 2B)); the damper's rate ≤ c / λ_min(M).
    pub(crate) fn fastest_rates(&self) -> FastestRates {
        let m = self.least_inertia();
        let k = self.stiffness[0].max(self.stiffness[1])
            + self.gravity * (self.big_a + 2.0 * self.big_b);
        FastestRates {
            mode_hz: (k / m).sqrt() / std::f64::consts::TAU,
            damper_per_s: self.damping[0].max(self.damping[1]) / m,
        }
    }

    /// The static sag each spring allows at worst (the links horizontal), linearised, rad.
    pub(crate) fn worst_sag_rad(&self) -> [f64; 2] {
        [
            self.gravity * (self.big_a + self.big_b) / self.stiffness[0],
            self.gravity * self.big_b / self.stiffness[1],
        ]
    }

    /// How far a step at servo speeds `speed` (rad/s) winds each link from its servo about the
    /// sagged pose at servo angles `q`, rad, in the linearised undamped arm. The servos' sudden
    /// velocity is an impulse to the deflection δ = θ − q (M δ̈ + K δ = 0, δ̇(0) = −v); with
    /// mass-normalised modes φᵢ each swings |φᵢ| |φᵢᵀMv| / ωᵢ, summed here as a bound. `None`
    /// when the springs cannot hold the arm at `q` (the stiffness about it is not positive).
    pub(crate) fn step_wind_rad(&self, q: [f64; 2], speed: [f64; 2]) -> Option<[f64; 2]> {
        let theta = self.equilibrium(q);
        let m = self.mass_matrix(theta[1]);
        let l = m.cholesky()?.l();
        let l_inv = l.try_inverse()?;
        let a = l_inv * self.stiffness_matrix(theta) * l_inv.transpose();
        let eigen = a.symmetric_eigen();
        let phi = l_inv.transpose() * eigen.eigenvectors;
        let kick = m * Vector2::new(speed[0], speed[1]);
        let mut wind = [0.0; 2];
        for i in 0..2 {
            let omega2 = eigen.eigenvalues[i];
            if !(omega2.is_finite() && omega2 > 0.0) {
                return None;
            }
            let swing = (phi.column(i).dot(&kick)).abs() / omega2.sqrt();
            for (k, w) in wind.iter_mut().enumerate() {
                *w += phi[(k, i)].abs() * swing;
            }
        }
        Some(wind)
    }

    /// How far link 2 is flung from its servo when joint 1 turns at `speed` (rad/s): the
    /// centrifugal torque b ω² sin θ₂ against the elbow's spring, at its worst, rad.
    pub(crate) fn centrifugal_wind_rad(&self, speed: f64) -> f64 {
        self.b * speed * speed / self.stiffness[1]
    }

    /// Effective stiffness about a pose: the springs plus the gravity Hessian.
    fn stiffness_matrix(&self, theta: [f64; 2]) -> Matrix2<f64> {
        let s1 = theta[0].sin();
        let s12 = (theta[0] + theta[1]).sin();
        let g = self.gravity;
        let cross = -g * self.big_b * s12;
        Matrix2::new(
            self.stiffness[0] - g * (self.big_a * s1 + self.big_b * s12),
            cross,
            cross,
            self.stiffness[1] + cross,
        )
    }

    /// The true modes about the sagged equilibrium at servo angles `q`: eigenvalues of the
    /// linearised state matrix [[0, I], [−M⁻¹K, −M⁻¹C]], ascending in frequency.
    pub fn modes(&self, q: [f64; 2]) -> Vec<LinearMode> {
        let theta = self.equilibrium(q);
        let m_inv = self
            .mass_matrix(theta[1])
            .try_inverse()
            .expect("the mass matrix is positive definite");
        let k = m_inv * self.stiffness_matrix(theta);
        let c = m_inv * Matrix2::new(self.damping[0], 0.0, 0.0, self.damping[1]);
        let mut a = Matrix4::zeros();
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        for i in 0..2 {
            for j in 0..2 {
                a[(2 + i, j)] = -k[(i, j)];
                a[(2 + i, 2 + j)] = -c[(i, j)];
            }
        }
        let mut modes: Vec<LinearMode> = a
            .complex_eigenvalues()
            .iter()
            .filter(|l| l.im > 0.0)
            .map(|l| LinearMode {
                freq_hz: l.norm() / std::f64::consts::TAU,
                damping: -l.re / l.norm(),
            })
            .collect();
        modes.sort_by(|x, y| x.freq_hz.total_cmp(&y.freq_hz));
        modes
    }
}
